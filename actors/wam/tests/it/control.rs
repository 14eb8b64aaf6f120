//! The control loop: the tick logic in simulated time over `SimArm`, and the real thread.

use hri_wam::backend::{Backend, BackendError};
use hri_wam::control::{spawn, ArmEvent, ArmStatus, ControlConfig, ControlCore};
use hri_wam::kinematics::{Joints, WamModel, MAX_JOINT_VELOCITY};
use hri_wam::motion::{HelixSpec, Motion, Plan, Planner};
use hri_wam::{SimArm, SimArmConfig};
use nalgebra::Point3;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

const DT: f64 = 0.002;

fn helix_plan() -> &'static Plan {
    static P: OnceLock<Plan> = OnceLock::new();
    P.get_or_init(|| {
        let spec = HelixSpec::new(Point3::new(0.55, 0.0, 0.05), 0.15, 0.05, 0.75, 8);
        Planner::default()
            .plan(&Motion::CollectHelix(spec), &WamModel::home())
            .expect("helix plan")
    })
}

fn point_plan(from: &Joints) -> Plan {
    let m = Motion::PointAt {
        target: Point3::new(0.6, 0.2, 0.05),
        standoff: 0.25,
    };
    Planner::default().plan(&m, from).expect("point plan")
}

/// Runs `core` for `secs` of simulated time, calling `at` before each tick.
fn run(
    core: &mut ControlCore,
    arm: &mut dyn Backend,
    t0: f64,
    secs: f64,
    events: &mut Vec<(f64, ArmEvent)>,
    mut at: impl FnMut(f64, &mut ControlCore, &mut Vec<(f64, ArmEvent)>),
) -> f64 {
    let n = (secs / DT).round() as usize;
    let mut t = t0;
    for _ in 0..n {
        at(t, core, events);
        let mut sink = |e| events.push((t, e));
        core.tick(t, arm, &mut sink);
        t += DT;
    }
    t
}

#[test]
fn helix_runs_to_completion_with_every_view_in_order() {
    let plan = helix_plan().clone();
    let dur = plan.trajectory.duration();
    let end = plan.trajectory.end();
    let mut arm = SimArm::new(
        WamModel::home(),
        SimArmConfig {
            noise_std: 1e-4,
            ..Default::default()
        },
    );
    let mut core = ControlCore::new(WamModel::wam7(), ControlConfig::default(), WamModel::home());
    let mut ev = Vec::new();
    core.enqueue(1, plan, &mut |e| ev.push((0.0, e)));
    let mut max_speed: f64 = 0.0;
    run(&mut core, &mut arm, 0.0, dur + 0.5, &mut ev, |_, c, _| {
        let s = c.state();
        let ratio = s
            .velocities
            .iter()
            .zip(MAX_JOINT_VELOCITY)
            .map(|(v, m)| v.abs() / m);
        max_speed = ratio.fold(max_speed, f64::max);
    });
    let kinds: Vec<String> = ev
        .iter()
        .map(|(_, e)| match e {
            ArmEvent::MotionStarted { id, .. } => format!("start{id}"),
            ArmEvent::ViewReached { index, .. } => format!("view{index}"),
            ArmEvent::MotionFinished { id } => format!("finish{id}"),
            other => format!("{other:?}"),
        })
        .collect();
    let mut expect = vec!["start1".to_string()];
    expect.extend((0..8).map(|i| format!("view{i}")));
    expect.push("finish1".into());
    assert_eq!(kinds, expect);
    assert_eq!(core.status(), ArmStatus::Idle);
    assert!((arm.joints() - end).amax() < 1e-3);
    assert!(max_speed < 1.1, "measured speed ratio {max_speed}");
    // Views fire within one tick of their planned times.
    let views = &helix_plan().views;
    for (t, e) in &ev {
        if let ArmEvent::ViewReached { index, .. } = e {
            assert!((t - views[*index].t).abs() <= DT + 1e-9);
        }
    }
}

#[test]
fn motions_queue_and_stop_always_wins() {
    let helix = helix_plan().clone();
    let after = point_plan(&helix.trajectory.end());
    let mut arm = SimArm::new(WamModel::home(), SimArmConfig::default());
    let mut core = ControlCore::new(WamModel::wam7(), ControlConfig::default(), WamModel::home());
    let mut ev = Vec::new();
    core.enqueue(1, helix, &mut |e| ev.push((0.0, e)));
    core.enqueue(2, after, &mut |e| ev.push((0.0, e)));
    let t = run(&mut core, &mut arm, 0.0, 1.5, &mut ev, |_, _, _| {});
    assert_eq!(core.status(), ArmStatus::Moving);
    let st = core.state();
    assert_eq!(st.motion_id, Some(1));
    assert_eq!(st.queued, 1);
    core.stop(t, &mut |e| ev.push((t, e)));
    assert_eq!(core.status(), ArmStatus::Stopping);
    let mut peak_after = Vec::new();
    run(&mut core, &mut arm, t, 1.5, &mut ev, |_, c, _| {
        peak_after.push(c.state().commanded)
    });
    assert_eq!(core.status(), ArmStatus::Idle);
    assert!(ev
        .iter()
        .any(|(_, e)| *e == ArmEvent::MotionStopped { id: 1 }));
    assert!(ev.iter().any(
        |(_, e)| matches!(e, ArmEvent::MotionCancelled { id: 2 })
    ));
    assert!(!ev
        .iter()
        .any(|(_, e)| matches!(e, ArmEvent::MotionFinished { .. })));
    // At rest after the ramp: the last commands do not change.
    let n = peak_after.len();
    assert!((peak_after[n - 1] - peak_after[n - 50]).amax() < 1e-12);
}

#[test]
fn a_plan_from_elsewhere_is_refused_and_the_arm_holds() {
    let stale = point_plan(&Joints::from([0.3, 0.5, 0.0, 1.8, 0.0, 0.5, 0.0]));
    let mut arm = SimArm::new(WamModel::home(), SimArmConfig::default());
    let mut core = ControlCore::new(WamModel::wam7(), ControlConfig::default(), WamModel::home());
    let mut ev = Vec::new();
    core.enqueue(9, stale, &mut |e| ev.push((0.0, e)));
    run(&mut core, &mut arm, 0.0, 0.1, &mut ev, |_, _, _| {});
    assert!(
        matches!(&ev[0].1, ArmEvent::MotionFailed { id: 9, reason } if reason.contains("away"))
    );
    assert!((arm.joints() - WamModel::home()).amax() < 1e-12);
}

#[test]
fn a_lagging_arm_trips_the_tracking_check() {
    let plan = point_plan(&WamModel::home());
    let mut arm = SimArm::new(
        WamModel::home(),
        SimArmConfig {
            time_constant: 20.0,
            ..Default::default()
        },
    );
    let mut core = ControlCore::new(WamModel::wam7(), ControlConfig::default(), WamModel::home());
    let mut ev = Vec::new();
    core.enqueue(3, plan, &mut |e| ev.push((0.0, e)));
    run(&mut core, &mut arm, 0.0, 3.0, &mut ev, |_, _, _| {});
    assert!(ev.iter().any(|(_, e)| matches!(e, ArmEvent::MotionFailed { id: 3, reason } if reason.contains("tracking"))));
    assert_eq!(core.status(), ArmStatus::Fault);
}

struct Broken;
impl Backend for Broken {
    fn read_joints(&mut self) -> Result<Joints, BackendError> {
        Err(BackendError::Fault("CAN heartbeat lost".into()))
    }
    fn command_joints(&mut self, _: &Joints, _: &Joints, _: f64) -> Result<(), BackendError> {
        Ok(())
    }
    fn set_hand(&mut self, _: bool) -> Result<(), BackendError> {
        Ok(())
    }
}

#[test]
fn a_backend_fault_fails_the_motion() {
    let mut core = ControlCore::new(WamModel::wam7(), ControlConfig::default(), WamModel::home());
    let mut ev = Vec::new();
    core.enqueue(4, point_plan(&WamModel::home()), &mut |e| ev.push((0.0, e)));
    core.tick(0.0, &mut Broken, &mut |e| ev.push((0.0, e)));
    assert!(ev
        .iter()
        .any(|(_, e)| matches!(e, ArmEvent::MotionFailed { id: 4, .. })));
    assert!(ev
        .iter()
        .any(|(_, e)| matches!(e, ArmEvent::Fault { reason } if reason.contains("heartbeat"))));
}

/// A simulated arm 0.3 rad from home on joint 1, and the plan that takes it home.
fn arm_near_home() -> (SimArm, Plan) {
    let mut near = WamModel::home();
    near[0] = 0.3;
    let plan = Planner::default().plan(&Motion::Home, &near).expect("home plan");
    (SimArm::new(near, SimArmConfig::default()), plan)
}

#[test]
fn the_thread_runs_a_motion_and_publishes_states() {
    let (arm, plan) = arm_near_home();
    let (handle, out) = spawn(arm, WamModel::wam7(), ControlConfig::default()).expect("spawn");
    handle.execute(11, plan).expect("execute");
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut finished = false;
    while Instant::now() < deadline && !finished {
        if let Ok(e) = out.events.recv_timeout(Duration::from_millis(50)) {
            finished = e == ArmEvent::MotionFinished { id: 11 };
            assert!(!matches!(e, ArmEvent::MotionFailed { .. }), "{e:?}");
        }
    }
    assert!(finished);
    let states: Vec<_> = out.states.try_iter().collect();
    assert!(states.len() > 10);
    assert!(states
        .windows(2)
        .all(|w| w[1].seq > w[0].seq && w[1].time > w[0].time));
    assert!(states.iter().any(|s| s.motion_id == Some(11)));
    let idle_by = Instant::now() + Duration::from_secs(2);
    while handle.latest_state().map(|s| s.status) != Some(ArmStatus::Idle)
        && Instant::now() < idle_by
    {
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(
        handle.latest_state().map(|s| s.status),
        Some(ArmStatus::Idle)
    );
    handle.stop();
    let stats = handle.shutdown().expect("shutdown");
    assert!(stats.ticks > 100);
    assert!(stats.period_percentile(0.5) > 1000.0 && stats.period_percentile(0.5) < 3000.0);
}

#[test]
fn a_motion_sent_before_a_stop_never_survives_it() {
    let (arm, plan) = arm_near_home();
    let config = ControlConfig {
        realtime_priority: None,
        ..ControlConfig::default()
    };
    let (handle, out) = spawn(arm, WamModel::wam7(), config).expect("spawn");
    for id in 1..=20u64 {
        handle.execute(id, plan.clone()).expect("execute");
        let n = handle.stop();
        assert_eq!(n, id, "stops are numbered");
        let by = Instant::now() + Duration::from_secs(2);
        while handle.latest_state().is_none_or(|s| s.stops < n || s.settling)
            && Instant::now() < by
        {
            std::thread::sleep(Duration::from_millis(1));
        }
        let s = handle.latest_state().expect("state");
        assert!(s.stops >= n && s.last_command == Some(id));
        assert_eq!((s.motion_id, s.queued), (None, 0), "motion {id} survived its stop");
        // Vary the gap so both sides of a tick are hit.
        std::thread::sleep(Duration::from_micros(137 * id));
    }
    let events: Vec<ArmEvent> = out.events.try_iter().collect();
    for id in 1..=20u64 {
        let fate: Vec<&ArmEvent> = events
            .iter()
            .filter(|e| match e {
                ArmEvent::MotionStarted { id: i, .. }
                | ArmEvent::ViewReached { id: i, .. }
                | ArmEvent::MotionFinished { id: i }
                | ArmEvent::MotionStopped { id: i }
                | ArmEvent::MotionCancelled { id: i }
                | ArmEvent::HandClosed { id: i }
                | ArmEvent::HandOpened { id: i }
                | ArmEvent::MotionFailed { id: i, .. } => *i == id,
                ArmEvent::Fault { .. } => false,
            })
            .collect();
        assert!(
            fate.iter().all(|e| !matches!(e, ArmEvent::MotionFinished { .. })),
            "motion {id} survived its stop: {fate:?}"
        );
        assert!(
            fate.iter().any(|e| matches!(
                e,
                ArmEvent::MotionStopped { .. } | ArmEvent::MotionCancelled { .. }
            )),
            "motion {id}: {fate:?}"
        );
    }
    drop(handle);
}
