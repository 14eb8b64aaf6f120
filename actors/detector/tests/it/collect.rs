//! A helix collection over real Zenoh: the MockPeer plays the arm (ArmEvents), the eye-in-hand
//! camera (frames rendered by hri-sim along `helix_views` at each view) and the learner
//! (serves the teach key); the detector tracks the object and sends its crops.

use crate::common;

use std::collections::HashMap;

use common::*;
use hri_protocol::{
    keys, ArmEvent, ArmEventKind, BBox, CameraFrame, CameraId, CollectPhase, CollectRequest, CollectionStatus, TeachReply, TeachRequest,
};
use hri_sim::dataset::{helix_world, HELIX};
use hri_sim::{helix_views, Camera, ClassSet, Renderer};
use nalgebra::Point3;
use tokio::sync::mpsc;

const VIEWS: usize = 10;

/// The views of a helix around a novel-class object: frames and the object's true boxes.
fn helix(seed: u64) -> (Point3<f64>, Vec<CameraFrame>, HashMap<u64, BBox<f64>>) {
    let world = helix_world(seed, ClassSet::Novel).expect("world");
    let center = world.objects[0].center();
    let k = hri_sim::Intrinsics::square(128);
    let renderer = Renderer::default();
    let mut frames = Vec::new();
    let mut gt = HashMap::new();
    for (i, pose) in helix_views(&center, HELIX.0, HELIX.1, HELIX.2, VIEWS).into_iter().enumerate() {
        let cam = Camera { intrinsics: k, pose };
        let f = renderer.render(&world, &cam);
        let id = 100 + i as u64;
        if let Some(o) = f.all_visible.iter().find(|o| o.instance_id == 1) {
            gt.insert(id, o.bbox);
        }
        frames.push(to_frame(&f, &cam, CameraId::EyeInHand, id));
    }
    (center, frames, gt)
}

fn contains(r: &BBox<f64>, (x, y): (f64, f64)) -> bool {
    x >= r.x1 && x <= r.x2 && y >= r.y1 && y <= r.y2
}

async fn play_helix(mock: &hri_bus::MockPeer, r: &hri_protocol::RobotId, motion: u64, frames: &[CameraFrame], status: &mut hri_bus::mock::Expect<CollectionStatus>, id: u64) {
    let of = frames.len() as u32;
    mock.publish(&keys::arm_event(r), &ArmEvent { request_id: motion, motion_id: motion, kind: ArmEventKind::Started }).await.expect("started");
    for (i, f) in frames.iter().enumerate() {
        let kind = ArmEventKind::ViewReached { index: i as u32, of, camera_pose: f.pose };
        mock.publish(&keys::arm_event(r), &ArmEvent { request_id: motion, motion_id: motion, kind }).await.expect("view");
        mock.publish(&keys::camera_frame(r, CameraId::EyeInHand), f).await.expect("frame");
        let s = status.next_matching(WAIT, |s| s.collection_id == id && s.views == i as u32 + 1).await.expect("view status").body;
        assert_eq!((s.of, s.phase), (of, CollectPhase::Collecting));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_helix_collection_sends_crops_of_the_object_to_the_learner() {
    let (_dir, ckpt) = tiny_checkpoint();
    let (bus, mock) = actor_side_and_mock("det-collect").await;
    let cfg = hri_detector::DetectorConfig { min_crops: 3, crop_size: 96, ..test_config(ckpt) };
    let actor = spawn(&bus, cfg).await;
    let r = bus.robot().clone();
    let (tx, mut teach) = mpsc::unbounded_channel::<TeachRequest>();
    let _learner = mock
        .serve(&keys::teach(&r), move |req: TeachRequest| {
            let reply = if req.label == "glue gun" {
                TeachReply::Rejected { request_id: req.request_id, reason: "busy with another request".into() }
            } else {
                TeachReply::Accepted { request_id: req.request_id, position: 0 }
            };
            let _ = tx.send(req);
            Ok(reply)
        })
        .await
        .expect("serve teach");
    let mut status = mock.expect(&keys::collection_status(&r)).await.expect("expect");
    let (center, frames, gt) = helix(3);

    let req = CollectRequest { collection_id: 5, arm_request_id: 77, label: "multimeter".into(), correction_of: Some("cell phone".into()), target: center, words: String::new() };
    mock.publish(&keys::collect(&r), &req).await.expect("collect");
    let s = status.next(WAIT).await.expect("started").body;
    assert_eq!((s.collection_id, s.views, s.crops, s.phase), (5, 0, 0, CollectPhase::Collecting));
    play_helix(&mock, &r, 77, &frames, &mut status, 5).await;
    mock.publish(&keys::arm_event(&r), &ArmEvent { request_id: 77, motion_id: 77, kind: ArmEventKind::Finished }).await.expect("finished");

    let sent = tokio::time::timeout(WAIT, teach.recv()).await.expect("teach request in time").expect("open");
    assert_eq!((sent.request_id, sent.label.as_str(), sent.correction_of.as_deref()), (5, "multimeter", Some("cell phone")));
    assert!(sent.crops.len() >= 8, "{} crops of {VIEWS} views", sent.crops.len());
    let mut on_object = 0;
    for c in &sent.crops {
        // The longer side is the crop size; a crop clipped by the frame keeps its aspect.
        assert_eq!((c.width.max(c.height), c.rgb.len()), (96, (c.width * c.height * 3) as usize));
        let cb = c.bbox.to_f64();
        let g = gt.get(&c.frame_id).expect("crop from a view frame");
        on_object += usize::from(contains(&cb, g.center()) && contains(g, cb.center()));
    }
    assert!(on_object * 10 >= sent.crops.len() * 9, "{on_object} of {} crops centred on the object", sent.crops.len());
    let done = status.next_matching(WAIT, |s| s.collection_id == 5 && s.phase != CollectPhase::Collecting).await.expect("final").body;
    assert_eq!(done.phase, CollectPhase::Sent { request_id: 5 });
    assert_eq!((done.views, done.of, done.crops as usize), (VIEWS as u32, VIEWS as u32, sent.crops.len()));

    // The arm fails half way: the collection fails and nothing is sent.
    let req = CollectRequest { collection_id: 6, arm_request_id: 78, label: "pliers".into(), correction_of: None, target: center, words: String::new() };
    mock.publish(&keys::collect(&r), &req).await.expect("collect");
    status.next_matching(WAIT, |s| s.collection_id == 6 && s.views == 0).await.expect("started");
    play_helix(&mock, &r, 78, &frames[..2], &mut status, 6).await;
    let failed = ArmEvent { request_id: 78, motion_id: 78, kind: ArmEventKind::Failed { reason: "joint 4 limit".into() } };
    mock.publish(&keys::arm_event(&r), &failed).await.expect("failed");
    let s = status.next_matching(WAIT, |s| s.collection_id == 6 && s.phase != CollectPhase::Collecting).await.expect("final").body;
    assert!(matches!(&s.phase, CollectPhase::Failed { reason } if reason.contains("joint 4 limit")), "{s:?}");

    // The learner says no: the collection fails with its reason.
    let req = CollectRequest { collection_id: 7, arm_request_id: 79, label: "glue gun".into(), correction_of: None, target: center, words: String::new() };
    mock.publish(&keys::collect(&r), &req).await.expect("collect");
    status.next_matching(WAIT, |s| s.collection_id == 7 && s.views == 0).await.expect("started");
    play_helix(&mock, &r, 79, &frames[..4], &mut status, 7).await;
    mock.publish(&keys::arm_event(&r), &ArmEvent { request_id: 79, motion_id: 79, kind: ArmEventKind::Finished }).await.expect("finished");
    let s = status.next_matching(WAIT, |s| s.collection_id == 7 && s.phase != CollectPhase::Collecting).await.expect("final").body;
    assert!(matches!(&s.phase, CollectPhase::Failed { reason } if reason.contains("busy with another request")), "{s:?}");
    assert!(teach.try_recv().is_ok_and(|t| t.label == "glue gun"));
    assert!(teach.try_recv().is_err(), "the failed arm motion sent nothing");

    let st = stats(&actor).await;
    assert_eq!((st.collections_sent, st.collections_failed), (1, 2));
    actor.stop(None);
}

/// Issue: the collection's crops must be of the pointed object. A helix around one object with
/// the request's target 15 cm away from it: every box the tracker holds has its 3D centroid far
/// from the target, so no crop is kept and the rejections are counted; with the right target
/// none is.
#[test]
fn crops_whose_3d_centroid_is_far_from_the_target_are_rejected() {
    use hri_detector::collect::{CollectParams, Collection, Output};
    let (center, frames, _) = helix(3);
    let run = |target: Point3<f64>| {
        let params = CollectParams::from(&hri_detector::DetectorConfig { min_crops: 3, crop_size: 32, ..Default::default() });
        let req = CollectRequest { collection_id: 1, arm_request_id: 2, label: "multimeter".into(), correction_of: None, target, words: String::new() };
        let mut c = Collection::new(req, params);
        let of = frames.len() as u32;
        for (i, f) in frames.iter().enumerate() {
            c.on_arm_event(&ArmEventKind::ViewReached { index: i as u32, of, camera_pose: f.pose });
            c.on_frame(f.clone());
        }
        let kept = c.crops().len();
        let out = c.on_arm_event(&ArmEventKind::Finished);
        (kept, c.tally(), out)
    };
    let (kept, tally, out) = run(center);
    eprintln!("right target: {kept} crops, {tally:?}");
    assert!(kept >= 8 && tally.rejected == 0, "{kept} crops, {tally:?}");
    assert!(matches!(out[..], [Output::Teach(_)]));
    let (kept, tally, out) = run(center + nalgebra::Vector3::new(0.0, 0.15, 0.0));
    eprintln!("target 15 cm off: {kept} crops, {tally:?}");
    // The first view's box is rejected; the tracker, sent back to the target, finds nothing
    // there to re-acquire and keeps no crop.
    assert_eq!(kept, 0, "{tally:?}");
    assert!(tally.rejected >= 1 && tally.rejected == tally.tracked + tally.reacquired, "{tally:?}");
    assert!(matches!(&out[..], [Output::Failed(r)] if r.contains("something other than the object")), "{out:?}");
}
