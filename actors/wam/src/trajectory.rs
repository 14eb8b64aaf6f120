//! Time-parameterised joint trajectories: quintic Hermite segments through waypoints, timed so
//! that no joint velocity/acceleration limit and no Cartesian speed limit is exceeded.

use crate::error::{ensure_finite, WamError};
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

/// A knot of the trajectory: time (s from its start), position and velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Knot {
    pub t: f64,
    pub q: Joints,
    pub v: Joints,
}

/// Position, velocity and acceleration at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub q: Joints,
    pub qd: Joints,
    pub qdd: Joints,
}

/// Piecewise quintic Hermite trajectory with zero acceleration at every knot (C2).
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
        hermite(&a.q, &a.v, &b.q, &b.v, dur, (t - a.t) / dur)
    }
}

/// Quintic Hermite with zero end accelerations on a segment of duration `dur`, at `s` in [0,1].
fn hermite(p0: &Joints, v0: &Joints, p1: &Joints, v1: &Joints, dur: f64, s: f64) -> Sample {
    let s2 = s * s;
    let s3 = s2 * s;
    let s4 = s3 * s;
    let s5 = s4 * s;
    let h0 = 1.0 - 10.0 * s3 + 15.0 * s4 - 6.0 * s5;
    let h1 = s - 6.0 * s3 + 8.0 * s4 - 3.0 * s5;
    let h4 = -4.0 * s3 + 7.0 * s4 - 3.0 * s5;
    let h5 = 1.0 - h0;
    let d0 = -30.0 * s2 + 60.0 * s3 - 30.0 * s4;
    let d1 = 1.0 - 18.0 * s2 + 32.0 * s3 - 15.0 * s4;
    let d4 = -12.0 * s2 + 28.0 * s3 - 15.0 * s4;
    let a0 = -60.0 * s + 180.0 * s2 - 120.0 * s3;
    let a1 = -36.0 * s + 96.0 * s2 - 60.0 * s3;
    let a4 = -24.0 * s + 84.0 * s2 - 60.0 * s3;
    let dp = p1 - p0;
    Sample {
        q: p0 * h0 + p1 * h5 + (v0 * h1 + v1 * h4) * dur,
        qd: dp * (-d0 / dur) + v0 * d1 + v1 * d4,
        qdd: dp * (-a0 / (dur * dur)) + (v0 * a1 + v1 * a4) / dur,
    }
}

const SAMPLES_PER_SEGMENT: usize = 48;
const MAX_TIMING_PASSES: usize = 80;

/// Times a path through `waypoints` so that every sample respects `limits` and the joint
/// limits of `model`; the first and last waypoints are always at rest.
pub fn time_parameterize(
    model: &WamModel,
    waypoints: &[Waypoint],
    limits: &Limits,
) -> Result<Trajectory, WamError> {
    let Some(first) = waypoints.first() else {
        return Err(WamError::TrajectoryInfeasible {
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

    for _ in 0..MAX_TIMING_PASSES {
        let vels = knot_velocities(waypoints, &durs, &rest);
        let mut changed = false;
        for k in 0..n - 1 {
            let (a, b) = (&waypoints[k], &waypoints[k + 1]);
            let dur = durs[k];
            let mut ratio: f64 = 0.0;
            let mut out_of_limits = false;
            let mut prev = points[k];
            for s_i in 1..=SAMPLES_PER_SEGMENT {
                let s = s_i as f64 / SAMPLES_PER_SEGMENT as f64;
                let smp = hermite(&a.q, &vels[k], &b.q, &vels[k + 1], dur, s);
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
            if ratio > 1.0 {
                durs[k] *= ratio * 1.01;
                changed = true;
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
    Err(WamError::TrajectoryInfeasible {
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

/// Knot velocities: zero at rest knots, else the harmonic mean of the neighbouring slopes
/// (zero where they change sign), which keeps each joint monotone between knots.
fn knot_velocities(waypoints: &[Waypoint], durs: &[f64], rest: &[bool]) -> Vec<Joints> {
    let n = waypoints.len();
    (0..n)
        .map(|k| {
            if rest[k] {
                return Joints::zeros();
            }
            let s0 = (waypoints[k].q - waypoints[k - 1].q) / durs[k - 1];
            let s1 = (waypoints[k + 1].q - waypoints[k].q) / durs[k];
            Joints::from_fn(|i, _| {
                if s0[i] * s1[i] <= 0.0 {
                    0.0
                } else {
                    2.0 * s0[i] * s1[i] / (s0[i] + s1[i])
                }
            })
        })
        .collect()
}
