//! Collection planning: where the asked helix is out of reach, the planner finds another helix
//! or keeps a reachable arc of one, and refuses with the best arc's views when none has enough.
//! Every test checks every planned waypoint (joint limits, table clearance), the views'
//! re-indexing and the arc angle.

use hri_kinematics::kinematics::{EndFrame, IkGoal, IkOptions, Joints, Orientation, WamModel};
use hri_kinematics::motion::{HelixChoice, HelixSpec, Motion, Plan, Planner};
use hri_kinematics::PlanError;
use nalgebra::{Point3, Unit, Vector3};

/// The interaction's former default collection helix around `center` (radius 0.15 m, pitch
/// 0.03 m, 0.75 turns, 14 views, camera 45 degrees above the object; now 0.5 turns, 10 views).
fn default_spec(x: f64, y: f64, z: f64) -> HelixSpec {
    HelixSpec::new(Point3::new(x, y, z), 0.15, 0.03, 0.75, 14)
}

/// The helix as the planner walked it before the search: forward seed with restarts at the
/// first waypoint, then each waypoint tracked from the last; the first failure refuses it.
fn walk_as_asked(p: &Planner, spec: &HelixSpec) -> Result<Vec<(Option<usize>, Joints)>, PlanError> {
    let model = &p.model;
    let mut seed = p.forward_seed(&spec.center);
    let mut out = Vec::new();
    for (k, hp) in p.helix_waypoints(spec)?.iter().enumerate() {
        let axis = model.world_dir_to_base(&(spec.center - hp.camera));
        let goal = IkGoal {
            end: EndFrame::Camera,
            position: model.world_to_base(&hp.camera),
            orientation: Orientation::Axis(Unit::new_normalize(axis)),
        };
        let opts = IkOptions {
            restarts: if k == 0 { p.config.ik.restarts } else { 0 },
            ..p.config.ik
        };
        let q = model.ik(&goal, &seed, &opts)?;
        if k > 0 && (q - seed).amax() > p.config.max_waypoint_jump {
            return Err(PlanError::HelixInfeasible {
                waypoint: k,
                view: hp.view,
                reason: "branch flip".into(),
            });
        }
        seed = q;
        out.push((hp.view, q));
    }
    Ok(out)
}

/// Heights (world z) of the camera, elbow, wrist, flange and grasp centre at `q`.
fn heights(model: &WamModel, q: &Joints) -> [f64; 5] {
    let lf = model.link_frames(q);
    let w = |v: Vector3<f64>| (model.world_from_base.rot * v + model.world_from_base.pos).z;
    let fl = lf.flange();
    [
        w(fl.compose(&model.flange_from_camera).pos),
        w(lf.frames[3].pos),
        w(lf.frames[5].pos),
        w(fl.pos),
        w(fl.compose(&model.flange_from_grasp).pos),
    ]
}

/// Checks a collection plan: every waypoint inside the limits and above the table clearance,
/// the whole collection above the table top, views 0..n-1 in marker order, each looking at
/// the centre, and `arc_deg` the angle the view cameras span about the centre's vertical.
fn check_collection(p: &Planner, spec: &HelixSpec, plan: &Plan) {
    let model = &p.model;
    let clearance = p.config.table_clearance;
    let tr = &plan.trajectory;
    // Arrival 0 is the start pose (the arm's current joints), not planned.
    for (i, &t) in tr.arrivals().iter().enumerate().skip(1) {
        let q = tr.sample(t).q;
        model.check_joints(&q).unwrap_or_else(|e| panic!("waypoint {i}: {e}"));
        for (what, z) in ["camera", "elbow", "wrist", "flange", "hand"].iter().zip(heights(model, &q)) {
            assert!(z >= clearance - 1e-9, "waypoint {i}: {what} at z = {z:.3} m");
        }
    }
    let first = plan.views.first().expect("views").t;
    let mut t = first;
    while t <= tr.duration() {
        let q = tr.sample(t).q;
        model.check_joints(&q).unwrap_or_else(|e| panic!("t {t:.2}: {e}"));
        assert!(heights(model, &q).iter().all(|z| *z >= 0.0), "t {t:.2}: under the table");
        t += 0.02;
    }
    let marks = plan.view_markers();
    assert_eq!(marks, (0..plan.views.len()).collect::<Vec<_>>(), "view markers re-indexed");
    let mut angle = 0.0;
    let mut last_az: Option<f64> = None;
    let mut last_t = -1.0;
    for (i, v) in plan.views.iter().enumerate() {
        assert_eq!(v.index, i);
        assert!(v.t > last_t);
        last_t = v.t;
        assert!((tr.sample(v.t).q - v.joints).amax() < 1e-9);
        let c = v.camera.translation.vector;
        let axis = v.camera.rotation * Vector3::z();
        let to_center = spec.center.coords - c;
        assert!(axis.angle(&to_center) < 0.5_f64.to_radians(), "view {i} looks away");
        let az = (c.y - spec.center.y).atan2(c.x - spec.center.x);
        if let Some(prev) = last_az {
            let mut d = az - prev;
            while d > std::f64::consts::PI {
                d -= std::f64::consts::TAU;
            }
            while d < -std::f64::consts::PI {
                d += std::f64::consts::TAU;
            }
            angle += d.abs();
        }
        last_az = Some(az);
    }
    assert!(plan.arc_deg > 0.0);
    assert!((angle.to_degrees() - plan.arc_deg).abs() < 0.5, "arc {} vs views {}", plan.arc_deg, angle.to_degrees());
}

fn collect(p: &Planner, spec: &HelixSpec) -> (Plan, HelixChoice) {
    let (plan, choice) = p
        .plan_collection(spec, &WamModel::home())
        .unwrap_or_else(|e| panic!("{:?}: {e}", spec.center));
    check_collection(p, spec, &plan);
    assert_eq!(choice.views, plan.views.len());
    assert!(choice.ik_iterations <= p.config.collect.max_ik_iterations + 50_000, "{choice:?}");
    (plan, choice)
}

#[test]
fn a_reachable_helix_keeps_exactly_the_asked_views_as_planned_before() {
    let p = Planner::default();
    let spec = default_spec(0.55, 0.0, 0.05);
    let before = walk_as_asked(&p, &spec).expect("the asked helix is reachable");
    let (plan, choice) = collect(&p, &spec);
    assert!(choice.full && choice.rank == 0 && choice.candidates == 1, "{choice:?}");
    assert_eq!(plan.views.len(), spec.views);
    assert!((plan.arc_deg - 270.0).abs() < 1e-9);
    let view_joints: Vec<Joints> = before.iter().filter(|(v, _)| v.is_some()).map(|(_, q)| *q).collect();
    for (v, q) in plan.views.iter().zip(&view_joints) {
        assert_eq!(v.joints, *q, "view {} differs from the asked walk", v.index);
    }
    // `Planner::plan` plans the same.
    let via_plan = p.plan(&Motion::CollectHelix(spec), &WamModel::home()).expect("plan");
    assert_eq!(via_plan, plan);
}

#[test]
fn a_helix_past_joint_6_on_its_far_side_is_collected_another_way() {
    let p = Planner::default();
    for (x, y) in [(0.66, 0.16), (0.55, 0.60)] {
        let spec = default_spec(x, y, 0.05);
        match walk_as_asked(&p, &spec) {
            Err(PlanError::OutOfLimits { joint: 6, .. }) => {}
            other => panic!("({x}, {y}): the asked helix should pass J6's limit: {other:?}"),
        }
        let (plan, choice) = collect(&p, &spec);
        assert!(plan.views.len() >= p.config.min_helix_views, "({x}, {y}): {choice:?}");
        assert!(choice.rank > 0, "({x}, {y}): {choice:?}");
    }
    // The first gets a full helix (a smaller radius); the second, near the table's edge, an
    // arc of one.
    let (_, c) = collect(&p, &default_spec(0.66, 0.16, 0.05));
    assert!(c.full && c.views == 14, "{c:?}");
    let (_, c) = collect(&p, &default_spec(0.55, 0.60, 0.05));
    assert!(!c.full && c.views < 14, "{c:?}");
}

#[test]
fn a_reach_edge_object_gets_an_arc_whose_views_are_re_indexed() {
    let p = Planner::default();
    let spec = default_spec(0.80, 0.29, 0.03);
    match walk_as_asked(&p, &spec) {
        Err(PlanError::Unreachable { .. } | PlanError::OutOfLimits { .. } | PlanError::HelixInfeasible { .. }) => {}
        other => panic!("the asked helix should fail: {other:?}"),
    }
    let (plan, choice) = collect(&p, &spec);
    assert!(!choice.full, "{choice:?}");
    assert!((p.config.min_helix_views..spec.views).contains(&plan.views.len()), "{choice:?}");
    // Evenly spaced views of the 270-degree helix: the arc is (views - 1) spacings.
    let spacing = 270.0 / 13.0;
    assert!((plan.arc_deg - spacing * (plan.views.len() - 1) as f64).abs() < 1e-6);
}

#[test]
fn an_object_out_of_reach_is_refused_with_the_best_arc_and_the_reason() {
    let p = Planner::default();
    // The centre is within the arm's reach, but most of any helix around it is not.
    let e = p
        .plan_collection(&default_spec(1.0, 0.0, 0.1), &WamModel::home())
        .expect_err("refused");
    match &e {
        PlanError::CollectionInfeasible { views, asked, needed, reason } => {
            assert!(*views < *needed && *needed == 8 && *asked == 14, "{e}");
            assert!(reason.contains("out of reach"), "{e}");
        }
        other => panic!("{other}"),
    }
    assert!(e.to_string().starts_with("the best reachable arc has"), "{e}");
    // Far out of reach: refused before any search.
    let e = p
        .plan_collection(&default_spec(1.4, 0.0, 0.1), &WamModel::home())
        .expect_err("refused");
    assert!(matches!(e, PlanError::OutOfWorkspace { .. }), "{e}");
}

#[test]
fn fewer_views_than_the_minimum_must_be_a_full_helix() {
    // Six views asked (under `min_helix_views`): an arc can never have enough, so only a full
    // helix is planned, and the refusal asks for all six.
    let p = Planner::default();
    let spec = HelixSpec::new(Point3::new(0.55, 0.0, 0.05), 0.15, 0.03, 0.75, 6);
    let (plan, choice) = collect(&p, &spec);
    assert!(choice.full && plan.views.len() == 6);
    let far = HelixSpec::new(Point3::new(1.0, 0.0, 0.1), 0.15, 0.03, 0.75, 6);
    match p.plan_collection(&far, &WamModel::home()) {
        Err(PlanError::CollectionInfeasible { needed: 6, asked: 6, .. }) => {}
        other => panic!("{other:?}"),
    }
}
