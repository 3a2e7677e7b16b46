//! Mean-shift link clustering and chain-following waypoints
