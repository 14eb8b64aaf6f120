//! Pointing at objects of rendered simulator scenes: the simulated person points at a visible
//! object with 2 degrees of noise; detections are the ground-truth boxes of the Kinect view
//! with centroids computed from the rendered depth.

use hri_gesture::{resolve, PointingConfig, SkeletonWindow};
use hri_protocol::{CameraId, Detection, PointingOutcome, Skeleton};
use hri_sim::{Camera, ClassSet, Person, Renderer, World, WorldConfig};
use hri_vision::{centroid, CentroidConfig};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const NOISE_DEG: f64 = 2.0;
/// Per-frame jitter of the skeleton tracker around the person's (biased) pointing direction.
const JITTER_DEG: f64 = 0.5;

fn detections_of(world: &World, cam: &Camera) -> Vec<Detection> {
    let f = Renderer::default().render(world, cam);
    let frame = hri_sim::wire::to_camera_frame(CameraId::Kinect, 0, 0, cam, &f.image);
    let cfg = CentroidConfig::default();
    f.objects
        .iter()
        .map(|o| {
            let bbox = o.bbox.to_f32();
            Detection {
                bbox,
                label_id: o.instance_id,
                label: o.class_name.clone(),
                score: 1.0,
                objectness: 1.0,
                centroid: centroid(&frame, &bbox, &cfg).ok().map(|c| c.world),
            }
        })
        .collect()
}

fn skeleton(s: &hri_sim::Skeleton) -> Skeleton {
    Skeleton { person_id: 1, stamp_ns: 0, head: s.head, hand: s.hand, confidence: 1.0 }
}

/// Points at `target` with a per-gesture error of `NOISE_DEG` and per-frame jitter, smoothed.
fn point(person: &Person, target: &Point3<f64>, cfg: &PointingConfig, rng: &mut ChaCha8Rng, dets: &[Detection]) -> PointingOutcome {
    let biased = person.point_at(target, NOISE_DEG, rng);
    let (o, d) = biased.pointing_ray();
    let aim = o + d * (target - o).norm();
    let mut w = SkeletonWindow::default();
    for i in 0..cfg.smooth_frames as u64 {
        let s = person.point_at(&aim, JITTER_DEG, rng);
        w.push(&skeleton(&s), i * 33_000_000, cfg).expect("valid skeleton");
    }
    let ray = w.ray(cfg.smooth_frames as u64 * 33_000_000, cfg).expect("ray");
    resolve(&ray, dets, cfg)
}

/// Measured with hri-vision's centroids: right 327, asked 172 (160 in crowded scenes with the
/// right object among the two), wrong 1, none in ambiguous scenes. Other decision settings on
/// the same scenes trade asks for confident wrong answers (noise_deg, min_posterior: right /
/// wrong / wrong in ambiguous scenes): (2.5, 0.8) 372 / 6 / 1; (2.2, 0.9) 360 / 6 / 1;
/// (2.0, 0.9) 380 / 9 / 2.
#[test]
fn pointing_at_500_random_scenes_picks_the_right_object() {
    let cfg = PointingConfig::default();
    let k = hri_sim::Intrinsics { width: 160, height: 120, fx: 131.25, fy: 131.25, cx: 80.0, cy: 60.0 };
    let cam = Camera::fixed(k);
    let person = Person::default();
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let (mut right, mut wrong, mut ambiguous, mut nothing, mut trials) = (0, 0, 0, 0, 0);
    let (mut amb_scenes, mut wrong_in_amb, mut asked_right) = (0, 0, 0);
    let mut seed = 0u64;
    while trials < 500 {
        seed += 1;
        let world = World::random(seed, &WorldConfig { classes: ClassSet::All, ..Default::default() }).expect("world");
        let dets: Vec<Detection> = detections_of(&world, &cam).into_iter().filter(|d| d.centroid.is_some()).collect();
        if dets.is_empty() {
            continue;
        }
        let pick = &dets[rng.gen_range(0..dets.len())];
        let Some(obj) = world.objects.iter().find(|o| o.instance_id == pick.label_id) else { continue };
        let target = obj.center();
        trials += 1;
        let head = person.head();
        let nearest = dets
            .iter()
            .filter(|d| d.label_id != pick.label_id)
            .map(|d| (d.centroid.expect("filtered") - head).angle(&(target - head)).to_degrees())
            .fold(f64::INFINITY, f64::min);
        // Crowded (asking is a right answer) within 8 degrees; ambiguous (a confident answer
        // would be a guess) within 5.
        let amb = nearest < 8.0;
        let amb5 = nearest < 5.0;
        amb_scenes += usize::from(amb);
        match point(&person, &target, &cfg, &mut rng, &dets) {
            PointingOutcome::Target(t) if t.detection.label_id == pick.label_id => right += 1,
            PointingOutcome::Target(_) => {
                wrong += 1;
                wrong_in_amb += usize::from(amb5);
            }
            PointingOutcome::Ambiguous { first, second } => {
                ambiguous += 1;
                assert!(first.angle_deg <= second.angle_deg);
                let has_right = first.detection.label_id == pick.label_id || second.detection.label_id == pick.label_id;
                asked_right += usize::from(amb && has_right);
            }
            PointingOutcome::NothingThere => nothing += 1,
            PointingOutcome::NoPerson => panic!("a person was there"),
        }
    }
    // Success: the right object, or (in an ambiguous scene) asking between it and another.
    let rate = (right + asked_right) as f64 / trials as f64;
    eprintln!(
        "pointing over {trials} trials ({seed} scenes): right {right}, wrong {wrong}, ambiguous {ambiguous} \
         ({asked_right} in ambiguous scenes, with the right one), nothing {nothing}; ambiguous scenes {amb_scenes}, \
         confident wrong answers there {wrong_in_amb}; success {:.1}%",
        rate * 100.0
    );
    assert!(rate >= 0.95, "success {:.1}%", rate * 100.0);
    assert!(wrong <= trials / 50, "{wrong} confident wrong answers");
    assert_eq!(wrong_in_amb, 0, "confident wrong answers in ambiguous scenes");
}

fn world_with(objects: &[(u32, f64, f64)]) -> World {
    let mut w = World::empty(3, false);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for &(class, x, y) in objects {
        let m = hri_sim::catalog::build_instance(class, &mut rng).expect("class");
        w.add_object(m, x, y, 0.0).expect("placed");
    }
    w
}

#[test]
fn side_by_side_objects_are_ambiguous_and_the_empty_table_is_nothing() {
    let cfg = PointingConfig::default();
    let cam = Camera::fixed(hri_sim::Intrinsics::square(160));
    let person = Person::default();
    let world = world_with(&[(12, 0.6, 0.0), (13, 0.6, 0.07), (1, 0.6, -0.4)]);
    let dets = detections_of(&world, &cam);
    assert_eq!(dets.iter().filter(|d| d.centroid.is_some()).count(), 3);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    // Between the apple and the orange, 7 cm apart: the robot must ask.
    let between = Point3::new(0.6, 0.035, 0.04);
    let mut asked = 0;
    for _ in 0..20 {
        match point(&person, &between, &cfg, &mut rng, &dets) {
            PointingOutcome::Ambiguous { .. } => asked += 1,
            PointingOutcome::Target(t) => assert!(t.angle_deg < 10.0),
            other => panic!("{other:?}"),
        }
    }
    assert!(asked >= 10, "asked only {asked} of 20 times");
    // The far cup alone is clear.
    match point(&person, &world.objects[2].center(), &cfg, &mut rng, &dets) {
        PointingOutcome::Target(t) => assert_eq!(t.detection.label, "cup"),
        other => panic!("{other:?}"),
    }
    // An empty part of the table.
    for _ in 0..20 {
        assert_eq!(point(&person, &Point3::new(0.5, 0.6, 0.0), &cfg, &mut rng, &dets), PointingOutcome::NothingThere);
    }
}
