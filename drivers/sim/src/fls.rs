//! Simulated forward-looking imaging sonar (ARIS Explorer 3000-like).
//!
//! - [`FlsConfig`]: geometry (real ARIS beam-angle tables, 14 deg elevation aperture, tilt,
//!   range window, samples, frame rate), ray sampling, backscatter and noise parameters, with
//!   validation that names every bad field and its allowed range.
//! - [`FlsRenderer::render`]: one polar u8 frame in the bus layout
//!   (`samples[sample * num_beams + beam]`, beam 0 the right-most), formed by ray casting
//!   into a [`crate::scene::Scene`] (see `fls/render.rs` for the image-formation model and
//!   [`crate::noise`] for the noise model).
//! - [`links_in_footprint`]: ground truth, which links lie inside the sonar's footprint.
//! - [`stats`]: image statistics to compare simulated and real frames.
//!
//! Intensities: 0..255 maps linearly to 0..80 dB ([`IMAGE_DB_RANGE`]), as in `.aris` files.

mod config;
mod render;
pub mod stats;

pub use catena_aris::BeamTable;
pub use config::{BackscatterConfig, FlsConfig, FlsConfigError};
pub use render::{links_in_footprint, FlsImage, FlsRenderer, IMAGE_DB_RANGE};

#[cfg(test)]
mod tests;
