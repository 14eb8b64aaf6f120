//! The control loop's owner, shared by every incarnation of the arm actor.
//!
//! **Ownership across restarts.** The 500 Hz control thread does not belong to the actor: it
//! lives in a [`WamRuntime`] held by a [`SharedController`] that
//! [`crate::actor::child_spec`] creates once and hands to every incarnation of the actor. The first `pre_start` starts the loop; a
//! restarted actor re-attaches to the running loop, so the arm keeps executing (or holding)
//! and never jumps. Only the bus side is rebuilt: the queryable, the publishers and the
//! publishing thread that drains the loop's channels. Events raised while the actor is down
//! wait in the loop's unbounded event channel and are published after the restart; states
//! are bounded and only the newest is published on re-attach. The loop ends when the last
//! holder of the `SharedController` (the supervisor's child spec) is dropped.
//!
//! **Queue rule** ([`QueueRule`](crate::config::QueueRule), `Preempt` by default, decided by [`crate::admission::admit`]): under `Preempt` a new motion stops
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
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use hri_kinematics::kinematics::Joints;
use hri_kinematics::motion::{Motion, Plan, Planner, PlannerConfig};
use hri_protocol::envelope::now_ns;
use hri_protocol::validate::fit_text;
use hri_protocol::{ArmCommand, ArmReply};

use crate::admission::{admit, stopped_since, Admission, Load};
use crate::backend::Backend;
use crate::config::{invalid, WamActorConfig};
use crate::control::{self, ArmEvent, ArmState, ArmStatus, ControllerHandle, ControllerOutputs};
use crate::error::WamError;
use crate::wire::{rejected, to_motion};

/// What the publishing thread needs to know about an accepted motion.
#[derive(Debug, Clone, Copy)]
struct MotionInfo {
    /// The caller's request that started it (its events carry it).
    request_id: u64,
    views: u32,
}

/// The running control loop and what every incarnation of the actor shares about it.
pub struct WamRuntime {
    handle: ControllerHandle,
    pub(crate) outputs: Mutex<ControllerOutputs>,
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
    pub(crate) attached: AtomicU64,
    pub(crate) publishing: AtomicU64,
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
    pub(crate) fn user_stop(&self) -> ArmReply {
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

    async fn plan(self: &Arc<Self>, motion: Motion, from: Joints) -> Result<Plan, String> {
        let rt = Arc::clone(self);
        match tokio::task::spawn_blocking(move || rt.planner.plan(&motion, &from)).await {
            Ok(r) => r.map_err(|e| e.to_string()),
            Err(e) => Err(format!("planner task failed: {e}")),
        }
    }

    /// Validates, plans and sends one motion request under `rule`.
    pub(crate) async fn request(self: &Arc<Self>, cfg: &WamActorConfig, request_id: u64, command: &ArmCommand) -> ArmReply {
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
        let plan = match admit(cfg.queue, cfg.max_queued, &Load::from(&state)) {
            Admission::Reject(reason) => return rejected(reason),
            Admission::PlanFrom(from) => self.plan(motion, from).await,
            Admission::Preempt { validate_from } => {
                // Validate fully before stopping anything; then plan again from the rest pose.
                if let Err(e) = self.plan(motion, validate_from).await {
                    return rejected(e);
                }
                if let Some(reason) = stopped_since(epoch, self.user_stops.load(Ordering::Acquire)) {
                    return rejected(reason);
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
        if let Some(reason) = stopped_since(epoch, self.user_stops.load(Ordering::Acquire)) {
            return rejected(reason);
        }
        let id = self.new_id();
        lock(&self.motions).insert(id, MotionInfo { request_id, views });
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

    pub(crate) fn to_protocol_state(&self, s: &ArmState) -> hri_protocol::ArmState {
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
    pub(crate) fn to_protocol_event(&self, e: ArmEvent) -> Option<hri_protocol::ArmEvent> {
        use hri_protocol::ArmEventKind as K;
        let info = |id: u64| lock(&self.motions).get(&id).copied();
        // (motion, kind, whether the motion ended)
        let (motion_id, kind, ended) = match e {
            ArmEvent::MotionStarted { id, .. } => {
                *lock(&self.fault) = None;
                (id, K::Started, false)
            }
            ArmEvent::ViewReached { id, index, camera, .. } => {
                let of = info(id).map_or(0, |m| m.views);
                let index = u32::try_from(index).unwrap_or(u32::MAX);
                (id, K::ViewReached { index, of: of.max(index.saturating_add(1)), camera_pose: camera }, false)
            }
            ArmEvent::HandClosed { id } => (id, K::Grasped, false),
            ArmEvent::HandOpened { id } => (id, K::Released, false),
            ArmEvent::MotionFinished { id } => (id, K::Finished, true),
            ArmEvent::MotionStopped { id } | ArmEvent::MotionCancelled { id } => (id, K::Preempted, true),
            ArmEvent::MotionFailed { id, reason } => (id, K::Failed { reason: fit_text(&reason) }, true),
            ArmEvent::Fault { reason } => {
                *lock(&self.fault) = Some(fit_text(&reason));
                return None;
            }
        };
        let motion = if ended { lock(&self.motions).remove(&motion_id) } else { info(motion_id) };
        let request_id = motion.map_or(0, |m| m.request_id);
        Some(hri_protocol::ArmEvent { request_id, motion_id, kind })
    }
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
}
