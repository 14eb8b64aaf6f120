//! `hri say TEXT [--out FILE.wav]`: speaks through the configured sink or writes a WAV.

use std::path::PathBuf;

use clap::Args;
use tokio::sync::oneshot;

use crate::sink::{Sink, SinkConfig};
use crate::synth::{synthesize, Engine, VoiceConfig};
use crate::TtsError;

/// Arguments of `hri say`.
#[derive(Debug, Clone, Args)]
pub struct SayArgs {
    /// What to say.
    pub text: String,
    /// Write the audio to this WAV file instead of playing it.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Synthesiser.
    #[arg(long, value_enum, default_value_t = Engine::Festival)]
    pub engine: Engine,
    /// Speaking rate relative to normal (0.25..=4).
    #[arg(long, default_value_t = 1.0)]
    pub rate: f32,
    /// espeak-ng voice (with --engine espeak-ng).
    #[arg(long, default_value = "en-us")]
    pub espeak_voice: String,
    /// Output sample rate, Hz.
    #[arg(long, default_value_t = 16_000)]
    pub sample_rate: u32,
}

/// Commands of the tts crate, for the `hri` binary.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum TtsCommand {
    /// Speak TEXT (or write it to --out FILE.wav); prints one JSON line with the timings.
    Say(SayArgs),
}

/// Runs one command; blocking (it builds a small runtime only to play through the sink).
pub fn run(cmd: TtsCommand) -> Result<(), TtsError> {
    let TtsCommand::Say(a) = cmd;
    let voice = VoiceConfig { engine: a.engine, rate: a.rate, espeak_voice: a.espeak_voice, sample_rate: a.sample_rate, ..VoiceConfig::default() };
    let speech = synthesize(&voice, &a.text)?;
    let played = match &a.out {
        Some(path) => {
            std::fs::write(path, speech.audio.to_wav()).map_err(|source| TtsError::File { path: path.clone(), source })?;
            "file"
        }
        None => {
            let sink = Sink::from_config(&SinkConfig::Auto { dir: None })?;
            let rt = tokio::runtime::Builder::new_current_thread().enable_time().build().map_err(|e| TtsError::Sink(e.to_string()))?;
            let (_keep, rx) = oneshot::channel();
            rt.block_on(sink.play(0, &speech.audio, rx))?;
            sink.name()
        }
    };
    println!(
        "{{\"engine\":\"{}\",\"synth_s\":{:.3},\"duration_s\":{:.3},\"sink\":\"{played}\"}}",
        speech.engine.name(),
        speech.synth_s,
        speech.audio.duration_s()
    );
    Ok(())
}
