//! Detector actor end to end: a 640x480 Kinect frame published by a peer over loopback Zenoh
//! until its `Detections` arrive back at that peer (decode, hand-over to the inference thread,
//! resize, network, centroids, publish). The compact model (shipped weights when present,
//! random otherwise) at 2 threads gives the real figure; the tiny model gives the floor that
//! the bus and actor add. Figures go to `target/criterion` and `benches/RESULTS.md`.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use hri_bus::mock::Expect;
use hri_bus::{config, Bus, MockPeer, Publisher};
use hri_detector::{fixtures, DetectorActor, DetectorArgs, DetectorConfig, DetectorMsg};
use hri_protocol::{keys, CameraFrame, CameraId, Detections, RobotId};
use hri_sim::{Renderer, World, WorldConfig};
use ractor::{Actor, ActorRef};
use tokio::runtime::Runtime;

struct Rig {
    _mock: MockPeer,
    frames: Publisher<CameraFrame>,
    out: Expect<Detections>,
    frame: CameraFrame,
    next: u64,
    actor: ActorRef<DetectorMsg>,
    _bus: Bus,
}

impl Rig {
    async fn new(robot: &str, checkpoint: PathBuf, frame: CameraFrame) -> Rig {
        let robot = RobotId::new(robot).expect("robot");
        let port = config::free_tcp_port().expect("port");
        let bus = Bus::open(config::loopback_peer(Some(port), &[]).expect("config"), robot.clone()).await.expect("bus");
        let mock = MockPeer::connect_loopback(port, robot.clone()).await.expect("mock");
        let cfg = DetectorConfig { checkpoint, use_cuda: false, threads: 2, ..DetectorConfig::default() };
        let (actor, _) = Actor::spawn(None, DetectorActor, DetectorArgs { bus: bus.clone(), cfg }).await.expect("actor");
        let out = mock.expect(&keys::detections(&robot)).await.expect("expect");
        let frames = mock.node().publisher(&keys::camera_frame(&robot, CameraId::Kinect)).await.expect("publisher");
        assert!(frames.wait_matched(Duration::from_secs(5)).await.expect("matching"), "the detector subscribes");
        let mut rig = Rig { _mock: mock, frames, out, frame, next: 0, actor, _bus: bus };
        for _ in 0..3 {
            rig.round_trip().await;
        }
        rig
    }

    /// One frame out, its detections back.
    async fn round_trip(&mut self) -> Duration {
        self.next += 1;
        let f = CameraFrame { frame_id: self.next, ..self.frame.clone() };
        let start = Instant::now();
        self.frames.publish(&f).await.expect("publish");
        let id = self.next;
        self.out.next_matching(Duration::from_secs(10), |d| d.frame_id == id).await.expect("detections");
        start.elapsed()
    }
}

fn kinect_frame() -> CameraFrame {
    let world = World::random(1, &WorldConfig { min_objects: 6, max_objects: 6, ..Default::default() }).expect("world");
    let cam = hri_sim::Camera::kinect();
    let f = Renderer::default().render(&world, &cam);
    hri_sim::wire::to_camera_frame(CameraId::Kinect, 0, 0, &cam, &f.image)
}

fn quantiles(mut v: Vec<Duration>) -> (f64, f64) {
    v.sort();
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    (ms(v[v.len() / 2]), ms(v[(v.len() * 9 / 10).min(v.len() - 1)]))
}

fn bench(c: &mut Criterion) {
    let rt = Runtime::new().expect("runtime");
    let dir = tempfile::tempdir().expect("tempdir");
    let shipped = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..").join(hri_detector::DEFAULT_CHECKPOINT);
    let (compact, which) = if shipped.is_file() {
        (shipped, "shipped compact checkpoint")
    } else {
        let d = dir.path().join("compact");
        std::fs::create_dir_all(&d).expect("dir");
        (fixtures::random_checkpoint(&d, &hri_models::ModelConfig::compact(), 23, 0).expect("compact"), "compact config, random weights")
    };
    let d = dir.path().join("tiny");
    std::fs::create_dir_all(&d).expect("dir");
    let tiny = fixtures::random_checkpoint(&d, &fixtures::tiny_config(), 2, 0).expect("tiny");
    let frame = kinect_frame();

    let mut rows = Vec::new();
    let mut g = c.benchmark_group("detector_frame_to_detections_640x480");
    g.sample_size(20);
    for (name, ckpt) in [("compact", compact), ("tiny", tiny)] {
        let mut rig = rt.block_on(Rig::new(&format!("bench-{name}"), ckpt, frame.clone()));
        g.bench_function(name, |b| {
            b.iter_custom(|iters| {
                rt.block_on(async {
                    let mut t = Duration::ZERO;
                    for _ in 0..iters {
                        t += rig.round_trip().await;
                    }
                    t
                })
            })
        });
        let samples: Vec<Duration> = rt.block_on(async {
            let mut v = Vec::new();
            for _ in 0..40 {
                v.push(rig.round_trip().await);
            }
            v
        });
        let (p50, p90) = quantiles(samples);
        let s: hri_detector::StatsSnapshot = rt.block_on(async { ractor::call!(rig.actor, DetectorMsg::Stats).expect("stats") });
        let infer = s.inference_us as f64 / s.frames_processed.max(1) as f64 / 1e3;
        rows.push(format!("| {name} | {p50:.1} ms | {p90:.1} ms | {infer:.1} ms | {} | {} |", s.frames_processed, s.frames_dropped));
        rig.actor.stop(None);
    }
    g.finish();

    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let text = format!(
        "# hri-detector end-to-end latency\n\n\
         A 640x480 Kinect frame (hri-sim scene, seed 1, with depth) published by a MockPeer over loopback\n\
         Zenoh until its `Detections` (with centroids) arrive back; one frame in flight at a time;\n\
         libtorch at 2 threads on the CPU. compact: {which}; tiny: 64x64 random model (bus + actor\n\
         overhead floor). 40 round trips each after criterion's run.\n\
         Load average during the run (other agents share the 2 cores): {}\n\n\
         | model | median | p90 | mean inference + centroids (worker) | frames processed | frames dropped |\n\
         |---|---|---|---|---|---|\n{}\n",
        load.trim(),
        rows.join("\n")
    );
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/RESULTS.md");
    if let Err(e) = std::fs::write(path, text) {
        eprintln!("could not write {path}: {e}");
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
