//! Kinematics: FK against hand-computed poses, Jacobian against finite differences, IK round
//! trips and IK rejections.

use hri_kinematics::kinematics::{EndFrame, IkGoal, IkOptions, Joints, Orientation, WamModel, DOF, IK_SEED};
use hri_kinematics::PlanError;
use nalgebra::{Point3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::FRAC_PI_2;

/// Rotation about +y, the axis of J2 and J4 when J1 = J3 = 0.
fn ry(t: f64, v: Vector3<f64>) -> Vector3<f64> {
    Vector3::new(
        v.x * t.cos() + v.z * t.sin(),
        v.y,
        -v.x * t.sin() + v.z * t.cos(),
    )
}

fn assert_close(a: &Vector3<f64>, b: &Vector3<f64>, tol: f64) {
    assert!((a - b).norm() < tol, "{a:?} vs {b:?}");
}

fn random_q(model: &WamModel, rng: &mut ChaCha8Rng) -> Joints {
    Joints::from_fn(|i, _| rng.gen_range(model.lower[i]..model.upper[i]))
}

#[test]
fn fk_zero_pose_is_straight_up() {
    let m = WamModel::wam7();
    let q = Joints::zeros();
    let tool = m.fk(&q, EndFrame::Flange);
    // 0.55 upper arm + 0.30 forearm + 0.0609 wrist; the +-0.045 elbow offsets cancel.
    assert_close(
        &tool.translation.vector,
        &Vector3::new(0.0, 0.0, 0.9109),
        1e-12,
    );
    assert!(tool.rotation.angle() < 1e-12);
    let lf = m.link_frames(&q);
    assert_close(&lf.elbow(), &Vector3::new(0.045, 0.0, 0.55), 1e-12);
    let cam = m.fk(&q, EndFrame::Camera);
    assert_close(
        &cam.translation.vector,
        &Vector3::new(0.0, -0.07, 0.9509),
        1e-12,
    );
    let world = m.fk_world(&q, EndFrame::Flange);
    assert_close(
        &world.translation.vector,
        &Vector3::new(0.0, 0.0, 0.9109 + 0.346),
        1e-12,
    );
}

#[test]
fn fk_home_pose_matches_planar_hand_computation() {
    let m = WamModel::wam7();
    let q = WamModel::home();
    let (q2, q4) = (q[1], q[3]);
    // With J1 = J3 = J5..J7 = 0 the arm is planar: shoulder -> elbow (0.045, 0, 0.55), then the
    // forearm (-0.045, 0, 0.30 + 0.0609) turned by J4, everything turned by J2, both about +y.
    let hand = ry(
        q2,
        Vector3::new(0.045, 0.0, 0.55) + ry(q4, Vector3::new(-0.045, 0.0, 0.3609)),
    );
    assert_close(&hand, &Vector3::new(-0.208295, 0.0, 0.024554), 1e-6);
    let tool = m.fk(&q, EndFrame::Flange);
    assert_close(&tool.translation.vector, &hand, 1e-12);
    let expect = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), q2 + q4);
    assert!(tool.rotation.angle_to(&expect) < 1e-12);
}

#[test]
fn fk_joint1_turns_the_arm_about_z() {
    let m = WamModel::wam7();
    let q = Joints::from([FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, 0.0, 0.0, 0.0]);
    // Elbow at 90 deg: forearm (-0.045, 0, 0.3609) -> (0.3609, 0, 0.045); then J1 turns x into y.
    let tool = m.fk(&q, EndFrame::Flange);
    assert_close(
        &tool.translation.vector,
        &Vector3::new(0.0, 0.4059, 0.595),
        1e-12,
    );
}

#[test]
fn jacobian_matches_finite_differences() {
    let m = WamModel::wam7();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let h = 1e-6;
    for _ in 0..25 {
        let q = random_q(&m, &mut rng);
        for end in [EndFrame::Flange, EndFrame::Camera, EndFrame::Grasp] {
            let j = m.jacobian(&q, end);
            let f0 = m.fk_frame(&q, end);
            for i in 0..DOF {
                let mut qp = q;
                qp[i] += h;
                let f1 = m.fk_frame(&qp, end);
                let lin = (f1.pos - f0.pos) / h;
                let d = f1.rot * f0.rot.transpose();
                let dr = Vector3::new(
                    d[(2, 1)] - d[(1, 2)],
                    d[(0, 2)] - d[(2, 0)],
                    d[(1, 0)] - d[(0, 1)],
                ) / (2.0 * h);
                assert!(
                    (lin - j.fixed_view::<3, 1>(0, i)).norm() < 1e-5,
                    "linear column {i}"
                );
                assert!(
                    (dr - j.fixed_view::<3, 1>(3, i)).norm() < 1e-5,
                    "angular column {i}"
                );
            }
        }
    }
}

#[test]
fn ik_round_trip_on_1000_random_reachable_poses() {
    let m = WamModel::wam7();
    let opts = IkOptions::default();
    let seed = Joints::from(IK_SEED);
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let mut worst_p: f64 = 0.0;
    let mut worst_r: f64 = 0.0;
    for n in 0..1000 {
        let q = random_q(&m, &mut rng);
        let pose = m.fk(&q, EndFrame::Flange);
        let goal = IkGoal {
            end: EndFrame::Flange,
            position: pose.translation.vector.into(),
            orientation: Orientation::Full(pose.rotation),
        };
        let sol = m
            .ik(&goal, &seed, &opts)
            .unwrap_or_else(|e| panic!("pose {n} (q {q:?}): {e}"));
        m.check_joints(&sol)
            .unwrap_or_else(|e| panic!("pose {n}: {e}"));
        let got = m.fk(&sol, EndFrame::Flange);
        worst_p = worst_p.max((got.translation.vector - pose.translation.vector).norm());
        worst_r = worst_r.max(got.rotation.angle_to(&pose.rotation).to_degrees());
    }
    assert!(worst_p < 1e-3, "worst position error {worst_p} m");
    assert!(worst_r < 0.5, "worst orientation error {worst_r} deg");
}

#[test]
fn ik_axis_goal_aims_the_camera() {
    let m = WamModel::wam7();
    let target = Point3::new(0.5, 0.1, -0.3);
    let cam = Point3::new(0.35, 0.0, -0.1);
    let axis = nalgebra::Unit::new_normalize(target - cam);
    let goal = IkGoal {
        end: EndFrame::Camera,
        position: cam,
        orientation: Orientation::Axis(axis),
    };
    let q = m
        .ik(&goal, &Joints::from(IK_SEED), &IkOptions::default())
        .expect("camera goal");
    let f = m.fk_frame(&q, EndFrame::Camera);
    assert!((f.pos - cam.coords).norm() < 1e-3);
    assert!(f.z_axis().angle(&axis) < 0.5_f64.to_radians());
}

#[test]
fn ik_rejects_bad_and_unreachable_goals() {
    let m = WamModel::wam7();
    let seed = Joints::from(IK_SEED);
    let opts = IkOptions {
        restarts: 4,
        ..IkOptions::default()
    };
    let nan = IkGoal {
        end: EndFrame::Flange,
        position: Point3::new(f64::NAN, 0.0, 0.5),
        orientation: Orientation::Free,
    };
    assert!(matches!(
        m.ik(&nan, &seed, &opts),
        Err(PlanError::NonFinite { .. })
    ));
    let inf = IkGoal {
        position: Point3::new(0.3, f64::INFINITY, 0.5),
        ..nan
    };
    assert!(matches!(
        m.ik(&inf, &seed, &opts),
        Err(PlanError::NonFinite { .. })
    ));
    let far = IkGoal {
        position: Point3::new(2.0, 0.0, 0.0),
        ..nan
    };
    assert!(matches!(
        m.ik(&far, &seed, &opts),
        Err(PlanError::Unreachable { .. })
    ));
}

#[test]
fn ik_reports_out_of_limits_instead_of_clamping() {
    let mut m = WamModel::wam7();
    let q = Joints::from([1.0, 0.5, 0.3, 1.2, -0.5, 0.6, 0.2]);
    let pose = m.fk(&q, EndFrame::Flange);
    m.lower = Joints::repeat(-0.05);
    m.upper = Joints::repeat(0.05);
    let goal = IkGoal {
        end: EndFrame::Flange,
        position: pose.translation.vector.into(),
        orientation: Orientation::Full(pose.rotation),
    };
    let r = m.ik(
        &goal,
        &Joints::zeros(),
        &IkOptions {
            restarts: 3,
            ..IkOptions::default()
        },
    );
    assert!(matches!(r, Err(PlanError::OutOfLimits { .. })), "{r:?}");
}

#[test]
fn joint_checks_reject_bad_vectors() {
    let m = WamModel::wam7();
    assert!(matches!(
        m.joints_from_slice(&[0.0; 6]),
        Err(PlanError::WrongDof { got: 6, .. })
    ));
    assert!(matches!(
        m.joints_from_slice(&[0.0, 0.0, 0.0, 3.5, 0.0, 0.0, 0.0]),
        Err(PlanError::OutOfLimits { joint: 4, .. })
    ));
    assert!(matches!(
        m.joints_from_slice(&[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Err(PlanError::NonFinite { .. })
    ));
    assert!(m.check_joints(&WamModel::home()).is_ok());
}
