//! Kinect frames in, `Detections` out, over real Zenoh: the plumbing with a tiny random model,
//! centroids of ground-truth boxes against the simulator, and the shipped model on a scene.

use crate::common;

use std::path::PathBuf;

use common::*;
use hri_detector::engine::{describe, View};
use hri_detector::{DetectorConfig, Engine};
use hri_models::checkpoint::ClassEntry;
use hri_protocol::{keys, CameraId};
use hri_sim::{Renderer, World, WorldConfig};
use hri_vision::CentroidConfig;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_kinect_frame_gives_detections_with_the_centroids_of_their_boxes() {
    let (_dir, ckpt) = tiny_checkpoint();
    let (bus, mock) = actor_side_and_mock("det-plumbing").await;
    let actor = spawn(&bus, test_config(ckpt)).await;
    let r = bus.robot().clone();

    let world = World::random(5, &WorldConfig { min_objects: 4, max_objects: 6, ..Default::default() }).expect("world");
    let cam = small_kinect(160, 120);
    let frame = to_frame(&Renderer::default().render(&world, &cam), &cam, CameraId::Kinect, 42);
    let mut out = mock.expect(&keys::detections(&r)).await.expect("expect");
    mock.publish(&keys::camera_frame(&r, CameraId::Kinect), &frame).await.expect("publish");
    let got = out.next(WAIT).await.expect("detections").body;

    assert_eq!((got.camera, got.frame_id, got.stamp_ns, got.model_version), (CameraId::Kinect, 42, frame.stamp_ns, 0));
    assert!(!got.detections.is_empty(), "threshold 0 reports every surviving proposal");
    let cfg = CentroidConfig::default();
    for d in &got.detections {
        let b = d.bbox;
        assert!(b.x1 >= 0.0 && b.y1 >= 0.0 && b.x2 <= 160.0 + 1e-3 && b.y2 <= 120.0 + 1e-3, "{b:?}");
        assert!(["cup", "cell phone"].contains(&d.label.as_str()) && (d.label_id == 1 || d.label_id == 2));
        let direct = hri_vision::centroid(&frame, &b, &cfg).ok().map(|c| c.world);
        assert_eq!(d.centroid, direct, "centroid of {b:?}");
    }
    assert!(got.detections.iter().any(|d| d.centroid.is_some()), "some box covers valid depth");

    // A frame with an inconsistent buffer never reaches the model.
    let mut bad = frame.clone();
    bad.rgb.truncate(10);
    let bytes = hri_protocol::codec::encode(&hri_protocol::Envelope::new("mock-peer", 9, 0, bad)).expect("encode");
    mock.publish_raw(keys::camera_frame(&r, CameraId::Kinect).key(), bytes).await.expect("raw");
    out.none_within(std::time::Duration::from_millis(300)).await.expect("no detections from a bad frame");
    let s = stats(&actor).await;
    assert_eq!((s.frames_received, s.frames_processed, s.frame_errors), (1, 1, 0));
    actor.stop(None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn while_the_hand_holds_an_object_boxes_at_the_grasp_centre_are_not_reported() {
    let (_dir, ckpt) = tiny_checkpoint();
    let (bus, mock) = actor_side_and_mock("det-held").await;
    let actor = spawn(&bus, test_config(ckpt)).await;
    let r = bus.robot().clone();
    let world = World::random(5, &WorldConfig { min_objects: 4, max_objects: 6, ..Default::default() }).expect("world");
    let cam = small_kinect(160, 120);
    let frame = to_frame(&Renderer::default().render(&world, &cam), &cam, CameraId::Kinect, 1);
    let mut out = mock.expect(&keys::detections(&r)).await.expect("expect");
    let send = |id: u64| {
        let f = hri_protocol::CameraFrame { frame_id: id, stamp_ns: hri_protocol::envelope::now_ns(), ..frame.clone() };
        let (mock, r) = (&mock, &r);
        async move { mock.publish(&keys::camera_frame(r, CameraId::Kinect), &f).await.expect("publish") }
    };
    send(1).await;
    let open = out.next(WAIT).await.expect("detections").body.detections;
    let at = open.iter().find_map(|d| d.centroid).expect("a box with a centroid");
    let near = |ds: &[hri_protocol::Detection]| ds.iter().filter(|d| d.centroid.is_some_and(|c| (c - at).norm() <= 0.15)).count();
    assert!(near(&open) > 0);

    // The arm at rest with its hand closed, the grasp centre 0.15 m below the tool, at `at`.
    let down = nalgebra::UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let state = |status| hri_protocol::ArmState {
        stamp_ns: hri_protocol::envelope::now_ns(),
        joints: [0.0; 7],
        velocities: [0.0; 7],
        tool_pose: nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(at.x, at.y, at.z + 0.15), down),
        camera_pose: nalgebra::Isometry3::identity(),
        motion_id: None,
        status,
        overruns: 0,
    };
    mock.publish(&keys::arm_state(&r), &state(hri_protocol::ArmStatus::Holding)).await.expect("state");
    tokio::time::sleep(std::time::Duration::from_millis(300)).await;
    send(2).await;
    let holding = out.next(WAIT).await.expect("detections").body;
    assert_eq!(holding.frame_id, 2);
    assert_eq!(near(&holding.detections), 0, "nothing reported at the grasp centre: {:?}", holding.detections);
    assert_eq!(holding.detections.len(), open.len() - near(&open), "the rest is reported as before");
    assert_eq!(stats(&actor).await.held_dropped, near(&open) as u64);

    // The person took it: the hand is open again and the same place is reported.
    mock.publish(&keys::arm_event(&r), &hri_protocol::ArmEvent { request_id: 3, motion_id: 3, kind: hri_protocol::ArmEventKind::Released }).await.expect("event");
    tokio::time::sleep(std::time::Duration::from_millis(300)).await;
    send(3).await;
    assert_eq!(out.next(WAIT).await.expect("detections").body.detections, open);
    actor.stop(None);
}

#[test]
fn centroids_of_ground_truth_boxes_lie_near_the_object_centres() {
    let (_dir, ckpt) = tiny_checkpoint();
    let engine = Engine::load(&test_config(ckpt)).expect("engine");
    let world = World::random(11, &WorldConfig { min_objects: 5, max_objects: 8, ..Default::default() }).expect("world");
    let cam = small_kinect(320, 240);
    let f = Renderer::default().render(&world, &cam);
    let frame = to_frame(&f, &cam, CameraId::Kinect, 1);
    let unoccluded: Vec<_> = f.objects.iter().filter(|o| o.visible_fraction > 0.9 && o.visible_pixels > 150).collect();
    assert!(unoccluded.len() >= 2, "scene has {} clear objects", unoccluded.len());
    let found: Vec<hri_models::Detection> = unoccluded
        .iter()
        .map(|o| hri_models::Detection {
            bbox: o.bbox.to_f32(),
            class: 0,
            score: 0.9,
            objectness: 0.95,
        })
        .collect();
    let classes = engine.detector().classes().to_vec();
    let view = View { intrinsics: &frame.intrinsics, pose: &frame.pose, depth_mm: &frame.depth_mm };
    let dets = describe(&found, &classes, &view, &CentroidConfig::default());
    assert_eq!(dets.len(), unoccluded.len());
    for (d, o) in dets.iter().zip(&unoccluded) {
        let c = d.centroid.expect("valid depth in a clear object's box");
        let err = (c - nalgebra::Point3::from(o.pose.translation.vector)).norm();
        assert!(err < 0.03, "{}: centroid {c} is {err:.3} m from the centre", o.class_name);
        assert_eq!((d.label_id, d.label.as_str()), (1, classes[0].name.as_str()));
    }
}

#[test]
fn bad_class_names_and_missing_checkpoints_are_clear_errors() {
    let missing = DetectorConfig { checkpoint: PathBuf::from("/nonexistent/model.safetensors"), ..DetectorConfig::default() };
    let e = Engine::load(&missing).expect_err("missing file");
    assert!(e.to_string().contains("/nonexistent/model.safetensors"), "{e}");
    tch::manual_seed(0);
    let net = hri_models::DetectorNet::new(&hri_detector::fixtures::tiny_config(), 1, tch::Device::Cpu).expect("net");
    let e = Engine::from_net(net, vec![ClassEntry { id: 1, name: "Bad/Name".into() }], &DetectorConfig::default()).expect_err("bad name");
    assert!(e.to_string().contains("Bad/Name"), "{e}");
}

/// The shipped checkpoint on a rendered base-class scene: most clear objects are found with
/// the right label and a centroid near their centre. Runs only once the checkpoint exists.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_shipped_model_finds_the_objects_of_a_rendered_scene() {
    let ckpt = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..").join(hri_detector::DEFAULT_CHECKPOINT);
    if !ckpt.is_file() {
        eprintln!("skipped: {} not shipped yet", ckpt.display());
        return;
    }
    let (bus, mock) = actor_side_and_mock("det-shipped").await;
    let cfg = DetectorConfig { checkpoint: ckpt, use_cuda: false, ..DetectorConfig::default() };
    let actor = spawn(&bus, cfg).await;
    let r = bus.robot().clone();
    let mut found = 0;
    let mut total = 0;
    for seed in [21u64, 22, 23] {
        let world = World::random(seed, &WorldConfig { min_objects: 3, max_objects: 6, ..Default::default() }).expect("world");
        let cam = hri_sim::Camera::kinect();
        let f = Renderer::default().render(&world, &cam);
        let frame = to_frame(&f, &cam, CameraId::Kinect, seed);
        let mut out = mock.expect(&keys::detections(&r)).await.expect("expect");
        mock.publish(&keys::camera_frame(&r, CameraId::Kinect), &frame).await.expect("publish");
        let got = out.next_matching(WAIT, |d| d.frame_id == seed).await.expect("detections").body;
        for o in f.objects.iter().filter(|o| o.visible_fraction > 0.9 && o.visible_pixels > 400) {
            total += 1;
            let gt = o.bbox;
            let hit = got.detections.iter().any(|d| {
                let c_ok = d.centroid.is_some_and(|c| (c - nalgebra::Point3::from(o.pose.translation.vector)).norm() < 0.05);
                d.label == o.class_name && d.bbox.to_f64().iou(&gt) > 0.5 && c_ok
            });
            found += usize::from(hit);
        }
    }
    eprintln!("shipped model: {found} of {total} clear objects found with the right label, IoU > 0.5 and centroid within 5 cm");
    assert!(total >= 5, "{total} clear objects");
    assert!(found as f64 >= 0.6 * total as f64, "found {found} of {total} clear objects with the right label and centroid");
    actor.stop(None);
}
