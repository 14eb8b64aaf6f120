//! Centroids and the collection tracker against the simulator's ground truth.

use std::sync::OnceLock;

use hri_protocol::{BBox, CameraFrame, CameraId};
use hri_sim::dataset::{helix_world, HELIX};
use hri_sim::render::Frame;
use hri_sim::{helix_views, look_at, Camera, ClassSet, Renderer, World, WorldConfig};
use hri_sim::catalog::{build_instance, Part};
use hri_sim::geometry::{Placed, Shape};
use hri_sim::material::Material;
use hri_vision::{centroid, crop, table_blobs, BlobConfig, CentroidConfig, CentroidError, CollectionTracker, TrackState, TrackerConfig};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;

fn camera_frame(f: &Frame, cam: &Camera, id: u64) -> CameraFrame {
    hri_sim::wire::to_camera_frame(CameraId::EyeInHand, id, id, cam, &f.image)
}

/// Kinect views (320x240) of random scenes: (frame, GT objects, world).
fn scenes() -> &'static Vec<(CameraFrame, Frame, World)> {
    static S: OnceLock<Vec<(CameraFrame, Frame, World)>> = OnceLock::new();
    S.get_or_init(|| {
        let k = hri_sim::Intrinsics { width: 320, height: 240, fx: 262.5, fy: 262.5, cx: 160.0, cy: 120.0 };
        let cam = Camera::fixed(k);
        let r = Renderer::default();
        (0..16u64)
            .map(|seed| {
                let world = World::random(seed, &WorldConfig { classes: ClassSet::All, min_objects: 3, max_objects: 8, robot_base: true })
                    .expect("world");
                let f = r.render(&world, &cam);
                (camera_frame(&f, &cam, seed), f, world)
            })
            .collect()
    })
}

fn centroid_errors(holes: bool) -> Vec<(String, f64)> {
    let cfg = CentroidConfig::default();
    let mut out = Vec::new();
    for (cf, f, _) in scenes() {
        let mut cf = cf.clone();
        if holes {
            // Kinect-like dropouts: every third reading missing, in a pattern.
            for (i, d) in cf.depth_mm.iter_mut().enumerate() {
                if (i * 2_654_435_761) % 7 < 3 {
                    *d = 0;
                }
            }
        }
        for o in f.objects.iter().filter(|o| o.visible_fraction > 0.95) {
            let b = o.bbox.to_f32();
            let c = centroid(&cf, &b, &cfg).expect("centroid of a visible object");
            let gt = Point3::from(o.pose.translation.vector);
            let e = c.world - gt;
            if e.norm() > 0.02 && !holes {
                eprintln!("{} err [{:.3} {:.3} {:.3}] half {:?} vis {:.2}", o.class_name, e.x, e.y, e.z, o.half_extents.as_slice(), o.visible_fraction);
            }
            out.push((o.class_name.clone(), e.norm()));
        }
    }
    out
}

fn report(errs: &[(String, f64)]) -> (f64, f64) {
    let within = errs.iter().filter(|e| e.1 <= 0.02).count() as f64 / errs.len() as f64;
    let mut v: Vec<f64> = errs.iter().map(|e| e.1).collect();
    v.sort_by(f64::total_cmp);
    let median = v[v.len() / 2];
    let worst: Vec<_> = {
        let mut e = errs.to_vec();
        e.sort_by(|a, b| b.1.total_cmp(&a.1));
        e.into_iter().take(5).collect()
    };
    eprintln!("centroids: {} objects, {:.1}% within 2 cm, median {:.1} mm, worst {worst:?}", errs.len(), within * 100.0, median * 1e3);
    (within, median)
}

#[test]
/// Measured (fourth session): 71 of 71 within 2 cm, median 5.5 mm, worst 1.95 cm (a bowl).
fn centroid_is_within_2cm_of_the_object_centre_for_unoccluded_objects() {
    let errs = centroid_errors(false);
    assert!(errs.len() >= 30, "only {} unoccluded objects", errs.len());
    let (within, median) = report(&errs);
    assert!(within >= 1.0, "{:.1}% within 2 cm", within * 100.0);
    assert!(median < 0.008);
    assert!(errs.iter().all(|e| e.1 < 0.03), "an error of 3 cm or more");
}

#[test]
/// Measured with 3 of 7 readings dropped: 97.4% within 2 cm, median 8.0 mm, worst 4.5 cm.
fn centroid_survives_depth_holes() {
    let errs = centroid_errors(true);
    let (within, median) = report(&errs);
    assert!(within >= 0.93, "{:.1}% within 2 cm with holes", within * 100.0);
    assert!(median < 0.01);
}

#[test]
fn centroid_reports_holes_and_boxes_off_the_image() {
    let (cf, f, _) = &scenes()[0];
    let o = &f.objects[0];
    let b = o.bbox.to_f32();
    let holes = CameraFrame { depth_mm: vec![0; cf.depth_mm.len()], ..cf.clone() };
    assert!(matches!(centroid(&holes, &b, &CentroidConfig::default()), Err(CentroidError::TooFewValid { .. })));
    let off = BBox::from_xywh(400.0, 10.0, 20.0, 20.0);
    assert!(matches!(centroid(cf, &off, &CentroidConfig::default()), Err(CentroidError::OutsideImage(..))));
}

const SIZE: u32 = 200;
const VIEWS: usize = 30;

/// Helix sequences (eye-in-hand, 200x200) around novel-class objects: frames, GT boxes of
/// the target (None when not visible), object centre, class.
struct Seq {
    frames: Vec<CameraFrame>,
    gt: Vec<Option<BBox<f64>>>,
    center: Point3<f64>,
    class: String,
    world: World,
}

fn helix_seq(seed: u64) -> Seq {
    let world = helix_world(seed, ClassSet::Novel).expect("world");
    let center = world.objects[0].center();
    let k = hri_sim::Intrinsics::square(SIZE);
    let r = Renderer::default();
    let mut frames = Vec::new();
    let mut gt = Vec::new();
    for (i, pose) in helix_views(&center, HELIX.0, HELIX.1, HELIX.2, VIEWS).into_iter().enumerate() {
        let cam = Camera { intrinsics: k, pose };
        let f = r.render(&world, &cam);
        gt.push(f.all_visible.iter().find(|o| o.instance_id == 1).map(|o| o.bbox));
        frames.push(camera_frame(&f, &cam, i as u64));
    }
    Seq { frames, gt, center, class: world.objects[0].class_name.clone(), world }
}

fn sequences() -> &'static Vec<Seq> {
    static S: OnceLock<Vec<Seq>> = OnceLock::new();
    S.get_or_init(|| {
        let mut seen = std::collections::BTreeSet::new();
        let mut out = Vec::new();
        for seed in 0..200u64 {
            let w = helix_world(seed, ClassSet::Novel).expect("world");
            if seen.insert(w.objects[0].class_id) {
                out.push(helix_seq(seed));
            }
            if out.len() == 6 {
                break;
            }
        }
        out
    })
}

/// The target centre as the Kinect centroid would give it: off by a centimetre or so.
fn noisy_target(c: &Point3<f64>) -> Point3<f64> {
    c + Vector3::new(0.008, -0.006, 0.005)
}

#[test]
fn tracker_follows_novel_objects_along_the_helix() {
    let mut ok = 0;
    let mut total = 0;
    for s in sequences() {
        let mut t = CollectionTracker::new(TrackerConfig::default()).expect("tracker");
        let first = t.init_whole_image(&s.frames[0], Some(noisy_target(&s.center))).expect("init");
        let mut steps = vec![first];
        for f in &s.frames[1..] {
            steps.push(t.step(f).expect("step"));
        }
        let mut seq_ok = 0;
        for (st, gt) in steps.iter().zip(&s.gt) {
            let (Some(r), Some(g)) = (st.rect, gt) else { continue };
            if r.iou(g) > 0.5 {
                seq_ok += 1;
            } else if std::env::var("TRACK_DEBUG").is_ok() {
                eprintln!("{} {:?} rect {:?} gt {:?}", s.class, st.state, r, g);
            }
        }
        eprintln!("{}: {seq_ok}/{} frames IoU > 0.5; states {:?}", s.class, steps.len(), steps.iter().map(|s| s.state).collect::<Vec<_>>());
        ok += seq_ok;
        total += steps.len();
    }
    let rate = ok as f64 / total as f64;
    eprintln!("tracker success rate {rate:.3} over {total} frames");
    assert!(rate >= 0.9, "success rate {rate:.3}");
}

/// Without depth the known target and camera poses place the box and the object's colour
/// against the table gives its extent. Measured: 173 boxes over 174 frames, 163 with IoU > 0.3
/// (133 over 0.5); on six other novel-class sequences (seeds 200..400, not tuned on) 139 of
/// 174 over 0.3, 116 over 0.5. The 0.9 at IoU 0.5 holds with depth only.
#[test]
fn tracker_without_depth_keeps_the_object_from_the_known_target() {
    let (mut reported, mut right, mut total) = (0, 0, 0);
    for s in sequences() {
        let frames: Vec<CameraFrame> = s.frames.iter().map(|f| CameraFrame { depth_mm: Vec::new(), ..f.clone() }).collect();
        let mut t = CollectionTracker::new(TrackerConfig::default()).expect("tracker");
        let g0 = s.gt[0].expect("visible at the start");
        t.init_box(&frames[0], g0, Some(noisy_target(&s.center))).expect("init");
        for (f, g) in frames[1..].iter().zip(&s.gt[1..]) {
            let st = t.step(f).expect("step");
            total += 1;
            if let (Some(r), Some(g)) = (st.rect, g) {
                reported += 1;
                right += usize::from(r.iou(g) > 0.3);
            }
        }
    }
    eprintln!("RGB-only: {reported} boxes reported over {total} frames, {right} with IoU > 0.3");
    assert!(reported as f64 >= 0.9 * total as f64, "only {reported} of {total} frames have a box");
    assert!(right as f64 >= 0.85 * reported as f64, "{right} of {reported} reported boxes right");
}

#[test]
fn tracker_detects_failure_out_of_view_and_under_occlusion_then_reacquires() {
    let s = &sequences()[0];
    let k = hri_sim::Intrinsics::square(SIZE);
    let r = Renderer::default();
    let mut frames = s.frames.clone();
    // Views 8..11: the camera looks 0.5 m away from the object.
    for (i, fr) in frames.iter_mut().enumerate().take(11).skip(8) {
        let eye = Point3::from(fr.pose.translation.vector);
        let pose: Isometry3<f64> = look_at(&eye, &(s.center + Vector3::new(0.0, 0.0, 1.0) + (eye - s.center) * 2.0));
        let cam = Camera { intrinsics: k, pose };
        let f = r.render(&s.world, &cam);
        assert!(f.all_visible.iter().all(|o| o.instance_id != 1), "target still in view {i}");
        *fr = camera_frame(&f, &cam, i as u64);
    }
    // View 16: something (a hand) right in front of the lens over the whole centre.
    {
        let f = &mut frames[16];
        let w = f.intrinsics.width as usize;
        for y in 30..170 {
            for x in 30..170 {
                f.depth_mm[y * w + x] = 120;
                f.rgb[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&[200, 160, 140]);
            }
        }
    }
    let mut t = CollectionTracker::new(TrackerConfig::default()).expect("tracker");
    t.init_whole_image(&frames[0], Some(noisy_target(&s.center))).expect("init");
    let steps: Vec<_> = frames[1..].iter().map(|f| t.step(f).expect("step")).collect();
    let state = |i: usize| steps[i - 1].state;
    eprintln!("{:?}", steps.iter().map(|s| s.state).collect::<Vec<_>>());
    for i in 8..11 {
        assert!(matches!(state(i), TrackState::Lost(_)), "view {i}: {:?}", state(i));
        assert!(steps[i - 1].rect.is_none());
    }
    assert!(matches!(state(11), TrackState::Reacquired), "view 11: {:?}", state(11));
    assert!(matches!(state(16), TrackState::Lost(_)), "view 16: {:?}", state(16));
    assert!(matches!(state(17), TrackState::Reacquired), "view 17: {:?}", state(17));
    for i in [11, 12, 17, 18] {
        let (r, g) = (steps[i - 1].rect.expect("box"), s.gt[i].expect("gt"));
        assert!(r.iou(&g) > 0.5, "view {i}: IoU {}", r.iou(&g));
    }
}

#[test]
fn crops_fit_the_teach_request_limits() {
    let s = &sequences()[0];
    let g = s.gt[0].expect("gt");
    let c = crop(&s.frames[0], &g).expect("crop");
    assert_eq!((c.width as f64, c.height as f64), (g.width(), g.height()));
    assert_eq!(c.rgb.len(), (c.width * c.height * 3) as usize);
    assert!(crop(&s.frames[0], &BBox::new(500.0, 0.0, 600.0, 10.0)).is_none());
    let big = CameraFrame { ..s.frames[0].clone() };
    let c = crop(&big, &BBox::new(0.0, 0.0, 200.0, 200.0)).expect("crop");
    assert!(c.width <= hri_protocol::MAX_CROP_SIDE && c.height <= hri_protocol::MAX_CROP_SIDE);
}

/// The fixed camera's 320x240 view of `world`.
fn kinect_view(world: &World, id: u64) -> (CameraFrame, Frame) {
    let k = hri_sim::Intrinsics { width: 320, height: 240, fx: 262.5, fy: 262.5, cx: 160.0, cy: 120.0 };
    let cam = Camera::fixed(k);
    let f = Renderer::default().render(world, &cam);
    (camera_frame(&f, &cam, id), f)
}

/// A breadboard (the flat novel object, 9 mm thick) at (0.6, 0.15) and a cup at (0.75, -0.2)
/// beside the robot's base; with `intruders`, the arm reaching down over the table and a
/// person's forearm coming in from the side (neither is an object on the table).
fn flat_object_world(intruders: bool) -> World {
    let mut world = World::empty(7, true);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let board = build_instance(32, &mut rng).expect("breadboard");
    world.add_object(board, 0.6, 0.15, 0.3).expect("placed");
    let cup = build_instance(1, &mut rng).expect("cup");
    world.add_object(cup, 0.75, -0.2, 0.0).expect("placed");
    if intruders {
        let grey = Material::plain([0.8, 0.8, 0.82]);
        let skin = Material::plain([0.85, 0.65, 0.55]);
        // The forearm: from the shoulder's height down to 6 cm over the table, tilted.
        let from = Vector3::new(0.15, 0.35, 0.5);
        let to = Vector3::new(0.45, 0.4, 0.09);
        let axis = to - from;
        let rot = UnitQuaternion::rotation_between(&Vector3::z(), &axis).expect("not opposite");
        let pose = Isometry3::from_parts(Translation3::from((from + to) / 2.0), rot).cast::<f32>();
        let half_length = (axis.norm() / 2.0) as f32;
        world.fixtures.push(Part { placed: Placed { shape: Shape::Capsule { radius: 0.03, half_length }, pose }, material: grey });
        // A person's forearm over the table from beyond the image's side, 20 cm up.
        let pose = Isometry3::translation(0.35, -0.75, 0.2).cast::<f32>();
        world.fixtures.push(Part { placed: Placed { shape: Shape::Cuboid { half: [0.035, 0.3, 0.035] }, pose }, material: skin });
    }
    world
}

/// Issue: a thin object's centroid came out on (below) the table and the arm refused it.
#[test]
fn a_flat_breadboard_has_its_centroid_above_the_table_from_tight_and_loose_boxes() {
    let (cf, f) = kinect_view(&flat_object_world(false), 1);
    let o = f.objects.iter().find(|o| o.class_name == "breadboard").expect("breadboard in view");
    let gt = Point3::from(o.pose.translation.vector);
    let tight = o.bbox;
    let cfg = CentroidConfig::default();
    for scale in [0.8, 1.0, 1.5, 2.0] {
        let (cx, cy) = tight.center();
        let b = BBox::from_center(cx, cy, tight.width() * scale, tight.height() * scale);
        let c = centroid(&cf, &b.to_f32(), &cfg).expect("centroid");
        assert!(c.world.z >= cfg.min_height - 1e-9 && c.world.z < 0.012, "box x{scale}: centroid {}", c.world);
        let off = (c.world.x - gt.x).hypot(c.world.y - gt.y);
        assert!(off < 0.02, "box x{scale}: centroid {} is {off:.3} m from {gt}", c.world);
    }
}

#[test]
fn table_blobs_are_the_objects_not_the_arm_the_person_or_the_robot_base() {
    for intruders in [false, true] {
        let world = flat_object_world(intruders);
        let (cf, f) = kinect_view(&world, 2);
        let blobs = table_blobs(&cf.intrinsics, &cf.pose, &cf.depth_mm, &BlobConfig::default());
        let centres: Vec<String> = blobs.iter().map(|b| format!("{:.3?} h {:.3}", b.center.coords.as_slice(), b.height)).collect();
        assert_eq!(blobs.len(), 2, "intruders {intruders}: blobs at {centres:?}");
        for o in &f.objects {
            let gt = Point3::from(o.pose.translation.vector);
            let b = blobs.iter().find(|b| (b.center.x - gt.x).hypot(b.center.y - gt.y) < 0.02);
            let b = b.unwrap_or_else(|| panic!("no blob within 2 cm of the {} at {gt}: {centres:?}", o.class_name));
            assert!((b.center.z - gt.z).abs() < 0.015 && b.center.z >= 0.005, "{}: blob centre {} for {gt}", o.class_name, b.center);
            let r = o.bbox;
            assert!(b.rect.iou(&r) > 0.6, "{}: blob box {:?}, object box {r:?}", o.class_name, b.rect);
        }
    }
}

/// Measured on the 16 random scenes (320x240): 77 blobs, all on objects; 65 of the 71
/// unoccluded objects under one.
#[test]
fn table_blobs_of_random_scenes_lie_on_objects() {
    let (mut blobs_n, mut on_object, mut clear, mut found) = (0, 0, 0, 0);
    for (cf, f, world) in scenes() {
        let blobs = table_blobs(&cf.intrinsics, &cf.pose, &cf.depth_mm, &BlobConfig::default());
        for b in &blobs {
            blobs_n += 1;
            // On an object: its centre over one's footprint (merged neighbours count as on).
            let near = world.objects.iter().any(|o| {
                let r = o.half_extents().x.hypot(o.half_extents().y);
                (b.center.x - o.pose.translation.x).hypot(b.center.y - o.pose.translation.y) < r + 0.02
            });
            on_object += usize::from(near);
            if !near {
                eprintln!("blob off the objects at {} (box {:?})", b.center, b.rect);
            }
        }
        for o in f.objects.iter().filter(|o| o.visible_fraction > 0.95) {
            clear += 1;
            found += usize::from(blobs.iter().any(|b| b.rect.intersect(&o.bbox).area() > 0.5 * o.bbox.area()));
        }
    }
    eprintln!("blobs: {blobs_n}, {on_object} on objects; {found} of {clear} unoccluded objects under a blob");
    assert_eq!(on_object, blobs_n, "blobs off the objects");
    assert!(found as f64 >= 0.9 * clear as f64, "{found} of {clear} unoccluded objects under a blob");
}
