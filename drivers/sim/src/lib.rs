//! Simulated world, Girona 500-class vehicle, ARIS-like FLS, DeltaT-like multibeam and navigation sensors
