//! Tts actor: speaks `Say` requests with Festival (espeak-ng as fallback) and reports
//! `Spoken` when the audio has finished, so the dialogue can wait for the robot to stop talking.

mod actor;
pub mod cli;
pub mod sink;
pub mod synth;
pub mod wav;

use std::path::PathBuf;

pub use actor::{child_spec, TtsActor, ACTOR_NAME, TtsArgs, TtsConfig, TtsMsg, TtsStats};
pub use sink::{Sink, SinkConfig};
pub use synth::{synthesize, synthesize_with, Engine, Speech, VoiceConfig};
pub use wav::Audio;

/// Everything that can go wrong between text and sound.
#[derive(Debug, thiserror::Error)]
pub enum TtsError {
    #[error("{engine}: {reason}")]
    Synth { engine: &'static str, reason: String },
    #[error("bad configuration: {0}")]
    Config(String),
    #[error("bad WAV data: {0}")]
    Wav(String),
    #[error("audio sink: {0}")]
    Sink(String),
    #[error("{path}: {source}")]
    File { path: PathBuf, source: std::io::Error },
}
