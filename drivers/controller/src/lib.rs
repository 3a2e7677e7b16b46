//! High-level and cascade control, thruster allocation, safety limits
