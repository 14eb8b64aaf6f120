//! One 400x400 RGB-D frame (480 KB RGB + 320 KB depth) from one session to another over a
//! loopback TCP link: through hri-bus (validate, envelope, bincode, decode, validate) versus
//! raw Zenoh put/subscribe of the same number of bytes, interleaved in one run. The raw path
//! copies the bytes into a fresh payload per put and into one buffer on receipt
//! (`to_bytes()`), as an application sending its own image buffer would.
//! Criterion reports the mean; p50/p99 and the ratio go to
//! `target/bench-results/bus_frame_latency.json`.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use criterion::{criterion_group, Criterion};
use hri_bus::{config, Bus};
use hri_protocol::{codec, keys, CameraFrame, CameraId, Envelope, Intrinsics, Pose, RobotId};

struct Rig {
    rt: tokio::runtime::Runtime,
    hri_pub: hri_bus::Publisher<CameraFrame>,
    raw_pub: zenoh::pubsub::Publisher<'static>,
    hri_rx: mpsc::Receiver<()>,
    raw_rx: mpsc::Receiver<()>,
    frame: CameraFrame,
    raw_payload: Vec<u8>,
    _keep: (Bus, Bus, Vec<hri_bus::Subscription>, zenoh::pubsub::Subscriber<()>),
}

fn frame() -> CameraFrame {
    let intr = Intrinsics { width: 400, height: 400, fx: 525.0, fy: 525.0, cx: 199.5, cy: 199.5 };
    let n = intr.pixels();
    CameraFrame {
        camera: CameraId::Kinect,
        frame_id: 1,
        stamp_ns: 1,
        intrinsics: intr,
        pose: Pose::identity(),
        rgb: (0..n * 3).map(|i| (i * 7 % 251) as u8).collect(),
        depth_mm: (0..n).map(|i| 500 + (i % 3000) as u16).collect(),
    }
}

fn rig() -> Rig {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime");
    let parts = rt.block_on(async {
        let robot = RobotId::new("bench").expect("robot");
        let port = config::free_tcp_port().expect("port");
        let a = Bus::open(config::loopback_peer(Some(port), &[]).expect("cfg"), robot.clone()).await.expect("a");
        let b = Bus::open(config::loopback_peer(None, &[port]).expect("cfg"), robot.clone()).await.expect("b");
        let topic = keys::camera_frame(&robot, CameraId::Kinect);
        let (htx, hri_rx) = mpsc::channel();
        let sub = b.node("bench-sub").expect("node").subscribe_with(&topic, move |_env| htx.send(()).is_ok()).await.expect("sub");
        let hri_pub = a.node("bench-pub").expect("node").publisher(&topic).await.expect("pub");
        assert!(hri_pub.wait_matched(Duration::from_secs(5)).await.expect("match"));

        let raw_key = "hri/bench/raw/frame".to_owned();
        let (rtx, raw_rx) = mpsc::channel();
        let raw_sub = b
            .session()
            .declare_subscriber(raw_key.clone())
            .callback(move |s: zenoh::sample::Sample| {
                let bytes = s.payload().to_bytes();
                if !bytes.is_empty() {
                    let _ = rtx.send(());
                }
            })
            .await
            .expect("raw sub");
        let raw_pub = a
            .session()
            .declare_publisher(raw_key)
            .congestion_control(zenoh::qos::CongestionControl::Drop)
            .priority(zenoh::qos::Priority::DataLow)
            .await
            .expect("raw pub");
        let f = frame();
        let bytes = codec::encode(&Envelope::new("bench-pub", 0, 0, f.clone())).expect("encode");
        println!("frame message: {} bytes", bytes.len());
        let raw_payload = bytes;
        for _ in 0..100 {
            if raw_pub.matching_status().await.expect("status").matching() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        (hri_pub, raw_pub, hri_rx, raw_rx, f, raw_payload, (a, b, vec![sub], raw_sub))
    });
    let (hri_pub, raw_pub, hri_rx, raw_rx, frame, raw_payload, _keep) = parts;
    Rig { rt, hri_pub, raw_pub, hri_rx, raw_rx, frame, raw_payload, _keep }
}

/// A frame not back within this long was dropped (both paths drop frames under congestion).
const DROPPED: Duration = Duration::from_millis(500);

impl Rig {
    /// Latency of one frame, or `None` when it was dropped.
    fn hri_once(&self) -> Option<Duration> {
        let t = Instant::now();
        self.rt.block_on(self.hri_pub.publish(&self.frame)).expect("publish");
        self.hri_rx.recv_timeout(DROPPED).ok().map(|_| t.elapsed())
    }

    fn raw_once(&self) -> Option<Duration> {
        let t = Instant::now();
        self.rt.block_on(async { self.raw_pub.put(self.raw_payload.clone()).await }).expect("put");
        self.raw_rx.recv_timeout(DROPPED).ok().map(|_| t.elapsed())
    }
}

fn percentile(sorted: &[Duration], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i].as_secs_f64() * 1e6
}

fn report(rig: &Rig) {
    let rounds: usize = std::env::var("HRI_BENCH_ROUNDS").ok().and_then(|v| v.parse().ok()).unwrap_or(40);
    let (mut hri, mut raw) = (Vec::new(), Vec::new());
    let (mut hri_dropped, mut raw_dropped) = (0u32, 0u32);
    for _ in 0..20 {
        rig.hri_once();
        rig.raw_once();
    }
    for _ in 0..rounds {
        for _ in 0..25 {
            match rig.hri_once() {
                Some(d) => hri.push(d),
                None => hri_dropped += 1,
            }
        }
        for _ in 0..25 {
            match rig.raw_once() {
                Some(d) => raw.push(d),
                None => raw_dropped += 1,
            }
        }
    }
    hri.sort();
    raw.sort();
    let (h50, h99, r50, r99) = (percentile(&hri, 0.5), percentile(&hri, 0.99), percentile(&raw, 0.5), percentile(&raw, 0.99));
    let json = serde_json::json!({
        "message": "400x400 RGB-D CameraFrame, loopback TCP between two Zenoh sessions in one process",
        "samples": { "hri_bus": hri.len(), "raw_zenoh": raw.len() },
        "dropped": { "hri_bus": hri_dropped, "raw_zenoh": raw_dropped },
        "load_average": std::fs::read_to_string("/proc/loadavg").unwrap_or_default().trim(),
        "hri_bus_us": { "p50": h50, "p99": h99 },
        "raw_zenoh_us": { "p50": r50, "p99": r99 },
        "ratio_p50": h50 / r50,
        "ratio_p99": h99 / r99,
        "overhead_p50_percent": (h50 / r50 - 1.0) * 100.0,
    });
    println!("{}", serde_json::to_string_pretty(&json).expect("json"));
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/bench-results");
    if std::fs::create_dir_all(&dir).is_ok() {
        let _ = std::fs::write(dir.join("bus_frame_latency.json"), serde_json::to_string_pretty(&json).expect("json"));
    }
}

fn bench(c: &mut Criterion) {
    let rig = rig();
    report(&rig);
    let mut g = c.benchmark_group("frame_400x400_rgbd");
    g.bench_function("hri_bus", |b| b.iter_custom(|n| (0..n).map(|_| rig.hri_once().unwrap_or(DROPPED)).sum()));
    g.bench_function("raw_zenoh", |b| b.iter_custom(|n| (0..n).map(|_| rig.raw_once().unwrap_or(DROPPED)).sum()));
    g.finish();
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
