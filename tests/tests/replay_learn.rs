//! Replay into a fresh detector + learner: a teach session (helix collection of a novel
//! object) is recorded to MCAP while a detector and learner learn the object; its camera and
//! teach traffic (eye-in-hand frames, collect request, arm events) is then replayed with its
//! original timing into a fresh detector and learner, which learn the same class, with the
//! same accuracy on a fixed test set within a tolerance.

use std::path::{Path, PathBuf};
use std::time::Duration;

use hri_bus::{config, Bus, MockPeer};
use hri_detector::{DetectorActor, DetectorArgs, DetectorConfig, Engine};
use hri_learner::{LearnerActor, LearnerArgs, LearnerConfig};
use hri_protocol::{keys, ArmEvent, ArmEventKind, BBox, CameraFrame, CameraId, CollectPhase, CollectRequest, ModelUpdate, RobotId};
use hri_record::{read_all, replay, KeyFilter, Pace, Recorder, RecorderOptions, ReplayOptions};
use hri_sim::dataset::{helix_world, HELIX};
use hri_sim::{helix_views, Camera, ClassSet, Renderer, World};
use nalgebra::Point3;
use ractor::Actor;

const VIEWS: usize = 12;
const WAIT: Duration = Duration::from_secs(60);

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn frame(world: &World, cam: &Camera, id: u64) -> (CameraFrame, Option<BBox>) {
    let f = Renderer::default().render(world, cam);
    let gt = f.all_visible.iter().find(|o| o.instance_id == 1).map(|o| o.bbox.to_f32());
    let frame = hri_sim::wire::to_camera_frame(CameraId::EyeInHand, id, id, cam, &f.image);
    (frame, gt)
}

fn views(world: &World, center: &Point3<f64>, radius: f64, pitch: f64, turns: f64, n: usize, first_id: u64) -> Vec<(CameraFrame, Option<BBox>)> {
    let k = hri_sim::Intrinsics::square(400);
    helix_views(center, radius, pitch, turns, n).into_iter().enumerate().map(|(i, pose)| frame(world, &Camera { intrinsics: k, pose }, first_id + i as u64)).collect()
}

fn negative_bank(dir: &Path) -> PathBuf {
    let out = dir.join("negatives");
    let cfg = hri_sim::dataset::DatasetConfig { out: out.clone(), images: 40, seed: 4242, classes: ClassSet::Base, size: 400, views: hri_sim::dataset::Views::Scene };
    hri_sim::dataset::generate(&cfg, None).expect("negative bank");
    out
}

fn detector_config() -> DetectorConfig {
    DetectorConfig { checkpoint: repo().join(hri_detector::DEFAULT_CHECKPOINT), use_cuda: false, threads: 1, score_threshold: 0.3, ..DetectorConfig::default() }
}

fn learner_config(data: &Path, bank: &Path) -> LearnerConfig {
    LearnerConfig {
        data_dir: data.to_path_buf(),
        checkpoint: repo().join(hri_detector::DEFAULT_CHECKPOINT),
        base_dataset: Some(bank.to_path_buf()),
        seed: 11,
        threads: 1,
        ..LearnerConfig::default()
    }
}

/// A detector and a learner on a fresh session listening on a free port.
async fn robot_side(robot: &RobotId, data: &Path, bank: &Path) -> (Bus, u16, Vec<ractor::ActorCell>) {
    let port = config::free_tcp_port().expect("port");
    let bus = Bus::open(config::loopback_peer(Some(port), &[]).expect("config"), robot.clone()).await.expect("bus");
    let (l, _) = Actor::spawn(None, LearnerActor, LearnerArgs::new(bus.clone(), learner_config(data, bank))).await.expect("learner");
    let (d, _) = Actor::spawn(None, DetectorActor, DetectorArgs { bus: bus.clone(), cfg: detector_config() }).await.expect("detector");
    (bus, port, vec![l.get_cell(), d.get_cell()])
}

/// Waits until the learner serves teach requests and both actors are live.
async fn ready(mock: &MockPeer, robot: &RobotId) {
    mock.node().wait_for_service(&keys::teach(robot), WAIT).await.expect("teach served");
    let deadline = tokio::time::Instant::now() + WAIT;
    loop {
        let live = mock.node().bus().live_actors().await.expect("liveliness");
        if ["detector", "learner"].iter().all(|a| live.iter().any(|l| l == a)) {
            break;
        }
        assert!(tokio::time::Instant::now() < deadline, "live: {live:?}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
}

/// Share of test views where a detection on the object (IoU >= 0.5) carries `label`.
fn accuracy(update: &ModelUpdate, label: &str, test: &[(CameraFrame, Option<BBox>)]) -> f64 {
    let mut engine = Engine::load(&detector_config()).expect("engine");
    assert!(matches!(engine.apply_update(update), hri_detector::UpdateOutcome::Applied { .. }));
    let scored: Vec<bool> = test
        .iter()
        .filter_map(|(f, gt)| {
            let gt = (*gt)?;
            let d = engine.detect(f.clone()).expect("detect");
            Some(d.detections.iter().any(|d| d.label == label && d.bbox.iou(&gt) >= 0.5))
        })
        .collect();
    scored.iter().filter(|&&b| b).count() as f64 / scored.len().max(1) as f64
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replaying_a_teach_session_into_a_fresh_detector_and_learner_learns_the_same_class() {
    let dir = tempfile::tempdir().expect("tmp");
    let bank = negative_bank(dir.path());
    let robot = RobotId::new("rp1").expect("robot");
    let world = helix_world(21, ClassSet::Novel).expect("world");
    let center = world.objects[0].center();
    let label = world.objects[0].class_name.clone();
    let helix = views(&world, &center, HELIX.0, HELIX.1, HELIX.2, VIEWS, 100);
    let test = views(&world, &center, 0.36, 0.05, 1.3, 8, 900);

    // The original session, recorded.
    let (bus, port, actors) = robot_side(&robot, &dir.path().join("learner-a"), &bank).await;
    // On the actors' session: it sees their messages and the script's (peers do not route).
    let path = dir.path().join("teach.mcap");
    let recorder = Recorder::start(bus.session(), &path, RecorderOptions::new(keys::all(&robot))).await.expect("recorder");
    let mock = MockPeer::connect_loopback(port, robot.clone()).await.expect("mock");
    ready(&mock, &robot).await;
    let mut models = mock.expect(&keys::model_update(&robot)).await.expect("expect");
    let mut status = mock.expect(&keys::collection_status(&robot)).await.expect("expect");
    let req = CollectRequest { collection_id: 1, arm_request_id: 9, label: label.clone(), correction_of: None, target: center, words: format!("this is a {label}") };
    mock.publish(&keys::collect(&robot), &req).await.expect("collect");
    // As the dialogue does: the helix starts once the detector says it collects.
    status.next_matching(WAIT, |s| s.collection_id == 1 && s.views == 0).await.expect("collection started");
    mock.publish(&keys::arm_event(&robot), &ArmEvent { request_id: 9, motion_id: 9, kind: ArmEventKind::Started }).await.expect("started");
    for (i, (f, _)) in helix.iter().enumerate() {
        let kind = ArmEventKind::ViewReached { index: i as u32, of: VIEWS as u32, camera_pose: f.pose };
        mock.publish(&keys::arm_event(&robot), &ArmEvent { request_id: 9, motion_id: 9, kind }).await.expect("view");
        mock.publish(&keys::camera_frame(&robot, CameraId::EyeInHand), f).await.expect("frame");
        status.next_matching(WAIT, |s| s.views == i as u32 + 1).await.expect("view taken");
    }
    mock.publish(&keys::arm_event(&robot), &ArmEvent { request_id: 9, motion_id: 9, kind: ArmEventKind::Finished }).await.expect("finished");
    let sent = status.next_matching(WAIT, |s| s.phase != CollectPhase::Collecting).await.expect("collection end").body;
    assert!(matches!(sent.phase, CollectPhase::Sent { .. }), "{sent:?}");
    let learned_a = models.next_matching(WAIT, |m| m.classes.iter().any(|c| c.name == label)).await.expect("learned").body;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let stats = recorder.stop().await.expect("stop");
    assert_eq!(stats.dropped, 0);
    for a in &actors {
        a.stop(None);
    }
    drop(mock);
    let _ = bus.close().await;

    let rec = read_all(&path).expect("read");
    let count = |suffix: &str| rec.messages.iter().filter(|m| m.key.ends_with(suffix)).count();
    assert_eq!((count("/eye_in_hand/frame"), count("/detector/collect"), count("/wam/event")), (VIEWS, 1, VIEWS + 2));
    let recorded_update = rec
        .messages
        .iter()
        .filter(|m| m.key.ends_with("/learner/model"))
        .filter_map(|m| hri_protocol::decode::<ModelUpdate>(&m.data).ok())
        .find(|u| u.body.version == learned_a.version)
        .expect("the learned model is in the recording");
    assert_eq!(recorded_update.body, learned_a);

    // The replay, into a fresh detector and learner.
    let (bus, port, actors) = robot_side(&robot, &dir.path().join("learner-b"), &bank).await;
    let mock = MockPeer::connect_loopback(port, robot.clone()).await.expect("mock");
    ready(&mock, &robot).await;
    let mut models = mock.expect(&keys::model_update(&robot)).await.expect("expect");
    let player = zenoh::open(config::loopback_peer(None, &[port]).expect("config")).await.expect("player session");
    let inputs = [keys::camera_frame(&robot, CameraId::EyeInHand).key().to_owned(), keys::collect(&robot).key().to_owned(), keys::arm_event(&robot).key().to_owned()];
    let opts = ReplayOptions { keys: KeyFilter::new(&inputs).expect("filter"), pace: Pace::original(1.0).expect("rate") };
    let rs = replay(&player, &path, &opts, |_, _| {}).await.expect("replay");
    assert_eq!(rs.published as usize, 2 * VIEWS + 3);
    let learned_b = models.next_matching(WAIT, |m| m.classes.iter().any(|c| c.name == label)).await.expect("learned on replay").body;
    for a in &actors {
        a.stop(None);
    }
    let _ = bus.close().await;

    assert_eq!(learned_b.classes, learned_a.classes, "the same classes, the new one last");
    assert_eq!(learned_b.classes.last().map(|c| c.name.as_str()), Some(label.as_str()));
    let (acc_a, acc_b) = (accuracy(&learned_a, &label, &test), accuracy(&learned_b, &label, &test));
    let row = learned_a.head.cols as usize * (learned_a.head.rows as usize - 1);
    let max_diff = learned_a.head.weight[row..].iter().zip(&learned_b.head.weight[row..]).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    eprintln!("{label}: accuracy on {} test views: recorded run {acc_a:.3}, replay {acc_b:.3}; new row max |dw| {max_diff:.2e}", test.len());
    assert!((acc_a - acc_b).abs() <= 0.15, "accuracy {acc_a} vs {acc_b}");
}
