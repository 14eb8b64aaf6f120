//! Inference time of one 400x400 frame with 200 proposals at 2 CPU threads: the compact
//! config (target: median under 40 ms) and the VGG-16 config (reported beside it).
//! Uses the shipped compact checkpoint when present, random weights otherwise (the cost does
//! not depend on the weights once 200 proposals survive NMS, which is printed).
//! Run with OMP_WAIT_POLICY=PASSIVE on a shared machine: spinning OpenMP threads are 10x slower.
//! HRI_BENCH_BASELINE=FILE also times another checkpoint ("compact_baseline") in the same run,
//! for a like-for-like comparison on a noisy machine; HRI_BENCH_SKIP_VGG=1 skips the VGG-16 config.

use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion};
use hri_models::checkpoint::ClassEntry;
use hri_models::config::ModelConfig;
use hri_models::{Detector, DetectorNet, RgbImage};
use tch::Device;

fn frame() -> RgbImage {
    let mut img = RgbImage::filled(400, 400, [120, 110, 100]);
    for i in 0..400u32 {
        for j in 0..400u32 {
            let v = ((i * 7 + j * 13) % 251) as u8;
            img.put(i, j, [v, v.wrapping_mul(3), 255 - v]);
        }
    }
    img
}

fn random_detector(cfg: &ModelConfig) -> Detector {
    tch::manual_seed(0);
    let classes: Vec<ClassEntry> = (1..=23).map(|i| ClassEntry { id: i, name: format!("class{i}") }).collect();
    let net = DetectorNet::new(cfg, classes.len(), Device::Cpu).expect("network");
    Detector::from_net(net, classes).expect("detector")
}

fn bench(c: &mut Criterion) {
    tch::set_num_threads(2);
    let img = frame();
    let shipped = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("weights/compact.safetensors");
    let compact = if shipped.is_file() {
        Detector::load(&shipped, Device::Cpu).expect("shipped checkpoint")
    } else {
        random_detector(&ModelConfig::compact())
    };
    let (raw, _, _) = compact.raw(&img).expect("forward");
    eprintln!("compact: {} proposals ({})", raw.proposals.len(), if shipped.is_file() { "shipped weights" } else { "random weights" });
    let mut g = c.benchmark_group("detect_400x400_200_proposals_2_threads");
    g.sample_size(30);
    g.bench_function("compact", |b| b.iter(|| compact.detect(&img).expect("detect")));
    if let Some(base) = std::env::var_os("HRI_BENCH_BASELINE") {
        let baseline = Detector::load(&PathBuf::from(base), Device::Cpu).expect("baseline checkpoint");
        let (raw, _, _) = baseline.raw(&img).expect("forward");
        eprintln!("compact_baseline: {} proposals", raw.proposals.len());
        g.bench_function("compact_baseline", |b| b.iter(|| baseline.detect(&img).expect("detect")));
    }
    if std::env::var_os("HRI_BENCH_SKIP_VGG").is_some() {
        g.finish();
        return;
    }
    let vgg = random_detector(&ModelConfig::vgg16());
    let (raw, _, _) = vgg.raw(&img).expect("forward");
    eprintln!("vgg16: {} proposals (random weights)", raw.proposals.len());
    g.sample_size(10);
    g.bench_function("vgg16", |b| b.iter(|| vgg.detect(&img).expect("detect")));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
