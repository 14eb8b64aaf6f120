//! The fixed-rate control loop: a [`ControlCore`] that advances one tick at a time (pure,
//! testable in simulated time) and [`spawn`], which runs it at 500 Hz on its own OS thread.
//!
//! Preemption rule: motions **queue**. A motion sent while another runs starts when the
//! running one finishes, and only if its first configuration matches where the arm then is
//! (within `start_tolerance`), otherwise it fails with `MotionFailed` and the arm holds; so
//! plan each motion from [`ArmState::plan_from`]. `Stop` always wins: it is a counter the loop
//! reads every tick (never stuck behind a full queue), before taking the commands already
//! sent, so a motion sent before a stop never survives it; it decelerates the arm at the
//! acceleration limits, reports `MotionStopped` for the running motion and `MotionCancelled`
//! for every queued one.

use nalgebra::Isometry3;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, Sender, SyncSender, TryRecvError, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use hri_kinematics::kinematics::{EndFrame, Joints, WamModel, DOF};
use hri_kinematics::motion::{MarkerKind, Plan};
use hri_kinematics::trajectory::Limits;

use crate::backend::Backend;
use crate::error::WamError;

/// Settings of the control loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlConfig {
    /// Tick period (libbarrett's default 2 ms, 500 Hz).
    pub period: Duration,
    /// Publish an [`ArmState`] every this many ticks (4 gives 125 Hz, keeping >= 100 Hz
    /// when ticks are skipped after an overrun).
    pub state_every: u32,
    /// How long before each deadline the loop stops sleeping and spins.
    pub spin: Duration,
    /// Largest allowed |measured - commanded| joint error (rad) before a fault.
    pub max_tracking_error: f64,
    /// Largest allowed gap (rad) between a queued plan's start and the arm's pose.
    pub start_tolerance: f64,
    /// Capacity of the command queue into the loop.
    pub command_capacity: usize,
    /// Capacity of the state channel out of the loop (states are dropped, and counted, when full).
    pub state_capacity: usize,
    /// Limits checked every tick (velocity tolerance 2 % above them).
    pub limits: Limits,
    /// SCHED_FIFO priority for the control thread (Linux; needs CAP_SYS_NICE or rtprio);
    /// `None`, or a refusal by the OS, leaves it on the normal scheduler (see [`LoopStats::scheduling`]).
    pub realtime_priority: Option<i32>,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            period: Duration::from_millis(2),
            state_every: 4,
            spin: Duration::from_micros(100),
            max_tracking_error: 0.15,
            start_tolerance: 0.02,
            command_capacity: 16,
            state_capacity: 256,
            limits: Limits::default(),
            realtime_priority: Some(50),
        }
    }
}

/// Puts the calling thread on SCHED_FIFO at `prio` and sets a 1 us timer slack.
#[cfg(target_os = "linux")]
fn make_realtime(prio: i32) -> Result<(), String> {
    let param = libc::sched_param {
        sched_priority: prio,
    };
    // SAFETY: pid 0 is the calling thread; `param` outlives the call.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    // SAFETY: PR_SET_TIMERSLACK takes one integer argument and touches no memory.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error().to_string())
    }
}

#[cfg(not(target_os = "linux"))]
fn make_realtime(_prio: i32) -> Result<(), String> {
    Err("real-time scheduling is implemented for Linux only".into())
}

/// What the arm is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmStatus {
    Idle,
    Moving,
    Stopping,
    /// The last motion ended in a fault (limit, tracking or backend); cleared by the next motion.
    Fault,
}

/// A snapshot of the arm, published at 100 Hz or more.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmState {
    pub seq: u64,
    /// Controller time (s since the loop started).
    pub time: f64,
    /// Measured joints.
    pub joints: Joints,
    /// Measured joint velocities (filtered differences).
    pub velocities: Joints,
    /// Last commanded joints.
    pub commanded: Joints,
    /// Flange pose in the world frame.
    pub tool: Isometry3<f64>,
    /// Eye-in-hand camera pose in the world frame.
    pub camera: Isometry3<f64>,
    pub motion_id: Option<u64>,
    pub status: ArmStatus,
    pub hand_closed: bool,
    /// Where the next motion sent now would have to start: the end of the last queued
    /// motion, or the held pose.
    pub plan_from: Joints,
    pub queued: usize,
    /// Id of the newest motion the loop has taken from its command channel.
    pub last_command: Option<u64>,
    /// Stop requests handled so far (compare with [`ControllerHandle::stop`]'s number).
    pub stops: u64,
    /// A stop (or fault) deceleration ramp is running; `plan_from` is not a rest pose yet.
    pub settling: bool,
    /// Ticks that overran their period since the loop started.
    pub overruns: u64,
}

/// Something that happened in the loop.
#[derive(Debug, Clone, PartialEq)]
pub enum ArmEvent {
    MotionStarted {
        id: u64,
        name: &'static str,
    },
    ViewReached {
        id: u64,
        index: usize,
        time: f64,
        joints: Joints,
        camera: Isometry3<f64>,
    },
    MotionFinished {
        id: u64,
    },
    MotionStopped {
        id: u64,
    },
    /// A queued motion dropped by a stop before it started.
    MotionCancelled {
        id: u64,
    },
    /// The hand closed on the object (pick).
    HandClosed {
        id: u64,
    },
    /// The hand opened (hand-over).
    HandOpened {
        id: u64,
    },
    MotionFailed {
        id: u64,
        reason: String,
    },
    Fault {
        reason: String,
    },
}

/// A command to the control thread.
#[derive(Debug)]
pub enum ControlCommand {
    Execute { id: u64, plan: Plan },
}

struct Active {
    id: u64,
    plan: Plan,
    t0: f64,
    next_marker: usize,
}

/// Deceleration to rest from (q0, v0) at the acceleration limits, joint by joint.
#[derive(Debug, Clone, Copy)]
struct StopRamp {
    t0: f64,
    q0: Joints,
    v0: Joints,
    acc: Joints,
}

impl StopRamp {
    fn sample(&self, t: f64) -> (Joints, Joints, bool) {
        let tau = (t - self.t0).max(0.0);
        let mut q = self.q0;
        let mut qd = Joints::zeros();
        let mut done = true;
        for i in 0..DOF {
            let v = self.v0[i];
            let a = self.acc[i];
            let ti = v.abs() / a;
            let s = v.signum();
            if tau < ti {
                done = false;
                q[i] += v * tau - 0.5 * s * a * tau * tau;
                qd[i] = v - s * a * tau;
            } else {
                q[i] += 0.5 * v * ti;
            }
        }
        (q, qd, done)
    }
}

/// One tick's worth of control logic, independent of threads and clocks.
pub struct ControlCore {
    model: WamModel,
    config: ControlConfig,
    active: Option<Active>,
    queue: VecDeque<(u64, Plan)>,
    ramp: Option<StopRamp>,
    hold: Joints,
    cmd_q: Joints,
    cmd_qd: Joints,
    meas_q: Joints,
    meas_qd: Joints,
    last_time: f64,
    status: ArmStatus,
    hand_closed: bool,
    seq: u64,
    last_command: Option<u64>,
}

impl ControlCore {
    /// A core holding the arm at `q0`.
    pub fn new(model: WamModel, config: ControlConfig, q0: Joints) -> Self {
        Self {
            model,
            config,
            active: None,
            queue: VecDeque::with_capacity(config.command_capacity),
            ramp: None,
            hold: q0,
            cmd_q: q0,
            cmd_qd: Joints::zeros(),
            meas_q: q0,
            meas_qd: Joints::zeros(),
            last_time: 0.0,
            status: ArmStatus::Idle,
            hand_closed: false,
            seq: 0,
            last_command: None,
        }
    }

    /// Current status.
    pub fn status(&self) -> ArmStatus {
        self.status
    }

    /// Queues a plan (see the module's preemption rule).
    pub fn enqueue(&mut self, id: u64, plan: Plan, events: &mut dyn FnMut(ArmEvent)) {
        self.last_command = Some(id);
        if self.queue.len() >= self.config.command_capacity {
            events(ArmEvent::MotionFailed {
                id,
                reason: "motion queue full".into(),
            });
            return;
        }
        self.queue.push_back((id, plan));
    }

    /// Stops now: decelerate, cancel the running and all queued motions.
    pub fn stop(&mut self, now: f64, events: &mut dyn FnMut(ArmEvent)) {
        if let Some(a) = self.active.take() {
            events(ArmEvent::MotionStopped { id: a.id });
        }
        for (id, _) in self.queue.drain(..) {
            events(ArmEvent::MotionCancelled { id });
        }
        self.begin_ramp(now);
        self.status = ArmStatus::Stopping;
    }

    fn begin_ramp(&mut self, now: f64) {
        self.ramp = Some(StopRamp {
            t0: now,
            q0: self.cmd_q,
            v0: self.cmd_qd,
            acc: self.config.limits.acceleration,
        });
    }

    fn abort(&mut self, now: f64, reason: String, events: &mut dyn FnMut(ArmEvent)) {
        if let Some(a) = self.active.take() {
            events(ArmEvent::MotionFailed {
                id: a.id,
                reason: reason.clone(),
            });
        }
        for (id, _) in self.queue.drain(..) {
            events(ArmEvent::MotionFailed {
                id,
                reason: format!("cancelled after fault: {reason}"),
            });
        }
        events(ArmEvent::Fault { reason });
        self.status = ArmStatus::Fault;
        self.begin_ramp(now);
    }

    /// Advances to controller time `now` (s): reads the arm, interpolates, checks limits and
    /// tracking, commands the backend, and reports events.
    pub fn tick(&mut self, now: f64, backend: &mut dyn Backend, events: &mut dyn FnMut(ArmEvent)) {
        let dt = if now > self.last_time {
            now - self.last_time
        } else {
            self.config.period.as_secs_f64()
        };
        self.last_time = now;
        match backend.read_joints() {
            Ok(q) if q.iter().all(|v| v.is_finite()) => {
                let v = (q - self.meas_q) / dt;
                self.meas_qd += (v - self.meas_qd) * 0.2;
                self.meas_q = q;
            }
            Ok(_) => {
                self.abort(now, "backend reported non-finite joints".into(), events);
                return;
            }
            Err(e) => {
                self.abort(now, format!("backend read failed: {e}"), events);
                return;
            }
        }

        if self.active.is_none() && self.ramp.is_none() {
            self.start_next(now, events);
        }

        let (q, qd) = if let Some(r) = self.ramp {
            let (q, qd, done) = r.sample(now);
            if done {
                self.ramp = None;
                self.hold = q;
                if self.status == ArmStatus::Stopping {
                    self.status = ArmStatus::Idle;
                }
            }
            (q, qd)
        } else if let Some(a) = self.active.as_mut() {
            let t = now - a.t0;
            let s = a.plan.trajectory.sample(t);
            while let Some(m) = a.plan.markers.get(a.next_marker) {
                if m.t > t + 1e-9 {
                    break;
                }
                match m.kind {
                    MarkerKind::View(index) => events(ArmEvent::ViewReached {
                        id: a.id,
                        index,
                        time: now,
                        joints: s.q,
                        camera: self.model.fk_world(&s.q, EndFrame::Camera),
                    }),
                    MarkerKind::CloseHand | MarkerKind::OpenHand => {
                        let close = m.kind == MarkerKind::CloseHand;
                        if let Err(e) = backend.set_hand(close) {
                            let reason = format!("hand command failed: {e}");
                            self.abort(now, reason, events);
                            return;
                        }
                        self.hand_closed = close;
                        events(if close {
                            ArmEvent::HandClosed { id: a.id }
                        } else {
                            ArmEvent::HandOpened { id: a.id }
                        });
                    }
                }
                a.next_marker += 1;
            }
            if t >= a.plan.trajectory.duration() {
                let end = a.plan.trajectory.end();
                events(ArmEvent::MotionFinished { id: a.id });
                self.active = None;
                self.hold = end;
                self.status = ArmStatus::Idle;
            }
            (s.q, s.qd)
        } else {
            (self.hold, Joints::zeros())
        };

        if let Err(reason) = self.check_command(&q, &qd) {
            self.cmd_qd = Joints::zeros();
            self.abort(now, reason, events);
            let _ = backend.command_joints(&self.cmd_q, &self.cmd_qd, dt);
            return;
        }
        let err = (self.meas_q - q).amax();
        if err > self.config.max_tracking_error && self.status != ArmStatus::Fault {
            self.cmd_q = self.meas_q;
            self.cmd_qd = Joints::zeros();
            self.hold = self.meas_q;
            self.abort(now, format!("tracking error {err:.3} rad"), events);
            let _ = backend.command_joints(&self.cmd_q, &self.cmd_qd, dt);
            return;
        }
        if let Err(e) = backend.command_joints(&q, &qd, dt) {
            self.abort(now, format!("backend command failed: {e}"), events);
            return;
        }
        self.cmd_q = q;
        self.cmd_qd = qd;
    }

    fn start_next(&mut self, now: f64, events: &mut dyn FnMut(ArmEvent)) {
        while let Some((id, plan)) = self.queue.pop_front() {
            let gap = (plan.trajectory.start() - self.hold).amax();
            if gap > self.config.start_tolerance {
                events(ArmEvent::MotionFailed {
                    id,
                    reason: format!("plan starts {gap:.3} rad away from the arm's pose"),
                });
                continue;
            }
            events(ArmEvent::MotionStarted {
                id,
                name: plan.name,
            });
            self.active = Some(Active {
                id,
                plan,
                t0: now,
                next_marker: 0,
            });
            self.status = ArmStatus::Moving;
            return;
        }
    }

    fn check_command(&self, q: &Joints, qd: &Joints) -> Result<(), String> {
        for i in 0..DOF {
            if !q[i].is_finite() || !qd[i].is_finite() {
                return Err(format!("non-finite command on joint {}", i + 1));
            }
            if q[i] < self.model.lower[i] - 1e-9 || q[i] > self.model.upper[i] + 1e-9 {
                return Err(format!(
                    "joint {} command {:.4} outside its limits",
                    i + 1,
                    q[i]
                ));
            }
            if qd[i].abs() > self.config.limits.velocity[i] * 1.02 {
                return Err(format!(
                    "joint {} speed {:.3} rad/s over its limit",
                    i + 1,
                    qd[i]
                ));
            }
        }
        Ok(())
    }

    /// A snapshot of the arm now.
    pub fn state(&mut self) -> ArmState {
        self.seq += 1;
        let lf = self.model.link_frames(&self.meas_q);
        let w = self.model.world_from_base;
        let flange = w.compose(&lf.flange());
        let camera = flange.compose(&self.model.flange_from_camera);
        let plan_from = self
            .queue
            .back()
            .map(|(_, p)| p.trajectory.end())
            .or_else(|| self.active.as_ref().map(|a| a.plan.trajectory.end()))
            .unwrap_or(if self.ramp.is_some() {
                self.cmd_q
            } else {
                self.hold
            });
        ArmState {
            seq: self.seq,
            time: self.last_time,
            joints: self.meas_q,
            velocities: self.meas_qd,
            commanded: self.cmd_q,
            tool: flange.to_isometry(),
            camera: camera.to_isometry(),
            motion_id: self.active.as_ref().map(|a| a.id),
            status: self.status,
            hand_closed: self.hand_closed,
            plan_from,
            queued: self.queue.len(),
            last_command: self.last_command,
            stops: 0,
            settling: self.ramp.is_some(),
            overruns: 0,
        }
    }
}

/// Timing statistics of the loop: tick periods in a 1 us histogram, lateness and overruns.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopStats {
    pub nominal_period_us: f64,
    pub ticks: u64,
    /// Ticks whose work ended after the next tick's deadline.
    pub overruns: u64,
    /// Ticks skipped to catch up after an overrun.
    pub skipped: u64,
    /// States dropped because the state channel was full.
    pub dropped_states: u64,
    pub max_period_us: f64,
    pub min_period_us: f64,
    pub max_lateness_us: f64,
    pub max_work_us: f64,
    /// The scheduler the loop ran under, e.g. `SCHED_FIFO 50` or why it stayed `SCHED_OTHER`.
    pub scheduling: String,
    hist: Vec<u32>,
}

const HIST_BINS: usize = 20_000;

impl LoopStats {
    fn new(period: Duration) -> Self {
        Self {
            nominal_period_us: period.as_secs_f64() * 1e6,
            ticks: 0,
            overruns: 0,
            skipped: 0,
            dropped_states: 0,
            max_period_us: 0.0,
            min_period_us: f64::INFINITY,
            max_lateness_us: 0.0,
            max_work_us: 0.0,
            scheduling: "SCHED_OTHER".into(),
            hist: vec![0; HIST_BINS],
        }
    }

    fn record_period(&mut self, us: f64) {
        let bin = (us.max(0.0) as usize).min(HIST_BINS - 1);
        self.hist[bin] += 1;
        self.max_period_us = self.max_period_us.max(us);
        self.min_period_us = self.min_period_us.min(us);
    }

    /// Number of recorded periods.
    pub fn samples(&self) -> u64 {
        self.hist.iter().map(|&c| u64::from(c)).sum()
    }

    /// The `p`-quantile (0..=1) of the tick period in microseconds (1 us resolution).
    pub fn period_percentile(&self, p: f64) -> f64 {
        let n = self.samples();
        if n == 0 {
            return 0.0;
        }
        let target = ((p.clamp(0.0, 1.0) * n as f64).ceil() as u64).max(1);
        let mut acc = 0u64;
        for (i, &c) in self.hist.iter().enumerate() {
            acc += u64::from(c);
            if acc >= target {
                return i as f64 + 0.5;
            }
        }
        HIST_BINS as f64
    }

    /// The `p`-quantile of |period - nominal| in microseconds.
    pub fn jitter_percentile(&self, p: f64) -> f64 {
        let n = self.samples();
        if n == 0 {
            return 0.0;
        }
        let nominal = self.nominal_period_us;
        let mut devs: Vec<(f64, u32)> = self
            .hist
            .iter()
            .enumerate()
            .filter(|(_, &c)| c > 0)
            .map(|(i, &c)| (((i as f64 + 0.5) - nominal).abs(), c))
            .collect();
        devs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let target = ((p.clamp(0.0, 1.0) * n as f64).ceil() as u64).max(1);
        let mut acc = 0u64;
        for (d, c) in devs {
            acc += u64::from(c);
            if acc >= target {
                return d;
            }
        }
        0.0
    }
}

/// Where the loop's outputs arrive.
pub struct ControllerOutputs {
    /// Arm snapshots every `state_every` ticks.
    pub states: Receiver<ArmState>,
    /// Motion and fault events.
    pub events: Receiver<ArmEvent>,
}

struct Shared {
    stop_requests: AtomicU64,
    shutdown: AtomicBool,
    latest: Mutex<Option<ArmState>>,
}

/// The caller's side of a running control thread.
pub struct ControllerHandle {
    tx: SyncSender<ControlCommand>,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<LoopStats>>,
}

impl ControllerHandle {
    /// Queues a planned motion; fails at once if the command queue is full or the loop ended.
    pub fn execute(&self, id: u64, plan: Plan) -> Result<(), WamError> {
        match self.tx.try_send(ControlCommand::Execute { id, plan }) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(_)) => Err(WamError::QueueFull),
            Err(TrySendError::Disconnected(_)) => Err(WamError::ControllerGone),
        }
    }

    /// Stops the arm at the next tick; always wins over every motion sent before it. Returns
    /// the stop's number: the stop has been handled once [`ArmState::stops`] reaches it.
    pub fn stop(&self) -> u64 {
        self.shared.stop_requests.fetch_add(1, Ordering::AcqRel) + 1
    }

    /// The latest published snapshot.
    pub fn latest_state(&self) -> Option<ArmState> {
        self.shared.latest.lock().ok().and_then(|g| *g)
    }

    /// Ends the loop (holding the arm where it was commanded) and returns its statistics.
    pub fn shutdown(mut self) -> Result<LoopStats, WamError> {
        self.join()
    }

    fn join(&mut self) -> Result<LoopStats, WamError> {
        self.shared.shutdown.store(true, Ordering::Release);
        match self.thread.take() {
            Some(t) => t.join().map_err(|_| WamError::ControllerGone),
            None => Err(WamError::ControllerGone),
        }
    }
}

impl Drop for ControllerHandle {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.join();
        }
    }
}

/// Sleeps until `deadline`, spinning for the last `spin` to cut wake-up jitter.
fn sleep_until(deadline: Instant, spin: Duration) {
    let now = Instant::now();
    if deadline > now + spin {
        std::thread::sleep(deadline - now - spin);
    }
    while Instant::now() < deadline {
        std::hint::spin_loop();
    }
}

/// Starts the control loop on a new OS thread named `wam-control`, holding the arm where the
/// backend reports it.
pub fn spawn<B: Backend + 'static>(
    mut backend: B,
    model: WamModel,
    config: ControlConfig,
) -> Result<(ControllerHandle, ControllerOutputs), WamError> {
    let q0 = backend.read_joints()?;
    model.check_joints(&q0)?;
    let (tx, rx) = mpsc::sync_channel::<ControlCommand>(config.command_capacity);
    let (state_tx, state_rx) = mpsc::sync_channel::<ArmState>(config.state_capacity);
    let (event_tx, event_rx) = mpsc::channel::<ArmEvent>();
    let shared = Arc::new(Shared {
        stop_requests: AtomicU64::new(0),
        shutdown: AtomicBool::new(false),
        latest: Mutex::new(None),
    });
    let sh = Arc::clone(&shared);
    let thread = std::thread::Builder::new()
        .name("wam-control".into())
        .spawn(move || run_loop(&mut backend, model, config, q0, rx, state_tx, event_tx, &sh))
        .map_err(|e| {
            WamError::Backend(crate::backend::BackendError::Fault(format!("spawn: {e}")))
        })?;
    Ok((
        ControllerHandle {
            tx,
            shared,
            thread: Some(thread),
        },
        ControllerOutputs {
            states: state_rx,
            events: event_rx,
        },
    ))
}

#[allow(clippy::too_many_arguments)]
fn run_loop(
    backend: &mut dyn Backend,
    model: WamModel,
    config: ControlConfig,
    q0: Joints,
    rx: Receiver<ControlCommand>,
    state_tx: SyncSender<ArmState>,
    event_tx: Sender<ArmEvent>,
    shared: &Shared,
) -> LoopStats {
    let mut core = ControlCore::new(model, config, q0);
    let mut stats = LoopStats::new(config.period);
    if let Some(prio) = config.realtime_priority {
        stats.scheduling = match make_realtime(prio) {
            Ok(()) => format!("SCHED_FIFO {prio}"),
            Err(e) => format!("SCHED_OTHER (SCHED_FIFO {prio} refused: {e})"),
        };
    }
    let period_s = config.period.as_secs_f64();
    let period_ns = u64::try_from(config.period.as_nanos())
        .unwrap_or(u64::MAX)
        .max(1);
    let every = u64::from(config.state_every.max(1));
    let mut emit = |e: ArmEvent| {
        let _ = event_tx.send(e);
    };
    let start = Instant::now();
    let mut k: u64 = 0;
    let mut deadline = start;
    let mut prev_wake: Option<Instant> = None;
    let mut next_state: u64 = 0;
    let mut stops_handled: u64 = 0;
    loop {
        sleep_until(deadline, config.spin);
        let wake = Instant::now();
        if let Some(p) = prev_wake {
            stats.record_period((wake - p).as_secs_f64() * 1e6);
        }
        prev_wake = Some(wake);
        stats.max_lateness_us = stats
            .max_lateness_us
            .max((wake - deadline).as_secs_f64() * 1e6);
        if shared.shutdown.load(Ordering::Acquire) {
            break;
        }
        let now = k as f64 * period_s;
        // The stop counter is read before the commands: whatever was sent before a stop is
        // then in the queue when the stop clears it.
        let stop_requests = shared.stop_requests.load(Ordering::Acquire);
        for _ in 0..config.command_capacity.max(1) {
            match rx.try_recv() {
                Ok(ControlCommand::Execute { id, plan }) => core.enqueue(id, plan, &mut emit),
                Err(TryRecvError::Empty) | Err(TryRecvError::Disconnected) => break,
            }
        }
        if stop_requests > stops_handled {
            stops_handled = stop_requests;
            core.stop(now, &mut emit);
        }
        core.tick(now, backend, &mut emit);
        if k >= next_state {
            next_state = k + every;
            let mut st = core.state();
            st.stops = stops_handled;
            st.overruns = stats.overruns;
            if state_tx.try_send(st).is_err() {
                stats.dropped_states += 1;
            }
            if let Ok(mut g) = shared.latest.try_lock() {
                *g = Some(st);
            }
        }
        stats.ticks += 1;
        let done = Instant::now();
        stats.max_work_us = stats.max_work_us.max((done - wake).as_secs_f64() * 1e6);
        k += 1;
        deadline = start + Duration::from_nanos(period_ns.saturating_mul(k));
        if done > deadline {
            stats.overruns += 1;
            let behind = u64::try_from((done - start).as_nanos() / u128::from(period_ns))
                .unwrap_or(u64::MAX)
                + 1;
            if behind > k {
                stats.skipped += behind - k;
                k = behind;
                deadline = start + Duration::from_nanos(period_ns.saturating_mul(k));
            }
        }
    }
    stats
}
