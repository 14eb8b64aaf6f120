//! `hri record` stopped by SIGTERM closes a whole file; killed with SIGKILL it leaves a file
//! readable up to its last flushed chunk, which `hri record recover` makes whole again (both
//! read by the Python `mcap` reader); `hri replay` republishes it byte for byte.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hri_protocol::codec::encode_parts;
use hri_protocol::{keys, RobotId, Say};
use zenoh::qos::{CongestionControl, Priority};

const HRI: &str = env!("CARGO_BIN_EXE_hri");

fn client_json5(connect: &str) -> String {
    format!(r#"{{ mode: "client", connect: {{ endpoints: ["{connect}"] }}, scouting: {{ multicast: {{ enabled: false }} }} }}"#)
}

fn says(robot: &RobotId, from: u64, n: u64) -> Vec<(String, Vec<u8>)> {
    (from..from + n)
        .map(|i| {
            let body = Say { id: i, text: format!("sentence number {i}"), interrupt: false };
            (keys::say(robot).key().to_owned(), encode_parts("interaction", i, 1_000_000 * (i + 1), &body).expect("encode"))
        })
        .collect()
}

async fn matched(s: &zenoh::Session, key: &str, timeout: Duration) -> bool {
    let p = s.declare_publisher(key.to_owned()).await.expect("publisher");
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if p.matching_status().await.expect("matching").matching() {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    false
}

/// The messages of `path` as the Python `mcap` package (the project venv's) reads them: key and
/// hex bytes, in file order; `Err` with Python's error when it refuses the file; `None` when the
/// venv has no `mcap` (scripts/test.sh installs it).
fn python_reads(path: &std::path::Path) -> Option<Result<Vec<(String, String)>, String>> {
    let py = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python");
    if !Command::new(&py).args(["-c", "import mcap"]).output().is_ok_and(|o| o.status.success()) {
        eprintln!("SKIPPED the Python check: no `mcap` in {}", py.display());
        return None;
    }
    let script = r#"
import sys, json
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    r = make_reader(f)
    out = [[c.topic, m.data.hex()] for s, c, m in r.iter_messages(log_time_order=False)]
    assert r.get_summary().statistics.message_count == len(out)
print(json.dumps(out))
"#;
    let out = Command::new(&py).args(["-c", script]).arg(path).output().expect("python runs");
    if !out.status.success() {
        return Some(Err(String::from_utf8_lossy(&out.stderr).into_owned()));
    }
    let v: Vec<(String, String)> = serde_json::from_slice(&out.stdout).expect("json");
    Some(Ok(v))
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn as_hex(m: &[(String, Vec<u8>)]) -> Vec<(String, String)> {
    m.iter().map(|(k, b)| (k.clone(), hex(b))).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recorder_stopped_by_sigterm_closes_a_whole_file() {
    let dir = tempfile::tempdir().expect("dir");
    let robot = RobotId::new("rt1").expect("robot");
    let port = hri_bus::config::free_tcp_port().expect("port");
    let client = dir.path().join("client.json5");
    std::fs::write(&client, client_json5(&format!("tcp/127.0.0.1:{port}"))).expect("write");
    let session = zenoh::open(hri_bus::config::loopback_peer(Some(port), &[]).expect("config")).await.expect("session");
    let out = dir.path().join("term.mcap");
    let mut rec = Command::new(HRI)
        .args(["record", "--robot", robot.as_str(), "--out"])
        .arg(&out)
        .arg("--zenoh")
        .arg(&client)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn hri record");
    assert!(matched(&session, keys::say(&robot).key(), Duration::from_secs(30)).await, "hri record never subscribed");
    let sent = says(&robot, 0, 40);
    for (k, b) in &sent {
        session.put(k.clone(), b.clone()).congestion_control(CongestionControl::Block).await.expect("put");
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    let term = Command::new("kill").args(["-TERM", &rec.id().to_string()]).status().expect("kill -TERM");
    assert!(term.success());
    let status = rec.wait().expect("wait");
    assert!(status.success(), "hri record exits cleanly on SIGTERM: {status:?}");
    let got = hri_record::read_all(&out).expect("read");
    assert_eq!(got.truncated, None, "the file is whole");
    let got: Vec<(String, Vec<u8>)> = got.messages.into_iter().map(|m| (m.key, m.data)).collect();
    assert_eq!(got, sent);
    if let Some(py) = python_reads(&out) {
        assert_eq!(py.expect("Python reads the SIGTERM'd file"), as_hex(&sent));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_recorder_keeps_its_flushed_chunks_and_replay_sends_them_back() {
    let dir = tempfile::tempdir().expect("dir");
    let robot = RobotId::new("rk1").expect("robot");
    let port = hri_bus::config::free_tcp_port().expect("port");
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let client = dir.path().join("client.json5");
    std::fs::write(&client, client_json5(&endpoint)).expect("write");
    let bus_cfg = hri_bus::config::loopback_peer(Some(port), &[]).expect("config");
    let session = zenoh::open(bus_cfg).await.expect("session");
    let out = dir.path().join("killed.mcap");

    let mut rec = Command::new(HRI)
        .args(["record", "--flush-ms", "100", "--robot", robot.as_str(), "--out"])
        .arg(&out)
        .arg("--zenoh")
        .arg(&client)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn hri record");
    assert!(matched(&session, keys::say(&robot).key(), Duration::from_secs(30)).await, "hri record never subscribed");
    let before = says(&robot, 0, 50);
    for (k, b) in &before {
        session.put(k.clone(), b.clone()).congestion_control(CongestionControl::Block).priority(Priority::Data).await.expect("put");
    }
    tokio::time::sleep(Duration::from_millis(1500)).await;
    for (k, b) in says(&robot, 50, 5) {
        session.put(k, b).congestion_control(CongestionControl::Block).await.expect("put");
    }
    rec.kill().expect("SIGKILL");
    let _ = rec.wait();

    let got = hri_record::read_all(&out).expect("a killed recording still opens");
    assert!(got.messages.len() >= before.len(), "{} of {} messages survived the kill", got.messages.len(), before.len());
    let first: Vec<(String, Vec<u8>)> = got.messages.iter().take(before.len()).map(|m| (m.key.clone(), m.data.clone())).collect();
    assert_eq!(first, before);

    // The Python reader wants a summary and footer; `hri record recover` writes them.
    let recovered = dir.path().join("recovered.mcap");
    let r = Command::new(HRI).args(["record", "recover"]).arg(&out).arg(&recovered).output().expect("hri record recover");
    assert!(r.status.success(), "hri record recover failed: {}", String::from_utf8_lossy(&r.stderr));
    let whole = hri_record::read_all(&recovered).expect("read the recovered file");
    assert_eq!((whole.truncated, whole.messages.len()), (None, got.messages.len()));
    if let Some(py) = python_reads(&recovered) {
        let all: Vec<(String, Vec<u8>)> = got.messages.iter().map(|m| (m.key.clone(), m.data.clone())).collect();
        assert_eq!(py.expect("Python reads the recovered file"), as_hex(&all));
    }
    let bad = Command::new(HRI).args(["record", "recover"]).arg(&client).arg(dir.path().join("x.mcap")).output().expect("hri record recover");
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("not an MCAP file"), "{}", String::from_utf8_lossy(&bad.stderr));

    // `hri replay --fast` puts the same bytes back on the bus.
    let (tx, rx) = std::sync::mpsc::channel::<Vec<u8>>();
    let _sub = session
        .declare_subscriber(keys::say(&robot).key().to_owned())
        .callback(move |s| {
            let _ = tx.send(s.payload().to_bytes().into_owned());
        })
        .await
        .expect("subscribe");
    let status = tokio::task::spawn_blocking({
        let (out, client) = (out.clone(), client.clone());
        move || Command::new(HRI).args(["replay", "--fast", "--start-delay-ms", "1500"]).arg(&out).arg("--zenoh").arg(&client).output().expect("hri replay")
    })
    .await
    .expect("join");
    assert!(status.status.success(), "hri replay failed: {}", String::from_utf8_lossy(&status.stderr));
    let mut back = Vec::new();
    while let Ok(b) = rx.recv_timeout(Duration::from_secs(5)) {
        back.push(b);
        if back.len() == got.messages.len() {
            break;
        }
    }
    let want: Vec<Vec<u8>> = got.messages.iter().map(|m| m.data.clone()).collect();
    assert_eq!(back, want);
}
