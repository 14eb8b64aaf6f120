//! From receipt of a teach request with 40 crops to the ModelUpdate published, through the
//! actor over real Zenoh (loopback), with the compact model on 2 libtorch threads.
//! Checkpoint: `HRI_CHECKPOINT` (default models/weights/compact.safetensors); base bank from
//! `HRI_BASE_DATASET` (default data/train). Criterion writes the figures under
//! target/criterion/teach_40_crops.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use hri_bus::{config as buscfg, Bus, MockPeer};
use hri_learner::{LearnerActor, LearnerArgs, LearnerConfig};
use hri_protocol::{keys, BBox, ImageCrop, RobotId, TeachReply, TeachRequest};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use ractor::Actor;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn request(id: u64, rng: &mut ChaCha8Rng) -> TeachRequest {
    let base: [u8; 3] = [rng.gen(), rng.gen(), rng.gen()];
    let crops = (0..40)
        .map(|i| {
            // As the detector's collection cuts them: the longer side is its crop_size (128).
            let short = rng.gen_range(90..=128u32);
            let (w, h) = if i % 2 == 0 { (128, short) } else { (short, 128) };
            let rgb = (0..w * h * 3).map(|k| base[(k % 3) as usize].wrapping_add(rng.gen_range(0..40))).collect();
            ImageCrop { width: w, height: h, rgb, frame_id: i, bbox: BBox::from_xywh(10.0, 10.0, w as f32, h as f32), object: None }
        })
        .collect();
    TeachRequest { request_id: id, label: format!("bench class {id}"), correction_of: None, crops, scene: None, scene_proposals: Vec::new(), words: String::new() }
}

fn bench(c: &mut Criterion) {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime");
    let checkpoint = std::env::var_os("HRI_CHECKPOINT").map(PathBuf::from).unwrap_or_else(|| root().join("models/weights/compact.safetensors"));
    let dataset = std::env::var_os("HRI_BASE_DATASET").map(PathBuf::from).unwrap_or_else(|| root().join("data/train"));
    let dir = tempfile::tempdir().expect("tmp");
    let cfg = LearnerConfig {
        data_dir: dir.path().to_path_buf(),
        checkpoint,
        base_dataset: dataset.is_dir().then_some(dataset),
        threads: 2,
        queue_capacity: 64,
        ..LearnerConfig::default()
    };
    let (bus, mock, actor) = rt.block_on(async {
        let robot = RobotId::new("bench").expect("robot");
        let port = buscfg::free_tcp_port().expect("port");
        let bus = Bus::open(buscfg::loopback_peer(Some(port), &[]).expect("config"), robot.clone()).await.expect("bus");
        let mock = MockPeer::connect_loopback(port, robot).await.expect("mock");
        let (actor, _) = Actor::spawn(None, LearnerActor, LearnerArgs::new(bus.clone(), cfg)).await.expect("spawn learner");
        mock.node().wait_for_service(&keys::teach(bus.robot()), Duration::from_secs(120)).await.expect("teach served");
        (bus, mock, actor)
    });
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut next_id = 1u64;
    let mut g = c.benchmark_group("teach_40_crops");
    g.sample_size(10).measurement_time(Duration::from_secs(20)).warm_up_time(Duration::from_secs(1));
    g.bench_function("request_to_model_update", |b| {
        b.iter_custom(|iters| {
            rt.block_on(async {
                let mut total = Duration::ZERO;
                let mut models = mock.expect(&keys::model_update(bus.robot())).await.expect("expect");
                for _ in 0..iters {
                    let req = request(next_id, &mut rng);
                    let label = req.label.clone();
                    next_id += 1;
                    let t = Instant::now();
                    let reply = mock.query(&keys::teach(bus.robot()), &req, Duration::from_secs(10)).await.expect("reply");
                    assert!(matches!(reply, TeachReply::Accepted { .. }), "{reply:?}");
                    models
                        .next_matching(Duration::from_secs(30), |m| m.classes.last().is_some_and(|c| c.name == label))
                        .await
                        .expect("model update");
                    total += t.elapsed();
                }
                total
            })
        })
    });
    g.finish();
    actor.stop(None);
}

criterion_group!(benches, bench);
criterion_main!(benches);
