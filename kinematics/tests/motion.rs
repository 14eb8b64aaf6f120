//! Motions: helix views keep the object centred, no trajectory sample exceeds a limit, and
//! bad targets are rejected before any motion.

use hri_kinematics::kinematics::{
    EndFrame, Joints, WamModel, DOF, MAX_JOINT_ACCELERATION, MAX_JOINT_VELOCITY, MAX_TOOL_SPEED,
};
use hri_kinematics::motion::{HelixSpec, MarkerKind, Motion, Plan, Planner};
use hri_kinematics::PlanError;
use nalgebra::{Isometry3, Point3};
use std::sync::OnceLock;

/// Eye-in-hand intrinsics assumed for the centring check: 400x400, fx = fy = 300, centre (200, 200).
const W: f64 = 400.0;
const F: f64 = 300.0;
const C: f64 = 200.0;

fn project(camera: &Isometry3<f64>, p: &Point3<f64>) -> Option<(f64, f64)> {
    let pc = camera.inverse_transform_point(p);
    (pc.z > 0.0).then(|| (F * pc.x / pc.z + C, F * pc.y / pc.z + C))
}

fn helix_spec() -> HelixSpec {
    HelixSpec::new(Point3::new(0.55, 0.0, 0.05), 0.15, 0.05, 0.75, 8)
}

/// Plans built once: home -> helix, helix end -> pick, pick end -> hand over, -> home, point at.
fn plans() -> &'static Vec<Plan> {
    static PLANS: OnceLock<Vec<Plan>> = OnceLock::new();
    PLANS.get_or_init(|| {
        let p = Planner::default();
        let mut out = Vec::new();
        let mut q = WamModel::home();
        for m in [
            Motion::CollectHelix(helix_spec()),
            Motion::Pick {
                target: Point3::new(0.5, -0.1, 0.04),
            },
            Motion::HandOver {
                to: Point3::new(1.3, 0.3, 0.5),
            },
            Motion::PointAt {
                target: Point3::new(0.6, 0.25, 0.03),
                standoff: 0.25,
            },
            Motion::Home,
        ] {
            let plan = p
                .plan(&m, &q)
                .unwrap_or_else(|e| panic!("{}: {e}", m.name()));
            q = plan.trajectory.end();
            out.push(plan);
        }
        out
    })
}

#[test]
fn helix_views_keep_the_object_centred() {
    let plan = &plans()[0];
    let spec = helix_spec();
    let model = WamModel::wam7();
    assert_eq!(plan.views.len(), spec.views);
    let mut last_t = -1.0;
    for (k, v) in plan.views.iter().enumerate() {
        assert_eq!(v.index, k);
        assert!(v.t > last_t);
        last_t = v.t;
        // At the view's time the trajectory is at the view's joints and the camera sees the
        // object within 5 % of the image from the centre.
        let s = plan.trajectory.sample(v.t);
        assert!((s.q - v.joints).amax() < 1e-9);
        let cam = model.fk_world(&s.q, EndFrame::Camera);
        let (u, w) = project(&cam, &spec.center).expect("object in front of the camera");
        assert!(
            (u - C).abs() <= 0.05 * W && (w - C).abs() <= 0.05 * W,
            "view {k}: ({u:.1}, {w:.1})"
        );
        // Camera on the helix: radius and height as asked.
        let p = cam.translation.vector;
        let r = ((p.x - spec.center.x).powi(2) + (p.y - spec.center.y).powi(2)).sqrt();
        assert!((r - spec.radius).abs() < 1e-3, "view {k} radius {r}");
    }
    let views = plan.view_markers();
    assert_eq!(views, (0..spec.views).collect::<Vec<_>>());
    // Between views the object stays inside the image, so the tracker never loses it.
    let t_first = plan.views[0].t;
    let mut t = t_first;
    while t < plan.trajectory.duration() {
        let cam = model.fk_world(&plan.trajectory.sample(t).q, EndFrame::Camera);
        let (u, w) = project(&cam, &spec.center).expect("object in front of the camera");
        assert!(
            (0.0..W).contains(&u) && (0.0..W).contains(&w),
            "t {t}: ({u:.1}, {w:.1})"
        );
        t += 0.01;
    }
}

#[test]
fn no_trajectory_sample_exceeds_a_limit() {
    let model = WamModel::wam7();
    let dt = 1e-3;
    for plan in plans() {
        let tr = &plan.trajectory;
        assert!(tr.duration() > 0.0);
        let mut prev: Option<[nalgebra::Vector3<f64>; 4]> = None;
        let mut t = 0.0;
        while t <= tr.duration() + dt {
            let s = tr.sample(t);
            for i in 0..DOF {
                assert!(
                    s.q[i] >= model.lower[i] && s.q[i] <= model.upper[i],
                    "{} q{i} at {t}",
                    plan.name
                );
                assert!(
                    s.qd[i].abs() <= MAX_JOINT_VELOCITY[i],
                    "{} qd{i} = {} at {t}",
                    plan.name,
                    s.qd[i]
                );
                assert!(
                    s.qdd[i].abs() <= MAX_JOINT_ACCELERATION[i],
                    "{} qdd{i} = {} at {t}",
                    plan.name,
                    s.qdd[i]
                );
            }
            let lf = model.link_frames(&s.q);
            let fl = lf.flange();
            let pts = [
                fl.pos,
                fl.compose(&model.flange_from_camera).pos,
                fl.compose(&model.flange_from_grasp).pos,
                lf.elbow(),
            ];
            if let Some(p) = prev {
                for k in 0..4 {
                    let v = (pts[k] - p[k]).norm() / dt;
                    assert!(
                        v <= MAX_TOOL_SPEED,
                        "{} point {k} speed {v} at {t}",
                        plan.name
                    );
                }
            }
            prev = Some(pts);
            t += dt;
        }
        // Starts and ends at rest.
        assert!(tr.sample(0.0).qd.amax() < 1e-12);
        assert!(tr.sample(tr.duration()).qd.amax() < 1e-12);
    }
}

#[test]
fn pick_and_hand_over_reach_their_targets() {
    let model = WamModel::wam7();
    let ps = plans();
    let pick = &ps[1];
    let close = pick
        .markers
        .iter()
        .find(|m| m.kind == MarkerKind::CloseHand)
        .expect("close marker");
    let g = model.fk_world(&pick.trajectory.sample(close.t).q, EndFrame::Grasp);
    assert!((g.translation.vector - nalgebra::Vector3::new(0.5, -0.1, 0.04)).norm() < 1e-3);
    // Tool axis points down at the grasp.
    assert!((g.rotation * nalgebra::Vector3::z()).z < -0.999);
    let hand = &ps[2];
    assert!(hand.markers.iter().any(|m| m.kind == MarkerKind::OpenHand));
    let point = &ps[3];
    let f = model.fk_world(&point.trajectory.end(), EndFrame::Flange);
    let to_target = Point3::new(0.6, 0.25, 0.03) - Point3::from(f.translation.vector);
    assert!((to_target.norm() - 0.25).abs() < 1e-3);
    assert!((f.rotation * nalgebra::Vector3::z()).angle(&to_target) < 0.5_f64.to_radians());
    assert!((ps[4].trajectory.end() - WamModel::home()).amax() < 1e-12);
}

fn reject(m: Motion) -> PlanError {
    match Planner::default().plan(&m, &WamModel::home()) {
        Ok(_) => panic!("{m:?} was accepted"),
        Err(e) => e,
    }
}

#[test]
fn bad_targets_are_rejected_with_reasons() {
    let p = |x, y, z| Point3::new(x, y, z);
    let point = |t| Motion::PointAt {
        target: t,
        standoff: 0.25,
    };
    assert!(matches!(
        reject(point(p(f64::NAN, 0.0, 0.1))),
        PlanError::NonFinite { .. }
    ));
    assert!(matches!(
        reject(point(p(0.5, f64::INFINITY, 0.1))),
        PlanError::NonFinite { .. }
    ));
    assert!(matches!(
        reject(point(p(-0.5, 0.0, 0.1))),
        PlanError::BehindRobot { .. }
    ));
    assert!(matches!(
        reject(point(p(3.0, 0.0, 0.1))),
        PlanError::OutOfWorkspace { .. }
    ));
    assert!(matches!(
        reject(point(p(0.5, 0.0, -0.2))),
        PlanError::OutOfWorkspace { .. }
    ));
    assert!(matches!(
        reject(Motion::PointAt {
            target: p(0.5, 0.0, 0.1),
            standoff: f64::NAN
        }),
        PlanError::NonFinite { .. }
    ));
    assert!(matches!(
        reject(Motion::Pick {
            target: p(-0.4, 0.2, 0.05)
        }),
        PlanError::BehindRobot { .. }
    ));
    assert!(matches!(
        reject(Motion::HandOver {
            to: p(0.5, f64::NAN, 0.3)
        }),
        PlanError::NonFinite { .. }
    ));
    let mut h = helix_spec();
    h.center = p(0.4, 0.0, f64::NEG_INFINITY);
    assert!(matches!(
        reject(Motion::CollectHelix(h)),
        PlanError::NonFinite { .. }
    ));
    let mut h = helix_spec();
    h.radius = 0.9;
    assert!(matches!(
        reject(Motion::CollectHelix(h)),
        PlanError::InvalidArgument { .. }
    ));
    let mut h = helix_spec();
    h.views = 0;
    assert!(matches!(
        reject(Motion::CollectHelix(h)),
        PlanError::InvalidArgument { .. }
    ));
    // Centre within reach, but a wide helix around it leaves the arm's reach almost
    // everywhere: no arc of it keeps enough views, and the refusal says how many it had.
    let h = HelixSpec::new(p(0.95, 0.0, 0.05), 0.35, 0.1, 1.0, 12);
    let e = reject(Motion::CollectHelix(h));
    assert!(matches!(e, PlanError::CollectionInfeasible { views, needed: 8, .. } if views < 8), "{e}");
    assert!(e.to_string().contains("helix views"), "{e}");
}

#[test]
fn planning_rejects_a_start_outside_the_limits() {
    let q = Joints::from([0.0, 0.0, 0.0, 3.5, 0.0, 0.0, 0.0]);
    let e = Planner::default().plan(&Motion::Home, &q);
    assert!(matches!(e, Err(PlanError::OutOfLimits { joint: 4, .. })));
}

#[test]
fn a_flat_object_is_grasped_at_the_clearance_height_and_a_target_under_the_table_is_refused() {
    let model = WamModel::wam7();
    let planner = Planner::default();
    let plan = planner
        .plan(&Motion::Pick { target: Point3::new(0.52, 0.2, 0.008) }, &WamModel::home())
        .expect("flat object pick");
    let close = plan.markers.iter().find(|m| m.kind == MarkerKind::CloseHand).expect("close marker");
    let g = model.fk_world(&plan.trajectory.sample(close.t).q, EndFrame::Grasp);
    let want = nalgebra::Vector3::new(0.52, 0.2, planner.config.table_clearance);
    assert!((g.translation.vector - want).norm() < 1e-3, "grasp at {:?}", g.translation.vector);
    assert!(matches!(reject(Motion::Pick { target: Point3::new(0.5, 0.0, -0.01) }), PlanError::OutOfWorkspace { .. }));
}

/// Helices whose far side leaves the joint space keep a reachable arc (when it has enough
/// views), its views re-indexed from 0 in the order they are reached.
#[test]
fn a_helix_out_of_reach_on_one_side_keeps_a_reachable_arc() {
    let planner = Planner::default();
    let mut cut = 0;
    for x in [0.45, 0.55, 0.65, 0.75] {
        for y in [-0.3, -0.15, 0.0, 0.1, 0.2, 0.3] {
            let spec = HelixSpec::new(Point3::new(x, y, 0.02), 0.2, 0.1, 1.0, 14);
            let Ok(plan) = planner.plan(&Motion::CollectHelix(spec), &WamModel::home()) else { continue };
            assert!(plan.views.len() >= planner.config.min_helix_views.min(14), "{x} {y}: {} views", plan.views.len());
            for (i, v) in plan.views.iter().enumerate() {
                assert_eq!(v.index, i, "views are re-indexed from 0");
            }
            if plan.views.len() < 14 {
                cut += 1;
            }
        }
    }
    assert!(cut > 0, "no helix in the grid kept only an arc");
}

/// An object at the edge of the reach that a straight-down approach cannot reach (pliers at
/// (0.49, -0.58) on a random table) is picked with the hand tilted away from the shoulder.
#[test]
fn a_reach_edge_pick_tilts_the_approach() {
    let model = WamModel::wam7();
    let planner = Planner::default();
    let target = Point3::new(0.493, -0.581, 0.02);
    let plan = planner.plan(&Motion::Pick { target }, &WamModel::home()).expect("reach-edge pick");
    let close = plan.markers.iter().find(|m| m.kind == MarkerKind::CloseHand).expect("close marker");
    let g = model.fk_world(&plan.trajectory.sample(close.t).q, EndFrame::Grasp);
    assert!((g.translation.vector - target.coords).norm() < 1e-3, "grasp at {:?}", g.translation.vector);
    let axis = g.rotation * nalgebra::Vector3::z();
    assert!(axis.z < -0.6, "the hand still points downwards: {axis:?}");
    let mut t = 0.0;
    while t <= plan.trajectory.duration() {
        model.check_joints(&plan.trajectory.sample(t).q).unwrap_or_else(|e| panic!("t {t:.2}: {e}"));
        t += 0.05;
    }
}

/// Through via points the arm keeps moving: ten 0.1 rad steps of the shoulder take well under
/// the time of stopping at each, and no faster than the joint's speed limit allows.
#[test]
fn a_path_through_via_points_is_faster_than_stopping_at_each() {
    use hri_kinematics::trajectory::{time_parameterize, Limits, Waypoint};
    let model = WamModel::wam7();
    let q0 = WamModel::home();
    let q = |k: usize| {
        let mut q = q0;
        q[0] += 0.1 * k as f64;
        q
    };
    let path = |via: bool| -> Vec<Waypoint> {
        (0..=10)
            .map(|k| if via && k > 0 && k < 10 { Waypoint::via(q(k)) } else { Waypoint::stop(q(k)) })
            .collect()
    };
    let limits = Limits::default();
    let via = time_parameterize(&model, &path(true), &limits).expect("via path").duration();
    let stops = time_parameterize(&model, &path(false), &limits).expect("stop path").duration();
    let least = 1.0 / MAX_JOINT_VELOCITY[0];
    assert!(via < 0.75 * stops, "via {via:.2} s against stopping {stops:.2} s");
    assert!(via >= least, "1 rad in {via:.2} s is faster than the speed limit allows");
}

/// A long move between two rests is cut into pieces along the same joint-space line (the
/// spline through them cruises where one quintic would peak at 1.875x its mean speed): it
/// never leaves the line, overshoots or exceeds a limit, and is no slower than one quintic.
#[test]
fn a_long_rest_to_rest_move_cruises_on_its_joint_line() {
    use hri_kinematics::trajectory::{time_parameterize, Limits, Waypoint};
    let model = WamModel::wam7();
    let a = WamModel::home();
    let mut b = a;
    b[4] -= 2.0;
    b[3] -= 0.5;
    let limits = Limits::default();
    let tr = time_parameterize(&model, &[Waypoint::stop(a), Waypoint::stop(b)], &limits).expect("move");
    let one_quintic = 1.875 * 2.0 / (MAX_JOINT_VELOCITY[4] * limits.margin);
    assert!(tr.duration() <= 1.02 * one_quintic, "{:.2} s against {one_quintic:.2} s", tr.duration());
    assert_eq!(tr.arrivals(), [0.0, tr.duration()], "arrivals are those of the two waypoints");
    let mut t = 0.0;
    while t <= tr.duration() {
        let s = tr.sample(t);
        let u = (s.q[4] - a[4]) / (b[4] - a[4]);
        assert!((-1e-9..=1.0 + 1e-9).contains(&u), "joint 4 overshoots at {t:.2} s: {u}");
        assert!((s.q[3] - (a[3] + u * (b[3] - a[3]))).abs() < 1e-6, "off the joint line at {t:.2} s");
        for i in [0, 1, 2, 5, 6] {
            assert!((s.q[i] - a[i]).abs() < 1e-9);
        }
        assert!(s.qd[4].abs() <= MAX_JOINT_VELOCITY[4] && s.qdd[4].abs() <= MAX_JOINT_ACCELERATION[4]);
        t += 1e-3;
    }
}
