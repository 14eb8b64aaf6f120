//! Renderer regression and profiling helper:
//! `cargo run -p hri-sim --example render_check -- dump DIR` writes raw RGB, depth and masks of a
//! fixed set of frames (12-object scenes, Kinect and eye-in-hand views, helix views);
//! `... -- compare DIR` renders them again and prints the per-channel RGB difference (max, mean,
//! pixels that differ), the depth difference and mask/box mismatches;
//! `... -- loop N` renders the 12-object 400x400 bench scene N times (for callgrind/perf).
use hri_sim::dataset::{self, DatasetConfig, Views};
use hri_sim::{Camera, ClassSet, Frame, Intrinsics, Renderer, World, WorldConfig};
use std::path::Path;

fn bench_scene() -> Option<World> {
    let cfg = WorldConfig { classes: ClassSet::All, min_objects: 12, max_objects: 12, robot_base: true };
    (0..100u64).map(|s| World::random(s, &cfg)).find_map(|w| w.ok().filter(|w| w.objects.len() == 12))
}

/// The frames compared: random cluttered scenes from the fixed camera at two sizes, and
/// dataset helix (eye-in-hand) views.
fn cases() -> Vec<(String, World, Camera)> {
    let mut out = Vec::new();
    let cfg = WorldConfig { classes: ClassSet::All, min_objects: 1, max_objects: 12, robot_base: true };
    for seed in 0..12u64 {
        if let Ok(w) = World::random(seed, &cfg) {
            let k = if seed % 3 == 0 { Intrinsics::KINECT_V1 } else { Intrinsics::square(400) };
            out.push((format!("scene{seed}"), w, Camera::fixed(k)));
        }
    }
    for views in [Views::Scene, Views::Helix] {
        let cfg = DatasetConfig { out: ".".into(), images: 12, seed: 5, classes: ClassSet::All, size: 400, views };
        for i in 0..12 {
            if let Ok((w, c)) = dataset::view(&cfg, i) {
                out.push((format!("{views:?}{i}"), w, c));
            }
        }
    }
    out
}

fn boxes(f: &Frame) -> String {
    f.all_visible.iter().map(|o| format!("{} {:?} {:.6}\n", o.instance_id, o.bbox, o.visible_fraction)).collect()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let r = Renderer::default();
    match args.first().map(String::as_str) {
        Some("loop") => {
            let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(10);
            let Some(w) = bench_scene() else { return eprintln!("no 12-object scene") };
            let cam = Camera::fixed(Intrinsics::square(400));
            let mut sum = 0u64;
            for _ in 0..n {
                let f = r.render(&w, &cam);
                sum = sum.wrapping_add(f.image.rgb.iter().map(|&b| b as u64).sum::<u64>());
            }
            println!("rendered {n} frames, checksum {sum}");
        }
        Some("dump") => {
            let dir = Path::new(args.get(1).map(String::as_str).unwrap_or("render_ref"));
            if let Err(e) = std::fs::create_dir_all(dir) {
                return eprintln!("{e}");
            }
            for (name, w, c) in cases() {
                let f = r.render(&w, &c);
                let depth: Vec<u8> = f.image.depth.iter().flat_map(|d| d.to_le_bytes()).collect();
                let mask: Vec<u8> = f.instance_mask.iter().flat_map(|d| d.to_le_bytes()).collect();
                let res = std::fs::write(dir.join(format!("{name}.rgb")), &f.image.rgb)
                    .and_then(|_| std::fs::write(dir.join(format!("{name}.depth")), depth))
                    .and_then(|_| std::fs::write(dir.join(format!("{name}.mask")), mask))
                    .and_then(|_| std::fs::write(dir.join(format!("{name}.boxes")), boxes(&f)));
                if let Err(e) = res {
                    return eprintln!("{name}: {e}");
                }
            }
            println!("dumped to {}", dir.display());
        }
        Some("compare") => {
            let dir = Path::new(args.get(1).map(String::as_str).unwrap_or("render_ref"));
            let (mut max, mut sum, mut n, mut differ, mut dmax, mut mask_bad, mut box_bad) = (0u8, 0u64, 0u64, 0u64, 0f32, 0u64, 0);
            for (name, w, c) in cases() {
                let f = r.render(&w, &c);
                let read = |ext: &str| std::fs::read(dir.join(format!("{name}.{ext}")));
                let (Ok(rgb), Ok(depth), Ok(mask), Ok(bx)) = (read("rgb"), read("depth"), read("mask"), read("boxes")) else {
                    return eprintln!("{name}: reference missing");
                };
                let mut frame_max = 0u8;
                for (px_new, px_old) in f.image.rgb.chunks(3).zip(rgb.chunks(3)) {
                    let d = px_new.iter().zip(px_old).map(|(a, b)| a.abs_diff(*b)).max().unwrap_or(0);
                    differ += u64::from(d > 0);
                    frame_max = frame_max.max(d);
                }
                for (a, b) in f.image.rgb.iter().zip(&rgb) {
                    sum += u64::from(a.abs_diff(*b));
                    n += 1;
                }
                for (a, b) in f.image.depth.iter().zip(depth.chunks(4)) {
                    let b = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                    dmax = dmax.max((a - b).abs());
                }
                for (a, b) in f.instance_mask.iter().zip(mask.chunks(2)) {
                    mask_bad += u64::from(*a != u16::from_le_bytes([b[0], b[1]]));
                }
                box_bad += usize::from(boxes(&f).as_bytes() != bx.as_slice());
                max = max.max(frame_max);
                if frame_max > 0 {
                    println!("{name}: max RGB diff {frame_max}");
                }
            }
            println!(
                "RGB: max diff {max}, mean abs diff {:.5} levels, {differ} pixels differ; depth max diff {dmax:e} m; mask pixels differ {mask_bad}; frames with different boxes {box_bad}",
                sum as f64 / n.max(1) as f64
            );
        }
        _ => eprintln!("usage: render_check dump DIR | compare DIR | loop N"),
    }
}
