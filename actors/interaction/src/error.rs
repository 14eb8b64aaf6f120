//! Why the interaction actor cannot start or run.

use hri_bus::BusError;

/// Errors of the interaction actor.
#[derive(Debug, thiserror::Error)]
pub enum InteractionError {
    #[error("interaction config: {field}: {reason}")]
    Config { field: String, reason: String },
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
    #[error(transparent)]
    Bus(#[from] BusError),
}
