//! The dialogue of Fig. 1 as a finite-state machine without the bus: [`Dialogue::handle`]
//! takes the time and one [`Event`] and returns the [`Action`]s to carry out, so every
//! interaction (verbal, ground-truth world representation, correct, collection, learning,
//! fetch) is unit-tested as a transition table.
//!
//! Every wait has a deadline in its [`State`]; the clock arrives as [`Event::Tick`]. Arm
//! queries and pointing queries are answered by [`Event::ArmReply`] and [`Event::Pointing`]
//! with the request id the machine chose; arm events that arrive before the reply that names
//! their motion are kept and replayed.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use hri_protocol::{
    ArmCommand, ArmEvent, ArmEventKind, ArmReply, ArmRequest, CameraId, CollectPhase, CollectRequest,
    CollectionStatus, Detection, Detections, Intent, LearnPhase, LearnerStatus, ModelUpdate, PointedObject,
    PointingOutcome, PointingRequest, PointingTarget, Say, Spoken, SpokenOutcome,
};
use nalgebra::Point3;

use crate::config::{render, with_article, InteractionConfig};

/// Arm events kept while their motion's reply is on its way.
const EARLY_ARM_EVENTS: usize = 32;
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
    Intent(Intent),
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
    /// Publish `InteractionState` on `keys::interaction_state`.
    State { name: &'static str, detail: String },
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
    /// Point-at motion running.
    Moving { motion: u64 },
    /// Saying the label while pointing.
    Saying { say: u64 },
}

/// One step of a fetch.
#[derive(Debug, Clone, PartialEq)]
pub enum FetchStep {
    PickRequested { request: u64 },
    Picking { motion: u64, grasped: bool },
    HandOverRequested { request: u64 },
    HandingOver { motion: u64 },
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
    /// Helix request sent.
    StartingCollection { request: u64, teach: Teach, deadline: u64 },
    /// The arm runs the helix while the detector crops the object.
    Collecting { teach: Teach, motion: u64, collection: u64, arm_done: bool, views: u32, of: u32, crops: u32, deadline: u64 },
    /// The learner trains on the crops.
    Learning {
        teach: Teach,
        request: Option<u64>,
        /// Helix motion still running, if its `Finished` has not arrived.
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
            | State::Fetching { deadline, .. } => Some(*deadline),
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
        }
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

    /// Waiting on this arm motion's events.
    fn motion(&self) -> Option<u64> {
        match self {
            State::Showing { step: ShowStep::Moving { motion }, .. }
            | State::Collecting { motion, .. }
            | State::Learning { helix: Some(motion), .. }
            | State::Fetching { step: FetchStep::Picking { motion, .. } | FetchStep::HandingOver { motion }, .. } => {
                Some(*motion)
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
    early_arm: VecDeque<ArmEvent>,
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
            early_arm: VecDeque::new(),
            last_said: 0,
            taught: Vec::new(),
            nothing_there: 0,
            denied: 0,
            resumed: BTreeMap::new(),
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
            Event::Intent(i) => self.on_intent(i),
            Event::Detections(d) => self.on_detections(d),
            Event::Model(m) => self.on_model(m),
            Event::Hand(h) => self.hand = Some((self.now, h)),
            Event::Spoken(s) => self.on_spoken(s),
            Event::ArmReply { request_id, result } => self.on_arm_reply(request_id, result),
            Event::Arm(e) => self.on_arm_event(e),
            Event::Pointing { request_id, result } => self.on_pointing(request_id, result),
            Event::Collection(c) => self.on_collection(c),
            Event::Learner(l) => self.on_learner(l),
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

    fn arm(&mut self, command: ArmCommand) -> u64 {
        let request_id = self.id();
        self.counters.arm_requests += 1;
        self.out.push(Action::Arm(ArmRequest { request_id, command }));
        request_id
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

    // ---- the clock and perception ---------------------------------------------------------

    fn on_tick(&mut self) {
        let fresh = self.last_detections.is_some_and(|t| self.now.saturating_sub(t) <= self.cfg.perception_stale_ms);
        if self.perception_ok && !fresh {
            self.perception_ok = false;
            self.counters.perception_lost += 1;
            if self.cfg.announce_perception {
                self.told_lost = true;
                let t = self.sentences().perception_lost.clone();
                self.say(&t, &[]);
            }
        }
        if let State::Learning { teach, announce, .. } = &mut self.state {
            if announce.is_some_and(|at| self.now >= at) {
                *announce = None;
                let label = teach.label.clone();
                let t = self.sentences().learning.clone();
                let id = self.say(&t, &[("label", &label)]);
                if let State::Learning { announcing, .. } = &mut self.state {
                    *announcing = Some(id);
                }
            }
        }
        if self.state.deadline().is_some_and(|d| self.now >= d) {
            self.counters.timeouts += 1;
            self.on_timeout();
        } else if self.state.person_waits() && self.now.saturating_sub(self.last_said) >= self.cfg.timeouts.silence_ms {
            self.counters.progress_lines += 1;
            let (t, what) = (self.sentences().progress.clone(), self.state.detail());
            self.say(&t, &[("what", &what)]);
        }
    }

    /// What the person can do after the current activity fails.
    fn next_step(&self) -> String {
        let s = self.sentences();
        match &self.state {
            State::AwaitingPointing { .. }
            | State::Confirming { .. }
            | State::StartingCollection { .. }
            | State::Collecting { .. }
            | State::Learning { .. } => s.next_teach.clone(),
            State::Fetching { label, .. } => render(&s.next_fetch, &[("label", label)]),
            _ => s.next_ask.clone(),
        }
    }

    fn on_detections(&mut self, d: Detections) {
        if d.camera != CameraId::Kinect {
            return;
        }
        let table = &self.cfg.table;
        self.detections = d.detections.into_iter().filter(|x| x.centroid.is_none_or(|c| table.contains(&c))).collect();
        self.last_detections = Some(self.now);
        if let State::Learning { model_version: Some(v), .. } = &self.state {
            if d.model_version >= *v {
                self.learned();
            }
        }
        if self.perception_ok {
            return;
        }
        self.perception_ok = true;
        if self.told_lost {
            self.told_lost = false;
            let t = self.sentences().perception_back.clone();
            self.say(&t, &[]);
        }
        if let State::WaitingForPerception { pending, .. } = &self.state {
            let pending = pending.clone();
            self.state = State::Idle;
            self.start_request(pending);
        }
    }

    fn on_model(&mut self, m: ModelInfo) {
        if m.version < self.model_version {
            return;
        }
        self.model_version = m.version;
        self.known = m.classes.iter().cloned().collect();
        if let State::Learning { teach, since_version, done_version, .. } = &self.state {
            let arrived = self.known.contains(&teach.label)
                && (m.version > *since_version || done_version.is_some_and(|v| m.version >= v));
            if arrived {
                self.model_arrived(m.version);
            }
        }
    }

    /// The model with the label is there: the robot says it learned once the detector sees
    /// with it, so that "bring me the X" right after finds it.
    fn model_arrived(&mut self, version: u64) {
        if !self.cfg.wait_for_new_detections {
            return self.learned();
        }
        let (now, wait) = (self.now, self.cfg.timeouts.model_update_ms);
        if let State::Learning { model_version, phase, deadline, .. } = &mut self.state {
            if model_version.is_none() {
                *model_version = Some(version);
                *phase = LearnStep::ModelArrived { version };
                *deadline = now + wait;
            }
        }
    }

    // ---- speech in and out ----------------------------------------------------------------

    fn on_spoken(&mut self, s: Spoken) {
        self.last_said = self.now;
        if matches!(s.outcome, SpokenOutcome::Failed { .. }) {
            self.counters.spoken_failed += 1;
        }
        match &mut self.state {
            State::Speaking { say, .. } if *say == s.id => self.go(State::Idle),
            State::Showing { step: ShowStep::Saying { say }, objects, index, .. } if *say == s.id => {
                let (objects, next) = (std::mem::take(objects), *index + 1);
                self.show_step(objects, next);
            }
            State::Confirming { asking, deadline, .. } if *asking == Some(s.id) => {
                *asking = None;
                *deadline = self.now + self.cfg.timeouts.confirm_ms;
            }
            State::Learning { announcing, .. } if *announcing == Some(s.id) => *announcing = None,
            _ => {}
        }
    }

    fn on_intent(&mut self, intent: Intent) {
        self.counters.intents += 1;
        let s = self.sentences().clone();
        let idle_like = matches!(self.state, State::Idle | State::Speaking { .. });
        let interruptible =
            matches!(self.state, State::Showing { .. } | State::AwaitingPointing { .. } | State::Confirming { .. });
        let arm_out = matches!(self.state, State::Showing { .. } | State::Confirming { .. });
        match intent {
            Intent::Stop => {
                self.counters.stops += 1;
                self.arm(ArmCommand::Stop);
                let text = render(&s.stopped, &[]);
                let say = self.say_text(text.clone(), true);
                let deadline = self.now + self.cfg.timeouts.speak_ms;
                self.go(State::Speaking { say, text, deadline });
            }
            Intent::Help => {
                if idle_like {
                    self.speak(&s.help, &[]);
                } else {
                    self.say(&s.help, &[]);
                }
            }
            Intent::NotUnderstood { .. } => {
                self.counters.not_understood += 1;
                if idle_like {
                    self.speak(&s.not_understood, &[]);
                } else {
                    self.say(&s.not_understood, &[]);
                }
            }
            Intent::Yes | Intent::No if matches!(self.state, State::Confirming { .. }) => {
                self.confirm(intent == Intent::Yes);
            }
            Intent::Yes => {
                if idle_like {
                    self.speak(&s.nothing_to_confirm, &[]);
                } else {
                    self.say(&s.nothing_to_confirm, &[]);
                }
            }
            Intent::Wrong | Intent::No => {
                if idle_like || matches!(self.state, State::WaitingForPerception { .. }) {
                    self.speak(&s.sorry_correct, &[]);
                } else if interruptible {
                    if arm_out {
                        self.home();
                    }
                    self.speak(&s.sorry_correct, &[]);
                } else {
                    self.home();
                    self.speak(&s.sorry_abort, &[]);
                }
            }
            request @ (Intent::Bring { .. } | Intent::WhatDoYouSee | Intent::ThisIs { .. }) => {
                if idle_like {
                    self.start_request(request);
                } else if interruptible {
                    if arm_out {
                        self.home();
                    }
                    self.state = State::Idle;
                    self.start_request(request);
                } else if let State::WaitingForPerception { pending, .. } = &mut self.state {
                    *pending = request;
                } else {
                    self.counters.busy_refusals += 1;
                    let what = self.state.detail();
                    self.say(&s.busy, &[("what", &what)]);
                }
            }
        }
    }

    fn start_request(&mut self, request: Intent) {
        self.request += 1;
        self.counters.requests += 1;
        if !self.perception_ok {
            self.told_lost = true;
            let t = self.sentences().perception_wait.clone();
            self.say(&t, &[]);
            let deadline = self.now + self.cfg.timeouts.perception_wait_ms;
            self.go(State::WaitingForPerception { pending: request, deadline });
            return;
        }
        match request {
            Intent::Bring { label } => self.bring(label),
            Intent::WhatDoYouSee => self.show(),
            Intent::ThisIs { label } => {
                let request = self.id();
                self.counters.pointing_queries += 1;
                self.out.push(Action::Point(PointingRequest { id: request }));
                let deadline = self.now + self.cfg.timeouts.pointing_ms + self.cfg.tick_ms;
                self.go(State::AwaitingPointing { request, label, deadline });
            }
            other => self.on_intent(other),
        }
    }

    // ---- fetch ----------------------------------------------------------------------------

    fn bring(&mut self, label: String) {
        let s = self.sentences().clone();
        let a = with_article(&label);
        if !self.is_known(&label) {
            return self.speak(&s.dont_know, &[("label", &label), ("a_label", &a)]);
        }
        let seen: Vec<&Detection> = self.detections.iter().filter(|d| d.label == label).collect();
        let best_of = |ds: &[&Detection]| {
            ds.iter().filter_map(|d| d.centroid.map(|c| (d.score, c))).max_by(|x, y| x.0.total_cmp(&y.0)).map(|(_, c)| c)
        };
        // Where this dialogue taught the class: a detection of it there first; with none, the
        // object standing there (the new class may not win on it yet from the fixed camera).
        let spot = self.taught.iter().rev().find(|(l, _)| *l == label).map(|(_, p)| *p);
        let r = self.cfg.memory_radius;
        let near = |d: &&Detection| spot.zip(d.centroid).is_some_and(|(p, c)| (c - p).norm() <= r);
        let at_spot: Vec<&Detection> = seen.iter().copied().filter(near).collect();
        let remembered = match spot {
            Some(p) if at_spot.is_empty() => self
                .detections
                .iter()
                .filter(near)
                .filter_map(|d| d.centroid)
                .min_by(|a, b| (a - p).norm().total_cmp(&(b - p).norm())),
            _ => None,
        };
        let best = best_of(&at_spot).or(best_of(&seen));
        let (seen_any, best, from_memory) = match remembered {
            Some(c) => (true, Some(c), true),
            None => (!seen.is_empty(), best, false),
        };
        match (seen_any, best) {
            (false, _) => self.speak(&s.cannot_see, &[("label", &label), ("a_label", &a)]),
            (true, None) => self.speak(&s.no_location, &[("label", &label)]),
            (true, Some(target)) => {
                if from_memory {
                    self.counters.fetched_by_memory += 1;
                    self.say(&s.bring_from_memory, &[("label", &label)]);
                } else {
                    self.say(&s.bring_start, &[("label", &label)]);
                }
                let request = self.arm(ArmCommand::Pick { target });
                let deadline = self.now + self.cfg.timeouts.arm_reply_ms + self.cfg.tick_ms;
                self.go(State::Fetching { label, step: FetchStep::PickRequested { request }, deadline });
            }
        }
    }

    // ---- ground-truth world representation ------------------------------------------------

    fn show(&mut self) {
        let mut objects: Vec<(f32, Object)> = self.detections.iter().map(|d| (d.bbox.x, Object::from(d))).collect();
        objects.sort_by(|a, b| a.0.total_cmp(&b.0));
        let objects: Vec<Object> = objects.into_iter().map(|(_, o)| o).take(self.cfg.max_shown).collect();
        let s = self.sentences().clone();
        if objects.is_empty() {
            return self.speak(&s.see_nothing, &[]);
        }
        self.say(&s.show_intro, &[]);
        self.show_step(objects, 0);
    }

    fn show_step(&mut self, objects: Vec<Object>, index: usize) {
        let Some(o) = objects.get(index).cloned() else {
            self.home();
            return self.go(State::Idle);
        };
        match o.centroid {
            Some(target) => {
                let request = self.arm(ArmCommand::PointAt { target, standoff: self.cfg.point_standoff });
                let deadline = self.now + self.cfg.timeouts.arm_reply_ms + self.cfg.tick_ms;
                self.go(State::Showing { objects, index, step: ShowStep::Requested { request }, deadline });
            }
            None => {
                let t = self.sentences().show_no_centroid.clone();
                let say = self.say(&t, &[("label", &o.label), ("a_label", &with_article(&o.label))]);
                let deadline = self.now + self.cfg.timeouts.speak_ms;
                self.go(State::Showing { objects, index, step: ShowStep::Saying { say }, deadline });
            }
        }
    }

    // ---- correct --------------------------------------------------------------------------

    fn on_pointing(&mut self, request_id: u64, result: Result<PointingTarget, String>) {
        let State::AwaitingPointing { request, label, .. } = &self.state else { return };
        if *request != request_id {
            return;
        }
        let label = label.clone();
        let s = self.sentences().clone();
        let target = match result {
            Ok(t) => t,
            Err(reason) => return self.speak(&s.pointing_failed, &[("reason", &short(&reason))]),
        };
        if !matches!(target.outcome, PointingOutcome::NothingThere) {
            self.nothing_there = 0;
        }
        match target.outcome {
            PointingOutcome::Target(PointedObject { detection, angle_deg }) if angle_deg > self.cfg.confirm_angle_deg => {
                // Far off the ray: perhaps the object meant is one the fixed camera does not see.
                self.counters.confirmations += 1;
                self.ask_about(label, Object::from(&detection), None, &s.ask_ambiguous);
            }
            PointingOutcome::Target(PointedObject { detection, .. }) => self.teach(label, Object::from(&detection)),
            PointingOutcome::Ambiguous { first, second } => {
                self.counters.confirmations += 1;
                let (first, second) = (Object::from(&first.detection), Object::from(&second.detection));
                self.ask_about(label, first, Some(second), &s.ask_ambiguous);
            }
            PointingOutcome::NothingThere => {
                // Twice nothing: the object may lie where the fixed camera cannot see it well.
                self.nothing_there += 1;
                let t = if self.nothing_there >= 2 { &s.nothing_there_move } else { &s.nothing_there };
                self.speak(t, &[]);
            }
            PointingOutcome::NoPerson => self.speak(&s.no_person, &[]),
        }
    }

    /// Yes: the object pointed at is the one. No: point at the other candidate and ask about
    /// it, or, when both were denied, ask the person to point again.
    fn confirm(&mut self, yes: bool) {
        let State::Confirming { label, first, second, .. } = &self.state else { return };
        let label = label.clone();
        if yes {
            let chosen = first.clone();
            return self.teach(label, chosen);
        }
        let s = self.sentences().clone();
        let Some(other) = second.clone() else {
            self.home();
            // Twice no to what lies near the ray: the object may be where the camera cannot see it.
            self.denied += 1;
            if self.denied >= 2 {
                return self.speak(&s.nothing_there_move, &[]);
            }
            return self.speak(&s.not_that, &[("label", &label)]);
        };
        self.ask_about(label, other, None, &s.ask_ambiguous_other);
    }

    /// Points at `asked` and asks `template` about it (`{first}`: its label, `{second}`: the
    /// other candidate's, or its own when none is left), then waits for yes or no.
    fn ask_about(&mut self, label: String, asked: Object, other: Option<Object>, template: &str) {
        if let Some(target) = asked.centroid {
            self.arm(ArmCommand::PointAt { target, standoff: self.cfg.point_standoff });
        }
        let second = other.as_ref().map_or(asked.label.as_str(), |o| o.label.as_str()).to_owned();
        let asking = self.say(template, &[("first", &asked.label), ("second", &second)]);
        let deadline = self.now + self.cfg.timeouts.speak_ms + self.cfg.timeouts.confirm_ms;
        self.go(State::Confirming { label, first: asked, second: other, asking: Some(asking), deadline });
    }

    fn teach(&mut self, label: String, object: Object) {
        self.denied = 0;
        let s = self.sentences().clone();
        let a = with_article(&label);
        let Some(target) = object.centroid else {
            return self.speak(&s.no_location, &[("label", &object.label)]);
        };
        if object.label == label {
            self.home();
            return self.speak(&s.already_known, &[("label", &label), ("a_label", &a)]);
        }
        // A depth blob the model has no name for is no wrong label to correct.
        let unnamed = object.label == hri_protocol::UNKNOWN_OBJECT;
        let correction_of = (self.is_known(&label) && !unnamed).then(|| object.label.clone());
        match &correction_of {
            Some(other) => {
                let a_other = with_article(other);
                self.say(&s.correction, &[("label", &label), ("a_label", &a), ("other", other), ("a_other", &a_other)])
            }
            None => self.say(&s.new_class, &[("label", &label), ("a_label", &a), ("other", &object.label)]),
        };
        self.start_collection(Teach { label, correction_of, seen_as: object.label, target, attempt: 0 });
    }

    /// Asks the arm for the helix around the lesson's target.
    fn start_collection(&mut self, mut teach: Teach) {
        let h = self.cfg.helix.clone();
        let request = self.arm(ArmCommand::CollectHelix {
            center: teach.target,
            radius: h.radius,
            pitch: h.pitch,
            turns: h.turns,
            views: h.views,
        });
        teach.attempt += 1;
        let deadline = self.now + self.cfg.timeouts.arm_reply_ms + self.cfg.tick_ms;
        self.go(State::StartingCollection { request, teach, deadline });
    }

    /// A collection failed: run it again while retries are left, else say so and ask the person.
    fn collection_failed(&mut self, teach: Teach, reason: &str) {
        let s = self.sentences().clone();
        if teach.attempt <= self.cfg.helix.retries {
            self.counters.collection_retries += 1;
            self.say(&s.collect_retry, &[("label", &teach.label), ("reason", reason)]);
            return self.start_collection(teach);
        }
        self.home();
        let label = teach.label.clone();
        self.speak(&s.collect_failed, &[("label", &label), ("reason", reason), ("next", &s.next_teach)]);
    }

    // ---- the arm --------------------------------------------------------------------------

    fn on_arm_reply(&mut self, request_id: u64, result: Result<ArmReply, String>) {
        let waiting = match &self.state {
            State::Showing { step: ShowStep::Requested { request }, .. }
            | State::StartingCollection { request, .. }
            | State::Fetching { step: FetchStep::PickRequested { request } | FetchStep::HandOverRequested { request }, .. } => {
                *request == request_id
            }
            _ => false,
        };
        if !waiting {
            if let Ok(ArmReply::Rejected { reason }) = &result {
                self.counters.arm_rejected += 1;
                tracing::debug!(request_id, reason = %reason, "untracked arm request rejected");
            }
            return;
        }
        let s = self.sentences().clone();
        let motion = match result {
            Ok(ArmReply::Accepted { motion_id, .. }) => motion_id,
            Ok(ArmReply::Rejected { reason }) => {
                self.counters.arm_rejected += 1;
                let reason = short(&reason);
                if let State::Showing { objects, index, .. } = &self.state {
                    let (objects, index) = (objects.clone(), *index);
                    let o = &objects[index];
                    let say = self.say(&s.show_unreachable, &[("a_label", &with_article(&o.label)), ("reason", &reason)]);
                    let deadline = self.now + self.cfg.timeouts.speak_ms;
                    return self.go(State::Showing { objects, index, step: ShowStep::Saying { say }, deadline });
                }
                if let State::StartingCollection { teach, .. } = &self.state {
                    let label = teach.label.clone();
                    tracing::warn!(label = %label, reason = %reason, "helix collection refused by the arm");
                    return self.speak(&s.collect_unreachable, &[("label", &label), ("reason", &reason)]);
                }
                let next = self.next_step();
                return self.speak(&s.arm_rejected, &[("reason", &reason), ("next", &next)]);
            }
            Err(reason) => {
                let next = self.next_step();
                self.home();
                return self.speak(&s.arm_no_answer, &[("reason", &short(&reason)), ("next", &next)]);
            }
        };
        let planned = match &result {
            Ok(ArmReply::Accepted { views, arc_deg, .. }) => Some((*views, *arc_deg)),
            _ => None,
        };
        let now = self.now;
        let t = self.cfg.timeouts.clone();
        match std::mem::replace(&mut self.state, State::Idle) {
            State::Showing { objects, index, .. } => self.go(State::Showing {
                objects,
                index,
                step: ShowStep::Moving { motion },
                deadline: now + t.point_ms,
            }),
            State::StartingCollection { teach, .. } => {
                let collection = self.id();
                self.counters.collections += 1;
                self.out.push(Action::Collect(CollectRequest {
                    collection_id: collection,
                    motion_id: motion,
                    label: teach.label.clone(),
                    correction_of: teach.correction_of.clone(),
                    target: teach.target,
                }));
                let asked = self.cfg.helix.views;
                let of = match planned {
                    Some((views, arc_deg)) if views > 0 && views < asked => {
                        let side = if arc_deg < 150.0 { "one side" } else { "part of the way around" };
                        let n = views.to_string();
                        self.say(&s.collect_partial, &[("label", &teach.label), ("side", side), ("views", &n)]);
                        views
                    }
                    _ => {
                        self.say(&s.looking, &[("label", &teach.label)]);
                        asked
                    }
                };
                self.go(State::Collecting {
                    teach,
                    motion,
                    collection,
                    arm_done: false,
                    views: 0,
                    of,
                    crops: 0,
                    deadline: now + t.collect_ms,
                });
            }
            State::Fetching { label, step: FetchStep::PickRequested { .. }, .. } => self.go(State::Fetching {
                label,
                step: FetchStep::Picking { motion, grasped: false },
                deadline: now + t.pick_ms,
            }),
            State::Fetching { label, .. } => {
                self.go(State::Fetching { label, step: FetchStep::HandingOver { motion }, deadline: now + t.hand_over_ms })
            }
            other => self.state = other,
        }
        let early: Vec<ArmEvent> = self.early_arm.iter().filter(|e| e.motion_id == motion).cloned().collect();
        self.early_arm.retain(|e| e.motion_id != motion);
        for e in early {
            self.on_arm_event(e);
        }
    }

    fn on_arm_event(&mut self, e: ArmEvent) {
        if self.state.motion() != Some(e.motion_id) {
            if matches!(e.kind, ArmEventKind::Failed { .. }) {
                self.counters.arm_failed += 1;
            }
            self.early_arm.push_back(e);
            while self.early_arm.len() > EARLY_ARM_EVENTS {
                self.early_arm.pop_front();
            }
            return;
        }
        let s = self.sentences().clone();
        let failure = match &e.kind {
            ArmEventKind::Failed { reason } => Some(short(reason)),
            ArmEventKind::Preempted => Some("another motion replaced mine".to_owned()),
            _ => None,
        };
        if let Some(reason) = failure {
            self.counters.arm_failed += 1;
            if let State::Learning { helix, .. } = &mut self.state {
                *helix = None;
                return;
            }
            if let State::Collecting { teach, crops, .. } = &self.state {
                // Too few views to learn from: look again (the crops so far are dropped).
                if *crops == 0 {
                    let teach = teach.clone();
                    let why = format!("my arm stopped: {reason}");
                    return self.collection_failed(teach, &why);
                }
            }
            let next = self.next_step();
            self.home();
            return self.speak(&s.arm_failed, &[("reason", &reason), ("next", &next)]);
        }
        let now = self.now;
        match (&mut self.state, e.kind) {
            (State::Showing { objects, index, .. }, ArmEventKind::Finished) => {
                let (objects, index) = (std::mem::take(objects), *index);
                let o = &objects[index];
                let say = self.say(&s.show_item, &[("label", &o.label), ("a_label", &with_article(&o.label))]);
                let deadline = now + self.cfg.timeouts.speak_ms;
                self.go(State::Showing { objects, index, step: ShowStep::Saying { say }, deadline });
            }
            (State::Collecting { views, of: total, .. }, ArmEventKind::ViewReached { index, of, .. }) => {
                *views = (*views).max(index + 1);
                *total = of;
            }
            (State::Collecting { arm_done, .. }, ArmEventKind::Finished) => {
                *arm_done = true;
                self.home();
            }
            (State::Learning { helix, .. }, ArmEventKind::Finished) => {
                *helix = None;
                self.home();
            }
            (State::Fetching { step: FetchStep::Picking { grasped, .. }, .. }, ArmEventKind::Grasped) => *grasped = true,
            (State::Fetching { label, step: FetchStep::Picking { .. }, .. }, ArmEventKind::Finished) => {
                let label = label.clone();
                let hand = self.hand.filter(|(t, _)| now.saturating_sub(*t) <= self.cfg.skeleton_max_age_ms);
                match hand {
                    Some((_, to)) => {
                        let request = self.arm(ArmCommand::HandOver { to });
                        let deadline = now + self.cfg.timeouts.arm_reply_ms + self.cfg.tick_ms;
                        self.go(State::Fetching { label, step: FetchStep::HandOverRequested { request }, deadline });
                    }
                    None => self.speak(&s.no_hand, &[("label", &label)]),
                }
            }
            (State::Fetching { label, step: FetchStep::HandingOver { .. }, .. }, ArmEventKind::Finished) => {
                let label = label.clone();
                self.counters.fetched += 1;
                self.speak(&s.here_is, &[("label", &label)]);
                self.home();
            }
            _ => {}
        }
    }

    // ---- collection and learning ----------------------------------------------------------

    fn on_collection(&mut self, c: CollectionStatus) {
        let State::Collecting { collection, views, of, crops, .. } = &mut self.state else { return };
        if *collection != c.collection_id {
            return;
        }
        (*views, *of, *crops) = (c.views, c.of, c.crops);
        match c.phase {
            CollectPhase::Collecting => {}
            CollectPhase::Sent { request_id } => self.enter_learning(Some(request_id)),
            CollectPhase::Failed { reason } => {
                let State::Collecting { teach, .. } = &self.state else { return };
                let teach = teach.clone();
                self.collection_failed(teach, &short(&reason));
            }
        }
    }

    fn enter_learning(&mut self, request: Option<u64>) {
        let State::Collecting { teach, motion, arm_done, .. } = std::mem::replace(&mut self.state, State::Idle) else {
            return;
        };
        let deadline = self.now + self.cfg.timeouts.learn_ms;
        self.go(State::Learning {
            teach,
            request,
            helix: (!arm_done).then_some(motion),
            since_version: self.model_version,
            done_version: None,
            model_version: None,
            phase: LearnStep::CropsSent,
            announce: Some(self.now + self.cfg.timeouts.learning_line_ms),
            announcing: None,
            deadline,
        });
    }

    fn on_learner(&mut self, l: LearnerStatus) {
        if let State::Collecting { teach, .. } = &self.state {
            if teach.label == l.label {
                self.enter_learning(Some(l.request_id));
            }
        }
        if let LearnPhase::Resumed { .. } = l.phase {
            self.resumed.insert(l.request_id, l.label.clone());
        }
        // Ours: the request being waited for (or, before its id is known, its label).
        let waited_on = match &self.state {
            State::Learning { request: Some(r), .. } => *r == l.request_id,
            State::Learning { request: None, teach, .. } => teach.label == l.label,
            _ => false,
        };
        if !waited_on {
            return self.resumed_outcome(&l);
        }
        let (model_version, now, wait_model) = (self.model_version, self.now, self.cfg.timeouts.model_update_ms);
        let State::Learning { teach, request, phase, done_version, deadline, announce, .. } = &mut self.state else {
            return;
        };
        *request = Some(l.request_id);
        let label = teach.label.clone();
        match l.phase {
            LearnPhase::Queued { position } => *phase = LearnStep::Queued { position },
            LearnPhase::Extracting => *phase = LearnStep::Extracting,
            LearnPhase::Training { progress, loss } => *phase = LearnStep::Training { progress, loss },
            LearnPhase::Done { model_version: v } => {
                *phase = LearnStep::Trained { version: v };
                *done_version = Some(v);
                // Trained: "Learning." would only delay "I learned X" behind it.
                *announce = None;
                *deadline = now + wait_model;
                if model_version >= v && self.known.contains(&label) {
                    self.model_arrived(model_version);
                }
            }
            LearnPhase::Failed { reason } => {
                self.resumed.remove(&l.request_id);
                let s = self.sentences().clone();
                self.speak(&s.learn_failed, &[("label", &label), ("reason", &short(&reason)), ("next", &s.next_teach)]);
            }
            LearnPhase::Resumed { attempt } => *phase = LearnStep::Resumed { attempt },
        }
    }

    /// The end of a lesson the learner resumed after a restart while the dialogue had moved
    /// on (it timed out, or the interaction restarted too): said, so the person knows.
    fn resumed_outcome(&mut self, l: &LearnerStatus) {
        let s = self.sentences().clone();
        let (template, reason) = match &l.phase {
            LearnPhase::Done { .. } => (s.learned_after_restart, String::new()),
            LearnPhase::Failed { reason } => (s.resume_failed, short(reason)),
            _ => return,
        };
        let Some(label) = self.resumed.remove(&l.request_id) else { return };
        if matches!(l.phase, LearnPhase::Done { .. }) {
            self.known.insert(label.clone());
        }
        let vars = [("label", label.as_str()), ("reason", reason.as_str()), ("next", s.next_teach.as_str())];
        if matches!(self.state, State::Idle) {
            self.speak(&template, &vars);
        } else {
            self.say(&template, &vars);
        }
    }

    fn learned(&mut self) {
        let State::Learning { teach, helix, announcing, request, .. } = &self.state else { return };
        let (label, helix_running, cut) = (teach.label.clone(), helix.is_some(), announcing.is_some());
        let resumed = request.is_some_and(|r| self.resumed.remove(&r).is_some());
        self.taught.retain(|(l, _)| *l != label);
        self.taught.push((label.clone(), teach.target));
        self.known.insert(label.clone());
        self.counters.learned += 1;
        if helix_running {
            self.home();
        }
        let s = self.sentences();
        let t = if resumed { s.learned_after_restart.clone() } else { s.learned.clone() };
        self.speak_over(&t, &[("label", &label)], cut);
    }

    // ---- timeouts -------------------------------------------------------------------------

    fn on_timeout(&mut self) {
        let s = self.sentences().clone();
        let next = self.next_step();
        let next = next.as_str();
        match std::mem::replace(&mut self.state, State::Idle) {
            State::Idle => {}
            State::Speaking { say, .. } => {
                tracing::warn!(say, "no Spoken in time; going on");
                self.go(State::Idle);
            }
            State::WaitingForPerception { .. } => self.speak(&s.perception_gone, &[]),
            State::Showing { objects, index, step: ShowStep::Saying { say }, .. } => {
                tracing::warn!(say, "no Spoken in time; going on");
                self.show_step(objects, index + 1);
            }
            State::Showing { objects, index, .. } => {
                self.home();
                let what = format!("pointing at the {}", objects[index].label);
                self.speak(&s.timeout, &[("what", &what), ("next", next)]);
            }
            State::AwaitingPointing { .. } => {
                self.speak(&s.timeout, &[("what", "finding where you point"), ("next", next)]);
            }
            State::Confirming { .. } => {
                self.home();
                self.speak(&s.point_again, &[]);
            }
            State::StartingCollection { teach, .. } => {
                let what = format!("starting to look at the {}", teach.label);
                self.speak(&s.timeout, &[("what", &what), ("next", next)]);
            }
            State::Collecting { teach, .. } => self.collection_failed(teach, "it took too long"),
            State::Learning { teach, helix, model_version: Some(v), .. } => {
                tracing::warn!(model_version = v, "no detections with the new model in time");
                self.state = State::Learning {
                    teach,
                    request: None,
                    helix,
                    since_version: v,
                    done_version: None,
                    model_version: Some(v),
                    phase: LearnStep::NoDetections,
                    announce: None,
                    announcing: None,
                    deadline: self.now,
                };
                self.learned();
            }
            State::Learning { teach, done_version: Some(_), .. } => {
                self.speak(&s.no_model, &[("label", &teach.label), ("next", next)]);
            }
            State::Learning { teach, .. } => {
                let what = format!("learning the {}", teach.label);
                self.speak(&s.timeout, &[("what", &what), ("next", next)]);
            }
            State::Fetching { label, .. } => {
                self.home();
                let what = format!("fetching the {label}");
                self.speak(&s.timeout, &[("what", &what), ("next", next)]);
            }
        }
    }
}
