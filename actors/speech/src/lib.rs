//! Speech actor: turns audio (WAV, PCM chunks over the bus, microphone) or typed text into
//! an `Intent`, decoding with CMU PocketSphinx and a JSGF grammar built from the current labels.

mod actor;
pub mod adapt;
pub mod audio;
pub mod cli;
pub mod decoder;
pub mod denoise;
mod error;
mod ffi;
pub mod grammar;
pub mod intent;
pub mod lexicon;
mod mic;
pub mod recognizer;
pub mod self_adapt;

pub use actor::{child_spec, SpeechActor, ACTOR_NAME, SpeechArgs, SpeechConfig, SpeechMsg, SpeechStats};
pub use audio::{read_wav, Pcm};
pub use decoder::{Decoder, DecoderConfig, Hypothesis};
pub use error::SpeechError;
pub use intent::parse;
pub use mic::MicConfig;
pub use recognizer::{Recognition, Recognizer, RecognizerConfig};
