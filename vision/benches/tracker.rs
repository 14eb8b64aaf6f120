//! Collection tracker time per frame at 400x400 on a rendered helix, with and without depth,
//! and centroid time per box. Figures go to `target/criterion` and `benches/RESULTS.md`.

use criterion::{criterion_group, criterion_main, Criterion};
use hri_protocol::{CameraFrame, CameraId};
use hri_sim::dataset::{helix_world, HELIX};
use hri_sim::{helix_views, Camera, Renderer};
use hri_protocol::BBox;
use hri_vision::{centroid, CentroidConfig, CollectionTracker, TrackerConfig};
use std::hint::black_box;
use std::time::Instant;

fn frames(size: u32, n: usize) -> (Vec<CameraFrame>, Vec<BBox<f64>>) {
    let world = helix_world(3, hri_sim::ClassSet::Novel).expect("world");
    let center = world.objects[0].center();
    let k = hri_sim::Intrinsics::square(size);
    let renderer = Renderer::default();
    let mut out = Vec::new();
    let mut gt = Vec::new();
    for (i, pose) in helix_views(&center, HELIX.0, HELIX.1, HELIX.2, n).into_iter().enumerate() {
        let f = renderer.render(&world, &Camera { intrinsics: k, pose });
        let o = f.all_visible.iter().find(|o| o.instance_id == 1).expect("target visible");
        gt.push(o.bbox);
        out.push(hri_sim::wire::to_camera_frame(CameraId::EyeInHand, i as u64, 0, &Camera { intrinsics: k, pose }, &f.image));
    }
    (out, gt)
}

fn per_frame(frames: &[CameraFrame], gt: &[BBox<f64>], depth: bool) -> f64 {
    let stripped: Vec<CameraFrame> =
        frames.iter().map(|f| if depth { f.clone() } else { CameraFrame { depth_mm: Vec::new(), ..f.clone() } }).collect();
    let mut t = CollectionTracker::new(TrackerConfig::default()).expect("tracker");
    t.init_box(&stripped[0], gt[0], None).expect("init");
    let start = Instant::now();
    let mut n = 0;
    for _ in 0..5 {
        for f in &stripped[1..] {
            black_box(t.step(f).expect("step"));
            n += 1;
        }
    }
    start.elapsed().as_secs_f64() / n as f64
}

fn bench(c: &mut Criterion) {
    let (frames, gt) = frames(400, 24);
    let mut g = c.benchmark_group("tracker_400x400");
    g.sample_size(20);
    for depth in [false, true] {
        let name = if depth { "step_rgbd" } else { "step_rgb" };
        let input: Vec<CameraFrame> =
            frames.iter().map(|f| if depth { f.clone() } else { CameraFrame { depth_mm: Vec::new(), ..f.clone() } }).collect();
        g.bench_function(name, |b| {
            let mut t = CollectionTracker::new(TrackerConfig::default()).expect("tracker");
            t.init_box(&input[0], gt[0], None).expect("init");
            let mut i = 1;
            b.iter(|| {
                let r = t.step(&input[i]).expect("step");
                i = if i + 1 == input.len() { 1 } else { i + 1 };
                black_box(r)
            })
        });
    }
    g.bench_function("centroid", |b| {
        let cfg = CentroidConfig::default();
        b.iter(|| black_box(centroid(&frames[0], &gt[0].to_f32(), &cfg)))
    });
    g.finish();

    let rgb = per_frame(&frames, &gt, false);
    let rgbd = per_frame(&frames, &gt, true);
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let text = format!(
        "# hri-vision tracker benchmark\n\nOne thread; 400x400 eye-in-hand helix frames (hri-sim, novel class, seed 3).\n\
         Load average during the run (other agents share the 2 cores): {}\n\n| figure | value |\n|---|---|\n\
         | tracker step, RGB only | {:.2} ms ({:.0} frames/s) |\n| tracker step, RGB-D (depth box, occlusion check) | {:.2} ms ({:.0} frames/s) |\n",
        load.trim(),
        rgb * 1e3,
        1.0 / rgb,
        rgbd * 1e3,
        1.0 / rgbd
    );
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/RESULTS.md");
    if let Err(e) = std::fs::write(path, text) {
        eprintln!("could not write {path}: {e}");
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
