//! `hri bench speech`: the dialogue's commands spoken by voices the tests do not use, at several
//! speaking rates and room-noise levels, recognised as the speech actor recognises them and
//! judged by the interaction's confirmation policy: intents acted on at once (right or wrong),
//! confirmed first, or not understood, per voice, rate and noise level, and what other
//! confidence and margin thresholds would change; then each sentence's whole exchange, the
//! person answering the robot's questions and saying it again, every answer recognised too.

use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use hri_interaction::config::{ConfirmPolicy, Heard};
use hri_protocol::{Intent, UtteranceSource};
use hri_speech::adapt::{transcript_words, AdaptConfig, AdaptReport};
use hri_speech::audio::Pcm;
use hri_speech::denoise::DenoiseMethod;
use hri_speech::recognizer::{snr_db, Recognition, Recognizer, RecognizerConfig};
use hri_speech::self_adapt::{adapt_and_load, Adapted};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::output::{csv_field, write_atomic};

/// Options of `hri bench speech`.
#[derive(Debug, clap::Args)]
pub struct SpeechArgs {
    /// Distinct sentences (each spoken in every condition).
    #[arg(long, default_value_t = 100)]
    pub n: usize,
    /// Seed of the sentences and the noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Voices: `festival:NAME` (a Festival voice, e.g. cmu_us_slt_arctic_hts from Debian's
    /// festvox-us-slt-hts, ked_diphone from festvox-kdlpc16k) or `espeak:NAME`. The defaults
    /// are voices no test uses (the tests speak with espeak-ng en-us and Festival kal_diphone).
    #[arg(long, value_delimiter = ',', default_value = "festival:cmu_us_slt_arctic_hts,festival:ked_diphone")]
    pub voices: Vec<String>,
    /// Speaking rates relative to each voice's normal one.
    #[arg(long, value_delimiter = ',', default_value = "0.85,1.15")]
    pub rates: Vec<f32>,
    /// Signal-to-noise ratios of the added room noise, dB (`inf`: none).
    #[arg(long, value_delimiter = ',', default_value = "inf,15,5")]
    pub snr_db: Vec<f64>,
    /// Recognitions below this confidence are confirmed first (the interaction's
    /// `confirm.min_confidence`).
    #[arg(long, default_value_t = ConfirmPolicy::default().min_confidence)]
    pub min_confidence: f32,
    /// Recognitions whose margin over another intent is below this are confirmed first
    /// (`confirm.min_margin`; a negative value far below any margin turns it off).
    #[arg(long, default_value_t = ConfirmPolicy::default().min_margin.unwrap_or(f32::MIN), allow_hyphen_values = true)]
    pub min_margin: f32,
    /// A no, "that's wrong" or "I don't know" answering a question is taken at this confidence
    /// (`confirm.answer_min_confidence`).
    #[arg(long, default_value_t = ConfirmPolicy::default().answer_min_confidence)]
    pub answer_min_confidence: f32,
    /// ... and this margin (`confirm.answer_min_margin`; far below any margin turns it off).
    #[arg(long, default_value_t = ConfirmPolicy::default().answer_min_margin.unwrap_or(f32::MIN), allow_hyphen_values = true)]
    pub answer_min_margin: f32,
    /// A bare no answering a question over loud noise is taken at this confidence
    /// (`confirm.noisy_no_min_confidence`; 0: as any no).
    #[arg(long, default_value_t = ConfirmPolicy::default().noisy_no_min_confidence.unwrap_or(0.0))]
    pub noisy_no_min_confidence: f32,
    /// A fetch or an undo heard over loud noise is asked about however sure
    /// (`confirm.confirm_noisy_requests`).
    #[arg(long, default_value_t = ConfirmPolicy::default().confirm_noisy_requests, action = clap::ArgAction::Set)]
    pub confirm_noisy_requests: bool,
    /// A yes answering a question is taken at this confidence (`confirm.yes_min_confidence`).
    #[arg(long, default_value_t = ConfirmPolicy::default().yes_min_confidence)]
    pub yes_min_confidence: f32,
    /// ... and this margin (`confirm.yes_min_margin`; far below any margin turns it off).
    #[arg(long, default_value_t = ConfirmPolicy::default().yes_min_margin.unwrap_or(f32::MIN), allow_hyphen_values = true)]
    pub yes_min_margin: f32,
    /// Take steady noise out of each utterance before decoding (the speech actor's
    /// `recognizer.denoise.enabled`; default true).
    #[arg(long)]
    pub denoise: Option<bool>,
    /// Times the noise power taken from each frequency bin (default 1).
    #[arg(long)]
    pub denoise_over_subtraction: Option<f32>,
    /// `subtraction` (power spectral subtraction) or `wiener` (decision-directed Wiener gain,
    /// the default).
    #[arg(long)]
    pub denoise_method: Option<DenoiseMethod>,
    /// Least gain of a bin (default 0.1).
    #[arg(long)]
    pub denoise_floor: Option<f32>,
    /// Weight of the previous frame in the Wiener gain's a priori SNR (default 0.98).
    #[arg(long)]
    pub denoise_smoothing: Option<f32>,
    /// dB above an utterance's noise floor that a frame must be to count as speech the words
    /// must cover (the speech actor's `recognizer.voiced_above_floor_db`; default 6).
    #[arg(long)]
    pub voiced_above_floor_db: Option<f32>,
    /// The recogniser's settings from a TOML file: a role config (its
    /// `[actors.speech.recognizer]` table) or a bare recognizer table; the other recogniser
    /// options of this command then refine it only when given.
    #[arg(long, value_name = "TOML")]
    pub recognizer_config: Option<PathBuf>,
    /// PocketSphinx options for the decoder (the speech actor's `recognizer.decoder.options`),
    /// `FLAG=VALUE`, e.g. `--decoder-option -beam=1e-60`; repeat for several.
    #[arg(long = "decoder-option", value_name = "FLAG=VALUE", allow_hyphen_values = true)]
    pub decoder_options: Vec<String>,
    /// How many times the simulated person says each sentence when the robot did not understand
    /// it or the person denied what the robot asked about ("Please say it again"); 1: once.
    #[arg(long, default_value_t = 3)]
    pub tries: u32,
    /// dB the person's speech rises by after the robot says it is too noisy ("come closer or
    /// speak up"); 0: the person does not change.
    #[arg(long, default_value_t = 0.0)]
    pub speak_up_db: f64,
    /// Speaking rate of a sentence or answer said again, relative to its first saying (people
    /// say it again more slowly; the same synthesis again would differ only in its noise).
    #[arg(long, default_value_t = 0.9)]
    pub repeat_rate: f32,
    /// Misses in a row (not understood, a question denied) after which the robot says what the
    /// person can say (the interaction's `help_after_misses`; 0: never).
    #[arg(long, default_value_t = hri_interaction::config::InteractionConfig::default().help_after_misses)]
    pub help_after_misses: u32,
    /// Output folder: utterances.csv (one row a first recognition), exchanges.csv (one row a
    /// sentence with its answers and repeats), turns.csv (one row a saying or answer in an
    /// exchange, as heard and replied to), summary.json, summary.md.
    #[arg(long, default_value = "results/bench-speech")]
    pub out: PathBuf,
    /// Also write each first saying as the microphone heard it (speech and noise) to
    /// `<out>/audio/<row>.wav`, with `audio/transcripts.tsv` (row, voice, rate, SNR, text): to
    /// listen to what was recognised, or for `hri adapt`.
    #[arg(long)]
    pub write_audio: bool,
    /// Adapt the recogniser to each voice in each room first, as `hri adapt` does for a person
    /// where the robot works: this many other sentences (their own seed and noise) said at each
    /// rate, one MLLR transform (and, with `--adapt-map`, a MAP-adapted model) per voice and
    /// noise level; 0: the shipped model as it is.
    #[arg(long, default_value_t = 0)]
    pub adapt: usize,
    /// With `--adapt` or `--self-adapt`: also MAP re-estimate the means on top of each
    /// transform (`hri adapt`'s default); false: the transform alone.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub adapt_map: bool,
    /// Adapt to each voice from what the dialogue itself accepted, as a robot could while it
    /// works: this many other sentences said at each rate in every room to the unadapted
    /// recogniser, each through its whole exchange; the first sayings the robot acted on as
    /// heard (at once or after a yes), with the words it heard (not those said, which it does
    /// not know), make one model per voice for every room, as the speech actor's
    /// `self_adapt` makes it. 0: off; not with `--adapt`.
    #[arg(long, default_value_t = 0)]
    pub self_adapt: usize,
    /// With `--self-adapt`: MAP re-estimate the means (with `--adapt-map`) only from this many
    /// accepted utterances, the transform alone before (`self_adapt.map_after`).
    #[arg(long, default_value_t = hri_speech::self_adapt::SelfAdaptConfig::default().map_after)]
    pub map_after: usize,
    /// With `--self-adapt`: adapt again after every this many kept during the enrollment, and
    /// hear what follows with that model, as the speech actor does (`self_adapt.every`); 0: once,
    /// after the enrollment (the robot kept hearing with the shipped model until then).
    #[arg(long, default_value_t = hri_speech::self_adapt::SelfAdaptConfig::default().every)]
    pub self_adapt_every: usize,
    /// With `--self-adapt`: after a wrong act the person says "that's wrong" in the same room,
    /// through its exchange; taken back, the utterance is not adapted to (the dialogue's
    /// `HeardWrong`). false: every utterance acted on as heard is kept.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub take_back: bool,
    /// With `--adapt` or `--self-adapt`: scale the adapted model's margins back to the shipped
    /// model's on the utterances it was adapted to (`hri_speech::recognizer::margin_scale`), as
    /// `hri adapt` and the speech actor's `self_adapt` do. false: margins as decoded.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub margin_calibration: bool,
}

/// What the person says to take back a wrong act (`--take-back`).
const TAKE_BACK: &str = "that's wrong";

/// Templates of the command grammar; `{l}` is a label.
const TEMPLATES: &[&str] = &[
    "bring me the {l}",
    "robot, bring me the {l}",
    "could you bring me the {l}, please",
    "give me the {l}",
    "fetch the {l}",
    "pick up the {l}",
    "hand me the {l}",
    "this is a {l}",
    "this is the {l}",
    "that is a {l}",
    "it's a {l}",
    "forget the {l}",
    "no, the {l}",
    "what do you see",
    "what can you see",
    "tell me what you see",
    "that is wrong",
    "no, that's wrong",
    "yes",
    "yes please",
    "no",
    "stop",
    "stop moving",
    "help",
    "what can you do",
    "undo that",
    "a {l}",
    "the {l}",
    "i don't know",
    "no idea",
];

/// `n` sentences drawn from the templates and `labels` (seeded), each with the intent its text means.
pub fn sentences(n: usize, labels: &[String], seed: u64) -> Vec<(String, Intent)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EEC_4BE7);
    let mut out = Vec::with_capacity(n);
    while out.len() < n && !labels.is_empty() {
        let t = TEMPLATES.choose(&mut rng).copied().unwrap_or(TEMPLATES[0]);
        let l = labels.choose(&mut rng).map(String::as_str).unwrap_or("cup");
        let text = t.replace("{l}", l);
        let intent = hri_speech::intent::parse(&text);
        if !matches!(intent, Intent::NotUnderstood { .. }) {
            out.push((text, intent));
        }
    }
    out
}

/// `speech` with 0.3 s of room noise before and after and throughout, at `snr_db` below the
/// speech's power (none when infinite). Room noise: white noise low-passed (one pole at about
/// 400 Hz) plus a faint 100 Hz hum, seeded.
pub fn with_noise(speech: &Pcm, snr_db: f64, rng: &mut ChaCha8Rng) -> Pcm {
    let pad = (speech.sample_rate as f64 * 0.3) as usize;
    let mut x: Vec<f64> = std::iter::repeat_n(0.0, pad).chain(speech.samples.iter().map(|&s| f64::from(s))).chain(std::iter::repeat_n(0.0, pad)).collect();
    if snr_db.is_finite() {
        let power = speech.samples.iter().map(|&s| f64::from(s).powi(2)).sum::<f64>() / speech.samples.len().max(1) as f64;
        let a = (-2.0 * std::f64::consts::PI * 400.0 / f64::from(speech.sample_rate)).exp();
        let mut lp = 0.0;
        let noise: Vec<f64> = (0..x.len())
            .map(|i| {
                lp = a * lp + (1.0 - a) * rng.gen_range(-1.0..1.0);
                let hum = 0.05 * (2.0 * std::f64::consts::PI * 100.0 * i as f64 / f64::from(speech.sample_rate)).sin();
                lp + hum
            })
            .collect();
        let np = noise.iter().map(|v| v * v).sum::<f64>() / noise.len().max(1) as f64;
        let gain = if np > 0.0 { (power / 10f64.powf(snr_db / 10.0) / np).sqrt() } else { 0.0 };
        for (v, n) in x.iter_mut().zip(&noise) {
            *v += gain * n;
        }
    }
    Pcm { sample_rate: speech.sample_rate, samples: x.into_iter().map(|v| v.round().clamp(-32768.0, 32767.0) as i16).collect() }
}

/// One recognition.
#[derive(Debug, Clone, Serialize)]
struct Row {
    sentence: usize,
    voice: String,
    rate: f32,
    snr_db: f64,
    text: String,
    expected: String,
    heard: String,
    intent: String,
    confidence: f32,
    /// Margin over the best sentence of another intent (score per frame).
    margin: Option<f32>,
    /// The utterance's SNR as the speech actor estimates it (`hri_speech::recognizer::snr_db`).
    snr_est: Option<f32>,
    /// Frames decoded and those inside the recognised words (0 when nothing was heard).
    frames: u32,
    word_frames: u32,
    /// The recogniser alone: correct, wrong, not understood.
    verdict: &'static str,
    /// With the confirmation policy: see [`outcome`].
    outcome: &'static str,
    #[serde(skip)]
    got: Intent,
    #[serde(skip)]
    meant: Intent,
    /// The sentence answers a question ([`answers_a_question`]).
    #[serde(skip)]
    asked: bool,
}

impl Row {
    /// The first CSV fields of every file the bench writes: sentence, voice, rate, SNR.
    fn condition_csv(&self) -> String {
        format!("{},{},{},{}", self.sentence, csv_field(&self.voice), self.rate, self.snr_db)
    }
}

/// What the robot does with one recognition of a sentence meaning `meant` under `policy`, as the
/// dialogue replies ([`reply`]): `correct` or `wrong` (acted on at once), `confirmed` (the
/// meant intent asked about first), `caught` (another asked about: the person's "no" stops it),
/// `not understood` (by the recogniser, or too unsure to ask). Right and wrong compare what the
/// dialogue does ([`effect`]). `asked`: the sentence answers a question ([`answers_a_question`]).
fn outcome(policy: &ConfirmPolicy, got: &Intent, meant: &Intent, source: &UtteranceSource, asked: bool) -> &'static str {
    match reply_to_sentence(policy, got, source, meant, asked) {
        Reply::Acts(i) if same_act(&i, meant, asked) => "correct",
        Reply::Acts(_) => "wrong",
        Reply::Asks(i) if same_act(&i, meant, asked) => "confirmed",
        Reply::Asks(_) => "caught",
        Reply::NotUnderstood { .. } => "not understood",
    }
}

/// Whether the dialogue does the same on `a` as on `b`: said to the idle robot right after a
/// lesson (the set's take-backs), "no", "that's wrong", "undo that" and a "no, the X" answering
/// nothing all take the lesson back (`Dialogue::on_intent`); answering "What is this?", "this is
/// a X" is "a X"; anything else is its own act.
fn same_act(a: &Intent, b: &Intent, asked: bool) -> bool {
    effect(a, asked) == effect(b, asked)
}

/// What the dialogue does on `intent` (see [`same_act`]).
fn effect(intent: &Intent, asked: bool) -> Intent {
    match intent {
        Intent::No | Intent::Wrong | Intent::Undo | Intent::Instead { .. } if !asked => Intent::Undo,
        // Answering "What is this?" (the set's bare names), "this is a X" names it as "a X" does.
        Intent::ThisIs { label } if asked => Intent::Name { label: label.clone() },
        other => other.clone(),
    }
}

/// Whether a sentence meaning `meant` is said to answer a question the robot asked ("Did you
/// say ...?", "What is this?"), where a heard yes or no is judged as an answer; the commands,
/// "that's wrong" after a lesson among them, are said to the robot waiting idle.
fn answers_a_question(meant: &Intent) -> bool {
    hri_interaction::config::is_answer(meant)
}

/// What the robot does with one recognition, as the dialogue judges it (`ConfirmPolicy::judge`).
#[derive(Debug, Clone, PartialEq)]
enum Reply {
    /// Acted on at once.
    Acts(Intent),
    /// "Did you say ...?" first.
    Asks(Intent),
    /// "I didn't understand. Please say it again."; `noisy`: "... it is too noisy here".
    NotUnderstood { noisy: bool },
}

/// [`reply`] to a saying of a sentence meaning `meant`. Answering "What is this?" (a bare name,
/// "I don't know"), a yes or no heard is no answer to it: the robot asks for the name again
/// (`Dialogue::ask_answer`), and the person says it again.
fn reply_to_sentence(policy: &ConfirmPolicy, got: &Intent, source: &UtteranceSource, meant: &Intent, asked: bool) -> Reply {
    match reply(policy, got, source, asked) {
        Reply::Acts(Intent::Yes | Intent::No) if matches!(meant, Intent::Name { .. } | Intent::DontKnow) => Reply::NotUnderstood { noisy: false },
        r => r,
    }
}

fn reply(policy: &ConfirmPolicy, got: &Intent, source: &UtteranceSource, asked: bool) -> Reply {
    // With nothing asked, a bare name or "I don't know" is not understood, and a yes is "I did
    // not ask a question": nothing done, the person says it again.
    if matches!(got, Intent::NotUnderstood { .. }) || (!asked && matches!(got, Intent::Name { .. } | Intent::DontKnow)) {
        return Reply::NotUnderstood { noisy: policy.too_noisy(source) };
    }
    if !asked && *got == Intent::Yes {
        return Reply::NotUnderstood { noisy: false };
    }
    // "forget the X" is always asked about ("Shall I forget the X?"), sure or not.
    if !asked && matches!(got, Intent::Forget { .. }) {
        return Reply::Asks(got.clone());
    }
    // An unsure "stop" to the idle robot is asked about ("Did you say stop?"; the arm stopped anyway).
    if !asked && *got == Intent::Stop && !policy.is_sure(source, got, false) {
        return Reply::Asks(Intent::Stop);
    }
    let verdict = policy.judge(source, got, asked);
    // A "no", "that's wrong" or "no, the X" to the idle robot means the lesson just learned (the
    // set's take-backs): a bare "no", or any heard unsure or sure over loud noise, the dialogue
    // asks before taking it back.
    let take_back_heard = match verdict {
        Heard::Sure => policy.too_noisy(source) || *got == Intent::No,
        Heard::NotSure => true,
        Heard::Confirm => false,
    };
    if !asked && matches!(got, Intent::No | Intent::Wrong | Intent::Instead { .. }) && take_back_heard {
        return Reply::Asks(got.clone());
    }
    match verdict {
        Heard::Sure => Reply::Acts(got.clone()),
        // An unsure "no, the X" answering "Did you say ...?" is asked about in its turn.
        Heard::Confirm => Reply::Asks(got.clone()),
        Heard::NotSure if asked && matches!(got, Intent::Instead { .. }) => Reply::Asks(got.clone()),
        Heard::NotSure => Reply::NotUnderstood { noisy: policy.too_noisy(source) },
    }
}

/// The person's answer to "Did you say `asked`?" when they meant `meant`: "yes", "no, the X"
/// correcting the object of a fetch, a lesson or a name, or "no".
fn answer_to(asked: &Intent, meant: &Intent) -> String {
    if asked == meant {
        return "yes".into();
    }
    match (asked, meant) {
        (Intent::Bring { .. }, Intent::Bring { label }) | (Intent::ThisIs { .. }, Intent::ThisIs { label }) | (Intent::Name { .. }, Intent::Name { label }) => {
            format!("no, the {label}")
        }
        _ => "no".into(),
    }
}

/// What the robot does after asking "Did you say `asked`?" and hearing an answer.
#[derive(Debug, Clone, PartialEq)]
enum AfterAnswer {
    /// Acts on this: yes on `asked`, "no, the X" on X, a sure command heard instead of the
    /// answer replaces the question.
    Acts(Intent),
    /// "Sorry, I misheard. Please say it again." (a no; a new unsure command asked about is
    /// taken as one too).
    SayAgain,
    /// The answer not understood (or unsure, or "no, the X" naming the object asked about): "I
    /// didn't understand", the question stays; so it does after a "help", "undo" or "forget".
    AnswerAgain,
    /// An unsure "no, the X": "Did you say the X?" replaces the question.
    Reasks(Intent),
}

/// The object of a question about a fetch or a lesson.
fn object_of(question: &Intent) -> Option<&str> {
    match question {
        Intent::Bring { label } | Intent::ThisIs { label } | Intent::Name { label } => Some(label),
        _ => None,
    }
}

/// `question` about `label` instead ("no, the X" to "Did you say the Y?"); `None` for a question
/// with no object.
fn corrected(question: &Intent, label: &str) -> Option<Intent> {
    let label = label.to_owned();
    match question {
        Intent::Bring { .. } => Some(Intent::Bring { label }),
        Intent::ThisIs { .. } => Some(Intent::ThisIs { label }),
        Intent::Name { .. } => Some(Intent::Name { label }),
        _ => None,
    }
}

/// The dialogue's `heard_answer` for the answer's reply.
fn after_answer(asked: &Intent, answer: &Reply) -> AfterAnswer {
    let a = match answer {
        // "no, the X" naming the object asked about contradicts itself.
        Reply::Acts(Intent::Instead { label } | Intent::Name { label }) | Reply::Asks(Intent::Instead { label } | Intent::Name { label }) if object_of(asked) == Some(label.as_str()) => {
            return AfterAnswer::AnswerAgain
        }
        Reply::Acts(a) => a,
        Reply::Asks(Intent::Name { label } | Intent::Instead { label }) => return corrected(asked, label).map_or(AfterAnswer::AnswerAgain, AfterAnswer::Reasks),
        Reply::NotUnderstood { .. } => return AfterAnswer::AnswerAgain,
        Reply::Asks(_) => return AfterAnswer::SayAgain,
    };
    match a {
        Intent::Yes => AfterAnswer::Acts(asked.clone()),
        Intent::Instead { label } | Intent::Name { label } => corrected(asked, label).map_or(AfterAnswer::SayAgain, AfterAnswer::Acts),
        Intent::No | Intent::Wrong => AfterAnswer::SayAgain,
        Intent::DontKnow | Intent::NotUnderstood { .. } => AfterAnswer::AnswerAgain,
        // Said ("help") or refused as busy ("undo", "forget") while the question stays open.
        Intent::Help | Intent::Undo | Intent::Forget { .. } => AfterAnswer::AnswerAgain,
        command => AfterAnswer::Acts(command.clone()),
    }
}

/// How one sentence's exchange ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
enum Ending {
    /// The meant intent acted on (at once, after a yes or after "no, the X").
    Right,
    /// A wrong intent acted on without a question.
    WrongAtOnce,
    /// A wrong intent acted on after a question: a "no" heard as yes, a correction misheard.
    WrongAfterAnswer,
    /// Not understood or denied on every try: nothing done.
    GaveUp,
}

/// One sentence said to the robot until it acts or the person's tries run out.
#[derive(Debug, Clone, PartialEq)]
struct Exchange {
    /// Times the person said the sentence.
    tries: u32,
    /// "Did you say ...?" questions, and the person's answers to them.
    questions: u32,
    answers: u32,
    /// Replies "it is too noisy here".
    told_noisy: u32,
    /// Replies that ended with what the person can say (`help_after_misses` misses in a row),
    /// and whether that ended a "help" right.
    help_offered: u32,
    right_by_offer: bool,
    ending: Ending,
    acted: Option<Intent>,
    /// Every saying and answer in order, as heard and replied to.
    turns: Vec<Turn>,
}

/// One thing the person said in an exchange and the robot's reply to it.
#[derive(Debug, Clone, PartialEq)]
struct Turn {
    said: String,
    /// An answer to the robot's question (else the sentence itself).
    answer: bool,
    got: Intent,
    source: UtteranceSource,
    reply: Reply,
}

/// The exchange about `text` (meaning `meant`, said at `snr` dB, first heard as `first`): the
/// robot replies ([`reply`]); the person answers its questions ([`answer_to`]; again while the
/// answer is not understood) and says the sentence again when the robot did not understand it or
/// asked about the wrong thing, each up to `tries` times, `speak_up_db` louder after each "too
/// noisy". After `help_after` misses in a row (not understood, or a question denied) the
/// robot says what the person can say, which is what a "help" asks for (`InteractionConfig::
/// help_after_misses`; each exchange starts with none, where the dialogue counts on from the
/// last). `hear(text, snr, again)` is what the robot recognises of the person saying `text`
/// (`again`: the person has said it before in this exchange).
#[allow(clippy::too_many_arguments)]
fn exchange(
    policy: &ConfirmPolicy,
    text: &str,
    meant: &Intent,
    snr: f64,
    first: (Intent, UtteranceSource),
    tries: u32,
    speak_up_db: f64,
    help_after: u32,
    mut hear: impl FnMut(&str, f64, bool) -> Result<(Intent, UtteranceSource)>,
) -> Result<Exchange> {
    let asked = answers_a_question(meant);
    let tries = tries.max(1);
    let mut ex = Exchange { tries: 0, answers: 0, questions: 0, told_noisy: 0, help_offered: 0, right_by_offer: false, ending: Ending::GaveUp, acted: None, turns: Vec::new() };
    let mut misses = 0u32;
    let mut snr = snr;
    let mut heard = Some(first);
    let louder = |ex: &mut Exchange, reply: &Reply, snr: &mut f64| {
        if let Reply::NotUnderstood { noisy: true } = reply {
            ex.told_noisy += 1;
            *snr += speak_up_db;
        }
    };
    while ex.tries < tries {
        let (got, source) = match heard.take() {
            Some(h) => h,
            None => hear(text, snr, true)?,
        };
        ex.tries += 1;
        let r = reply_to_sentence(policy, &got, &source, meant, asked);
        louder(&mut ex, &r, &mut snr);
        ex.turns.push(Turn { said: text.to_owned(), answer: false, got, source, reply: r.clone() });
        let (acted, missed) = match r {
            Reply::Acts(i) => (Some((i, Ending::WrongAtOnce)), false),
            Reply::NotUnderstood { .. } => (None, true),
            Reply::Asks(mut question) => {
                ex.questions += 1;
                let answer_for = |q: &Intent| answer_to(&effect(q, asked), &effect(meant, asked));
                let mut answer = answer_for(&question);
                let mut then = AfterAnswer::AnswerAgain;
                for k in 0..tries {
                    let (a, a_source) = hear(&answer, snr, k > 0)?;
                    ex.answers += 1;
                    let r = reply(policy, &a, &a_source, true);
                    louder(&mut ex, &r, &mut snr);
                    then = after_answer(&question, &r);
                    ex.turns.push(Turn { said: answer.clone(), answer: true, got: a, source: a_source, reply: r });
                    match &then {
                        AfterAnswer::AnswerAgain => {}
                        AfterAnswer::Reasks(q) => {
                            // A new question, within the same answers.
                            question = q.clone();
                            ex.questions += 1;
                            answer = answer_for(&question);
                        }
                        AfterAnswer::Acts(_) | AfterAnswer::SayAgain => break,
                    }
                }
                match then {
                    AfterAnswer::Acts(i) => (Some((i, Ending::WrongAfterAnswer)), false),
                    AfterAnswer::SayAgain => (None, true),
                    // No answer understood: the question times out, nothing done.
                    AfterAnswer::AnswerAgain | AfterAnswer::Reasks(_) => (None, false),
                }
            }
        };
        if let Some((i, wrong)) = acted {
            ex.ending = if same_act(&i, meant, asked) { Ending::Right } else { wrong };
            ex.acted = Some(i);
            break;
        }
        // A miss to the idle robot (an answer's is said while its question waits, and not counted).
        if missed && !asked && help_after > 0 {
            misses += 1;
            if misses >= help_after {
                misses = 0;
                ex.help_offered += 1;
                if effect(meant, asked) == Intent::Help {
                    ex.ending = Ending::Right;
                    ex.acted = Some(Intent::Help);
                    ex.right_by_offer = true;
                    break;
                }
            }
        }
    }
    Ok(ex)
}

/// Exchanges of one condition or of all.
#[derive(Debug, Clone, Default, Serialize)]
struct ExchangeCounts {
    n: usize,
    right: usize,
    /// Right on the first saying (at once or after a question).
    right_first_try: usize,
    wrong_at_once: usize,
    wrong_after_answer: usize,
    gave_up: usize,
    /// The person's sayings and answers, all exchanges.
    person_turns: usize,
    questions: usize,
    told_noisy: usize,
    /// Replies with what the person can say after misses in a row, and the exchanges of a
    /// "help" that ended right by one.
    help_offered: usize,
    help_right_by_offer: usize,
}

impl ExchangeCounts {
    fn add(&mut self, e: &Exchange) {
        self.n += 1;
        match e.ending {
            Ending::Right => self.right += 1,
            Ending::WrongAtOnce => self.wrong_at_once += 1,
            Ending::WrongAfterAnswer => self.wrong_after_answer += 1,
            Ending::GaveUp => self.gave_up += 1,
        }
        self.right_first_try += usize::from(e.ending == Ending::Right && e.tries == 1);
        self.person_turns += (e.tries + e.answers) as usize;
        self.questions += e.questions as usize;
        self.told_noisy += e.told_noisy as usize;
        self.help_offered += e.help_offered as usize;
        self.help_right_by_offer += usize::from(e.right_by_offer);
    }

    fn right_share(&self) -> f64 {
        self.right as f64 / self.n.max(1) as f64
    }
}

/// Counts of one condition or of all.
#[derive(Debug, Clone, Default, Serialize)]
struct Counts {
    n: usize,
    correct: usize,
    confirmed: usize,
    caught: usize,
    wrong: usize,
    not_understood: usize,
}

impl Counts {
    fn add(&mut self, outcome: &str) {
        self.n += 1;
        match outcome {
            "correct" => self.correct += 1,
            "confirmed" => self.confirmed += 1,
            "caught" => self.caught += 1,
            "wrong" => self.wrong += 1,
            _ => self.not_understood += 1,
        }
    }

    /// Share of recognitions that end in the right intent, at once or after a "yes".
    fn accuracy_after_confirmation(&self) -> f64 {
        (self.correct + self.confirmed) as f64 / self.n.max(1) as f64
    }

    /// Of the intents the robot acts on (at once or after a "yes"), the share that are right.
    fn acted_precision(&self) -> f64 {
        let acted = self.correct + self.confirmed + self.wrong;
        if acted == 0 {
            1.0
        } else {
            (self.correct + self.confirmed) as f64 / acted as f64
        }
    }
}

/// With `--adapt`: one voice's adaptation in one room and its margin scale (`--margin-calibration`).
#[derive(Debug, Serialize)]
struct RoomAdapted {
    #[serde(flatten)]
    report: AdaptReport,
    margin_scale: Option<f32>,
}

/// A margin scale as the summary's tables show it ("-": not calibrated).
fn scale_cell(scale: Option<f32>) -> String {
    scale.map_or("-".into(), |m| format!("{m:.2}"))
}

/// The SNR estimates and noisy answers of one added-noise level.
#[derive(Debug, Clone, Default, Serialize)]
struct NoiseTally {
    median_snr_est: Option<f32>,
    not_understood: usize,
    told_too_noisy: usize,
}

/// The policy's outcomes with other thresholds.
#[derive(Debug, Clone, Serialize)]
struct Sweep {
    min_confidence: f32,
    /// `None`: the margin is not checked.
    min_margin: Option<f32>,
    counts: Counts,
}

#[derive(Debug, Serialize)]
struct Summary {
    seed: u64,
    /// The recogniser's settings.
    recognizer: RecognizerConfig,
    sentences: usize,
    recognitions: usize,
    policy: ConfirmPolicy,
    /// The recogniser alone (correct, wrong, not understood; nothing confirmed).
    recogniser: Counts,
    /// With the confirmation policy.
    all: Counts,
    accuracy_after_confirmation: f64,
    acted_precision: f64,
    confident_wrong_rate: f64,
    by_condition: BTreeMap<String, Counts>,
    /// Each sentence's whole exchange: answers to the robot's questions and up to `tries`
    /// sayings (`speak_up_db` louder after "too noisy"), all recognised.
    tries: u32,
    speak_up_db: f64,
    exchanges: ExchangeCounts,
    exchanges_by_noise: BTreeMap<String, ExchangeCounts>,
    /// Per added-noise level: the speech actor's SNR estimate and how many of the recognitions
    /// not understood the robot would answer with "it is too noisy here".
    noise: BTreeMap<String, NoiseTally>,
    sweep: Vec<Sweep>,
    /// With `--adapt`: each voice's and noise level's transform and what it was estimated on.
    adapt_sentences: usize,
    adapted: BTreeMap<String, RoomAdapted>,
    /// With `--self-adapt`: per voice, what the dialogue accepted and the model made of it.
    self_adapt_sentences: usize,
    self_adapted: BTreeMap<String, SelfEnrollment>,
    wall_s: f64,
}

fn name(i: &Intent) -> String {
    match i {
        Intent::Bring { label } => format!("bring {label}"),
        Intent::ThisIs { label } => format!("this is {label}"),
        Intent::Forget { label } => format!("forget {label}"),
        Intent::Instead { label } => format!("instead {label}"),
        Intent::Name { label } => format!("name {label}"),
        Intent::DontKnow => "don't know".into(),
        Intent::NotUnderstood { .. } => "not understood".into(),
        other => format!("{other:?}").to_lowercase(),
    }
}

/// `text` in the voice of `cfg`, synthesised once per voice and rate (`cache`).
fn synthesize(cfg: &hri_tts::VoiceConfig, voice: &str, text: &str, cache: &mut HashMap<String, Pcm>) -> Result<Pcm> {
    if let Some(p) = cache.get(text) {
        return Ok(p.clone());
    }
    let s = hri_tts::synthesize(cfg, text).with_context(|| format!("{voice} saying {text:?} (is the voice installed?)"))?;
    let pcm = Pcm { sample_rate: s.audio.sample_rate, samples: s.audio.samples };
    cache.insert(text.to_owned(), pcm.clone());
    Ok(pcm)
}

/// The simulated person: one voice at one rate, saying a sentence again `repeat_rate` as fast;
/// each saying synthesised once.
struct Speaker<'v> {
    voice: &'v str,
    first: (hri_tts::VoiceConfig, HashMap<String, Pcm>),
    again: (hri_tts::VoiceConfig, HashMap<String, Pcm>),
}

impl<'v> Speaker<'v> {
    fn new(voice: &'v str, rate: f32, repeat_rate: f32) -> Result<Self> {
        Ok(Self { voice, first: (voice_config(voice, rate)?, HashMap::new()), again: (voice_config(voice, rate * repeat_rate)?, HashMap::new()) })
    }

    /// `text` said (`again`: said before in this exchange, more slowly), without noise.
    fn say(&mut self, text: &str, again: bool) -> Result<Pcm> {
        let (cfg, cache) = if again { &mut self.again } else { &mut self.first };
        synthesize(cfg, self.voice, text, cache)
    }

    /// What `rec` hears of `text` said in a room at `snr` dB: [`exchange`]'s `hear`.
    fn heard(&mut self, rec: &mut Recognizer, rng: &mut ChaCha8Rng, text: &str, snr: f64, again: bool) -> Result<(Intent, UtteranceSource)> {
        let clean = self.say(text, again)?;
        let (r, source) = recognise(rec, &with_noise(&clean, snr, rng), text)?;
        Ok((r.intent(), source))
    }
}

fn voice_config(voice: &str, rate: f32) -> Result<hri_tts::VoiceConfig> {
    let mut v = hri_tts::VoiceConfig { fallback: false, rate, sample_rate: 16_000, ..Default::default() };
    match voice.split_once(':') {
        Some(("festival", n)) => {
            v.engine = hri_tts::Engine::Festival;
            v.festival_voice = Some(n.to_owned());
        }
        Some(("espeak", n)) => {
            v.engine = hri_tts::Engine::EspeakNg;
            v.espeak_voice = n.to_owned();
        }
        _ => bail!("voice {voice:?}: write festival:NAME or espeak:NAME"),
    }
    Ok(v)
}

/// The recogniser's settings: the file of `--recognizer-config` (or the defaults), then the
/// options given on the command line (all of them when there is no file).
fn recognizer_config(args: &SpeechArgs) -> Result<RecognizerConfig> {
    let mut rcfg = RecognizerConfig::default();
    if let Some(path) = &args.recognizer_config {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let value: toml::Value = toml::from_str(&text).with_context(|| format!("{} is not TOML", path.display()))?;
        rcfg = if value.get("actors").is_some() {
            // A role file, read as `hri run` reads it (every table checked).
            let role: crate::roles::RoleConfig = value.try_into().with_context(|| format!("{}: not a role config", path.display()))?;
            role.actors.speech.recognizer
        } else {
            value.try_into().with_context(|| format!("{}: not a recognizer table", path.display()))?
        };
    }
    let d = &mut rcfg.denoise;
    d.enabled = args.denoise.unwrap_or(d.enabled);
    d.over_subtraction = args.denoise_over_subtraction.unwrap_or(d.over_subtraction);
    d.method = args.denoise_method.unwrap_or(d.method);
    d.floor = args.denoise_floor.unwrap_or(d.floor);
    d.smoothing = args.denoise_smoothing.unwrap_or(d.smoothing);
    rcfg.voiced_above_floor_db = args.voiced_above_floor_db.unwrap_or(rcfg.voiced_above_floor_db);
    for o in &args.decoder_options {
        let Some((k, v)) = o.split_once('=') else { bail!("--decoder-option {o:?}: write FLAG=VALUE, e.g. -beam=1e-60") };
        rcfg.decoder.options.insert(k.to_owned(), v.to_owned());
    }
    Ok(rcfg)
}

/// The sentences `--adapt` adapts to for `voice`, per noise level (a room): other sentences than
/// the test's (their own seed), said at every rate, with their own noise.
fn enrollment(args: &SpeechArgs, voice: &str, labels: &[String]) -> Result<Vec<Vec<(Pcm, String)>>> {
    let seed = args.seed ^ 0x00AD_A917;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = vec![Vec::new(); args.snr_db.len()];
    for &rate in &args.rates {
        let cfg = voice_config(voice, rate)?;
        let mut cache = HashMap::new();
        for (text, _) in sentences(args.adapt, labels, seed) {
            let clean = synthesize(&cfg, voice, &text, &mut cache)?;
            for (level, &snr) in out.iter_mut().zip(&args.snr_db) {
                level.push((with_noise(&clean, snr, &mut rng), text.clone()));
            }
        }
    }
    Ok(out)
}

/// What `rec` makes of `pcm` (`text` said), and how it was heard.
fn recognise(rec: &mut Recognizer, pcm: &Pcm, text: &str) -> Result<(Recognition, UtteranceSource)> {
    let r = rec.recognize(pcm).with_context(|| format!("recognising {text:?}"))?;
    let (_, confidence, margin) = r.scores();
    Ok((r, UtteranceSource::Speech { confidence, margin, snr_db: snr_db(&pcm.samples, pcm.sample_rate) }))
}

/// What `--self-adapt` gave `hri adapt` for one voice.
#[derive(Debug, Clone, Serialize)]
struct SelfEnrollment {
    /// First sayings heard, and those the robot acted on as heard.
    offered: usize,
    accepted: usize,
    /// Of the accepted, acted on wrong and taken back by the person (`--take-back`): dropped.
    taken_back: usize,
    /// The adapted model's margin scale (`--margin-calibration`), and the seconds it took.
    margin_scale: Option<f32>,
    margin_scale_s: f64,
    /// Adaptations during the enrollment (`--self-adapt-every`), whose models heard what followed.
    interim_adaptations: usize,
    /// Of the rest (kept), heard with other words than were said, and acted on as another intent
    /// than was meant (their wrong words went into the adaptation).
    misheard_words: usize,
    wrong_intent: usize,
    report: Option<AdaptReport>,
    #[serde(skip)]
    utterances: Vec<(Pcm, String)>,
}

/// Whether the robot acted on the first saying of `ex` as it was heard (at once or after a
/// yes; a sure wrong one too, which the robot cannot tell): the sayings a dialogue can adapt to.
fn acted_as_heard(ex: &Exchange, asked: bool) -> bool {
    match (ex.turns.first(), &ex.acted) {
        (Some(t), Some(a)) => same_act(a, &t.got, asked),
        _ => false,
    }
}

/// The adaptation `--self-adapt` makes of `heard` from the shipped model `rec` (as the speech
/// actor's `self_adapt` does), into `work`.
fn self_adaptation(args: &SpeechArgs, rec: &mut Recognizer, rcfg: &RecognizerConfig, heard: &[(Pcm, String)], work: &Path) -> Result<Adapted> {
    let acfg = AdaptConfig { map: args.adapt_map && heard.len() >= args.map_after, ..AdaptConfig::default() };
    adapt_and_load(rec, rcfg, heard, work, &acfg, args.margin_calibration).with_context(|| format!("adapting to {} utterances in {}", heard.len(), work.display()))
}

/// `--self-adapt`: other sentences than the test's and `--adapt`'s (their own seed), said in
/// every room at every rate through their whole exchanges, heard by the shipped model `rec`
/// and, after each `--self-adapt-every` kept, by the model adapted to those kept so far (in
/// `work/live-<n>`, the last one left); each first saying acted on as heard is kept with the
/// words heard.
fn dialogue_enrollment(args: &SpeechArgs, policy: &ConfirmPolicy, voice: &str, labels: &[String], rec: &mut Recognizer, rcfg: &RecognizerConfig, work: &Path) -> Result<SelfEnrollment> {
    let seed = args.seed ^ 0x05E1_FADA;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = SelfEnrollment { offered: 0, accepted: 0, taken_back: 0, margin_scale: None, margin_scale_s: 0.0, interim_adaptations: 0, misheard_words: 0, wrong_intent: 0, report: None, utterances: Vec::new() };
    let mut live: Option<Recognizer> = None;
    let mut since = 0;
    for &rate in &args.rates {
        let mut person = Speaker::new(voice, rate, args.repeat_rate)?;
        for (text, meant) in sentences(args.self_adapt, labels, seed) {
            let clean = person.say(&text, false)?;
            for &snr in &args.snr_db {
                if args.self_adapt_every > 0 && since >= args.self_adapt_every {
                    since = 0;
                    out.interim_adaptations += 1;
                    let live_dir = |n: usize| work.join(format!("live-{n}"));
                    live = Some(self_adaptation(args, rec, rcfg, &out.utterances, &live_dir(out.interim_adaptations))?.recognizer);
                    // The model it replaced is dropped: its folder (about 25 MB) goes too.
                    if out.interim_adaptations > 1 {
                        let old = live_dir(out.interim_adaptations - 1);
                        if let Err(e) = std::fs::remove_dir_all(&old) {
                            eprintln!("could not remove {}: {e}", old.display());
                        }
                    }
                }
                let rec = live.as_mut().unwrap_or(&mut *rec);
                let pcm = with_noise(&clean, snr, &mut rng);
                let (r, source) = recognise(rec, &pcm, &text)?;
                let heard = r.scores().0.to_owned();
                let got = r.intent();
                out.offered += 1;
                let mut hear = |t: &str, snr, again| person.heard(rec, &mut rng, t, snr, again);
                let ex = exchange(policy, &text, &meant, snr, (got.clone(), source), args.tries, args.speak_up_db, args.help_after_misses, &mut hear)?;
                if !acted_as_heard(&ex, answers_a_question(&meant)) || heard.is_empty() {
                    continue;
                }
                out.accepted += 1;
                let wrong = ex.ending != Ending::Right;
                // The person takes a wrong act back ("that's wrong"); the dialogue then tells the
                // speech actor (`HeardWrong`), which drops the utterance.
                if wrong && args.take_back {
                    let first = hear(TAKE_BACK, snr, false)?;
                    let back = exchange(policy, TAKE_BACK, &Intent::Wrong, snr, first, args.tries, args.speak_up_db, args.help_after_misses, &mut hear)?;
                    if back.ending == Ending::Right {
                        out.taken_back += 1;
                        continue;
                    }
                }
                out.misheard_words += usize::from(transcript_words(&heard) != transcript_words(&text));
                out.wrong_intent += usize::from(wrong);
                out.utterances.push((pcm, heard));
                since += 1;
            }
        }
    }
    Ok(out)
}

pub fn run(args: &SpeechArgs) -> Result<()> {
    if args.n == 0 || args.voices.is_empty() || args.rates.is_empty() || args.snr_db.is_empty() {
        bail!("--n, --voices, --rates and --snr-db need at least one value each");
    }
    if args.adapt > 0 && args.self_adapt > 0 {
        bail!("--adapt and --self-adapt are two ways to adapt: give one");
    }
    let started = Instant::now();
    let policy = ConfirmPolicy {
        min_confidence: args.min_confidence,
        min_margin: (args.min_margin > -1e4).then_some(args.min_margin),
        answer_min_confidence: args.answer_min_confidence,
        answer_min_margin: (args.answer_min_margin > -1e4).then_some(args.answer_min_margin),
        noisy_no_min_confidence: (args.noisy_no_min_confidence > 0.0).then_some(args.noisy_no_min_confidence),
        yes_min_confidence: args.yes_min_confidence,
        yes_min_margin: (args.yes_min_margin > -1e4).then_some(args.yes_min_margin),
        confirm_noisy_requests: args.confirm_noisy_requests,
        ..ConfirmPolicy::default()
    };
    let labels = crate::home::voice_labels().map_err(anyhow::Error::msg)?;
    let rcfg = recognizer_config(args)?;
    let mut rec = Recognizer::new(&rcfg, &labels).context("starting PocketSphinx")?;
    let said = sentences(args.n, &labels, args.seed);
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let total = said.len() * args.voices.len() * args.rates.len() * args.snr_db.len();
    let bar = indicatif::ProgressBar::new(total as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} recognitions, {elapsed} (eta {eta}) {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let audio_dir = args.out.join("audio");
    let mut transcripts = String::new();
    if args.write_audio {
        std::fs::create_dir_all(&audio_dir).with_context(|| format!("creating {}", audio_dir.display()))?;
    }
    let mut rows = Vec::with_capacity(total);
    let mut exchanges: Vec<(usize, Exchange)> = Vec::with_capacity(total);
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed ^ 0x0015_E5EE);
    // The answers and repeats get noise of their own, so the first sayings are those of `--tries 1`.
    let mut rng_more = ChaCha8Rng::seed_from_u64(args.seed ^ 0x7E9E_A7ED);
    let mut adapted = BTreeMap::new();
    let mut self_adapted = BTreeMap::new();
    for voice in &args.voices {
        // With --adapt, one recogniser per noise level, adapted to this voice in that room.
        let mut adapted_recs = Vec::new();
        if args.adapt > 0 {
            for (enrolled, snr) in enrollment(args, voice, &labels)?.into_iter().zip(&args.snr_db) {
                let key = format!("{voice} at {snr} dB");
                bar.set_message(format!("adapting to {key}"));
                let work = args.out.join("adapt").join(format!("{}-{snr}", voice.replace([':', '/'], "_")));
                let acfg = AdaptConfig { map: args.adapt_map, ..AdaptConfig::default() };
                let a = adapt_and_load(&mut rec, &rcfg, &enrolled, &work, &acfg, args.margin_calibration).with_context(|| format!("adapting to {key}"))?;
                adapted_recs.push(a.recognizer);
                adapted.insert(key, RoomAdapted { report: a.report, margin_scale: a.margin_scale });
            }
        }
        if args.self_adapt > 0 {
            bar.set_message(format!("{voice}: the dialogue's own enrollment"));
            let work = args.out.join("self-adapt").join(voice.replace([':', '/'], "_"));
            let mut got = dialogue_enrollment(args, &policy, voice, &labels, &mut rec, &rcfg, &work)?;
            bar.set_message(format!("adapting to {voice} from the dialogue"));
            let adapted = self_adaptation(args, &mut rec, &rcfg, &got.utterances, &work.join("final"))?;
            (got.margin_scale, got.margin_scale_s) = (adapted.margin_scale, adapted.margin_scale_s);
            got.utterances.clear();
            adapted_recs.push(adapted.recognizer);
            got.report = Some(adapted.report);
            self_adapted.insert(voice.clone(), got);
        }
        for &rate in &args.rates {
            bar.set_message(format!("{voice} at {rate}"));
            let mut person = Speaker::new(voice, rate, args.repeat_rate)?;
            for (i, (text, expected)) in said.iter().enumerate() {
                let clean = person.say(text, false)?;
                for (level, &snr) in args.snr_db.iter().enumerate() {
                    // One model per room (--adapt) or one for every room (--self-adapt).
                    let rec = match adapted_recs.len() {
                        1 => &mut adapted_recs[0],
                        _ => adapted_recs.get_mut(level).unwrap_or(&mut rec),
                    };
                    let pcm = with_noise(&clean, snr, &mut rng);
                    let (r, source) = recognise(rec, &pcm, text)?;
                    if args.write_audio {
                        let wav = pcm.to_wav();
                        let path = audio_dir.join(format!("{:05}.wav", rows.len()));
                        std::fs::write(&path, wav).with_context(|| format!("writing {}", path.display()))?;
                        transcripts.push_str(&format!("{:05}\t{voice}\t{rate}\t{snr}\t{text}\n", rows.len()));
                    }
                    let snr_est = match source {
                        UtteranceSource::Speech { snr_db, .. } => snr_db,
                        UtteranceSource::Typed | UtteranceSource::Simulated => None,
                    };
                    let (heard, confidence, margin) = r.scores();
                    let heard = heard.to_owned();
                    let (frames, word_frames) = match &r {
                        Recognition::Heard { frames, word_frames, .. } => (*frames, *word_frames),
                        _ => (0, 0),
                    };
                    let got = r.intent();
                    let verdict = if got == *expected {
                        "correct"
                    } else if matches!(got, Intent::NotUnderstood { .. }) {
                        "not understood"
                    } else {
                        "wrong"
                    };
                    let asked = answers_a_question(expected);
                    let outcome = outcome(&policy, &got, expected, &source, asked);
                    let first = (got.clone(), source);
                    let ex = exchange(&policy, text, expected, snr, first, args.tries, args.speak_up_db, args.help_after_misses, |t, snr, again| {
                        person.heard(rec, &mut rng_more, t, snr, again)
                    })?;
                    exchanges.push((rows.len(), ex));
                    rows.push(Row { sentence: i, voice: voice.clone(), rate, snr_db: snr, text: text.clone(), expected: name(expected), heard, intent: name(&got), confidence, margin, snr_est, frames, word_frames, verdict, outcome, got, meant: expected.clone(), asked });
                    bar.inc(1);
                }
            }
        }
    }
    bar.finish_and_clear();
    if args.write_audio {
        write_atomic(&audio_dir.join("transcripts.tsv"), transcripts.as_bytes())?;
    }

    let mut csv = String::from("sentence,voice,rate,snr_db,text,expected,heard,intent,confidence,margin,snr_est,frames,word_frames,verdict,outcome\n");
    for r in &rows {
        csv.push_str(&format!(
            "{},{},{},{},{},{:.3},{},{},{},{},{},{}\n",
            r.condition_csv(),
            csv_field(&r.text),
            csv_field(&r.expected),
            csv_field(&r.heard),
            csv_field(&r.intent),
            r.confidence,
            r.margin.map(|m| format!("{m:.3}")).unwrap_or_default(),
            r.snr_est.map(|m| format!("{m:.1}")).unwrap_or_default(),
            r.frames,
            r.word_frames,
            r.verdict,
            r.outcome
        ));
    }
    write_atomic(&args.out.join("utterances.csv"), csv.as_bytes())?;
    let mut all = Counts::default();
    let mut recogniser = Counts::default();
    let mut by_condition: BTreeMap<String, Counts> = BTreeMap::new();
    for r in &rows {
        all.add(r.outcome);
        recogniser.add(r.verdict);
        by_condition.entry(format!("{} rate {} snr {} dB", r.voice, r.rate, r.snr_db)).or_default().add(r.outcome);
    }
    let mut sweep = Vec::new();
    for min_confidence in [0.0f32, 0.5, 0.7, 0.8, 0.9, 0.95] {
        for min_margin in [None, Some(0.0f32), Some(1.0), Some(2.0), Some(3.0), Some(4.0), Some(5.0)] {
            let p = ConfirmPolicy { min_confidence, min_margin, ..policy };
            let mut counts = Counts::default();
            for r in &rows {
                let source = UtteranceSource::Speech { confidence: r.confidence, margin: r.margin, snr_db: r.snr_est };
                counts.add(outcome(&p, &r.got, &r.meant, &source, r.asked));
            }
            sweep.push(Sweep { min_confidence, min_margin, counts });
        }
    }
    let mut noise: BTreeMap<String, NoiseTally> = BTreeMap::new();
    let mut estimates: BTreeMap<String, Vec<f32>> = BTreeMap::new();
    for r in &rows {
        let level = format!("{} dB", r.snr_db);
        estimates.entry(level.clone()).or_default().extend(r.snr_est);
        let t = noise.entry(level).or_default();
        if r.outcome == "not understood" {
            t.not_understood += 1;
            t.told_too_noisy += usize::from(policy.too_noisy(&UtteranceSource::Speech { confidence: r.confidence, margin: r.margin, snr_db: r.snr_est }));
        }
    }
    for (level, mut e) in estimates {
        e.sort_by(f32::total_cmp);
        noise.entry(level).or_default().median_snr_est = e.get(e.len() / 2).copied();
    }
    let mut ex_csv = String::from("sentence,voice,rate,snr_db,text,expected,tries,questions,answers,told_noisy,help_offered,ending,acted\n");
    let mut all_ex = ExchangeCounts::default();
    let mut exchanges_by_noise: BTreeMap<String, ExchangeCounts> = BTreeMap::new();
    for (row, e) in &exchanges {
        let r = &rows[*row];
        all_ex.add(e);
        exchanges_by_noise.entry(format!("{} dB", r.snr_db)).or_default().add(e);
        let ending = serde_json::to_value(e.ending)?.as_str().unwrap_or_default().to_owned();
        ex_csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{}\n",
            r.condition_csv(),
            csv_field(&r.text),
            csv_field(&r.expected),
            e.tries,
            e.questions,
            e.answers,
            e.told_noisy,
            e.help_offered,
            ending,
            csv_field(&e.acted.as_ref().map(name).unwrap_or_default())
        ));
    }
    write_atomic(&args.out.join("exchanges.csv"), ex_csv.as_bytes())?;
    let mut turns_csv = String::from("sentence,voice,rate,snr_db,turn,said,answer,heard,confidence,margin,snr_est,reply\n");
    for (row, e) in &exchanges {
        let r = &rows[*row];
        for (k, t) in e.turns.iter().enumerate() {
            let (confidence, margin, snr_est) = match t.source {
                UtteranceSource::Speech { confidence, margin, snr_db } => (confidence, margin, snr_db),
                UtteranceSource::Typed | UtteranceSource::Simulated => (1.0, None, None),
            };
            let reply = match &t.reply {
                Reply::Acts(i) => format!("acts: {}", name(i)),
                Reply::Asks(i) => format!("asks: {}", name(i)),
                Reply::NotUnderstood { noisy: true } => "not understood, too noisy".into(),
                Reply::NotUnderstood { noisy: false } => "not understood".into(),
            };
            turns_csv.push_str(&format!(
                "{},{k},{},{},{},{confidence:.3},{},{},{}\n",
                r.condition_csv(),
                csv_field(&t.said),
                t.answer,
                csv_field(&name(&t.got)),
                margin.map(|m| format!("{m:.3}")).unwrap_or_default(),
                snr_est.map(|m| format!("{m:.1}")).unwrap_or_default(),
                csv_field(&reply)
            ));
        }
    }
    write_atomic(&args.out.join("turns.csv"), turns_csv.as_bytes())?;
    let n = rows.len().max(1) as f64;
    let summary = Summary {
        seed: args.seed,
        recognizer: rcfg.clone(),
        sentences: said.len(),
        recognitions: rows.len(),
        policy,
        accuracy_after_confirmation: all.accuracy_after_confirmation(),
        acted_precision: all.acted_precision(),
        confident_wrong_rate: all.wrong as f64 / n,
        recogniser,
        all,
        by_condition,
        tries: args.tries,
        speak_up_db: args.speak_up_db,
        exchanges: all_ex,
        exchanges_by_noise,
        noise,
        sweep,
        adapt_sentences: args.adapt,
        adapted,
        self_adapt_sentences: args.self_adapt,
        self_adapted,
        wall_s: started.elapsed().as_secs_f64(),
    };
    write_atomic(&args.out.join("summary.json"), serde_json::to_string_pretty(&summary)?.as_bytes())?;
    let margin = policy.min_margin.map_or("off".to_owned(), |m| format!("{m}"));
    let mut md = format!(
        "# hri bench speech --n {} --seed {}\n\nRecogniser: denoise {} ({}, over-subtraction {}, floor {}, smoothing {}), voiced above floor {} dB, decoder options {:?}.\n\n{} recognitions of {} sentences. The recogniser alone: {} right, {} wrong, {} not understood.\n\n\
         Confirming recognitions under confidence {} or margin {} first: {} acted on at once and right, {} wrong intents acted on at once ({:.1}%), \
         {} confirmed and right, {} wrong ones caught by the question, {} not understood. Right intent after confirmation {:.1}%; \
         of the intents acted on, {:.1}% right. Wall time {:.0} s.\n\n\
         | condition | n | right at once | wrong at once | confirmed | caught | not understood |\n|---|---|---|---|---|---|---|\n",
        args.n,
        args.seed,
        rcfg.denoise.enabled,
        rcfg.denoise.method,
        rcfg.denoise.over_subtraction,
        rcfg.denoise.floor,
        rcfg.denoise.smoothing,
        rcfg.voiced_above_floor_db,
        rcfg.decoder.options,
        summary.recognitions,
        summary.sentences,
        summary.recogniser.correct,
        summary.recogniser.wrong,
        summary.recogniser.not_understood,
        policy.min_confidence,
        margin,
        summary.all.correct,
        summary.all.wrong,
        100.0 * summary.confident_wrong_rate,
        summary.all.confirmed,
        summary.all.caught,
        summary.all.not_understood,
        100.0 * summary.accuracy_after_confirmation,
        100.0 * summary.acted_precision,
        summary.wall_s
    );
    for (c, k) in &summary.by_condition {
        md.push_str(&format!("| {c} | {} | {} | {} | {} | {} | {} |\n", k.n, k.correct, k.wrong, k.confirmed, k.caught, k.not_understood));
    }
    let x = &summary.exchanges;
    md.push_str(&format!(
        "\nWhole exchanges (the person answers each question, \"yes\", \"no\" or \"no, the X\", and says the sentence again when not understood or denied, \
         at most {} times, {} dB louder after \"too noisy\"; every saying and answer recognised): {} of {} right ({:.1}%; {} on the first saying), \
         {} wrong acted on at once, {} wrong acted on after an answer, {} given up with nothing done; {:.2} turns of the person and {:.2} questions per sentence; \
         {} replies said what the person can say after misses in a row ({} \"help\" right by one).\n\n\
         | added noise | n | right | right first saying | wrong at once | wrong after an answer | given up | person's turns | questions | told too noisy |\n|---|---|---|---|---|---|---|---|---|---|\n",
        summary.tries,
        summary.speak_up_db,
        x.right,
        x.n,
        100.0 * x.right_share(),
        x.right_first_try,
        x.wrong_at_once,
        x.wrong_after_answer,
        x.gave_up,
        x.person_turns as f64 / x.n.max(1) as f64,
        x.questions as f64 / x.n.max(1) as f64,
        x.help_offered,
        x.help_right_by_offer
    ));
    for (level, k) in &summary.exchanges_by_noise {
        md.push_str(&format!(
            "| {level} | {} | {} ({:.1}%) | {} | {} | {} | {} | {} | {} | {} |\n",
            k.n,
            k.right,
            100.0 * k.right_share(),
            k.right_first_try,
            k.wrong_at_once,
            k.wrong_after_answer,
            k.gave_up,
            k.person_turns,
            k.questions,
            k.told_noisy
        ));
    }
    md.push_str(&format!("\nNot understood and answered \"it is too noisy here\" (estimated SNR under {}):\n\n| added noise | median estimated SNR | not understood | told too noisy |\n|---|---|---|---|\n", policy.noisy_below_db.map_or("off".to_owned(), |d| format!("{d} dB"))));
    for (level, t) in &summary.noise {
        md.push_str(&format!("| {level} | {} | {} | {} |\n", t.median_snr_est.map_or("-".to_owned(), |s| format!("{s:.1} dB")), t.not_understood, t.told_too_noisy));
    }
    md.push_str(
        "\nOther thresholds on the same recognitions:\n\n| min confidence | min margin | wrong at once | questions asked | right at once | right after confirmation | acted on right |\n|---|---|---|---|---|---|---|\n",
    );
    for s in &summary.sweep {
        let k = &s.counts;
        md.push_str(&format!(
            "| {:.2} | {} | {} | {} | {} | {:.1}% | {:.1}% |\n",
            s.min_confidence,
            s.min_margin.map_or("off".to_owned(), |m| format!("{m:.1}")),
            k.wrong,
            k.confirmed + k.caught,
            k.correct,
            100.0 * k.accuracy_after_confirmation(),
            100.0 * k.acted_precision()
        ));
    }
    if !summary.adapted.is_empty() {
        md.push_str(&format!("\nAdapted to each voice first (`--adapt {}`: as many other sentences at each rate, one MLLR transform per voice and noise level, {}):\n\n| voice and noise | utterances | aligned | audio s | transform | margin scale |\n|---|---|---|---|---|---|\n", args.adapt, if args.adapt_map { "then the means MAP re-estimated" } else { "the transform alone" }));
        for (voice, RoomAdapted { report: r, margin_scale }) in &summary.adapted {
            md.push_str(&format!("| {voice} | {} | {} | {:.0} | {} | {} |\n", r.utterances, r.aligned, r.audio_s, r.transform.display(), scale_cell(*margin_scale)));
        }
    }
    if !summary.self_adapted.is_empty() {
        md.push_str(&format!("\nAdapted to each voice from the dialogue first (`--self-adapt {}`: as many other sentences at each rate in every room through their exchanges, the first sayings acted on as heard, with the words heard, heard by a model adapted again after every {} kept (0: by the shipped one throughout); then one model per voice, the transform, and the means MAP re-estimated from {} accepted):\n\n| voice | first sayings | acted on as heard | taken back | kept, heard with other words | kept, a wrong intent | adapted during it | aligned | audio s | MAP | margin scale |\n|---|---|---|---|---|---|---|---|---|---|---|\n", args.self_adapt, args.self_adapt_every, if args.adapt_map { args.map_after.to_string() } else { "no number of".into() }));
        for (voice, e) in &summary.self_adapted {
            let r = e.report.as_ref();
            md.push_str(&format!("| {voice} | {} | {} | {} | {} | {} | {} | {} | {:.0} | {} | {} |\n", e.offered, e.accepted, e.taken_back, e.misheard_words, e.wrong_intent, e.interim_adaptations, r.map_or(0, |r| r.aligned), r.map_or(0.0, |r| r.audio_s), if r.is_some_and(|r| r.model.is_some()) { "yes" } else { "no" }, scale_cell(e.margin_scale)));
        }
    }
    write_atomic(&args.out.join("summary.md"), md.as_bytes())?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "{md}")?;
    writeln!(
        out,
        "CSV {}, {} and {}, summary {}",
        args.out.join("utterances.csv").display(),
        args.out.join("exchanges.csv").display(),
        args.out.join("turns.csv").display(),
        args.out.join("summary.json").display()
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sentences_are_seeded_and_each_means_its_intent() {
        let labels = vec!["cup".to_owned(), "multimeter".to_owned(), "rubik's cube".to_owned()];
        let a = sentences(40, &labels, 3);
        assert_eq!(a, sentences(40, &labels, 3));
        assert_ne!(a, sentences(40, &labels, 4));
        assert_eq!(a.len(), 40);
        assert!(a.iter().all(|(_, i)| !matches!(i, Intent::NotUnderstood { .. })));
        assert!(sentences(5, &[], 3).is_empty());
    }

    #[test]
    fn the_policy_sorts_recognitions_into_what_the_robot_does() {
        let p = ConfirmPolicy { min_confidence: 0.7, min_margin: Some(1.0), ..ConfirmPolicy::default() };
        let s = |confidence: f32, margin: Option<f32>| UtteranceSource::Speech { confidence, margin, snr_db: Some(30.0) };
        let (cup, knife) = (Intent::Bring { label: "cup".into() }, Intent::Bring { label: "knife".into() });
        assert_eq!(outcome(&p, &cup, &cup, &s(0.9, Some(3.0)), false), "correct");
        assert_eq!(outcome(&p, &knife, &cup, &s(0.9, Some(3.0)), false), "wrong");
        assert_eq!(outcome(&p, &cup, &cup, &s(0.9, Some(0.5)), false), "confirmed");
        assert_eq!(outcome(&p, &knife, &cup, &s(0.5, None), false), "caught");
        assert_eq!(outcome(&p, &Intent::Help, &cup, &s(0.5, Some(3.0)), false), "caught", "an unsure help is asked about");
        assert_eq!(outcome(&p, &Intent::DontKnow, &Intent::Yes, &s(0.5, Some(3.0)), true), "not understood", "an unsure answer is not");
        assert_eq!(outcome(&p, &Intent::Yes, &Intent::Yes, &s(0.75, Some(4.5)), true), "correct", "answers have a looser confidence");
        let d = ConfirmPolicy::default();
        assert_eq!(outcome(&d, &Intent::No, &Intent::Yes, &s(0.8, Some(4.5)), true), "wrong", "a no answering a question is taken at 0.8");
        // To the idle robot right after a lesson: an unsure no is asked about ("Shall I take back
        // ...?"), and a "no", "that's wrong" or "undo that" all take the lesson back.
        assert_eq!(outcome(&d, &Intent::No, &Intent::Help, &s(0.8, Some(4.5)), false), "caught", "an unsure no asks to take back");
        assert_eq!(outcome(&d, &Intent::Wrong, &Intent::Wrong, &s(0.8, Some(4.5)), false), "confirmed");
        assert_eq!(outcome(&d, &Intent::Undo, &Intent::Wrong, &s(0.99, Some(6.0)), false), "correct", "undo takes it back too");
        assert_eq!(outcome(&d, &Intent::No, &Intent::Wrong, &s(0.99, Some(6.0)), false), "confirmed", "a bare no is always asked about");
        assert_eq!(outcome(&d, &Intent::No, &Intent::Help, &s(0.99, Some(6.0)), false), "caught", "so a help heard as a sure no is caught");
        assert_eq!(outcome(&d, &Intent::No, &Intent::Wrong, &s(0.99, Some(6.0)), true), "wrong", "but a no answering a question is a no");
        assert_eq!(outcome(&d, &Intent::Name { label: "cup".into() }, &cup, &s(0.99, Some(6.0)), false), "not understood", "a bare name answers nothing");
        assert_eq!(outcome(&d, &Intent::Yes, &cup, &s(0.99, Some(6.0)), false), "not understood", "nothing to say yes to");
        let bowl = Intent::Name { label: "bowl".into() };
        for yes_no in [Intent::Yes, Intent::No] {
            assert_eq!(outcome(&d, &yes_no, &bowl, &s(0.99, Some(6.0)), true), "not understood", "{yes_no:?} answers no \"What is this?\": asked again");
        }
        let forget = |l: &str| Intent::Forget { label: l.into() };
        assert_eq!(outcome(&d, &forget("pliers"), &forget("fork"), &s(0.99, Some(6.0)), false), "caught", "a forget is always asked about");
        assert_eq!(outcome(&d, &forget("fork"), &forget("fork"), &s(0.99, Some(6.0)), false), "confirmed");
        assert_eq!(outcome(&p, &Intent::Stop, &cup, &s(0.99, Some(6.0)), false), "wrong", "a sure stop acts");
        assert_eq!(outcome(&p, &Intent::Stop, &cup, &s(0.1, Some(0.0)), false), "caught", "an unsure one to the idle robot is asked about");
        assert_eq!(outcome(&p, &Intent::Stop, &Intent::Stop, &s(0.1, Some(0.0)), false), "confirmed");
        let loud = |confidence: f32| UtteranceSource::Speech { confidence, margin: Some(3.0), snr_db: Some(9.0) };
        assert_eq!(outcome(&d, &Intent::No, &Intent::Yes, &loud(0.75), true), "not understood", "a no over loud noise needs 0.8");
        assert_eq!(outcome(&d, &Intent::No, &Intent::Yes, &loud(0.85), true), "wrong");
        let this_is = |l: &str| Intent::ThisIs { label: l.into() };
        assert_eq!(outcome(&d, &this_is("bowl"), &this_is("book"), &loud(1.0), false), "caught", "a lesson over loud noise is asked about");
        assert_eq!(outcome(&d, &this_is("book"), &this_is("book"), &loud(1.0), false), "confirmed");
        assert_eq!(outcome(&d, &this_is("book"), &this_is("book"), &s(1.0, Some(8.0)), false), "correct");
        let nu = Intent::NotUnderstood { text: String::new() };
        assert_eq!(outcome(&p, &nu, &cup, &s(0.0, None), false), "not understood");
        let mut k = Counts::default();
        for o in ["correct", "confirmed", "caught", "wrong", "not understood"] {
            k.add(o);
        }
        assert_eq!((k.n, k.accuracy_after_confirmation(), k.acted_precision()), (5, 0.4, 2.0 / 3.0));
    }

    fn heard(confidence: f32) -> UtteranceSource {
        UtteranceSource::Speech { confidence, margin: Some(6.0), snr_db: Some(9.0) }
    }

    /// An exchange where the robot hears the person's sayings as `script` says, in order.
    fn run_exchange(meant: &Intent, script: &[(&str, Intent, f32)], tries: u32) -> (Exchange, Vec<(String, f64, bool)>) {
        let p = ConfirmPolicy { min_confidence: 0.9, min_margin: None, answer_min_confidence: 0.7, answer_min_margin: None, noisy_no_min_confidence: None, yes_min_confidence: 0.7, yes_min_margin: None, noisy_below_db: Some(14.0), confirm_noisy_lessons: false, confirm_noisy_requests: false };
        let mut said = Vec::new();
        let mut next = script.iter().skip(1);
        let first = (script[0].1.clone(), heard(script[0].2));
        let ex = exchange(&p, "bring me the cup", meant, 5.0, first, tries, 6.0, 2, |t, snr, again| {
            said.push((t.to_owned(), snr, again));
            let (expect, got, c) = next.next().expect("the script is long enough");
            assert_eq!(t, *expect, "the person says what the script expects");
            Ok((got.clone(), heard(*c)))
        })
        .expect("exchange");
        assert!(next.next().is_none(), "the whole script was heard");
        (ex, said)
    }

    #[test]
    fn an_exchange_answers_questions_and_says_it_again_until_the_robot_acts() {
        let cup = Intent::Bring { label: "cup".into() };
        let knife = Intent::Bring { label: "knife".into() };
        let nu = Intent::NotUnderstood { text: String::new() };
        // Heard right and sure: acted on the first saying.
        let (ex, _) = run_exchange(&cup, &[("", cup.clone(), 0.95)], 3);
        assert_eq!((ex.ending, ex.tries, ex.questions), (Ending::Right, 1, 0));
        // Not understood over noise: said again 6 dB louder, then heard unsure, asked, "yes".
        let (ex, said) = run_exchange(&cup, &[("", nu.clone(), 0.0), ("bring me the cup", cup.clone(), 0.5), ("yes", Intent::Yes, 0.8)], 3);
        assert_eq!((ex.ending, ex.tries, ex.questions, ex.told_noisy), (Ending::Right, 2, 1, 1));
        assert_eq!(said[0], ("bring me the cup".to_owned(), 11.0, true), "said again, louder after too noisy");
        assert_eq!(said[1], ("yes".to_owned(), 11.0, false), "a first answer");
        // An answer not understood is said again: the question stays open.
        let (ex, said) = run_exchange(&cup, &[("", cup.clone(), 0.5), ("yes", nu.clone(), 0.0), ("yes", Intent::Yes, 0.8)], 3);
        assert_eq!((ex.ending, ex.tries, ex.questions, ex.answers), (Ending::Right, 1, 1, 2));
        assert!(said[1].2, "the second yes is said again");
        // Asked about the knife: "no, the cup" corrects it.
        let (ex, _) = run_exchange(&cup, &[("", knife.clone(), 0.5), ("no, the cup", Intent::Instead { label: "cup".into() }, 0.95)], 3);
        assert_eq!((ex.ending, ex.acted), (Ending::Right, Some(cup.clone())));
        // Heard unsure: "Did you say the cup?" in its turn, and "yes".
        let (ex, said) = run_exchange(&cup, &[("", knife.clone(), 0.5), ("no, the cup", Intent::Instead { label: "cup".into() }, 0.5), ("yes", Intent::Yes, 0.8)], 3);
        assert_eq!((ex.ending, ex.questions, ex.answers, ex.acted), (Ending::Right, 2, 2, Some(cup.clone())));
        assert_eq!(said[1].0, "yes");
        // The correction heard as "yes": the knife is fetched after an answer.
        let (ex, _) = run_exchange(&cup, &[("", knife.clone(), 0.5), ("no, the cup", Intent::Yes, 0.8)], 3);
        assert_eq!((ex.ending, ex.acted), (Ending::WrongAfterAnswer, Some(knife.clone())));
        // Heard wrong and sure: acted on at once, no second saying.
        let (ex, _) = run_exchange(&cup, &[("", knife.clone(), 0.95)], 3);
        assert_eq!((ex.ending, ex.tries), (Ending::WrongAtOnce, 1));
        // A "yes" to the right question misheard as "no", then never understood: given up.
        let (ex, _) = run_exchange(&cup, &[("", cup.clone(), 0.5), ("yes", Intent::No, 0.8), ("bring me the cup", nu.clone(), 0.0), ("bring me the cup", nu.clone(), 0.0)], 3);
        assert_eq!((ex.ending, ex.tries, ex.questions, ex.acted), (Ending::GaveUp, 3, 1, None));
        assert_eq!(ex.help_offered, 1, "the second miss in a row says what the person can say");
        // Never an answer understood: the question times out after `tries` answers.
        let (ex, _) = run_exchange(&cup, &[("", cup.clone(), 0.5), ("yes", nu.clone(), 0.0), ("yes", nu.clone(), 0.0), ("bring me the cup", nu.clone(), 0.0)], 2);
        assert_eq!((ex.ending, ex.tries, ex.answers), (Ending::GaveUp, 2, 2));
        // A "help" heard as an unsure "no" when nothing was asked: "Shall I take back what I
        // just learned?", "no", and it is said again.
        let (ex, _) = run_exchange(&Intent::Help, &[("", Intent::No, 0.8), ("no", Intent::No, 0.8), ("bring me the cup", Intent::Help, 0.95)], 2);
        assert_eq!((ex.ending, ex.tries, ex.questions), (Ending::Right, 2, 1));
        // A "that's wrong" heard unsure is asked about the same way, and "yes" takes it back.
        let (ex, _) = run_exchange(&Intent::Wrong, &[("", Intent::Wrong, 0.8), ("yes", Intent::Yes, 0.8)], 2);
        assert_eq!((ex.ending, ex.tries, ex.questions, ex.acted), (Ending::Right, 1, 1, Some(Intent::Wrong)));
        // A "that's wrong" heard as an unsure "no" asks the same, and the person says yes: both
        // take the lesson back. Every saying and answer is a turn.
        let (ex, said) = run_exchange(&Intent::Wrong, &[("", Intent::No, 0.8), ("yes", Intent::Yes, 0.8)], 2);
        assert_eq!((ex.ending, ex.questions, ex.acted), (Ending::Right, 1, Some(Intent::No)));
        assert_eq!(said[0].0, "yes");
        assert_eq!(ex.turns.iter().map(|t| (t.said.as_str(), t.answer, t.reply.clone())).collect::<Vec<_>>(), [("bring me the cup", false, Reply::Asks(Intent::No)), ("yes", true, Reply::Acts(Intent::Yes))]);
        // A "help" heard as a sure "no" is asked about too; the person's "no" keeps the lesson.
        let (ex, _) = run_exchange(&Intent::Help, &[("", Intent::No, 0.99), ("no", Intent::No, 0.8), ("bring me the cup", Intent::Help, 0.95)], 2);
        assert_eq!((ex.ending, ex.tries, ex.questions), (Ending::Right, 2, 1));
        // Heard so twice, the take-back declined each time: the second miss says what the person
        // can say, which is what "help" asked for.
        let (ex, _) = run_exchange(&Intent::Help, &[("", Intent::No, 0.99), ("no", Intent::No, 0.8), ("bring me the cup", Intent::No, 0.99), ("no", Intent::No, 0.8)], 3);
        assert_eq!((ex.ending, ex.tries, ex.help_offered, ex.right_by_offer, ex.acted), (Ending::Right, 2, 1, true, Some(Intent::Help)));
        // The same "no" answering a question is taken.
        let (ex, _) = run_exchange(&Intent::Yes, &[("", Intent::No, 0.8)], 2);
        assert_eq!(ex.ending, Ending::WrongAtOnce);
        // A bare name or a yes heard for a command does nothing: the person says it again.
        let (ex, _) = run_exchange(&cup, &[("", Intent::Name { label: "cup".into() }, 0.99), ("bring me the cup", Intent::Yes, 0.99), ("bring me the cup", cup.clone(), 0.99)], 3);
        assert_eq!((ex.ending, ex.tries, ex.told_noisy), (Ending::Right, 3, 1));
    }

    #[test]
    fn the_dialogue_adapts_to_the_first_sayings_it_acted_on_as_heard() {
        let cup = Intent::Bring { label: "cup".into() };
        let knife = Intent::Bring { label: "knife".into() };
        let nu = Intent::NotUnderstood { text: String::new() };
        let heard_right = |said: &[(&str, Intent, f32)]| acted_as_heard(&run_exchange(&cup, said, 3).0, false);
        assert!(heard_right(&[("", cup.clone(), 0.95)]), "acted on at once");
        assert!(heard_right(&[("", cup.clone(), 0.5), ("yes", Intent::Yes, 0.8)]), "after a yes");
        assert!(heard_right(&[("", knife.clone(), 0.95)]), "a sure wrong one: the robot cannot tell");
        assert!(!heard_right(&[("", knife.clone(), 0.5), ("no, the cup", Intent::Instead { label: "cup".into() }, 0.95)]), "corrected");
        assert!(!heard_right(&[("", nu.clone(), 0.0), ("bring me the cup", cup.clone(), 0.95)]), "only the second saying was heard");
        assert_eq!(hri_speech::intent::parse(TAKE_BACK), Intent::Wrong, "the take-back is a \"that's wrong\"");
        assert!(!acted_as_heard(&run_exchange(&cup, &[("", cup.clone(), 0.5), ("yes", nu, 0.0)], 1).0, false), "never acted on");
    }

    #[test]
    fn the_person_corrects_the_object_and_otherwise_says_no() {
        let cup = Intent::Bring { label: "cup".into() };
        assert_eq!(answer_to(&cup, &cup), "yes");
        assert_eq!(answer_to(&Intent::Bring { label: "knife".into() }, &cup), "no, the cup");
        assert_eq!(answer_to(&Intent::Name { label: "knife".into() }, &Intent::Name { label: "bowl".into() }), "no, the bowl");
        assert_eq!(answer_to(&Intent::Help, &cup), "no");
        assert_eq!(after_answer(&cup, &Reply::Acts(Intent::Yes)), AfterAnswer::Acts(cup.clone()));
        assert_eq!(after_answer(&cup, &Reply::Acts(Intent::Name { label: "mouse".into() })), AfterAnswer::Acts(Intent::Bring { label: "mouse".into() }));
        assert_eq!(after_answer(&Intent::Help, &Reply::Acts(Intent::Instead { label: "mouse".into() })), AfterAnswer::SayAgain, "help has no object");
        assert_eq!(after_answer(&cup, &Reply::Acts(Intent::Stop)), AfterAnswer::Acts(Intent::Stop), "a command replaces the question");
        assert_eq!(after_answer(&cup, &Reply::Acts(Intent::Help)), AfterAnswer::AnswerAgain, "help is said, the question stays");
        assert_eq!(after_answer(&cup, &Reply::Acts(Intent::No)), AfterAnswer::SayAgain);
        assert_eq!(after_answer(&cup, &Reply::Asks(Intent::Name { label: "mouse".into() })), AfterAnswer::Reasks(Intent::Bring { label: "mouse".into() }), "an unsure correction is asked about");
        assert_eq!(after_answer(&Intent::Help, &Reply::Asks(Intent::Instead { label: "mouse".into() })), AfterAnswer::AnswerAgain, "unless the question has no object");
        assert_eq!(after_answer(&cup, &Reply::Acts(Intent::Instead { label: "cup".into() })), AfterAnswer::AnswerAgain, "no, the cup to the cup contradicts itself");
        assert_eq!(after_answer(&cup, &Reply::Asks(Intent::Instead { label: "cup".into() })), AfterAnswer::AnswerAgain);
        assert_eq!(after_answer(&cup, &Reply::NotUnderstood { noisy: true }), AfterAnswer::AnswerAgain);
    }

    #[test]
    fn recognizer_settings_come_from_a_role_config_then_the_options_given() {
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            args: SpeechArgs,
        }
        let parse = |extra: &[&str]| -> SpeechArgs {
            use clap::Parser;
            Cli::try_parse_from(std::iter::once("bench").chain(extra.iter().copied())).map(|c| c.args).expect("arguments")
        };
        let dir = std::env::temp_dir().join(format!("hri-bench-speech-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let role = dir.join("role.toml");
        std::fs::write(&role, "[actors.speech]\nbus_audio = true\n[actors.speech.recognizer]\nmin_coverage = 0.5\n[actors.speech.recognizer.denoise]\nfloor = 0.2\n").expect("write");
        let bare = dir.join("bare.toml");
        std::fs::write(&bare, "[denoise]\nmethod = \"subtraction\"\n[decoder.options]\n\"-beam\" = \"1e-60\"\n").expect("write");
        let from_role = recognizer_config(&parse(&["--recognizer-config", role.to_str().expect("utf-8")])).expect("role config");
        assert_eq!((from_role.min_coverage, from_role.denoise.floor), (0.5, 0.2));
        assert_eq!(from_role.denoise.method, RecognizerConfig::default().denoise.method, "the rest stays default");
        let refined = recognizer_config(&parse(&["--recognizer-config", role.to_str().expect("utf-8"), "--denoise-floor", "0.3"])).expect("refined");
        assert_eq!((refined.min_coverage, refined.denoise.floor), (0.5, 0.3), "an option given wins over the file");
        let from_bare = recognizer_config(&parse(&["--recognizer-config", bare.to_str().expect("utf-8"), "--decoder-option=-pbeam=1e-50"])).expect("bare table");
        assert_eq!(from_bare.denoise.method, DenoiseMethod::Subtraction);
        assert_eq!(from_bare.decoder.options.len(), 2, "{:?}", from_bare.decoder.options);
        assert_eq!(recognizer_config(&parse(&[])).expect("defaults"), RecognizerConfig::default());
        std::fs::write(&bare, "[denoise]\nno_such_setting = 1\n").expect("write");
        assert!(recognizer_config(&parse(&["--recognizer-config", bare.to_str().expect("utf-8")])).is_err(), "unknown settings are refused");
        assert!(recognizer_config(&parse(&["--decoder-option", "-beam"])).is_err(), "FLAG=VALUE");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn noise_is_added_at_the_asked_ratio_with_padding() {
        let speech = Pcm { sample_rate: 16_000, samples: (0..16_000).map(|i| ((i as f64 * 0.05).sin() * 8000.0) as i16).collect() };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let clean = with_noise(&speech, f64::INFINITY, &mut rng);
        assert_eq!(clean.samples.len(), 16_000 + 2 * 4_800);
        assert!(clean.samples[..4_800].iter().all(|&s| s == 0));
        let noisy = with_noise(&speech, 10.0, &mut rng);
        let lead: f64 = noisy.samples[..4_800].iter().map(|&s| f64::from(s).powi(2)).sum::<f64>() / 4_800.0;
        let power: f64 = speech.samples.iter().map(|&s| f64::from(s).powi(2)).sum::<f64>() / 16_000.0;
        let snr = 10.0 * (power / lead).log10();
        assert!((snr - 10.0).abs() < 1.5, "{snr} dB");
    }
}
