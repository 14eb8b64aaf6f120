//! Shared fixtures: an actor-side session and a MockPeer connected to it over loopback, a tiny
//! random checkpoint, the actor spawned on it, and simulator frames as protocol frames.

#![allow(dead_code)]

use std::path::PathBuf;
use std::time::Duration;

use hri_bus::{config, Bus, MockPeer};
use hri_detector::fixtures;
use hri_detector::{DetectorActor, DetectorArgs, DetectorConfig, DetectorMsg, StatsSnapshot};
use hri_protocol::{CameraFrame, CameraId, Intrinsics, RobotId};
use nalgebra::Isometry3;
use ractor::{Actor, ActorRef};

pub const WAIT: Duration = Duration::from_secs(10);

pub async fn actor_side_and_mock(robot: &str) -> (Bus, MockPeer) {
    let robot = RobotId::new(robot).expect("robot id");
    let port = config::free_tcp_port().expect("free port");
    let bus = Bus::open(config::loopback_peer(Some(port), &[]).expect("config"), robot.clone()).await.expect("actor session");
    let mock = MockPeer::connect_loopback(port, robot).await.expect("mock session");
    (bus, mock)
}

/// A tiny random checkpoint (2 classes, fc7 of 32) in a fresh temporary directory.
pub fn tiny_checkpoint() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = fixtures::random_checkpoint(dir.path(), &fixtures::tiny_config(), 2, 3).expect("checkpoint");
    (dir, path)
}

/// The config of the tests: the tiny checkpoint, every proposal reported, one thread.
pub fn test_config(checkpoint: PathBuf) -> DetectorConfig {
    DetectorConfig { checkpoint, use_cuda: false, threads: 1, score_threshold: 0.0, ..DetectorConfig::default() }
}

pub async fn spawn(bus: &Bus, cfg: DetectorConfig) -> ActorRef<DetectorMsg> {
    let (actor, _) = Actor::spawn(None, DetectorActor, DetectorArgs { bus: bus.clone(), cfg }).await.expect("spawn detector");
    actor
}

pub async fn stats(actor: &ActorRef<DetectorMsg>) -> StatsSnapshot {
    ractor::call!(actor, DetectorMsg::Stats).expect("stats")
}

/// Polls the counters until `pred` holds.
pub async fn wait_stats(actor: &ActorRef<DetectorMsg>, pred: impl Fn(&StatsSnapshot) -> bool) -> StatsSnapshot {
    let deadline = tokio::time::Instant::now() + WAIT;
    loop {
        let s = stats(actor).await;
        if pred(&s) {
            return s;
        }
        assert!(tokio::time::Instant::now() < deadline, "counters never got there: {s:?}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// A rendered simulator frame as the camera actor would publish it.
pub fn to_frame(f: &hri_sim::Frame, cam: &hri_sim::Camera, camera: CameraId, frame_id: u64) -> CameraFrame {
    hri_sim::wire::to_camera_frame(camera, frame_id, 1_000 + frame_id, cam, &f.image)
}

/// The fixed Kinect at a reduced resolution (same field of view), so tests render quickly.
pub fn small_kinect(width: u32, height: u32) -> hri_sim::Camera {
    let s = f64::from(width) / 640.0;
    let k = hri_sim::Intrinsics { width, height, fx: 525.0 * s, fy: 525.0 * s, cx: f64::from(width) / 2.0, cy: f64::from(height) / 2.0 };
    hri_sim::Camera::fixed(k)
}

pub fn identity_frame(frame_id: u64) -> CameraFrame {
    let k = Intrinsics { width: 48, height: 36, fx: 40.0, fy: 40.0, cx: 24.0, cy: 18.0 };
    let rgb = (0..48 * 36 * 3).map(|i| (i * 11 % 253) as u8).collect();
    CameraFrame { camera: CameraId::Kinect, frame_id, stamp_ns: frame_id, intrinsics: k, pose: Isometry3::identity(), rgb, depth_mm: Vec::new() }
}

/// A breadboard (the flat novel object, 9 mm thick) at (0.6, 0.15) and a cup at (0.75, -0.2)
/// beside the robot's base; with `intruders`, the arm reaching down over the table and a
/// person's forearm coming in from the image's side (neither is an object on the table).
pub fn flat_object_world(intruders: bool) -> hri_sim::World {
    use hri_sim::catalog::Part;
    use hri_sim::geometry::{Placed, Shape};
    use hri_sim::material::Material;
    use hri_sim::{SceneObject, SceneSpec};
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    let o = |class: &str, x: f64, y: f64, yaw: f64| SceneObject { class: class.into(), name: None, at: Some([x, y]), yaw_deg: Some(yaw) };
    let spec = SceneSpec { seed: 7, robot_base: true, objects: vec![o("breadboard", 0.6, 0.15, 17.0), o("cup", 0.75, -0.2, 0.0)] };
    let mut world = spec.build(None).expect("scene").world;
    if intruders {
        // The forearm: from the shoulder's height down to 6 cm over the table, tilted.
        let (from, to) = (Vector3::new(0.15, 0.35, 0.5), Vector3::new(0.45, 0.4, 0.09));
        let rot = UnitQuaternion::rotation_between(&Vector3::z(), &(to - from)).expect("not opposite");
        let pose = Isometry3::from_parts(Translation3::from((from + to) / 2.0), rot).cast::<f32>();
        let shape = Shape::Capsule { radius: 0.03, half_length: ((to - from).norm() / 2.0) as f32 };
        world.fixtures.push(Part { placed: Placed { shape, pose }, material: Material::plain([0.8, 0.8, 0.82]) });
        // A person's forearm over the table from beyond the image's side, 20 cm up.
        let pose = Isometry3::translation(0.35, -0.75, 0.2).cast::<f32>();
        let shape = Shape::Cuboid { half: [0.035, 0.3, 0.035] };
        world.fixtures.push(Part { placed: Placed { shape, pose }, material: Material::plain([0.85, 0.65, 0.55]) });
    }
    world
}
