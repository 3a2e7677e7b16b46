//! Behaviour-tree mission engine.
