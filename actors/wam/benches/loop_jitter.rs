//! Loop-jitter benchmark: runs the 500 Hz control loop over `SimArm` for
//! `HRI_WAM_JITTER_SECS` seconds (default 60) with a busy thread loading another core, while
//! the arm repeats a helix collection, then writes period p50/p99/max, jitter and overruns to
//! `HRI_WAM_JITTER_OUT` (default `loop_jitter.txt` in the crate directory) and stdout.

use hri_wam::control::{spawn, ArmEvent, ControlConfig};
use hri_wam::kinematics::WamModel;
use hri_wam::motion::{HelixSpec, Motion, Planner};
use hri_wam::{SimArm, SimArmConfig};
use nalgebra::Point3;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn main() {
    let secs: f64 = std::env::var("HRI_WAM_JITTER_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .filter(|s: &f64| s.is_finite() && *s > 0.0)
        .unwrap_or(60.0);
    let out_path = std::env::var("HRI_WAM_JITTER_OUT").unwrap_or_else(|_| "loop_jitter.txt".into());

    let busy = Arc::new(AtomicBool::new(true));
    let b2 = Arc::clone(&busy);
    let burner = std::thread::spawn(move || {
        let mut x: u64 = 1;
        while b2.load(Ordering::Relaxed) {
            for _ in 0..10_000 {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
            }
            std::hint::black_box(x);
        }
    });

    let model = WamModel::wam7();
    let planner = Planner::default();
    let home = WamModel::home();
    let helix = Motion::CollectHelix(HelixSpec::new(
        Point3::new(0.55, 0.0, 0.05),
        0.15,
        0.05,
        0.75,
        8,
    ));
    let Ok(go) = planner.plan(&helix, &home) else {
        eprintln!("helix plan failed");
        std::process::exit(1);
    };
    let Ok(back) = planner.plan(&Motion::Home, &go.trajectory.end()) else {
        eprintln!("home plan failed");
        std::process::exit(1);
    };
    let sim = SimArm::new(
        home,
        SimArmConfig {
            noise_std: 1e-4,
            ..SimArmConfig::default()
        },
    );
    let Ok((handle, outputs)) = spawn(sim, model, ControlConfig::default()) else {
        eprintln!("controller failed to start");
        std::process::exit(1);
    };
    let t0 = Instant::now();
    let mut id = 0u64;
    let mut states = 0u64;
    let mut finished = 0u64;
    let mut next_is_helix = true;
    let mut idle = true;
    while t0.elapsed().as_secs_f64() < secs {
        if idle {
            id += 1;
            let plan = if next_is_helix {
                go.clone()
            } else {
                back.clone()
            };
            next_is_helix = !next_is_helix;
            if handle.execute(id, plan).is_ok() {
                idle = false;
            }
        }
        while outputs.states.try_recv().is_ok() {
            states += 1;
        }
        while let Ok(e) = outputs.events.try_recv() {
            match e {
                ArmEvent::MotionFinished { .. } => {
                    finished += 1;
                    idle = true;
                }
                ArmEvent::MotionFailed { reason, .. } => {
                    eprintln!("motion failed: {reason}");
                    idle = true;
                }
                _ => {}
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let elapsed = t0.elapsed().as_secs_f64();
    let Ok(stats) = handle.shutdown() else {
        eprintln!("controller thread panicked");
        std::process::exit(1);
    };
    busy.store(false, Ordering::Relaxed);
    let _ = burner.join();
    while outputs.states.try_recv().is_ok() {
        states += 1;
    }

    let report = format!(
        "loop_jitter: {elapsed:.1} s at {:.0} us nominal, {}, other core busy, SimArm, helix/home motions ({finished} finished)\n\
         ticks {}  overruns {}  skipped {}  dropped states {}\n\
         period p50 {:.1} us  p99 {:.1} us  max {:.1} us  min {:.1} us\n\
         jitter |period - nominal| p50 {:.1} us  p99 {:.1} us\n\
         max wake lateness {:.1} us  max tick work {:.1} us  states {:.1} Hz\n",
        stats.nominal_period_us,
        stats.scheduling,
        stats.ticks,
        stats.overruns,
        stats.skipped,
        stats.dropped_states,
        stats.period_percentile(0.5),
        stats.period_percentile(0.99),
        stats.max_period_us,
        stats.min_period_us,
        stats.jitter_percentile(0.5),
        stats.jitter_percentile(0.99),
        stats.max_lateness_us,
        stats.max_work_us,
        states as f64 / elapsed,
    );
    print!("{report}");
    if let Err(e) = std::fs::write(&out_path, &report) {
        eprintln!("cannot write {out_path}: {e}");
    }
}
