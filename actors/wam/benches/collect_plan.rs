//! Collection planning over a grid of object positions on the table (x 0.35..0.85, y -0.6..0.6,
//! z 0..0.15 m) with the interaction's default helix: planning time median and worst, and the
//! share of positions with a full helix, an arc, or a refusal. The survey plans each position
//! once and writes `HRI_WAM_COLLECT_OUT` (default `benches/results/collect_plan.txt`); criterion
//! then times four representative positions (figures under target/criterion).

use criterion::{criterion_group, criterion_main, Criterion};
use hri_wam::kinematics::WamModel;
use hri_wam::motion::{HelixSpec, Planner};
use hri_wam::PlanError;
use nalgebra::Point3;
use std::fmt::Write as _;
use std::hint::black_box;
use std::time::{Duration, Instant};

/// The interaction's former default helix (radius 0.15 m, pitch 0.03 m, 0.75 turns, 14 views):
/// harder to reach than today's 0.5 turns and 10 views, which is a part of it.
fn spec(p: Point3<f64>) -> HelixSpec {
    HelixSpec::new(p, 0.15, 0.03, 0.75, 14)
}

/// Object positions: x 0.35..=0.85 by 0.1, y -0.6..=0.6 by 0.2, z 0, 0.075, 0.15 (126).
fn grid() -> Vec<Point3<f64>> {
    let mut out = Vec::new();
    for xi in 0..6 {
        for yi in 0..7 {
            for z in [0.0, 0.075, 0.15] {
                out.push(Point3::new(0.35 + 0.1 * xi as f64, -0.6 + 0.2 * yi as f64, z));
            }
        }
    }
    out
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted.get(i).copied().unwrap_or(f64::NAN)
}

/// Plans every grid position once and reports times and outcomes.
fn survey(planner: &Planner) -> String {
    let home = WamModel::home();
    let (mut full, mut asked, mut arc, mut refused, mut outside) = (0, 0, 0, 0, 0);
    let (mut arc_views, mut arc_deg) = (0usize, 0.0);
    let mut times = Vec::new();
    // Seconds from home to the first view, and from the first view to the last.
    let (mut reach_s, mut views_s) = (Vec::new(), Vec::new());
    let mut lines = String::new();
    let mut worst = (0.0, Point3::origin());
    for p in grid() {
        let t0 = Instant::now();
        let r = planner.plan_collection(&spec(p), &home);
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        times.push(ms);
        if ms > worst.0 {
            worst = (ms, p);
        }
        let what = match r {
            Ok((plan, c)) => {
                if let (Some(a), Some(b)) = (plan.views.first(), plan.views.last()) {
                    reach_s.push(a.t);
                    views_s.push(b.t - a.t);
                }
                if c.full {
                    full += 1;
                    asked += usize::from(c.rank == 0);
                } else {
                    arc += 1;
                    arc_views += plan.views.len();
                    arc_deg += plan.arc_deg;
                }
                let (first, last) = (plan.views.first().map_or(0.0, |v| v.t), plan.views.last().map_or(0.0, |v| v.t));
                format!(
                    "{} {:2} views {:3.0} deg  first view {first:4.2} s, last {last:5.2} s  phase {:4.0} {} r {:.2} h {:.2} redundancy {} rank {:3} of {:3}",
                    if c.full { "full" } else { "arc " },
                    plan.views.len(),
                    plan.arc_deg,
                    c.phase_deg,
                    if c.clockwise { "cw " } else { "ccw" },
                    c.radius,
                    c.height,
                    c.redundancy,
                    c.rank,
                    c.candidates
                )
            }
            Err(e @ PlanError::CollectionInfeasible { .. }) => {
                refused += 1;
                format!("refused: {e}")
            }
            Err(e) => {
                outside += 1;
                format!("refused before planning: {e}")
            }
        };
        let _ = writeln!(lines, "({:.2}, {:5.2}, {:.3})  {ms:7.1} ms  {what}", p.x, p.y, p.z);
    }
    times.sort_by(f64::total_cmp);
    reach_s.sort_by(f64::total_cmp);
    views_s.sort_by(f64::total_cmp);
    let n = times.len();
    let share = |k: usize| 100.0 * k as f64 / n as f64;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "collect_plan: {n} object positions (x 0.35..0.85, y -0.6..0.6, z 0..0.15 m), helix r 0.15 pitch 0.03 turns 0.75 views 14, from home, one thread"
    );
    let _ = writeln!(
        out,
        "planning time median {:.1} ms  p90 {:.1} ms  worst {:.1} ms at ({:.2}, {:.2}, {:.3})",
        percentile(&times, 0.5),
        percentile(&times, 0.9),
        worst.0,
        worst.1.x,
        worst.1.y,
        worst.1.z
    );
    let _ = writeln!(
        out,
        "motion: home to the first view median {:.2} s (worst {:.2}), first to last view median {:.2} s (worst {:.2})",
        percentile(&reach_s, 0.5),
        reach_s.last().copied().unwrap_or(0.0),
        percentile(&views_s, 0.5),
        views_s.last().copied().unwrap_or(0.0)
    );
    let _ = writeln!(
        out,
        "full helix {full} ({:.1}%, {asked} as asked)  arc {arc} ({:.1}%, mean {:.1} views over {:.0} deg)  refused {refused} ({:.1}%)  centre out of the workspace {outside} ({:.1}%)",
        share(full),
        share(arc),
        arc_views as f64 / arc.max(1) as f64,
        arc_deg / arc.max(1) as f64,
        share(refused),
        share(outside)
    );
    out.push_str(&lines);
    out
}

fn bench(c: &mut Criterion) {
    let planner = Planner::default();
    let report = survey(&planner);
    print!("{report}");
    let path = std::env::var("HRI_WAM_COLLECT_OUT")
        .unwrap_or_else(|_| "benches/results/collect_plan.txt".into());
    if let Err(e) = std::fs::write(&path, &report) {
        eprintln!("cannot write {path}: {e}");
    }
    let home = WamModel::home();
    for (name, p) in [
        ("collect_plan_asked_full", Point3::new(0.55, 0.0, 0.05)),
        ("collect_plan_searched_full", Point3::new(0.66, 0.16, 0.05)),
        ("collect_plan_arc", Point3::new(0.80, 0.29, 0.03)),
        ("collect_plan_refused", Point3::new(1.0, 0.0, 0.1)),
    ] {
        let s = spec(p);
        c.bench_function(name, |b| {
            b.iter(|| black_box(planner.plan_collection(black_box(&s), &home).is_ok()))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
