//! The WamController actor: arm commands as queries on `keys::arm_command`, the arm's state
//! on `keys::arm_state` (125 Hz by default) and motion events on `keys::arm_event`.
//!
//! **Ownership across restarts.** The 500 Hz control thread does not belong to the actor: it
//! lives in a [`WamRuntime`] held by a [`SharedController`] that [`child_spec`] creates once
//! and hands to every incarnation of the actor. The first `pre_start` starts the loop; a
//! restarted actor re-attaches to the running loop, so the arm keeps executing (or holding)
//! and never jumps. Only the bus side is rebuilt: the queryable, the publishers and the
//! publishing thread that drains the loop's channels. Events raised while the actor is down
//! wait in the loop's unbounded event channel and are published after the restart; states
//! are bounded and only the newest is published on re-attach. The loop ends when the last
//! holder of the `SharedController` (the supervisor's child spec) is dropped.
//!
//! **Queue rule** ([`QueueRule`], `Preempt` by default): under `Preempt` a new motion stops
//! the running one (it gets `Preempted`), waits for the arm to come to rest and is planned
//! from there; under `Queue` it is planned from the end of the last accepted motion and runs
//! after it (at most `max_queued` waiting, more are rejected). Either way a request is fully
//! validated and planned before anything is stopped or sent, so a rejected request never
//! moves the arm.
//!
//! **Stop always wins.** `Stop` is answered in the queryable's callback itself, never behind
//! the actor's mailbox or a planning request: it raises the loop's stop counter at once, the
//! running motion gets `Preempted` and every queued one `Preempted`, and a request still being
//! planned when a `Stop` arrives is rejected. Stop is always accepted; its `motion_id` names
//! no motion.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::RecvTimeoutError;
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use hri_bus::supervisor::ChildSpec;
use hri_bus::{Bus, BusError, Publisher, StatusTask, Subscription};
use hri_protocol::envelope::now_ns;
use hri_protocol::validate::fit_text;
use hri_protocol::{keys, ArmCommand, ArmReply, ArmRequest, Envelope};
use nalgebra::{Matrix3, Point3, Rotation3, Vector3};
use ractor::{Actor, ActorProcessingErr, ActorRef, RpcReplyPort};
use serde::{Deserialize, Serialize};
use tracing::{debug, info, info_span, warn, Instrument};

use crate::backend::{Backend, SimArm, SimArmConfig};
use crate::control::{self, ArmEvent, ArmState, ArmStatus, ControlConfig, ControllerHandle, ControllerOutputs};
use crate::error::WamError;
use crate::kinematics::{Frame, Joints, WamModel, DOF, HOME, SHOULDER_HEIGHT};
use crate::motion::{HelixSpec, Motion, Planner, PlannerConfig};

/// The actor's name: its key segment, status key and liveliness token.
pub const ACTOR_NAME: &str = "wam";

/// How a motion request meets one that is running.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QueueRule {
    /// Stop the running motion, wait for rest, run the new one from there.
    Preempt,
    /// Run the new motion after the ones already accepted.
    Queue,
}

/// Pose of the arm's base (shoulder) frame in the world: position and yaw about world z.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BasePose {
    /// Shoulder position in the world (m); the default stands it 0.346 m above the table origin.
    pub xyz: [f64; 3],
    /// Rotation about the world z axis (rad).
    pub yaw: f64,
}

impl Default for BasePose {
    fn default() -> Self {
        Self {
            xyz: [0.0, 0.0, SHOULDER_HEIGHT],
            yaw: 0.0,
        }
    }
}

/// Parameters of the simulated arm backend.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimParams {
    /// Time constant of the first-order joint tracking (s).
    pub time_constant: f64,
    /// Standard deviation of joint measurement noise (rad).
    pub noise_std: f64,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for SimParams {
    fn default() -> Self {
        let d = SimArmConfig::default();
        Self {
            time_constant: d.time_constant,
            noise_std: d.noise_std,
            seed: d.seed,
        }
    }
}

/// Which arm the actor drives when none is passed in ([`SharedController::with_backend`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BackendKind {
    /// The simulated arm of `[sim]` below (a real driver is passed in by the binary that links it).
    #[default]
    Sim,
}

/// Settings of the WamController actor (serde, every field defaulted).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WamActorConfig {
    /// The arm driven when the actor is given none (`sim`).
    pub backend: BackendKind,
    pub base: BasePose,
    /// Joints the simulated arm starts at (rad); defaults to libbarrett's home.
    pub initial_joints: [f64; DOF],
    pub sim: SimParams,
    /// `ArmState` publish rate (Hz), 100..=500; the loop sends every `floor(500 / rate)` ticks.
    pub state_rate_hz: f64,
    pub queue: QueueRule,
    /// Motions allowed to wait behind the running one under [`QueueRule::Queue`].
    pub max_queued: usize,
    /// How long a caller waits for the reply to a motion request (ms).
    pub reply_timeout_ms: u64,
    /// How long a request waits for the arm to come to rest after a stop (ms).
    pub settle_timeout_ms: u64,
    /// SCHED_FIFO priority of the control thread; `None` keeps the normal scheduler.
    pub realtime_priority: Option<i32>,
    /// Period of the actor's bus-health status (ms).
    pub status_period_ms: u64,
}

impl Default for WamActorConfig {
    fn default() -> Self {
        Self {
            backend: BackendKind::Sim,
            base: BasePose::default(),
            initial_joints: HOME,
            sim: SimParams::default(),
            state_rate_hz: 125.0,
            queue: QueueRule::Preempt,
            max_queued: 4,
            reply_timeout_ms: 3000,
            settle_timeout_ms: 2000,
            realtime_priority: Some(50),
            status_period_ms: 1000,
        }
    }
}

fn invalid(name: &str, reason: impl Into<String>) -> WamError {
    WamError::InvalidArgument {
        name: name.into(),
        reason: reason.into(),
    }
}

impl WamActorConfig {
    /// Checks every field before anything starts.
    pub fn validate(&self) -> Result<(), WamError> {
        let base: Vec<f64> = self.base.xyz.iter().copied().chain([self.base.yaw]).collect();
        if !base.iter().all(|v| v.is_finite()) {
            return Err(WamError::NonFinite { what: "base pose".into() });
        }
        if !(100.0..=500.0).contains(&self.state_rate_hz) {
            return Err(invalid("state_rate_hz", format!("{} not in [100, 500]", self.state_rate_hz)));
        }
        let s = &self.sim;
        if !(s.time_constant.is_finite() && (0.0..=1.0).contains(&s.time_constant)) {
            return Err(invalid("sim.time_constant", format!("{} s not in [0, 1]", s.time_constant)));
        }
        if !(s.noise_std.is_finite() && (0.0..=0.01).contains(&s.noise_std)) {
            return Err(invalid("sim.noise_std", format!("{} rad not in [0, 0.01]", s.noise_std)));
        }
        let cap = ControlConfig::default().command_capacity;
        if self.max_queued == 0 || self.max_queued >= cap {
            return Err(invalid("max_queued", format!("{} not in 1..{cap}", self.max_queued)));
        }
        if self.reply_timeout_ms == 0 || self.settle_timeout_ms == 0 || self.status_period_ms == 0 {
            return Err(invalid("timeouts", "reply, settle and status periods must be positive"));
        }
        self.model().check_joints(&self.initial())
    }

    /// The arm model with this base pose.
    pub fn model(&self) -> WamModel {
        let mut m = WamModel::wam7();
        let rot: Matrix3<f64> = Rotation3::from_axis_angle(&Vector3::z_axis(), self.base.yaw).into_inner();
        m.world_from_base = Frame {
            rot,
            pos: Vector3::from(self.base.xyz),
        };
        m
    }

    /// The initial joints as a vector.
    pub fn initial(&self) -> Joints {
        Joints::from(self.initial_joints)
    }

    /// The control loop's settings.
    pub fn control(&self) -> ControlConfig {
        let d = ControlConfig::default();
        let ticks_per_s = 1.0 / d.period.as_secs_f64();
        let every = (ticks_per_s / self.state_rate_hz).floor().max(1.0) as u32;
        ControlConfig {
            state_every: every,
            realtime_priority: self.realtime_priority,
            ..d
        }
    }

    /// The backend of [`Self::backend`].
    pub fn build_backend(&self) -> Box<dyn Backend> {
        match self.backend {
            BackendKind::Sim => Box::new(SimArm::new(self.initial(), self.sim_config())),
        }
    }

    fn sim_config(&self) -> SimArmConfig {
        SimArmConfig {
            time_constant: self.sim.time_constant,
            noise_std: self.sim.noise_std,
            seed: self.sim.seed,
        }
    }
}

/// Why the actor could not start.
#[derive(Debug, thiserror::Error)]
pub enum ActorError {
    #[error("wam: {0}")]
    Wam(#[from] WamError),
    #[error("wam bus: {0}")]
    Bus(#[from] BusError),
    #[error("wam: could not start the publishing thread: {0}")]
    Thread(String),
}

/// What the publishing thread needs to know about an accepted motion.
#[derive(Debug, Clone, Copy)]
struct MotionInfo {
    views: u32,
}

/// The running control loop and what every incarnation of the actor shares about it.
pub struct WamRuntime {
    handle: ControllerHandle,
    outputs: Mutex<ControllerOutputs>,
    planner: Planner,
    /// Wall clock (ns since the epoch) of controller time 0.
    start_ns: u64,
    next_id: AtomicU64,
    /// Id of the newest motion sent to the loop (0: none).
    last_sent: AtomicU64,
    /// Highest number returned by `ControllerHandle::stop`.
    last_stop: AtomicU64,
    /// `Stop` requests received from the bus.
    user_stops: AtomicU64,
    /// Serialises "no Stop since the request arrived" with sending the motion.
    send_lock: Mutex<()>,
    motions: Mutex<HashMap<u64, MotionInfo>>,
    fault: Mutex<Option<String>>,
    /// Publishing threads that have attached to the loop's channels, and those running now.
    attached: AtomicU64,
    publishing: AtomicU64,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl WamRuntime {
    fn start(cfg: &WamActorConfig, arm: Box<dyn Backend>) -> Result<Self, WamError> {
        cfg.validate()?;
        let model = cfg.model();
        let start_ns = now_ns();
        let (handle, outputs) = control::spawn(arm, model.clone(), cfg.control())?;
        Ok(Self {
            handle,
            outputs: Mutex::new(outputs),
            planner: Planner::new(model, PlannerConfig::default()),
            start_ns,
            next_id: AtomicU64::new(1),
            last_sent: AtomicU64::new(0),
            last_stop: AtomicU64::new(0),
            user_stops: AtomicU64::new(0),
            send_lock: Mutex::new(()),
            motions: Mutex::new(HashMap::new()),
            fault: Mutex::new(None),
            attached: AtomicU64::new(0),
            publishing: AtomicU64::new(0),
        })
    }

    /// The planner (model with the configured base pose).
    pub fn planner(&self) -> &Planner {
        &self.planner
    }

    /// How many actor incarnations have attached their publishing thread, and how many such
    /// threads hold the loop's channels now (at most one).
    pub fn attachments(&self) -> (u64, u64) {
        (self.attached.load(Ordering::Acquire), self.publishing.load(Ordering::Acquire))
    }

    /// The loop's latest snapshot.
    pub fn latest_state(&self) -> Option<ArmState> {
        self.handle.latest_state()
    }

    fn new_id(&self) -> u64 {
        self.next_id.fetch_add(1, Ordering::Relaxed)
    }

    fn stop_loop(&self) {
        let n = self.handle.stop();
        self.last_stop.fetch_max(n, Ordering::AcqRel);
    }

    /// A `Stop` from the bus: wins over everything sent before it and everything being planned.
    fn user_stop(&self) -> ArmReply {
        let _g = lock(&self.send_lock);
        self.user_stops.fetch_add(1, Ordering::AcqRel);
        self.stop_loop();
        ArmReply::accepted(self.new_id())
    }

    /// Waits until the loop has taken every motion and stop sent so far and no stop ramp runs.
    async fn settled(&self, timeout: Duration) -> Result<ArmState, String> {
        let deadline = Instant::now() + timeout;
        loop {
            let sent = self.last_sent.load(Ordering::Acquire);
            let stop = self.last_stop.load(Ordering::Acquire);
            if let Some(s) = self.handle.latest_state() {
                let seen = s.last_command.unwrap_or(0) >= sent;
                if seen && s.stops >= stop && !s.settling {
                    return Ok(s);
                }
            }
            if Instant::now() >= deadline {
                return Err(format!("the arm did not come to rest within {} ms", timeout.as_millis()));
            }
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    }

    async fn plan(self: &Arc<Self>, motion: Motion, from: Joints) -> Result<crate::motion::Plan, String> {
        let rt = Arc::clone(self);
        match tokio::task::spawn_blocking(move || rt.planner.plan(&motion, &from)).await {
            Ok(r) => r.map_err(|e| e.to_string()),
            Err(e) => Err(format!("planner task failed: {e}")),
        }
    }

    /// Validates, plans and sends one motion request under `rule`.
    async fn request(self: &Arc<Self>, cfg: &WamActorConfig, command: &ArmCommand) -> ArmReply {
        let epoch = self.user_stops.load(Ordering::Acquire);
        let motion = match to_motion(command) {
            Ok(Some(m)) => m,
            Ok(None) => return self.user_stop(),
            Err(e) => return rejected(e.to_string()),
        };
        let settle = Duration::from_millis(cfg.settle_timeout_ms);
        let state = match self.settled(settle).await {
            Ok(s) => s,
            Err(e) => return rejected(e),
        };
        let busy = state.motion_id.is_some() || state.queued > 0;
        let plan = match cfg.queue {
            QueueRule::Queue => {
                if state.queued >= cfg.max_queued {
                    return rejected(format!("{} motions already queued (at most {})", state.queued, cfg.max_queued));
                }
                self.plan(motion, state.plan_from).await
            }
            QueueRule::Preempt if !busy => self.plan(motion, state.plan_from).await,
            QueueRule::Preempt => {
                // Validate fully before stopping anything; then plan again from the rest pose.
                if let Err(e) = self.plan(motion, state.plan_from).await {
                    return rejected(e);
                }
                if self.user_stops.load(Ordering::Acquire) != epoch {
                    return rejected("cancelled by a Stop".into());
                }
                self.stop_loop();
                match self.settled(settle).await {
                    Ok(rest) => self
                        .plan(motion, rest.plan_from)
                        .await
                        .map_err(|e| format!("after stopping the running motion: {e}")),
                    Err(e) => Err(e),
                }
            }
        };
        let plan = match plan {
            Ok(p) => p,
            Err(e) => return rejected(e),
        };
        let views = u32::try_from(plan.views.len()).unwrap_or(u32::MAX);
        let arc_deg = plan.arc_deg as f32;
        let _g = lock(&self.send_lock);
        if self.user_stops.load(Ordering::Acquire) != epoch {
            return rejected("cancelled by a Stop".into());
        }
        let id = self.new_id();
        lock(&self.motions).insert(id, MotionInfo { views });
        match self.handle.execute(id, plan) {
            Ok(()) => {
                self.last_sent.fetch_max(id, Ordering::AcqRel);
                ArmReply::Accepted { motion_id: id, views, arc_deg }
            }
            Err(e) => {
                lock(&self.motions).remove(&id);
                rejected(e.to_string())
            }
        }
    }

    fn to_protocol_state(&self, s: &ArmState) -> hri_protocol::ArmState {
        let status = match s.status {
            ArmStatus::Idle if s.hand_closed => hri_protocol::ArmStatus::Holding,
            ArmStatus::Idle => hri_protocol::ArmStatus::Idle,
            ArmStatus::Moving => hri_protocol::ArmStatus::Moving,
            ArmStatus::Stopping => hri_protocol::ArmStatus::Stopping,
            ArmStatus::Fault => hri_protocol::ArmStatus::Fault {
                reason: lock(&self.fault).clone().unwrap_or_else(|| "fault".into()),
            },
        };
        let time_ns = (s.time.max(0.0) * 1e9) as u64;
        hri_protocol::ArmState {
            stamp_ns: self.start_ns.saturating_add(time_ns),
            joints: std::array::from_fn(|i| s.joints[i]),
            velocities: std::array::from_fn(|i| s.velocities[i]),
            tool_pose: s.tool,
            camera_pose: s.camera,
            motion_id: s.motion_id,
            status,
            overruns: s.overruns,
        }
    }

    /// The protocol event for a loop event; `None` for faults outside a motion (they show in
    /// the state's status).
    fn to_protocol_event(&self, e: ArmEvent) -> Option<hri_protocol::ArmEvent> {
        use hri_protocol::ArmEventKind as K;
        let done = |id: u64| {
            lock(&self.motions).remove(&id);
        };
        let (motion_id, kind) = match e {
            ArmEvent::MotionStarted { id, .. } => {
                *lock(&self.fault) = None;
                (id, K::Started)
            }
            ArmEvent::ViewReached { id, index, camera, .. } => {
                let of = lock(&self.motions).get(&id).map_or(0, |m| m.views);
                let index = u32::try_from(index).unwrap_or(u32::MAX);
                (id, K::ViewReached { index, of: of.max(index.saturating_add(1)), camera_pose: camera })
            }
            ArmEvent::HandClosed { id } => (id, K::Grasped),
            ArmEvent::HandOpened { id } => (id, K::Released),
            ArmEvent::MotionFinished { id } => {
                done(id);
                (id, K::Finished)
            }
            ArmEvent::MotionStopped { id } | ArmEvent::MotionCancelled { id } => {
                done(id);
                (id, K::Preempted)
            }
            ArmEvent::MotionFailed { id, reason } => {
                done(id);
                (id, K::Failed { reason: fit_text(&reason) })
            }
            ArmEvent::Fault { reason } => {
                *lock(&self.fault) = Some(fit_text(&reason));
                return None;
            }
        };
        Some(hri_protocol::ArmEvent { motion_id, kind })
    }
}

fn rejected(reason: String) -> ArmReply {
    ArmReply::Rejected { reason: fit_text(&reason) }
}

/// The crate's motion for a protocol command; `None` for `Stop`.
pub fn to_motion(command: &ArmCommand) -> Result<Option<Motion>, WamError> {
    let finite = |what: &str, p: &Point3<f64>| {
        if p.coords.iter().all(|v| v.is_finite()) {
            Ok(*p)
        } else {
            Err(WamError::NonFinite { what: what.into() })
        }
    };
    Ok(Some(match command {
        ArmCommand::Home => Motion::Home,
        ArmCommand::PointAt { target, standoff } => Motion::PointAt {
            target: finite("point_at target", target)?,
            standoff: *standoff,
        },
        ArmCommand::CollectHelix { center, radius, pitch, turns, views } => {
            let views = usize::try_from(*views).map_err(|_| invalid("views", "too many"))?;
            Motion::CollectHelix(HelixSpec::new(finite("helix center", center)?, *radius, *pitch, *turns, views))
        }
        ArmCommand::Pick { target } => Motion::Pick {
            target: finite("pick target", target)?,
        },
        ArmCommand::HandOver { to } => Motion::HandOver {
            to: finite("hand-over point", to)?,
        },
        ArmCommand::Stop => return Ok(None),
    }))
}

/// The control loop shared by every incarnation of one actor (see the module doc).
#[derive(Clone, Default)]
pub struct SharedController(Arc<Mutex<Option<Arc<WamRuntime>>>>, Arc<Mutex<Given>>);

/// The backend a [`SharedController`] was given, if any.
#[derive(Default)]
enum Given {
    /// None: the configured one is built.
    #[default]
    Nothing,
    Backend(Box<dyn Backend>),
    /// Taken by a loop that failed to start: later starts fail rather than drive another arm.
    Spent,
}

impl std::fmt::Debug for SharedController {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let running = lock(&self.0).is_some();
        f.debug_struct("SharedController").field("running", &running).finish()
    }
}

impl SharedController {
    /// An empty slot; the first actor start fills it with the configured backend's loop.
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty slot whose loop, when the first actor start fills it, drives `backend` (a real
    /// arm's driver, a recording wrapper) instead of the configured one.
    pub fn with_backend(backend: Box<dyn Backend>) -> Self {
        let c = Self::default();
        *lock(&c.1) = Given::Backend(backend);
        c
    }

    /// The running loop, starting it if none runs yet: over the backend passed in, else the
    /// one `cfg` names.
    pub fn get_or_start(&self, cfg: &WamActorConfig) -> Result<(Arc<WamRuntime>, bool), WamError> {
        let mut slot = lock(&self.0);
        if let Some(rt) = slot.as_ref() {
            return Ok((Arc::clone(rt), false));
        }
        let mut given = lock(&self.1);
        let arm = match std::mem::replace(&mut *given, Given::Spent) {
            Given::Nothing => {
                *given = Given::Nothing;
                cfg.build_backend()
            }
            Given::Backend(b) => b,
            Given::Spent => return Err(invalid("backend", "the arm backend passed in failed to start and cannot be started again")),
        };
        drop(given);
        let rt = Arc::new(WamRuntime::start(cfg, arm)?);
        *slot = Some(Arc::clone(&rt));
        Ok((rt, true))
    }

    /// The running loop, if started.
    pub fn runtime(&self) -> Option<Arc<WamRuntime>> {
        lock(&self.0).clone()
    }
}

/// Messages of the WamController actor.
pub enum WamMsg {
    /// A motion request from the bus (never `Stop`, which the queryable answers itself).
    Command(ArmRequest, RpcReplyPort<ArmReply>),
}

/// Arguments: rebuilt into a fresh state on every (re)start.
pub struct WamArgs {
    pub bus: Bus,
    pub cfg: WamActorConfig,
    pub controller: SharedController,
}

/// Drains the loop's channels and publishes on the bus; stops when dropped.
struct PublishThread {
    quit: Arc<AtomicBool>,
    join: Option<JoinHandle<()>>,
}

impl Drop for PublishThread {
    fn drop(&mut self) {
        self.quit.store(true, Ordering::Release);
        // Not joined: the thread notices within one receive timeout, and a successor waits
        // for the channels it holds.
        drop(self.join.take());
    }
}

fn publish_loop(
    rt: Arc<WamRuntime>,
    states: Publisher<hri_protocol::ArmState>,
    events: Publisher<hri_protocol::ArmEvent>,
    quit: Arc<AtomicBool>,
) {
    let outputs = loop {
        if quit.load(Ordering::Acquire) {
            return;
        }
        match rt.outputs.try_lock() {
            Ok(g) => break g,
            Err(std::sync::TryLockError::Poisoned(p)) => break p.into_inner(),
            Err(std::sync::TryLockError::WouldBlock) => std::thread::sleep(Duration::from_millis(2)),
        }
    };
    rt.attached.fetch_add(1, Ordering::AcqRel);
    rt.publishing.fetch_add(1, Ordering::AcqRel);
    drain(&rt, &outputs, &states, &events, &quit);
    rt.publishing.fetch_sub(1, Ordering::AcqRel);
}

fn drain(
    rt: &WamRuntime,
    outputs: &ControllerOutputs,
    states: &Publisher<hri_protocol::ArmState>,
    events: &Publisher<hri_protocol::ArmEvent>,
    quit: &AtomicBool,
) {
    // Skip what piled up while no actor was attached: only the newest state matters.
    let mut stale: Option<ArmState> = None;
    while let Ok(s) = outputs.states.try_recv() {
        stale = Some(s);
    }
    if let Some(s) = stale {
        publish_state(rt, states, &s);
    }
    while !quit.load(Ordering::Acquire) {
        match outputs.states.recv_timeout(Duration::from_millis(20)) {
            Ok(mut s) => {
                while let Ok(newer) = outputs.states.try_recv() {
                    s = newer;
                }
                publish_state(rt, states, &s);
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => {
                warn!("control loop has exited; state publishing stops");
                return;
            }
        }
        while let Ok(e) = outputs.events.try_recv() {
            if let Some(ev) = rt.to_protocol_event(e) {
                if let Err(err) = events.publish_blocking(&ev) {
                    warn!(error = %err, "arm event not published");
                }
            }
        }
    }
}

fn publish_state(rt: &WamRuntime, publisher: &Publisher<hri_protocol::ArmState>, s: &ArmState) {
    if let Err(e) = publisher.publish_blocking(&rt.to_protocol_state(s)) {
        debug!(error = %e, "arm state not published");
    }
}

/// The actor's state: its bus side; the control loop lives in the shared runtime.
pub struct WamState {
    rt: Arc<WamRuntime>,
    cfg: WamActorConfig,
    _serve: Subscription,
    _alive: zenoh::liveliness::LivelinessToken,
    _status: StatusTask,
    _publish: PublishThread,
}

/// The WamController actor shell.
pub struct WamController;

impl Actor for WamController {
    type Msg = WamMsg;
    type State = WamState;
    type Arguments = WamArgs;

    async fn pre_start(&self, myself: ActorRef<WamMsg>, args: WamArgs) -> Result<WamState, ActorProcessingErr> {
        let span = info_span!("wam");
        async move {
            let WamArgs { bus, cfg, controller } = args;
            let (rt, fresh) = controller.get_or_start(&cfg).map_err(ActorError::from)?;
            info!(fresh, "control loop {}", if fresh { "started" } else { "re-attached" });
            let node = bus.node(ACTOR_NAME).map_err(ActorError::from)?;
            let robot = bus.robot().clone();
            let state_pub = node.publisher(&keys::arm_state(&robot)).await.map_err(ActorError::from)?;
            let event_pub = node.publisher(&keys::arm_event(&robot)).await.map_err(ActorError::from)?;
            let quit = Arc::new(AtomicBool::new(false));
            let join = {
                let (rt, quit) = (Arc::clone(&rt), Arc::clone(&quit));
                std::thread::Builder::new()
                    .name("wam-publish".into())
                    .spawn(move || publish_loop(rt, state_pub, event_pub, quit))
                    .map_err(|e| ActorError::Thread(e.to_string()))?
            };
            let publish = PublishThread { quit, join: Some(join) };
            let reply_timeout = Duration::from_millis(cfg.reply_timeout_ms);
            let serve = {
                let rt = Arc::clone(&rt);
                let me = myself.clone();
                node.serve_fn(&keys::arm_command(&robot), move |env: Envelope<ArmRequest>| {
                    let req = env.body;
                    // Stop is taken here, ahead of the mailbox and of any request being planned.
                    let stop = matches!(req.command, ArmCommand::Stop).then(|| {
                        info!(request_id = req.request_id, "stop");
                        rt.user_stop()
                    });
                    let me = me.clone();
                    async move {
                        if let Some(reply) = stop {
                            return Ok(reply);
                        }
                        let (tx, rx) = ractor::concurrency::oneshot();
                        me.cast(WamMsg::Command(req, tx.into())).map_err(|_| "wam actor is gone".to_owned())?;
                        match tokio::time::timeout(reply_timeout, rx).await {
                            Ok(Ok(r)) => Ok(r),
                            Ok(Err(_)) => Err("wam actor dropped the request".to_owned()),
                            Err(_) => Err(format!("wam actor did not answer within {} ms", reply_timeout.as_millis())),
                        }
                    }
                })
                .await
                .map_err(ActorError::from)?
            };
            let alive = node.alive().await.map_err(ActorError::from)?;
            let status = node
                .spawn_status(Duration::from_millis(cfg.status_period_ms))
                .await
                .map_err(ActorError::from)?;
            Ok::<_, ActorProcessingErr>(WamState { rt, cfg, _serve: serve, _alive: alive, _status: status, _publish: publish })
        }
        .instrument(span)
        .await
    }

    async fn handle(&self, _myself: ActorRef<WamMsg>, msg: WamMsg, state: &mut WamState) -> Result<(), ActorProcessingErr> {
        match msg {
            WamMsg::Command(req, reply) => {
                let span = info_span!("wam_request", request_id = req.request_id, command = command_name(&req.command));
                let answer = state.rt.request(&state.cfg, &req.command).instrument(span.clone()).await;
                span.in_scope(|| match &answer {
                    ArmReply::Accepted { motion_id, .. } => info!(motion_id, "accepted"),
                    ArmReply::Rejected { reason } => info!(%reason, "rejected"),
                });
                if reply.send(answer).is_err() {
                    debug!("caller gave up before the reply");
                }
            }
        }
        Ok(())
    }
}

fn command_name(c: &ArmCommand) -> &'static str {
    match c {
        ArmCommand::Home => "home",
        ArmCommand::PointAt { .. } => "point_at",
        ArmCommand::CollectHelix { .. } => "collect_helix",
        ArmCommand::Pick { .. } => "pick",
        ArmCommand::HandOver { .. } => "hand_over",
        ArmCommand::Stop => "stop",
    }
}

/// The supervisor's child spec: every restart rebuilds the actor's bus side and re-attaches
/// to the one control loop this spec owns.
pub fn child_spec(bus: Bus, cfg: WamActorConfig) -> ChildSpec {
    child_spec_with(bus, cfg, SharedController::new())
}

/// [`child_spec`] over a given controller slot (tests and tools that inspect the loop).
pub fn child_spec_with(bus: Bus, cfg: WamActorConfig, controller: SharedController) -> ChildSpec {
    ChildSpec::new(ACTOR_NAME, move || {
        (
            WamController,
            WamArgs {
                bus: bus.clone(),
                cfg: cfg.clone(),
                controller: controller.clone(),
            },
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A driver whose arm never answers.
    struct Dead;
    impl Backend for Dead {
        fn read_joints(&mut self) -> Result<Joints, crate::BackendError> {
            Err(crate::BackendError::Fault("no CAN heartbeat".into()))
        }
        fn command_joints(&mut self, _: &Joints, _: &Joints, _: f64) -> Result<(), crate::BackendError> {
            Ok(())
        }
        fn set_hand(&mut self, _: bool) -> Result<(), crate::BackendError> {
            Ok(())
        }
    }

    #[test]
    fn a_backend_passed_in_that_fails_is_never_replaced_by_the_simulated_arm() {
        let cfg = WamActorConfig { realtime_priority: None, ..WamActorConfig::default() };
        let c = SharedController::with_backend(Box::new(Dead));
        let first = c.get_or_start(&cfg).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(first.contains("no CAN heartbeat"), "{first}");
        let again = c.get_or_start(&cfg).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(again.contains("cannot be started again"), "{again}");
        assert!(c.runtime().is_none());
    }

    #[test]
    fn config_defaults_round_trip_and_unknown_fields_are_refused() {
        let d = WamActorConfig::default();
        assert!(d.validate().is_ok());
        assert_eq!(d.control().state_every, 4);
        let json = serde_json::to_string(&d).expect("serialise");
        let back: WamActorConfig = serde_json::from_str(&json).expect("parse");
        assert_eq!(back, d);
        let partial: WamActorConfig = serde_json::from_str(r#"{"queue": "queue", "sim": {"time_constant": 0.01}}"#).expect("partial");
        assert_eq!((partial.queue, partial.sim.time_constant, partial.state_rate_hz), (QueueRule::Queue, 0.01, 125.0));
        assert!(serde_json::from_str::<WamActorConfig>(r#"{"state_rate": 100}"#).is_err());
    }

    #[test]
    fn bad_configs_are_rejected() {
        let bad = [
            WamActorConfig { state_rate_hz: 50.0, ..Default::default() },
            WamActorConfig { state_rate_hz: f64::NAN, ..Default::default() },
            WamActorConfig { initial_joints: [0.0, 0.0, 0.0, 4.0, 0.0, 0.0, 0.0], ..Default::default() },
            WamActorConfig { base: BasePose { xyz: [0.0, f64::INFINITY, 0.3], yaw: 0.0 }, ..Default::default() },
            WamActorConfig { sim: SimParams { time_constant: -1.0, ..Default::default() }, ..Default::default() },
            WamActorConfig { max_queued: 0, ..Default::default() },
        ];
        for c in bad {
            assert!(c.validate().is_err(), "{c:?}");
        }
        assert_eq!(WamActorConfig { state_rate_hz: 100.0, ..Default::default() }.control().state_every, 5);
    }

    #[test]
    fn base_pose_moves_the_model() {
        let c = WamActorConfig { base: BasePose { xyz: [1.0, 0.5, 0.4], yaw: std::f64::consts::FRAC_PI_2 }, ..Default::default() };
        let m = c.model();
        let p = m.world_to_base(&Point3::new(1.0, 1.5, 0.4));
        assert!((p - Point3::new(1.0, 0.0, 0.0)).norm() < 1e-12, "{p}");
    }

    #[test]
    fn commands_map_onto_motions() {
        let p = Point3::new(0.6, 0.1, 0.05);
        assert_eq!(to_motion(&ArmCommand::Home).ok(), Some(Some(Motion::Home)));
        assert_eq!(to_motion(&ArmCommand::Stop).ok(), Some(None));
        assert_eq!(to_motion(&ArmCommand::Pick { target: p }).ok(), Some(Some(Motion::Pick { target: p })));
        let h = ArmCommand::CollectHelix { center: p, radius: 0.1, pitch: 0.02, turns: 0.5, views: 6 };
        assert_eq!(to_motion(&h).ok(), Some(Some(Motion::CollectHelix(HelixSpec::new(p, 0.1, 0.02, 0.5, 6)))));
        let nan = ArmCommand::HandOver { to: Point3::new(0.0, f64::NAN, 0.0) };
        assert!(matches!(to_motion(&nan), Err(WamError::NonFinite { .. })));
    }

}
