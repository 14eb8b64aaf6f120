//! The crate's error type: every fallible learner operation returns `LearnerError`.

use std::path::PathBuf;

/// Errors from teaching, persistence and the actor.
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    /// The detection model failed (checkpoint, features, head).
    #[error("model: {0}")]
    Model(#[from] hri_models::ModelError),
    /// A libtorch operation failed.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    /// A teach request cannot be used (too few or too small crops, bad label, ...).
    #[error("rejected: {0}")]
    Rejected(String),
    /// A file under the data directory is truncated, corrupt or inconsistent.
    #[error("corrupt {path}: {reason}")]
    Corrupt { path: PathBuf, reason: String },
    /// The data directory belongs to another trunk checkpoint.
    #[error("data directory {dir} was built for trunk {stored}, the checkpoint is {current}; move it away or point data_dir elsewhere")]
    TrunkMismatch { dir: PathBuf, stored: String, current: String },
    /// Reading or writing a file failed.
    #[error("io {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    /// JSON encoding or decoding failed.
    #[error("json {path}: {source}")]
    Json { path: PathBuf, source: serde_json::Error },
    /// A configuration value is out of range.
    #[error("invalid config: {0}")]
    Config(String),
    /// The bus failed.
    #[error("bus: {0}")]
    Bus(#[from] hri_bus::BusError),
    /// A protocol message could not be encoded or decoded.
    #[error("codec: {0}")]
    Codec(#[from] hri_protocol::CodecError),
    /// Training diverged.
    #[error("training diverged: {0}")]
    Diverged(String),
}

impl LearnerError {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        LearnerError::Io { path: path.into(), source }
    }
    pub fn json(path: impl Into<PathBuf>, source: serde_json::Error) -> Self {
        LearnerError::Json { path: path.into(), source }
    }
    pub(crate) fn corrupt(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        LearnerError::Corrupt { path: path.into(), reason: reason.into() }
    }
    pub(crate) fn rejected(reason: impl Into<String>) -> Self {
        LearnerError::Rejected(reason.into())
    }
}
