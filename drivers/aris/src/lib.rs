//! Reader and replay driver for SoundMetrics .aris recordings
