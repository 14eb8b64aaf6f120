//! The evaluation's error type.

use std::path::PathBuf;

/// Errors of the experiment and its outputs.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// Teaching, features or the negative bank failed.
    #[error("{0}")]
    Learner(#[from] hri_learner::LearnerError),
    /// The detection model failed.
    #[error("model: {0}")]
    Model(#[from] hri_models::ModelError),
    /// The simulator failed while building experiment data.
    #[error("simulator: {0}")]
    Sim(#[from] hri_sim::SimError),
    /// Reading or writing a file failed.
    #[error("io {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    /// An option is out of range.
    #[error("invalid config: {0}")]
    Config(String),
}

impl EvalError {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        EvalError::Io { path: path.into(), source }
    }
}
