//! FLS chain-link detector (Hurtós et al. 2017, section 2.1) and multibeam blob detector.
//!
//! The pipeline, each step a module testable alone:
//! 1. [`polar`]: polar frame -> Cartesian fan image (PERC-REG);
//! 2. [`registration`]: Fourier registration of consecutive frames (PERC-REG);
//! 3. [`enhance`]: averaging n registered frames — the paper's *image enhancement* (PERC-REG);
//! 4. [`templates`] + [`ncc`]: *pattern matching* of link-part templates (four corners and the
//!    straight side, K orientations) by FFT normalised cross-correlation;
//! 5. [`grouping`]: *grouping of template detections* over m enhanced images;
//! 6. [`identify`]: *link identification*, *orientation estimation* and *centre estimation*;
//! 7. [`projection`]: image position -> seabed (flat-seabed assumption) -> world;
//! 8. [`detector`]: the whole chain per frame ([`LinkDetector`]); [`node`]: the bus process.
//!
//! Configuration: [`DetectorConfig`] (paper defaults, YAML).

// PERC-REG modules (polar -> Cartesian, FFT, registration, enhancement).
pub mod enhance;
pub mod fft;
pub mod polar;
pub mod registration;

// PERC-DET modules.
pub mod config;
pub mod detector;
pub mod grouping;
pub mod identify;
pub mod ncc;
pub mod node;
pub mod projection;
pub mod templates;

pub use config::DetectorConfig;
pub use detector::{FrameError, LinkDetector};
