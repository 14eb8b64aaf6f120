//! The world and person actors alone against MockPeers over a real Zenoh loopback link.

use std::time::Duration;

use hri_bus::supervisor::{RestartPolicy, SupervisorHandle};
use hri_bus::{config, Bus, MockPeer};
use hri_protocol::{keys, ArmEvent, ArmEventKind, ArmState, ArmStatus, CameraId, RobotId, Say, Spoken, SpokenOutcome, UtteranceSource};
use hri_sim::{helix_views, Camera, Outcome, Scenario, SceneSpec, SimWorld, Who};
use hri_sim_actors::person::ray_angle_deg;
use hri_sim_actors::{person_child_spec, wait_handed_over, world_child_spec, CameraStream, PersonConfig, WorldActorConfig};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

const WAIT: Duration = Duration::from_secs(10);

async fn actor_side_and_mock(robot: &str) -> (Bus, MockPeer) {
    let robot = RobotId::new(robot).expect("robot id");
    let port = config::free_tcp_port().expect("free port");
    let bus = Bus::open(config::loopback_peer(Some(port), &[]).expect("config"), robot.clone()).await.expect("actor session");
    let mock = MockPeer::connect_loopback(port, robot).await.expect("mock session");
    (bus, mock)
}

fn small_world_cfg(kinect_hz: f64) -> WorldActorConfig {
    WorldActorConfig {
        kinect: CameraStream { width: 96, height: 96, rate_hz: kinect_hz },
        eye_in_hand: CameraStream { width: 96, height: 96, rate_hz: 0.0 },
        ..WorldActorConfig::default()
    }
}

fn arm_state(tool: Isometry3<f64>) -> ArmState {
    ArmState {
        stamp_ns: 1,
        joints: [0.0; 7],
        velocities: [0.0; 7],
        tool_pose: tool,
        camera_pose: tool,
        motion_id: Some(5),
        status: ArmStatus::Moving,
        overruns: 0,
    }
}

/// Tool (flange) pose pointing down whose grasp centre (0.15 m along its z) is at `p`.
fn tool_over(p: Point3<f64>) -> Isometry3<f64> {
    let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    Isometry3::from_parts(Translation3::new(p.x, p.y, p.z + 0.15), down)
}

async fn poll(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let deadline = tokio::time::Instant::now() + timeout;
    while tokio::time::Instant::now() < deadline {
        if f() {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    f()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn world_publishes_kinect_frames_and_a_view_frame_at_the_events_pose() {
    let (bus, mock) = actor_side_and_mock("sim-frames").await;
    let r = bus.robot().clone();
    let world = SimWorld::from_scene(&SceneSpec::default(), None).expect("scene");
    let mut kinect = mock.expect(&keys::camera_frame(&r, CameraId::Kinect)).await.expect("expect kinect");
    let mut eye = mock.expect(&keys::camera_frame(&r, CameraId::EyeInHand)).await.expect("expect eye");
    let spec = world_child_spec(bus.clone(), small_world_cfg(5.0), world.clone()).expect("config");
    let sup = SupervisorHandle::start(vec![spec], RestartPolicy::default(), Some(bus.clone())).await.expect("start");

    let first = kinect.next(WAIT).await.expect("a kinect frame").body;
    assert_eq!(first.camera, CameraId::Kinect);
    assert_eq!((first.intrinsics.width, first.intrinsics.height), (96, 96));
    assert_eq!(first.rgb.len(), 96 * 96 * 3);
    assert_eq!(first.depth_mm.len(), 96 * 96);
    assert_eq!(first.pose, Camera::fixed(small_world_cfg(5.0).kinect.intrinsics()).pose);
    let valid = first.depth_mm.iter().filter(|d| **d > 0).count();
    assert!(valid > 96 * 90, "depth almost everywhere (the room closes the scene), got {valid}");
    let second = kinect.next(WAIT).await.expect("another kinect frame").body;
    assert!(second.frame_id > first.frame_id && second.stamp_ns > first.stamp_ns);
    eye.none_within(Duration::from_millis(300)).await.expect("no periodic eye-in-hand frames when its rate is 0");

    // The arm reaches helix view 1 of 3 around the multimeter: exactly that pose is rendered.
    let c = world.center_of("multimeter").expect("multimeter");
    let pose = helix_views(&c, 0.25, 0.05, 1.0, 3)[1];
    let ev = ArmEvent { request_id: 8, motion_id: 8, kind: ArmEventKind::ViewReached { index: 1, of: 3, camera_pose: pose } };
    mock.publish(&keys::arm_event(&r), &ev).await.expect("publish view");
    let f = eye.next(WAIT).await.expect("a view frame").body;
    assert_eq!(f.camera, CameraId::EyeInHand);
    assert_eq!(f.pose, pose);
    // The optical axis goes through the multimeter's centre: the centre pixel sees the
    // multimeter's surface, nearer than its centre and not much nearer.
    let centre_mm = f.depth_mm[48 * 96 + 48] as f64;
    let to_centre_mm = (pose.translation.vector - c.coords).norm() * 1000.0;
    assert!(centre_mm < to_centre_mm && centre_mm > to_centre_mm - 80.0, "depth {centre_mm} mm, centre at {to_centre_mm} mm");
    assert!(poll(WAIT, || world.truth().frames.view_frames == 1).await);
    sup.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn grasp_attaches_the_nearest_object_and_the_release_hands_it_over() {
    let (bus, mock) = actor_side_and_mock("sim-grasp").await;
    let r = bus.robot().clone();
    let world = SimWorld::from_scene(&SceneSpec::default(), None).expect("scene");
    let spec = world_child_spec(bus.clone(), small_world_cfg(2.0), world.clone()).expect("config");
    let sup = SupervisorHandle::start(vec![spec], RestartPolicy::default(), Some(bus.clone())).await.expect("start");

    // Grasp centre 1 cm beside the cup's centre: the cup, not its neighbours, is picked.
    let cup = world.center_of("cup").expect("cup");
    let tool = tool_over(cup + Vector3::new(0.0, 0.01, 0.0));
    mock.publish(&keys::arm_state(&r), &arm_state(tool)).await.expect("state");
    assert!(poll(WAIT, || world.camera_pose().is_some()).await, "arm state reached the world");
    mock.publish(&keys::arm_event(&r), &ArmEvent { request_id: 5, motion_id: 5, kind: ArmEventKind::Grasped }).await.expect("grasped");
    let cup_id = world.truth().find("cup").expect("cup").instance_id;
    assert!(poll(WAIT, || world.truth().held == Some(cup_id)).await, "cup attached: {:?}", world.truth().held);

    // The cup follows the tool up 20 cm.
    let lifted = Isometry3::translation(0.0, 0.0, 0.2) * tool;
    mock.publish(&keys::arm_state(&r), &arm_state(lifted)).await.expect("state");
    let want = cup + Vector3::new(0.0, 0.0, 0.2);
    assert!(poll(WAIT, || (world.center_of("cup").expect("cup") - want).norm() < 1e-6).await);

    mock.publish(&keys::arm_event(&r), &ArmEvent { request_id: 6, motion_id: 6, kind: ArmEventKind::Released }).await.expect("released");
    let h = wait_handed_over(&world, 0, WAIT).await.expect("handed over");
    assert_eq!((h.name.as_str(), h.class_name.as_str(), h.motion_id), ("cup", "cup", 6));
    let t = world.truth();
    assert_eq!(t.held, None);
    assert_eq!(t.handed_over.len(), 1);
    assert_eq!(world.render_world().objects.len(), 3, "the person has the cup: it is no longer on camera");
    sup.shutdown().await;
}

const SCRIPT: &str = r#"
name = "small"
description = "answer, point, teach, receive"
[person]
noise_deg = 2.0
rate_hz = 20.0
[defaults]
quiet_s = 0.2
[[step]]
say = "what do you see"
[[step]]
expect = "cup"
timeout_s = 5
[[step]]
point = "multimeter"
[[step]]
wait_s = 0.5
[[step]]
say = "this is a multimeter"
[[step]]
receive = "multimeter"
timeout_s = 10
"#;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn person_speaks_waits_for_the_robot_points_and_receives() {
    let (bus, mock) = actor_side_and_mock("sim-person").await;
    let r = bus.robot().clone();
    let world = SimWorld::from_scene(&SceneSpec::default(), None).expect("scene");
    let scenario = Scenario::parse(SCRIPT, "small.toml").expect("script");
    let mut utter = mock.expect(&keys::utterance_inject(&r)).await.expect("expect utterances");
    let mut skel = mock.expect(&keys::skeleton(&r)).await.expect("expect skeletons");
    let cfg = PersonConfig { start_delay_s: 0.2, ..PersonConfig::default() };
    let (spec, person) = person_child_spec(bus.clone(), cfg, scenario, world.clone());
    let sup = SupervisorHandle::start(vec![spec], RestartPolicy::default(), Some(bus.clone())).await.expect("start");

    let u = utter.next(WAIT).await.expect("first line").body;
    assert_eq!(u.text, "what do you see");
    assert_eq!(u.source, UtteranceSource::Simulated);
    let target = world.center_of("multimeter").expect("multimeter");
    let resting = skel.next(WAIT).await.expect("a skeleton").body;
    assert!(ray_angle_deg(&resting.head, &resting.hand, &target) > 20.0, "not pointing yet");

    // The robot answers; the person hears it when it is spoken and goes on to point.
    mock.publish(&keys::say(&r), &Say { id: 1, text: "I see a cup and a cell phone".into(), interrupt: false }).await.expect("say");
    let spoken = Spoken { id: 1, text: "I see a cup and a cell phone".into(), outcome: SpokenOutcome::Done, duration_s: 1.2 };
    mock.publish(&keys::spoken(&r), &spoken).await.expect("spoken");
    let pointing = skel
        .next_matching(WAIT, |s| ray_angle_deg(&s.head, &s.hand, &target) < 6.0)
        .await
        .expect("a skeleton pointing at the multimeter")
        .body;
    assert!(pointing.validate_ok(), "valid skeleton");
    for other in ["cup", "book", "cell phone"] {
        let c = world.center_of(other).expect("object");
        assert!(ray_angle_deg(&pointing.head, &pointing.hand, &c) > ray_angle_deg(&pointing.head, &pointing.hand, &target));
    }
    let u = utter.next(WAIT).await.expect("second line").body;
    assert_eq!(u.text, "this is a multimeter");

    // The robot fetches the multimeter (the arm's events, played on the world directly).
    let tool = tool_over(target);
    world.on_arm_state(tool, tool);
    assert!(matches!(world.on_grasped(0.15, 0.05), hri_sim::sim_world::GraspOutcome::Attached { .. }));
    world.on_released(3, 1);
    let outcome = person.wait_done(WAIT).await;
    assert!(matches!(outcome, Outcome::Passed { .. }), "{outcome:?}");
    let t = person.transcript();
    let has = |who: Who, s: &str| t.iter().any(|e| e.who == who && e.text.contains(s));
    assert!(has(Who::Person, "what do you see") && has(Who::Robot, "I see a cup") && has(Who::Gesture, "points at the multimeter"), "{t:#?}");
    assert!(has(Who::Gesture, "receives the multimeter"), "{t:#?}");
    assert!(t.windows(2).all(|w| w[0].t_s <= w[1].t_s));
    sup.shutdown().await;
}

trait ValidateOk {
    fn validate_ok(&self) -> bool;
}

impl<T: hri_protocol::Validate> ValidateOk for T {
    fn validate_ok(&self) -> bool {
        self.validate().is_ok()
    }
}

const RULES: &str = r#"
name = "rules"
[defaults]
quiet_s = 0.5
[[rule]]
when = ["mean", "cup"]
say = "no"
max = 1
[[step]]
say = "this is a multimeter"
[[step]]
expect = "learned"
timeout_s = 4
"#;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn person_answers_rules_after_the_robot_finishes_and_fails_a_missed_expect() {
    let (bus, mock) = actor_side_and_mock("sim-rules").await;
    let r = bus.robot().clone();
    let world = SimWorld::from_scene(&SceneSpec::default(), None).expect("scene");
    let scenario = Scenario::parse(RULES, "rules.toml").expect("script");
    let mut utter = mock.expect(&keys::utterance_inject(&r)).await.expect("expect utterances");
    let cfg = PersonConfig { start_delay_s: 0.1, ..PersonConfig::default() };
    let (spec, person) = person_child_spec(bus.clone(), cfg, scenario, world);
    let sup = SupervisorHandle::start(vec![spec], RestartPolicy::default(), Some(bus.clone())).await.expect("start");

    assert_eq!(utter.next(WAIT).await.expect("first line").body.text, "this is a multimeter");
    // The robot asks and, without a pause, goes on talking: the person answers only once
    // the robot has finished (and been quiet for `quiet_s`).
    let q = "Did you mean the cup?";
    mock.publish(&keys::say(&r), &Say { id: 7, text: q.into(), interrupt: false }).await.expect("say");
    mock.publish(&keys::spoken(&r), &Spoken { id: 7, text: q.into(), outcome: SpokenOutcome::Done, duration_s: 1.0 }).await.expect("spoken");
    let more = "It is the one on the right";
    mock.publish(&keys::say(&r), &Say { id: 9, text: more.into(), interrupt: false }).await.expect("say");
    utter.none_within(Duration::from_millis(900)).await.expect("no answer while the robot is still speaking");
    mock.publish(&keys::spoken(&r), &Spoken { id: 9, text: more.into(), outcome: SpokenOutcome::Done, duration_s: 1.0 }).await.expect("spoken");
    assert_eq!(utter.next(WAIT).await.expect("the reply").body.text, "no");
    // Asked again: the rule fires at most once.
    mock.publish(&keys::spoken(&r), &Spoken { id: 8, text: q.into(), outcome: SpokenOutcome::Done, duration_s: 1.0 }).await.expect("spoken");
    utter.none_within(Duration::from_millis(500)).await.expect("rule exhausted");

    match person.wait_done(WAIT).await {
        Outcome::Failed { step, reason, .. } => {
            assert_eq!(step, 1);
            assert!(reason.contains("no robot line matched"), "{reason}");
        }
        o => panic!("expected a failure, got {o:?}"),
    }
    sup.shutdown().await;
}
