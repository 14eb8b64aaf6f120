//! Errors of recording and replay.

/// Why a recording or a replay failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("MCAP {path}: {source}")]
    Mcap { path: String, source: mcap::McapError },
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("key expression {expr:?}: {reason}")]
    KeyExpr { expr: String, reason: String },
    #[error("{0}")]
    Options(String),
    #[error("the writer thread stopped: {0}")]
    Writer(String),
}

impl RecordError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        RecordError::Io { path: path.display().to_string(), source }
    }

    pub(crate) fn mcap(path: &str, source: mcap::McapError) -> Self {
        RecordError::Mcap { path: path.to_owned(), source }
    }

    pub(crate) fn zenoh(e: impl std::fmt::Display) -> Self {
        RecordError::Zenoh(e.to_string())
    }
}
