//! Time-parameterised joint trajectories: quintic Hermite segments through waypoints, timed so
//! that no joint velocity/acceleration limit and no Cartesian speed limit is exceeded.

use crate::error::{ensure_finite, PlanError};
use crate::kinematics::{
    EndFrame, Joints, WamModel, DOF, MAX_JOINT_ACCELERATION, MAX_JOINT_VELOCITY, MAX_TOOL_SPEED,
};

/// The limits a trajectory is timed within.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Joint speed limits (rad/s).
    pub velocity: Joints,
    /// Joint acceleration limits (rad/s^2).
    pub acceleration: Joints,
    /// Speed limit (m/s) of the flange, grasp centre, camera and elbow.
    pub cartesian_speed: f64,
    /// Fraction of each limit the planner uses, leaving headroom for sampling.
    pub margin: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            velocity: Joints::from(MAX_JOINT_VELOCITY),
            acceleration: Joints::from(MAX_JOINT_ACCELERATION),
            cartesian_speed: MAX_TOOL_SPEED,
            margin: 0.95,
        }
    }
}

/// A waypoint to pass through; `rest` makes the arm stop there, `hold` (s) keeps it there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    pub q: Joints,
    pub rest: bool,
    pub hold: f64,
}

impl Waypoint {
    /// A waypoint passed without stopping.
    pub fn via(q: Joints) -> Self {
        Self {
            q,
            rest: false,
            hold: 0.0,
        }
    }

    /// A waypoint where the arm comes to rest.
    pub fn stop(q: Joints) -> Self {
        Self {
            q,
            rest: true,
            hold: 0.0,
        }
    }

    /// A waypoint where the arm rests for `hold` seconds.
    pub fn dwell(q: Joints, hold: f64) -> Self {
        Self {
            q,
            rest: true,
            hold,
        }
    }
}

/// A knot of the trajectory: time (s from its start), position, velocity and acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Knot {
    pub t: f64,
    pub q: Joints,
    pub v: Joints,
    pub a: Joints,
}

/// Position, velocity and acceleration at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub q: Joints,
    pub qd: Joints,
    pub qdd: Joints,
}

/// Piecewise quintic Hermite trajectory, continuous in acceleration (C2): between via knots it
/// is the cubic spline through them, and it starts and stops at rest with zero acceleration.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    knots: Vec<Knot>,
    arrivals: Vec<f64>,
}

impl Trajectory {
    /// A trajectory that holds `q`.
    pub fn hold(q: Joints) -> Self {
        Self {
            knots: vec![Knot {
                t: 0.0,
                q,
                v: Joints::zeros(),
                a: Joints::zeros(),
            }],
            arrivals: vec![0.0],
        }
    }

    /// Time (s) at which each planning waypoint is reached (before any hold there).
    pub fn arrivals(&self) -> &[f64] {
        &self.arrivals
    }

    /// The knots; never empty.
    pub fn knots(&self) -> &[Knot] {
        &self.knots
    }

    /// Total duration in seconds.
    pub fn duration(&self) -> f64 {
        self.knots.last().map_or(0.0, |k| k.t)
    }

    /// First configuration.
    pub fn start(&self) -> Joints {
        self.knots.first().map_or_else(Joints::zeros, |k| k.q)
    }

    /// Final configuration.
    pub fn end(&self) -> Joints {
        self.knots.last().map_or_else(Joints::zeros, |k| k.q)
    }

    /// The state at time `t`, held at the ends outside `[0, duration]`.
    pub fn sample(&self, t: f64) -> Sample {
        let n = self.knots.len();
        if n == 1 || t <= 0.0 {
            let k = &self.knots[0];
            return Sample {
                q: k.q,
                qd: if n == 1 { Joints::zeros() } else { k.v },
                qdd: Joints::zeros(),
            };
        }
        if t >= self.duration() {
            let k = &self.knots[n - 1];
            return Sample {
                q: k.q,
                qd: Joints::zeros(),
                qdd: Joints::zeros(),
            };
        }
        let i = self.knots.partition_point(|k| k.t <= t).clamp(1, n - 1) - 1;
        let (a, b) = (&self.knots[i], &self.knots[i + 1]);
        let dur = b.t - a.t;
        hermite(a, b, dur, (t - a.t) / dur)
    }
}

/// Quintic Hermite from knot `a` to knot `b` (positions, velocities, accelerations) over a
/// segment of duration `dur`, at `s` in [0,1].
fn hermite(a: &Knot, b: &Knot, dur: f64, s: f64) -> Sample {
    let s2 = s * s;
    let s3 = s2 * s;
    let s4 = s3 * s;
    let s5 = s4 * s;
    let h0 = 1.0 - 10.0 * s3 + 15.0 * s4 - 6.0 * s5;
    let h1 = s - 6.0 * s3 + 8.0 * s4 - 3.0 * s5;
    let h2 = 0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5;
    let h3 = 0.5 * s3 - s4 + 0.5 * s5;
    let h4 = -4.0 * s3 + 7.0 * s4 - 3.0 * s5;
    let h5 = 1.0 - h0;
    let d0 = -30.0 * s2 + 60.0 * s3 - 30.0 * s4;
    let d1 = 1.0 - 18.0 * s2 + 32.0 * s3 - 15.0 * s4;
    let d2 = s - 4.5 * s2 + 6.0 * s3 - 2.5 * s4;
    let d3 = 1.5 * s2 - 4.0 * s3 + 2.5 * s4;
    let d4 = -12.0 * s2 + 28.0 * s3 - 15.0 * s4;
    let e0 = -60.0 * s + 180.0 * s2 - 120.0 * s3;
    let e1 = -36.0 * s + 96.0 * s2 - 60.0 * s3;
    let e2 = 1.0 - 9.0 * s + 18.0 * s2 - 10.0 * s3;
    let e3 = 3.0 * s - 12.0 * s2 + 10.0 * s3;
    let e4 = -24.0 * s + 84.0 * s2 - 60.0 * s3;
    let dp = b.q - a.q;
    let t2 = dur * dur;
    Sample {
        q: a.q * h0 + b.q * h5 + (a.v * h1 + b.v * h4) * dur + (a.a * h2 + b.a * h3) * t2,
        qd: dp * (-d0 / dur) + a.v * d1 + b.v * d4 + (a.a * d2 + b.a * d3) * dur,
        qdd: dp * (-e0 / t2) + (a.v * e1 + b.v * e4) / dur + a.a * e2 + b.a * e3,
    }
}

const SAMPLES_PER_SEGMENT: usize = 48;
const MAX_TIMING_PASSES: usize = 80;
/// Passes that lengthen only the segments over a limit, before all are lengthened together.
const LOCAL_TIMING_PASSES: usize = 40;

/// Times a path through `waypoints` so that every sample respects `limits` and the joint
/// limits of `model`; the first and last waypoints are always at rest.
pub fn time_parameterize(
    model: &WamModel,
    waypoints: &[Waypoint],
    limits: &Limits,
) -> Result<Trajectory, PlanError> {
    let (path, index) = subdivide(waypoints);
    match time_path(model, &path, limits, KnotRule::Spline) {
        Ok(mut tr) => {
            if path.len() > waypoints.len() {
                tr.arrivals = index.iter().map(|&i| tr.arrivals[i]).collect();
            }
            Ok(tr)
        }
        // The spline couples every segment of a run, and lengthening one can push another over
        // a limit; the monotone knots always settle (as they always have), only slower.
        Err(PlanError::TrajectoryInfeasible { reason }) => {
            tracing::debug!(%reason, waypoints = waypoints.len(), "spline timing did not settle; monotone knots");
            time_path(model, waypoints, limits, KnotRule::Monotone)
        }
        Err(e) => Err(e),
    }
}

/// How the velocities and accelerations at the knots are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum KnotRule {
    /// [`spline_knots`]: continuous acceleration, fast through via points.
    Spline,
    /// [`monotone_knots`]: zero acceleration at every knot, each joint monotone between knots.
    Monotone,
}

/// Longest joint move (rad) of one piece of a rest-to-rest segment.
const REST_PIECE: f64 = 0.3;
/// Most pieces a rest-to-rest segment is cut into.
const MAX_PIECES: usize = 12;

/// Cuts each long segment between two rests into pieces along the same joint-space line, joined
/// by via points: one quintic from rest to rest peaks at 1.875x its mean speed, the spline
/// through the pieces cruises near the limit. Returns the path and where each waypoint is in it.
fn subdivide(waypoints: &[Waypoint]) -> (Vec<Waypoint>, Vec<usize>) {
    let n = waypoints.len();
    let stops = |k: usize| k == 0 || k + 1 == n || waypoints[k].rest || waypoints[k].hold > 0.0;
    let mut path = Vec::with_capacity(n);
    let mut index = Vec::with_capacity(n);
    for (k, w) in waypoints.iter().enumerate() {
        if k > 0 && stops(k - 1) && stops(k) {
            let (a, b) = (waypoints[k - 1].q, w.q);
            let far = (b - a).amax();
            if far.is_finite() {
                let pieces = ((far / REST_PIECE).ceil() as usize).clamp(1, MAX_PIECES);
                for j in 1..pieces {
                    path.push(Waypoint::via(a + (b - a) * (j as f64 / pieces as f64)));
                }
            }
        }
        index.push(path.len());
        path.push(*w);
    }
    (path, index)
}

/// [`time_parameterize`] of a path whose every waypoint is kept as given.
fn time_path(
    model: &WamModel,
    waypoints: &[Waypoint],
    limits: &Limits,
    rule: KnotRule,
) -> Result<Trajectory, PlanError> {
    let Some(first) = waypoints.first() else {
        return Err(PlanError::TrajectoryInfeasible {
            reason: "no waypoints".into(),
        });
    };
    for w in waypoints {
        ensure_finite("waypoint", w.q.as_slice())?;
        ensure_finite("waypoint hold", &[w.hold])?;
        model.check_joints(&w.q)?;
    }
    if waypoints.len() == 1 && first.hold <= 0.0 {
        return Ok(Trajectory::hold(first.q));
    }
    if waypoints.len() == 1 {
        let mut tr = Trajectory::hold(first.q);
        tr.knots.push(Knot {
            t: first.hold,
            q: first.q,
            v: Joints::zeros(),
            a: Joints::zeros(),
        });
        return Ok(tr);
    }
    let n = waypoints.len();
    let m = limits.margin;
    let mut rest: Vec<bool> = waypoints.iter().map(|w| w.rest).collect();
    rest[0] = true;
    rest[n - 1] = true;
    for (r, w) in rest.iter_mut().zip(waypoints) {
        *r |= w.hold > 0.0;
    }
    let points: Vec<[nalgebra::Vector3<f64>; 4]> = waypoints
        .iter()
        .map(|w| cartesian_points(model, &w.q))
        .collect();
    // A rest-to-rest quintic peaks at 1.875x its mean speed and needs the acceleration term; a
    // segment through a via point moves near its mean speed, so it starts from that and the
    // passes below lengthen whatever a sample shows over a limit.
    let mut durs: Vec<f64> = (0..n - 1)
        .map(|k| {
            let stops = rest[k] && rest[k + 1];
            let peak = if stops { 1.875 } else { 1.0 };
            let dq = waypoints[k + 1].q - waypoints[k].q;
            let mut t: f64 = 0.02;
            for i in 0..DOF {
                t = t.max(peak * dq[i].abs() / (limits.velocity[i] * m));
                if stops {
                    t = t.max((5.7735 * dq[i].abs() / (limits.acceleration[i] * m)).sqrt());
                }
            }
            let dist = (0..4)
                .map(|p| (points[k + 1][p] - points[k][p]).norm())
                .fold(0.0, f64::max);
            t.max(peak * dist / (limits.cartesian_speed * m))
        })
        .collect();

    for pass in 0..MAX_TIMING_PASSES {
        let (vels, accs) = match rule {
            KnotRule::Spline => spline_knots(waypoints, &durs, &rest),
            KnotRule::Monotone => monotone_knots(waypoints, &durs, &rest),
        };
        let mut changed = false;
        let mut ratios = vec![0.0f64; n - 1];
        for k in 0..n - 1 {
            let dur = durs[k];
            let a = Knot { t: 0.0, q: waypoints[k].q, v: vels[k], a: accs[k] };
            let b = Knot { t: dur, q: waypoints[k + 1].q, v: vels[k + 1], a: accs[k + 1] };
            let mut ratio: f64 = 0.0;
            let mut out_of_limits = false;
            let mut prev = points[k];
            for s_i in 1..=SAMPLES_PER_SEGMENT {
                let s = s_i as f64 / SAMPLES_PER_SEGMENT as f64;
                let smp = hermite(&a, &b, dur, s);
                for i in 0..DOF {
                    ratio = ratio.max(smp.qd[i].abs() / (limits.velocity[i] * m));
                    ratio = ratio.max((smp.qdd[i].abs() / (limits.acceleration[i] * m)).sqrt());
                    if smp.q[i] < model.lower[i] || smp.q[i] > model.upper[i] {
                        out_of_limits = true;
                    }
                }
                let pts = cartesian_points(model, &smp.q);
                let dt = dur / SAMPLES_PER_SEGMENT as f64;
                for p in 0..4 {
                    let speed = (pts[p] - prev[p]).norm() / dt;
                    ratio = ratio.max(speed / (limits.cartesian_speed * m));
                }
                prev = pts;
            }
            if out_of_limits && !(rest[k] && rest[k + 1]) {
                rest[k] = true;
                rest[k + 1] = true;
                changed = true;
            }
            ratios[k] = ratio;
        }
        // Each segment over a limit is lengthened by its own ratio; where that has not settled
        // (the spline couples the segments) all are, by the worst: the same path, slower, so
        // every speed falls by that ratio and every acceleration by its square.
        let worst = ratios.iter().copied().fold(0.0, f64::max);
        if worst > 1.0 {
            changed = true;
            if pass < LOCAL_TIMING_PASSES {
                for (d, r) in durs.iter_mut().zip(&ratios) {
                    if *r > 1.0 {
                        *d *= r * 1.01;
                    }
                }
            } else {
                for d in durs.iter_mut() {
                    *d *= worst * 1.01;
                }
            }
        }
        if !changed {
            let mut t = 0.0;
            let mut knots = Vec::with_capacity(n + 4);
            let mut arrivals = Vec::with_capacity(n);
            for k in 0..n {
                let knot = Knot {
                    t,
                    q: waypoints[k].q,
                    v: vels[k],
                    a: accs[k],
                };
                knots.push(knot);
                arrivals.push(t);
                if waypoints[k].hold > 0.0 {
                    t += waypoints[k].hold;
                    knots.push(Knot { t, ..knot });
                }
                if k + 1 < n {
                    t += durs[k];
                }
            }
            return Ok(Trajectory { knots, arrivals });
        }
    }
    Err(PlanError::TrajectoryInfeasible {
        reason: format!("timing did not settle within {MAX_TIMING_PASSES} passes"),
    })
}

/// Flange, grasp centre, camera and elbow positions (base frame) at `q`.
fn cartesian_points(model: &WamModel, q: &Joints) -> [nalgebra::Vector3<f64>; 4] {
    let lf = model.link_frames(q);
    let fl = lf.flange();
    [
        fl.pos,
        fl.compose(&model.end_offset(EndFrame::Grasp)).pos,
        fl.compose(&model.end_offset(EndFrame::Camera)).pos,
        lf.elbow(),
    ]
}

/// Knot velocities and accelerations: zero at rest knots; between two rest knots, those of the
/// cubic spline through the via knots with `durs`, whose acceleration is continuous, so the
/// arm passes a via knot without the slow-down a zero-acceleration knot would force.
fn spline_knots(waypoints: &[Waypoint], durs: &[f64], rest: &[bool]) -> (Vec<Joints>, Vec<Joints>) {
    let n = waypoints.len();
    let q = |k: usize| waypoints[k].q;
    let mut vels = vec![Joints::zeros(); n];
    let mut start = 0;
    for end in (1..n).filter(|&e| rest[e]) {
        // Interior knots start+1..end-1: v[k-1]/h0 + 2(1/h0 + 1/h1) v[k] + v[k+1]/h1 = rhs[k],
        // with v[start] = v[end] = 0; Thomas algorithm (the coefficients do not depend on the joint).
        let m = end - start - 1;
        if m > 0 {
            let mut c = vec![0.0; m];
            let mut d = vec![Joints::zeros(); m];
            for j in 0..m {
                let k = start + 1 + j;
                let (h0, h1) = (durs[k - 1], durs[k]);
                let (lo, diag, up) = (1.0 / h0, 2.0 * (1.0 / h0 + 1.0 / h1), 1.0 / h1);
                let rhs = ((q(k) - q(k - 1)) / (h0 * h0) + (q(k + 1) - q(k)) / (h1 * h1)) * 3.0;
                let (cp, dp) = if j == 0 { (0.0, Joints::zeros()) } else { (c[j - 1], d[j - 1]) };
                let denom = diag - lo * cp;
                c[j] = up / denom;
                d[j] = (rhs - dp * lo) / denom;
            }
            for j in (0..m).rev() {
                let next = if j + 1 < m { vels[start + 2 + j] } else { Joints::zeros() };
                vels[start + 1 + j] = d[j] - next * c[j];
            }
        }
        start = end;
    }
    let accs = (0..n)
        .map(|k| {
            if rest[k] {
                return Joints::zeros();
            }
            let h = durs[k];
            (q(k + 1) - q(k)) * (6.0 / (h * h)) - (vels[k] * 4.0 + vels[k + 1] * 2.0) / h
        })
        .collect();
    (vels, accs)
}

/// Knot velocities: zero at rest knots, else the harmonic mean of the neighbouring slopes (zero
/// where they change sign), which keeps each joint monotone between knots; zero accelerations.
fn monotone_knots(waypoints: &[Waypoint], durs: &[f64], rest: &[bool]) -> (Vec<Joints>, Vec<Joints>) {
    let n = waypoints.len();
    let vels = (0..n)
        .map(|k| {
            if rest[k] {
                return Joints::zeros();
            }
            let s0 = (waypoints[k].q - waypoints[k - 1].q) / durs[k - 1];
            let s1 = (waypoints[k + 1].q - waypoints[k].q) / durs[k];
            Joints::from_fn(|i, _| if s0[i] * s1[i] <= 0.0 { 0.0 } else { 2.0 * s0[i] * s1[i] / (s0[i] + s1[i]) })
        })
        .collect();
    (vels, vec![Joints::zeros(); n])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Seeded random paths through via points (a wandering walk inside the joint limits, with
    /// some rests): every one is timed, whether the spline settles or the monotone knots take over.
    #[test]
    fn every_random_via_path_is_timed_within_the_passes() {
        let model = WamModel::wam7();
        let limits = Limits::default();
        let mut rng = ChaCha8Rng::seed_from_u64(19);
        let (mut spline_failed, mut paths) = (0, 0);
        for _ in 0..150 {
            let n = rng.gen_range(3..30);
            let step = rng.gen_range(0.01..0.4);
            let mut q = WamModel::home();
            let mut wps = vec![Waypoint::stop(q)];
            for k in 1..n {
                for i in 0..DOF {
                    let span = model.upper[i] - model.lower[i];
                    q[i] = (q[i] + rng.gen_range(-step..step) * span / 2.0).clamp(model.lower[i] + 0.05, model.upper[i] - 0.05);
                }
                wps.push(if k + 1 == n || rng.gen_bool(0.1) { Waypoint::stop(q) } else { Waypoint::via(q) });
            }
            paths += 1;
            if time_path(&model, &wps, &limits, KnotRule::Spline).is_err() {
                spline_failed += 1;
            }
            let tr = time_parameterize(&model, &wps, &limits).unwrap_or_else(|e| panic!("{} waypoints, step {step:.2}: {e}", wps.len()));
            assert_eq!(tr.arrivals().len(), wps.len());
            assert!(tr.arrivals().windows(2).all(|w| w[0] < w[1]));
        }
        eprintln!("{spline_failed} of {paths} paths needed the monotone knots");
    }
}
