//! The Interaction actor alone on a real Zenoh link: MockPeers play the arm, tts, gesture,
//! detector, learner and the person through the dialogue of Fig. 1.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use hri_bus::supervisor::{RestartPolicy, SupervisorHandle};
use hri_bus::{config, Bus, MockPeer};
use hri_interaction::{child_spec, HelixParams, InteractionActor, InteractionArgs, InteractionConfig, Timeouts};
use hri_protocol::*;
use nalgebra::{Isometry3, Point3};
use ractor::Actor;
use tokio::sync::mpsc;

const WAIT: Duration = Duration::from_secs(10);
const PHONE: [f64; 3] = [0.6, 0.1, 0.05];
const MOUSE: [f64; 3] = [0.5, -0.2, 0.03];
const METER: [f64; 3] = [0.7, 0.3, 0.04];
const HAND: [f64; 3] = [0.2, 0.7, 0.9];
const VIEWS: u32 = 4;

fn p(a: [f64; 3]) -> Point3<f64> {
    Point3::new(a[0], a[1], a[2])
}

fn det(label: &str, x: f32, at: [f64; 3]) -> Detection {
    Detection {
        bbox: BBox::from_xywh(x, 40.0, 50.0, 30.0),
        label_id: 1,
        label: label.into(),
        score: 0.9,
        objectness: 0.9,
        centroid: Some(p(at)),
    }
}

fn model(version: u64, names: &[&str]) -> ModelUpdate {
    let mut classes = vec![ClassInfo { id: 0, name: "background".into() }];
    classes.extend(names.iter().enumerate().map(|(i, n)| ClassInfo { id: i as u32 + 1, name: n.to_string() }));
    let rows = classes.len() as u32;
    ModelUpdate { version, classes, head: HeadWeights { rows, cols: 2, weight: vec![0.0; rows as usize * 2], bias: vec![0.0; rows as usize] }, trunk: "0123abcd".into(), epoch: 0, signature: Vec::new() }
}

fn test_config() -> InteractionConfig {
    let timeouts = Timeouts {
        speak_ms: 3_000,
        arm_reply_ms: 1_500,
        point_ms: 3_000,
        pick_ms: 3_000,
        hand_over_ms: 3_000,
        pointing_ms: 1_500,
        confirm_ms: 3_000,
        collect_ms: 5_000,
        learn_ms: 5_000,
        // Past the learn timeout: the mock learner's speed under load does not change the lines.
        learning_line_ms: 6_000,
        model_update_ms: 3_000,
        perception_wait_ms: 3_000,
        silence_ms: 8_000,
        undo_window_ms: 30_000,
        classes_ms: 3_000,
    };
    let helix = HelixParams { views: VIEWS, ..HelixParams::default() };
    InteractionConfig { timeouts, helix, tick_ms: 20, perception_stale_ms: 1_500, ..InteractionConfig::default() }
}

async fn actor_side_and_mock(robot: &str) -> (Bus, Arc<MockPeer>) {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_test_writer()
        .try_init();
    let robot = RobotId::new(robot).expect("robot id");
    let port = config::free_tcp_port().expect("free port");
    let bus = Bus::open(config::loopback_peer(Some(port), &[]).expect("config"), robot.clone()).await.expect("actor session");
    let mock = MockPeer::connect_loopback(port, robot).await.expect("mock session");
    (bus, Arc::new(mock))
}

/// What the simulated Kinect detector sees: the model version and the detections.
type Table = Arc<Mutex<(u64, Vec<Detection>)>>;

/// What the peers saw, in the order they saw it.
#[derive(Debug, Clone, PartialEq)]
enum Seen {
    Said(String),
    Arm(ArmCommand),
    /// The request id of a helix the arm was asked for.
    Helix(u64),
}

/// Plays the tts: every `Say` is logged and answered with `Spoken`.
async fn play_tts(mock: Arc<MockPeer>, log: mpsc::UnboundedSender<Seen>) {
    let r = mock.robot().clone();
    let mut says = mock.expect(&keys::say(&r)).await.expect("expect say");
    tokio::spawn(async move {
        while let Ok(env) = says.next(Duration::from_secs(3600)).await {
            let s = env.body;
            let _ = log.send(Seen::Said(s.text.clone()));
            let spoken = Spoken { id: s.id, text: s.text, outcome: SpokenOutcome::Done, duration_s: 0.1 };
            tokio::time::sleep(Duration::from_millis(20)).await;
            mock.publish(&keys::spoken(&r), &spoken).await.expect("spoken");
        }
    });
}

/// Plays the arm: accepts every motion, then publishes its events (views for a helix, a
/// grasp for a pick) and `Finished`.
async fn play_arm(mock: Arc<MockPeer>, log: mpsc::UnboundedSender<Seen>) -> hri_bus::Subscription {
    let r = mock.robot().clone();
    let (tx, mut rx) = mpsc::unbounded_channel::<(ArmCommand, u64, u64)>();
    let next = Arc::new(AtomicU64::new(100));
    let serve = mock
        .serve(&keys::arm_command(&r), move |req: ArmRequest| {
            let motion_id = next.fetch_add(1, Ordering::Relaxed);
            let _ = log.send(Seen::Arm(req.command.clone()));
            if matches!(req.command, ArmCommand::CollectHelix { .. }) {
                let _ = log.send(Seen::Helix(req.request_id));
            }
            let _ = tx.send((req.command, req.request_id, motion_id));
            Ok(ArmReply::accepted(motion_id))
        })
        .await
        .expect("serve arm");
    tokio::spawn(async move {
        let topic = keys::arm_event(&r);
        while let Some((command, request_id, motion_id)) = rx.recv().await {
            if command == ArmCommand::Stop {
                continue;
            }
            let ev = |kind| ArmEvent { request_id, motion_id, kind };
            mock.publish(&topic, &ev(ArmEventKind::Started)).await.expect("event");
            tokio::time::sleep(Duration::from_millis(30)).await;
            match command {
                ArmCommand::CollectHelix { views, .. } => {
                    for index in 0..views {
                        let kind = ArmEventKind::ViewReached { index, of: views, camera_pose: Isometry3::identity() };
                        mock.publish(&topic, &ev(kind)).await.expect("event");
                    }
                }
                ArmCommand::Pick { .. } => mock.publish(&topic, &ev(ArmEventKind::Grasped)).await.expect("event"),
                ArmCommand::HandOver { .. } => mock.publish(&topic, &ev(ArmEventKind::Released)).await.expect("event"),
                _ => {}
            }
            mock.publish(&topic, &ev(ArmEventKind::Finished)).await.expect("event");
        }
    });
    serve
}

/// Plays the Kinect detector (detections every 100 ms, what `table` holds) and the skeleton.
fn play_detector(mock: Arc<MockPeer>, table: Table) {
    let r = mock.robot().clone();
    tokio::spawn(async move {
        let dets = mock.node().publisher(&keys::detections(&r)).await.expect("publisher");
        let skel = mock.node().publisher(&keys::skeleton(&r)).await.expect("publisher");
        for frame_id in 0.. {
            let (model_version, detections) = table.lock().map(|t| t.clone()).unwrap_or_default();
            let d = Detections { camera: CameraId::Kinect, frame_id, stamp_ns: 1, model_version, detections };
            let _ = dets.publish(&d).await;
            let s = Skeleton { person_id: 1, stamp_ns: 1, head: Point3::new(0.2, 0.9, 1.6), hand: p(HAND), confidence: 0.9 };
            let _ = skel.publish(&s).await;
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    });
}

/// Plays the detector's collection and the learner: each `CollectRequest` is collected,
/// sent, trained, and a model with the label is published; then the table shows the label.
async fn play_collection_and_learner(mock: Arc<MockPeer>, table: Table, got: mpsc::UnboundedSender<CollectRequest>) {
    let r = mock.robot().clone();
    let mut collects = mock.expect(&keys::collect(&r)).await.expect("expect collect");
    let mut events = mock.expect(&keys::arm_event(&r)).await.expect("expect arm events");
    tokio::spawn(async move {
        while let Ok(env) = collects.next(Duration::from_secs(3600)).await {
            let c = env.body;
            let _ = got.send(c.clone());
            let status = |views, phase| CollectionStatus { collection_id: c.collection_id, label: c.label.clone(), views, of: VIEWS, crops: views, phase };
            // As the detector does: it says it collects, and the crops go out when the helix of
            // the collect's request ends.
            mock.publish(&keys::collection_status(&r), &status(0, CollectPhase::Collecting)).await.expect("status");
            let helix_done = |e: &ArmEvent| e.request_id == c.arm_request_id && e.kind == ArmEventKind::Finished;
            if events.next_matching(Duration::from_secs(10), helix_done).await.is_err() {
                continue;
            }
            for v in 1..=VIEWS {
                mock.publish(&keys::collection_status(&r), &status(v, CollectPhase::Collecting)).await.expect("status");
            }
            mock.publish(&keys::collection_status(&r), &status(VIEWS, CollectPhase::Sent { request_id: 500 })).await.expect("sent");
            let learner = |phase| LearnerStatus { request_id: 500, label: c.label.clone(), phase };
            for phase in [LearnPhase::Extracting, LearnPhase::Training { progress: 0.5, loss: 0.3 }, LearnPhase::Done { model_version: 2 }] {
                mock.publish(&keys::learner_status(&r), &learner(phase)).await.expect("learner");
            }
            if let Ok(mut t) = table.lock() {
                *t = (2, vec![det("multimeter", 100.0, METER), det("mouse", 300.0, MOUSE)]);
            }
            mock.publish(&keys::model_update(&r), &model(2, &["cell phone", "mouse", "multimeter"])).await.expect("model");
        }
    });
}

/// Receives from the peers' log until `until` holds for an entry.
async fn until(log: &mut mpsc::UnboundedReceiver<Seen>, all: &mut Vec<Seen>, done: impl Fn(&Seen) -> bool) {
    loop {
        let Ok(Some(s)) = tokio::time::timeout(WAIT, log.recv()).await else {
            panic!("the dialogue stopped after {all:#?}");
        };
        all.push(s.clone());
        if done(&s) {
            return;
        }
    }
}

fn said(text: &str) -> impl Fn(&Seen) -> bool + '_ {
    move |s| *s == Seen::Said(text.to_owned())
}

async fn person(mock: &MockPeer, id: u64, text: &str, intent: Intent) {
    heard(mock, id, text, intent, UtteranceSource::Typed).await;
}

async fn heard(mock: &MockPeer, id: u64, text: &str, intent: Intent, source: UtteranceSource) {
    let msg = IntentMsg { utterance_id: id, text: text.into(), intent, source };
    mock.publish(&keys::intent(mock.robot()), &msg).await.expect("intent");
}

fn position(all: &[Seen], s: &Seen) -> usize {
    all.iter().position(|x| x == s).unwrap_or_else(|| panic!("{s:?} not in {all:#?}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fig1_dialogue_over_zenoh() {
    let (bus, mock) = actor_side_and_mock("fig1").await;
    let r = bus.robot().clone();
    let (log_tx, mut log) = mpsc::unbounded_channel();
    let (collect_tx, mut collected) = mpsc::unbounded_channel();
    let table = Arc::new(Mutex::new((1, vec![det("mouse", 300.0, MOUSE), det("cell phone", 100.0, PHONE)])));
    let mut states = mock.expect(&keys::interaction_state(&r)).await.expect("expect state");
    play_tts(mock.clone(), log_tx.clone()).await;
    let _arm = play_arm(mock.clone(), log_tx.clone()).await;
    let _gesture = mock
        .serve(&keys::pointing(&r), |q: PointingRequest| {
            let detection = det("cell phone", 100.0, PHONE);
            Ok(PointingTarget { request_id: Some(q.id), outcome: PointingOutcome::Target(PointedObject { detection, angle_deg: 2.0 }) })
        })
        .await
        .expect("serve pointing");
    play_collection_and_learner(mock.clone(), table.clone(), collect_tx).await;

    let (actor, handle) = Actor::spawn(None, InteractionActor, InteractionArgs { bus: bus.clone(), cfg: test_config() })
        .await
        .expect("spawn interaction");
    mock.publish(&keys::model_update(&r), &model(1, &["cell phone", "mouse"])).await.expect("model");
    play_detector(mock.clone(), table.clone());
    states
        .next_matching(WAIT, |s| s.state == "Idle" && !s.detail.contains("perception lost"))
        .await
        .expect("idle with perception");

    let mut all = Vec::new();
    person(&mock, 1, "bring me the multimeter", Intent::Bring { label: "multimeter".into() }).await;
    until(&mut log, &mut all, said("I don't know what a multimeter is.")).await;

    person(&mock, 2, "what do you see", Intent::WhatDoYouSee).await;
    until(&mut log, &mut all, |s| *s == Seen::Arm(ArmCommand::Home)).await;

    person(&mock, 3, "this is a multimeter", Intent::ThisIs { label: "multimeter".into() }).await;
    until(&mut log, &mut all, said("I learned multimeter.")).await;
    let c = tokio::time::timeout(WAIT, collected.recv()).await.expect("collect request").expect("open");
    assert_eq!((c.label.as_str(), c.correction_of.as_deref(), c.target), ("multimeter", None, p(PHONE)));
    assert!(all.contains(&Seen::Helix(c.arm_request_id)), "collects on the helix request's motion");
    assert_eq!(c.words, "this is a multimeter", "the person's words of this exchange only, for the lesson's provenance");

    person(&mock, 4, "bring me the multimeter", Intent::Bring { label: "multimeter".into() }).await;
    until(&mut log, &mut all, said("Here is the multimeter.")).await;
    // The Home after the hand-over (published with the sentence, so it may come first).
    let handed = position(&all, &Seen::Arm(ArmCommand::HandOver { to: p(HAND) }));
    if !all[handed..].contains(&Seen::Arm(ArmCommand::Home)) {
        until(&mut log, &mut all, |s| *s == Seen::Arm(ArmCommand::Home)).await;
    }

    let says: Vec<&str> = all.iter().filter_map(|s| if let Seen::Said(t) = s { Some(t.as_str()) } else { None }).collect();
    assert_eq!(
        says,
        [
            "I don't know what a multimeter is.",
            "Let me show you what I see.",
            "A cell phone.",
            "A mouse.",
            "So this is a multimeter.",
            "I am looking at the multimeter.",
            "I learned multimeter.",
            "I will bring you the multimeter.",
            "Here is the multimeter.",
        ]
    );
    let arm: Vec<ArmCommand> = all.iter().filter_map(|s| if let Seen::Arm(c) = s { Some(c.clone()) } else { None }).collect();
    let helix = ArmCommand::CollectHelix { center: p(PHONE), radius: 0.15, pitch: 0.03, turns: 0.5, views: VIEWS };
    assert_eq!(
        arm,
        [
            ArmCommand::PointAt { target: p(PHONE), standoff: 0.25 },
            ArmCommand::PointAt { target: p(MOUSE), standoff: 0.25 },
            ArmCommand::Home,
            helix,
            ArmCommand::Home,
            ArmCommand::Pick { target: p(METER) },
            ArmCommand::HandOver { to: p(HAND) },
            ArmCommand::Home,
        ]
    );
    // Each label is said while the arm points at that object.
    assert!(position(&all, &Seen::Arm(ArmCommand::PointAt { target: p(PHONE), standoff: 0.25 })) < position(&all, &Seen::Said("A cell phone.".into())));
    assert!(position(&all, &Seen::Said("A cell phone.".into())) < position(&all, &Seen::Arm(ArmCommand::PointAt { target: p(MOUSE), standoff: 0.25 })));

    // The published states tell the story: pointing at each object, collecting, learning.
    let mut details = Vec::new();
    while let Ok(env) = states.next(Duration::from_millis(300)).await {
        details.push(format!("{}: {}", env.body.state, env.body.detail));
    }
    for want in ["Learning: learning the multimeter", "Fetching: handing over the multimeter"] {
        assert!(details.iter().any(|d| d.starts_with(want)), "{want} not in {details:#?}");
    }

    // "forget the multimeter": asked first, then the learner's registry is asked over the bus.
    let (asked_tx, mut asked) = mpsc::unbounded_channel();
    let _classes = mock
        .serve(&keys::classes(&r), move |q: ClassesRequest| {
            let _ = asked_tx.send(q.command.clone());
            Ok(ClassesReply::Changed { version: 3, change: "forgot multimeter".into() })
        })
        .await
        .expect("serve classes");
    person(&mock, 5, "forget the multimeter", Intent::Forget { label: "multimeter".into() }).await;
    until(&mut log, &mut all, said("Shall I forget the multimeter?")).await;
    assert!(asked.try_recv().is_err(), "not before the yes");
    person(&mock, 6, "yes", Intent::Yes).await;
    until(&mut log, &mut all, said("I forgot the multimeter.")).await;
    assert_eq!(asked.try_recv().ok(), Some(ClassesCommand::Forget { label: "multimeter".into() }));

    actor.stop(None);
    handle.await.expect("actor stopped");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn under_the_supervisor_a_missing_arm_and_lost_perception_are_spoken() {
    let (bus, mock) = actor_side_and_mock("noarm").await;
    let r = bus.robot().clone();
    let (log_tx, mut log) = mpsc::unbounded_channel();
    play_tts(mock.clone(), log_tx).await;
    let table = Arc::new(Mutex::new((1u64, vec![det("cup", 10.0, PHONE)])));
    let mut cfg = test_config();
    cfg.timeouts.arm_reply_ms = 300;
    let sup = SupervisorHandle::start(vec![child_spec(bus.clone(), cfg)], RestartPolicy::default(), Some(bus.clone()))
        .await
        .expect("supervisor");
    let mut states = mock.expect(&keys::interaction_state(&r)).await.expect("expect state");
    // Perception comes, the person asks for the cup, and nobody serves the arm.
    let stop_detections = Arc::new(std::sync::atomic::AtomicBool::new(false));
    {
        let (mock, table, stop) = (mock.clone(), table.clone(), stop_detections.clone());
        tokio::spawn(async move {
            let dets = mock.node().publisher(&keys::detections(mock.robot())).await.expect("publisher");
            for frame_id in 0.. {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                let (model_version, detections) = table.lock().map(|t| t.clone()).unwrap_or_default();
                let _ = dets.publish(&Detections { camera: CameraId::Kinect, frame_id, stamp_ns: 1, model_version, detections }).await;
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        });
    }
    states
        .next_matching(WAIT, |s| s.state == "Idle" && !s.detail.contains("perception lost"))
        .await
        .expect("idle with perception");
    let mut all = Vec::new();
    person(&mock, 1, "bring me the cup", Intent::Bring { label: "cup".into() }).await;
    until(&mut log, &mut all, |s| matches!(s, Seen::Said(t) if t.starts_with("My arm did not answer"))).await;
    assert_eq!(all[0], Seen::Said("I will bring you the cup.".into()));

    // Detections stop (the GPU host goes away): the robot says it waits.
    stop_detections.store(true, Ordering::Relaxed);
    until(&mut log, &mut all, said("I can't see the table; I am waiting for my perception.")).await;
    person(&mock, 2, "huh", Intent::NotUnderstood { text: "huh".into() }).await;
    until(&mut log, &mut all, said("I didn't understand. Please say it again.")).await;
    // A recognition the recogniser was unsure of is asked about; "no" does nothing.
    let unsure = UtteranceSource::Speech { confidence: 0.35, margin: Some(4.0), snr_db: None };
    heard(&mock, 3, "bring me the cup", Intent::Bring { label: "cup".into() }, unsure).await;
    until(&mut log, &mut all, said("Did you say the cup?")).await;
    heard(&mock, 4, "no", Intent::No, UtteranceSource::Speech { confidence: 1.0, margin: Some(6.0), snr_db: None }).await;
    // The second miss in a row ("huh", then the denied question) says what the person can say.
    until(&mut log, &mut all, |s| matches!(s, Seen::Said(t) if t.starts_with("Sorry, I misheard. Please say it again. You can ask me"))).await;
    assert!(sup.child::<hri_interaction::InteractionMsg>("interaction").await.is_some());
    sup.shutdown().await;
}
