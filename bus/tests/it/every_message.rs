//! A MockPeer and subscriber actors exchange every message kind over Zenoh, and every
//! service answers a query through an actor.

use crate::common;

use std::time::Duration;

use hri_bus::Subscription;
use hri_protocol::*;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use ractor::{Actor, ActorProcessingErr, ActorRef, RpcReplyPort};
use tokio::sync::mpsc;

const WAIT: Duration = Duration::from_secs(5);

/// Forwards what it receives (type name, debug text of the body) to the test.
struct Collector;

impl Actor for Collector {
    type Msg = (&'static str, String);
    type State = mpsc::UnboundedSender<(&'static str, String)>;
    type Arguments = mpsc::UnboundedSender<(&'static str, String)>;

    async fn pre_start(&self, _: ActorRef<Self::Msg>, tx: Self::Arguments) -> Result<Self::State, ActorProcessingErr> {
        Ok(tx)
    }

    async fn handle(&self, _: ActorRef<Self::Msg>, msg: Self::Msg, tx: &mut Self::State) -> Result<(), ActorProcessingErr> {
        tx.send(msg)?;
        Ok(())
    }
}

/// Answers the three services.
enum Request {
    Arm(ArmRequest, RpcReplyPort<ArmReply>),
    Teach(TeachRequest, RpcReplyPort<TeachReply>),
    Point(PointingRequest, RpcReplyPort<PointingTarget>),
}

struct Responder;

impl Actor for Responder {
    type Msg = Request;
    type State = ();
    type Arguments = ();

    async fn pre_start(&self, _: ActorRef<Self::Msg>, _: ()) -> Result<(), ActorProcessingErr> {
        Ok(())
    }

    async fn handle(&self, _: ActorRef<Self::Msg>, msg: Request, _: &mut ()) -> Result<(), ActorProcessingErr> {
        match msg {
            Request::Arm(req, reply) => {
                let answer = match req.command {
                    ArmCommand::Stop => ArmReply::Rejected { reason: "already stopped".into() },
                    _ => ArmReply::accepted(req.request_id + 100),
                };
                reply.send(answer)?;
            }
            Request::Teach(req, reply) => reply.send(TeachReply::Accepted { request_id: req.request_id, position: req.crops.len() as u32 })?,
            Request::Point(req, reply) => reply.send(PointingTarget { request_id: Some(req.id), outcome: PointingOutcome::NothingThere })?,
        }
        Ok(())
    }
}

fn pose() -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(0.5, -0.2, 0.9), UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3))
}

fn detection() -> Detection {
    Detection {
        bbox: BBox::from_xywh(10.0, 20.0, 30.0, 40.0),
        label_id: 3,
        label: "cell phone".into(),
        score: 0.8,
        objectness: 0.9,
        centroid: Some(Point3::new(0.6, 0.1, 0.05)),
    }
}

fn frame() -> CameraFrame {
    let intrinsics = Intrinsics { width: 8, height: 6, fx: 525.0, fy: 525.0, cx: 4.0, cy: 3.0 };
    CameraFrame {
        camera: CameraId::EyeInHand,
        frame_id: 4,
        stamp_ns: 5,
        intrinsics,
        pose: pose(),
        rgb: (0..8 * 6 * 3).map(|i| i as u8).collect(),
        depth_mm: (0..8 * 6).map(|i| 500 + i as u16).collect(),
    }
}

fn crop() -> ImageCrop {
    ImageCrop { width: 2, height: 2, rgb: vec![7; 12], frame_id: 9, bbox: BBox::from_xywh(1.0, 1.0, 2.0, 2.0), object: None }
}

fn name_of<M: Message>(_: &M) -> &'static str {
    M::NAME
}

async fn subscribe<M: Message>(node: &hri_bus::Node, topic: &Topic<M>, to: &ActorRef<(&'static str, String)>) -> Subscription {
    node.subscribe(topic, to.clone(), |env: Envelope<M>| (M::NAME, format!("{:?}", env.body))).await.expect("subscribe")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_message_kind_crosses_the_bus() {
    let (bus, mock) = common::actor_side_and_mock("every-msg").await;
    let r = bus.robot().clone();
    let node = bus.node("collector").expect("node");
    let (tx, mut rx) = mpsc::unbounded_channel();
    let (collector, _) = Actor::spawn(None, Collector, tx).await.expect("spawn collector");

    let kinect = keys::camera_frame(&r, CameraId::Kinect);
    let eye = keys::camera_frame(&r, CameraId::EyeInHand);
    let actor = ActorName::new("learner").expect("actor");
    let mut subs = vec![
        subscribe(&node, &kinect, &collector).await,
        subscribe(&node, &eye, &collector).await,
        subscribe(&node, &keys::detections(&r), &collector).await,
        subscribe(&node, &keys::audio(&r), &collector).await,
        subscribe(&node, &keys::utterance_inject(&r), &collector).await,
        subscribe(&node, &keys::utterance(&r), &collector).await,
        subscribe(&node, &keys::intent(&r), &collector).await,
        subscribe(&node, &keys::say(&r), &collector).await,
        subscribe(&node, &keys::spoken(&r), &collector).await,
        subscribe(&node, &keys::skeleton(&r), &collector).await,
        subscribe(&node, &keys::pointing_target(&r), &collector).await,
        subscribe(&node, &keys::arm_state(&r), &collector).await,
        subscribe(&node, &keys::arm_event(&r), &collector).await,
        subscribe(&node, &keys::learner_status(&r), &collector).await,
        subscribe(&node, &keys::model_update(&r), &collector).await,
        subscribe(&node, &keys::interaction_state(&r), &collector).await,
        subscribe(&node, &keys::actor_status(&r, &actor), &collector).await,
    ];

    let mut expected: Vec<(&'static str, String)> = Vec::new();
    macro_rules! send {
        ($topic:expr, $body:expr) => {{
            let body = $body;
            expected.push((name_of(&body), format!("{:?}", body)));
            mock.publish(&$topic, &body).await.expect("publish");
            let got = tokio::time::timeout(WAIT, rx.recv()).await.expect("delivered in time").expect("channel open");
            assert_eq!(&got, expected.last().expect("pushed"));
        }};
    }
    send!(kinect, CameraFrame { camera: CameraId::Kinect, ..frame() });
    send!(eye, frame());
    send!(keys::detections(&r), Detections { camera: CameraId::Kinect, frame_id: 1, stamp_ns: 2, model_version: 3, detections: vec![detection()] });
    send!(keys::audio(&r), AudioChunk { stream_id: 1, seq: 0, sample_rate: 16_000, samples: vec![1, -2, 3], end_of_utterance: true });
    send!(keys::utterance_inject(&r), Utterance { id: 1, text: "what do you see".into(), source: UtteranceSource::Typed });
    send!(keys::utterance(&r), Utterance { id: 2, text: "bring me the multimeter".into(), source: UtteranceSource::Speech { confidence: 0.7, margin: Some(2.5), snr_db: Some(18.0) } });
    send!(keys::intent(&r), IntentMsg { utterance_id: 2, text: "bring me the multimeter".into(), intent: Intent::Bring { label: "multimeter".into() }, source: UtteranceSource::Typed });
    send!(keys::say(&r), Say { id: 3, text: "I don't know what a multimeter is".into(), interrupt: false });
    send!(keys::spoken(&r), Spoken { id: 3, text: "ok".into(), outcome: SpokenOutcome::Done, duration_s: 1.5 });
    send!(keys::skeleton(&r), Skeleton { person_id: 1, stamp_ns: 4, head: Point3::new(1.5, 0.0, 1.6), hand: Point3::new(1.2, 0.1, 1.2), confidence: 1.0 });
    send!(keys::pointing_target(&r), PointingTarget { request_id: None, outcome: PointingOutcome::Target(PointedObject { detection: detection(), angle_deg: 2.5 }) });
    send!(keys::arm_state(&r), ArmState { stamp_ns: 1, joints: [0.0, -1.9, 0.0, 3.0, 0.0, 0.0, 0.0], velocities: [0.0; 7], tool_pose: pose(), camera_pose: pose(), motion_id: Some(3), status: ArmStatus::Moving, overruns: 0 });
    send!(keys::arm_event(&r), ArmEvent { request_id: 3, motion_id: 3, kind: ArmEventKind::ViewReached { index: 2, of: 12, camera_pose: pose() } });
    send!(keys::learner_status(&r), LearnerStatus { request_id: 1, label: "multimeter".into(), phase: LearnPhase::Training { progress: 0.5, loss: 0.3 } });
    send!(keys::model_update(&r), ModelUpdate {
        version: 2,
        classes: vec![ClassInfo { id: 0, name: "background".into() }, ClassInfo { id: 1, name: "multimeter".into() }],
        head: HeadWeights { rows: 2, cols: 3, weight: vec![0.1; 6], bias: vec![0.0, 0.5] },
        trunk: "cbf29ce484222325".into(),
        epoch: 1,
        signature: vec![7; 32],
    });
    send!(keys::interaction_state(&r), InteractionState { state: "Collecting".into(), detail: "multimeter".into(), since_ns: 9 });
    send!(keys::actor_status(&r, &actor), ActorStatus { actor: "learner".into(), counters: vec![KeyCounters::default()], restarts: 1, parked: None });
    assert_eq!(expected.len(), subs.len());

    let (responder, _) = Actor::spawn(None, Responder, ()).await.expect("spawn responder");
    let t = Duration::from_secs(2);
    subs.push(node.serve(&keys::arm_command(&r), responder.clone(), |e, p| Request::Arm(e.body, p), t).await.expect("serve arm"));
    subs.push(node.serve(&keys::teach(&r), responder.clone(), |e, p| Request::Teach(e.body, p), t).await.expect("serve teach"));
    subs.push(node.serve(&keys::pointing(&r), responder.clone(), |e, p| Request::Point(e.body, p), t).await.expect("serve point"));

    let reply = mock.query(&keys::arm_command(&r), &ArmRequest { request_id: 7, command: ArmCommand::Home }, WAIT).await.expect("arm query");
    assert_eq!(reply, ArmReply::accepted(107));
    let reply = mock.query(&keys::arm_command(&r), &ArmRequest { request_id: 8, command: ArmCommand::Stop }, WAIT).await.expect("arm query");
    assert_eq!(reply, ArmReply::Rejected { reason: "already stopped".into() });
    let teach = TeachRequest { request_id: 5, label: "multimeter".into(), correction_of: Some("cell phone".into()), crops: vec![crop(), crop()], scene: None, scene_proposals: Vec::new(), words: String::new() };
    let reply = mock.query(&keys::teach(&r), &teach, WAIT).await.expect("teach query");
    assert_eq!(reply, TeachReply::Accepted { request_id: 5, position: 2 });
    let reply = mock.query(&keys::pointing(&r), &PointingRequest { id: 11 }, WAIT).await.expect("point query");
    assert_eq!(reply, PointingTarget { request_id: Some(11), outcome: PointingOutcome::NothingThere });

    // A request that fails validation is answered with an error, not handed to the actor.
    let bad = ArmRequest { request_id: 9, command: ArmCommand::Pick { target: Point3::new(f64::NAN, 0.0, 0.0) } };
    let bytes = codec::encode(&Envelope::new("mock-peer", 0, 0, bad)).expect("encode");
    let replies = mock.node().bus().session().get(keys::arm_command(&r).key()).payload(bytes).await.expect("get");
    let reply = replies.recv_async().await.expect("a reply");
    let err = reply.result().expect_err("validation error");
    assert!(String::from_utf8_lossy(&err.payload().to_bytes()).contains("failed validation"));

    let status = node.status();
    let arm = status.counters.iter().find(|c| c.key == keys::arm_command(&r).key()).expect("arm counters");
    assert_eq!((arm.delivered, arm.invalid), (2, 1));
    drop(subs);
    collector.stop(None);
    responder.stop(None);
}
