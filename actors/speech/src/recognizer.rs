//! Audio to words to intent: the decoder with the grammar of the current labels, words the
//! dictionary lacks added from Festival/espeak-ng, and rejection of low-confidence matches.

use std::collections::BTreeMap;

use hri_protocol::Intent;
use serde::{Deserialize, Serialize};
use tracing::{info, warn};

use crate::audio::{frame_db, resample, Pcm};
use crate::decoder::{Decoder, DecoderConfig, Hypothesis};
use crate::denoise::{denoise, DenoiseConfig};
use crate::grammar::{command_words, garbage_jsgf, garbage_word, jsgf, label_words, runner_up_jsgf, usable_labels};
use crate::intent::parse;
use crate::lexicon::{espeak_phones, pronounce, G2pConfig, G2pSource, CMU_PHONES};
use crate::SpeechError;

/// Everything the recogniser needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecognizerConfig {
    pub decoder: DecoderConfig,
    pub g2p: G2pConfig,
    /// Grammar matches with a lower confidence are `NotUnderstood`.
    pub min_confidence: f32,
    /// Score the command path against a free loop of one-phone garbage words over the same
    /// audio (a second, fast FSG pass); the per-frame gap gives the confidence.
    pub garbage_loop: bool,
    /// Also add espeak-ng's pronunciation of an added word as an alternate when it differs
    /// from Festival's, so both voices' renderings match.
    pub alternate_pronunciations: bool,
    /// Decode the audio a second time with every sentence of another intent, so that the
    /// margin of the best sentence over that runner-up says how sure the intent is.
    pub runner_up: bool,
    /// Least share of the voiced frames that recognised words must cover; below it the
    /// decoder has let silence swallow speech it could not match, and the result is rejected.
    pub min_coverage: f32,
    /// A frame counts as voiced for the coverage check when it is this many dB above the
    /// utterance's noise floor (its 10th-percentile frame; see [`voiced_frames`]).
    pub voiced_above_floor_db: f32,
    /// Steady background noise taken out of each utterance before it is decoded.
    pub denoise: DenoiseConfig,
    /// Factor on the margins reported, so that thresholds chosen on the shipped model keep their
    /// meaning on an adapted one, whose margins run larger ([`margin_scale`]); 1: as decoded.
    pub margin_scale: f32,
}

impl Default for RecognizerConfig {
    fn default() -> Self {
        Self {
            decoder: DecoderConfig::default(),
            g2p: G2pConfig::default(),
            min_confidence: 0.3,
            garbage_loop: true,
            alternate_pronunciations: true,
            runner_up: true,
            min_coverage: 0.35,
            voiced_above_floor_db: 6.0,
            denoise: DenoiseConfig::default(),
            margin_scale: 1.0,
        }
    }
}

/// What changed when the labels were set.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LabelReport {
    /// Labels now in the grammar.
    pub labels: Vec<String>,
    /// Words added to the dictionary in this call, with their phones and source.
    pub added_words: Vec<(String, Vec<String>, G2pSource)>,
    /// Labels left out, with why.
    pub dropped: Vec<(String, String)>,
}

/// The outcome of one utterance.
#[derive(Debug, Clone, PartialEq)]
pub enum Recognition {
    /// The grammar explains the audio: the words, their intent, the confidence and the margin
    /// over the best sentence of another intent (score per frame; `None` when none fits).
    /// `frames`: 10 ms frames decoded; `word_frames`: those inside the recognised words.
    Heard { text: String, intent: Intent, confidence: f32, margin: Option<f32>, frames: u32, word_frames: u32 },
    /// The best grammar path is too unlikely against free phones (gibberish, other speech).
    Rejected { text: String, confidence: f32 },
    /// No complete path through the grammar (silence, noise, cut-off speech).
    NoMatch,
}

impl Recognition {
    /// The intent to publish: rejected and unmatched audio are `NotUnderstood`.
    pub fn intent(&self) -> Intent {
        match self {
            Recognition::Heard { intent, .. } => intent.clone(),
            Recognition::Rejected { text, .. } => Intent::NotUnderstood { text: text.clone() },
            Recognition::NoMatch => Intent::NotUnderstood { text: String::new() },
        }
    }

    /// The words heard (empty when nothing matched), the confidence (0 when nothing matched)
    /// and the margin (only heard words have one).
    pub fn scores(&self) -> (&str, f32, Option<f32>) {
        match self {
            Recognition::Heard { text, confidence, margin, .. } => (text, *confidence, *margin),
            Recognition::Rejected { text, confidence } => (text, *confidence, None),
            Recognition::NoMatch => ("", 0.0, None),
        }
    }
}

/// The recogniser of the speech actor.
pub struct Recognizer {
    pub(crate) decoder: Decoder,
    pub(crate) cfg: RecognizerConfig,
    labels: Vec<String>,
    /// Words added at run time, so a rebuild does not ask Festival again.
    added: BTreeMap<String, Vec<String>>,
    grammar: String,
}

impl std::fmt::Debug for Recognizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recognizer").field("labels", &self.labels).finish_non_exhaustive()
    }
}

impl Recognizer {
    /// Loads the model and builds the grammar for `labels`.
    pub fn new(cfg: &RecognizerConfig, labels: &[String]) -> Result<Self, SpeechError> {
        cfg.denoise.validate().map_err(SpeechError::Init)?;
        if !(cfg.margin_scale.is_finite() && cfg.margin_scale > 0.0) {
            return Err(SpeechError::Init(format!("margin_scale {} is not a number > 0", cfg.margin_scale)));
        }
        if !cfg.voiced_above_floor_db.is_finite() {
            return Err(SpeechError::Init(format!("voiced_above_floor_db {} is not a number of dB", cfg.voiced_above_floor_db)));
        }
        let mut decoder = Decoder::new(&cfg.decoder)?;
        if let Some(w) = command_words().into_iter().find(|w| decoder.lookup(w).is_none()) {
            return Err(SpeechError::Word { word: w.into(), reason: "command word missing from the dictionary".into() });
        }
        let mut garbage = Vec::new();
        if cfg.garbage_loop {
            for p in CMU_PHONES {
                let w = garbage_word(p);
                decoder.add_word(&w, &[p.to_owned()])?;
                garbage.push(w);
            }
            decoder.set_reference_grammar(&garbage_jsgf(&garbage))?;
        }
        let mut r = Self { decoder, cfg: cfg.clone(), labels: Vec::new(), added: BTreeMap::new(), grammar: String::new() };
        r.set_labels(labels)?;
        Ok(r)
    }

    /// Sets the factor on the margins reported (`RecognizerConfig::margin_scale`).
    pub fn set_margin_scale(&mut self, scale: f32) {
        if scale.is_finite() && scale > 0.0 {
            self.cfg.margin_scale = scale;
        }
    }

    pub fn margin_scale(&self) -> f32 {
        self.cfg.margin_scale
    }

    /// The labels in the grammar now.
    pub fn labels(&self) -> &[String] {
        &self.labels
    }

    /// The JSGF text in use.
    pub fn grammar(&self) -> &str {
        &self.grammar
    }

    /// Rebuilds the grammar for `labels`, first giving every word missing from the
    /// dictionary a pronunciation; a label with a word nobody can pronounce is left out.
    pub fn set_labels(&mut self, labels: &[String]) -> Result<LabelReport, SpeechError> {
        let (candidates, mut dropped) = usable_labels(labels.iter().map(String::as_str));
        let mut missing: Vec<String> = Vec::new();
        for l in &candidates {
            for w in label_words(l) {
                if self.decoder.lookup(w).is_none() && !missing.iter().any(|m| m == w) {
                    missing.push(w.to_owned());
                }
            }
        }
        let mut added_words = Vec::new();
        let mut unpronounceable: BTreeMap<String, String> = BTreeMap::new();
        if !missing.is_empty() {
            let refs: Vec<&str> = missing.iter().map(String::as_str).collect();
            for (w, res) in missing.iter().zip(pronounce(&self.cfg.g2p, &refs)) {
                match res.and_then(|(phones, src)| self.decoder.add_word(w, &phones).map(|()| (phones, src))) {
                    Ok((phones, src)) => {
                        info!(word = %w, phones = %phones.join(" "), source = ?src, "added word");
                        if self.cfg.alternate_pronunciations && src == G2pSource::Festival {
                            match espeak_phones(&self.cfg.g2p, w) {
                                Ok(alt) if alt != phones => match self.decoder.add_word(&format!("{w}(2)"), &alt) {
                                    Ok(()) => info!(word = %w, phones = %alt.join(" "), "added espeak-ng alternate"),
                                    Err(e) => warn!(word = %w, error = %e, "alternate not added"),
                                },
                                Ok(_) => {}
                                Err(e) => warn!(word = %w, error = %e, "no espeak-ng alternate"),
                            }
                        }
                        self.added.insert(w.clone(), phones.clone());
                        added_words.push((w.clone(), phones, src));
                    }
                    Err(e) => {
                        warn!(word = %w, error = %e, "no pronunciation; label left out");
                        unpronounceable.insert(w.clone(), e.to_string());
                    }
                }
            }
        }
        let mut kept = Vec::new();
        for l in candidates {
            match label_words(&l).into_iter().find_map(|w| unpronounceable.get(w)) {
                Some(why) => dropped.push((l, why.clone())),
                None => kept.push(l),
            }
        }
        let grammar = jsgf(&kept);
        self.decoder.set_grammar(&grammar)?;
        self.grammar = grammar;
        self.labels = kept.clone();
        Ok(LabelReport { labels: kept, added_words, dropped })
    }

    /// `pcm` as the decoder takes it: at the model's rate, steady noise taken out when configured.
    pub(crate) fn decoder_input<'a>(&self, pcm: &'a Pcm) -> std::borrow::Cow<'a, Pcm> {
        let rate = self.cfg.decoder.sample_rate;
        let pcm = if pcm.sample_rate == rate { std::borrow::Cow::Borrowed(pcm) } else { std::borrow::Cow::Owned(resample(pcm, rate)) };
        if !self.cfg.denoise.enabled {
            return pcm;
        }
        std::borrow::Cow::Owned(Pcm { sample_rate: rate, samples: denoise(&pcm.samples, rate, &self.cfg.denoise) })
    }

    /// The raw best path for `pcm` (resampled to the model's rate, denoised when configured).
    pub fn hypothesis(&mut self, pcm: &Pcm) -> Result<Option<Hypothesis>, SpeechError> {
        let pcm = self.decoder_input(pcm);
        self.decoder.decode(&pcm.samples)
    }

    /// Recognises one utterance.
    pub fn recognize(&mut self, pcm: &Pcm) -> Result<Recognition, SpeechError> {
        let pcm = self.decoder_input(pcm);
        let voiced = voiced_frames(&pcm.samples, pcm.sample_rate, self.cfg.voiced_above_floor_db);
        // Nothing above -55 dBFS is no speech: the decoder would still find its likeliest path.
        if !voiced.contains(&true) {
            return Ok(Recognition::NoMatch);
        }
        let Some(h) = self.decoder.decode(&pcm.samples)? else { return Ok(Recognition::NoMatch) };
        let coverage = word_coverage(&voiced, &h);
        let confidence = h.confidence.min(if coverage < self.cfg.min_coverage { coverage } else { 1.0 });
        if confidence < self.cfg.min_confidence || coverage < self.cfg.min_coverage {
            return Ok(Recognition::Rejected { text: h.text, confidence });
        }
        let intent = parse(&h.text);
        let margin = match runner_up_jsgf(&self.labels, &intent).filter(|_| self.cfg.runner_up) {
            Some(g) => self.decoder.best_path(&g, &pcm.samples)?.map(|(_, score)| margin(h.score, score, h.frames) * self.cfg.margin_scale),
            None => None,
        };
        let word_frames = h.words.iter().map(|w| u32::try_from(w.end_frame - w.start_frame + 1).unwrap_or(0)).sum();
        Ok(Recognition::Heard { intent, text: h.text, confidence, margin, frames: h.frames, word_frames })
    }
}

/// Per-frame score gap of the best path over the runner-up; negative when the smaller grammar's
/// beam search found a better path than the full one did (an unsure recognition).
pub fn margin(best: i32, runner_up: i32, frames: u32) -> f32 {
    ((f64::from(best) - f64::from(runner_up)) / f64::from(frames.max(1))) as f32
}

/// The margin scale that brings `adapted`'s margins back to `base`'s on the same `heard`
/// utterances (at most [`MARGIN_SAMPLE`], evenly spaced): `base`'s scale times the ratio of the
/// medians, within [1/4, 4]. An adapted model scores the words it learned further above the
/// other sentences, right or wrong (median 6 to 9-11 after self-adaptation, `hri bench speech`),
/// so unscaled the commands' `min_margin` lets more wrong ones through as sure. `None` with
/// fewer than 8 margins from either model, or a median not above 0.
pub fn margin_scale(base: &mut Recognizer, adapted: &mut Recognizer, heard: &[(Pcm, String)]) -> Result<Option<f32>, SpeechError> {
    let step = heard.len().div_ceil(MARGIN_SAMPLE).max(1);
    let (mut from_base, mut from_adapted) = (Vec::new(), Vec::new());
    for (pcm, _) in heard.iter().step_by(step) {
        from_base.extend(base.recognize(pcm)?.scores().2);
        from_adapted.extend(adapted.recognize(pcm)?.scores().2);
    }
    if from_base.len() < 8 || from_adapted.len() < 8 {
        return Ok(None);
    }
    let (b, a) = (median(&mut from_base), median(&mut from_adapted));
    if !(b > 0.0 && a > 0.0) {
        return Ok(None);
    }
    // Both margins came scaled by each model's own factor.
    Ok(Some((adapted.cfg.margin_scale * b / a).clamp(0.25, 4.0)))
}

/// Utterances [`margin_scale`] decodes with each model (two decodes each, in the background).
pub const MARGIN_SAMPLE: usize = 48;

fn median(v: &mut [f32]) -> f32 {
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

/// Which 10 ms frames carry speech energy: above -55 dBFS, within 30 dB of the loudest frame,
/// and `above_floor_db` above the utterance's noise floor (its 10th-percentile frame), so that
/// steady room noise around a short word ("yes" at 15 dB SNR) does not count as speech the
/// words left out.
pub fn voiced_frames(samples: &[i16], rate: u32, above_floor_db: f32) -> Vec<bool> {
    let (db, floor) = frames_and_floor_db(samples, rate);
    let loudest = db.iter().copied().fold(-120.0f32, f32::max);
    let threshold = (loudest - 30.0).max(floor.unwrap_or(-120.0) + above_floor_db).max(-55.0);
    db.iter().map(|&d| d > threshold).collect()
}

/// Each 10 ms frame's level (dBFS) and the utterance's noise floor, its 10th-percentile frame
/// (`None` for no audio).
fn frames_and_floor_db(samples: &[i16], rate: u32) -> (Vec<f32>, Option<f32>) {
    let n = (rate / 100).max(1) as usize;
    let db: Vec<f32> = samples.chunks(n).map(frame_db).collect();
    let mut sorted = db.clone();
    sorted.sort_by(f32::total_cmp);
    let floor = sorted.get(sorted.len() / 10).copied();
    (db, floor)
}

/// Highest SNR [`snr_db`] reports: audio over digital silence (synthesised speech) is clean.
pub const CLEAN_SNR_DB: f32 = 60.0;

/// The utterance's speech over its steady background, dB: the mean power of the frames 3 dB
/// above the noise floor (the 10th-percentile 10 ms frame), less that floor, over the floor;
/// at most [`CLEAN_SNR_DB`]. `None` when no frame stands above the floor (no speech). The
/// endpointer keeps some silence around the words; audio that is all speech reads low.
pub fn snr_db(samples: &[i16], rate: u32) -> Option<f32> {
    let (db, floor) = frames_and_floor_db(samples, rate);
    let power = |d: f32| 10f64.powf(f64::from(d) / 10.0);
    let floor = power(floor?);
    let speech: Vec<f64> = db.into_iter().map(power).filter(|&p| p > floor * 2.0 && p > 1e-11).collect();
    if speech.is_empty() {
        return None;
    }
    let mean = speech.iter().sum::<f64>() / speech.len() as f64;
    let snr = 10.0 * ((mean - floor) / floor.max(1e-12)).log10();
    Some((snr as f32).min(CLEAN_SNR_DB))
}

/// Share of the voiced frames inside a recognised word (1 when nothing is voiced).
pub fn word_coverage(voiced: &[bool], h: &Hypothesis) -> f32 {
    let total = voiced.iter().filter(|v| **v).count();
    if total == 0 {
        return 1.0;
    }
    let mut inside = vec![false; voiced.len()];
    for w in &h.words {
        let (a, b) = (w.start_frame.max(0) as usize, (w.end_frame.max(0) as usize).min(voiced.len().saturating_sub(1)));
        for f in inside.iter_mut().take(b + 1).skip(a) {
            *f = true;
        }
    }
    let covered = voiced.iter().zip(&inside).filter(|(v, i)| **v && **i).count();
    covered as f32 / total as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 10 ms frames of a tone at `amp` (16 kHz).
    fn frames(n: usize, amp: f64) -> Vec<i16> {
        (0..n * 160).map(|i| (amp * (i as f64 * 0.3).sin()) as i16).collect()
    }

    #[test]
    fn steady_noise_around_a_short_word_is_not_voiced() {
        // 30 frames of noise 15 dB under a 20-frame word, then 30 more: within 30 dB of the
        // loudest frame, so only the noise floor rule keeps it out.
        let (noise, word) = (frames(30, 1_000.0), frames(20, 5_623.0));
        let pcm: Vec<i16> = [noise.clone(), word, noise].concat();
        let voiced = voiced_frames(&pcm, 16_000, 6.0);
        assert_eq!(voiced.len(), 80);
        assert!(voiced[30..50].iter().all(|v| *v), "the word is voiced");
        assert!(!voiced[..30].iter().chain(&voiced[50..]).any(|v| *v), "the noise is not");
        // Without the floor rule the noise counted, and "yes" covered a third of the frames.
        assert_eq!(voiced_frames(&pcm, 16_000, -100.0).iter().filter(|v| **v).count(), 80);
        assert!(voiced_frames(&[], 16_000, 6.0).is_empty());
        assert!(!voiced_frames(&frames(10, 0.0), 16_000, 6.0).contains(&true), "digital silence");
    }

    #[test]
    fn snr_is_the_speech_over_the_steady_floor() {
        let noise = |n: usize, amp: f64| -> Vec<i16> { (0..n * 160).map(|i| (amp * ((i * 7919 % 101) as f64 / 50.0 - 1.0)) as i16).collect() };
        let word = frames(40, 10_000.0);
        let mix = |snr_db: f64| -> Vec<i16> {
            let amp = 10_000.0 / 2f64.sqrt() / 10f64.powf(snr_db / 20.0) * 3f64.sqrt();
            let (n1, n2) = (noise(30, amp), noise(30, amp));
            let mid: Vec<i16> = word.iter().zip(noise(40, amp)).map(|(w, n)| w.saturating_add(n)).collect();
            [n1, mid, n2].concat()
        };
        for want in [5.0f64, 15.0, 25.0] {
            let got = f64::from(snr_db(&mix(want), 16_000).expect("speech"));
            assert!((got - want).abs() < 2.0, "{want} dB read as {got}");
        }
        let clean: Vec<i16> = [vec![0i16; 4_800], word.clone(), vec![0; 4_800]].concat();
        assert_eq!(snr_db(&clean, 16_000), Some(CLEAN_SNR_DB), "speech over digital silence");
        assert!(snr_db(&noise(100, 3_000.0), 16_000).is_none_or(|s| s < 6.0), "steady noise alone reads low");
        assert_eq!(snr_db(&vec![0i16; 16_000], 16_000), None, "silence has no speech");
        assert_eq!(snr_db(&[], 16_000), None);
    }
}
