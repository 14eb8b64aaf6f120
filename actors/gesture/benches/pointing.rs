//! Pointing resolution time: smoothing the skeleton window into a ray and picking among the
//! detections of a 12-object simulator scene.

use criterion::{criterion_group, criterion_main, Criterion};
use hri_gesture::{resolve, PointingConfig, SkeletonWindow};
use hri_protocol::{BBox, Detection, Skeleton};
use hri_sim::{Person, World, WorldConfig};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let cfg = PointingConfig::default();
    let world = World::random(5, &WorldConfig { min_objects: 12, max_objects: 12, ..Default::default() }).expect("world");
    let dets: Vec<Detection> = world
        .objects
        .iter()
        .map(|o| Detection {
            bbox: BBox::from_xywh(0.0, 0.0, 10.0, 10.0),
            label_id: o.class_id,
            label: o.class_name.clone(),
            score: 0.9,
            objectness: 0.9,
            centroid: Some(o.center()),
        })
        .collect();
    let person = Person::default();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut window = SkeletonWindow::default();
    for i in 0..cfg.smooth_frames as u64 {
        let s = person.point_at(&world.objects[0].center(), 2.0, &mut rng);
        let msg = Skeleton { person_id: 1, stamp_ns: i, head: s.head, hand: s.hand, confidence: 1.0 };
        window.push(&msg, i, &cfg).expect("valid skeleton");
    }
    c.bench_function("pointing_resolve_12_detections", |b| {
        b.iter(|| {
            let ray = window.ray(black_box(5), &cfg).expect("ray");
            black_box(resolve(&ray, black_box(&dets), &cfg))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
