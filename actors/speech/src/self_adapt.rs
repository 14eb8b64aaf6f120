//! Adapting to the people and room the robot hears, from the dialogue itself: utterances it
//! acted on as heard (`HeardRight`) are kept with the words heard, `<dir>/<id>.wav` and
//! `<dir>/transcripts.tsv` (the form `hri adapt --transcripts` reads), and every so many the
//! model is adapted again from the shipped one over all of them ([`Recognizer::adapt`]), into
//! `<dir>/model-<n>`, named by `<dir>/current` once complete, so a restart loads the last one.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::adapt::{file_err, write_atomic, AdaptConfig, AdaptReport};
use crate::audio::{read_wav, Pcm};
use crate::recognizer::{margin_scale, Recognizer, RecognizerConfig};
use crate::SpeechError;

/// Settings of adapting from the dialogue (`[speech.self_adapt]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SelfAdaptConfig {
    /// Off by default: it needs sphinxtrain and a folder that outlives the actor.
    pub enabled: bool,
    /// Where the utterances and the adapted models are kept.
    pub dir: PathBuf,
    /// Adapt again after this many new utterances (the first time too).
    pub every: usize,
    /// MAP re-estimate the means only once this many utterances are kept; before, the global
    /// transform alone (a few sentences move the means of the phones they say and no others:
    /// with ten sentences and no "no" among them, "no" was heard as "yes" at 5 dB).
    pub map_after: usize,
    /// Utterances kept at most; the oldest go first.
    pub keep: usize,
    /// Utterances of the same words kept at most; the oldest of them go first, so the commands
    /// a person says most ("yes", "bring me the cup") do not make up the whole store and pull
    /// the model toward their phones alone (not measured: the bench's sentences rarely repeat).
    pub per_sentence: usize,
    /// Utterances held in memory until the dialogue says whether they were heard right.
    pub recent: usize,
    /// sphinxtrain's folder (`map` is set from `map_after`).
    pub adapt: AdaptConfig,
}

impl Default for SelfAdaptConfig {
    fn default() -> Self {
        Self { enabled: false, dir: PathBuf::from("data/speech"), every: 20, map_after: 100, keep: 1000, per_sentence: 20, recent: 16, adapt: AdaptConfig::default() }
    }
}

impl SelfAdaptConfig {
    pub fn validate(&self) -> Result<(), SpeechError> {
        if self.enabled && (self.every == 0 || self.keep == 0 || self.per_sentence == 0 || self.recent == 0) {
            return Err(SpeechError::Init("speech.self_adapt: every, keep, per_sentence and recent must be at least 1".into()));
        }
        Ok(())
    }
}

/// The utterances kept for adaptation and the adapted model in use.
#[derive(Debug)]
pub struct HeardStore {
    dir: PathBuf,
    keep: usize,
    per_sentence: usize,
    /// (WAV name without `.wav`, words), oldest first.
    entries: Vec<(String, String)>,
    /// Kept since the last adaptation began.
    pub since_adapt: usize,
}

const TRANSCRIPTS: &str = "transcripts.tsv";
const CURRENT: &str = "current";

/// The audio of the utterance named `name` (a transcripts line's first field) in `dir`.
fn wav_in(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!("{name}.wav"))
}

impl HeardStore {
    /// Opens (or creates) the store in `dir`, to hold `keep` utterances, `per_sentence` of the
    /// same words. Lines of `transcripts.tsv` that are malformed or whose WAV is missing are
    /// left out and counted (the second value); nothing is deleted.
    pub fn open(dir: &Path, keep: usize, per_sentence: usize) -> Result<(Self, usize), SpeechError> {
        std::fs::create_dir_all(dir).map_err(file_err(dir))?;
        let path = dir.join(TRANSCRIPTS);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
            Err(e) => return Err(SpeechError::File { path, source: e }),
        };
        let (mut entries, mut skipped) = (Vec::new(), 0);
        for line in text.lines().filter(|l| !l.trim().is_empty()) {
            match line.split_once('\t') {
                Some((id, words)) if !id.contains(['/', '\\', '.']) && !words.trim().is_empty() && wav_in(dir, id).is_file() => {
                    entries.push((id.to_owned(), words.trim().to_owned()));
                }
                _ => skipped += 1,
            }
        }
        Ok((Self { dir: dir.to_owned(), keep: keep.max(1), per_sentence: per_sentence.max(1), entries, since_adapt: 0 }, skipped))
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Keeps utterance `id` (its audio, then its line), dropping the oldest of the same words
    /// beyond `per_sentence` and the oldest beyond `keep`.
    pub fn add(&mut self, id: u64, pcm: &Pcm, words: &str) -> Result<(), SpeechError> {
        let name = format!("u{id}");
        let words = words.split_whitespace().collect::<Vec<_>>().join(" ");
        write_atomic(&self.wav(&name), &pcm.to_wav())?;
        self.entries.retain(|(n, _)| *n != name);
        let mut dropped = Vec::new();
        if self.entries.iter().filter(|(_, w)| *w == words).count() >= self.per_sentence {
            if let Some(k) = self.entries.iter().position(|(_, w)| *w == words) {
                dropped.push(self.entries.remove(k));
            }
        }
        self.entries.push((name, words));
        let drop = self.entries.len().saturating_sub(self.keep);
        dropped.extend(self.entries.drain(..drop));
        self.write_transcripts()?;
        for (n, _) in dropped {
            // Already out of the transcripts: a WAV left behind is only disk.
            let _ = std::fs::remove_file(self.wav(&n));
        }
        self.since_adapt += 1;
        Ok(())
    }

    /// Drops utterance `id` (its line, then its audio); `false` when it is not kept.
    pub fn remove(&mut self, id: u64) -> Result<bool, SpeechError> {
        let name = format!("u{id}");
        let before = self.entries.len();
        self.entries.retain(|(n, _)| *n != name);
        if self.entries.len() == before {
            return Ok(false);
        }
        self.write_transcripts()?;
        let _ = std::fs::remove_file(self.wav(&name));
        self.since_adapt = self.since_adapt.saturating_sub(1);
        Ok(true)
    }

    /// The audio of the utterance named `name` (a line's first field).
    fn wav(&self, name: &str) -> PathBuf {
        wav_in(&self.dir, name)
    }

    fn write_transcripts(&self) -> Result<(), SpeechError> {
        let text: String = self.entries.iter().map(|(n, w)| format!("{n}\t{w}\n")).collect();
        write_atomic(&self.dir.join(TRANSCRIPTS), text.as_bytes())
    }

    /// The kept utterances' WAV paths and words, for an adaptation off the actor's thread.
    pub fn snapshot(&self) -> Vec<(PathBuf, String)> {
        self.entries.iter().map(|(n, w)| (self.wav(n), w.clone())).collect()
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// `base` with the adapted model named by `current` loaded, if there is one.
    pub fn current(&self, base: &RecognizerConfig) -> Result<Option<RecognizerConfig>, SpeechError> {
        let path = self.dir.join(CURRENT);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(SpeechError::File { path, source: e }),
        };
        let mut cfg = base.clone();
        let bad = || SpeechError::Init(format!("{}: want \"hmm <folder>\" or \"mllr <file>\", then \"margin_scale <factor>\", got {:?}", path.display(), text.trim()));
        let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
        match lines.next().and_then(|l| l.split_once(' ')) {
            Some(("hmm", m)) => cfg.decoder.hmm = self.dir.join(m),
            Some(("mllr", m)) => {
                cfg.decoder.options.insert("-mllr".into(), self.dir.join(m).display().to_string());
            }
            _ => return Err(bad()),
        }
        for l in lines {
            match l.split_once(' ').map(|(k, v)| (k, v.trim().parse::<f32>())) {
                Some(("margin_scale", Ok(f))) if f.is_finite() && f > 0.0 => cfg.margin_scale = f,
                _ => return Err(bad()),
            }
        }
        Ok(Some(cfg))
    }
}

/// An adapted recogniser, what its adaptation was estimated on, and its margin scale (`None`:
/// not calibrated, or too few margins to tell) with the seconds the scale took.
pub struct Adapted {
    pub recognizer: Recognizer,
    pub report: AdaptReport,
    pub margin_scale: Option<f32>,
    pub margin_scale_s: f64,
}

/// `rec` (the model of `base`, with its grammar) adapted to `heard` into `work` and loaded with
/// the same labels; with `calibrate`, its margins scaled back to `rec`'s ([`margin_scale`]).
/// What the speech actor's `self_adapt` does, and `hri bench speech --self-adapt` measures.
pub fn adapt_and_load(rec: &mut Recognizer, base: &RecognizerConfig, heard: &[(Pcm, String)], work: &Path, cfg: &AdaptConfig, calibrate: bool) -> Result<Adapted, SpeechError> {
    let report = rec.adapt(heard, work, cfg)?;
    let labels = rec.labels().to_vec();
    let mut recognizer = Recognizer::new(&report.recognizer_config(base), &labels)?;
    let (mut scale, started) = (None, std::time::Instant::now());
    if calibrate {
        scale = margin_scale(rec, &mut recognizer, heard)?;
        if let Some(s) = scale {
            recognizer.set_margin_scale(s);
        }
    }
    Ok(Adapted { recognizer, report, margin_scale: scale, margin_scale_s: if calibrate { started.elapsed().as_secs_f64() } else { 0.0 } })
}

/// One adaptation over `utterances` (WAV, words) from the shipped model `base`, with the grammar
/// of `labels`, into `dir/model-<generation>`; then `dir/current` names it and older models are
/// removed. Returns the recogniser with it loaded, its margins scaled to the shipped model's
/// ([`margin_scale`], written in `current` too). Unreadable WAVs are left out.
pub fn adapt_in(
    dir: &Path,
    generation: u64,
    base: &RecognizerConfig,
    labels: &[String],
    utterances: &[(PathBuf, String)],
    cfg: &AdaptConfig,
) -> Result<(Recognizer, AdaptReport), SpeechError> {
    let heard: Vec<(Pcm, String)> = utterances.iter().filter_map(|(p, w)| read_wav(p).ok().map(|pcm| (pcm, w.clone()))).collect();
    let mut rec = Recognizer::new(base, labels)?;
    let name = format!("model-{generation}");
    let work = dir.join(&name);
    if work.exists() {
        std::fs::remove_dir_all(&work).map_err(file_err(&work))?;
    }
    let Adapted { recognizer: adapted, report, .. } = adapt_and_load(&mut rec, base, &heard, &work, cfg, true)?;
    let mut line = match &report.model {
        Some(m) => format!("hmm {name}/{}\n", m.strip_prefix(&work).unwrap_or(m).display()),
        None => format!("mllr {name}/{}\n", report.transform.strip_prefix(&work).unwrap_or(&report.transform).display()),
    };
    line.push_str(&format!("margin_scale {}\n", adapted.margin_scale()));
    write_atomic(&dir.join(CURRENT), line.as_bytes())?;
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let n = e.file_name().to_string_lossy().into_owned();
            if n.starts_with("model-") && n != name {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
    Ok((adapted, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pcm(n: usize) -> Pcm {
        Pcm { sample_rate: 16_000, samples: (0..n).map(|i| (i % 100) as i16).collect() }
    }

    #[test]
    fn kept_utterances_survive_a_reopen_and_the_oldest_go_first() {
        let dir = tempfile::tempdir().expect("tempdir");
        let (mut s, skipped) = HeardStore::open(dir.path(), 2, 5).expect("open");
        assert_eq!((s.len(), skipped), (0, 0));
        s.add(1, &pcm(10), "bring me  the cup").expect("add");
        s.add(2, &pcm(20), "yes").expect("add");
        s.add(3, &pcm(30), "no").expect("add");
        assert_eq!(s.since_adapt, 3);
        let snap = s.snapshot();
        assert_eq!(snap.iter().map(|(_, w)| w.as_str()).collect::<Vec<_>>(), ["yes", "no"]);
        assert!(!dir.path().join("u1.wav").exists(), "the oldest WAV goes with its line");
        assert_eq!(read_wav(&snap[1].0).expect("wav").samples, pcm(30).samples);
        // The file is the form `hri adapt --transcripts` reads.
        let read = crate::cli::read_transcripts(&dir.path().join(TRANSCRIPTS)).expect("transcripts");
        assert_eq!(read.len(), 2);
        let (mut again, skipped) = HeardStore::open(dir.path(), 2, 5).expect("reopen");
        assert_eq!((again.len(), skipped, again.since_adapt), (2, 0, 0));
        // One taken back goes with its WAV, for good; one not kept changes nothing.
        assert!(again.remove(2).expect("remove"));
        assert!(!again.remove(2).expect("again") && !again.remove(77).expect("unknown"));
        assert!(!dir.path().join("u2.wav").exists());
        let (after, _) = HeardStore::open(dir.path(), 2, 5).expect("reopen");
        assert_eq!(after.snapshot().iter().map(|(_, w)| w.as_str()).collect::<Vec<_>>(), ["no"]);
    }

    #[test]
    fn one_sentence_said_often_keeps_only_its_latest_sayings() {
        let dir = tempfile::tempdir().expect("tempdir");
        let (mut s, _) = HeardStore::open(dir.path(), 10, 2).expect("open");
        s.add(1, &pcm(10), "yes").expect("add");
        s.add(2, &pcm(10), "bring me the cup").expect("add");
        s.add(3, &pcm(10), "yes").expect("add");
        s.add(4, &pcm(10), " yes ").expect("add");
        let words: Vec<String> = s.snapshot().into_iter().map(|(p, w)| format!("{}:{w}", p.file_stem().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default())).collect();
        assert_eq!(words, ["u2:bring me the cup", "u3:yes", "u4:yes"]);
        assert!(!dir.path().join("u1.wav").exists(), "the oldest yes went with its WAV");
    }

    #[test]
    fn a_damaged_store_loses_only_its_bad_lines_and_a_bad_current_is_an_error() {
        let dir = tempfile::tempdir().expect("tempdir");
        let (mut s, _) = HeardStore::open(dir.path(), 10, 5).expect("open");
        s.add(5, &pcm(10), "undo").expect("add");
        let t = dir.path().join(TRANSCRIPTS);
        let text = std::fs::read_to_string(&t).expect("read");
        std::fs::write(&t, format!("{text}garbage line\nu9\tno wav for this\n../x\tescape\n")).expect("write");
        let (s, skipped) = HeardStore::open(dir.path(), 10, 5).expect("reopen");
        assert_eq!((s.len(), skipped), (1, 3));
        let base = RecognizerConfig::default();
        assert_eq!(s.current(&base).expect("none yet"), None);
        std::fs::write(dir.path().join(CURRENT), "hmm model-3/adapted\n").expect("write");
        assert_eq!(s.current(&base).expect("current").map(|c| (c.decoder.hmm, c.margin_scale)), Some((dir.path().join("model-3/adapted"), 1.0)));
        std::fs::write(dir.path().join(CURRENT), "mllr model-4/mllr_matrix\nmargin_scale 0.62\n").expect("write");
        let c = s.current(&base).expect("current").expect("some");
        assert_eq!((c.decoder.options.get("-mllr").cloned(), c.margin_scale), (Some(dir.path().join("model-4/mllr_matrix").display().to_string()), 0.62));
        for bad in ["hmm m\nmargin_scale -1\n", "hmm m\nmargin_scale NaN\n", "hmm m\nbeam 3\n"] {
            std::fs::write(dir.path().join(CURRENT), bad).expect("write");
            assert!(matches!(s.current(&base), Err(SpeechError::Init(_))), "{bad:?}");
        }
        std::fs::write(dir.path().join(CURRENT), "\u{0}junk").expect("write");
        assert!(matches!(s.current(&base), Err(SpeechError::Init(_))));
    }
}
