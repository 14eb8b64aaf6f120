//! A fleet: one gpu-host process serving the detector and the learner of two robots
//! (`[fleet]`, shared classes) over real Zenoh on loopback.

// `serial()`'s guard is held across awaits on purpose: it keeps these tests one at a time.
#![allow(clippy::await_holding_lock)]

use crate::common;

use std::time::{Duration, Instant};

use common::*;
use hri_protocol::{keys, CameraId, ClassesCommand, ClassesReply, ClassesRequest, RobotId, TeachReply, TeachRequest};

/// Seconds from `t0` until fl2's detections first carry model version `v` or later.
async fn fl2_runs(w: &Watch, v: u64, t0: Instant) -> Option<f64> {
    wait_for(Duration::from_secs(60), || lock_dets(w).iter().find(|d| d.0 >= t0 && d.1 >= v).map(|d| d.0.duration_since(t0).as_secs_f64())).await
}

/// Where the robot PC runs.
enum Net {
    /// Beside the test on loopback.
    Loopback,
    /// In a network namespace of its own, reached over a veth pair.
    Namespace(Netns),
}

/// The gpu-host serves fl1 (its own robot) and fl2 (a robot PC with the simulated workbench).
/// A class taught to fl1 is run by fl2's detector, with fl1 as the lesson's robot; "forget"
/// on fl1 reaches fl2; after kill -9 of the gpu-host both robots get every version back.
/// Prints the time from the learner's "done" (on fl1) to fl2's first detections with it.
async fn shared_classes_across(net: Net) {
    let dir = tempfile::tempdir().expect("dir");
    let (rc, gc) = (dir.path().join("robot-pc.toml"), dir.path().join("gpu-host.toml"));
    let sim = "[sim]\nscenario = \"fig1\"\nseed = 7\n";
    let (endpoint, gz, wrap) = match &net {
        Net::Loopback => {
            let (endpoint, rz, gz) = router_and_client(dir.path());
            std::fs::write(&rc, robot_pc_toml("fl2", &rz, sim)).expect("write");
            (endpoint, gz, Vec::new())
        }
        Net::Namespace(ns) => {
            let endpoint = format!("tcp/10.78.0.2:{}", port());
            let (rz, gz) = (dir.path().join("router.json5"), dir.path().join("client.json5"));
            std::fs::write(&rz, router_json5(&endpoint)).expect("write");
            std::fs::write(&gz, client_json5(&endpoint)).expect("write");
            // A plain router on a real interface: refused unless the role file accepts the risk.
            std::fs::write(&rc, format!("insecure_network = true\n{}", robot_pc_toml("fl2", &rz, sim))).expect("write");
            (endpoint, gz, vec!["ip".to_owned(), "netns".into(), "exec".into(), ns.names[0].clone()])
        }
    };
    let fleet = "[fleet]\nrobots = [\"fl1\", \"fl2\"]\nclasses = \"shared\"\n";
    std::fs::write(&gc, gpu_host_toml("fl1", &gz, &dir.path().join("learner"), fleet)).expect("write");
    let _ = negatives();

    let wrap: Vec<&str> = wrap.iter().map(String::as_str).collect();
    let mut robot_pc = Proc::spawn("robot-pc", dir.path(), "robot-pc", &rc, &wrap);
    let bus2 = observer(&endpoint, "fl2").await;
    let bus1 = bus2.for_robot(RobotId::new("fl1").expect("id"));
    let (n1, n2) = (bus1.node("test-observer").expect("node"), bus2.node("test-observer").expect("node"));
    let (r1, r2) = (n1.robot().clone(), n2.robot().clone());
    let (w1, _s1) = Watch::start(&n1, &["learner", "detector"]).await;
    let (w2, _s2) = Watch::start(&n2, &["learner", "detector"]).await;
    let frames: Shared<hri_protocol::CameraFrame> = shared();
    let f2 = frames.clone();
    let _fr = n2
        .subscribe_with(&keys::camera_frame(&r2, CameraId::Kinect), move |e| {
            let mut f = lock(&f2);
            f.push(e.body);
            if f.len() > 8 {
                f.remove(0);
            }
            true
        })
        .await
        .expect("frame sub");

    let mut gpu = Proc::spawn("gpu-host", dir.path(), "gpu-host", &gc, &[]);
    let last_box = wait_for(Duration::from_secs(120), || {
        let b = lock_detections(&w2)?;
        (lock(&frames).len() >= 6).then_some(b)
    })
    .await
    .unwrap_or_else(|| panic!("no detections on fl2\n{}\n{}", robot_pc.tail(), gpu.tail()));
    let crops = crate::distributed::crops_of(&lock(&frames), &last_box);
    assert!(crops.len() >= 6, "{} crops", crops.len());
    n1.wait_for_service(&keys::teach(&r1), Duration::from_secs(120)).await.unwrap_or_else(|e| panic!("{e}\n{}", gpu.tail()));
    n2.wait_for_service(&keys::classes(&r2), Duration::from_secs(10)).await.unwrap_or_else(|e| panic!("fl2 has no class registry: {e}\n{}", gpu.tail()));
    assert!(
        wait_for(Duration::from_secs(30), || (model_count(&w1) > 0 && model_count(&w2) > 0).then_some(())).await.is_some(),
        "the learner publishes its model on both robots"
    );

    // Taught to fl1 (request id 1), known to fl2.
    let teach = TeachRequest { request_id: 1, label: "widget".into(), correction_of: None, crops, scene: None, scene_proposals: Vec::new(), words: "this is a widget".into() };
    let reply = n1.query(&keys::teach(&r1), &teach, Duration::from_secs(20)).await.expect("teach");
    assert!(matches!(reply.body, TeachReply::Accepted { .. }), "{:?}", reply.body);
    let v = wait_for(Duration::from_secs(150), || w1.learned("widget")).await.unwrap_or_else(|| panic!("not learned\n{}", gpu.tail()));
    let t_done = Instant::now();
    assert!(w2.learned("widget").is_none(), "fl1's lesson is reported to fl1 only");
    let reached = fl2_runs(&w2, v, t_done).await.unwrap_or_else(|| panic!("fl2's detector never ran version {v}\n{}", gpu.tail()));
    eprintln!("FLEET: version {v} (widget, taught on fl1) in fl2's detections {reached:.2} s after the learner's done");
    assert!(models_since(&w2, 0).iter().any(|(ver, names)| *ver == v && names.iter().any(|n| n == "widget")), "fl2's model update names the class");
    let show = ClassesRequest { request_id: 2, command: ClassesCommand::Show { label: "widget".into() } };
    match n2.query(&keys::classes(&r2), &show, Duration::from_secs(20)).await.expect("show").body {
        ClassesReply::Class { lessons, .. } => {
            let who: Vec<(&str, &str)> = lessons.iter().map(|l| (l.robot.as_str(), l.words.as_str())).collect();
            assert_eq!(who, [("fl1", "this is a widget")], "the teaching robot and the person's words are in the provenance");
        }
        other => panic!("show on fl2: {other:?}"),
    }

    // The same request id from the other robot is another request.
    let reply = n2.query(&keys::teach(&r2), &TeachRequest { label: "gadget".into(), ..teach.clone() }, Duration::from_secs(20)).await.expect("teach");
    assert!(matches!(reply.body, TeachReply::Accepted { .. }), "fl2's request 1 is not fl1's: {:?}", reply.body);
    let vg = wait_for(Duration::from_secs(150), || w2.learned("gadget")).await.unwrap_or_else(|| panic!("gadget not learned\n{}", gpu.tail()));

    // Forgotten on fl1: gone on fl2.
    let forget = ClassesRequest { request_id: 3, command: ClassesCommand::Forget { label: "widget".into() } };
    let vf = match n1.query(&keys::classes(&r1), &forget, Duration::from_secs(20)).await.expect("forget").body {
        ClassesReply::Changed { version, .. } => version,
        other => panic!("forget: {other:?}"),
    };
    assert!(vf > vg);
    let t_forget = Instant::now();
    let gone = fl2_runs(&w2, vf, t_forget).await.unwrap_or_else(|| panic!("fl2 never ran version {vf}\n{}", gpu.tail()));
    eprintln!("FLEET: version {vf} (widget forgotten on fl1) in fl2's detections {gone:.2} s after the reply");
    let last2 = models_since(&w2, 0).into_iter().rev().find(|(ver, _)| *ver >= vf).expect("fl2's model after the forget");
    assert!(!last2.1.iter().any(|n| n == "widget") && last2.1.iter().any(|n| n == "gadget"), "{:?}", last2.1);

    // kill -9: every version of both robots comes back.
    gpu.kill9();
    let (m1, m2) = (model_count(&w1), model_count(&w2));
    gpu = Proc::spawn("gpu-host", dir.path(), "gpu-host", &gc, &[]);
    for (w, m, robot) in [(&w1, m1, "fl1"), (&w2, m2, "fl2")] {
        let back = wait_for(Duration::from_secs(150), || models_since(w, m).into_iter().find(|(ver, _)| *ver >= vf)).await;
        let (_, names) = back.unwrap_or_else(|| panic!("no model on {robot} after the restart\n{}", gpu.tail()));
        assert!(names.iter().any(|n| n == "gadget") && !names.iter().any(|n| n == "widget"), "{robot} after the restart: {names:?}");
    }
    n2.wait_for_service(&keys::classes(&r2), Duration::from_secs(60)).await.expect("classes again");
    let history = ClassesRequest { request_id: 4, command: ClassesCommand::History { label: "widget".into() } };
    match n2.query(&keys::classes(&r2), &history, Duration::from_secs(20)).await.expect("history").body {
        ClassesReply::History { versions, .. } => {
            let vs: Vec<u64> = versions.iter().map(|s| s.version).collect();
            assert!(vs.contains(&v) && vs.contains(&vf), "history of widget after the restart: {versions:?}");
        }
        other => panic!("history: {other:?}"),
    }
    gpu.terminate(Duration::from_secs(10));
    robot_pc.terminate(Duration::from_secs(10));
    let _ = bus2.close().await;
    drop(net);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_class_taught_to_one_robot_reaches_the_other_and_so_does_forgetting_it() {
    let _g = serial();
    shared_classes_across(Net::Loopback).await;
}

/// The same with the robot PC in a network namespace of its own. Skips, saying why, where
/// namespaces cannot be made (not root, no iproute2, no CAP_NET_ADMIN).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_fleet_works_with_the_robot_pc_in_its_own_network_namespace() {
    let _g = serial();
    match Netns::one_beside_root() {
        Ok(ns) => shared_classes_across(Net::Namespace(ns)).await,
        Err(e) => eprintln!("SKIPPED the_fleet_works_with_the_robot_pc_in_its_own_network_namespace: cannot make a network namespace ({e})"),
    }
}

/// `classes = "per_robot"`: each robot has its own registry (fl2's under `fleet/fl2`); a class
/// taught to one is never published to the other.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn per_robot_classes_stay_with_the_robot_that_was_taught() {
    let _g = serial();
    let dir = tempfile::tempdir().expect("dir");
    let endpoint = format!("tcp/127.0.0.1:{}", port());
    let gz = dir.path().join("router.json5");
    std::fs::write(&gz, router_json5(&endpoint)).expect("write");
    let gc = dir.path().join("gpu-host.toml");
    let data = dir.path().join("learner");
    let fleet = "[fleet]\nrobots = [\"fl1\", \"fl2\"]\nclasses = \"per_robot\"\n";
    std::fs::write(&gc, gpu_host_toml("fl1", &gz, &data, fleet)).expect("write");
    let _ = negatives();
    let mut gpu = Proc::spawn("gpu-host", dir.path(), "gpu-host", &gc, &[]);
    let bus1 = observer(&endpoint, "fl1").await;
    let bus2 = bus1.for_robot(RobotId::new("fl2").expect("id"));
    let (n1, n2) = (bus1.node("test-observer").expect("node"), bus2.node("test-observer").expect("node"));
    let (r1, r2) = (n1.robot().clone(), n2.robot().clone());
    let (w1, _s1) = Watch::start(&n1, &["learner"]).await;
    let (w2, _s2) = Watch::start(&n2, &["learner"]).await;
    for (n, r) in [(&n1, &r1), (&n2, &r2)] {
        n.wait_for_service(&keys::teach(r), Duration::from_secs(120)).await.unwrap_or_else(|e| panic!("{r}: {e}\n{}", gpu.tail()));
    }
    let teach = |label: &str, rgb| TeachRequest { request_id: 5, label: label.into(), correction_of: None, crops: hri_learner::crops::square_lesson(rgb, 8), scene: None, scene_proposals: Vec::new(), words: String::new() };
    let reply = n1.query(&keys::teach(&r1), &teach("widget", [200, 30, 30]), Duration::from_secs(20)).await.expect("teach");
    assert!(matches!(reply.body, TeachReply::Accepted { .. }), "{:?}", reply.body);
    wait_for(Duration::from_secs(150), || w1.learned("widget")).await.unwrap_or_else(|| panic!("not learned\n{}", gpu.tail()));
    let reply = n2.query(&keys::teach(&r2), &teach("gadget", [30, 30, 200]), Duration::from_secs(20)).await.expect("teach");
    assert!(matches!(reply.body, TeachReply::Accepted { .. }), "{:?}", reply.body);
    wait_for(Duration::from_secs(150), || w2.learned("gadget")).await.unwrap_or_else(|| panic!("not learned\n{}", gpu.tail()));
    // Republished every 10 s: wait for one more update of each after both lessons.
    let (m1, m2) = (model_count(&w1), model_count(&w2));
    for (w, m, mine, other) in [(&w1, m1, "widget", "gadget"), (&w2, m2, "gadget", "widget")] {
        let (_, names) = wait_for(Duration::from_secs(30), || models_since(w, m).into_iter().next()).await.expect("a republished model");
        assert!(names.iter().any(|n| n == mine) && !names.iter().any(|n| n == other), "{mine}'s robot: {names:?}");
        assert!(!models_since(w, 0).iter().any(|(_, names)| names.iter().any(|n| n == other)), "{other} was never published to {mine}'s robot");
    }
    assert!(std::fs::read_dir(data.join("fleet/fl2")).expect("fl2's data dir").flatten().any(|e| e.file_name().to_string_lossy().starts_with("registry-")), "fl2's registry");
    let list = ClassesRequest { request_id: 6, command: ClassesCommand::List };
    match n2.query(&keys::classes(&r2), &list, Duration::from_secs(20)).await.expect("list").body {
        ClassesReply::Registry { classes, .. } => assert!(!classes.iter().any(|c| c.label == "widget"), "fl2 lists fl1's class"),
        other => panic!("list: {other:?}"),
    }
    gpu.terminate(Duration::from_secs(10));
    let _ = bus1.close().await;
}
