//! Settings of the interaction: timeouts of every wait, the collection helix, the point-at
//! standoff and every sentence the robot says (serde, every field defaulted).

use hri_protocol::validate::check_text;
use hri_protocol::{Intent, UtteranceSource};
use serde::{Deserialize, Serialize};

use crate::InteractionError;

/// How long each wait of the dialogue lasts before the robot gives up (milliseconds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Timeouts {
    /// A sentence: from `Say` to its `Spoken`.
    pub speak_ms: u64,
    /// An arm query: from the request to its `ArmReply`.
    pub arm_reply_ms: u64,
    /// A point-at motion: from `Accepted` to `Finished`.
    pub point_ms: u64,
    /// A pick: from `Accepted` to `Finished`.
    pub pick_ms: u64,
    /// A hand-over: from `Accepted` to `Finished`.
    pub hand_over_ms: u64,
    /// The pointing query to the gesture tracker.
    pub pointing_ms: u64,
    /// The person's yes/no after a confirmation question has been spoken.
    pub confirm_ms: u64,
    /// The helix collection: from `Accepted` to the crops being sent to the learner.
    pub collect_ms: u64,
    /// Learning: from the crops being sent to the learner's `Done`.
    pub learn_ms: u64,
    /// Learning that lasts longer than this is announced ("Learning."); a faster one is not,
    /// so "I learned X" follows the last view without a sentence in between.
    pub learning_line_ms: u64,
    /// From the learner's `Done` to the `ModelUpdate` carrying the label.
    pub model_update_ms: u64,
    /// How long a request waits for perception to come back.
    pub perception_wait_ms: u64,
    /// Longest robot silence while the person waits on a collection, learning or fetch:
    /// past it the robot says what it is doing (9.5 s: a sentence takes about 0.5 s to
    /// synthesise, so the person never waits 10 s in silence).
    pub silence_ms: u64,
    /// "undo" or "no, that's wrong" within this long after "I learned X" takes the lesson back.
    pub undo_window_ms: u64,
    /// A query to the learner's class registry (forget, undo): from the request to its answer.
    pub classes_ms: u64,
}

impl Default for Timeouts {
    fn default() -> Self {
        Self {
            speak_ms: 20_000,
            arm_reply_ms: 5_000,
            point_ms: 20_000,
            pick_ms: 40_000,
            hand_over_ms: 40_000,
            pointing_ms: 3_000,
            confirm_ms: 20_000,
            collect_ms: 120_000,
            learn_ms: 120_000,
            learning_line_ms: 1_500,
            model_update_ms: 15_000,
            perception_wait_ms: 60_000,
            silence_ms: 9_500,
            undo_window_ms: 30_000,
            classes_ms: 10_000,
        }
    }
}

/// The helix the eye-in-hand camera follows around the pointed object (section III).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HelixParams {
    /// Distance of the camera from the helix axis through the centroid (m).
    pub radius: f64,
    /// Rise per turn (m).
    pub pitch: f64,
    pub turns: f64,
    /// Evenly spaced views at which the detector crops the object.
    pub views: u32,
    /// Times a failed collection (tracker lost, no crops, timed out) is run again before the
    /// person is asked to point again.
    pub retries: u32,
}

impl Default for HelixParams {
    fn default() -> Self {
        Self { radius: 0.15, pitch: 0.03, turns: 0.5, views: 10, retries: 1 }
    }
}

/// Where objects the dialogue can talk about and fetch stand: the table top in front of the
/// arm's base (world frame, m). Detections whose centroid lies elsewhere (a wall, the person,
/// the floor, the table behind the robot) are ignored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TableArea {
    pub x: (f64, f64),
    pub y: (f64, f64),
    /// Highest centroid above the table top.
    pub max_height: f64,
}

impl Default for TableArea {
    fn default() -> Self {
        Self { x: (0.05, 1.45), y: (-0.8, 0.8), max_height: 0.6 }
    }
}

impl TableArea {
    /// Whether a centroid lies over the table, below `max_height`.
    pub fn contains(&self, p: &nalgebra::Point3<f64>) -> bool {
        (self.x.0..=self.x.1).contains(&p.x) && (self.y.0..=self.y.1).contains(&p.y) && (-0.05..=self.max_height).contains(&p.z)
    }
}

/// Every sentence, as a template. Placeholders: `{label}`, `{a_label}` (with its article),
/// `{other}`, `{a_other}`, `{first}`, `{second}`, `{reason}`, `{what}`. The first letter of
/// the result is capitalised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Sentences {
    pub dont_know: String,
    pub cannot_see: String,
    pub no_location: String,
    pub bring_start: String,
    pub here_is: String,
    pub no_hand: String,
    pub show_intro: String,
    pub show_item: String,
    pub show_no_centroid: String,
    pub show_unreachable: String,
    pub see_nothing: String,
    /// Asked while pointing at the nearer of two candidates; "no" moves on to the other.
    pub ask_ambiguous: String,
    /// Asked while pointing at the other candidate after a "no".
    pub ask_ambiguous_other: String,
    pub point_again: String,
    pub nothing_there: String,
    pub no_person: String,
    pub pointing_failed: String,
    pub already_known: String,
    pub new_class: String,
    pub correction: String,
    pub looking: String,
    pub learning: String,
    pub learned: String,
    /// "I learned X" of a lesson the learner's restart interrupted and then finished.
    pub learned_after_restart: String,
    /// A lesson the learner's restart interrupted and could not finish.
    pub resume_failed: String,
    pub collect_failed: String,
    pub learn_failed: String,
    pub no_model: String,
    pub busy: String,
    pub stopped: String,
    pub sorry_abort: String,
    pub sorry_correct: String,
    pub nothing_to_confirm: String,
    pub help: String,
    pub not_understood: String,
    /// Words not understood over loud background noise (`confirm.noisy_below_db`).
    pub not_understood_noisy: String,
    /// A "no" right after a lesson, heard over loud noise (`{label}`).
    pub heard_take_back: String,
    pub perception_wait: String,
    pub perception_lost: String,
    pub perception_back: String,
    pub perception_gone: String,
    pub arm_rejected: String,
    pub arm_failed: String,
    pub arm_no_answer: String,
    pub timeout: String,
    /// The helix was refused: no arc around the object is reachable (the arm's reason is logged
    /// and shown in the state's detail, not spoken: it is long and technical).
    pub collect_unreachable: String,
    /// Only an arc of the helix is reachable (`{side}`, `{views}`).
    pub collect_partial: String,
    /// The collection failed once and is tried again.
    pub collect_retry: String,
    /// Said by the watchdog when the robot has been silent while the person waits.
    pub progress: String,
    /// What the person can do after a failed lesson (the `{next}` of a failure).
    pub next_teach: String,
    /// After a failed fetch.
    pub next_fetch: String,
    /// After any other failure.
    pub next_ask: String,
    /// A fetch of a taught object that the detector does not name yet, from where it was taught.
    pub bring_from_memory: String,
    /// Nothing where the person points, the second time in a row.
    pub nothing_there_move: String,
    /// The person said no to the only object near the pointing ray.
    pub not_that: String,
    /// "forget the X": asked before the class is dropped.
    pub forget_confirm: String,
    pub forgot: String,
    /// The person said no to `forget_confirm`.
    pub forget_kept: String,
    /// "forget the X" of a class the robot does not know.
    pub forget_unknown: String,
    /// "undo" right after a lesson: the lesson was taken back.
    pub undone: String,
    /// "undo" with no lesson just learned (or a newer one since).
    pub nothing_to_undo: String,
    /// The learner refused or did not answer a forget or an undo (`{reason}`).
    pub classes_failed: String,
    /// An unsure "bring me the X", asked before acting.
    pub heard_bring: String,
    /// An unsure "this is a X".
    pub heard_this_is: String,
    /// An unsure "what do you see".
    pub heard_see: String,
    /// An unsure "undo".
    pub heard_undo: String,
    /// An unsure "help" / "what can you do".
    pub heard_help: String,
    /// An unsure "stop" to the idle robot (the arm is stopped anyway).
    pub heard_stop: String,
    /// The person said no to a `heard_*` question.
    pub heard_no: String,
    /// No answer to a `heard_*` question.
    pub heard_timeout: String,
    /// Asked, while pointing, about an object the robot cannot name (`AskPolicy`).
    pub ask_what: String,
    /// "Yes" or "no" to `ask_what`: the name is asked for again.
    pub ask_name_please: String,
    /// "I don't know" (or "that's wrong") to `ask_what`.
    pub ask_skip: String,
    /// No answer to `ask_what`.
    pub ask_no_answer: String,
    /// Answers to `ask_what` came but none was understood.
    pub ask_misheard: String,
}

impl Default for Sentences {
    fn default() -> Self {
        let s = |t: &str| t.to_owned();
        Self {
            dont_know: s("I don't know what {a_label} is."),
            cannot_see: s("I can't see {a_label}, can you show me?"),
            no_location: s("I can see the {label}, but I can't tell where it is."),
            bring_start: s("I will bring you the {label}."),
            here_is: s("Here is the {label}."),
            no_hand: s("I can't see your hand, so I will keep the {label}."),
            show_intro: s("Let me show you what I see."),
            show_item: s("{a_label}."),
            show_no_centroid: s("{a_label}, but I can't tell where it is."),
            show_unreachable: s("{a_label}, but I cannot point at it: {reason}."),
            see_nothing: s("I don't see anything."),
            ask_ambiguous: s("Did you mean this {first}?"),
            ask_ambiguous_other: s("Or this {second}?"),
            point_again: s("I did not get an answer. Please point at it again and tell me what it is."),
            nothing_there: s("I don't see anything where you are pointing. Please point at the object again and tell me what it is."),
            no_person: s("I can't see you pointing. Please point at the object again and tell me what it is."),
            pointing_failed: s("I could not tell where you are pointing: {reason}. Please point again and tell me what it is."),
            already_known: s("Yes, this is {a_label}. I know it already."),
            new_class: s("So this is {a_label}."),
            correction: s("Sorry, I thought it was {a_other}."),
            looking: s("I am looking at the {label}."),
            learning: s("Learning."),
            learned: s("I learned {label}."),
            learned_after_restart: s("I was interrupted while learning the {label}; I have learned it now."),
            resume_failed: s("I was interrupted while learning the {label} and could not finish: {reason}. {next}"),
            collect_failed: s("I could not collect pictures of the {label}: {reason}. {next}"),
            learn_failed: s("I could not learn the {label}: {reason}. {next}"),
            no_model: s("I trained on the {label}, but the new model did not arrive. {next}"),
            busy: s("I am busy {what}. Say stop to cancel."),
            stopped: s("OK, I stopped."),
            sorry_abort: s("Sorry. I stopped."),
            sorry_correct: s("Sorry. Point at the object and tell me what it is."),
            nothing_to_confirm: s("I did not ask a question."),
            help: s("You can ask me what I see, point at an object and tell me what it is, \
                     ask me to bring you something, or to forget an object. Say stop to stop me."),
            not_understood: s("I didn't understand. Please say it again."),
            not_understood_noisy: s("I didn't understand: it is too noisy here. Please come closer or speak up, and say it again."),
            perception_wait: s("Wait, I can't see the table right now."),
            perception_lost: s("I can't see the table; I am waiting for my perception."),
            perception_back: s("I can see again."),
            perception_gone: s("I still can't see the table. Please ask me again later."),
            arm_rejected: s("My arm cannot do that: {reason}. {next}"),
            arm_failed: s("My arm stopped: {reason}. {next}"),
            arm_no_answer: s("My arm did not answer: {reason}. {next}"),
            timeout: s("Sorry, {what} took too long. {next}"),
            collect_unreachable: s("My arm cannot reach around the {label} to look at it. Please move it closer to me and tell me what it is."),
            collect_partial: s("I can only see the {label} from {side}, so I will learn it from {views} views."),
            collect_retry: s("I could not finish looking at the {label}: {reason}. I will look at it again."),
            progress: s("Still {what}."),
            next_teach: s("Please point at it again and tell me what it is."),
            next_fetch: s("Ask me again to bring you the {label}."),
            next_ask: s("Please ask me again."),
            bring_from_memory: s("I will bring you the {label} from where you showed it to me."),
            nothing_there_move: s("I still don't see anything where you are pointing. Please move it closer to me and tell me what it is."),
            not_that: s("Then I don't see the {label} where you are pointing. Please point at it again and tell me what it is."),
            forget_confirm: s("Shall I forget the {label}?"),
            forgot: s("I forgot the {label}."),
            forget_kept: s("I will keep the {label}."),
            forget_unknown: s("I don't know {a_label}, so there is nothing to forget."),
            undone: s("All right, I took back what I just learned about the {label}."),
            nothing_to_undo: s("I have not just learned anything, so there is nothing to undo. You can ask me to forget an object."),
            classes_failed: s("I could not change what I know: {reason}. {next}"),
            heard_bring: s("Did you say the {label}?"),
            heard_this_is: s("Did you say this is {a_label}?"),
            heard_see: s("Did you ask what I see?"),
            heard_undo: s("Did you say undo?"),
            heard_take_back: s("Shall I take back what I just learned about the {label}?"),
            heard_help: s("Did you ask what I can do?"),
            heard_stop: s("Did you say stop?"),
            heard_no: s("Sorry, I misheard. Please say it again."),
            heard_timeout: s("I did not hear an answer, so I did nothing. Please ask me again."),
            ask_what: s("What is this?"),
            ask_name_please: s("What is it called? Say I don't know to skip it."),
            ask_skip: s("All right, I will not ask about it again."),
            ask_no_answer: s("I did not hear an answer. I will not ask about it again."),
            ask_misheard: s("I could not understand the name. I will not ask about it again."),
        }
    }
}

impl Sentences {
    fn all(&self) -> [(&'static str, &str); 75] {
        [
            ("dont_know", &self.dont_know),
            ("cannot_see", &self.cannot_see),
            ("no_location", &self.no_location),
            ("bring_start", &self.bring_start),
            ("here_is", &self.here_is),
            ("no_hand", &self.no_hand),
            ("show_intro", &self.show_intro),
            ("show_item", &self.show_item),
            ("show_no_centroid", &self.show_no_centroid),
            ("show_unreachable", &self.show_unreachable),
            ("see_nothing", &self.see_nothing),
            ("ask_ambiguous", &self.ask_ambiguous),
            ("ask_ambiguous_other", &self.ask_ambiguous_other),
            ("point_again", &self.point_again),
            ("nothing_there", &self.nothing_there),
            ("no_person", &self.no_person),
            ("pointing_failed", &self.pointing_failed),
            ("already_known", &self.already_known),
            ("new_class", &self.new_class),
            ("correction", &self.correction),
            ("looking", &self.looking),
            ("learning", &self.learning),
            ("learned", &self.learned),
            ("learned_after_restart", &self.learned_after_restart),
            ("resume_failed", &self.resume_failed),
            ("collect_failed", &self.collect_failed),
            ("learn_failed", &self.learn_failed),
            ("no_model", &self.no_model),
            ("busy", &self.busy),
            ("stopped", &self.stopped),
            ("sorry_abort", &self.sorry_abort),
            ("sorry_correct", &self.sorry_correct),
            ("nothing_to_confirm", &self.nothing_to_confirm),
            ("help", &self.help),
            ("not_understood", &self.not_understood),
            ("not_understood_noisy", &self.not_understood_noisy),
            ("heard_take_back", &self.heard_take_back),
            ("perception_wait", &self.perception_wait),
            ("perception_lost", &self.perception_lost),
            ("perception_back", &self.perception_back),
            ("perception_gone", &self.perception_gone),
            ("arm_rejected", &self.arm_rejected),
            ("arm_failed", &self.arm_failed),
            ("arm_no_answer", &self.arm_no_answer),
            ("timeout", &self.timeout),
            ("collect_unreachable", &self.collect_unreachable),
            ("collect_partial", &self.collect_partial),
            ("collect_retry", &self.collect_retry),
            ("progress", &self.progress),
            ("next_teach", &self.next_teach),
            ("next_fetch", &self.next_fetch),
            ("next_ask", &self.next_ask),
            ("bring_from_memory", &self.bring_from_memory),
            ("nothing_there_move", &self.nothing_there_move),
            ("not_that", &self.not_that),
            ("forget_confirm", &self.forget_confirm),
            ("forgot", &self.forgot),
            ("forget_kept", &self.forget_kept),
            ("forget_unknown", &self.forget_unknown),
            ("undone", &self.undone),
            ("nothing_to_undo", &self.nothing_to_undo),
            ("classes_failed", &self.classes_failed),
            ("heard_bring", &self.heard_bring),
            ("heard_this_is", &self.heard_this_is),
            ("heard_see", &self.heard_see),
            ("heard_undo", &self.heard_undo),
            ("heard_help", &self.heard_help),
            ("heard_stop", &self.heard_stop),
            ("heard_no", &self.heard_no),
            ("heard_timeout", &self.heard_timeout),
            ("ask_what", &self.ask_what),
            ("ask_name_please", &self.ask_name_please),
            ("ask_skip", &self.ask_skip),
            ("ask_no_answer", &self.ask_no_answer),
            ("ask_misheard", &self.ask_misheard),
        ]
    }
}

/// When a recognised command is confirmed before the robot acts on it ("Did you say the
/// cup?"): its confidence or its margin over the best sentence of another intent is low.
/// Typed and simulated words are always sure.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConfirmPolicy {
    /// Recognitions below this confidence are unsure (0 turns the check off).
    pub min_confidence: f32,
    /// Recognitions whose margin (score per 10 ms frame) is below this are unsure; `None`
    /// turns the check off.
    pub min_margin: Option<f32>,
    /// The same for a no, a "that's wrong" or an "I don't know" answering a question the robot
    /// asked: looser, since such an answer cannot itself be confirmed and a misheard one only
    /// makes the robot ask again (or leave an object unnamed).
    pub answer_min_confidence: f32,
    pub answer_min_margin: Option<f32>,
    /// A bare "no" answering a question over loud noise (SNR under `noisy_below_db`) is taken at
    /// this confidence instead (`None`: `answer_min_confidence`): there an unadapted recogniser
    /// hears a "yes" as "no" or "nope" at up to 0.91.
    pub noisy_no_min_confidence: Option<f32>,
    /// The same for a yes answering a question, looser again: nothing else has been heard as a
    /// yes (`hri bench speech`), while an adapted recogniser hears a yes over room noise at low
    /// confidence.
    pub yes_min_confidence: f32,
    pub yes_min_margin: Option<f32>,
    /// Speech not understood whose SNR (`UtteranceSource::Speech::snr_db`) is below this is
    /// answered with `sentences.not_understood_noisy` (come closer, speak up); `None`: never.
    pub noisy_below_db: Option<f32>,
    /// A lesson ("this is a X") heard over such noise is confirmed however sure: the sure wrong
    /// intents of `hri bench speech` are mostly fetches heard as lessons, at confidence 1.0.
    pub confirm_noisy_lessons: bool,
    /// A fetch ("bring me the X") or an "undo" heard over such noise is confirmed however sure:
    /// the arm moves or a lesson is lost on one word the noise may have made up (a sure
    /// "give a fork" was heard for "pick up the breadboard" at 5 dB, confidence 0.98).
    pub confirm_noisy_requests: bool,
}

impl Default for ConfirmPolicy {
    fn default() -> Self {
        // Chosen on `hri bench speech --seed 1` (1200 recognitions): the fewest questions with
        // no wrong command acted on at once; README, "Benchmarks".
        // noisy_below_db 14: the speech actor's estimate reads `hri bench speech --seed 1`'s
        // 5 dB audio as 8.1-11.6 dB and its 15 dB audio as 17.2-20.5 dB (README, "Benchmarks").
        // answer_min_* and yes_min_*: on `hri bench speech --seed 1 --adapt 30` (two runs, 4215
        // recognitions with the answers) nothing was heard as a yes, and of 1436 yeses heard right
        // 1408 had confidence >= 0.4 and margin >= 0 (975 at the earlier 0.5 / 1.0); a no was
        // heard for a yes at confidence 0.57 at most, and 367 of 371 noes heard right were at
        // 0.6 or more, most with a margin under 1 (the earlier 0.7 / 4.0 took 5 of 292 answers).
        // noisy_no_min_confidence 0.8: the answers of seeds 1 and 23-26 estimated under 14 dB,
        // unadapted 563 yeses heard as a no (184 at >= 0.6, 7 at >= 0.8) against 76 noes heard
        // right (53, 24); adapted 43 against 366 (3 and 342 at >= 0.6, 0 and 206 at >= 0.8).
        // Checked on fresh seeds (README, "Benchmarks").
        Self {
            min_confidence: 0.95,
            min_margin: Some(4.0),
            answer_min_confidence: 0.6,
            answer_min_margin: None,
            noisy_no_min_confidence: Some(0.8),
            yes_min_confidence: 0.4,
            yes_min_margin: Some(0.0),
            noisy_below_db: Some(14.0),
            confirm_noisy_lessons: true,
            confirm_noisy_requests: true,
        }
    }
}

/// What to do with a recognised intent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Heard {
    /// Act on it.
    Sure,
    /// Ask "Did you say ...?" first.
    Confirm,
    /// Too unsure for an intent that cannot be confirmed: "I didn't understand".
    NotSure,
}

impl ConfirmPolicy {
    /// Whether `intent` heard from `source` is sure enough to act on; `asked`: the robot waits
    /// for the answer to its question, where a yes, no, wrong or "I don't know" is an answer.
    pub fn is_sure(&self, source: &UtteranceSource, intent: &Intent, asked: bool) -> bool {
        let (min_confidence, min_margin) = match intent {
            Intent::Yes if asked => (self.yes_min_confidence, self.yes_min_margin),
            Intent::No if asked && self.too_noisy(source) => {
                (self.noisy_no_min_confidence.unwrap_or(self.answer_min_confidence), self.answer_min_margin)
            }
            Intent::No | Intent::Wrong | Intent::DontKnow if asked => (self.answer_min_confidence, self.answer_min_margin),
            _ => (self.min_confidence, self.min_margin),
        };
        match *source {
            UtteranceSource::Speech { confidence, margin, .. } => {
                confidence >= min_confidence && min_margin.zip(margin).is_none_or(|(min, m)| m >= min)
            }
            UtteranceSource::Typed | UtteranceSource::Simulated => true,
        }
    }

    /// Whether speech from `source` was heard over too much background noise to be understood.
    pub fn too_noisy(&self, source: &UtteranceSource) -> bool {
        match (*source, self.noisy_below_db) {
            (UtteranceSource::Speech { snr_db: Some(snr), .. }, Some(below)) => snr < below,
            _ => false,
        }
    }

    /// Sure intents are acted on; unsure commands and "help" are confirmed first (forgetting
    /// always is), and so is a lesson, a fetch or an undo over loud noise with
    /// `confirm_noisy_lessons` / `confirm_noisy_requests`; "stop" always acts; any other unsure
    /// intent (an answer) is not understood. `asked`: the robot has asked a question, so a yes,
    /// no or wrong is judged as an answer.
    pub fn judge(&self, source: &UtteranceSource, intent: &Intent, asked: bool) -> Heard {
        let noisy_rule = match intent {
            Intent::ThisIs { .. } => self.confirm_noisy_lessons,
            Intent::Bring { .. } | Intent::Undo => self.confirm_noisy_requests,
            _ => false,
        };
        if noisy_rule && self.too_noisy(source) {
            return Heard::Confirm;
        }
        if self.is_sure(source, intent, asked) || matches!(intent, Intent::Stop | Intent::NotUnderstood { .. }) {
            Heard::Sure
        } else if confirmable(intent) {
            Heard::Confirm
        } else {
            Heard::NotSure
        }
    }
}

/// Intents that answer a question the robot asked ("Did you say ...?", "What is this?") and
/// mean nothing to it otherwise; "that's wrong" is not among them: said to the idle robot it
/// takes back the last lesson.
pub fn is_answer(intent: &Intent) -> bool {
    matches!(intent, Intent::Yes | Intent::No | Intent::DontKnow | Intent::Instead { .. } | Intent::Name { .. })
}

/// Intents the robot can confirm before acting: the commands that move the arm or change what
/// it knows, and the questions it answers.
pub fn confirmable(intent: &Intent) -> bool {
    matches!(
        intent,
        Intent::Bring { .. }
            | Intent::ThisIs { .. }
            | Intent::Name { .. }
            | Intent::WhatDoYouSee
            | Intent::Help
            | Intent::Undo
            | Intent::Forget { .. }
    )
}

/// When the idle robot points at an object it cannot name and asks "What is this?"; the
/// answer teaches it, corrects it or marks it as not to be asked about again.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AskPolicy {
    /// Off by default: asking unprompted suits some deployments and scripted tests only.
    pub enabled: bool,
    /// A box scored below this names nothing the robot is sure of; a depth segment with no
    /// box (`unknown object`) never names anything.
    pub max_score: f32,
    /// The object must be seen so, at one place, this long (ms) ...
    pub stable_ms: u64,
    /// ... while the robot and the person have been silent this long (ms).
    pub quiet_ms: u64,
    /// Detections this close (m) are one object: one question per place.
    pub same_object_m: f64,
    /// Questions per dialogue at most (0: no limit).
    pub max_questions: u32,
}

impl Default for AskPolicy {
    fn default() -> Self {
        // max_score chosen on `hri eval asking --seed 1` (60 tables): 38% of novel objects asked
        // about, 10% of base ones (a confirmation); 34% and 11% on seed 2 (README).
        Self { enabled: false, max_score: 0.8, stable_ms: 3_000, quiet_ms: 4_000, same_object_m: 0.06, max_questions: 0 }
    }
}

/// Settings of the Interaction actor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InteractionConfig {
    pub timeouts: Timeouts,
    pub helix: HelixParams,
    pub table: TableArea,
    /// A detection this close (m) to where a class was taught in this dialogue is that object
    /// when it is fetched.
    pub memory_radius: f64,
    /// A pointed object farther off the pointing ray than this (deg; the gesture tracker's
    /// noise is 2.5 deg) may not be the one meant: the robot points at it and asks.
    pub confirm_angle_deg: f64,
    /// Distance the tool stops short of a centroid it points at (m).
    pub point_standoff: f64,
    /// Kinect detections older than this mean perception is lost (ms).
    pub perception_stale_ms: u64,
    /// Say so when perception is lost and when it comes back.
    pub announce_perception: bool,
    /// A skeleton older than this gives no hand to hand over to (ms).
    pub skeleton_max_age_ms: u64,
    /// Say "I learned X" only once detections made with the new model arrive (or
    /// `timeouts.model_update_ms` after the model), so a fetch right after can find it.
    pub wait_for_new_detections: bool,
    /// Most objects shown for "what do you see".
    pub max_shown: usize,
    /// Period of the clock that checks deadlines and perception (ms).
    pub tick_ms: u64,
    /// Period of the bus-health status (ms).
    pub status_period_ms: u64,
    pub confirm: ConfirmPolicy,
    pub ask: AskPolicy,
    /// After this many misses in a row (words not understood, "Did you say ...?" denied) the
    /// robot's reply ends with what the person can say (`sentences.help`); 0: never. A person
    /// misheard twice may not know what the robot understands ("help" itself is heard as "no").
    pub help_after_misses: u32,
    pub sentences: Sentences,
}

impl Default for InteractionConfig {
    fn default() -> Self {
        Self {
            timeouts: Timeouts::default(),
            helix: HelixParams::default(),
            table: TableArea::default(),
            memory_radius: 0.06,
            confirm_angle_deg: 5.0,
            point_standoff: 0.25,
            perception_stale_ms: 10_000,
            announce_perception: true,
            skeleton_max_age_ms: 5_000,
            wait_for_new_detections: true,
            max_shown: 10,
            tick_ms: 100,
            status_period_ms: 1_000,
            confirm: ConfirmPolicy::default(),
            ask: AskPolicy::default(),
            help_after_misses: 2,
            sentences: Sentences::default(),
        }
    }
}

fn bad(field: &str, reason: impl Into<String>) -> InteractionError {
    InteractionError::Config { field: field.to_owned(), reason: reason.into() }
}

impl InteractionConfig {
    /// Parses TOML (missing fields take their defaults) and validates it.
    pub fn from_toml(text: &str) -> Result<Self, InteractionError> {
        let cfg: Self = toml::from_str(text).map_err(|e| bad("(toml)", e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads and validates a TOML file.
    pub fn load(path: &std::path::Path) -> Result<Self, InteractionError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| InteractionError::Io { path: path.display().to_string(), reason: e.to_string() })?;
        Self::from_toml(&text)
    }

    /// Checks every field before the actor starts, naming the first bad one.
    pub fn validate(&self) -> Result<(), InteractionError> {
        let t = &self.timeouts;
        for (f, v) in [
            ("timeouts.speak_ms", t.speak_ms),
            ("timeouts.arm_reply_ms", t.arm_reply_ms),
            ("timeouts.point_ms", t.point_ms),
            ("timeouts.pick_ms", t.pick_ms),
            ("timeouts.hand_over_ms", t.hand_over_ms),
            ("timeouts.pointing_ms", t.pointing_ms),
            ("timeouts.confirm_ms", t.confirm_ms),
            ("timeouts.collect_ms", t.collect_ms),
            ("timeouts.learn_ms", t.learn_ms),
            ("timeouts.learning_line_ms", t.learning_line_ms),
            ("timeouts.model_update_ms", t.model_update_ms),
            ("timeouts.perception_wait_ms", t.perception_wait_ms),
            ("timeouts.silence_ms", t.silence_ms),
            ("perception_stale_ms", self.perception_stale_ms),
            ("skeleton_max_age_ms", self.skeleton_max_age_ms),
            ("tick_ms", self.tick_ms),
            ("status_period_ms", self.status_period_ms),
        ] {
            if v == 0 || v > 3_600_000 {
                return Err(bad(f, format!("{v} ms is not in 1..=3600000")));
            }
        }
        let h = &self.helix;
        let range = |f: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(bad(f, format!("{v} is not in [{lo}, {hi}]")))
            }
        };
        range("helix.radius", h.radius, 0.01, 2.0)?;
        range("helix.pitch", h.pitch, -1.0, 1.0)?;
        range("helix.turns", h.turns, 0.0, 10.0)?;
        if h.views == 0 || h.views > 1000 {
            return Err(bad("helix.views", format!("{} is not in 1..=1000", h.views)));
        }
        range("point_standoff", self.point_standoff, 0.0, 2.0)?;
        let t = &self.table;
        let ordered = |f: &str, (lo, hi): (f64, f64)| {
            if lo.is_finite() && hi.is_finite() && lo < hi {
                Ok(())
            } else {
                Err(bad(f, format!("({lo}, {hi}) is not an increasing finite range")))
            }
        };
        ordered("table.x", t.x)?;
        ordered("table.y", t.y)?;
        range("table.max_height", t.max_height, 0.01, 3.0)?;
        range("memory_radius", self.memory_radius, 0.0, 1.0)?;
        range("confirm_angle_deg", self.confirm_angle_deg, 0.0, 180.0)?;
        range("confirm.min_confidence", f64::from(self.confirm.min_confidence), 0.0, 1.0)?;
        range("confirm.answer_min_confidence", f64::from(self.confirm.answer_min_confidence), 0.0, 1.0)?;
        range("confirm.yes_min_confidence", f64::from(self.confirm.yes_min_confidence), 0.0, 1.0)?;
        for (f, m) in [
            ("confirm.min_margin", self.confirm.min_margin),
            ("confirm.answer_min_margin", self.confirm.answer_min_margin),
            ("confirm.yes_min_margin", self.confirm.yes_min_margin),
            ("confirm.noisy_below_db", self.confirm.noisy_below_db),
        ] {
            if let Some(m) = m {
                range(f, f64::from(m), -1e4, 1e4)?;
            }
        }
        range("ask.max_score", f64::from(self.ask.max_score), 0.0, 1.0)?;
        range("ask.same_object_m", self.ask.same_object_m, 0.001, 1.0)?;
        for (f, v) in [("ask.stable_ms", self.ask.stable_ms), ("ask.quiet_ms", self.ask.quiet_ms)] {
            if v > 3_600_000 {
                return Err(bad(f, format!("{v} ms is not in 0..=3600000")));
            }
        }
        if self.max_shown == 0 {
            return Err(bad("max_shown", "must show at least one object"));
        }
        for (f, s) in self.sentences.all() {
            if s.trim().is_empty() || s.chars().count() > 400 {
                return Err(bad(&format!("sentences.{f}"), "must be 1..=400 characters"));
            }
            check_text(f, s).map_err(|e| bad(&format!("sentences.{f}"), e.to_string()))?;
        }
        Ok(())
    }
}

/// "a cell phone", "an apple".
pub fn with_article(label: &str) -> String {
    let article = if label.starts_with(['a', 'e', 'i', 'o', 'u']) { "an" } else { "a" };
    format!("{article} {label}")
}

/// Fills a sentence template; placeholders not given are left as they are.
pub fn render(template: &str, vars: &[(&str, &str)]) -> String {
    let mut out = template.to_owned();
    for (name, value) in vars {
        out = out.replace(&format!("{{{name}}}"), value);
    }
    let mut chars = out.chars();
    match chars.next() {
        Some(c) => c.to_uppercase().chain(chars).collect(),
        None => out,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_round_trip_through_toml_and_json() {
        let cfg = InteractionConfig::default();
        cfg.validate().expect("defaults are valid");
        let json = serde_json::to_string(&cfg).expect("json");
        assert_eq!(serde_json::from_str::<InteractionConfig>(&json).expect("back"), cfg);
        let partial: InteractionConfig =
            toml::from_str("point_standoff = 0.3\n[helix]\nviews = 16\n[timeouts]\nspeak_ms = 7").expect("toml");
        assert_eq!(partial.helix.views, 16);
        assert_eq!(partial.helix.radius, 0.15);
        assert_eq!(partial.timeouts.speak_ms, 7);
        assert_eq!(partial.timeouts.learn_ms, Timeouts::default().learn_ms);
        assert!(InteractionConfig::from_toml("colour = 3").is_err(), "unknown fields are refused");
        assert!(InteractionConfig::from_toml("[helix]\nviews = 0").is_err(), "values are validated");
        let text = toml::to_string_pretty(&cfg).expect("toml");
        assert_eq!(InteractionConfig::from_toml(&text).expect("back"), cfg);
        let missing = InteractionConfig::load(std::path::Path::new("/nonexistent/interaction.toml"));
        assert!(matches!(missing, Err(InteractionError::Io { .. })));
    }

    #[test]
    fn bad_fields_are_named() {
        let mut cfg = InteractionConfig::default();
        cfg.helix.views = 0;
        assert!(matches!(cfg.validate(), Err(InteractionError::Config { field, .. }) if field == "helix.views"));
        let mut cfg = InteractionConfig::default();
        cfg.helix.radius = f64::NAN;
        assert!(matches!(cfg.validate(), Err(InteractionError::Config { field, .. }) if field == "helix.radius"));
        let mut cfg = InteractionConfig::default();
        cfg.timeouts.learn_ms = 0;
        assert!(matches!(cfg.validate(), Err(InteractionError::Config { field, .. }) if field == "timeouts.learn_ms"));
        let mut cfg = InteractionConfig::default();
        cfg.sentences.here_is = "  ".into();
        assert!(matches!(cfg.validate(), Err(InteractionError::Config { field, .. }) if field == "sentences.here_is"));
        let mut cfg = InteractionConfig::default();
        cfg.sentences.help = "bell\u{7}".into();
        assert!(cfg.validate().is_err());
    }

    #[test]
    fn templates_fill_and_capitalise() {
        assert_eq!(with_article("multimeter"), "a multimeter");
        assert_eq!(with_article("apple"), "an apple");
        let s = Sentences::default();
        assert_eq!(render(&s.dont_know, &[("a_label", &with_article("multimeter"))]), "I don't know what a multimeter is.");
        assert_eq!(render(&s.show_item, &[("a_label", &with_article("cell phone"))]), "A cell phone.");
        assert_eq!(render("{what} and {missing}", &[("what", "x")]), "X and {missing}");
    }
}
