//! The dialogue of Fig. 1 as a finite-state machine without the bus: [`Dialogue::handle`]
//! takes the time and one [`Event`] and returns the [`Action`]s to carry out, so every
//! interaction (verbal, ground-truth world representation, correct, collection, learning,
//! fetch) is unit-tested as a transition table.
//!
//! Every wait has a deadline in its [`State`]; the clock arrives as [`Event::Tick`]. Arm
//! queries and pointing queries are answered by [`Event::ArmReply`] and [`Event::Pointing`]
//! with the request id the machine chose; arm events carry that request id too, so an event
//! that overtakes its reply is taken as the reply's acceptance (nothing is buffered).

use std::collections::{BTreeMap, BTreeSet};

use hri_protocol::{
    ArmCommand, ArmEvent, ArmEventKind, ArmReply, ArmRequest, CameraId, CollectPhase, CollectRequest,
    CollectionStatus, Detection, Detections, Intent, LearnPhase, LearnerStatus, ModelUpdate, PointedObject,
    PointingOutcome, PointingRequest, PointingTarget, Say, Spoken, SpokenOutcome,
};
pub use ask::Curiosity;
pub use hri_protocol::{ClassesReply, ClassesRequest};
use nalgebra::Point3;

use crate::config::{is_answer, render, with_article, InteractionConfig};

mod arm;
mod ask;
mod classes;
mod fetch;
mod heard;
mod perception;
mod show;
mod speech;
mod teach;
mod timeouts;

/// Longest reason quoted in a sentence.
const MAX_REASON: usize = 160;

/// The class list of a [`ModelUpdate`] without its weights.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelInfo {
    pub version: u64,
    /// Class names, background excluded.
    pub classes: Vec<String>,
}

impl From<&ModelUpdate> for ModelInfo {
    fn from(m: &ModelUpdate) -> Self {
        Self { version: m.version, classes: m.classes.iter().filter(|c| c.id != 0).map(|c| c.name.clone()).collect() }
    }
}

/// What the machine reacts to.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// The clock: deadlines and perception freshness are checked.
    Tick,
    /// An intent to act on as it is (typed, simulated, or already confirmed).
    Intent(Intent),
    /// An intent with how it was heard: an unsure recognition is confirmed first
    /// (`InteractionConfig::confirm`).
    /// `utterance`: the speech actor's id of the utterance, for [`Action::HeardRight`].
    Heard { intent: Intent, source: hri_protocol::UtteranceSource, utterance: Option<u64> },
    Detections(Detections),
    Model(ModelInfo),
    /// The person's pointing hand, from the latest skeleton.
    Hand(Point3<f64>),
    Spoken(Spoken),
    /// The answer to [`Action::Arm`] `request_id`; `Err` when the query itself failed.
    ArmReply { request_id: u64, result: Result<ArmReply, String> },
    Arm(ArmEvent),
    /// The answer to [`Action::Point`] `request_id`.
    Pointing { request_id: u64, result: Result<PointingTarget, String> },
    Collection(CollectionStatus),
    Learner(LearnerStatus),
    /// The answer to [`Action::Classes`] `request_id`.
    Classes { request_id: u64, result: Result<ClassesReply, String> },
}

/// What the shell does for the machine.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Publish on `keys::say`.
    Say(Say),
    /// Query `keys::arm_command`; the reply comes back as [`Event::ArmReply`].
    Arm(ArmRequest),
    /// Query `keys::pointing`; the reply comes back as [`Event::Pointing`].
    Point(PointingRequest),
    /// Publish on `keys::collect`.
    Collect(CollectRequest),
    /// Query `keys::classes` (the learner's registry); the reply comes back as [`Event::Classes`].
    Classes(ClassesRequest),
    /// Publish `InteractionState` on `keys::interaction_state`.
    State { name: &'static str, detail: String },
    /// Publish `HeardRight` on `keys::heard_right`: the utterance was acted on as heard.
    HeardRight(u64),
    /// Publish `HeardWrong` on `keys::heard_wrong`: an utterance acted on as heard was taken back.
    HeardWrong(u64),
}

/// A detected object as the dialogue refers to it.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    pub label: String,
    pub centroid: Option<Point3<f64>>,
}

impl From<&Detection> for Object {
    fn from(d: &Detection) -> Self {
        Self { label: d.label.clone(), centroid: d.centroid }
    }
}

/// What is being taught: the label the person gave, the label the model gave, where it is.
#[derive(Debug, Clone, PartialEq)]
pub struct Teach {
    pub label: String,
    /// Set when `label` is a class the model knows (a relabelling of a wrong detection).
    pub correction_of: Option<String>,
    pub seen_as: String,
    pub target: Point3<f64>,
    /// Collections of this lesson started so far (a failed one is retried `helix.retries` times).
    pub attempt: u32,
}

/// One step of "what do you see".
#[derive(Debug, Clone, PartialEq)]
pub enum ShowStep {
    /// Point-at request sent.
    Requested { request: u64 },
    /// Point-at motion of arm request `request` running.
    Moving { request: u64 },
    /// Saying the label while pointing.
    Saying { say: u64 },
}

/// One step of a fetch.
#[derive(Debug, Clone, PartialEq)]
pub enum FetchStep {
    PickRequested { request: u64 },
    /// The pick of arm request `request` running.
    Picking { request: u64, grasped: bool },
    HandOverRequested { request: u64 },
    HandingOver { request: u64 },
}

/// A change of what the robot knows, asked of the learner's registry.
#[derive(Debug, Clone, PartialEq)]
pub enum ClassChange {
    Forget { label: String },
    /// Back to registry version `to`, the one before the lesson of `label`.
    Undo { label: String, to: u64 },
}

impl ClassChange {
    pub fn label(&self) -> &str {
        match self {
            ClassChange::Forget { label } | ClassChange::Undo { label, .. } => label,
        }
    }
}

/// The last lesson, while "undo" can take it back.
#[derive(Debug, Clone, PartialEq)]
pub struct LastLesson {
    pub label: String,
    /// Model (registry) versions before and after it.
    pub before: u64,
    pub after: u64,
    /// When "I learned X" was said (ms).
    pub at: u64,
    /// The speech utterance that asked for it, if it was acted on as heard.
    pub utterance: Option<u64>,
}

/// The dialogue's state; every waiting state has the deadline (ms) of its wait.
#[derive(Debug, Clone, PartialEq)]
pub enum State {
    Idle,
    /// Saying a sentence, then idle.
    Speaking { say: u64, text: String, deadline: u64 },
    /// A request that needs perception, held until detections arrive again.
    WaitingForPerception { pending: Intent, deadline: u64 },
    /// Pointing at each detected object in turn and saying its label.
    Showing { objects: Vec<Object>, index: usize, step: ShowStep, deadline: u64 },
    /// Asking the gesture tracker what the person points at.
    AwaitingPointing { request: u64, label: String, deadline: u64 },
    /// Pointing was ambiguous: pointing at `first` and asking whether it was meant; `second` is
    /// the other candidate while it has not been asked about.
    Confirming { label: String, first: Object, second: Option<Object>, asking: Option<u64>, deadline: u64 },
    /// Collect request `collection` sent, naming helix arm request `request`, which is sent
    /// (`helix_sent`) once the detector's first status says it collects; each wait lasts the
    /// arm reply timeout.
    StartingCollection { request: u64, collection: u64, helix_sent: bool, teach: Teach, deadline: u64 },
    /// The arm runs the helix of arm request `request` while the detector crops the object.
    Collecting { teach: Teach, request: u64, collection: u64, arm_done: bool, views: u32, of: u32, crops: u32, deadline: u64 },
    /// The learner trains on the crops.
    Learning {
        teach: Teach,
        request: Option<u64>,
        /// Arm request of the helix still running, if its `Finished` has not arrived.
        helix: Option<u64>,
        since_version: u64,
        done_version: Option<u64>,
        /// The model carrying the label arrived; waiting for detections made with it.
        model_version: Option<u64>,
        phase: LearnStep,
        /// When to say the learning line if learning has not ended by then (said once).
        announce: Option<u64>,
        /// The learning line while it is being spoken: "I learned X" cuts it short.
        announcing: Option<u64>,
        deadline: u64,
    },
    /// Pick, then hand over.
    Fetching { label: String, step: FetchStep, deadline: u64 },
    /// "Shall I forget the X?" asked (`asking` until it has been spoken).
    ConfirmingForget { label: String, asking: Option<u64>, deadline: u64 },
    /// A forget or an undo sent to the learner's registry.
    ChangingClasses { request: u64, change: ClassChange, deadline: u64 },
    /// "Did you say the X?" asked about an unsure recognition (`asking` until spoken); `about`:
    /// the object "What is this?" asked about, when the unsure words were its name.
    /// `utterance`: the speech utterance asked about, right if the answer is yes.
    ConfirmingHeard { intent: Intent, about: Option<Object>, asking: Option<u64>, deadline: u64, utterance: Option<u64> },
    /// Pointing at an object it cannot name and asking "What is this?" (`asking` until spoken;
    /// `misheard`: an answer came that was not understood).
    Asking { object: Object, asking: Option<u64>, misheard: bool, deadline: u64 },
}

/// Where a lesson is, as the learner and the detector report it (the Learning state's detail).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LearnStep {
    /// The crops went to the learner; nothing heard back yet.
    CropsSent,
    Queued { position: u32 },
    Extracting,
    Training { progress: f32, loss: f32 },
    /// Trained; the model of this version is awaited.
    Trained { version: u64 },
    /// The model arrived; detections made with it are awaited.
    ModelArrived { version: u64 },
    /// Run again after the learner restarted.
    Resumed { attempt: u32 },
    /// The model came but no detection with it did in time.
    NoDetections,
}

impl std::fmt::Display for LearnStep {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LearnStep::CropsSent => write!(f, "crops sent"),
            LearnStep::Queued { position } => write!(f, "queued at {position}"),
            LearnStep::Extracting => write!(f, "extracting features"),
            LearnStep::Training { progress, loss } => write!(f, "training {:.0}%, loss {loss:.3}", f64::from(*progress) * 100.0),
            LearnStep::Trained { version } => write!(f, "trained, waiting for model {version}"),
            LearnStep::ModelArrived { version } => write!(f, "model {version} arrived, waiting for the detector to use it"),
            LearnStep::Resumed { attempt } => write!(f, "learning again after a restart (attempt {attempt})"),
            LearnStep::NoDetections => Ok(()),
        }
    }
}

impl State {
    /// The state's name as published in `InteractionState`.
    pub fn name(&self) -> &'static str {
        match self {
            State::Idle => "Idle",
            State::Speaking { .. } => "Speaking",
            State::WaitingForPerception { .. } => "WaitingForPerception",
            State::Showing { .. } => "Showing",
            State::AwaitingPointing { .. } => "AwaitingPointing",
            State::Confirming { .. } => "Confirming",
            State::StartingCollection { .. } => "StartingCollection",
            State::Collecting { .. } => "Collecting",
            State::Learning { .. } => "Learning",
            State::Fetching { .. } => "Fetching",
            State::ConfirmingForget { .. } => "ConfirmingForget",
            State::ChangingClasses { .. } => "ChangingClasses",
            State::ConfirmingHeard { .. } => "ConfirmingHeard",
            State::Asking { .. } => "Asking",
        }
    }

    fn deadline(&self) -> Option<u64> {
        match self {
            State::Idle => None,
            State::Speaking { deadline, .. }
            | State::WaitingForPerception { deadline, .. }
            | State::Showing { deadline, .. }
            | State::AwaitingPointing { deadline, .. }
            | State::Confirming { deadline, .. }
            | State::StartingCollection { deadline, .. }
            | State::Collecting { deadline, .. }
            | State::Learning { deadline, .. }
            | State::Fetching { deadline, .. }
            | State::ConfirmingForget { deadline, .. }
            | State::ChangingClasses { deadline, .. }
            | State::ConfirmingHeard { deadline, .. }
            | State::Asking { deadline, .. } => Some(*deadline),
        }
    }

    /// Human-readable detail: what the state is doing or waiting for.
    pub fn detail(&self) -> String {
        match self {
            State::Idle => "waiting for a request".into(),
            State::Speaking { text, .. } => format!("saying \"{text}\""),
            State::WaitingForPerception { pending, .. } => format!("waiting for perception to {}", describe(pending)),
            State::Showing { objects, index, step, .. } => {
                let Some(o) = objects.get(*index) else { return "done showing".into() };
                let at = o.centroid.map(|c| format!(" at {}", fmt_point(&c))).unwrap_or_default();
                let what = match step {
                    ShowStep::Requested { .. } | ShowStep::Moving { .. } => "pointing at",
                    ShowStep::Saying { .. } => "naming",
                };
                format!("{what} {}{at} ({} of {})", with_article(&o.label), index + 1, objects.len())
            }
            State::AwaitingPointing { label, .. } => format!("asking the gesture tracker which object is the {label}"),
            State::Confirming { first, second: Some(second), .. } => {
                format!("asking: this {} (or the {})", first.label, second.label)
            }
            State::Confirming { first, second: None, .. } => format!("asking: this {}", first.label),
            State::StartingCollection { teach, .. } => {
                format!("starting the helix around the {} at {}", teach.label, fmt_point(&teach.target))
            }
            State::Collecting { teach, views, of, crops, .. } => {
                format!("collecting the {}: view {views} of {of}, {crops} crops", teach.label)
            }
            State::Learning { teach, phase, .. } => match &teach.correction_of {
                Some(c) => format!("learning the {} (was {c}): {phase}", teach.label),
                None => format!("learning the {}: {phase}", teach.label),
            },
            State::Fetching { label, step, .. } => match step {
                FetchStep::PickRequested { .. } | FetchStep::Picking { grasped: false, .. } => format!("picking the {label}"),
                FetchStep::Picking { grasped: true, .. } => format!("lifting the {label}"),
                FetchStep::HandOverRequested { .. } | FetchStep::HandingOver { .. } => format!("handing over the {label}"),
            },
            State::ConfirmingForget { label, .. } => format!("asking whether to forget the {label}"),
            State::ChangingClasses { change: ClassChange::Forget { label }, .. } => format!("forgetting the {label}"),
            State::ChangingClasses { change: ClassChange::Undo { label, to }, .. } => {
                format!("taking back the lesson about the {label} (back to model {to})")
            }
            State::ConfirmingHeard { intent, .. } => format!("asking whether you said to {}", describe(intent)),
            State::Asking { object, .. } => {
                let at = object.centroid.map(|c| format!(" at {}", fmt_point(&c))).unwrap_or_default();
                format!("asking what the {}{at} is", object.label)
            }
        }
    }

    /// Waiting for the person's answer to a question the robot asked: a yes, no or wrong is an
    /// answer there (judged with `confirm.answer_*`).
    pub fn asks(&self) -> bool {
        matches!(self, State::Confirming { .. } | State::ConfirmingForget { .. } | State::ConfirmingHeard { .. } | State::Asking { .. })
    }

    /// Idle, or saying something with nothing after it.
    pub fn idle_like(&self) -> bool {
        matches!(self, State::Idle | State::Speaking { .. })
    }

    /// A new request cuts it short: "what do you see", waiting for the pointing, a question.
    pub fn interruptible(&self) -> bool {
        matches!(self, State::Showing { .. } | State::AwaitingPointing { .. }) || self.asks()
    }

    /// The arm points at something (sent home when the state is cut short).
    fn arm_out(&self) -> bool {
        matches!(
            self,
            State::Showing { .. } | State::Confirming { .. } | State::Asking { .. } | State::ConfirmingHeard { about: Some(_), .. }
        )
    }

    /// A long wait during which the person waits for the robot (the silence watchdog's states).
    fn person_waits(&self) -> bool {
        matches!(
            self,
            State::WaitingForPerception { .. }
                | State::StartingCollection { .. }
                | State::Collecting { .. }
                | State::Learning { .. }
                | State::Fetching { .. }
        )
    }

    /// Waiting on the reply to this arm request.
    fn arm_reply_due(&self) -> Option<u64> {
        match self {
            State::Showing { step: ShowStep::Requested { request }, .. }
            | State::StartingCollection { request, helix_sent: true, .. }
            | State::Fetching { step: FetchStep::PickRequested { request } | FetchStep::HandOverRequested { request }, .. } => {
                Some(*request)
            }
            _ => None,
        }
    }

    /// Waiting on the events of this arm request's motion.
    fn arm_motion(&self) -> Option<u64> {
        match self {
            State::Showing { step: ShowStep::Moving { request }, .. }
            | State::Collecting { request, .. }
            | State::Learning { helix: Some(request), .. }
            | State::Fetching { step: FetchStep::Picking { request, .. } | FetchStep::HandingOver { request }, .. } => {
                Some(*request)
            }
            _ => None,
        }
    }
}

fn describe(i: &Intent) -> String {
    match i {
        Intent::Bring { label } => format!("bring the {label}"),
        Intent::WhatDoYouSee => "say what it sees".into(),
        Intent::ThisIs { label } => format!("learn the {label}"),
        Intent::Undo => "undo the last lesson".into(),
        other => format!("{other:?}"),
    }
}

/// `(0.60, 0.10, 0.05)`.
pub fn fmt_point(p: &Point3<f64>) -> String {
    format!("({:.2}, {:.2}, {:.2})", p.x, p.y, p.z)
}

fn short(reason: &str) -> String {
    let r: String = reason.chars().filter(|c| !c.is_control()).take(MAX_REASON).collect();
    r.trim_end_matches('.').to_owned()
}

/// What the dialogue has done, for status and tests.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Counters {
    pub intents: u64,
    /// Requests started (bring, what do you see, this is).
    pub requests: u64,
    pub not_understood: u64,
    /// Of those, answered as too noisy (`confirm.noisy_below_db`).
    pub noisy_not_understood: u64,
    pub busy_refusals: u64,
    pub says: u64,
    pub spoken_failed: u64,
    pub arm_requests: u64,
    pub arm_rejected: u64,
    pub arm_failed: u64,
    pub pointing_queries: u64,
    pub confirmations: u64,
    pub collections: u64,
    pub learned: u64,
    pub fetched: u64,
    /// Waits that ran out (speech waits included).
    pub timeouts: u64,
    pub perception_lost: u64,
    pub stops: u64,
    /// Progress lines said by the silence watchdog.
    pub progress_lines: u64,
    /// Collections run again after a failure.
    pub collection_retries: u64,
    /// Fetches of a taught object found where it was taught, not by its label.
    pub fetched_by_memory: u64,
    /// Classes forgotten and lessons taken back by voice, and such changes that failed.
    pub forgotten: u64,
    pub undone: u64,
    pub classes_failed: u64,
    /// "Did you say ...?" asked about unsure recognitions; of them, answered "no" and
    /// corrected ("no, the X"); unsure words that could not be confirmed (not understood).
    pub heard_confirmations: u64,
    pub heard_denied: u64,
    pub heard_corrected: u64,
    pub unsure_dropped: u64,
    /// Times the robot added what the person can say after `help_after_misses` misses in a row.
    pub help_offered: u64,
    /// Speech utterances acted on as heard, sent to the speech actor to adapt to; of them, those
    /// the person then took back ("that's wrong", "undo", "stop" while it was carried out).
    pub heard_right: u64,
    pub heard_wrong: u64,
    /// "What is this?" asked about objects the robot could not name; answers that named the
    /// object; answers "I don't know", "no", or none.
    pub questions_asked: u64,
    pub answers_named: u64,
    pub answers_unknown: u64,
}

/// The interaction controller: state plus what it knows of the world.
#[derive(Debug, Clone)]
pub struct Dialogue {
    cfg: InteractionConfig,
    state: State,
    now: u64,
    next_id: u64,
    /// Classes of the latest model, background excluded.
    known: BTreeSet<String>,
    model_version: u64,
    detections: Vec<Detection>,
    last_detections: Option<u64>,
    perception_ok: bool,
    told_lost: bool,
    hand: Option<(u64, Point3<f64>)>,
    /// When the robot last said or finished saying something (ms), for the silence watchdog.
    last_said: u64,
    /// Where each class taught in this dialogue was when it was taught (latest lesson last).
    taught: Vec<(String, Point3<f64>)>,
    /// Pointing answers in a row that found nothing there.
    nothing_there: u32,
    /// Noes in a row to the only object near the pointing ray.
    denied: u32,
    /// Requests the learner resumed after its restart, with their labels.
    resumed: BTreeMap<u64, String>,
    /// The last lesson, for "undo".
    last_lesson: Option<LastLesson>,
    /// Objects the robot cannot name, for asking (`InteractionConfig::ask`).
    curiosity: Curiosity,
    /// When the person last said something (ms), so the robot does not ask over them.
    last_heard: u64,
    /// The last words came as speech over loud noise, so "not understood" says so.
    heard_noisy: bool,
    /// Words not understood or "Did you say ...?" denied since the robot last acted on a request.
    misses: u32,
    /// The speech utterance being handled, while it is.
    utterance: Option<u64>,
    /// The last utterance acted on as heard while the current one is handled (the command a yes
    /// confirmed, else the command itself), for the request it starts.
    acted_on: Option<u64>,
    /// The utterance that asked for the request being served or last served, acted on as heard.
    request_utterance: Option<u64>,
    /// The last "Did you say ...?" answered no: what it asked about, the no's utterance, when.
    last_denied: Option<(Intent, Option<u64>, u64)>,
    published: Option<(&'static str, String)>,
    request: u64,
    counters: Counters,
    out: Vec<Action>,
}

impl Dialogue {
    /// A dialogue in `Idle`; ids it gives to sentences and requests start at `first_id`.
    pub fn new(cfg: InteractionConfig, first_id: u64) -> Self {
        Self {
            cfg,
            state: State::Idle,
            now: 0,
            next_id: first_id,
            known: BTreeSet::new(),
            model_version: 0,
            detections: Vec::new(),
            last_detections: None,
            perception_ok: false,
            told_lost: false,
            hand: None,
            last_said: 0,
            taught: Vec::new(),
            nothing_there: 0,
            denied: 0,
            resumed: BTreeMap::new(),
            last_lesson: None,
            curiosity: Curiosity::default(),
            last_heard: 0,
            heard_noisy: false,
            utterance: None,
            acted_on: None,
            request_utterance: None,
            last_denied: None,
            misses: 0,
            published: None,
            request: 0,
            counters: Counters::default(),
            out: Vec::new(),
        }
    }

    pub fn state(&self) -> &State {
        &self.state
    }

    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// Number of the request being served (0 before the first).
    pub fn request(&self) -> u64 {
        self.request
    }

    /// Classes the robot can name: the model's and any it sees now.
    pub fn known(&self) -> BTreeSet<String> {
        let mut k = self.known.clone();
        k.extend(self.detections.iter().map(|d| d.label.clone()));
        k
    }

    pub fn perception_ok(&self) -> bool {
        self.perception_ok
    }

    /// The state to publish at start.
    pub fn start(&mut self) -> Vec<Action> {
        self.publish_state();
        std::mem::take(&mut self.out)
    }

    /// Advances the machine to `now_ms` (a monotonic clock) with one event.
    pub fn handle(&mut self, now_ms: u64, event: Event) -> Vec<Action> {
        self.now = self.now.max(now_ms);
        match event {
            Event::Tick => self.on_tick(),
            Event::Intent(i) => {
                self.last_heard = self.now;
                self.heard_noisy = false;
                self.on_intent(i)
            }
            Event::Heard { intent, source, utterance } => {
                self.last_heard = self.now;
                self.utterance = utterance.filter(|_| matches!(source, hri_protocol::UtteranceSource::Speech { .. }));
                self.on_heard(intent, source);
                self.utterance = None;
                self.acted_on = None;
            }
            Event::Detections(d) => self.on_detections(d),
            Event::Model(m) => self.on_model(m),
            Event::Hand(h) => self.hand = Some((self.now, h)),
            Event::Spoken(s) => self.on_spoken(s),
            Event::ArmReply { request_id, result } => self.on_arm_reply(request_id, result),
            Event::Arm(e) => self.on_arm_event(e),
            Event::Pointing { request_id, result } => self.on_pointing(request_id, result),
            Event::Collection(c) => self.on_collection(c),
            Event::Learner(l) => self.on_learner(l),
            Event::Classes { request_id, result } => self.on_classes_reply(request_id, result),
        }
        self.publish_state();
        std::mem::take(&mut self.out)
    }

    // ---- plumbing -------------------------------------------------------------------------

    fn id(&mut self) -> u64 {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1);
        id
    }

    fn go(&mut self, s: State) {
        self.state = s;
        self.publish_state();
    }

    fn publish_state(&mut self) {
        let name = self.state.name();
        let mut detail = self.state.detail();
        if !self.perception_ok {
            detail.push_str("; perception lost");
        }
        let detail = hri_protocol::validate::fit_text(&detail);
        if self.published.as_ref().is_some_and(|(n, d)| *n == name && *d == detail) {
            return;
        }
        self.published = Some((name, detail.clone()));
        self.out.push(Action::State { name, detail });
    }

    fn say_text(&mut self, text: String, interrupt: bool) -> u64 {
        let id = self.id();
        self.counters.says += 1;
        self.last_said = self.now;
        self.out.push(Action::Say(Say { id, text, interrupt }));
        id
    }

    /// Renders sentence `template` with `vars` and says it without waiting.
    fn say(&mut self, template: &str, vars: &[(&str, &str)]) -> u64 {
        self.say_text(render(template, vars), false)
    }

    /// Says it and waits for it to be spoken, then idles.
    fn speak(&mut self, template: &str, vars: &[(&str, &str)]) {
        self.speak_over(template, vars, false);
    }

    /// [`Self::speak`], cutting short what is being said when `interrupt`.
    fn speak_over(&mut self, template: &str, vars: &[(&str, &str)], interrupt: bool) {
        let text = render(template, vars);
        let say = self.say_text(text.clone(), interrupt);
        let deadline = self.now + self.cfg.timeouts.speak_ms;
        self.go(State::Speaking { say, text, deadline });
    }

    /// When a question just asked runs out: its saying, then the wait for the answer.
    fn question_deadline(&self) -> u64 {
        self.now + self.cfg.timeouts.speak_ms + self.cfg.timeouts.confirm_ms
    }

    /// When an arm request sent now is given up on without a reply.
    fn arm_reply_deadline(&self) -> u64 {
        self.now + self.cfg.timeouts.arm_reply_ms + self.cfg.tick_ms
    }

    fn arm(&mut self, command: ArmCommand) -> u64 {
        let request_id = self.id();
        self.arm_as(request_id, command);
        request_id
    }

    /// Sends `command` as arm request `request_id` (chosen earlier with [`Dialogue::id`]).
    fn arm_as(&mut self, request_id: u64, command: ArmCommand) {
        self.counters.arm_requests += 1;
        self.out.push(Action::Arm(ArmRequest { request_id, command }));
    }

    fn home(&mut self) {
        self.arm(ArmCommand::Home);
    }

    fn sentences(&self) -> &crate::config::Sentences {
        &self.cfg.sentences
    }

    fn is_known(&self, label: &str) -> bool {
        self.known.contains(label) || self.detections.iter().any(|d| d.label == label)
    }
}
