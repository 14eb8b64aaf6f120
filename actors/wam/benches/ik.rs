//! IK solve time: full 6-D goals from FK of seeded random in-limit configurations, solved from
//! a fixed seed configuration. Criterion writes the figures under target/criterion.

use criterion::{criterion_group, criterion_main, Criterion};
use hri_wam::kinematics::IK_SEED;
use hri_wam::kinematics::{EndFrame, IkGoal, IkOptions, Joints, Orientation, WamModel, DOF};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn goals(model: &WamModel, n: usize) -> Vec<IkGoal> {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    (0..n)
        .map(|_| {
            let q = Joints::from_fn(|i, _| {
                let span = model.upper[i] - model.lower[i];
                rng.gen_range((model.lower[i] + 0.05 * span)..(model.upper[i] - 0.05 * span))
            });
            let pose = model.fk(&q, EndFrame::Flange);
            IkGoal {
                end: EndFrame::Flange,
                position: pose.translation.vector.into(),
                orientation: Orientation::Full(pose.rotation),
            }
        })
        .collect()
}

fn bench_ik(c: &mut Criterion) {
    let model = WamModel::wam7();
    let gs = goals(&model, 64);
    let seed = Joints::from(IK_SEED);
    let opts = IkOptions::default();
    let mut i = 0usize;
    c.bench_function("ik_full_pose_random", |b| {
        b.iter(|| {
            let g = &gs[i % gs.len()];
            i += 1;
            black_box(model.ik(black_box(g), &seed, &opts).ok())
        })
    });
    let _ = DOF;
}

criterion_group!(benches, bench_ik);
criterion_main!(benches);
