//! Reader and replay driver for SoundMetrics `.aris` recordings.
//!
//! - [`file`]: [`ArisFile::open`] and a frame iterator returning [`ArisFrame`]s whose samples
//!   use the bus layout (`samples[sample * num_beams + beam]`, beam 0 the right-most), with
//!   per-beam bearings from the real beam-angle tables ([`beams`]).
//! - [`node`]: `catena node aris-replay`, publishing a recording on the FLS service.
//! - [`beams`]: the ARIS beam-angle tables (ARIS 3000 128 and 64 beams, telephoto 48 beams)
//!   and the bearing sign convention of the bus (positive to starboard).
pub mod beam_tables;
pub mod beams;
pub mod file;
pub mod node;

pub use beams::BeamTable;
pub use file::{ArisError, ArisFile, ArisFrame, ArisInfo};
