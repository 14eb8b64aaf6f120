//! Safe wrapper around one PocketSphinx decoder: configuration, JSGF grammar search, words
//! added at run time, batch decoding of 16 kHz utterances, and a confidence from comparing the
//! grammar path with an unconstrained phone loop over the same audio.

use std::ffi::{CStr, CString};
use std::path::{Path, PathBuf};
use std::ptr::NonNull;
use std::sync::Once;

use serde::{Deserialize, Serialize};

use crate::ffi;
use crate::SpeechError;

/// Where the Debian package `pocketsphinx-en-us` puts the US English model.
pub const DEBIAN_MODEL_DIR: &str = "/usr/share/pocketsphinx/model/en-us";

const GRAMMAR_SEARCH: &CStr = c"grammar";
const PHONE_SEARCH: &CStr = c"phones";
const REFERENCE_SEARCH: &CStr = c"reference";
const RUNNER_UP_SEARCH: &CStr = c"runner_up";

/// Paths and knobs of the recogniser.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DecoderConfig {
    /// Acoustic model directory (`-hmm`).
    pub hmm: PathBuf,
    /// Pronunciation dictionary (`-dict`), CMUdict format with the model's phone set.
    pub dict: PathBuf,
    /// Phone language model for a second, unconstrained phone-loop pass that scores
    /// confidence; `None` (the default: that pass costs about 7 s per second of audio here)
    /// turns it off and every grammar match gets confidence 1.
    pub phone_lm: Option<PathBuf>,
    /// Sample rate the model expects, Hz.
    pub sample_rate: u32,
    /// Where PocketSphinx writes its log; `None` silences it.
    pub log_file: Option<PathBuf>,
    /// PocketSphinx's own silence removal (`-remove_silence`). Off: its noise estimate adapts
    /// from one decode to the next, so a second pass over the same audio (the confidence and
    /// runner-up passes) would score other frames; the speech actor endpoints utterances itself.
    pub remove_silence: bool,
    /// Further PocketSphinx options as its command line spells them (`"-beam" = "1e-60"`),
    /// passed after the ones above; a flag PocketSphinx does not know is refused at start (it
    /// reads a number that does not parse as 0).
    pub options: std::collections::BTreeMap<String, String>,
}

impl Default for DecoderConfig {
    fn default() -> Self {
        let dir = Path::new(DEBIAN_MODEL_DIR);
        Self {
            hmm: dir.join("en-us"),
            dict: dir.join("cmudict-en-us.dict"),
            phone_lm: None,
            sample_rate: 16_000,
            log_file: None,
            remove_silence: false,
            options: std::collections::BTreeMap::new(),
        }
    }
}

/// One recognised word with its frames (10 ms each).
#[derive(Debug, Clone, PartialEq)]
pub struct WordSeg {
    pub word: String,
    pub start_frame: i32,
    pub end_frame: i32,
}

/// The best path through the grammar for one utterance.
#[derive(Debug, Clone, PartialEq)]
pub struct Hypothesis {
    /// Words of the grammar, fillers and silences removed, joined by single spaces.
    pub text: String,
    pub words: Vec<WordSeg>,
    /// Path score of the grammar search (log base 1.0001, higher is better).
    pub score: i32,
    /// Path score of the phone loop over the same audio, when it ran.
    pub phone_loop_score: Option<i32>,
    /// Frames decoded.
    pub frames: u32,
    /// In [0, 1]: see [`confidence`].
    pub confidence: f32,
}

/// Per-frame score gap (PocketSphinx's scaled log units) that lowers confidence by a factor
/// e. Measured on Festival and espeak-ng commands (gaps up to about 12) against gibberish and
/// other sentences (15 and more), so that a gap of 14 gives confidence 0.3.
pub const CONFIDENCE_SCALE: f64 = 11.6;

fn log_once(path: Option<&Path>) {
    static QUIET: Once = Once::new();
    if path.is_none() {
        // SAFETY: NULL disables SphinxBase's default log handler; no other state is touched.
        QUIET.call_once(|| unsafe { ffi::err_set_logfp(std::ptr::null_mut()) });
    }
}

fn cstring(what: &str, s: &str) -> Result<CString, SpeechError> {
    CString::new(s).map_err(|_| SpeechError::Word { word: s.replace('\0', "\\0"), reason: format!("{what} contains NUL") })
}

/// One PocketSphinx decoder. Not `Sync`; move it to the thread that decodes.
pub struct Decoder {
    ps: NonNull<ffi::ps_decoder_t>,
    config: NonNull<ffi::cmd_ln_t>,
    /// The argument strings the configuration points into; they live as long as it does.
    _args: Vec<CString>,
    has_grammar: bool,
    /// The search the grammar path is compared with, if any.
    reference: Option<&'static CStr>,
}

// SAFETY: the decoder and its configuration are owned exclusively by this value; PocketSphinx
// keeps no thread-local state, so moving them to another thread is sound.
unsafe impl Send for Decoder {}

impl std::fmt::Debug for Decoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Decoder").field("has_grammar", &self.has_grammar).finish_non_exhaustive()
    }
}

impl Decoder {
    /// Loads the acoustic model and dictionary; a grammar is set later with
    /// [`Decoder::set_grammar`].
    pub fn new(cfg: &DecoderConfig) -> Result<Self, SpeechError> {
        for (what, p) in [("acoustic model", &cfg.hmm), ("dictionary", &cfg.dict)] {
            if !p.exists() {
                return Err(SpeechError::MissingModel { what, path: p.clone() });
            }
        }
        if !cfg.hmm.join("mdef").exists() {
            return Err(SpeechError::MissingModel { what: "acoustic model mdef", path: cfg.hmm.join("mdef") });
        }
        if !(8_000..=48_000).contains(&cfg.sample_rate) {
            return Err(SpeechError::Init(format!("sample rate {} Hz is not in 8000..=48000", cfg.sample_rate)));
        }
        log_once(cfg.log_file.as_deref());
        let path_str = |p: &Path| p.to_str().map(str::to_owned).ok_or_else(|| SpeechError::Init(format!("{} is not UTF-8", p.display())));
        let mut pairs: Vec<(String, String)> = vec![
            ("-hmm".into(), path_str(&cfg.hmm)?),
            ("-dict".into(), path_str(&cfg.dict)?),
            ("-samprate".into(), cfg.sample_rate.to_string()),
            ("-remove_silence".into(), if cfg.remove_silence { "yes" } else { "no" }.into()),
        ];
        if let Some(log) = &cfg.log_file {
            pairs.push(("-logfn".into(), path_str(log)?));
        }
        for (k, v) in &cfg.options {
            if !k.starts_with('-') || k.len() < 2 {
                return Err(SpeechError::Init(format!("decoder option {k:?} is not a PocketSphinx flag like \"-beam\"")));
            }
            pairs.push((k.clone(), v.clone()));
        }
        let mut args = vec![cstring("argument", "hri-speech")?];
        for (k, v) in pairs {
            args.push(cstring("argument", &k)?);
            args.push(cstring("argument", &v)?);
        }
        let mut argv: Vec<*mut std::ffi::c_char> = args.iter().map(|a| a.as_ptr().cast_mut()).collect();
        let argc = i32::try_from(argv.len()).map_err(|_| SpeechError::Init("too many arguments".into()))?;
        // SAFETY: argv points to NUL-terminated strings kept alive in `args` for the decoder's
        // lifetime, as cmd_ln_parse_r requires; ps_args() is a static table.
        let config = unsafe { ffi::cmd_ln_parse_r(std::ptr::null_mut(), ffi::ps_args(), argc, argv.as_mut_ptr(), 1) };
        let config = NonNull::new(config).ok_or_else(|| {
            let opts: Vec<String> = cfg.options.iter().map(|(k, v)| format!("{k} {v}")).collect();
            SpeechError::Init(format!("PocketSphinx refused its configuration (an unknown option or a bad value among {opts:?}?)"))
        })?;
        // SAFETY: config is a valid cmd_ln_t; ps_init retains it.
        let ps = unsafe { ffi::ps_init(config.as_ptr()) };
        let Some(ps) = NonNull::new(ps) else {
            // SAFETY: we own the one reference to config.
            unsafe { ffi::cmd_ln_free_r(config.as_ptr()) };
            return Err(SpeechError::Init(format!("could not load the model in {}", cfg.hmm.display())));
        };
        let mut dec = Self { ps, config, _args: args, has_grammar: false, reference: None };
        if let Some(lm) = &cfg.phone_lm {
            if !lm.exists() {
                return Err(SpeechError::MissingModel { what: "phone language model", path: lm.clone() });
            }
            let lm = cstring("path", &path_str(lm)?)?;
            // SAFETY: valid decoder and NUL-terminated strings.
            let rc = unsafe { ffi::ps_set_allphone_file(dec.ps.as_ptr(), PHONE_SEARCH.as_ptr(), lm.as_ptr()) };
            if rc < 0 {
                return Err(SpeechError::Init("phone loop search could not be created".into()));
            }
            dec.reference = Some(PHONE_SEARCH);
        }
        Ok(dec)
    }

    /// Replaces the grammar search with `jsgf` (the JSGF text, whose words must all be in
    /// the dictionary).
    pub fn set_grammar(&mut self, jsgf: &str) -> Result<(), SpeechError> {
        let text = CString::new(jsgf).map_err(|_| SpeechError::Grammar("grammar contains NUL".into()))?;
        // SAFETY: valid decoder and NUL-terminated strings; PocketSphinx copies the grammar.
        let rc = unsafe { ffi::ps_set_jsgf_string(self.ps.as_ptr(), GRAMMAR_SEARCH.as_ptr(), text.as_ptr()) };
        if rc < 0 {
            return Err(SpeechError::Grammar("syntax error or a word missing from the dictionary".into()));
        }
        self.has_grammar = true;
        self.select(GRAMMAR_SEARCH)
    }

    /// Sets a grammar (e.g. a loop of one-phone words) whose best path over the same audio
    /// scores the confidence of the command path; replaces the phone-LM loop.
    pub fn set_reference_grammar(&mut self, jsgf: &str) -> Result<(), SpeechError> {
        let text = CString::new(jsgf).map_err(|_| SpeechError::Grammar("grammar contains NUL".into()))?;
        // SAFETY: valid decoder and NUL-terminated strings; PocketSphinx copies the grammar.
        let rc = unsafe { ffi::ps_set_jsgf_string(self.ps.as_ptr(), REFERENCE_SEARCH.as_ptr(), text.as_ptr()) };
        if rc < 0 {
            return Err(SpeechError::Grammar("reference grammar refused".into()));
        }
        self.reference = Some(REFERENCE_SEARCH);
        if self.has_grammar {
            self.select(GRAMMAR_SEARCH)?;
        }
        Ok(())
    }

    fn select(&mut self, search: &CStr) -> Result<(), SpeechError> {
        // SAFETY: valid decoder and a static NUL-terminated name.
        let rc = unsafe { ffi::ps_set_search(self.ps.as_ptr(), search.as_ptr()) };
        if rc < 0 {
            return Err(SpeechError::Decode(format!("search {search:?} is not available")));
        }
        Ok(())
    }

    /// The dictionary pronunciation of `word`, phones separated by spaces.
    pub fn lookup(&mut self, word: &str) -> Option<String> {
        let w = CString::new(word).ok()?;
        // SAFETY: valid decoder and string; the result is malloc'ed or null.
        let p = unsafe { ffi::ps_lookup_word(self.ps.as_ptr(), w.as_ptr()) };
        if p.is_null() {
            return None;
        }
        // SAFETY: p is a NUL-terminated string owned by us until freed below.
        let s = unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned();
        // SAFETY: p came from PocketSphinx's allocator (malloc).
        unsafe { ffi::free_c_string(p) };
        Some(s)
    }

    /// Adds `word` with `phones` (the model's phone set) to the dictionary. Call
    /// [`Decoder::set_grammar`] afterwards so the grammar can use it.
    pub fn add_word(&mut self, word: &str, phones: &[String]) -> Result<(), SpeechError> {
        if word.is_empty() || word.chars().any(char::is_whitespace) {
            return Err(SpeechError::Word { word: word.into(), reason: "a word is one non-empty token".into() });
        }
        if phones.is_empty() {
            return Err(SpeechError::Word { word: word.into(), reason: "no phones".into() });
        }
        let w = cstring("word", word)?;
        let p = cstring("phones", &phones.join(" "))?;
        // SAFETY: valid decoder and strings; update=0 since the grammar is rebuilt after.
        let rc = unsafe { ffi::ps_add_word(self.ps.as_ptr(), w.as_ptr(), p.as_ptr(), 0) };
        if rc < 0 {
            return Err(SpeechError::Word { word: word.into(), reason: format!("PocketSphinx refused phones {:?}", phones.join(" ")) });
        }
        Ok(())
    }

    /// Decodes one whole utterance of 16-bit PCM at the configured rate with the grammar;
    /// `None` when the grammar finds no complete path (silence, noise, cut-off speech).
    pub fn decode(&mut self, samples: &[i16]) -> Result<Option<Hypothesis>, SpeechError> {
        if !self.has_grammar {
            return Err(SpeechError::Decode("no grammar set".into()));
        }
        if samples.is_empty() {
            return Ok(None);
        }
        self.select(GRAMMAR_SEARCH)?;
        let (hyp, score, frames) = self.run(samples)?;
        if hyp.is_none() {
            return Ok(None);
        }
        let words = self.segments();
        let text = words.iter().map(|w| w.word.as_str()).collect::<Vec<_>>().join(" ");
        if text.is_empty() {
            return Ok(None);
        }
        let phone_loop_score = if let Some(reference) = self.reference {
            self.select(reference)?;
            let r = self.run(samples);
            self.select(GRAMMAR_SEARCH)?;
            Some(r?.1)
        } else {
            None
        };
        let confidence = confidence(score, phone_loop_score, frames);
        Ok(Some(Hypothesis { text, words, score, phone_loop_score, frames, confidence }))
    }

    /// The best path of `jsgf` over `samples` (its words and path score), `None` when that
    /// grammar has no complete path; the command grammar stays selected.
    pub fn best_path(&mut self, jsgf: &str, samples: &[i16]) -> Result<Option<(String, i32)>, SpeechError> {
        let text = CString::new(jsgf).map_err(|_| SpeechError::Grammar("grammar contains NUL".into()))?;
        // SAFETY: valid decoder and NUL-terminated strings; PocketSphinx copies the grammar and
        // frees the search it replaces under the same name.
        let rc = unsafe { ffi::ps_set_jsgf_string(self.ps.as_ptr(), RUNNER_UP_SEARCH.as_ptr(), text.as_ptr()) };
        if rc < 0 {
            return Err(SpeechError::Grammar("runner-up grammar refused".into()));
        }
        self.select(RUNNER_UP_SEARCH)?;
        let r = self.run(samples);
        self.select(GRAMMAR_SEARCH)?;
        let (hyp, score, _) = r?;
        Ok(hyp.map(|h| (h, score)))
    }

    fn run(&mut self, samples: &[i16]) -> Result<(Option<String>, i32, u32), SpeechError> {
        let ps = self.ps.as_ptr();
        // SAFETY: valid decoder with a search selected.
        if unsafe { ffi::ps_start_utt(ps) } < 0 {
            return Err(SpeechError::Decode("could not start an utterance".into()));
        }
        // SAFETY: the slice is valid for samples.len() values; full_utt=1 for whole-utterance CMN.
        let rc = unsafe { ffi::ps_process_raw(ps, samples.as_ptr(), samples.len(), 0, 1) };
        // SAFETY: an utterance is open.
        let end = unsafe { ffi::ps_end_utt(ps) };
        if rc < 0 || end < 0 {
            return Err(SpeechError::Decode("PocketSphinx could not process the audio".into()));
        }
        let mut score = 0i32;
        // SAFETY: valid decoder after end_utt; the string is owned by the decoder and copied now.
        let hyp = unsafe { ffi::ps_get_hyp(ps, &mut score) };
        let hyp = (!hyp.is_null()).then(|| unsafe { CStr::from_ptr(hyp) }.to_string_lossy().into_owned());
        // SAFETY: valid decoder.
        let frames = u32::try_from(unsafe { ffi::ps_get_n_frames(ps) }).unwrap_or(0);
        Ok((hyp.filter(|h| !h.trim().is_empty()), score, frames))
    }

    fn segments(&mut self) -> Vec<WordSeg> {
        let mut out = Vec::new();
        // SAFETY: valid decoder after a finished utterance; the iterator is freed by
        // ps_seg_next when it returns null, and each word string is copied at once.
        unsafe {
            let mut seg = ffi::ps_seg_iter(self.ps.as_ptr());
            while !seg.is_null() {
                let w = ffi::ps_seg_word(seg);
                if !w.is_null() {
                    let word = CStr::from_ptr(w).to_string_lossy().into_owned();
                    let (mut sf, mut ef) = (0, 0);
                    ffi::ps_seg_frames(seg, &mut sf, &mut ef);
                    if is_word(&word) {
                        out.push(WordSeg { word: strip_alternate(&word).to_owned(), start_frame: sf, end_frame: ef });
                    }
                }
                seg = ffi::ps_seg_next(seg);
            }
        }
        out
    }
}

/// Silences, fillers and noise markers are not words.
fn is_word(w: &str) -> bool {
    !(w.starts_with('<') || w.starts_with('[') || w.starts_with('+') || w == "(NULL)" || w.is_empty())
}

/// `word(2)` (an alternate pronunciation) is `word`.
fn strip_alternate(w: &str) -> &str {
    match w.find('(') {
        Some(i) if w.ends_with(')') => &w[..i],
        _ => w,
    }
}

/// Confidence from the per-frame gap between the reference (free phone) path and the
/// command path: `exp(-gap / CONFIDENCE_SCALE)`, 1 when the commands explain the audio at
/// least as well as free phones.
pub fn confidence(grammar: i32, reference: Option<i32>, frames: u32) -> f32 {
    let Some(free) = reference else { return 1.0 };
    if frames == 0 {
        return 0.0;
    }
    let gap = (f64::from(free) - f64::from(grammar)).max(0.0) / f64::from(frames);
    (-gap / CONFIDENCE_SCALE).exp().clamp(0.0, 1.0) as f32
}

impl Drop for Decoder {
    fn drop(&mut self) {
        // SAFETY: we own one reference to each; ps_free releases its own retain of config.
        unsafe {
            ffi::ps_free(self.ps.as_ptr());
            ffi::cmd_ln_free_r(self.config.as_ptr());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confidence_is_one_when_grammar_matches_free_phones() {
        assert_eq!(confidence(-1000, Some(-1000), 100), 1.0);
        assert_eq!(confidence(-900, Some(-1000), 100), 1.0);
        let (near, far) = (confidence(-2_000, Some(-1000), 100), confidence(-5_000, Some(-1000), 100));
        assert!(near > far && near < 1.0 && far < 0.1, "{near} {far}");
        assert_eq!(confidence(-5, None, 0), 1.0);
        assert_eq!(confidence(-5, Some(0), 0), 0.0);
    }

    #[test]
    fn fillers_are_not_words() {
        for w in ["<s>", "</s>", "<sil>", "[NOISE]", "+breath+", "(NULL)"] {
            assert!(!is_word(w), "{w}");
        }
        assert!(is_word("rubik's"));
        assert_eq!(strip_alternate("the(2)"), "the");
        assert_eq!(strip_alternate("cup"), "cup");
    }

    #[test]
    fn missing_model_is_a_typed_error() {
        let cfg = DecoderConfig { hmm: "/nonexistent/hmm".into(), ..DecoderConfig::default() };
        assert!(matches!(Decoder::new(&cfg), Err(SpeechError::MissingModel { .. })));
    }
}
