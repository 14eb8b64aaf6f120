use hri_protocol::{CodecError, KeyError};

/// Failures of the bus itself (not of a remote actor's logic).
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("zenoh config {path}: {reason}")]
    Config { path: String, reason: String },
    #[error(transparent)]
    Key(#[from] KeyError),
    #[error(transparent)]
    Codec(#[from] CodecError),
    #[error("no reply on {key} within {waited_ms} ms")]
    Timeout { key: String, waited_ms: u64 },
    #[error("{key} answered with an error: {reason}")]
    Remote { key: String, reason: String },
    #[error("actor behind {key} is gone")]
    ActorGone { key: String },
}

impl BusError {
    pub(crate) fn zenoh(e: impl std::fmt::Display) -> Self {
        BusError::Zenoh(e.to_string())
    }
}
