//! The crate's error type: every fallible operation returns `ModelError`.

use std::path::PathBuf;

/// Errors from building, running, training, saving or loading a detector.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A libtorch operation failed (shape mismatch, out of memory, bad device).
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    /// An input image is malformed (zero size, buffer length not width*height*3).
    #[error("invalid image: {0}")]
    InvalidImage(String),
    /// A box is malformed (non-finite coordinates or x2 < x1 / y2 < y1).
    #[error("invalid box: {0}")]
    InvalidBox(String),
    /// A configuration value is out of range.
    #[error("invalid config: {0}")]
    InvalidConfig(String),
    /// Head weights do not fit the network (wrong feature dimension or inconsistent sizes).
    #[error("invalid head weights: {0}")]
    InvalidHead(String),
    /// A checkpoint file is missing, truncated, corrupt, or does not match its sidecar.
    #[error("checkpoint {path}: {reason}")]
    Checkpoint { path: PathBuf, reason: String },
    /// A dataset directory is unreadable or its annotations are inconsistent.
    #[error("dataset {path}: {reason}")]
    Dataset { path: PathBuf, reason: String },
    /// A COCO annotation or results file is unreadable, not COCO, or inconsistent.
    #[error(transparent)]
    Coco(#[from] hri_coco::CocoError),
    /// Reading or writing a file failed.
    #[error("io {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    /// JSON encoding or decoding failed.
    #[error("json {path}: {source}")]
    Json { path: PathBuf, source: serde_json::Error },
    /// Training diverged (a loss became NaN or infinite).
    #[error("training diverged at step {step}: {term} = {value}")]
    Diverged { step: usize, term: &'static str, value: f64 },
}

impl ModelError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        ModelError::Io { path: path.into(), source }
    }
    pub(crate) fn json(path: impl Into<PathBuf>, source: serde_json::Error) -> Self {
        ModelError::Json { path: path.into(), source }
    }
    pub(crate) fn checkpoint(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        ModelError::Checkpoint { path: path.into(), reason: reason.into() }
    }
    pub(crate) fn dataset(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        ModelError::Dataset { path: path.into(), reason: reason.into() }
    }
}
