//! FLS chain-link detector and multibeam blob detector

// PERC-REG modules (polar -> Cartesian, FFT, registration, enhancement).
pub mod fft;
pub mod polar;
