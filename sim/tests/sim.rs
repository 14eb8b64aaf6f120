//! Done-when checks of the simulator: determinism, boxes vs masks, depth on surfaces,
//! COCO round trip, helix views.

use hri_sim::camera::{helix_views, Camera, Intrinsics};
use hri_protocol::BBox;
use hri_coco::{CocoDataset, Segmentation};
use hri_sim::dataset::{self, DatasetConfig, Views};
use hri_sim::render::{Frame, Renderer};
use hri_sim::world::{ClassSet, World, WorldConfig};
use nalgebra::Point3;
use std::sync::OnceLock;

const SIZE: u32 = 128;

fn close_camera() -> Camera {
    Camera::look_at(Intrinsics::square(SIZE), &Point3::new(1.35, 0.0, 0.55), &Point3::new(0.62, 0.0, 0.0))
}

fn cluttered() -> &'static (World, Frame) {
    static F: OnceLock<(World, Frame)> = OnceLock::new();
    F.get_or_init(|| {
        let cfg = WorldConfig { classes: ClassSet::All, min_objects: 12, max_objects: 12, robot_base: true };
        let w = World::random(11, &cfg).expect("valid config");
        let f = Renderer::default().render(&w, &close_camera());
        (w, f)
    })
}

#[test]
fn same_seed_gives_identical_pixels_and_boxes() {
    let (w, f) = cluttered();
    let cfg = WorldConfig { classes: ClassSet::All, min_objects: 12, max_objects: 12, robot_base: true };
    let w2 = World::random(11, &cfg).expect("valid config");
    let f2 = Renderer::default().render(&w2, &close_camera());
    assert_eq!(w, &w2);
    assert_eq!(f.image.rgb, f2.image.rgb);
    assert_eq!(f.image.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>(), f2.image.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>());
    assert_eq!(f.objects, f2.objects);
    let other = Renderer::default().render(&World::random(12, &cfg).expect("valid"), &close_camera());
    assert_ne!(f.image.rgb, other.image.rgb);
}

#[test]
fn boxes_agree_with_object_masks_and_geometry() {
    let (world, f) = cluttered();
    let cam = close_camera();
    let k = cam.intrinsics;
    assert!(f.objects.len() >= 4, "only {} annotated objects", f.objects.len());
    for o in &f.all_visible {
        let mut n = 0u32;
        let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
        for v in 0..k.height {
            for u in 0..k.width {
                if u32::from(f.instance_mask[(v * k.width + u) as usize]) == o.instance_id {
                    n += 1;
                    (x0, y0, x1, y1) = (x0.min(u), y0.min(v), x1.max(u), y1.max(v));
                }
            }
        }
        assert_eq!(n, o.visible_pixels);
        assert_eq!(o.bbox, BBox::new(x0 as f64, y0 as f64, (x1 + 1) as f64, (y1 + 1) as f64), "{}", o.class_name);
        // the box lies inside the projection of the object's 3D box corners
        let (mut pu0, mut pv0, mut pu1, mut pv1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for i in 0..8 {
            let s = |b: usize| if i & b == 0 { -1.0 } else { 1.0 };
            let c = Point3::new(s(1) * o.half_extents.x, s(2) * o.half_extents.y, s(4) * o.half_extents.z);
            let (u, v, _) = cam.project_world(&(o.pose * c)).expect("in front");
            (pu0, pv0, pu1, pv1) = (pu0.min(u), pv0.min(v), pu1.max(u), pv1.max(v));
        }
        assert!(x0 as f64 >= pu0.floor() - 1.0 && (x1 + 1) as f64 <= pu1.ceil() + 1.0, "{} x", o.class_name);
        assert!(y0 as f64 >= pv0.floor() - 1.0 && (y1 + 1) as f64 <= pv1.ceil() + 1.0, "{} y", o.class_name);
        // occlusion only removes pixels: the mask is inside the object's mask when alone
        let src = &world.objects[(o.instance_id - 1) as usize];
        let mut alone = World::empty(world.seed, false);
        alone.add_object(src.model.clone(), src.pose.translation.x, src.pose.translation.y, src.pose.rotation.euler_angles().2).expect("valid");
        let fa = Renderer::default().render(&alone, &cam);
        for (m, a) in f.instance_mask.iter().zip(&fa.instance_mask) {
            if u32::from(*m) == o.instance_id {
                assert_eq!(*a, 1);
            }
        }
        if o.visible_fraction >= 0.999 {
            assert_eq!(fa.all_visible[0].visible_pixels, o.visible_pixels);
        }
    }
    for o in &f.objects {
        assert!(o.visible_fraction >= 0.2);
    }
    let dropped = f.all_visible.iter().filter(|o| o.visible_fraction < 0.2).count();
    assert_eq!(dropped + f.objects.len(), f.all_visible.len());
}

#[test]
fn back_projected_depth_lands_on_the_surface() {
    let (world, f) = cluttered();
    let cam = close_camera();
    let k = cam.intrinsics;
    let mut checked = 0;
    for v in 0..k.height {
        for u in 0..k.width {
            let i = (v * k.width + u) as usize;
            let d = f.image.depth[i] as f64;
            assert!(d > 0.0);
            let p = cam.pose * k.back_project(u as f64 + 0.5, v as f64 + 0.5, d);
            let id = f.instance_mask[i];
            if id > 0 {
                let o = &world.objects[(id - 1) as usize];
                let s = o.sdf(&p);
                assert!(s.abs() < 0.01, "{} pixel ({u},{v}) off the surface by {s}", o.class_name);
                checked += 1;
            } else if p.x.abs() < 0.3 && (0.2..1.2).contains(&p.x) && p.z > -0.05 && p.y.abs() < 0.7 {
                // table or the robot's base
                let on_table = p.z.abs() < 0.01;
                let on_base = p.x.hypot(p.y) < 0.1;
                assert!(on_table || on_base, "pixel ({u},{v}) at {p:?}");
            }
        }
    }
    assert!(checked > 500);
}

fn tiny_cfg(out: std::path::PathBuf, views: Views, seed: u64) -> DatasetConfig {
    DatasetConfig { out, images: 4, seed, classes: ClassSet::All, size: 64, views }
}

fn files(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for sub in ["images", "depth"] {
        let mut names: Vec<_> = std::fs::read_dir(dir.join(sub)).expect("dir").map(|e| e.expect("entry").path()).collect();
        names.sort();
        for p in names {
            out.push((p.display().to_string().replace(&dir.display().to_string(), ""), std::fs::read(&p).expect("read")));
        }
    }
    for f in ["annotations.json", "cameras.json"] {
        out.push((f.to_string(), std::fs::read(dir.join(f)).expect("read")));
    }
    out
}

#[test]
fn dataset_is_byte_identical_for_a_seed_and_round_trips_through_the_reader() {
    let a = tempfile::tempdir().expect("tmp");
    let b = tempfile::tempdir().expect("tmp");
    let c = tempfile::tempdir().expect("tmp");
    let sa = dataset::generate(&tiny_cfg(a.path().into(), Views::Scene, 5), None).expect("written");
    dataset::generate(&tiny_cfg(b.path().into(), Views::Scene, 5), None).expect("written");
    dataset::generate(&tiny_cfg(c.path().into(), Views::Scene, 6), None).expect("written");
    assert_eq!(files(a.path()), files(b.path()));
    assert_ne!(files(a.path()), files(c.path()));

    let path = a.path().join("annotations.json");
    let ds = CocoDataset::read(&path).expect("valid COCO");
    assert_eq!(ds.images.len(), 4);
    assert_eq!(ds.annotations.len(), sa.annotations);
    assert!(ds.categories.len() >= 30);
    // read -> write gives the same bytes
    let again = a.path().join("again.json");
    ds.write(&again).expect("written");
    assert_eq!(std::fs::read(&path).expect("read"), std::fs::read(&again).expect("read"));
    // each annotation matches its mask, and the depth PNG matches a fresh render
    for ann in &ds.annotations {
        let Some(Segmentation::Rle(r)) = &ann.segmentation else { panic!("RLE expected") };
        let m = r.decode().expect("valid RLE");
        assert_eq!(m.iter().filter(|x| **x).count() as f64, ann.area);
        let w = r.size[1] as usize;
        let xs = m.iter().enumerate().filter(|(_, x)| **x).map(|(i, _)| i % w);
        let x0 = xs.clone().min().expect("nonempty") as f64;
        let x1 = xs.max().expect("nonempty") as f64;
        assert_eq!((ann.bbox[0], ann.bbox[2]), (x0, x1 + 1.0 - x0));
    }
    let cfg = tiny_cfg(a.path().into(), Views::Scene, 5);
    let (world, cam) = dataset::view(&cfg, 0).expect("view");
    let frame = Renderer::default().render(&world, &cam);
    let (w, h, ch, bits, raw) = hri_sim::image_io::read_png(&a.path().join("depth/000001.png")).expect("png");
    assert_eq!((w, h, ch, bits), (64, 64, 1, 16));
    let mm: Vec<u16> = raw.chunks(2).map(|c| u16::from_be_bytes([c[0], c[1]])).collect();
    assert_eq!(mm, frame.image.depth_mm());
    let (_, _, ch, bits, rgb) = hri_sim::image_io::read_png(&a.path().join("images/000001.png")).expect("png");
    assert_eq!((ch, bits), (3, 8));
    assert_eq!(rgb, frame.image.rgb);
}

#[test]
fn bad_dataset_config_is_an_error() {
    let a = tempfile::tempdir().expect("tmp");
    let mut cfg = tiny_cfg(a.path().into(), Views::Scene, 1);
    cfg.images = 0;
    assert!(dataset::generate(&cfg, None).is_err());
    cfg.images = 1;
    cfg.size = 3;
    assert!(dataset::generate(&cfg, None).is_err());
}

#[test]
fn helix_views_keep_the_object_in_the_image() {
    let r = Renderer::default();
    for seed in [1u64, 2, 3] {
        let world = dataset::helix_world(seed, ClassSet::Novel).expect("world");
        let target = &world.objects[0];
        let (rad, pitch, turns) = dataset::HELIX;
        let poses = helix_views(&target.center(), rad, pitch, turns, 12);
        for pose in poses {
            let cam = Camera { intrinsics: Intrinsics::square(96), pose };
            let (u, v, _) = cam.project_world(&target.center()).expect("in front");
            assert!((u - 48.0).abs() < 1e-6 && (v - 48.0).abs() < 1e-6);
            let f = r.render(&world, &cam);
            let gt = f.objects.iter().find(|o| o.instance_id == 1).unwrap_or_else(|| panic!("{} lost", target.class_name));
            let [x, y, w, h] = gt.bbox.to_xywh();
            assert!(x > 0.0 && y > 0.0 && x + w < 96.0 && y + h < 96.0, "{} truncated {:?}", target.class_name, gt.bbox);
            assert!(gt.visible_pixels > 30);
        }
    }
    // the dataset's helix mode uses the same world and poses
    let a = tempfile::tempdir().expect("tmp");
    let s = dataset::generate(&tiny_cfg(a.path().into(), Views::Helix, 2), None).expect("written");
    let ds = CocoDataset::read(&a.path().join("annotations.json")).expect("valid");
    let target_class = dataset::helix_world(2, ClassSet::All).expect("world").objects[0].class_id as u64;
    for im in &ds.images {
        assert!(ds.annotations.iter().any(|an| an.image_id == im.id && an.category_id == target_class));
    }
    assert!(s.annotations >= 4);
}
