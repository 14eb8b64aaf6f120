//! Hot swap of the classification head over real Zenoh: a newer `ModelUpdate` changes the
//! labels and the version detections carry; a misshapen one is rejected and counted; an older
//! or equal one is ignored and counted; so is a head for another trunk fingerprint.

use crate::common;

use common::*;
use hri_protocol::{keys, CameraId, ClassInfo, Detections, HeadWeights, ModelUpdate};

/// A head over the tiny model's 32 fc7 features whose bias makes class row `winner` win.
fn update(version: u64, names: &[&str], winner: usize, cols: u32, trunk: &str) -> ModelUpdate {
    let rows = names.len() + 1;
    let mut bias = vec![0.0; rows];
    bias[winner] = 12.0;
    ModelUpdate {
        version,
        classes: std::iter::once("background")
            .chain(names.iter().copied())
            .enumerate()
            .map(|(i, n)| ClassInfo { id: i as u32, name: n.into() })
            .collect(),
        head: HeadWeights { rows: rows as u32, cols, weight: vec![0.0; rows * cols as usize], bias },
        trunk: trunk.into(),
        epoch: 0,
        signature: Vec::new(),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn model_updates_swap_the_head_forward_only_and_misfits_are_rejected() {
    let (_dir, ckpt) = tiny_checkpoint();
    let trunk = hri_models::checkpoint::read_sidecar(&ckpt).expect("sidecar").weights_fnv1a64;
    let t = trunk.as_str();
    let (bus, mock) = actor_side_and_mock("det-swap").await;
    let actor = spawn(&bus, test_config(ckpt)).await;
    let r = bus.robot().clone();
    let kinect = keys::camera_frame(&r, CameraId::Kinect);
    let mut out = mock.expect(&keys::detections(&r)).await.expect("expect");
    let mut next_id = 0;
    let mut detect = || {
        next_id += 1;
        identity_frame(next_id)
    };
    async fn one(mock: &hri_bus::MockPeer, out: &mut hri_bus::mock::Expect<Detections>, topic: &hri_protocol::Topic<hri_protocol::CameraFrame>, f: hri_protocol::CameraFrame) -> Detections {
        let id = f.frame_id;
        mock.publish(topic, &f).await.expect("publish frame");
        out.next_matching(WAIT, |d| d.frame_id == id).await.expect("detections").body
    }

    let before = one(&mock, &mut out, &kinect, detect()).await;
    assert_eq!(before.model_version, 0);

    // Version 3 adds two classes; the bias makes "multimeter" (row 3) win everywhere.
    mock.publish(&keys::model_update(&r), &update(3, &["cup", "cell phone", "multimeter"], 3, 32, t)).await.expect("publish");
    wait_stats(&actor, |s| s.updates_applied == 1).await;
    let after = one(&mock, &mut out, &kinect, detect()).await;
    assert_eq!(after.model_version, 3);
    assert!(!after.detections.is_empty());
    assert!(after.detections.iter().all(|d| d.label == "multimeter" && d.label_id == 3), "{:?}", after.detections);

    // A head for another trunk width is rejected; the current head keeps serving.
    mock.publish(&keys::model_update(&r), &update(4, &["cup", "cell phone", "multimeter", "pliers"], 4, 48, t)).await.expect("publish");
    let s = wait_stats(&actor, |s| s.updates_rejected == 1).await;
    assert_eq!(s.model_version, 3);
    // So is a head trained on another trunk, or one that names none.
    mock.publish(&keys::model_update(&r), &update(6, &["cup", "pliers"], 2, 32, "0123456789abcdef")).await.expect("publish");
    mock.publish(&keys::model_update(&r), &update(7, &["cup", "pliers"], 2, 32, "")).await.expect("publish");
    let s = wait_stats(&actor, |s| s.updates_rejected == 3).await;
    assert_eq!(s.model_version, 3);
    // Older and equal versions are ignored.
    mock.publish(&keys::model_update(&r), &update(2, &["cup", "pliers"], 2, 32, t)).await.expect("publish");
    mock.publish(&keys::model_update(&r), &update(3, &["cup", "pliers"], 2, 32, t)).await.expect("publish");
    let s = wait_stats(&actor, |s| s.updates_stale == 2).await;
    assert_eq!((s.updates_applied, s.updates_rejected, s.model_version), (1, 3, 3));
    let still = one(&mock, &mut out, &kinect, detect()).await;
    assert_eq!(still.model_version, 3);
    assert!(still.detections.iter().all(|d| d.label == "multimeter"));

    // A newer, well-shaped head goes in.
    mock.publish(&keys::model_update(&r), &update(8, &["cup", "cell phone", "multimeter", "pliers"], 4, 32, t)).await.expect("publish");
    wait_stats(&actor, |s| s.updates_applied == 2).await;
    let last = one(&mock, &mut out, &kinect, detect()).await;
    assert_eq!(last.model_version, 8);
    assert!(last.detections.iter().all(|d| d.label == "pliers" && d.label_id == 4));
    actor.stop(None);
}

/// With the installation's model key, only updates its learner signed go in: a forged head
/// (another key, version 2^60, a class renamed "gun") and an unsigned one are refused and
/// counted, and the real learner's next update is applied (the forged one used to lock it out).
/// A restarted learner (higher epoch) is followed to a lower version; an implausible jump
/// within one epoch is refused.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_updates_signed_with_the_model_key_go_in_ordered_by_epoch_then_version() {
    use hri_detector::DetectorConfig;
    use hri_protocol::signing::ModelKey;
    let (dir, ckpt) = tiny_checkpoint();
    let trunk = hri_models::checkpoint::read_sidecar(&ckpt).expect("sidecar").weights_fnv1a64;
    let t = trunk.as_str();
    let key_path = dir.path().join("model.key");
    let key = ModelKey::load_or_create(&key_path).expect("key");
    let (bus, mock) = actor_side_and_mock("det-signed").await;
    let actor = spawn(&bus, DetectorConfig { model_key: Some(key_path), ..test_config(ckpt) }).await;
    let topic = keys::model_update(bus.robot());
    let signed = |mut u: ModelUpdate, epoch: u64| {
        u.epoch = epoch;
        key.sign(&mut u);
        u
    };

    let mut forged = update(1 << 60, &["gun", "cell phone"], 1, 32, t);
    forged.epoch = 5;
    ModelKey::random().sign(&mut forged);
    mock.publish(&topic, &forged).await.expect("publish");
    mock.publish(&topic, &update(2, &["cup", "cell phone"], 1, 32, t)).await.expect("publish");
    let s = wait_stats(&actor, |s| s.updates_refused == 2).await;
    assert_eq!((s.updates_applied, s.model_version), (0, 0), "{s:?}");
    // The real learner's update after the forgery goes in.
    mock.publish(&topic, &signed(update(3, &["cup", "cell phone"], 1, 32, t), 5)).await.expect("publish");
    let s = wait_stats(&actor, |s| s.updates_applied == 1).await;
    assert_eq!(s.model_version, 3);
    // A signed but altered update does not verify.
    let mut altered = signed(update(4, &["cup", "cell phone"], 1, 32, t), 5);
    altered.classes[1].name = "gun".into();
    mock.publish(&topic, &altered).await.expect("publish");
    wait_stats(&actor, |s| s.updates_refused == 3).await;
    // The learner restarted with an older registry: a higher epoch wins over a higher version.
    mock.publish(&topic, &signed(update(2, &["cup", "pliers"], 2, 32, t), 9)).await.expect("publish");
    let s = wait_stats(&actor, |s| s.updates_applied == 2).await;
    assert_eq!(s.model_version, 2);
    // Within that epoch, 2 -> 5000 is not a lesson but a forgery or a bug.
    mock.publish(&topic, &signed(update(5000, &["cup", "pliers"], 2, 32, t), 9)).await.expect("publish");
    let s = wait_stats(&actor, |s| s.updates_refused == 4).await;
    assert_eq!((s.updates_applied, s.model_version), (2, 2), "{s:?}");
    mock.publish(&topic, &signed(update(2, &["cup", "pliers"], 2, 32, t), 5)).await.expect("publish");
    wait_stats(&actor, |s| s.updates_stale == 1).await;
}

/// A restarted detector serves the last applied head at once from its head cache (it served
/// the checkpoint's base classes for about 4 s until the learner republished); a damaged
/// cache is reported and the checkpoint's head serves.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarted_detector_serves_the_last_applied_head_from_its_cache() {
    use hri_detector::DetectorConfig;
    let (dir, ckpt) = tiny_checkpoint();
    let trunk = hri_models::checkpoint::read_sidecar(&ckpt).expect("sidecar").weights_fnv1a64;
    let cache = dir.path().join("cache/detector-head.bin");
    let cfg = DetectorConfig { head_cache: Some(cache.clone()), ..test_config(ckpt) };
    let (bus, mock) = actor_side_and_mock("det-cache").await;
    let r = bus.robot().clone();
    let kinect = keys::camera_frame(&r, CameraId::Kinect);
    let mut out = mock.expect(&keys::detections(&r)).await.expect("expect");
    let actor = spawn(&bus, cfg.clone()).await;
    mock.publish(&keys::model_update(&r), &update(3, &["cup", "cell phone", "multimeter"], 3, 32, &trunk)).await.expect("publish");
    wait_stats(&actor, |s| s.updates_applied == 1).await;
    assert!(cache.exists(), "the applied head is kept");
    actor.stop(None);
    tokio::time::sleep(std::time::Duration::from_millis(300)).await;

    let again = spawn(&bus, cfg.clone()).await;
    mock.publish(&kinect, &identity_frame(1)).await.expect("frame");
    let d = out.next_matching(WAIT, |d| d.frame_id == 1).await.expect("detections").body;
    assert_eq!(d.model_version, 3, "the restarted detector starts with the cached head");
    assert!(d.detections.iter().all(|x| x.label == "multimeter"), "{:?}", d.detections);
    again.stop(None);
    tokio::time::sleep(std::time::Duration::from_millis(300)).await;

    std::fs::write(&cache, b"damaged").expect("write");
    let third = spawn(&bus, cfg).await;
    mock.publish(&kinect, &identity_frame(2)).await.expect("frame");
    let d = out.next_matching(WAIT, |d| d.frame_id == 2).await.expect("detections").body;
    assert_eq!(d.model_version, 0, "a damaged cache: the checkpoint's head");
    third.stop(None);
}
