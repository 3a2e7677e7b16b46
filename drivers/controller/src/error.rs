//! Errors of the controller crate.

/// A configuration that could not be read or is not usable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: cannot read: {message}")]
    Read { path: String, message: String },
    /// The YAML does not parse or does not match the schema.
    #[error("{origin}: {message}")]
    Parse { origin: String, message: String },
    /// The values parse but are not usable; every problem is listed with its field.
    #[error("{origin}: invalid controller configuration:\n  {}", problems.join("\n  "))]
    Invalid {
        origin: String,
        problems: Vec<String>,
    },
    /// The thruster geometry cannot produce every controlled DOF.
    #[error("thruster geometry: {0}")]
    Allocation(String),
}
