//! The learner actor alone over real Zenoh: a MockPeer sends teach requests and, standing in
//! for the detector, expects the model updates; bad input is rejected and nothing is lost;
//! a restart republishes the model with every class learned before; `hri classes` lists,
//! shows, forgets and rolls back over the same bus.

use crate::common;

use std::time::Duration;

use common::*;
use hri_bus::{config as buscfg, Bus, MockPeer};
use hri_learner::{LearnerActor, LearnerArgs};
use hri_protocol::{keys, ClassesCommand, ClassesReply, ClassesRequest, LearnPhase, RobotId, TeachReply};
use ractor::Actor;

async fn sides() -> (Bus, MockPeer) {
    let robot = RobotId::new("r1").expect("robot id");
    let port = buscfg::free_tcp_port().expect("free port");
    let bus = Bus::open(buscfg::loopback_peer(Some(port), &[]).expect("config"), robot.clone()).await.expect("actor session");
    let mock = MockPeer::connect_loopback(port, robot).await.expect("mock session");
    (bus, mock)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn teach_request_in_model_update_out() {
    let dir = tempfile::tempdir().expect("tmp");
    let (bus, mock) = sides().await;
    let r = bus.robot().clone();
    let mut models = mock.expect(&keys::model_update(&r)).await.expect("expect models");
    let mut status = mock.expect(&keys::learner_status(&r)).await.expect("expect status");
    let args = LearnerArgs::new(bus.clone(), config(dir.path()));
    let (actor, handle) = Actor::spawn(None, LearnerActor, args.clone()).await.expect("spawn");
    let first = models.next(Duration::from_secs(20)).await.expect("republished model").body;
    assert_eq!(first.version, 1);
    assert_eq!(first.classes.len(), 4);
    mock.node().wait_for_service(&keys::teach(&r), Duration::from_secs(5)).await.expect("teach served");

    // Bad input: a clear rejection, nothing queued.
    let reply = mock.query(&keys::teach(&r), &teach(1, "multimeter", [200, 200, 0], 2), Duration::from_secs(5)).await.expect("reply");
    assert!(matches!(reply, TeachReply::Rejected { request_id: 1, ref reason } if reason.contains("crops")), "{reply:?}");

    // Two requests: the second is queued behind the first.
    let a = mock.query(&keys::teach(&r), &teach(2, "multimeter", [200, 200, 0], 8), Duration::from_secs(5)).await.expect("reply");
    let b = mock.query(&keys::teach(&r), &teach(3, "pliers", [0, 200, 200], 8), Duration::from_secs(5)).await.expect("reply");
    assert_eq!(a, TeachReply::Accepted { request_id: 2, position: 0 });
    assert!(matches!(b, TeachReply::Accepted { request_id: 3, position: 0 | 1 }), "{b:?}");
    let dup = mock.query(&keys::teach(&r), &teach(3, "pliers", [0, 200, 200], 8), Duration::from_secs(5)).await.expect("reply");
    assert!(matches!(dup, TeachReply::Rejected { .. }), "{dup:?}");

    let u2 = models.next_matching(Duration::from_secs(30), |m| m.version == 2).await.expect("update 2").body;
    assert_eq!(u2.classes.last().map(|c| c.name.as_str()), Some("multimeter"));
    assert_eq!(u2.head.rows, 5);
    assert_eq!(u2.head.weight[..first.head.weight.len()], first.head.weight[..], "old rows unchanged");
    let u3 = models.next_matching(Duration::from_secs(30), |m| m.version == 3).await.expect("update 3").body;
    assert_eq!(u3.classes.last().map(|c| c.name.as_str()), Some("pliers"));
    assert_eq!(u3.trunk, first.trunk);
    status
        .next_matching(Duration::from_secs(10), |s| s.request_id == 3 && matches!(s.phase, LearnPhase::Done { model_version: 3 }))
        .await
        .expect("done status");

    // Restart: every class comes back and the model is republished.
    actor.stop(None);
    handle.await.expect("stopped");
    let (actor, handle) = Actor::spawn(None, LearnerActor, args).await.expect("respawn");
    let again = models.next_matching(Duration::from_secs(20), |m| m.version >= 3 && m.classes.len() == 6).await.expect("republished").body;
    assert_eq!(again.head, u3.head);
    actor.stop(None);
    handle.await.expect("stopped");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_request_interrupted_by_a_kill_is_rerun_after_restart() {
    let dir = tempfile::tempdir().expect("tmp");
    // Simulate a kill after the request was stored but before it finished.
    {
        let mut store = hri_learner::store::Store::open(dir.path()).expect("store");
        store.save_request(1, "r1", &teach(7, "glue gun", [90, 10, 160], 8), 1).expect("save");
    }
    let (bus, mock) = sides().await;
    let r = bus.robot().clone();
    let mut models = mock.expect(&keys::model_update(&r)).await.expect("expect");
    let (actor, handle) = Actor::spawn(None, LearnerActor, LearnerArgs::new(bus.clone(), config(dir.path()))).await.expect("spawn");
    let u = models.next_matching(Duration::from_secs(30), |m| m.classes.iter().any(|c| c.name == "glue gun")).await.expect("re-run").body;
    assert!(u.version >= 2);
    actor.stop(None);
    handle.await.expect("stopped");
    let left = std::fs::read_dir(dir.path().join("requests")).expect("dir").count();
    assert_eq!(left, 0, "finished request removed");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_class_registry_answers_and_forget_and_rollback_publish_new_models() {
    let dir = tempfile::tempdir().expect("tmp");
    let (bus, mock) = sides().await;
    let r = bus.robot().clone();
    let mut models = mock.expect(&keys::model_update(&r)).await.expect("expect models");
    let (actor, handle) = Actor::spawn(None, LearnerActor, LearnerArgs::new(bus.clone(), config(dir.path()))).await.expect("spawn");
    models.next(Duration::from_secs(20)).await.expect("first model");
    mock.node().wait_for_service(&keys::classes(&r), Duration::from_secs(5)).await.expect("classes served");
    let ask = |id: u64, command: ClassesCommand| ClassesRequest { request_id: id, command };
    let wait = Duration::from_secs(10);

    let reply = mock.query(&keys::teach(&r), &teach(2, "multimeter", [200, 200, 0], 8), wait).await.expect("reply");
    assert!(matches!(reply, TeachReply::Accepted { .. }), "{reply:?}");
    let taught = models.next_matching(Duration::from_secs(30), |m| m.classes.iter().any(|c| c.name == "multimeter")).await.expect("taught").body;

    match mock.query(&keys::classes(&r), &ask(1, ClassesCommand::List), wait).await.expect("list") {
        ClassesReply::Registry { version, classes, versions } => {
            assert_eq!(version, taught.version);
            assert!(classes.iter().any(|c| c.label == "multimeter" && !c.base && c.lessons == 1), "{classes:?}");
            assert_eq!(versions.first().map(|v| v.change.as_str()), Some("taught multimeter (request 2)"));
        }
        other => panic!("list gave {other:?}"),
    }
    match mock.query(&keys::classes(&r), &ask(2, ClassesCommand::Show { label: "multimeter".into() }), wait).await.expect("show") {
        ClassesReply::Class { lessons, .. } => {
            let l = lessons.first().expect("a lesson");
            assert_eq!((l.robot.as_str(), l.request_id, l.crops), ("r1", 2, 8));
            assert!(!l.thumbnails.is_empty() && l.thumbnails.iter().all(|t| t.starts_with(b"\x89PNG")), "thumbnails are PNG files");
        }
        other => panic!("show gave {other:?}"),
    }

    // Bad input: a clear refusal, nothing changes.
    for bad in [ClassesCommand::Forget { label: "unicorn".into() }, ClassesCommand::Forget { label: "cup".into() }, ClassesCommand::Rollback { version: 999 }] {
        let reply = mock.query(&keys::classes(&r), &ask(3, bad.clone()), wait).await.expect("reply");
        assert!(matches!(reply, ClassesReply::Refused { .. }), "{bad:?} gave {reply:?}");
    }

    let reply = mock.query(&keys::classes(&r), &ask(4, ClassesCommand::Forget { label: "multimeter".into() }), wait).await.expect("forget");
    assert!(matches!(reply, ClassesReply::Changed { version, .. } if version == taught.version + 1), "{reply:?}");
    let forgotten = models.next_matching(wait, |m| m.version == taught.version + 1).await.expect("forgotten model").body;
    assert!(!forgotten.classes.iter().any(|c| c.name == "multimeter"));

    let reply = mock.query(&keys::classes(&r), &ask(5, ClassesCommand::Rollback { version: taught.version }), wait).await.expect("rollback");
    assert!(matches!(reply, ClassesReply::Changed { version, .. } if version == taught.version + 2), "{reply:?}");
    let back = models.next_matching(wait, |m| m.version == taught.version + 2).await.expect("restored model").body;
    assert_eq!((back.classes, back.head), (taught.classes, taught.head));
    actor.stop(None);
    handle.await.expect("stopped");
}
