//! `hri classes` against a live `hri run --role gpu-host` over real Zenoh, each verb a process
//! as a user runs it: the shipped classes and the version history, and a clear refusal that
//! changes nothing for every bad request (a damaged or missing export file among them).

use crate::common;

use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use common::*;

fn classes(dir: &Path, zenoh: &Path, robot: &str, args: &[&str]) -> Output {
    Command::new(HRI)
        .args(["--robot", robot, "--zenoh"])
        .arg(zenoh)
        .arg("classes")
        .args(args)
        .current_dir(dir)
        .env("RUST_LOG", "warn")
        .output()
        .expect("hri classes")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

#[test]
fn the_classes_verbs_answer_from_a_live_learner_and_refuse_bad_requests() {
    let _g = serial();
    let dir = tempfile::tempdir().expect("dir");
    let robot = "cl1";
    let (_, rz, cz) = router_and_client(dir.path());
    let gc = dir.path().join("gpu-host.toml");
    std::fs::write(&gc, gpu_host_toml(robot, &rz, &dir.path().join("learner"), "")).expect("write");
    let mut gpu = Proc::spawn("gpu-host", dir.path(), "gpu-host", &gc, &[]);

    // The learner answers once it has loaded the checkpoint and its negative bank.
    let started = Instant::now();
    let list = loop {
        let o = classes(dir.path(), &cz, robot, &["list"]);
        if o.status.success() {
            break o;
        }
        assert!(gpu.running(), "gpu-host exited\n{}", gpu.tail());
        assert!(started.elapsed() < Duration::from_secs(150), "no answer to `hri classes list`: {}\n{}", text(&o), gpu.tail());
        std::thread::sleep(Duration::from_secs(1));
    };
    let out = text(&list);
    assert!(out.contains("version 1: 23 classes") && out.contains("shipped"), "{out}");
    assert!(out.contains("versions kept") && out.contains("start"), "{out}");

    let garbage = dir.path().join("garbage.hricls");
    std::fs::write(&garbage, b"HRICLS01 this is not an export file at all").expect("write");
    let (garbage, missing) = (garbage.to_string_lossy().into_owned(), dir.path().join("missing.hricls").to_string_lossy().into_owned());
    for (args, why) in [
        (&["forget", "cup"][..], "shipped model"),
        (&["forget", "unicorn"][..], "no class"),
        (&["show", "unicorn"][..], "no class"),
        (&["rollback", "999"][..], "does not exist"),
        (&["history", "unicorn"][..], "no version kept"),
        (&["export", "cup", "cup.hricls"][..], "shipped model"),
        (&["import", garbage.as_str()][..], "not a usable class export"),
        (&["import", missing.as_str()][..], "missing.hricls"),
    ] {
        let o = classes(dir.path(), &cz, robot, args);
        assert!(!o.status.success(), "{args:?} succeeded: {}", text(&o));
        assert!(text(&o).contains(why), "{args:?}: {}", text(&o));
    }
    assert!(!dir.path().join("cup.hricls").exists(), "a refused export writes no file");
    let show = classes(dir.path(), &cz, robot, &["show", "cup"]);
    assert!(show.status.success() && text(&show).contains("cup: a class of the shipped model"), "{}", text(&show));
    let again = classes(dir.path(), &cz, robot, &["list"]);
    assert!(text(&again).contains("version 1: 23 classes"), "refused requests make no version: {}", text(&again));
    gpu.terminate(Duration::from_secs(10));
}
