//! Render time of a 400x400 RGB-D frame of a 12-object scene, and dataset throughput.
//! Figures are also written to `sim/benches/RESULTS.md`.

use criterion::{criterion_group, Criterion};
use hri_sim::dataset::{self, DatasetConfig, Views};
use hri_sim::{Camera, ClassSet, Intrinsics, Renderer, World, WorldConfig};
use std::fmt::Write as _;
use std::time::Instant;

fn scene() -> World {
    let cfg = WorldConfig { classes: ClassSet::All, min_objects: 12, max_objects: 12, robot_base: true };
    (0..100u64)
        .map(|s| World::random(s, &cfg))
        .find_map(|w| w.ok().filter(|w| w.objects.len() == 12))
        .expect("a seed with 12 placed objects")
}

fn bench_render(c: &mut Criterion) {
    let world = scene();
    let cam = Camera::fixed(Intrinsics::square(400));
    let r = Renderer::default();
    c.bench_function("render_400x400_12_objects", |b| b.iter(|| r.render(&world, &cam)));
    let kin = Camera::kinect();
    c.bench_function("render_640x480_kinect_12_objects", |b| b.iter(|| r.render(&world, &kin)));
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(40);
    targets = bench_render
}

fn median_ms(f: &mut dyn FnMut(), n: usize) -> f64 {
    let mut t: Vec<f64> = (0..n)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[n / 2]
}

/// Process CPU time (user + system) in ms, from /proc (Linux); None elsewhere.
fn cpu_ms() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    let f: Vec<&str> = s.rsplit(')').next()?.split_whitespace().collect();
    Some((f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?) * 1000.0 / 100.0)
}

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();

    let world = scene();
    let r = Renderer::default();
    let cam = Camera::fixed(Intrinsics::square(400));
    let c0 = cpu_ms();
    let render_400 = median_ms(&mut || drop(r.render(&world, &cam)), 60);
    let cpu_400 = c0.zip(cpu_ms()).map(|(a, b)| (b - a) / 60.0);
    // One thread: the per-thread cost, and what a frame takes when the other core is busy.
    let single = rayon::ThreadPoolBuilder::new().num_threads(1).build().ok().map(|pool| {
        pool.install(|| {
            let c0 = cpu_ms();
            let ms = median_ms(&mut || drop(r.render(&world, &cam)), 30);
            (ms, c0.zip(cpu_ms()).map(|(a, b)| (b - a) / 30.0))
        })
    });
    let kin = Camera::kinect();
    let render_kinect = median_ms(&mut || drop(r.render(&world, &kin)), 30);

    let mut report = String::from("# hri-sim benchmark results\n\n");
    let _ = writeln!(report, "Machine: {} logical cores (rayon threads {}).\n", std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1), rayon::current_num_threads());
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let _ = writeln!(report, "Load average during the run (other agents share the cores): {}\n", load.trim());
    let _ = writeln!(report, "| figure | value |\n|---|---|");
    let _ = writeln!(report, "| render 400x400 RGB-D, 12 objects, median | {render_400:.2} ms |");
    if let Some(c) = cpu_400 {
        let _ = writeln!(report, "| render 400x400, CPU time per frame (all threads) | {c:.1} ms |");
    }
    if let Some((ms, cpu)) = single {
        let _ = writeln!(report, "| render 400x400 on one thread, median | {ms:.2} ms |");
        if let Some(c) = cpu {
            let _ = writeln!(report, "| render 400x400 on one thread, CPU time per frame | {c:.1} ms |");
        }
    }
    let _ = writeln!(report, "| render 640x480 Kinect RGB-D, 12 objects, median | {render_kinect:.2} ms |");
    for views in [Views::Scene, Views::Helix] {
        let dir = match tempfile::tempdir() {
            Ok(d) => d,
            Err(e) => {
                eprintln!("tempdir: {e}");
                return;
            }
        };
        let n = 40;
        let cfg = DatasetConfig { out: dir.path().into(), images: n, seed: 1, classes: ClassSet::All, size: 400, views };
        let s = Instant::now();
        if let Err(e) = dataset::generate(&cfg, None) {
            eprintln!("dataset: {e}");
            return;
        }
        let ips = n as f64 / s.elapsed().as_secs_f64();
        let _ = writeln!(report, "| dataset {views:?} 400x400 (render + PNG RGB + PNG depth + COCO), {n} images | {ips:.1} images/s |");
    }
    print!("{report}");
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/RESULTS.md");
    if let Err(e) = std::fs::write(path, report) {
        eprintln!("writing {path}: {e}");
    }
}
