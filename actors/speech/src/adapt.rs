//! Speaker and room adaptation: a global MLLR transform of the acoustic model's Gaussian means,
//! estimated from a few sentences the person says in their room (sphinxtrain's `bw` and
//! `mllr_solve`, Debian's `sphinxtrain`), loaded by the decoder as `-mllr`; then, by default, the
//! means MAP re-estimated on top of it (`map_adapt`) into a copy of the model, loaded as `-hmm`.
//! The model's noise and voice mismatch is what the recogniser loses most to (README,
//! "Benchmarks").

use std::path::{Path, PathBuf};
use std::process::Command;

use serde::{Deserialize, Serialize};

use crate::audio::Pcm;
use crate::recognizer::{Recognizer, RecognizerConfig};
use crate::SpeechError;

/// Where Debian's `sphinxtrain` puts `bw` and `mllr_solve`.
pub const DEBIAN_SPHINXTRAIN_DIR: &str = "/usr/lib/sphinxtrain";

/// Tools of the adaptation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdaptConfig {
    /// Folder with sphinxtrain's `bw`, `mllr_solve`, `mllr_transform` and `map_adapt`.
    pub sphinxtrain: PathBuf,
    /// Also re-estimate the Gaussian means MAP on top of the transform (each mean moves towards
    /// the person's speech as far as its frames say) into a copy of the model.
    pub map: bool,
}

impl Default for AdaptConfig {
    fn default() -> Self {
        Self { sphinxtrain: PathBuf::from(DEBIAN_SPHINXTRAIN_DIR), map: true }
    }
}

/// What one adaptation did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AdaptReport {
    /// The transform, for the decoder's `-mllr` option.
    pub transform: PathBuf,
    /// With `AdaptConfig::map`: the adapted copy of the acoustic model, for the decoder's `hmm`
    /// (the transform is in its means: no `-mllr` with it).
    pub model: Option<PathBuf>,
    /// Utterances given, and those `bw` aligned with their words (the rest are left out).
    pub utterances: usize,
    pub aligned: usize,
    /// Seconds of audio given.
    pub audio_s: f64,
}

impl AdaptReport {
    /// `base` with this adaptation loaded: the adapted model as `-hmm`, or without one the
    /// transform as `-mllr`.
    pub fn recognizer_config(&self, base: &RecognizerConfig) -> RecognizerConfig {
        let mut cfg = base.clone();
        match &self.model {
            Some(model) => cfg.decoder.hmm = model.clone(),
            None => {
                cfg.decoder.options.insert("-mllr".into(), self.transform.display().to_string());
            }
        }
        cfg
    }
}

/// Semi-continuous and phonetically tied models ship their mixture weights only as PocketSphinx's
/// 8-bit `sendump`; `bw` needs sphinxtrain's float `mixture_weights`. Each stored byte is the
/// weight's negated log (base 1.0001) shifted right by 10 bits; the weights of each senone and
/// feature stream are normalised to sum to one again after the rounding.
pub fn mixture_weights_from_sendump(sendump: &[u8]) -> Result<Vec<u8>, SpeechError> {
    let bad = |why: &str| SpeechError::Init(format!("sendump: {why}"));
    let mut pos = 0usize;
    let i32_at = |pos: &mut usize| -> Result<i32, SpeechError> {
        let b = sendump.get(*pos..*pos + 4).ok_or_else(|| bad("ends inside its header"))?;
        *pos += 4;
        Ok(i32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    let mut streams = 1usize;
    let mut clustered = false;
    loop {
        let n = usize::try_from(i32_at(&mut pos)?).map_err(|_| bad("negative string length (not little-endian?)"))?;
        if n == 0 {
            break;
        }
        let s = sendump.get(pos..pos + n).ok_or_else(|| bad("ends inside its header"))?;
        pos += n;
        let s = String::from_utf8_lossy(s);
        let s = s.trim_end_matches('\0');
        if let Some(v) = s.strip_prefix("feature_count ") {
            streams = v.trim().parse().map_err(|_| bad("feature_count is not a number"))?;
        }
        if let Some(v) = s.strip_prefix("cluster_count ") {
            clustered = v.trim() != "0";
        }
    }
    if clustered {
        return Err(bad("clustered weights are not supported"));
    }
    let codewords = usize::try_from(i32_at(&mut pos)?).map_err(|_| bad("negative codeword count"))?;
    let senones = usize::try_from(i32_at(&mut pos)?).map_err(|_| bad("negative senone count"))?;
    let body = &sendump[pos..];
    if streams == 0 || codewords == 0 || senones == 0 || body.len() != streams * codewords * senones {
        return Err(bad(&format!("{} bytes of weights for {streams} streams x {codewords} codewords x {senones} senones", body.len())));
    }
    let ln_base = 1.0001f64.ln() * 1024.0;
    let mut w = vec![0.0f32; senones * streams * codewords];
    for f in 0..streams {
        for c in 0..codewords {
            let row = &body[(f * codewords + c) * senones..][..senones];
            for (s, &v) in row.iter().enumerate() {
                w[(s * streams + f) * codewords + c] = (-f64::from(v) * ln_base).exp() as f32;
            }
        }
    }
    for mix in w.chunks_exact_mut(codewords) {
        let sum: f32 = mix.iter().sum();
        if sum > 0.0 {
            mix.iter_mut().for_each(|x| *x /= sum);
        }
    }
    let dim = |n: usize| u32::try_from(n).map_err(|_| bad("too large"));
    let mut out = b"s3\nversion 1.0\nendhdr\n".to_vec();
    out.extend_from_slice(&0x1122_3344u32.to_le_bytes());
    for n in [senones, streams, codewords, w.len()] {
        out.extend_from_slice(&dim(n)?.to_le_bytes());
    }
    for x in &w {
        out.extend_from_slice(&x.to_le_bytes());
    }
    Ok(out)
}

/// Sentences of the command set without a label, for [`enrollment_script`].
const SCRIPT_FIXED: &[&str] = &[
    "yes", "no", "nope", "help", "stop", "what can you do", "stop moving", "what do you see", "undo that", "no that's wrong",
    "i don't know", "no idea", "yes please", "help me", "halt", "stop it", "what can you see", "what's on the table",
    "tell me what you see", "that is not right", "that's incorrect", "take that back", "undo the last lesson", "i'm not sure",
    "i do not know", "i have no idea", "i am not sure", "no thanks", "that's right", "correct", "yeah", "wrong", "what can you see, thank you",
];

/// Sentences with a label (`{l}`), for [`enrollment_script`].
const SCRIPT_LABELED: &[&str] = &[
    "robot, bring me the {l}", "this is a {l}", "forget the {l}", "no, the {l}", "it's a {l}", "could you fetch the {l}, please",
    "pick up the {l}", "hand me the {l}", "the {l}", "i said the {l}", "give me my {l}", "that's called a {l}", "get that {l} to me",
    "hey robot, i meant an {l}", "okay robot, this one is the {l}", "would you get the {l} here", "can you please forget about my {l}",
    "no i said that {l}", "that is {l}", "it is called a {l}", "a {l}",
];

/// `n` sentences for a person to read for [`Recognizer::adapt`]: first those that bring in a
/// command word or label not yet said (so MAP sees every word of the grammar), then the rest in
/// turn; the same for the same labels.
pub fn enrollment_script(labels: &[String], n: usize) -> Vec<String> {
    let mut candidates: Vec<String> = SCRIPT_FIXED.iter().map(|s| (*s).to_owned()).collect();
    for (k, t) in SCRIPT_LABELED.iter().enumerate() {
        for j in 0..labels.len() {
            candidates.push(t.replace("{l}", &labels[(k + j) % labels.len()]));
        }
    }
    let mut unsaid: std::collections::BTreeSet<String> = crate::grammar::command_words().into_iter().map(str::to_owned).collect();
    for l in labels {
        unsaid.extend(transcript_words(l));
    }
    let mut out: Vec<String> = Vec::with_capacity(n);
    while out.len() < n && !candidates.is_empty() {
        let new_words = |c: &String| transcript_words(c).iter().filter(|w| unsaid.contains(w.as_str())).count();
        let best = (0..candidates.len()).max_by_key(|&i| (new_words(&candidates[i]), std::cmp::Reverse(i))).unwrap_or(0);
        if new_words(&candidates[best]) == 0 {
            break;
        }
        let s = candidates.remove(best);
        for w in transcript_words(&s) {
            unsaid.remove(&w);
        }
        out.push(s);
    }
    // Every word said: the rest in order (the short answers first, the most often confused).
    let room = n.saturating_sub(out.len());
    out.extend(candidates.into_iter().take(room));
    out
}

/// The words of a sentence as the dictionary spells them: lower case, letters and apostrophes.
pub fn transcript_words(text: &str) -> Vec<String> {
    text.to_lowercase().split(|c: char| !(c.is_alphabetic() || c == '\'')).filter(|w| !w.is_empty()).map(str::to_owned).collect()
}

pub(crate) fn file_err(path: &Path) -> impl FnOnce(std::io::Error) -> SpeechError + '_ {
    move |source| SpeechError::File { path: path.to_owned(), source }
}

/// Writes `bytes` to `path` through a temporary file beside it, renamed into place.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SpeechError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(file_err(&tmp))?;
    std::fs::rename(&tmp, path).map_err(file_err(path))
}

/// Runs one tool, its output to `log`; an error names the tool and ends with the log's tail.
fn run_tool(cmd: &mut Command, what: &str, log: &Path) -> Result<String, SpeechError> {
    let out = cmd.output().map_err(|e| SpeechError::Adapt(format!("{what}: {e} (apt-get install sphinxtrain sphinxbase-utils pocketsphinx)")))?;
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    std::fs::write(log, &text).map_err(file_err(log))?;
    if !out.status.success() {
        let tail: Vec<&str> = text.lines().rev().take(6).collect();
        let tail: Vec<&str> = tail.into_iter().rev().collect();
        return Err(SpeechError::Adapt(format!("{what} failed ({}); log {}: {}", out.status, log.display(), tail.join(" | "))));
    }
    Ok(text)
}

/// The value of `flag` in a model's `feat.params` (`-flag value` per line).
fn feat_param(params: &str, flag: &str) -> Option<String> {
    params.lines().find_map(|l| {
        let mut it = l.split_whitespace();
        (it.next() == Some(flag)).then(|| it.next().map(str::to_owned)).flatten()
    })
}

impl Recognizer {
    /// Estimates an MLLR transform of the acoustic model from `utterances` (audio as heard and
    /// the words said) into `work` (kept for inspection) and writes it to `work/mllr_matrix`;
    /// with `cfg.map`, also the adapted model `work/adapted` ([`map_means`]).
    /// The audio goes through the same resampling and noise suppression as recognition.
    pub fn adapt(&mut self, utterances: &[(Pcm, String)], work: &Path, cfg: &AdaptConfig) -> Result<AdaptReport, SpeechError> {
        if utterances.is_empty() {
            return Err(SpeechError::Adapt("no utterances to adapt to".into()));
        }
        let hmm = self.cfg.decoder.hmm.clone();
        let params_path = hmm.join("feat.params");
        let params = std::fs::read_to_string(&params_path).map_err(file_err(&params_path))?;
        let (wav, mfc, acc, model) = (work.join("wav"), work.join("mfc"), work.join("acc"), work.join("model"));
        for d in [&wav, &mfc, &acc, &model] {
            std::fs::create_dir_all(d).map_err(file_err(d))?;
        }
        // The model's weights as bw reads them, and its mdef as text.
        let mixw = model.join("mixture_weights");
        if hmm.join("mixture_weights").exists() {
            std::fs::copy(hmm.join("mixture_weights"), &mixw).map_err(file_err(&mixw))?;
        } else {
            let sendump = hmm.join("sendump");
            let bytes = std::fs::read(&sendump).map_err(file_err(&sendump))?;
            std::fs::write(&mixw, mixture_weights_from_sendump(&bytes)?).map_err(file_err(&mixw))?;
        }
        let mdef = model.join("mdef.txt");
        run_tool(Command::new("pocketsphinx_mdef_convert").arg("-text").arg(hmm.join("mdef")).arg(&mdef), "pocketsphinx_mdef_convert", &work.join("mdef.log"))?;
        // Audio, control file, transcripts and the dictionary of the words said.
        let (mut ctl, mut trans, mut dict) = (String::new(), String::new(), std::collections::BTreeMap::new());
        let mut audio_s = 0.0;
        for (k, (pcm, text)) in utterances.iter().enumerate() {
            let id = format!("u{k:05}");
            let heard = self.decoder_input(pcm);
            audio_s += heard.duration_s();
            let path = wav.join(format!("{id}.raw"));
            let raw: Vec<u8> = heard.samples.iter().flat_map(|s| s.to_le_bytes()).collect();
            std::fs::write(&path, raw).map_err(file_err(&path))?;
            let words = transcript_words(text);
            for w in &words {
                if dict.contains_key(w) {
                    continue;
                }
                let mut prons = Vec::new();
                let Some(first) = self.decoder.lookup(w) else {
                    return Err(SpeechError::Adapt(format!("{w:?} (in {text:?}) is not in the recogniser's dictionary")));
                };
                prons.push(first);
                for alt in 2..10 {
                    match self.decoder.lookup(&format!("{w}({alt})")) {
                        Some(p) => prons.push(p),
                        None => break,
                    }
                }
                dict.insert(w.clone(), prons);
            }
            ctl.push_str(&format!("{id}\n"));
            trans.push_str(&format!("<s> {} </s> ({id})\n", words.join(" ")));
        }
        let mut dict_text = String::new();
        for (w, prons) in &dict {
            for (i, p) in prons.iter().enumerate() {
                let name = if i == 0 { w.clone() } else { format!("{w}({})", i + 1) };
                dict_text.push_str(&format!("{name} {p}\n"));
            }
        }
        let (ctl_path, trans_path, dict_path) = (work.join("ctl"), work.join("trans"), work.join("dict"));
        for (p, t) in [(&ctl_path, &ctl), (&trans_path, &trans), (&dict_path, &dict_text)] {
            std::fs::write(p, t).map_err(file_err(p))?;
        }
        let rate = self.cfg.decoder.sample_rate.to_string();
        run_tool(
            Command::new("sphinx_fe")
                .args(["-argfile"]).arg(&params_path)
                .args(["-samprate", &rate, "-ei", "raw", "-eo", "mfc", "-raw", "yes", "-input_endian", "little", "-c"]).arg(&ctl_path)
                .arg("-di").arg(&wav).arg("-do").arg(&mfc),
            "sphinx_fe",
            &work.join("fe.log"),
        )?;
        let ts2cb = match feat_param(&params, "-model").as_deref() {
            Some("ptm") => ".ptm.",
            Some("cont") => ".cont.",
            _ => ".semi.",
        };
        // Baum-Welch counts of the utterances into `acc`, with the model's means or `means`.
        let bw = |means: Option<&Path>, acc: &Path| {
            let mut bw = Command::new(cfg.sphinxtrain.join("bw"));
            bw.arg("-hmmdir").arg(&hmm).arg("-mixwfn").arg(&mixw).arg("-moddeffn").arg(&mdef);
            if let Some(m) = means {
                bw.arg("-meanfn").arg(m);
            }
            bw.args(["-ts2cbfn", ts2cb]);
            for flag in ["-feat", "-svspec", "-cmn", "-agc", "-varnorm"] {
                if let Some(v) = feat_param(&params, flag) {
                    bw.args([flag, &v]);
                }
            }
            bw.arg("-dictfn").arg(&dict_path).arg("-fdictfn").arg(hmm.join("noisedict"));
            bw.arg("-ctlfn").arg(&ctl_path).arg("-lsnfn").arg(&trans_path).arg("-accumdir").arg(acc).arg("-cepdir").arg(&mfc);
            bw
        };
        let log = run_tool(&mut bw(None, &acc), "bw", &work.join("bw.log"))?;
        // bw names each utterance it could not align ("u00004 ignored") and leaves it out.
        let ignored = log.lines().filter(|l| l.contains("ERROR") && l.trim_end().ends_with(" ignored")).count();
        let aligned = utterances.len().saturating_sub(ignored);
        if aligned == 0 {
            return Err(SpeechError::Adapt(format!("bw aligned none of the {} utterances (log {})", utterances.len(), work.join("bw.log").display())));
        }
        let transform = work.join("mllr_matrix");
        run_tool(
            Command::new(cfg.sphinxtrain.join("mllr_solve"))
                .arg("-meanfn").arg(hmm.join("means")).arg("-varfn").arg(hmm.join("variances"))
                .arg("-outmllrfn").arg(&transform).arg("-accumdir").arg(&acc),
            "mllr_solve",
            &work.join("mllr.log"),
        )?;
        if !transform.exists() {
            return Err(SpeechError::Adapt(format!("mllr_solve wrote no {}", transform.display())));
        }
        let model = if cfg.map { Some(map_means(&hmm, &transform, work, cfg, &bw, (&mdef, &mixw, ts2cb))?) } else { None };
        Ok(AdaptReport { transform, model, utterances: utterances.len(), aligned, audio_s })
    }
}

/// The model's means through `transform`, counted again over the utterances (`bw`) and MAP
/// re-estimated (`map_adapt`), in a copy of the model at `work/adapted` (written beside it,
/// then renamed into place, so a decoder never loads half a model).
fn map_means(
    hmm: &Path,
    transform: &Path,
    work: &Path,
    cfg: &AdaptConfig,
    bw: &dyn Fn(Option<&Path>, &Path) -> Command,
    (mdef, mixw, ts2cb): (&Path, &Path, &str),
) -> Result<PathBuf, SpeechError> {
    let (means_mllr, acc, map) = (work.join("means_mllr"), work.join("acc_map"), work.join("map"));
    for d in [&acc, &map] {
        std::fs::create_dir_all(d).map_err(file_err(d))?;
    }
    run_tool(
        Command::new(cfg.sphinxtrain.join("mllr_transform"))
            .arg("-inmeanfn").arg(hmm.join("means")).arg("-outmeanfn").arg(&means_mllr).arg("-mllrmat").arg(transform),
        "mllr_transform",
        &work.join("mllr_transform.log"),
    )?;
    run_tool(&mut bw(Some(&means_mllr), &acc), "bw", &work.join("bw_map.log"))?;
    run_tool(
        Command::new(cfg.sphinxtrain.join("map_adapt"))
            .arg("-moddeffn").arg(mdef).args(["-ts2cbfn", ts2cb])
            .arg("-meanfn").arg(&means_mllr).arg("-varfn").arg(hmm.join("variances"))
            .arg("-mixwfn").arg(mixw).arg("-tmatfn").arg(hmm.join("transition_matrices"))
            .arg("-accumdir").arg(&acc)
            .arg("-mapmeanfn").arg(map.join("means")).arg("-mapvarfn").arg(map.join("variances"))
            .arg("-mapmixwfn").arg(map.join("mixture_weights")).arg("-maptmatfn").arg(map.join("transition_matrices")),
        "map_adapt",
        &work.join("map.log"),
    )?;
    // Only the means: the variances, weights and transitions need more speech than a
    // person gives in a few minutes.
    let (staged, out) = (work.join("adapted.tmp"), work.join("adapted"));
    for d in [&staged, &out] {
        if d.exists() {
            std::fs::remove_dir_all(d).map_err(file_err(d))?;
        }
    }
    std::fs::create_dir_all(&staged).map_err(file_err(&staged))?;
    for entry in std::fs::read_dir(hmm).map_err(file_err(hmm))? {
        let path = entry.map_err(file_err(hmm))?.path();
        if path.is_file() {
            let to = staged.join(path.file_name().unwrap_or_default());
            std::fs::copy(&path, &to).map_err(file_err(&to))?;
        }
    }
    let means = map.join("means");
    std::fs::copy(&means, staged.join("means")).map_err(file_err(&means))?;
    std::fs::rename(&staged, &out).map_err(file_err(&out))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sendump(streams: usize, codewords: usize, senones: usize, body: &[u8]) -> Vec<u8> {
        let mut b = Vec::new();
        for s in ["BEGIN FILE FORMAT DESCRIPTION", "cluster_count 0", &format!("feature_count {streams}"), "END"] {
            let s = format!("{s}\0");
            b.extend_from_slice(&(s.len() as i32).to_le_bytes());
            b.extend_from_slice(s.as_bytes());
        }
        b.extend_from_slice(&0i32.to_le_bytes());
        b.extend_from_slice(&(codewords as i32).to_le_bytes());
        b.extend_from_slice(&(senones as i32).to_le_bytes());
        b.extend_from_slice(body);
        b
    }

    fn floats(mixw: &[u8]) -> Vec<f32> {
        let start = mixw.windows(7).position(|w| w == b"endhdr\n").map(|p| p + 7 + 4 * 5).unwrap_or(0);
        mixw[start..].chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
    }

    #[test]
    fn the_enrollment_script_says_every_command_word_and_label_and_each_sentence_parses() {
        let labels: Vec<String> = ["cup", "tape measure", "rubik's cube"].iter().map(|s| (*s).to_owned()).collect();
        let script = enrollment_script(&labels, 60);
        assert_eq!(script.len(), 60);
        assert_eq!(script, enrollment_script(&labels, 60), "the same for the same labels");
        let said: std::collections::BTreeSet<String> = script.iter().flat_map(|s| transcript_words(s)).collect();
        for w in crate::grammar::command_words().into_iter().map(str::to_owned).chain(labels.iter().flat_map(|l| transcript_words(l))) {
            assert!(said.contains(&w), "{w:?} is never said in {script:?}");
        }
        for s in &script {
            assert!(!matches!(crate::intent::parse(s), hri_protocol::Intent::NotUnderstood { .. }), "{s:?} is not a command");
        }
        let mut unique = script.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), script.len(), "no sentence twice");
        assert_eq!(enrollment_script(&labels, 5).len(), 5);
        assert!(enrollment_script(&[], 200).len() <= 200, "without labels, the fixed sentences only");
    }

    #[test]
    fn sendump_weights_become_normalised_mixture_weights_per_senone_and_stream() {
        // 2 streams, 2 codewords, 3 senones; stored per stream, per codeword, one byte a senone.
        // Byte 0 is weight 1, byte 7 is 1.0001^-7168 (0.488); the rest of each mixture follows.
        let body = [0, 7, 0, /* cw1 */ 0, 0, 7, /* stream 1 */ 7, 0, 0, /* cw1 */ 0, 7, 0];
        let out = mixture_weights_from_sendump(&sendump(2, 2, 3, &body)).expect("converts");
        let dims: Vec<u32> = (0..4).map(|i| {
            let p = out.windows(7).position(|w| w == b"endhdr\n").expect("header") + 7 + 4 + 4 * i;
            u32::from_le_bytes([out[p], out[p + 1], out[p + 2], out[p + 3]])
        }).collect();
        assert_eq!(dims, vec![3, 2, 2, 12], "senones, streams, codewords, count");
        let w = floats(&out);
        assert_eq!(w.len(), 12);
        for mix in w.chunks_exact(2) {
            assert!((mix[0] + mix[1] - 1.0).abs() < 1e-6, "{mix:?} sums to one");
        }
        let low = (-7.0f64 * 1024.0 * 1.0001f64.ln()).exp() as f32;
        // Senone 0, stream 0: codewords (0, 0) -> equal; senone 1, stream 0: (7, 0).
        assert!((w[0] - 0.5).abs() < 1e-6);
        assert!((w[4] - low / (1.0 + low)).abs() < 1e-6, "{} against {}", w[4], low / (1.0 + low));
        assert!(mixture_weights_from_sendump(&sendump(2, 2, 3, &body[..11])).is_err(), "short body");
        assert!(mixture_weights_from_sendump(&[1, 0]).is_err(), "truncated header");
    }

    #[test]
    fn transcripts_keep_letters_and_apostrophes_in_lower_case() {
        assert_eq!(transcript_words("Robot, bring me the Rubik's cube!"), vec!["robot", "bring", "me", "the", "rubik's", "cube"]);
        assert!(transcript_words(" , ").is_empty());
    }

    #[test]
    fn feat_params_are_read_by_flag() {
        let p = "-lowerf 130\n-feat 1s_c_d_dd\n-model ptm\n";
        assert_eq!(feat_param(p, "-feat").as_deref(), Some("1s_c_d_dd"));
        assert_eq!(feat_param(p, "-model").as_deref(), Some("ptm"));
        assert_eq!(feat_param(p, "-cmn"), None);
    }
}
