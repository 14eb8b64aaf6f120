//! The simulated person on the bus: plays a [`Scenario`] against the robot and records a
//! transcript.
//!
//! Publishes `Utterance { source: Simulated }` on `keys::utterance_inject` (the speech actor
//! parses them into intents; the person never publishes `IntentMsg` itself) and `Skeleton`s on
//! `keys::skeleton` at the scenario's rate (the resting pose, or `Person::point_at` the
//! current centre of the object it points at, with the gesture's fixed pointing error plus
//! tremor). Subscribes to `keys::say` (the robot started a sentence) and `keys::spoken` (it
//! finished one: that text is what the person hears). Before every line the person waits for
//! the robot to fall silent. Object positions and hand-overs come from the in-process
//! [`SimWorld`]: the person sees the table and feels what it is handed.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};
use std::time::{Duration, Instant};

use hri_bus::supervisor::ChildSpec;
use hri_bus::{Bus, Publisher, StatusTask, Subscription};
use hri_protocol::envelope::now_ns;
use hri_protocol::{keys, AudioChunk, Say, Skeleton as BusSkeleton, Spoken, SpokenOutcome, Utterance, UtteranceSource};
use nalgebra::{Point3, UnitQuaternion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use ractor::{Actor, ActorProcessingErr, ActorRef};
use serde::{Deserialize, Serialize};
use tokio::sync::{broadcast, mpsc, watch};
use tracing::{info, info_span, warn, Instrument};

use hri_sim::scenario::{PointTarget, Reply, RobotLog, Rule, Scenario, Step};
use hri_sim::transcript::{Entry, Outcome, Who};
use hri_sim::{Person, SimWorld, Skeleton};

/// Seeds of pointing gestures made in reply to the robot start here (steps use their index).
const REPLY_POINT_SEED: usize = 1 << 20;
/// Seconds a person takes to put a moved object down before pointing at it again.
const MOVE_SETTLE_S: f64 = 1.5;

/// Name of the person actor.
pub const PERSON_ACTOR: &str = "sim-person";

/// Which robot topic the person hears sentences on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Hear {
    /// `Spoken`: what the Tts actor finished saying (the default).
    Spoken,
    /// `Say`: what the robot asked the Tts actor to say (for runs without a Tts actor).
    Say,
}

/// Configuration of the person actor (the script and body come from the [`Scenario`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PersonConfig {
    pub hear: Hear,
    /// Seeds the pointing errors and tremor.
    pub seed: u64,
    /// Skeleton `person_id`.
    pub person_id: u32,
    /// Wait this long after starting before the first step (lets the other actors come up).
    pub start_delay_s: f64,
    /// A `Say` without its `Spoken` stops counting as "the robot is speaking" after this.
    pub speaking_cap_s: f64,
    /// Longest wait for silence before a line; the person then speaks anyway (and notes it).
    pub max_wait_for_silence_s: f64,
}

impl Default for PersonConfig {
    fn default() -> Self {
        Self { hear: Hear::Spoken, seed: 1, person_id: 1, start_delay_s: 0.5, speaking_cap_s: 30.0, max_wait_for_silence_s: 60.0 }
    }
}

struct HandleInner {
    started: OnceLock<Instant>,
    transcript: Mutex<Vec<Entry>>,
    live: broadcast::Sender<Entry>,
    outcome: watch::Sender<Outcome>,
    /// Next step to run (survives restarts of the actor).
    next_step: AtomicU64,
    /// Hand-overs already accounted for by `receive` steps.
    received: AtomicU64,
    utterance_seq: AtomicU64,
}

/// Shared view of the person for the demo harness: transcript, live lines, outcome.
#[derive(Clone)]
pub struct PersonHandle {
    inner: Arc<HandleInner>,
}

impl std::fmt::Debug for PersonHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PersonHandle").field("outcome", &*self.inner.outcome.borrow()).finish_non_exhaustive()
    }
}

impl Default for PersonHandle {
    fn default() -> Self {
        Self::new()
    }
}

impl PersonHandle {
    pub fn new() -> Self {
        let (live, _) = broadcast::channel(256);
        let (outcome, _) = watch::channel(Outcome::NotStarted);
        Self {
            inner: Arc::new(HandleInner {
                started: OnceLock::new(),
                transcript: Mutex::new(Vec::new()),
                live,
                outcome,
                next_step: AtomicU64::new(0),
                received: AtomicU64::new(0),
                utterance_seq: AtomicU64::new(1),
            }),
        }
    }

    /// Seconds on the person's clock (the transcript's `t_s`), started by its first line.
    pub fn elapsed_s(&self) -> f64 {
        self.t0().elapsed().as_secs_f64()
    }

    fn t0(&self) -> Instant {
        *self.inner.started.get_or_init(Instant::now)
    }

    fn lock(&self) -> MutexGuard<'_, Vec<Entry>> {
        self.inner.transcript.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn record(&self, who: Who, text: impl Into<String>) {
        let e = Entry { t_s: self.t0().elapsed().as_secs_f64(), who, text: text.into() };
        info!(who = ?e.who, t_s = e.t_s, "{}", e.text);
        self.lock().push(e.clone());
        let _ = self.inner.live.send(e);
    }

    fn set_outcome(&self, o: Outcome) {
        self.inner.outcome.send_replace(o);
    }

    /// Everything recorded so far.
    pub fn transcript(&self) -> Vec<Entry> {
        self.lock().clone()
    }

    /// Transcript lines as they are recorded (for printing the dialogue live).
    pub fn subscribe(&self) -> broadcast::Receiver<Entry> {
        self.inner.live.subscribe()
    }

    pub fn outcome(&self) -> Outcome {
        self.inner.outcome.borrow().clone()
    }

    /// Waits until the script passes or fails, up to `timeout`; returns the outcome then.
    pub async fn wait_done(&self, timeout: Duration) -> Outcome {
        let mut rx = self.inner.outcome.subscribe();
        let _ = tokio::time::timeout(timeout, rx.wait_for(Outcome::is_final)).await;
        self.outcome()
    }
}

/// What the person is doing with its arm.
#[derive(Clone, Debug, PartialEq)]
enum Gesture {
    Rest,
    /// Pointing at `target` with a fixed error rotation `offset` (drawn once per gesture).
    Point { target: PointTarget, offset: UnitQuaternion<f64> },
}

fn target_point(world: &SimWorld, t: &PointTarget) -> Option<Point3<f64>> {
    match t {
        PointTarget::Object(o) => world.center_of(o),
        PointTarget::Between(a, b) => {
            let (a, b) = (world.center_of(a)?, world.center_of(b)?);
            Some(Point3::from((a.coords + b.coords) * 0.5))
        }
    }
}

/// The skeleton for `gesture` now; `None` when the target is unknown.
fn pose(person: &Person, world: &SimWorld, gesture: &Gesture, jitter_deg: f64, rng: &mut ChaCha8Rng) -> Option<Skeleton> {
    match gesture {
        Gesture::Rest => Some(person.rest()),
        Gesture::Point { target, offset } => {
            let c = target_point(world, target)?;
            let head = person.head();
            let exact = c - head;
            let aim = head + offset * exact;
            Some(person.point_at(&aim, jitter_deg, rng))
        }
    }
}

/// Angle between the skeleton's pointing ray and the direction to `p`, degrees.
pub fn ray_angle_deg(head: &Point3<f64>, hand: &Point3<f64>, p: &Point3<f64>) -> f64 {
    (hand - head).angle(&(p - head)).to_degrees()
}

/// Renders the person's lines as audio for runs where they go through the speech actor's
/// recogniser (`hri demo --voice`): 16-bit mono PCM and its sample rate.
pub trait Voice: Send + Sync {
    fn render(&self, text: &str) -> Result<(u32, Vec<i16>), String>;
}

/// Silence before and after a spoken line, seconds (the endpointer needs some on each side).
const VOICE_PAD_S: f64 = 0.3;
/// Audio per `AudioChunk`, seconds; chunks go out at the pace of speech.
const VOICE_CHUNK_S: f64 = 0.1;
/// `AudioChunk::stream_id` of the simulated person's voice (plus its `person_id`).
pub const VOICE_STREAM_BASE: u32 = 1000;

/// How long the arm must hold still before the person judges what it points at, ms.
const CONFIRM_STILL_MS: u64 = 300;
/// Longest wait for the arm to hold still, s.
const CONFIRM_SETTLE_CAP_S: f64 = 8.0;
/// Farther off the arm's axis than this (deg), the person cannot tell what it points at.
const NAME_MAX_ANGLE_DEG: f64 = 15.0;

enum Heard {
    Say(Say),
    Spoken(Spoken),
}

/// Messages of the person actor.
pub enum PersonMsg {
    Say(Say),
    Spoken(Spoken),
}

struct Runner {
    scenario: Scenario,
    cfg: PersonConfig,
    world: SimWorld,
    handle: PersonHandle,
    utter: Publisher<Utterance>,
    /// Where the lines go as audio instead of text, with the voice that renders them.
    voice: Option<(Arc<dyn Voice>, Publisher<AudioChunk>)>,
    audio_seq: u64,
    gesture: watch::Sender<Gesture>,
    inbox: mpsc::UnboundedReceiver<Heard>,
    log: RobotLog,
    /// Sentences started and not yet finished: (say id, text, since).
    speaking: VecDeque<(u64, String, Instant)>,
    last_activity: Instant,
    rule_counts: Vec<u32>,
    /// The person's last line, to answer "Did you say ...?" about it.
    last_line: Option<String>,
    /// The last thing said (answers too), and whether it was already said again after "I
    /// didn't understand" (once only, so a line the robot never understands cannot loop).
    last_said: Option<(String, bool)>,
    /// Replies to give (after moving and pointing at the objects, when given).
    replies: VecDeque<(Reply, Option<(String, [f64; 2])>, Option<String>)>,
}

impl Runner {
    fn handle_heard(&mut self, h: Heard) {
        match h {
            Heard::Say(s) => {
                self.last_activity = Instant::now();
                if self.cfg.hear == Hear::Say {
                    self.hear(&s.text, None);
                } else {
                    self.speaking.push_back((s.id, s.text, Instant::now()));
                }
            }
            Heard::Spoken(s) => {
                self.last_activity = Instant::now();
                let pos = self
                    .speaking
                    .iter()
                    .position(|(id, _, _)| *id == s.id)
                    .or_else(|| self.speaking.iter().position(|(_, t, _)| *t == s.text))
                    .or(if self.speaking.is_empty() { None } else { Some(0) });
                if let Some(i) = pos {
                    self.speaking.remove(i);
                }
                if self.cfg.hear == Hear::Spoken {
                    let note = match &s.outcome {
                        SpokenOutcome::Done => None,
                        SpokenOutcome::Interrupted => Some("interrupted".to_owned()),
                        SpokenOutcome::Failed { reason } => Some(format!("failed: {reason}")),
                    };
                    self.hear(&s.text, note);
                }
            }
        }
    }

    fn hear(&mut self, text: &str, note: Option<String>) {
        match note {
            Some(n) => self.handle.record(Who::Robot, format!("{text} [{n}]")),
            None => self.handle.record(Who::Robot, text),
        }
        self.log.push(text);
        // "Did you say the cup?" about the last line: yes when it named those words, otherwise
        // no and the line again, as a misheard person does.
        if let Some(asked) = text.strip_prefix("Did you say ").or_else(|| text.strip_prefix("Did you ask ")) {
            let last = self.last_line.clone().unwrap_or_default().to_lowercase();
            let words: Vec<String> = asked.trim_end_matches('?').split_whitespace().map(str::to_lowercase).collect();
            let said = |w: &String| ["the", "a", "an", "this", "is", "i"].contains(&w.as_str()) || last.split(|c: char| !c.is_alphanumeric() && c != '\'').any(|t| t == w.as_str());
            if words.iter().all(said) {
                self.replies.push_back((Reply::Say("yes".into()), None, None));
            } else {
                self.replies.push_back((Reply::Say("no".into()), None, None));
                if !last.is_empty() {
                    self.replies.push_back((Reply::Say(last), None, None));
                }
            }
        }
        // "I didn't understand": said again once, as a person would.
        if text.starts_with("I didn't understand") {
            if let Some((line, repeated @ false)) = &mut self.last_said {
                *repeated = true;
                let line = line.clone();
                self.replies.push_back((Reply::Say(line), None, None));
            }
        }
        let rules: Vec<(usize, Rule)> = self.scenario.rules.iter().cloned().enumerate().collect();
        for (i, r) in rules {
            if r.max.is_some_and(|m| self.rule_counts[i] >= m) || !r.when.matches(text) {
                continue;
            }
            self.rule_counts[i] += 1;
            self.replies.push_back((r.reply.clone(), r.moves.clone(), r.point.clone()));
        }
    }

    fn quiet_for(&mut self, d: Duration) -> bool {
        let cap = Duration::from_secs_f64(self.cfg.speaking_cap_s);
        self.speaking.retain(|(_, _, t)| t.elapsed() < cap);
        self.speaking.is_empty() && self.last_activity.elapsed() >= d
    }

    /// Polls `done` while handling what is heard (and answering rules), until it holds or
    /// `deadline` passes; returns whether it held.
    async fn wait_until(&mut self, deadline: tokio::time::Instant, mut done: impl FnMut(&mut Self) -> bool) -> bool {
        loop {
            if !self.replies.is_empty() && self.quiet_for(self.scenario.quiet) {
                if let Some((reply, moves, point)) = self.replies.pop_front() {
                    if let Some((o, to)) = moves {
                        self.move_object(&o, to);
                        // Putting it down takes a moment; the cameras see it there before the person points.
                        tokio::time::sleep(Duration::from_secs_f64(MOVE_SETTLE_S)).await;
                    }
                    if let Some(o) = point {
                        // A fresh gesture: its own noise, seeded apart from the script's steps.
                        let n = self.rule_counts.iter().sum::<u32>() as usize;
                        self.point(REPLY_POINT_SEED + n, PointTarget::Object(o));
                    }
                    let text = match reply {
                        Reply::Say(text) => text,
                        Reply::Confirm(object) => self.confirm(&object).await,
                        Reply::Name { dont_know } => self.name_pointed(&dont_know).await,
                    };
                    self.speak(&text, true).await;
                }
            }
            if done(self) {
                return true;
            }
            let now = tokio::time::Instant::now();
            if now >= deadline {
                return false;
            }
            let tick = (now + Duration::from_millis(50)).min(deadline);
            tokio::select! {
                h = self.inbox.recv() => match h {
                    Some(h) => self.handle_heard(h),
                    None => tokio::time::sleep_until(tick).await,
                },
                _ = tokio::time::sleep_until(tick) => {}
            }
        }
    }

    /// Waits until the arm holds still (at most `CONFIRM_SETTLE_CAP_S`), as a person waits to
    /// see what the robot points at.
    async fn arm_still(&mut self) {
        let cap = Instant::now() + Duration::from_secs_f64(CONFIRM_SETTLE_CAP_S);
        let mut last = self.world.tool_pose();
        let mut still_since = Instant::now();
        while Instant::now() < cap && still_since.elapsed() < Duration::from_millis(CONFIRM_STILL_MS) {
            tokio::time::sleep(Duration::from_millis(50)).await;
            let now = self.world.tool_pose();
            let moved = match (&last, &now) {
                (Some(a), Some(b)) => (a.translation.vector - b.translation.vector).norm() > 0.002 || a.rotation.angle_to(&b.rotation) > 0.005,
                _ => true,
            };
            if moved {
                still_since = Instant::now();
            }
            last = now;
        }
    }

    /// "yes" when the arm, once it holds still, points at `object`; "no" otherwise.
    async fn confirm(&mut self, object: &str) -> String {
        self.arm_still().await;
        match self.world.pointed_at() {
            Some((name, angle)) => {
                let yes = name == object;
                self.handle.record(Who::Gesture, format!("sees the arm point at the {name} ({angle:.1} deg), meant the {object}"));
                if yes { "yes" } else { "no" }.to_owned()
            }
            None => {
                self.handle.record(Who::Gesture, format!("cannot tell what the arm points at, meant the {object}"));
                "no".to_owned()
            }
        }
    }

    /// The class of what the arm, once it holds still, points at ("a multimeter"); "I don't
    /// know" for the objects in `dont_know` and when it points at nothing near.
    async fn name_pointed(&mut self, dont_know: &[String]) -> String {
        self.arm_still().await;
        let pointed = self.world.pointed_at().filter(|(_, angle)| *angle <= NAME_MAX_ANGLE_DEG);
        let Some((name, angle)) = pointed else {
            self.handle.record(Who::Gesture, "cannot tell what the arm points at");
            return "I don't know".to_owned();
        };
        let class = self.world.truth().objects.into_iter().find(|o| o.name == name).map(|o| o.class_name);
        self.handle.record(Who::Gesture, format!("sees the arm point at the {name} ({angle:.1} deg)"));
        match class {
            Some(class) if !dont_know.contains(&name) => {
                let article = if class.starts_with(['a', 'e', 'i', 'o', 'u']) { "an" } else { "a" };
                format!("{article} {class}")
            }
            _ => "I don't know".to_owned(),
        }
    }

    async fn speak(&mut self, text: &str, from_rule: bool) {
        if !matches!(text, "yes" | "no") {
            self.last_line = Some(text.to_owned());
        }
        let again = self.last_said.as_ref().is_some_and(|(l, repeated)| l == text && *repeated);
        self.last_said = Some((text.to_owned(), again));
        let line = if from_rule { format!("{text} (reply)") } else { text.to_owned() };
        if let Some((voice, _)) = &self.voice {
            let (voice, t) = (voice.clone(), text.to_owned());
            match tokio::task::spawn_blocking(move || voice.render(&t)).await {
                Ok(Ok((rate, samples))) => {
                    self.handle.record(Who::Person, format!("{line} [voice, {:.1} s]", samples.len() as f64 / f64::from(rate.max(1))));
                    self.say_aloud(rate, &samples).await;
                    self.last_activity = Instant::now();
                    return;
                }
                Ok(Err(e)) => self.handle.record(Who::Script, format!("voice failed ({e}); typing the line instead")),
                Err(e) => self.handle.record(Who::Script, format!("voice task failed ({e}); typing the line instead")),
            }
        }
        let id = self.handle.inner.utterance_seq.fetch_add(1, Ordering::Relaxed);
        let u = Utterance { id, text: text.to_owned(), source: UtteranceSource::Simulated };
        if !matches!(self.utter.wait_matched(Duration::from_secs(2)).await, Ok(true)) {
            self.handle.record(Who::Script, "nobody subscribes to utterances yet; speaking anyway");
        }
        self.handle.record(Who::Person, line);
        if let Err(e) = self.utter.publish(&u).await {
            self.handle.record(Who::Script, format!("utterance not published: {e}"));
        }
        // Whatever the robot says next answers this, not what came before.
        self.last_activity = Instant::now();
    }

    /// Publishes one line's audio as a microphone would: padded with silence, in chunks at the
    /// pace of speech, the last one marked as the end of the utterance.
    async fn say_aloud(&mut self, rate: u32, samples: &[i16]) {
        let Some((_, mic)) = &self.voice else { return };
        let pad = vec![0i16; (f64::from(rate) * VOICE_PAD_S) as usize];
        let all: Vec<i16> = pad.iter().chain(samples).chain(&pad).copied().collect();
        let chunk = ((f64::from(rate) * VOICE_CHUNK_S) as usize).max(1);
        let n = all.len().div_ceil(chunk);
        let mut tick = tokio::time::interval(Duration::from_secs_f64(VOICE_CHUNK_S));
        for (i, part) in all.chunks(chunk).enumerate() {
            tick.tick().await;
            let c = AudioChunk {
                stream_id: VOICE_STREAM_BASE + self.cfg.person_id,
                seq: self.audio_seq,
                sample_rate: rate,
                samples: part.to_vec(),
                end_of_utterance: i + 1 == n,
            };
            self.audio_seq += 1;
            if let Err(e) = mic.publish(&c).await {
                self.handle.record(Who::Script, format!("audio not published: {e}"));
                return;
            }
        }
    }

    /// Puts an object down at `to` on the table, as a person would when asked.
    fn move_object(&mut self, object: &str, to: [f64; 2]) {
        match self.world.move_object(object, to[0], to[1]) {
            Ok(()) => self.handle.record(Who::Gesture, format!("moves the {object} to ({:.2}, {:.2})", to[0], to[1])),
            Err(e) => self.handle.record(Who::Script, format!("cannot move the {object}: {e}")),
        }
    }

    fn point(&mut self, index: usize, target: PointTarget) {
        let person = self.scenario.person.person();
        let mut rng = ChaCha8Rng::seed_from_u64(self.cfg.seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let Some(c) = target_point(&self.world, &target) else {
            self.handle.record(Who::Script, "target not in the world; not pointing");
            return;
        };
        let head = person.head();
        let s = person.point_at(&c, self.scenario.person.noise_deg, &mut rng);
        let offset = UnitQuaternion::rotation_between(&(c - head), &(s.hand - head)).unwrap_or_else(UnitQuaternion::identity);
        let what = match &target {
            PointTarget::Object(o) => format!("points at the {o}"),
            PointTarget::Between(a, b) => format!("points between the {a} and the {b}"),
        };
        self.handle.record(Who::Gesture, format!("{what} ({:.1} deg off its centre)", ray_angle_deg(&head, &s.hand, &c)));
        self.gesture.send_replace(Gesture::Point { target, offset });
    }

    async fn step(&mut self, index: usize, step: &Step) -> Result<(), String> {
        let now = tokio::time::Instant::now;
        match step {
            Step::Say { text } => {
                let quiet = self.scenario.quiet;
                let cap = now() + Duration::from_secs_f64(self.cfg.max_wait_for_silence_s);
                if !self.wait_until(cap, |r| r.quiet_for(quiet)).await {
                    self.handle.record(Who::Script, "the robot kept talking; speaking anyway");
                }
                self.speak(text, false).await;
                self.log.mark();
                Ok(())
            }
            Step::Expect { line, timeout } => {
                let mut got = None;
                if self.wait_until(now() + *timeout, |r| {
                    got = r.log.take_match(line);
                    got.is_some()
                })
                .await
                {
                    Ok(())
                } else {
                    Err(format!("no robot line matched within {:.0} s", timeout.as_secs_f64()))
                }
            }
            Step::ExpectEach { each, timeout } => {
                if self.wait_until(now() + *timeout, |r| r.log.take_each(each)).await {
                    Ok(())
                } else {
                    Err(format!("never heard {:?} within {:.0} s", self.log.missing(each), timeout.as_secs_f64()))
                }
            }
            Step::Point(t) => {
                self.point(index, t.clone());
                Ok(())
            }
            Step::Move { object, to } => {
                self.move_object(object, *to);
                Ok(())
            }
            Step::Rest => {
                self.gesture.send_replace(Gesture::Rest);
                self.handle.record(Who::Gesture, "lowers the arm");
                Ok(())
            }
            Step::Wait(d) => {
                self.wait_until(now() + *d, |_| false).await;
                Ok(())
            }
            Step::WaitQuiet { quiet, timeout } => {
                let q = *quiet;
                if self.wait_until(now() + *timeout, |r| r.quiet_for(q)).await {
                    Ok(())
                } else {
                    Err(format!("the robot did not fall silent for {:.1} s within {:.0} s", q.as_secs_f64(), timeout.as_secs_f64()))
                }
            }
            Step::Receive { object, timeout } => {
                let k = self.handle.inner.received.load(Ordering::Relaxed) as usize;
                let world = self.world.clone();
                let mut got = None;
                self.wait_until(now() + *timeout, |_| {
                    got = world.truth().handed_over.get(k).cloned();
                    got.is_some()
                })
                .await;
                let Some(h) = got else {
                    return Err(format!("nothing handed over within {:.0} s", timeout.as_secs_f64()));
                };
                self.handle.inner.received.store(k as u64 + 1, Ordering::Relaxed);
                self.handle.record(Who::Gesture, format!("receives the {} ({})", h.name, h.class_name));
                if h.name == *object || h.class_name == *object {
                    Ok(())
                } else {
                    Err(format!("was handed the {} ({}), not the {object}", h.name, h.class_name))
                }
            }
        }
    }

    async fn run(mut self) {
        let t0 = self.handle.t0();
        let start = self.handle.inner.next_step.load(Ordering::Relaxed) as usize;
        if self.handle.outcome().is_final() {
            return;
        }
        if start == 0 {
            self.handle.record(Who::Script, format!("scenario {}: {}", self.scenario.name, self.scenario.description));
        } else {
            self.handle.record(Who::Script, format!("resuming at step {}", start + 1));
        }
        let delay = Duration::from_secs_f64(self.cfg.start_delay_s);
        self.wait_until(tokio::time::Instant::now() + delay, |_| false).await;
        let steps = self.scenario.steps.clone();
        for (i, step) in steps.iter().enumerate().skip(start) {
            self.handle.set_outcome(Outcome::Running { step: i });
            let span = info_span!("person_step", step = i + 1, what = %step.describe());
            match self.step(i, step).instrument(span).await {
                Ok(()) => {
                    self.handle.inner.next_step.store(i as u64 + 1, Ordering::Relaxed);
                }
                Err(reason) => {
                    let what = step.describe();
                    self.handle.record(Who::Script, format!("step {} ({what}) failed: {reason}", i + 1));
                    self.handle.set_outcome(Outcome::Failed { step: i, what, reason, elapsed_s: t0.elapsed().as_secs_f64() });
                    return;
                }
            }
        }
        let elapsed_s = t0.elapsed().as_secs_f64();
        self.handle.record(Who::Script, format!("scenario {} passed in {elapsed_s:.1} s", self.scenario.name));
        self.handle.set_outcome(Outcome::Passed { elapsed_s });
    }
}

/// Arguments of the person actor.
pub struct PersonArgs {
    pub bus: Bus,
    pub cfg: PersonConfig,
    pub scenario: Scenario,
    pub world: SimWorld,
    pub handle: PersonHandle,
    /// Speak through the microphone key instead of typing (`None`: text).
    pub voice: Option<Arc<dyn Voice>>,
}

/// Live state of the person actor.
pub struct PersonState {
    heard: mpsc::UnboundedSender<Heard>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
    _subs: Vec<Subscription>,
    _alive: zenoh::liveliness::LivelinessToken,
    _status: StatusTask,
}

/// The simulated person actor.
pub struct PersonActor;

impl Actor for PersonActor {
    type Msg = PersonMsg;
    type State = PersonState;
    type Arguments = PersonArgs;

    async fn pre_start(&self, myself: ActorRef<PersonMsg>, args: PersonArgs) -> Result<PersonState, ActorProcessingErr> {
        let PersonArgs { bus, cfg, scenario, world, handle, voice } = args;
        handle.t0();
        let node = bus.node(PERSON_ACTOR)?;
        let robot = bus.robot().clone();
        let utter = node.publisher(&keys::utterance_inject(&robot)).await?;
        let voice = match voice {
            Some(v) => Some((v, node.publisher(&keys::audio(&robot)).await?)),
            None => None,
        };
        let skeletons = node.publisher(&keys::skeleton(&robot)).await?;
        let subs = vec![
            node.subscribe(&keys::say(&robot), myself.clone(), |env| PersonMsg::Say(env.body)).await?,
            node.subscribe(&keys::spoken(&robot), myself.clone(), |env| PersonMsg::Spoken(env.body)).await?,
        ];
        let (heard, inbox) = mpsc::unbounded_channel();
        let (gesture, gesture_rx) = watch::channel(Gesture::Rest);

        let person = scenario.person.person();
        let (jitter, period) = (scenario.person.jitter_deg, Duration::from_secs_f64(1.0 / scenario.person.rate_hz));
        let (w, pid, seed) = (world.clone(), cfg.person_id, cfg.seed);
        let skeleton_task = tokio::spawn(async move {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_B0D1);
            let mut tick = tokio::time::interval(period);
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
            loop {
                tick.tick().await;
                let g = gesture_rx.borrow().clone();
                let Some(s) = pose(&person, &w, &g, jitter, &mut rng) else { continue };
                let msg = BusSkeleton { person_id: pid, stamp_ns: now_ns(), head: s.head, hand: s.hand, confidence: 0.95 };
                if let Err(e) = skeletons.publish(&msg).await {
                    warn!(error = %e, "skeleton not published");
                }
            }
        });

        let runner = Runner {
            rule_counts: vec![0; scenario.rules.len()],
            last_line: None,
            last_said: None,
            scenario,
            cfg,
            world,
            handle,
            utter,
            voice,
            audio_seq: 0,
            gesture,
            inbox,
            log: RobotLog::default(),
            speaking: VecDeque::new(),
            last_activity: Instant::now(),
            replies: VecDeque::new(),
        };
        let script_task = tokio::spawn(runner.run().instrument(info_span!("sim_person")));
        let alive = node.alive().await?;
        let status = node.spawn_status(Duration::from_secs(1)).await?;
        Ok(PersonState { heard, tasks: vec![skeleton_task, script_task], _subs: subs, _alive: alive, _status: status })
    }

    async fn handle(&self, _: ActorRef<PersonMsg>, msg: PersonMsg, state: &mut PersonState) -> Result<(), ActorProcessingErr> {
        let h = match msg {
            PersonMsg::Say(s) => Heard::Say(s),
            PersonMsg::Spoken(s) => Heard::Spoken(s),
        };
        // The script task ends when the scenario is over; later lines are simply not heard.
        let _ = state.heard.send(h);
        Ok(())
    }

    async fn post_stop(&self, _: ActorRef<PersonMsg>, state: &mut PersonState) -> Result<(), ActorProcessingErr> {
        for t in &state.tasks {
            t.abort();
        }
        Ok(())
    }
}

/// How the supervisor starts (and restarts) the person, and the handle to read its transcript
/// and outcome. A restart resumes at the step that was running.
pub fn person_child_spec(bus: Bus, cfg: PersonConfig, scenario: Scenario, world: SimWorld) -> (ChildSpec, PersonHandle) {
    person_child_spec_with_voice(bus, cfg, scenario, world, None)
}

/// As [`person_child_spec`]; with a voice the person's lines go out as audio on the microphone
/// key (for the speech actor's recogniser) instead of as typed text.
pub fn person_child_spec_with_voice(
    bus: Bus,
    cfg: PersonConfig,
    scenario: Scenario,
    world: SimWorld,
    voice: Option<Arc<dyn Voice>>,
) -> (ChildSpec, PersonHandle) {
    let handle = PersonHandle::new();
    let h = handle.clone();
    let spec = ChildSpec::new(PERSON_ACTOR, move || {
        (
            PersonActor,
            PersonArgs {
                bus: bus.clone(),
                cfg: cfg.clone(),
                scenario: scenario.clone(),
                world: world.clone(),
                handle: h.clone(),
                voice: voice.clone(),
            },
        )
    });
    (spec, handle)
}

#[cfg(test)]
mod tests {
    use super::*;
    use hri_sim::SceneSpec;

    #[test]
    fn pointing_pose_follows_the_target_with_a_fixed_error() {
        let world = SimWorld::from_scene(&SceneSpec::default(), None).expect("scene");
        let person = Person::default();
        let c = world.center_of("multimeter").expect("multimeter");
        let head = person.head();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let s = person.point_at(&c, 2.0, &mut rng);
        let offset = UnitQuaternion::rotation_between(&(c - head), &(s.hand - head)).expect("rotation");
        let g = Gesture::Point { target: PointTarget::Object("multimeter".into()), offset };
        let p = pose(&person, &world, &g, 0.0, &mut rng).expect("pose");
        let err = ray_angle_deg(&p.head, &p.hand, &c);
        assert!((err - ray_angle_deg(&s.head, &s.hand, &c)).abs() < 1e-6, "the gesture keeps its drawn error");
        let rest = pose(&person, &world, &Gesture::Rest, 0.0, &mut rng).expect("rest");
        assert!(ray_angle_deg(&rest.head, &rest.hand, &c) > 20.0, "resting is not pointing");
        let g = Gesture::Point { target: PointTarget::Between("cup".into(), "book".into()), offset: UnitQuaternion::identity() };
        let p = pose(&person, &world, &g, 0.0, &mut rng).expect("pose");
        let mid = Point3::from((world.center_of("cup").expect("cup").coords + world.center_of("book").expect("book").coords) / 2.0);
        assert!(ray_angle_deg(&p.head, &p.hand, &mid) < 1e-6);
    }
}
