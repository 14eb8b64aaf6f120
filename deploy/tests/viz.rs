#![cfg(feature = "viz")]
//! `hri demo --rrd FILE` (cargo feature `viz`, outside the default test run:
//! `cargo test -p hri --features viz --test viz`) writes a Rerun recording that the SDK's own
//! decoder reads back, holding every entity the README lists.

#[allow(dead_code)]
mod common;

use std::collections::BTreeSet;
use std::io::BufReader;
use std::process::{Command, Stdio};

use common::{serial, HRI};

#[test]
fn the_demo_writes_a_rerun_recording_that_reads_back() {
    let _g = serial();
    let dir = tempfile::tempdir().expect("dir");
    let rrd = dir.path().join("demo.rrd");
    let run = Command::new(HRI)
        .args(["demo", "--timeout-s", "240", "--rrd"])
        .arg(&rrd)
        .arg("--out")
        .arg(dir.path().join("out"))
        .env("OMP_WAIT_POLICY", "PASSIVE")
        .stdin(Stdio::null())
        .output()
        .expect("hri demo");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "hri demo --rrd failed ({})\n{stdout}\n{}", run.status, String::from_utf8_lossy(&run.stderr));
    let size = std::fs::metadata(&rrd).expect("rrd written").len();
    assert!(size > 100_000, "{size} bytes");

    let file = std::fs::File::open(&rrd).expect("open rrd");
    let decoder = re_log_encoding::decoder::Decoder::new(BufReader::new(file)).expect("an rrd header");
    let (mut chunks, mut entities) = (0usize, BTreeSet::new());
    for msg in decoder {
        if let rerun::log::LogMsg::ArrowMsg(_, arrow) = msg.expect("every message decodes") {
            let chunk = rerun::log::Chunk::from_arrow_msg(&arrow).expect("a chunk");
            entities.insert(chunk.entity_path().to_string());
            chunks += 1;
        }
    }
    eprintln!("{size} bytes, {chunks} chunks, entities {entities:?}");
    for e in [
        "/world",
        "/world/kinect",
        "/world/kinect/rgb",
        "/world/kinect/depth",
        "/world/kinect/detections",
        "/world/eye_in_hand",
        "/world/eye_in_hand/rgb",
        "/world/centroids",
        "/world/arm/links",
        "/world/arm/tool",
        "/world/person/ray",
        "/dialogue",
        "/learner/multimeter/loss",
    ] {
        assert!(entities.contains(e), "no {e} in {entities:?}");
    }
}
