//! `hri arm ...`: forward/inverse kinematics and helix previews for integrators.

use clap::Subcommand;
use nalgebra::{Point3, UnitQuaternion};
use std::fmt::Write as _;
use hri_kinematics::error::{ensure_finite, PlanError};
use hri_kinematics::kinematics::{EndFrame, IkGoal, IkOptions, Joints, Orientation, WamModel, IK_SEED};
use hri_kinematics::motion::{HelixSpec, Planner};

/// Arm tools.
#[derive(Debug, Clone, PartialEq, Subcommand)]
pub enum ArmCommand {
    /// Print the tool-plate pose in the arm's base frame (position in m, then rotation).
    Fk {
        /// The seven joint angles J1..J7 in radians.
        #[arg(
            num_args = 7,
            value_name = "Q",
            allow_negative_numbers = true,
            required = true
        )]
        q: Vec<f64>,
    },
    /// Print a joint solution placing the tool plate at X Y Z (base frame, m), or why none exists.
    Ik {
        #[arg(allow_negative_numbers = true)]
        x: f64,
        #[arg(allow_negative_numbers = true)]
        y: f64,
        #[arg(allow_negative_numbers = true)]
        z: f64,
        /// Roll about x (rad); ROLL PITCH YAW together fix the orientation (R = Rz Ry Rx).
        #[arg(allow_negative_numbers = true, requires = "pitch")]
        roll: Option<f64>,
        /// Pitch about y (rad).
        #[arg(allow_negative_numbers = true, requires = "yaw")]
        pitch: Option<f64>,
        /// Yaw about z (rad).
        #[arg(allow_negative_numbers = true)]
        yaw: Option<f64>,
        /// Seed of the solver's random restarts.
        #[arg(long, default_value_t = 7)]
        seed: u64,
    },
    /// Print the views a helix collection around an object would use (world frame, m).
    Helix {
        /// Object centre x (world, m).
        #[arg(long, default_value_t = 0.55, allow_negative_numbers = true)]
        cx: f64,
        /// Object centre y (world, m).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        cy: f64,
        /// Object centre z (world, m; table top is 0).
        #[arg(long, default_value_t = 0.05, allow_negative_numbers = true)]
        cz: f64,
        /// Helix radius (m).
        #[arg(long, default_value_t = 0.15)]
        radius: f64,
        /// Rise per turn (m).
        #[arg(long, default_value_t = 0.05, allow_negative_numbers = true)]
        pitch: f64,
        /// Number of turns.
        #[arg(long, default_value_t = 0.75)]
        turns: f64,
        /// Number of views.
        #[arg(long, default_value_t = 8)]
        views: usize,
        /// Start height of the camera above the centre (m); defaults to the radius.
        #[arg(long)]
        height: Option<f64>,
    },
}

/// Runs an arm tool, printing its result to stdout.
pub fn run(cmd: ArmCommand) -> Result<(), PlanError> {
    print!("{}", render(&cmd)?);
    Ok(())
}

/// The text `run` prints.
pub fn render(cmd: &ArmCommand) -> Result<String, PlanError> {
    let model = WamModel::wam7();
    let mut out = String::new();
    match cmd {
        ArmCommand::Fk { q } => {
            let q = model.joints_from_slice(q)?;
            let pose = model.fk(&q, EndFrame::Flange);
            write_pose(
                &mut out,
                "tool",
                &pose.translation.vector.into(),
                &pose.rotation,
            );
        }
        ArmCommand::Ik {
            x,
            y,
            z,
            roll,
            pitch,
            yaw,
            seed,
        } => {
            ensure_finite("IK target", &[*x, *y, *z])?;
            let orientation = match (roll, pitch, yaw) {
                (Some(r), Some(p), Some(w)) => {
                    ensure_finite("IK orientation", &[*r, *p, *w])?;
                    Orientation::Full(UnitQuaternion::from_euler_angles(*r, *p, *w))
                }
                (None, None, None) => Orientation::Free,
                _ => {
                    return Err(PlanError::InvalidArgument {
                        name: "orientation".into(),
                        reason: "give all of ROLL PITCH YAW or none".into(),
                    })
                }
            };
            let goal = IkGoal {
                end: EndFrame::Flange,
                position: Point3::new(*x, *y, *z),
                orientation,
            };
            let opts = IkOptions {
                seed: *seed,
                ..IkOptions::default()
            };
            let q = model.ik(&goal, &Joints::from(IK_SEED), &opts)?;
            let _ = writeln!(out, "q (rad): {}", fmt_vec(q.as_slice(), 5));
            let pose = model.fk(&q, EndFrame::Flange);
            write_pose(
                &mut out,
                "reached tool",
                &pose.translation.vector.into(),
                &pose.rotation,
            );
        }
        ArmCommand::Helix {
            cx,
            cy,
            cz,
            radius,
            pitch,
            turns,
            views,
            height,
        } => {
            let mut spec =
                HelixSpec::new(Point3::new(*cx, *cy, *cz), *radius, *pitch, *turns, *views);
            if let Some(h) = height {
                spec.height = *h;
            }
            let planner = Planner::default();
            let (plan, choice) = planner.plan_collection(&spec, &WamModel::home())?;
            let _ = writeln!(
                out,
                "helix around ({cx:.3}, {cy:.3}, {cz:.3}) m: {} views over {:.0} deg, {:.2} s from home",
                plan.views.len(),
                plan.arc_deg,
                plan.trajectory.duration()
            );
            if choice.rank > 0 || !choice.full {
                let _ = writeln!(
                    out,
                    "{}: start {:.0} deg from the shoulder direction, {}, radius {:.3} m, height {:.3} m",
                    if choice.full { "full helix" } else { "reachable arc" },
                    choice.phase_deg,
                    if choice.clockwise { "clockwise" } else { "counter-clockwise" },
                    choice.radius,
                    choice.height
                );
            }
            for v in &plan.views {
                let p = v.camera.translation.vector;
                let _ = writeln!(
                    out,
                    "view {:3}  t {:7.3} s  camera ({}) m  q {}",
                    v.index,
                    v.t,
                    fmt_vec(&[p.x, p.y, p.z], 4),
                    fmt_vec(v.joints.as_slice(), 4)
                );
            }
        }
    }
    Ok(out)
}

/// `x` to `prec` decimals, printing values that round to zero as unsigned zero.
fn fixed(x: f64, prec: usize) -> String {
    let half_ulp = 0.5 * 10f64.powi(-(prec as i32));
    let x = if x.abs() < half_ulp { 0.0 } else { x };
    format!("{x:.prec$}")
}

fn fmt_vec(v: &[f64], prec: usize) -> String {
    v.iter()
        .map(|&x| fixed(x, prec))
        .collect::<Vec<_>>()
        .join(" ")
}

fn write_pose(out: &mut String, what: &str, p: &Point3<f64>, r: &UnitQuaternion<f64>) {
    let (roll, pitch, yaw) = r.euler_angles();
    let m = r.to_rotation_matrix();
    let _ = writeln!(out, "{what} position (m): {}", fmt_vec(&[p.x, p.y, p.z], 5));
    let _ = writeln!(
        out,
        "{what} rotation rpy (rad, R = Rz Ry Rx): {}",
        fmt_vec(&[roll, pitch, yaw], 5)
    );
    let _ = writeln!(
        out,
        "{what} quaternion (w x y z): {}",
        fmt_vec(&[r.w, r.i, r.j, r.k], 5)
    );
    for row in 0..3 {
        let _ = writeln!(
            out,
            "  [{:>8} {:>8} {:>8}]",
            fixed(m[(row, 0)], 5),
            fixed(m[(row, 1)], 5),
            fixed(m[(row, 2)], 5)
        );
    }
}
