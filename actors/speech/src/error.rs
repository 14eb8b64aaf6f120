//! Errors of the speech crate.

use std::path::PathBuf;

/// Everything that can go wrong between audio and intent.
#[derive(Debug, thiserror::Error)]
pub enum SpeechError {
    #[error("{what} not found at {path}")]
    MissingModel { what: &'static str, path: PathBuf },
    #[error("PocketSphinx could not start: {0}")]
    Init(String),
    #[error("PocketSphinx rejected the grammar: {0}")]
    Grammar(String),
    #[error("word {word:?}: {reason}")]
    Word { word: String, reason: String },
    #[error("no pronunciation for {word:?}: {reason}")]
    Pronunciation { word: String, reason: String },
    #[error("decoding failed: {0}")]
    Decode(String),
    #[error("bad WAV data: {0}")]
    Wav(String),
    #[error("{path}: {source}")]
    File { path: PathBuf, source: std::io::Error },
    #[error("adaptation: {0}")]
    Adapt(String),
    #[error("audio input: {0}")]
    Audio(String),
    #[error(transparent)]
    Bus(#[from] hri_bus::BusError),
}
