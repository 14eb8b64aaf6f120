//! Garbage, invalid and oversized payloads are counted per key and dropped; the next valid
//! message is still delivered; the counters are published on the actor's status key.

use crate::common;

use std::time::Duration;

use hri_protocol::codec::CONTROL_LIMIT;
use hri_protocol::*;
use nalgebra::Point3;
use tokio::sync::mpsc;

const WAIT: Duration = Duration::from_secs(5);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_is_counted_and_dropped() {
    let (bus, mock) = common::actor_side_and_mock("bad-input").await;
    let r = bus.robot().clone();
    let node = bus.node("tts").expect("node");
    let (tx, mut rx) = mpsc::unbounded_channel();
    let topic = keys::say(&r);
    let _sub = node.subscribe_with(&topic, move |env| tx.send(env.body).is_ok()).await.expect("subscribe");

    mock.publish_raw(topic.key(), b"\xff\xfe not bincode at all".to_vec()).await.expect("garbage");
    mock.publish_raw(topic.key(), Vec::new()).await.expect("empty");
    let mut forged = encode(&Envelope::new("x", 0, 0, Say { id: 1, text: "hi".into(), interrupt: false })).expect("encode");
    forged[0] = 77; // unknown protocol version
    mock.publish_raw(topic.key(), forged).await.expect("version");
    mock.publish_raw(topic.key(), vec![1u8; CONTROL_LIMIT + 10]).await.expect("oversize");
    let invalid = Envelope::new("x", 0, 0, Say { id: 2, text: "bell\u{7}".into(), interrupt: false });
    mock.publish_raw(topic.key(), codec::encode(&invalid).expect("encode")).await.expect("invalid");
    let good = Say { id: 3, text: "hello".into(), interrupt: false };
    mock.publish(&topic, &good).await.expect("good");

    let got = tokio::time::timeout(WAIT, rx.recv()).await.expect("in time").expect("open");
    assert_eq!(got, good, "only the valid message is delivered");

    // The good message travels at a higher priority than the raw puts, so it may overtake
    // them: wait for every rejection to be counted.
    let counts = || {
        let c = node.status().counters.into_iter().find(|c| c.key == topic.key()).expect("counters");
        (c.delivered, c.decode_errors, c.oversize, c.invalid)
    };
    let deadline = tokio::time::Instant::now() + WAIT;
    while counts() != (1, 3, 1, 1) && tokio::time::Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert_eq!(counts(), (1, 3, 1, 1), "delivered, decode errors, oversize, invalid");
    assert!(rx.try_recv().is_err(), "nothing but the valid message reached the subscriber");

    let mut status = mock.expect(&keys::actor_status(&r, node.actor())).await.expect("expect status");
    let _task = node.spawn_status(Duration::from_millis(50)).await.expect("status task");
    let published = status.next(WAIT).await.expect("status published").body;
    let c = published.counters.iter().find(|c| c.key == topic.key()).expect("say counters");
    assert_eq!((c.delivered, c.decode_errors), (1, 3));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn publisher_refuses_invalid_messages() {
    let (bus, _mock) = common::actor_side_and_mock("bad-publish").await;
    let node = bus.node("interaction").expect("node");
    let p = node.publisher(&keys::arm_event(bus.robot())).await.expect("publisher");
    let bad = ArmEvent { request_id: 1, motion_id: 1, kind: ArmEventKind::ViewReached { index: 5, of: 5, camera_pose: nalgebra::Isometry3::identity() } };
    assert!(matches!(p.publish(&bad).await, Err(hri_bus::BusError::Codec(CodecError::Invalid { .. }))));
    let q = ArmRequest { request_id: 1, command: ArmCommand::PointAt { target: Point3::new(0.0, f64::INFINITY, 0.0), standoff: 0.2 } };
    let err = node.query(&keys::arm_command(bus.robot()), &q, Duration::from_millis(100)).await.expect_err("invalid query");
    assert!(matches!(err, hri_bus::BusError::Codec(CodecError::Invalid { .. })), "{err}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn query_without_server_times_out_clearly() {
    let (bus, _mock) = common::actor_side_and_mock("no-server").await;
    let node = bus.node("interaction").expect("node");
    let err = node
        .query(&keys::arm_command(bus.robot()), &ArmRequest { request_id: 1, command: ArmCommand::Home }, Duration::from_millis(200))
        .await
        .expect_err("nobody serves");
    assert!(err.to_string().contains("hri/no-server/wam/command"), "{err}");
}
