//! The WamController actor over real Zenoh: a MockPeer with its own session sends arm
//! commands as queries and watches `ArmState` and `ArmEvent` on the bus.

use std::time::{Duration, Instant};

use hri_bus::mock::Expect;
use hri_bus::supervisor::{RestartPolicy, SupervisorHandle};
use hri_bus::{config, Bus, BusError, MockPeer};
use hri_protocol::{codec, keys, ArmCommand, ArmEvent, ArmEventKind, ArmReply, ArmRequest, ArmState, ArmStatus, Envelope, RobotId};
use hri_wam::actor::{child_spec_with, WamArgs, WamMsg};
use hri_wam::config::SimParams;
use hri_wam::runtime::SharedController;
use hri_wam::kinematics::{rotation_angle, HOME, MAX_JOINT_VELOCITY};
use hri_wam::{HelixSpec, Motion, Planner, PlannerConfig, QueueRule, WamActorConfig, WamController};
use nalgebra::Point3;
use ractor::{Actor, ActorRef};

const WAIT: Duration = Duration::from_secs(5);
/// A pose a second or two of motion away from home.
const FAR: [f64; 7] = [0.8, -1.0, 0.3, 2.0, 0.2, 0.3, 0.1];
/// A pose a fraction of a second away from home.
const NEAR: [f64; 7] = [0.2, -1.7, 0.1, 2.9, 0.1, 0.1, 0.1];

fn cfg(initial: [f64; 7]) -> WamActorConfig {
    WamActorConfig {
        initial_joints: initial,
        sim: SimParams { time_constant: 0.005, noise_std: 0.0, seed: 1 },
        realtime_priority: None,
        status_period_ms: 200,
        ..WamActorConfig::default()
    }
}

async fn sessions(robot: &str) -> (Bus, MockPeer) {
    let robot = RobotId::new(robot).expect("robot id");
    let port = config::free_tcp_port().expect("free port");
    let bus = Bus::open(config::loopback_peer(Some(port), &[]).expect("config"), robot.clone()).await.expect("actor session");
    let mock = MockPeer::connect_loopback(port, robot).await.expect("mock session");
    (bus, mock)
}

/// The actor alone (no supervisor) on its own session, and a MockPeer connected to it.
async fn start(robot: &str, cfg: WamActorConfig) -> (Bus, MockPeer, ActorRef<WamMsg>) {
    let (bus, mock) = sessions(robot).await;
    let args = WamArgs { bus: bus.clone(), cfg, controller: SharedController::new() };
    let (actor, _) = Actor::spawn(None, WamController, args).await.expect("spawn wam");
    (bus, mock, actor)
}

async fn send(mock: &MockPeer, id: u64, command: ArmCommand) -> Result<ArmReply, BusError> {
    mock.query(&keys::arm_command(mock.robot()), &ArmRequest { request_id: id, command }, WAIT).await
}

async fn accepted(mock: &MockPeer, id: u64, command: ArmCommand) -> u64 {
    match send(mock, id, command.clone()).await.expect("reply") {
        ArmReply::Accepted { motion_id, .. } => motion_id,
        ArmReply::Rejected { reason } => panic!("{command:?} rejected: {reason}"),
    }
}

async fn rejected(mock: &MockPeer, command: ArmCommand) -> String {
    match send(mock, 1, command.clone()).await.expect("reply") {
        ArmReply::Rejected { reason } => reason,
        ArmReply::Accepted { motion_id, .. } => panic!("{command:?} accepted as {motion_id}"),
    }
}

/// The events of `id` until (and including) the first terminal one.
async fn events_of(ev: &mut Expect<ArmEvent>, id: u64, within: Duration) -> Vec<ArmEventKind> {
    let deadline = Instant::now() + within;
    let mut out = Vec::new();
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let e = ev.next_matching(left, |e| e.motion_id == id).await.expect("event of the motion");
        let terminal = matches!(e.body.kind, ArmEventKind::Finished | ArmEventKind::Preempted | ArmEventKind::Failed { .. });
        out.push(e.body.kind);
        if terminal {
            return out;
        }
    }
}

fn names(kinds: &[ArmEventKind]) -> Vec<String> {
    kinds
        .iter()
        .map(|k| match k {
            ArmEventKind::ViewReached { index, of, .. } => format!("view {index}/{of}"),
            other => format!("{other:?}"),
        })
        .collect()
}

fn max_abs(v: &[f64; 7]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

fn dist(a: &[f64; 7], b: &[f64; 7]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

/// The first state for which `pred` holds.
async fn state_where(st: &mut Expect<ArmState>, within: Duration, pred: impl Fn(&ArmState) -> bool) -> ArmState {
    st.next_matching(within, pred).await.expect("a matching arm state").body
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn home_is_accepted_and_finishes() {
    let (_bus, mock, actor) = start("wam-home", cfg(NEAR)).await;
    let r = mock.robot().clone();
    let mut ev = mock.expect(&keys::arm_event(&r)).await.expect("events");
    let mut st = mock.expect(&keys::arm_state(&r)).await.expect("states");
    let id = accepted(&mock, 1, ArmCommand::Home).await;
    assert_eq!(names(&events_of(&mut ev, id, WAIT).await), ["Started", "Finished"]);
    let s = state_where(&mut st, WAIT, |s| s.motion_id.is_none() && s.status == ArmStatus::Idle && dist(&s.joints, &HOME) < 1e-3).await;
    assert!(max_abs(&s.velocities) < 0.05, "{:?}", s.velocities);
    // Home from home is an empty motion that still starts and finishes.
    let again = accepted(&mock, 2, ArmCommand::Home).await;
    assert!(again > id);
    assert_eq!(names(&events_of(&mut ev, again, WAIT).await), ["Started", "Finished"]);
    actor.stop(None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn helix_reports_every_view_in_order_at_the_planned_camera_poses() {
    let c = cfg(HOME);
    let spec = HelixSpec::new(Point3::new(0.55, 0.0, 0.05), 0.15, 0.05, 0.25, 4);
    let plan = Planner::new(c.model(), PlannerConfig::default())
        .plan(&Motion::CollectHelix(spec), &c.initial())
        .expect("feasible helix");
    let (_bus, mock, actor) = start("wam-helix", c).await;
    let r = mock.robot().clone();
    let mut ev = mock.expect(&keys::arm_event(&r)).await.expect("events");
    let cmd = ArmCommand::CollectHelix { center: spec.center, radius: spec.radius, pitch: spec.pitch, turns: spec.turns, views: 4 };
    let id = accepted(&mock, 2, cmd).await;
    let kinds = events_of(&mut ev, id, Duration::from_secs(20)).await;
    assert_eq!(names(&kinds), ["Started", "view 0/4", "view 1/4", "view 2/4", "view 3/4", "Finished"]);
    for k in &kinds {
        if let ArmEventKind::ViewReached { index, camera_pose, .. } = k {
            let planned = &plan.views[*index as usize].camera;
            let dp = (camera_pose.translation.vector - planned.translation.vector).norm();
            let da = rotation_angle(&camera_pose.rotation, &planned.rotation).to_degrees();
            assert!(dp < 5e-3 && da < 1.0, "view {index}: {dp} m, {da} deg from the plan");
        }
    }
    actor.stop(None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_targets_are_rejected_with_a_reason_and_nothing_moves() {
    let (_bus, mock, actor) = start("wam-reject", cfg(HOME)).await;
    let r = mock.robot().clone();
    let mut ev = mock.expect(&keys::arm_event(&r)).await.expect("events");

    // NaN never reaches the actor: a well-behaved sender refuses to send it, and a raw one
    // gets an error reply that says why.
    let nan = ArmCommand::PointAt { target: Point3::new(f64::NAN, 0.0, 0.2), standoff: 0.2 };
    assert!(matches!(send(&mock, 1, nan.clone()).await, Err(BusError::Codec(_))));
    let bytes = codec::encode(&Envelope::new("mock-peer", 0, 0, ArmRequest { request_id: 1, command: nan })).expect("encode");
    let replies = mock.node().bus().session().get(keys::arm_command(&r).key()).payload(bytes).await.expect("get");
    let err = replies.recv_async().await.expect("a reply").result().expect_err("an error reply").payload().to_bytes().into_owned();
    let reason = String::from_utf8_lossy(&err);
    assert!(reason.contains("target") && reason.contains("finite"), "{reason}");
    let far = rejected(&mock, ArmCommand::Pick { target: Point3::new(2.0, 0.0, 0.1) }).await;
    assert!(far.contains("out of the workspace"), "{far}");
    let behind = rejected(&mock, ArmCommand::PointAt { target: Point3::new(-0.6, 0.0, 0.3), standoff: 0.2 }).await;
    assert!(behind.contains("behind the robot"), "{behind}");
    let helix = ArmCommand::CollectHelix { center: Point3::new(0.95, 0.0, 0.05), radius: 0.35, pitch: 0.1, turns: 1.0, views: 12 };
    let h = rejected(&mock, helix).await;
    assert!(h.contains("helix"), "{h}");
    let tiny = rejected(&mock, ArmCommand::PointAt { target: Point3::new(0.6, 0.0, 0.1), standoff: 0.001 }).await;
    assert!(tiny.contains("standoff"), "{tiny}");

    // The arm keeps its pose: no event, no motion, the joints where they started.
    ev.none_within(Duration::from_millis(300)).await.expect("no events");
    let mut st = mock.expect(&keys::arm_state(&r)).await.expect("states");
    let t0 = Instant::now();
    let mut n = 0;
    while t0.elapsed() < Duration::from_millis(300) {
        let s = st.next(WAIT).await.expect("state").body;
        assert_eq!((s.motion_id, &s.status), (None, &ArmStatus::Idle));
        assert!(dist(&s.joints, &HOME) < 1e-12 && max_abs(&s.velocities) < 1e-12);
        n += 1;
    }
    assert!(n > 10);
    actor.stop(None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stop_during_a_motion_preempts_it_and_the_arm_comes_to_rest() {
    let (_bus, mock, actor) = start("wam-stop", cfg(FAR)).await;
    let r = mock.robot().clone();
    let mut ev = mock.expect(&keys::arm_event(&r)).await.expect("events");
    let id = accepted(&mock, 1, ArmCommand::Home).await;
    ev.next_matching(WAIT, |e| e.motion_id == id && e.kind == ArmEventKind::Started).await.expect("started");
    tokio::time::sleep(Duration::from_millis(300)).await;
    let mut st = mock.expect(&keys::arm_state(&r)).await.expect("states");
    let moving = state_where(&mut st, WAIT, |s| s.motion_id == Some(id)).await;
    assert!(max_abs(&moving.velocities) > 0.1, "not moving: {:?}", moving.velocities);
    accepted(&mock, 2, ArmCommand::Stop).await;
    assert_eq!(names(&events_of(&mut ev, id, Duration::from_secs(1)).await), ["Preempted"]);
    let rest = state_where(&mut st, Duration::from_secs(2), |s| s.status == ArmStatus::Idle && max_abs(&s.velocities) < 1e-3).await;
    assert_eq!(rest.motion_id, None);
    assert!(dist(&rest.joints, &HOME) > 0.1, "stopped short of home");
    let later = state_where(&mut st, WAIT, |s| s.stamp_ns > rest.stamp_ns + 200_000_000).await;
    assert!(dist(&later.joints, &rest.joints) < 1e-3, "the arm holds where it stopped");
    // Stop with nothing running is accepted too.
    accepted(&mock, 3, ArmCommand::Stop).await;
    actor.stop(None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn arm_state_arrives_at_100_hz_or_more() {
    let (_bus, mock, actor) = start("wam-rate", cfg(HOME)).await;
    let r = mock.robot().clone();
    let mut st = mock.expect(&keys::arm_state(&r)).await.expect("states");
    let first = st.next(WAIT).await.expect("first state").body;
    let t0 = Instant::now();
    let (mut n, mut last) = (0u32, first.stamp_ns);
    while t0.elapsed() < Duration::from_secs(1) {
        if let Ok(env) = st.next(Duration::from_millis(100)).await {
            assert!(env.body.stamp_ns > last, "stamps increase");
            last = env.body.stamp_ns;
            n += 1;
        }
    }
    let rate = f64::from(n) / t0.elapsed().as_secs_f64();
    eprintln!("ArmState rate over the bus: {rate:.1} Hz ({n} messages)");
    assert!(n >= 80, "only {n} states in 1 s");
    actor.stop(None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_on_the_command_key_gets_an_error_and_is_counted() {
    let (bus, mock, actor) = start("wam-garbage", cfg(NEAR)).await;
    let r = mock.robot().clone();
    let key = keys::arm_command(&r);
    mock.node().wait_for_service(&key, WAIT).await.expect("served");
    let replies = mock.node().bus().session().get(key.key()).payload(b"\x07not an envelope".to_vec()).await.expect("get");
    let reply = replies.recv_async().await.expect("a reply");
    assert!(reply.result().is_err(), "garbage must be answered with an error");
    let status = bus.status_of("wam");
    let c = status.counters.iter().find(|c| c.key == key.key()).expect("command key counters");
    assert_eq!((c.decode_errors, c.delivered), (1, 0));
    // The actor still works.
    accepted(&mock, 1, ArmCommand::Home).await;
    actor.stop(None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_new_motion_preempts_the_running_one_by_default() {
    let (_bus, mock, actor) = start("wam-preempt", cfg(FAR)).await;
    let r = mock.robot().clone();
    let mut ev = mock.expect(&keys::arm_event(&r)).await.expect("events");
    let first = accepted(&mock, 1, ArmCommand::Home).await;
    ev.next_matching(WAIT, |e| e.motion_id == first && e.kind == ArmEventKind::Started).await.expect("started");
    let second = accepted(&mock, 2, ArmCommand::PointAt { target: Point3::new(0.6, 0.25, 0.03), standoff: 0.1 }).await;
    assert!(second > first);
    assert_eq!(names(&events_of(&mut ev, first, WAIT).await), ["Preempted"]);
    assert_eq!(names(&events_of(&mut ev, second, Duration::from_secs(10)).await), ["Started", "Finished"]);
    actor.stop(None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn under_the_queue_rule_motions_run_one_after_the_other() {
    let (_bus, mock, actor) = start("wam-queue", WamActorConfig { queue: QueueRule::Queue, ..cfg(NEAR) }).await;
    let r = mock.robot().clone();
    let mut ev = mock.expect(&keys::arm_event(&r)).await.expect("events");
    let first = accepted(&mock, 1, ArmCommand::Home).await;
    let second = accepted(&mock, 2, ArmCommand::PointAt { target: Point3::new(0.6, 0.25, 0.03), standoff: 0.1 }).await;
    let mut order = Vec::new();
    while order.len() < 4 {
        let e = ev.next(Duration::from_secs(10)).await.expect("event").body;
        order.push(format!("{} {:?}", if e.motion_id == first { 1 } else if e.motion_id == second { 2 } else { 0 }, e.kind));
    }
    assert_eq!(order, ["1 Started", "1 Finished", "2 Started", "2 Finished"]);
    actor.stop(None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pick_grasps_and_hand_over_releases() {
    let (_bus, mock, actor) = start("wam-pick", cfg(HOME)).await;
    let r = mock.robot().clone();
    let mut ev = mock.expect(&keys::arm_event(&r)).await.expect("events");
    let mut st = mock.expect(&keys::arm_state(&r)).await.expect("states");
    let pick = accepted(&mock, 1, ArmCommand::Pick { target: Point3::new(0.5, -0.1, 0.04) }).await;
    assert_eq!(names(&events_of(&mut ev, pick, Duration::from_secs(20)).await), ["Started", "Grasped", "Finished"]);
    state_where(&mut st, WAIT, |s| s.status == ArmStatus::Holding).await;
    let give = accepted(&mock, 2, ArmCommand::HandOver { to: Point3::new(1.3, 0.3, 0.5) }).await;
    assert_eq!(names(&events_of(&mut ev, give, Duration::from_secs(20)).await), ["Started", "Released", "Finished"]);
    state_where(&mut st, WAIT, |s| s.status == ArmStatus::Idle && s.motion_id.is_none()).await;
    actor.stop(None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarted_actor_reattaches_to_the_running_loop_without_a_jump() {
    let (bus, mock) = sessions("wam-restart").await;
    let r = mock.robot().clone();
    let policy = RestartPolicy { backoff_initial: Duration::from_millis(50), ..RestartPolicy::default() };
    let controller = SharedController::new();
    let spec = child_spec_with(bus.clone(), cfg(FAR), controller.clone());
    let sup = SupervisorHandle::start(vec![spec], policy, Some(bus.clone())).await.expect("supervisor");
    let mut ev = mock.expect(&keys::arm_event(&r)).await.expect("events");
    let mut st = mock.expect(&keys::arm_state(&r)).await.expect("states");
    let id = accepted(&mock, 1, ArmCommand::Home).await;
    ev.next_matching(WAIT, |e| e.motion_id == id && e.kind == ArmEventKind::Started).await.expect("started");
    tokio::time::sleep(Duration::from_millis(200)).await;
    let old = sup.child::<WamMsg>("wam").await.expect("wam running");
    old.kill();
    // The motion runs on while the shell restarts; its end is reported by the new shell.
    assert_eq!(names(&events_of(&mut ev, id, WAIT).await), ["Finished"]);
    let new = sup.child::<WamMsg>("wam").await.expect("wam restarted");
    assert_ne!(new.get_id(), old.get_id());
    assert!(bus.status_of("wam").restarts >= 1);
    // One loop throughout; the new shell's publishing thread replaced the old one.
    let rt = controller.runtime().expect("loop running");
    assert_eq!(rt.attachments(), (2, 1));
    // No state ever shows a joint moving faster than its limit: the arm never jumped.
    let mut prev: Option<ArmState> = None;
    let t0 = Instant::now();
    while let Ok(env) = st.next(Duration::from_millis(50)).await {
        let s = env.body;
        if let Some(p) = &prev {
            let dt = (s.stamp_ns - p.stamp_ns) as f64 * 1e-9;
            for (i, vmax) in MAX_JOINT_VELOCITY.iter().enumerate() {
                // The sim's first-order lag may catch up after a late tick: allow 10 mrad.
                let step = (s.joints[i] - p.joints[i]).abs();
                assert!(step <= vmax * dt * 1.1 + 0.01, "joint {i} jumped {step} rad in {dt} s");
            }
        }
        let done = s.motion_id.is_none() && dist(&s.joints, &HOME) < 1e-3;
        prev = Some(s);
        if done || t0.elapsed() > WAIT {
            break;
        }
    }
    let rest = prev.expect("states after the restart");
    assert!(dist(&rest.joints, &HOME) < 1e-3, "the motion completed");
    let next = accepted(&mock, 2, ArmCommand::Home).await;
    assert!(next > id, "motion ids continue across restarts");
    assert_eq!(names(&events_of(&mut ev, next, WAIT).await), ["Started", "Finished"]);
    sup.shutdown().await;
}


/// What the control loop asked of a [`Recording`] backend.
#[derive(Debug, Default)]
struct Log {
    reads: u64,
    commands: u64,
    hand: Vec<bool>,
}

/// A backend that records every call and passes it to the simulated arm: the seam a real WAM
/// driver plugs into (`SharedController::with_backend`).
struct Recording {
    arm: hri_wam::SimArm,
    log: std::sync::Arc<std::sync::Mutex<Log>>,
}

impl hri_wam::Backend for Recording {
    fn read_joints(&mut self) -> Result<hri_wam::kinematics::Joints, hri_wam::BackendError> {
        self.log.lock().expect("log").reads += 1;
        self.arm.read_joints()
    }
    fn command_joints(&mut self, q: &hri_wam::kinematics::Joints, qd: &hri_wam::kinematics::Joints, dt: f64) -> Result<(), hri_wam::BackendError> {
        self.log.lock().expect("log").commands += 1;
        self.arm.command_joints(q, qd, dt)
    }
    fn set_hand(&mut self, closed: bool) -> Result<(), hri_wam::BackendError> {
        self.log.lock().expect("log").hand.push(closed);
        self.arm.set_hand(closed)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_actor_drives_the_backend_it_is_given() {
    let (bus, mock) = sessions("wam-backend").await;
    let r = mock.robot().clone();
    let c = cfg(HOME);
    let log = std::sync::Arc::new(std::sync::Mutex::new(Log::default()));
    let arm = hri_wam::SimArm::new(c.initial(), hri_wam::SimArmConfig { time_constant: 0.005, noise_std: 0.0, seed: 1 });
    let controller = SharedController::with_backend(Box::new(Recording { arm, log: log.clone() }));
    let (actor, _) = Actor::spawn(None, WamController, WamArgs { bus: bus.clone(), cfg: c, controller }).await.expect("spawn wam");
    let mut ev = mock.expect(&keys::arm_event(&r)).await.expect("events");
    let pick = accepted(&mock, 1, ArmCommand::Pick { target: Point3::new(0.5, -0.1, 0.04) }).await;
    assert_eq!(names(&events_of(&mut ev, pick, Duration::from_secs(20)).await), ["Started", "Grasped", "Finished"]);
    let give = accepted(&mock, 2, ArmCommand::HandOver { to: Point3::new(1.3, 0.3, 0.5) }).await;
    assert_eq!(names(&events_of(&mut ev, give, Duration::from_secs(20)).await), ["Started", "Released", "Finished"]);
    let l = log.lock().expect("log");
    // The loop runs at 500 Hz: a pick and a hand-over are thousands of ticks of the given backend.
    assert!(l.reads > 500 && l.commands > 500, "{l:?}");
    assert_eq!(l.hand.first(), Some(&true), "the grasp closed the given backend's hand: {l:?}");
    assert_eq!(l.hand.last(), Some(&false), "the hand-over opened it: {l:?}");
    drop(l);
    actor.stop(None);
}
