//! `hri listen --wav FILE [--labels a,b,...]`: decodes one WAV with the grammar and prints the
//! recognised text and intent as one line of JSON.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;

use crate::audio::read_wav;
use crate::decoder::DecoderConfig;
use crate::recognizer::{Recognition, Recognizer, RecognizerConfig};
use crate::SpeechError;

/// Arguments of `hri listen`.
#[derive(Debug, Clone, Args)]
pub struct ListenArgs {
    /// 16-bit PCM WAV file (any rate; resampled to the model's 16 kHz).
    #[arg(long)]
    pub wav: PathBuf,
    /// Class labels for the grammar, comma-separated (e.g. "cup,cell phone,multimeter");
    /// `hri listen` without them takes the shipped checkpoint's classes.
    #[arg(long, value_delimiter = ',', default_value = "")]
    pub labels: Vec<String>,
    /// Acoustic model directory.
    #[arg(long)]
    pub hmm: Option<PathBuf>,
    /// Pronunciation dictionary.
    #[arg(long)]
    pub dict: Option<PathBuf>,
    /// Grammar matches below this confidence are NotUnderstood.
    #[arg(long, default_value_t = RecognizerConfig::default().min_confidence)]
    pub min_confidence: f32,
}

/// Commands of the speech crate, for the `hri` binary.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum SpeechCommand {
    /// Recognise a WAV file; prints {"text", "intent", "confidence", "margin", "snr_db", "audio_s", "decode_s"}.
    Listen(ListenArgs),
}

/// Runs one command.
pub fn run(cmd: SpeechCommand) -> Result<(), SpeechError> {
    let SpeechCommand::Listen(a) = cmd;
    let mut decoder = DecoderConfig::default();
    if let Some(h) = a.hmm {
        decoder.hmm = h;
    }
    if let Some(d) = a.dict {
        decoder.dict = d;
    }
    let cfg = RecognizerConfig { decoder, min_confidence: a.min_confidence, ..RecognizerConfig::default() };
    let labels: Vec<String> = a.labels.iter().map(|l| l.trim().to_owned()).filter(|l| !l.is_empty()).collect();
    let mut rec = Recognizer::new(&cfg, &labels)?;
    let pcm = read_wav(&a.wav)?;
    let t0 = Instant::now();
    let r = rec.recognize(&pcm)?;
    let decode_s = t0.elapsed().as_secs_f64();
    let (text, confidence, margin) = match &r {
        Recognition::Heard { text, confidence, margin, .. } => (text.clone(), *confidence, *margin),
        Recognition::Rejected { text, confidence } => (text.clone(), *confidence, None),
        Recognition::NoMatch => (String::new(), 0.0, None),
    };
    let line = serde_json::json!({
        "text": text,
        "intent": r.intent(),
        "confidence": confidence,
        "margin": margin,
        "snr_db": crate::recognizer::snr_db(&pcm.samples, pcm.sample_rate),
        "audio_s": pcm.duration_s(),
        "decode_s": decode_s,
    });
    println!("{line}");
    Ok(())
}
