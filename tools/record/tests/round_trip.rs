//! Record and replay over real loopback Zenoh: every message comes back, same bytes, same
//! order; the file reads with the mcap crate and with the Python `mcap` package.

use std::path::Path;
use std::time::{Duration, Instant};

use hri_bus::config::{free_tcp_port, loopback_peer};
use hri_protocol::codec::encode_parts;
use hri_protocol::{keys, ArmState, CameraFrame, CameraId, Intrinsics, RobotId, Say};
use hri_record::{read_all, replay, KeyFilter, Pace, Recorder, RecorderOptions, ReplayOptions};
use nalgebra::Isometry3;
use tokio::sync::mpsc;
use zenoh::qos::{CongestionControl, Priority};

async fn session(listen: Option<u16>, connect: &[u16]) -> zenoh::Session {
    zenoh::open(loopback_peer(listen, connect).expect("config")).await.expect("session")
}

fn frame(i: u64) -> CameraFrame {
    let k = Intrinsics { width: 64, height: 48, fx: 60.0, fy: 60.0, cx: 32.0, cy: 24.0 };
    let rgb = (0..64 * 48 * 3).map(|p| ((p as u64 * 7 + i * 13) % 251) as u8).collect();
    let depth_mm = (0..64 * 48).map(|p| ((p as u64 + i) % 4000) as u16).collect();
    CameraFrame { camera: CameraId::Kinect, frame_id: i, stamp_ns: i, intrinsics: k, pose: Isometry3::identity(), rgb, depth_mm }
}

fn arm(i: u64) -> ArmState {
    let q = [0.1 * i as f64, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7];
    ArmState { stamp_ns: i, joints: q, velocities: [0.0; 7], tool_pose: Isometry3::identity(), camera_pose: Isometry3::identity(), motion_id: Some(i), status: hri_protocol::ArmStatus::Moving, overruns: 0 }
}

/// The traffic of the test: (key, envelope bytes), stamps 2 ms apart.
fn traffic(robot: &RobotId) -> Vec<(String, Vec<u8>)> {
    let t0 = hri_protocol::envelope::now_ns();
    let mut out = Vec::new();
    for i in 0..120u64 {
        let stamp = t0 + i * 2_000_000;
        let (key, bytes) = match i % 4 {
            0 => (keys::camera_frame(robot, CameraId::Kinect).key().to_owned(), encode_parts("sim-world", i, stamp, &frame(i))),
            1 | 2 => (keys::arm_state(robot).key().to_owned(), encode_parts("wam", i, stamp, &arm(i))),
            _ => (keys::say(robot).key().to_owned(), encode_parts("interaction", i, stamp, &Say { id: i, text: format!("sentence {i}"), interrupt: false })),
        };
        out.push((key, bytes.expect("encode")));
    }
    out.push((keys::say(robot).key().to_owned(), b"garbage that is no envelope".to_vec()));
    out
}

/// Publishes raw bytes in order, one priority for all keys so Zenoh keeps the order.
async fn publish_all(s: &zenoh::Session, msgs: &[(String, Vec<u8>)]) {
    for (key, bytes) in msgs {
        s.put(key.clone(), bytes.clone()).congestion_control(CongestionControl::Block).priority(Priority::Data).await.expect("put");
    }
}

async fn wait_for_subscriber(s: &zenoh::Session, key: &str) {
    let p = s.declare_publisher(key.to_owned()).await.expect("publisher");
    let deadline = Instant::now() + Duration::from_secs(10);
    while !p.matching_status().await.expect("matching").matching() {
        assert!(Instant::now() < deadline, "no subscriber on {key}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn record_then_replay_gives_back_every_message_in_order() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("run.mcap");
    let robot = RobotId::new("rr1").expect("robot");
    let port = free_tcp_port().expect("port");
    let robot_side = session(Some(port), &[]).await;
    let rec_side = session(None, &[port]).await;
    let sent = traffic(&robot);

    let mut opts = RecorderOptions::new(keys::all(&robot));
    opts.sink.chunk_bytes = 64 << 10;
    let recorder = Recorder::start(&rec_side, &path, opts).await.expect("start");
    wait_for_subscriber(&robot_side, keys::say(&robot).key()).await;
    publish_all(&robot_side, &sent).await;
    let deadline = Instant::now() + Duration::from_secs(20);
    while recorder.stats().received < sent.len() as u64 {
        assert!(Instant::now() < deadline, "recorder saw {:?}", recorder.stats());
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let stats = recorder.stop().await.expect("stop");
    assert_eq!((stats.received, stats.dropped, stats.sink.messages), (sent.len() as u64, 0, sent.len() as u64));
    assert_eq!(stats.sink.unstamped, 1);
    assert!(stats.sink.chunks >= 2, "{stats:?}");

    let got = read_all(&path).expect("read");
    assert_eq!(got.truncated, None);
    let recorded: Vec<(String, Vec<u8>)> = got.messages.iter().map(|m| (m.key.clone(), m.data.clone())).collect();
    assert_eq!(recorded, sent, "same bytes, same order");
    let stamps: Vec<u64> = got.messages.iter().take(sent.len() - 1).map(|m| m.log_time_ns).collect();
    assert!(stamps.windows(2).all(|w| w[1] == w[0] + 2_000_000), "log times are the envelope stamps");
    python_reads(&path, &got.messages);

    // Replay into a fresh listener: everything, as fast as possible.
    let (tx, mut rx) = mpsc::unbounded_channel::<(String, Vec<u8>)>();
    let _sub = robot_side
        .declare_subscriber(keys::all(&robot))
        .callback(move |s| {
            let _ = tx.send((s.key_expr().as_str().to_owned(), s.payload().to_bytes().into_owned()));
        })
        .await
        .expect("subscribe");
    let player = session(None, &[port]).await;
    wait_for_subscriber(&player, keys::say(&robot).key()).await;
    let all = ReplayOptions { keys: KeyFilter::default(), pace: Pace::Fast };
    let rs = replay(&player, &path, &all, |_, _| {}).await.expect("replay");
    assert_eq!((rs.published, rs.skipped), (sent.len() as u64, 0));
    let mut back = Vec::new();
    while back.len() < sent.len() {
        back.push(tokio::time::timeout(Duration::from_secs(10), rx.recv()).await.expect("in time").expect("open"));
    }
    assert_eq!(back, sent, "replay: same bytes, same order");

    // Replay of the arm states alone at the recorded pace: never faster than the recording.
    let arm_only = ReplayOptions { keys: KeyFilter::new(&[keys::arm_state(&robot).key()]).expect("filter"), pace: Pace::original(1.0).expect("rate") };
    let t = Instant::now();
    let rs = replay(&player, &path, &arm_only, |_, _| {}).await.expect("replay");
    assert_eq!((rs.published, rs.skipped), (60, 61));
    let span = Duration::from_secs_f64(rs.recorded_s);
    assert!(rs.recorded_s > 0.2 && t.elapsed() >= span, "{:?} for {span:?} of recording", t.elapsed());
    let mut arms = Vec::new();
    while arms.len() < 60 {
        arms.push(tokio::time::timeout(Duration::from_secs(10), rx.recv()).await.expect("in time").expect("open"));
    }
    let want: Vec<_> = sent.iter().filter(|(k, _)| k.ends_with("/wam/state")).cloned().collect();
    assert_eq!(arms, want);
}

/// Reads the file with the Python `mcap` package from the project venv, in file order.
fn python_reads(path: &Path, want: &[hri_record::RecordedMessage]) {
    let py = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python");
    let has_mcap = std::process::Command::new(&py).args(["-c", "import mcap"]).output().is_ok_and(|o| o.status.success());
    if !has_mcap {
        eprintln!("SKIPPED the Python check: no `mcap` in {} (scripts/test.sh installs it)", py.display());
        return;
    }
    let script = r#"
import sys, json, zlib
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    r = make_reader(f)
    out = [[c.topic, s.name if s else "", m.log_time, len(m.data), zlib.crc32(m.data)] for s, c, m in r.iter_messages(log_time_order=False)]
    stats = r.get_summary().statistics
print(json.dumps({"messages": out, "count": stats.message_count}))
"#;
    let out = std::process::Command::new(&py).args(["-c", script]).arg(path).output().expect("python runs");
    assert!(out.status.success(), "python mcap failed: {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(v["count"], want.len());
    let msgs = v["messages"].as_array().expect("list");
    assert_eq!(msgs.len(), want.len());
    for (p, w) in msgs.iter().zip(want) {
        let kind = hri_protocol::keys::kind_of_key(&w.key).map(|k| k.name()).unwrap_or("");
        let schema = if hri_protocol::codec::decode_header(&w.data).is_ok() { kind } else { "" };
        assert_eq!(p[0], w.key.as_str());
        assert_eq!(p[1], schema);
        assert_eq!(p[2], w.log_time_ns);
        assert_eq!(p[3], w.data.len());
        assert_eq!(p[4].as_u64(), Some(u64::from(crc32(&w.data))));
    }
}

fn crc32(data: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in data {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
        }
    }
    !crc
}
