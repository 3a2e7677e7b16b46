//! Leaf plugins of catena's mission executive, one file each
