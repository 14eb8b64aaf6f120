//! `hri listen --wav FILE [--labels a,b,...]`: decodes one WAV with the grammar and prints the
//! recognised text and intent as one line of JSON. `hri adapt --transcripts FILE`: an MLLR
//! transform of the acoustic model for the voice and room of the WAVs listed.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;

use crate::adapt::AdaptConfig;
use crate::audio::{read_wav, Pcm};
use crate::decoder::DecoderConfig;
use crate::recognizer::{Recognizer, RecognizerConfig};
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

/// Arguments of `hri adapt`.
#[derive(Debug, Clone, Args)]
pub struct AdaptArgs {
    /// Tab-separated lines, the first field a WAV's name without `.wav` (beside this file), the
    /// last the words said (`hri bench speech --write-audio` writes such a file); 30 or more
    /// sentences said by the person where the robot works.
    #[arg(long, required_unless_present = "script")]
    pub transcripts: Option<PathBuf>,
    /// Instead of adapting, write N sentences for the person to read (every command word and
    /// label among them) to `<work>/enroll/transcripts.tsv`, each to be recorded as
    /// `<work>/enroll/NN.wav`; then adapt with `--transcripts` that file.
    #[arg(long, value_name = "N")]
    pub script: Option<usize>,
    /// Class labels whose words the sentences use; `hri adapt` without them takes the shipped
    /// checkpoint's classes and the simulator's novel ones.
    #[arg(long, value_delimiter = ',', default_value = "")]
    pub labels: Vec<String>,
    /// Working folder; the adapted model is `<work>/adapted` (and the transform alone
    /// `<work>/mllr_matrix`).
    #[arg(long, default_value = "results/adapt")]
    pub work: PathBuf,
    /// Also MAP re-estimate the means on top of the transform into `<work>/adapted`; false:
    /// the transform alone.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub map: bool,
    /// Scale the adapted model's margins back to the shipped model's on these utterances
    /// ([`crate::recognizer::margin_scale`]; printed as `margin_scale` to set beside the model),
    /// so the confirmation thresholds mean what they meant; false: not computed.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub margin_calibration: bool,
}

/// Commands of the speech crate, for the `hri` binary.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum SpeechCommand {
    /// Recognise a WAV file; prints {"text", "intent", "confidence", "margin", "snr_db", "audio_s", "decode_s"}.
    Listen(ListenArgs),
    /// Adapt the acoustic model to a voice and room; prints {"transform", "model", "utterances", "aligned", "audio_s", "margin_scale"}.
    Adapt(AdaptArgs),
}

/// The WAVs and words of a transcripts file (see [`AdaptArgs::transcripts`]).
pub fn read_transcripts(path: &std::path::Path) -> Result<Vec<(Pcm, String)>, SpeechError> {
    let text = std::fs::read_to_string(path).map_err(|source| SpeechError::File { path: path.to_owned(), source })?;
    let dir = path.parent().unwrap_or(std::path::Path::new("."));
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let fields: Vec<&str> = line.split('\t').collect();
        let (Some(id), Some(words), true) = (fields.first(), fields.last(), fields.len() >= 2) else {
            return Err(SpeechError::Adapt(format!("{} line {}: want <wav name>, a tab, <words said>", path.display(), n + 1)));
        };
        out.push((read_wav(&dir.join(format!("{}.wav", id.trim())))?, words.trim().to_owned()));
    }
    Ok(out)
}

/// Writes `script` as `dir/transcripts.tsv` (`NN<tab>sentence`, the form [`read_transcripts`]
/// reads) and says how to record it.
fn write_script(script: &[String], dir: &std::path::Path) -> Result<(), SpeechError> {
    use crate::adapt::{file_err, write_atomic};
    std::fs::create_dir_all(dir).map_err(file_err(dir))?;
    let width = script.len().to_string().len().max(2);
    let text: String = script.iter().enumerate().map(|(i, s)| format!("{:0width$}\t{s}\n", i + 1)).collect();
    let path = dir.join("transcripts.tsv");
    write_atomic(&path, text.as_bytes())?;
    eprintln!(
        "{} sentences in {}: record each where the robot works, as {}/NN.wav (e.g. `arecord -f S16_LE -r 16000 -c 1 {}/{:0width$}.wav`, Ctrl-C after the sentence), then: hri adapt --transcripts {}",
        script.len(),
        path.display(),
        dir.display(),
        dir.display(),
        1,
        path.display()
    );
    Ok(())
}

/// Runs one command.
pub fn run(cmd: SpeechCommand) -> Result<(), SpeechError> {
    let a = match cmd {
        SpeechCommand::Listen(a) => a,
        SpeechCommand::Adapt(a) => return adapt(a),
    };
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
    let (text, confidence, margin) = r.scores();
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

fn adapt(a: AdaptArgs) -> Result<(), SpeechError> {
    let labels: Vec<String> = a.labels.iter().map(|l| l.trim().to_owned()).filter(|l| !l.is_empty()).collect();
    let transcripts = match (a.script, &a.transcripts) {
        (Some(n), _) => return write_script(&crate::adapt::enrollment_script(&labels, n), &a.work.join("enroll")),
        (None, Some(t)) => t,
        (None, None) => return Err(SpeechError::Adapt("give --transcripts FILE, or --script N to write the sentences to record".into())),
    };
    let utterances = read_transcripts(transcripts)?;
    let base = RecognizerConfig::default();
    let mut rec = Recognizer::new(&base, &labels)?;
    let cfg = AdaptConfig { map: a.map, ..AdaptConfig::default() };
    eprintln!("adapting to {} utterances{}", utterances.len(), if a.margin_calibration { ", then calibrating the margins on up to 48 of them" } else { "" });
    let adapted = crate::self_adapt::adapt_and_load(&mut rec, &base, &utterances, &a.work, &cfg, a.margin_calibration)?;
    let report = &adapted.report;
    let mut use_it = match &report.model {
        Some(model) => format!("[actors.speech.recognizer.decoder] hmm = {:?}", model.display().to_string()),
        None => format!("[actors.speech.recognizer.decoder.options] \"-mllr\" = {:?}", report.transform.display().to_string()),
    };
    match adapted.margin_scale {
        Some(s) => use_it.push_str(&format!(" and [actors.speech.recognizer] margin_scale = {s}")),
        None if a.margin_calibration => eprintln!("too few margins to calibrate (8 recognised utterances needed): margin_scale stays 1, so the adapted model may act on a command it should ask about"),
        None => {}
    }
    eprintln!("{} of {} utterances aligned; to use it: {use_it}", report.aligned, report.utterances);
    let mut line = serde_json::to_value(report).unwrap_or_default();
    if let Some(m) = line.as_object_mut() {
        m.insert("margin_scale".into(), serde_json::json!(adapted.margin_scale));
    }
    println!("{line}");
    Ok(())
}
