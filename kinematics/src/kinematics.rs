//! Barrett WAM 7-DOF kinematics: DH table, joint limits, mounting frames, forward kinematics,
//! geometric Jacobian and damped-least-squares IK with null-space joint-limit avoidance.
//!
//! Frames. The *world* frame has z up with the table top at z = 0; the arm's mounting flange
//! sits at the world origin. The *base* frame is DH frame 0 (libbarrett's base), whose origin
//! is the shoulder (J1/J2 axis intersection), [`SHOULDER_HEIGHT`] above the flange, same axes
//! as the world. The *flange* is the tool plate after joint 7 (z out of the plate). The
//! eye-in-hand *camera* frame has +z along the optical axis, +x right and +y down in the image.

use nalgebra::{
    Isometry3, Matrix3, Matrix6, Point3, Rotation3, SMatrix, SVector, Translation3, Unit,
    UnitQuaternion, Vector3, Vector6,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{FRAC_PI_2, PI};

use crate::error::{ensure_finite, PlanError};

/// Number of joints of the WAM.
pub const DOF: usize = 7;
/// A seed configuration for IK (`hri arm ik`, the tests): elbow bent, wrist mid-range, away
/// from every limit.
pub const IK_SEED: [f64; DOF] = [0.0, 0.4, 0.0, 1.6, -1.6, 0.5, 0.0];
/// A joint vector in radians (J1 first).
pub type Joints = SVector<f64, DOF>;
/// Geometric Jacobian: rows 0..3 linear velocity, rows 3..6 angular velocity, in the base frame.
pub type Jacobian = SMatrix<f64, 6, DOF>;

/// One row of a standard (distal) DH table: `T = Rz(q) Tz(d) Tx(a) Rx(alpha)`, metres/radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhRow {
    pub a: f64,
    pub alpha: f64,
    pub d: f64,
}

/// WAM 7-DOF (with wrist) DH table, standard convention.
///
/// Source: libbarrett `config/wam7w.conf` (`kinematics.moving` plus `toolplate`). Barrett's WAM
/// manual lists the same rows 1-6 and row 7 as `(a 0, alpha 0, d 0.060)`; libbarrett gives row
/// 7 as `(0, -pi/2, 0.0609)` followed by a tool plate `alpha = +pi/2`, which composes to
/// `(0, 0, 0.0609)`. We use libbarrett's 0.0609 m because the driver on the real arm reports
/// tool poses with it, so our poses agree with the robot's own; the manual's 0.060 rounds it.
pub const WAM7_DH: [DhRow; DOF] = [
    DhRow {
        a: 0.0,
        alpha: -FRAC_PI_2,
        d: 0.0,
    }, // J1 base yaw
    DhRow {
        a: 0.0,
        alpha: FRAC_PI_2,
        d: 0.0,
    }, // J2 base pitch
    DhRow {
        a: 0.045,
        alpha: -FRAC_PI_2,
        d: 0.55,
    }, // J3 twist (upper arm 0.55 m)
    DhRow {
        a: -0.045,
        alpha: FRAC_PI_2,
        d: 0.0,
    }, // J4 elbow
    DhRow {
        a: 0.0,
        alpha: -FRAC_PI_2,
        d: 0.30,
    }, // J5 wrist yaw (forearm 0.30 m)
    DhRow {
        a: 0.0,
        alpha: FRAC_PI_2,
        d: 0.0,
    }, // J6 wrist pitch
    DhRow {
        a: 0.0,
        alpha: 0.0,
        d: 0.0609,
    }, // J7 wrist twist + tool plate
];

/// Lower joint limits (rad), Barrett WAM manual.
pub const JOINT_LOWER: [f64; DOF] = [-2.6, -2.0, -2.8, -0.9, -4.76, -1.6, -3.0];
/// Upper joint limits (rad), Barrett WAM manual; J4 up to pi so the standard home is inside.
pub const JOINT_UPPER: [f64; DOF] = [2.6, 2.0, 2.8, PI, 1.24, 1.6, 3.0];
/// libbarrett's standard home (arm folded against its stops); J4 is libbarrett's 3.14, not pi.
#[allow(clippy::approx_constant)]
pub const HOME: [f64; DOF] = [0.0, -1.9, 0.0, 3.14, 0.0, 0.0, 0.0];
/// Joint speed limits (rad/s) we plan within: conservative for a person next to the arm.
pub const MAX_JOINT_VELOCITY: [f64; DOF] = [1.0, 1.0, 1.5, 1.5, 2.0, 2.0, 2.0];
/// Joint acceleration limits (rad/s^2) we plan within.
pub const MAX_JOINT_ACCELERATION: [f64; DOF] = [2.0, 2.0, 3.0, 3.0, 5.0, 5.0, 5.0];
/// Cartesian speed limit (m/s) at the tool, camera and elbow; Barrett's safety board faults
/// at 1.0 m/s at the elbow.
pub const MAX_TOOL_SPEED: f64 = 0.5;
/// Height of the shoulder (DH frame 0) above the mounting flange on the table, metres.
pub const SHOULDER_HEIGHT: f64 = 0.346;
/// Grasp centre of the BarrettHand along the flange z axis (approximate; measure on the hand).
pub const GRASP_OFFSET: f64 = 0.15;
/// Eye-in-hand camera position on the flange (metres): beside the hand, optical axis parallel
/// to the tool axis, image x along flange x.
pub const CAMERA_MOUNT: [f64; 3] = [0.0, -0.07, 0.04];

/// A rigid transform kept as a rotation matrix and a translation (cheap to compose).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    pub rot: Matrix3<f64>,
    pub pos: Vector3<f64>,
}

impl Frame {
    /// The identity transform.
    pub fn identity() -> Self {
        Self {
            rot: Matrix3::identity(),
            pos: Vector3::zeros(),
        }
    }

    /// A pure translation.
    pub fn translation(x: f64, y: f64, z: f64) -> Self {
        Self {
            rot: Matrix3::identity(),
            pos: Vector3::new(x, y, z),
        }
    }

    /// `self * other`.
    pub fn compose(&self, other: &Frame) -> Frame {
        Frame {
            rot: self.rot * other.rot,
            pos: self.rot * other.pos + self.pos,
        }
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Frame {
        let rt = self.rot.transpose();
        Frame {
            rot: rt,
            pos: -(rt * self.pos),
        }
    }

    /// The transform of one standard DH row at joint angle `q`.
    pub fn dh(row: &DhRow, q: f64) -> Frame {
        let (st, ct) = q.sin_cos();
        let (sa, ca) = row.alpha.sin_cos();
        Frame {
            rot: Matrix3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca),
            pos: Vector3::new(row.a * ct, row.a * st, row.d),
        }
    }

    /// As an nalgebra isometry.
    pub fn to_isometry(&self) -> Isometry3<f64> {
        let r = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.rot));
        Isometry3::from_parts(Translation3::from(self.pos), r)
    }

    /// From an nalgebra isometry.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        Frame {
            rot: iso.rotation.to_rotation_matrix().into_inner(),
            pos: iso.translation.vector,
        }
    }

    /// The z axis (tool axis / optical axis) of this frame.
    pub fn z_axis(&self) -> Vector3<f64> {
        self.rot.column(2).into_owned()
    }
}

/// Which frame rigidly attached to link 7 a pose or IK goal refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndFrame {
    /// The tool plate.
    Flange,
    /// The BarrettHand grasp centre.
    Grasp,
    /// The eye-in-hand camera (optical frame).
    Camera,
}

/// How the orientation of the end frame is constrained in an IK goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Orientation {
    /// Position only.
    Free,
    /// The end frame's z axis points along this direction; roll about it is free.
    Axis(Unit<Vector3<f64>>),
    /// Full orientation.
    Full(UnitQuaternion<f64>),
}

/// An IK goal expressed in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkGoal {
    pub end: EndFrame,
    pub position: Point3<f64>,
    pub orientation: Orientation,
}

/// Parameters of the damped-least-squares solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOptions {
    /// Iterations per start.
    pub max_iterations: usize,
    /// Extra random starts after the seed fails.
    pub restarts: usize,
    /// Position tolerance, metres.
    pub position_tolerance: f64,
    /// Orientation tolerance, radians.
    pub orientation_tolerance: f64,
    /// Damping factor lambda of `J^T (J J^T + lambda^2 I)^-1`.
    pub damping: f64,
    /// Gain of the null-space step away from the joint limits.
    pub null_space_gain: f64,
    /// Seed of the random restarts.
    pub seed: u64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            max_iterations: 200,
            restarts: 40,
            position_tolerance: 1e-4,
            orientation_tolerance: 1e-3,
            damping: 0.01,
            null_space_gain: 0.05,
            seed: 7,
        }
    }
}

/// The WAM's kinematic model: DH table, limits and the frames attached to the world and link 7.
#[derive(Debug, Clone, PartialEq)]
pub struct WamModel {
    pub dh: [DhRow; DOF],
    pub lower: Joints,
    pub upper: Joints,
    /// Base (shoulder) frame in the world frame.
    pub world_from_base: Frame,
    /// Grasp centre in the flange frame.
    pub flange_from_grasp: Frame,
    /// Camera optical frame in the flange frame.
    pub flange_from_camera: Frame,
}

impl Default for WamModel {
    fn default() -> Self {
        Self::wam7()
    }
}

/// Forward kinematics of one configuration: every DH frame in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkFrames {
    /// `frames[0]` is the base, `frames[k]` the frame after joint k, `frames[7]` the flange.
    pub frames: [Frame; DOF + 1],
}

impl LinkFrames {
    /// The tool plate in the base frame.
    pub fn flange(&self) -> Frame {
        self.frames[DOF]
    }

    /// The elbow (J4 axis point) in the base frame, where Barrett's safety board checks speed.
    pub fn elbow(&self) -> Vector3<f64> {
        self.frames[3].pos
    }
}

impl WamModel {
    /// The standard WAM 7-DOF on the table with the eye-in-hand camera and a BarrettHand.
    pub fn wam7() -> Self {
        Self {
            dh: WAM7_DH,
            lower: Joints::from(JOINT_LOWER),
            upper: Joints::from(JOINT_UPPER),
            world_from_base: Frame::translation(0.0, 0.0, SHOULDER_HEIGHT),
            flange_from_grasp: Frame::translation(0.0, 0.0, GRASP_OFFSET),
            flange_from_camera: Frame::translation(
                CAMERA_MOUNT[0],
                CAMERA_MOUNT[1],
                CAMERA_MOUNT[2],
            ),
        }
    }

    /// The home configuration.
    pub fn home() -> Joints {
        Joints::from(HOME)
    }

    /// The fixed transform from the flange to `end`.
    pub fn end_offset(&self, end: EndFrame) -> Frame {
        match end {
            EndFrame::Flange => Frame::identity(),
            EndFrame::Grasp => self.flange_from_grasp,
            EndFrame::Camera => self.flange_from_camera,
        }
    }

    /// Rejects non-finite joints and joints outside the limits, never clamping.
    pub fn check_joints(&self, q: &Joints) -> Result<(), PlanError> {
        ensure_finite("joint vector", q.as_slice())?;
        for i in 0..DOF {
            if q[i] < self.lower[i] || q[i] > self.upper[i] {
                return Err(PlanError::OutOfLimits {
                    joint: i + 1,
                    value: q[i],
                    lower: self.lower[i],
                    upper: self.upper[i],
                });
            }
        }
        Ok(())
    }

    /// Builds a joint vector from a slice, checking length, finiteness and limits.
    pub fn joints_from_slice(&self, q: &[f64]) -> Result<Joints, PlanError> {
        if q.len() != DOF {
            return Err(PlanError::WrongDof {
                expected: DOF,
                got: q.len(),
            });
        }
        let j = Joints::from_column_slice(q);
        self.check_joints(&j)?;
        Ok(j)
    }

    /// Forward kinematics for every link, in the base frame.
    pub fn link_frames(&self, q: &Joints) -> LinkFrames {
        let mut frames = [Frame::identity(); DOF + 1];
        for i in 0..DOF {
            frames[i + 1] = frames[i].compose(&Frame::dh(&self.dh[i], q[i]));
        }
        LinkFrames { frames }
    }

    /// Pose of `end` in the base frame.
    pub fn fk_frame(&self, q: &Joints, end: EndFrame) -> Frame {
        self.link_frames(q).flange().compose(&self.end_offset(end))
    }

    /// Pose of `end` in the base frame, as an isometry.
    pub fn fk(&self, q: &Joints, end: EndFrame) -> Isometry3<f64> {
        self.fk_frame(q, end).to_isometry()
    }

    /// Pose of `end` in the world frame.
    pub fn fk_world(&self, q: &Joints, end: EndFrame) -> Isometry3<f64> {
        self.world_from_base
            .compose(&self.fk_frame(q, end))
            .to_isometry()
    }

    /// A world point in the base frame.
    pub fn world_to_base(&self, p: &Point3<f64>) -> Point3<f64> {
        let inv = self.world_from_base.inverse();
        Point3::from(inv.rot * p.coords + inv.pos)
    }

    /// A world direction in the base frame.
    pub fn world_dir_to_base(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.world_from_base.rot.transpose() * v
    }

    /// Geometric Jacobian of the origin of `end`, in the base frame.
    pub fn jacobian(&self, q: &Joints, end: EndFrame) -> Jacobian {
        let lf = self.link_frames(q);
        let e = lf.flange().compose(&self.end_offset(end));
        jacobian_at(&lf, &e.pos)
    }

    /// Solves IK by damped least squares from `seed`, then from seeded random starts.
    ///
    /// Returns a configuration inside the limits whose `end` pose meets the goal within the
    /// tolerances; `OutOfLimits` when the goal is met only outside them, `Unreachable` when no
    /// start converges. The iterate is projected onto the joint box between steps (projected
    /// descent), but the answer is always checked against the goal: nothing is clamped into a
    /// "solution" that misses it.
    pub fn ik(&self, goal: &IkGoal, seed: &Joints, opts: &IkOptions) -> Result<Joints, PlanError> {
        self.ik_counted(goal, seed, opts, true).0
    }

    /// [`WamModel::ik`] that also returns the descent iterations it spent (planners budget
    /// their searches with it); without `diagnose` it skips the descent outside the limits
    /// that tells a joint-limit miss from an unreachable pose, and says only `Unreachable`.
    pub fn ik_counted(
        &self,
        goal: &IkGoal,
        seed: &Joints,
        opts: &IkOptions,
        diagnose: bool,
    ) -> (Result<Joints, PlanError>, usize) {
        let mut iterations = 0;
        let r = self.ik_inner(goal, seed, opts, diagnose, &mut iterations);
        (r, iterations)
    }

    fn ik_inner(
        &self,
        goal: &IkGoal,
        seed: &Joints,
        opts: &IkOptions,
        diagnose: bool,
        iterations: &mut usize,
    ) -> Result<Joints, PlanError> {
        ensure_finite("IK target position", goal.position.coords.as_slice())?;
        match goal.orientation {
            Orientation::Free => {}
            Orientation::Axis(a) => ensure_finite("IK target axis", a.as_slice())?,
            Orientation::Full(r) => ensure_finite("IK target orientation", r.coords.as_slice())?,
        }
        ensure_finite("IK seed", seed.as_slice())?;
        let offset = self.end_offset(goal.end);
        let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
        let mut best_err = (f64::INFINITY, f64::INFINITY);
        for attempt in 0..=opts.restarts {
            let start = if attempt == 0 {
                self.wrap_into_limits(*seed)
            } else {
                Joints::from_fn(|i, _| {
                    let span = self.upper[i] - self.lower[i];
                    rng.gen_range((self.lower[i] + 0.02 * span)..(self.upper[i] - 0.02 * span))
                })
            };
            let (q, ep, er, converged) = self.dls(goal, &offset, start, opts, true, iterations);
            if converged && self.check_joints(&q).is_ok() {
                return Ok(q);
            }
            if ep + er < best_err.0 + best_err.1 {
                best_err = (ep, er);
            }
        }
        if diagnose {
            // No solution inside the limits: say whether one exists outside them.
            let free = IkOptions {
                null_space_gain: 0.0,
                max_iterations: opts.max_iterations * 2,
                ..*opts
            };
            let (q, _, _, converged) = self.dls(goal, &offset, *seed, &free, false, iterations);
            if converged {
                let q = self.wrap_into_limits(q);
                self.check_joints(&q)?;
                return Ok(q);
            }
        }
        Err(PlanError::Unreachable {
            reason: format!(
                "no IK solution from the seed and {} restarts",
                opts.restarts
            ),
            position_error_m: best_err.0,
            orientation_error_deg: best_err.1.to_degrees(),
        })
    }

    /// Replaces each out-of-limit angle by its 2-pi equivalent when that one is inside the
    /// limits (the same physical pose; not a clamp).
    pub fn wrap_into_limits(&self, mut q: Joints) -> Joints {
        use std::f64::consts::TAU;
        for i in 0..DOF {
            for alt in [q[i] - TAU, q[i] + TAU] {
                if (q[i] < self.lower[i] || q[i] > self.upper[i])
                    && alt >= self.lower[i]
                    && alt <= self.upper[i]
                {
                    q[i] = alt;
                }
            }
        }
        q
    }

    /// One damped-least-squares descent; returns (q, position error, orientation error, converged).
    fn dls(
        &self,
        goal: &IkGoal,
        offset: &Frame,
        mut q: Joints,
        opts: &IkOptions,
        bounded: bool,
        iterations: &mut usize,
    ) -> (Joints, f64, f64, bool) {
        let lambda2 = opts.damping * opts.damping;
        let mut ep = f64::INFINITY;
        let mut er = f64::INFINITY;
        let refine_from = opts.max_iterations * 2 / 3;
        for it in 0..opts.max_iterations {
            *iterations += 1;
            let lf = self.link_frames(&q);
            let end = lf.flange().compose(offset);
            let (e, p_err, r_err) = pose_error(goal, &end);
            ep = p_err;
            er = r_err;
            if !(ep.is_finite() && er.is_finite()) {
                return (q, ep, er, false);
            }
            if ep < opts.position_tolerance && er < opts.orientation_tolerance {
                return (q, ep, er, true);
            }
            let mut j = jacobian_at(&lf, &end.pos);
            match goal.orientation {
                Orientation::Free => j.fixed_rows_mut::<3>(3).fill(0.0),
                Orientation::Axis(_) => {
                    let z = end.z_axis();
                    let proj = Matrix3::identity() - z * z.transpose();
                    let jw = proj * j.fixed_rows::<3>(3);
                    j.fixed_rows_mut::<3>(3).copy_from(&jw);
                }
                Orientation::Full(_) => {}
            }
            let z = Joints::from_fn(|i, _| {
                let mid = 0.5 * (self.upper[i] + self.lower[i]);
                let half = 0.5 * (self.upper[i] - self.lower[i]);
                let u = ((q[i] - mid) / half).clamp(-1.5, 1.5);
                // The last third refines the task alone, so a solution near a limit converges.
                let gain = if it < refine_from {
                    opts.null_space_gain
                } else {
                    0.0
                };
                -gain * u * u * u
            });
            // Active set: a joint resting on a limit whose step points outwards is frozen
            // (its column removed) and the step recomputed for the others.
            let mut dq = Joints::zeros();
            for _pass in 0..3 {
                let a: Matrix6<f64> = j * j.transpose() + Matrix6::identity() * lambda2;
                let Some(chol) = a.cholesky() else {
                    return (q, ep, er, false);
                };
                let dq_task = j.transpose() * chol.solve(&e);
                let dq_null = z - j.transpose() * chol.solve(&(j * z));
                dq = dq_task + dq_null;
                if !bounded {
                    break;
                }
                let mut frozen = false;
                for i in 0..DOF {
                    let at_low = q[i] + dq[i] < self.lower[i] && q[i] <= self.lower[i] + 1e-9;
                    let at_high = q[i] + dq[i] > self.upper[i] && q[i] >= self.upper[i] - 1e-9;
                    if (at_low || at_high) && j.column(i).amax() > 0.0 {
                        j.column_mut(i).fill(0.0);
                        frozen = true;
                    }
                }
                if !frozen {
                    break;
                }
            }
            let m = dq.amax();
            if m > 0.3 {
                dq *= 0.3 / m;
            }
            q += dq;
            if bounded {
                for i in 0..DOF {
                    q[i] = q[i].clamp(self.lower[i], self.upper[i]);
                }
            }
        }
        (q, ep, er, false)
    }
}

/// Geometric Jacobian of point `p` given the link frames, in the base frame.
fn jacobian_at(lf: &LinkFrames, p: &Vector3<f64>) -> Jacobian {
    let mut j = Jacobian::zeros();
    for i in 0..DOF {
        let f = &lf.frames[i];
        let z = f.z_axis();
        let lin = z.cross(&(p - f.pos));
        j.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
        j.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
    }
    j
}

/// Task-space error (clamped step target), position error norm, orientation error angle.
fn pose_error(goal: &IkGoal, end: &Frame) -> (Vector6<f64>, f64, f64) {
    let dp = goal.position.coords - end.pos;
    let dr = match goal.orientation {
        Orientation::Free => Vector3::zeros(),
        Orientation::Axis(axis) => {
            let z = end.z_axis();
            let c = z.cross(&axis);
            let s = c.norm();
            let cosang = z.dot(&axis);
            let ang = s.atan2(cosang);
            if s > 1e-12 {
                c * (ang / s)
            } else if cosang < 0.0 {
                let perp = if z.x.abs() < 0.9 {
                    Vector3::x()
                } else {
                    Vector3::y()
                };
                z.cross(&perp).normalize() * PI
            } else {
                Vector3::zeros()
            }
        }
        Orientation::Full(r) => {
            let rd = r.to_rotation_matrix().into_inner();
            Rotation3::from_matrix_unchecked(rd * end.rot.transpose()).scaled_axis()
        }
    };
    let pn = dp.norm();
    let rn = dr.norm();
    let dp_c = if pn > 0.1 { dp * (0.1 / pn) } else { dp };
    let dr_c = if rn > 0.5 { dr * (0.5 / rn) } else { dr };
    let mut e = Vector6::zeros();
    e.fixed_rows_mut::<3>(0).copy_from(&dp_c);
    e.fixed_rows_mut::<3>(3).copy_from(&dr_c);
    (e, pn, rn)
}

/// Angle (rad) between two rotations.
pub fn rotation_angle(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    a.angle_to(b)
}

/// A camera orientation in the base/world frame whose optical axis is `forward` with the image
/// y axis as close to `down` as possible (x right, y down, z forward).
pub fn look_rotation(forward: &Vector3<f64>, down: &Vector3<f64>) -> Option<UnitQuaternion<f64>> {
    let z = forward.try_normalize(1e-12)?;
    let x = z.cross(&-down).try_normalize(1e-9)?;
    let y = z.cross(&x);
    let m = Matrix3::from_columns(&[x, y, z]);
    Some(UnitQuaternion::from_rotation_matrix(
        &Rotation3::from_matrix_unchecked(m),
    ))
}
