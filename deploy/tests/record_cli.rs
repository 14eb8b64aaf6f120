//! `hri record` killed with SIGKILL leaves a file readable up to its last flushed chunk, and
//! `hri replay` republishes it byte for byte.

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
