//! The GestureTracker alone against a MockPeer over real Zenoh on loopback.

use std::time::Duration;

use hri_bus::{config, Bus, MockPeer};
use hri_gesture::{GestureArgs, GestureConfig, GestureTracker};
use hri_protocol::*;
use nalgebra::Point3;
use ractor::Actor;

const WAIT: Duration = Duration::from_secs(5);

fn det(label: &str, c: [f64; 3]) -> Detection {
    Detection {
        bbox: BBox::from_xywh(0.0, 0.0, 10.0, 10.0),
        label_id: 1,
        label: label.into(),
        score: 0.9,
        objectness: 0.9,
        centroid: Some(Point3::new(c[0], c[1], c[2])),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn answers_pointing_requests_and_publishes_steady_poses() {
    let robot = RobotId::new("gesture-test").expect("robot");
    let port = config::free_tcp_port().expect("port");
    let bus = Bus::open(config::loopback_peer(Some(port), &[]).expect("config"), robot.clone()).await.expect("bus");
    let mock = MockPeer::connect_loopback(port, robot.clone()).await.expect("mock");
    let mut cfg = GestureConfig::default();
    cfg.pointing.steady_hold_ms = 300;
    let (actor, _) = Actor::spawn(None, GestureTracker, GestureArgs { bus: bus.clone(), cfg }).await.expect("spawn");
    mock.node().wait_for_service(&keys::pointing(&robot), WAIT).await.expect("service up");

    let reply = mock.query(&keys::pointing(&robot), &PointingRequest { id: 1 }, WAIT).await.expect("query");
    assert_eq!(reply, PointingTarget { request_id: Some(1), outcome: PointingOutcome::NoPerson });

    let dets = Detections {
        camera: CameraId::Kinect,
        frame_id: 1,
        stamp_ns: 1,
        model_version: 1,
        detections: vec![det("cup", [0.6, 0.0, 0.05]), det("book", [0.6, -0.4, 0.05])],
    };
    mock.publish(&keys::detections(&robot), &dets).await.expect("detections");
    let mut targets = mock.expect(&keys::pointing_target(&robot)).await.expect("expect");
    // Garbage on the skeleton key is counted and dropped, never crashes the actor.
    mock.publish_raw(keys::skeleton(&robot).key(), vec![1, 2, 3]).await.expect("raw");
    let head = Point3::new(1.6, 0.4, 0.9);
    let hand = head + (Point3::new(0.6, 0.0, 0.05) - head) * 0.4;
    for i in 0..20u64 {
        let s = Skeleton { person_id: 1, stamp_ns: i, head, hand, confidence: 1.0 };
        mock.publish(&keys::skeleton(&robot), &s).await.expect("skeleton");
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
    let steady = targets.next_matching(WAIT, |t| t.request_id.is_none()).await.expect("steady-pose target");
    match steady.body.outcome {
        PointingOutcome::Target(t) => assert_eq!(t.detection.label, "cup"),
        other => panic!("{other:?}"),
    }
    let reply = mock.query(&keys::pointing(&robot), &PointingRequest { id: 2 }, WAIT).await.expect("query");
    match reply.outcome {
        PointingOutcome::Target(t) => assert_eq!((reply.request_id, t.detection.label.as_str()), (Some(2), "cup")),
        other => panic!("{other:?}"),
    }
    let status = bus.status_of("gesture");
    let sk = status.counters.iter().find(|c| c.key == keys::skeleton(&robot).key()).expect("skeleton counters");
    assert!(sk.decode_errors >= 1 && sk.delivered >= 20, "{sk:?}");
    actor.stop(None);
}
