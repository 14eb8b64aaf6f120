//! The crate's error type.

use std::path::PathBuf;

/// Errors of the detector: configuration, model loading and inference, the bus.
#[derive(Debug, thiserror::Error)]
pub enum DetectorError {
    #[error("config field {field}: {reason}")]
    Config { field: &'static str, reason: String },
    #[error("model {path}: {source}")]
    Load { path: PathBuf, source: hri_models::ModelError },
    #[error("checkpoint class {index} is named {name:?}, which is not a valid label: {reason}")]
    BadClassName { index: usize, name: String, reason: String },
    #[error(transparent)]
    Model(#[from] hri_models::ModelError),
    #[error("frame: {0}")]
    Frame(String),
    #[error(transparent)]
    Bus(#[from] hri_bus::BusError),
    #[error("inference thread: {0}")]
    Worker(String),
    #[error("io {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Key(#[from] hri_protocol::signing::SigningError),
}
