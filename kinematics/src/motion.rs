//! Motion planning: Home, PointAt, CollectHelix, Pick and HandOver turned into timed joint
//! trajectories with markers (views, hand close/open), after validating every target.
//!
//! Targets are in the world frame (table top z = 0). Nothing moves when planning fails, so a
//! rejected request leaves the arm in its pose. `Stop` is not planned: it is
//! the controller's stop (`hri_wam::ControllerHandle::stop`), which always wins over any motion.
//! No collision checking beyond the table-height and workspace tests: the joint-space move to
//! a motion's first pose is not checked against objects on the table.

use nalgebra::{Isometry3, Point3, Unit, Vector3};

use crate::error::{ensure_finite, PlanError};
use crate::kinematics::{EndFrame, IkGoal, IkOptions, Joints, Orientation, WamModel};
use crate::trajectory::{time_parameterize, Limits, Trajectory, Waypoint};

mod collect;
pub use collect::{CollectSearch, HelixChoice};

/// A helical data-collection path around an object (paper section III): the camera climbs a
/// helix about the vertical axis through `center`, its optical axis kept on `center`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HelixSpec {
    /// Object centroid (world, m).
    pub center: Point3<f64>,
    /// Horizontal distance of the camera from the helix axis (m), 0.05..=0.40.
    pub radius: f64,
    /// Rise of the camera per turn (m), -0.3..=0.3.
    pub pitch: f64,
    /// Number of turns, (0, 1.5].
    pub turns: f64,
    /// Number of views evenly spaced along the helix (first and last included), 1..=120.
    pub views: usize,
    /// Camera height above `center` at the start (m), 0..=0.5.
    pub height: f64,
}

impl HelixSpec {
    /// A helix whose start height equals its radius (camera 45 degrees above the object).
    pub fn new(center: Point3<f64>, radius: f64, pitch: f64, turns: f64, views: usize) -> Self {
        Self {
            center,
            radius,
            pitch,
            turns,
            views,
            height: radius,
        }
    }
}

/// A motion request.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// Back to libbarrett's home configuration.
    Home,
    /// Aim the tool axis at `target` from `standoff` metres along the shoulder-target line.
    PointAt { target: Point3<f64>, standoff: f64 },
    /// Collect views along a helix; where it is out of reach, along another helix around the
    /// object or a reachable arc of one (see [`Planner::plan_collection`]).
    CollectHelix(HelixSpec),
    /// Approach `target` from above, close the hand on it, lift.
    Pick { target: Point3<f64> },
    /// Bring the held object towards the person's hand at `to` and open the hand.
    HandOver { to: Point3<f64> },
}

impl Motion {
    /// Short name for logs and events.
    pub fn name(&self) -> &'static str {
        match self {
            Motion::Home => "home",
            Motion::PointAt { .. } => "point_at",
            Motion::CollectHelix(_) => "collect_helix",
            Motion::Pick { .. } => "pick",
            Motion::HandOver { .. } => "hand_over",
        }
    }
}

/// What happens at a marked instant of a plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkerKind {
    /// Helix view `index` is reached: the detector takes the eye-in-hand frame.
    View(usize),
    /// Close the hand.
    CloseHand,
    /// Open the hand.
    OpenHand,
}

/// A marker at time `t` (s from the start of the plan).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Marker {
    pub t: f64,
    pub kind: MarkerKind,
}

/// One helix view: when it is reached, with which joints, and the camera pose (world).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewPose {
    pub index: usize,
    pub t: f64,
    pub joints: Joints,
    pub camera: Isometry3<f64>,
}

/// A validated, timed motion ready for the controller.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub name: &'static str,
    pub trajectory: Trajectory,
    /// Sorted by time.
    pub markers: Vec<Marker>,
    /// Helix views (empty for other motions).
    pub views: Vec<ViewPose>,
    /// Angle the views span about the object's vertical axis (deg); 0 for other motions.
    pub arc_deg: f64,
}

/// A camera position on a helix and the view taken there, if any.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HelixPoint {
    pub camera: Point3<f64>,
    pub view: Option<usize>,
}

impl Plan {
    /// The view indices of the plan's markers, in time order.
    pub fn view_markers(&self) -> Vec<usize> {
        self.markers
            .iter()
            .filter_map(|m| match m.kind {
                MarkerKind::View(i) => Some(i),
                _ => None,
            })
            .collect()
    }
}

/// Tunable geometry of the motions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerConfig {
    /// Height of the pre-grasp and lift poses above the pick target (m).
    pub approach_height: f64,
    /// Farthest hand-over point from the shoulder (m).
    pub handover_reach: f64,
    /// Distance kept from the person's hand at hand-over (m).
    pub handover_standoff: f64,
    /// Downward tilt (rad) of the tool axis from the horizontal direction to the person: the
    /// hand offers the object palm forward and slightly down, a posture inside J6's limits.
    pub handover_tilt: f64,
    /// Seconds the hand is given to close or open.
    pub hand_time: f64,
    /// Largest helix angle between two waypoints (rad).
    pub helix_step: f64,
    /// Largest Cartesian distance between two waypoints of a straight line (m).
    pub line_step: f64,
    /// Tilts of the pick's approach from the vertical, away from the shoulder, tried in turn (deg).
    pub pick_tilts_deg: [f64; 4],
    /// Lowest allowed camera/grasp height above the table (m).
    pub table_clearance: f64,
    /// Fewest views a collection arc (a contiguous part of a helix that is not reachable in
    /// full) must keep; with fewer reachable anywhere the collection is refused.
    pub min_helix_views: usize,
    /// Farthest target from the shoulder (m).
    pub max_reach: f64,
    /// Nearest target to the shoulder (m).
    pub min_reach: f64,
    /// Largest joint change between consecutive helix/line waypoints (rad) before the path
    /// is declared discontinuous (an IK branch flip).
    pub max_waypoint_jump: f64,
    /// Bounds of the search for a reachable helix or arc around the object.
    pub collect: CollectSearch,
    pub ik: IkOptions,
    pub limits: Limits,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            approach_height: 0.12,
            handover_reach: 0.65,
            handover_standoff: 0.10,
            handover_tilt: 0.4,
            hand_time: 0.8,
            helix_step: 7.5_f64.to_radians(),
            line_step: 0.02,
            pick_tilts_deg: [0.0, 20.0, 35.0, 50.0],
            table_clearance: 0.02,
            min_helix_views: 8,
            max_reach: 1.05,
            min_reach: 0.20,
            max_waypoint_jump: 0.6,
            collect: CollectSearch::default(),
            ik: IkOptions::default(),
            limits: Limits::default(),
        }
    }
}

/// Plans motions for one arm model.
#[derive(Debug, Clone, Default)]
pub struct Planner {
    pub model: WamModel,
    pub config: PlannerConfig,
}

impl Planner {
    /// A planner for `model` with `config`.
    pub fn new(model: WamModel, config: PlannerConfig) -> Self {
        Self { model, config }
    }

    /// Validates `motion` and plans it from `current`; an error says why it was rejected.
    pub fn plan(&self, motion: &Motion, current: &Joints) -> Result<Plan, PlanError> {
        self.model.check_joints(current)?;
        match motion {
            Motion::Home => self.home(current),
            Motion::PointAt { target, standoff } => self.point_at(target, *standoff, current),
            Motion::CollectHelix(spec) => Ok(self.plan_collection(spec, current)?.0),
            Motion::Pick { target } => self.pick(target, current),
            Motion::HandOver { to } => self.hand_over(to, current),
        }
    }

    /// Rejects NaN/inf, targets behind the robot, below the table or out of reach.
    pub fn validate_target(&self, what: &str, p: &Point3<f64>) -> Result<(), PlanError> {
        ensure_finite(what, p.coords.as_slice())?;
        let b = self.model.world_to_base(p);
        let (x, y, z) = (p.x, p.y, p.z);
        if b.x < 0.0 {
            return Err(PlanError::BehindRobot { x, y, z });
        }
        if z < 0.0 {
            return Err(PlanError::OutOfWorkspace {
                x,
                y,
                z,
                reason: "below the table top".into(),
            });
        }
        let r = b.coords.norm();
        if r > self.config.max_reach {
            return Err(PlanError::OutOfWorkspace {
                x,
                y,
                z,
                reason: format!(
                    "{r:.3} m from the shoulder, beyond the {:.2} m reach",
                    self.config.max_reach
                ),
            });
        }
        if r < self.config.min_reach {
            return Err(PlanError::OutOfWorkspace {
                x,
                y,
                z,
                reason: format!("{r:.3} m from the shoulder, inside the arm's own volume"),
            });
        }
        Ok(())
    }

    fn finish(
        &self,
        name: &'static str,
        waypoints: &[Waypoint],
        mut markers: Vec<(usize, MarkerKind)>,
    ) -> Result<(Plan, Vec<f64>), PlanError> {
        let trajectory = time_parameterize(&self.model, waypoints, &self.config.limits)?;
        let arrivals = trajectory.arrivals().to_vec();
        markers.sort_by_key(|(i, _)| *i);
        let markers = markers
            .into_iter()
            .map(|(i, kind)| Marker {
                t: arrivals[i],
                kind,
            })
            .collect();
        Ok((
            Plan {
                name,
                trajectory,
                markers,
                views: Vec::new(),
                arc_deg: 0.0,
            },
            arrivals,
        ))
    }

    fn home(&self, current: &Joints) -> Result<Plan, PlanError> {
        let wps = [Waypoint::stop(*current), Waypoint::stop(WamModel::home())];
        Ok(self.finish("home", &wps, Vec::new())?.0)
    }

    fn solve(
        &self,
        end: EndFrame,
        world_pos: &Point3<f64>,
        axis_world: Option<Vector3<f64>>,
        seed: &Joints,
        restarts: bool,
    ) -> Result<Joints, PlanError> {
        let n = if restarts { self.config.ik.restarts } else { 0 };
        self.solve_with(end, world_pos, axis_world, seed, n)
    }

    /// IK of `end` at `world_pos` (world) with its z axis along `axis_world` when given, from
    /// `seed` and then `restarts` random starts.
    fn solve_with(
        &self,
        end: EndFrame,
        world_pos: &Point3<f64>,
        axis_world: Option<Vector3<f64>>,
        seed: &Joints,
        restarts: usize,
    ) -> Result<Joints, PlanError> {
        let goal = self.goal(end, world_pos, axis_world)?;
        let opts = IkOptions {
            restarts,
            ..self.config.ik
        };
        self.model.ik(&goal, seed, &opts)
    }

    /// The IK goal (base frame) for `end` at `world_pos` with its z axis along `axis_world`.
    fn goal(
        &self,
        end: EndFrame,
        world_pos: &Point3<f64>,
        axis_world: Option<Vector3<f64>>,
    ) -> Result<IkGoal, PlanError> {
        let orientation = match axis_world {
            Some(a) => {
                let ab = self.model.world_dir_to_base(&a);
                let Some(u) = Unit::try_new(ab, 1e-12) else {
                    return Err(PlanError::InvalidArgument {
                        name: "direction".into(),
                        reason: "zero-length aiming direction".into(),
                    });
                };
                Orientation::Axis(u)
            }
            None => Orientation::Free,
        };
        Ok(IkGoal {
            end,
            position: self.model.world_to_base(world_pos),
            orientation,
        })
    }

    fn point_at(
        &self,
        target: &Point3<f64>,
        standoff: f64,
        current: &Joints,
    ) -> Result<Plan, PlanError> {
        self.validate_target("point_at target", target)?;
        ensure_finite("standoff", &[standoff])?;
        if !(0.05..=0.6).contains(&standoff) {
            return Err(PlanError::InvalidArgument {
                name: "standoff".into(),
                reason: format!("{standoff} m not in [0.05, 0.6]"),
            });
        }
        // Aim along the shoulder-target line like an outstretched arm; where that puts the
        // wrist outside J6's range (targets close to the robot), aim from higher up instead.
        let shoulder = self.shoulder_world();
        let mut last_err = None;
        for lift in [0.0, 0.2, 0.4, 0.6, 0.8] {
            let origin = shoulder + Vector3::new(0.0, 0.0, lift);
            let Some(dir) = (target - origin).try_normalize(1e-9) else {
                continue;
            };
            let tool = target - dir * standoff;
            let seed = self.forward_seed(target);
            match self.solve(EndFrame::Flange, &tool, Some(dir), &seed, true) {
                Ok(q) => {
                    let wps = [Waypoint::stop(*current), Waypoint::stop(q)];
                    return Ok(self.finish("point_at", &wps, Vec::new())?.0);
                }
                Err(e) => last_err = Some(e),
            }
        }
        Err(last_err.unwrap_or(PlanError::Unreachable {
            reason: "no pointing direction".into(),
            position_error_m: f64::NAN,
            orientation_error_deg: f64::NAN,
        }))
    }

    /// IK seed for a target: elbow up, forearm forward, J1 turned towards the target, so
    /// solutions are the natural forward posture rather than reaching over the shoulder.
    pub fn forward_seed(&self, target: &Point3<f64>) -> Joints {
        let b = self.model.world_to_base(target);
        let az = b.y.atan2(b.x);
        Joints::from([az, 0.5, 0.0, 1.6, 0.0, 0.6, 0.0])
    }

    fn shoulder_world(&self) -> Point3<f64> {
        Point3::from(self.model.world_from_base.pos)
    }

    /// Camera positions along the asked helix (start towards the shoulder, counter-clockwise)
    /// and the view index of each waypoint.
    pub fn helix_waypoints(&self, spec: &HelixSpec) -> Result<Vec<HelixPoint>, PlanError> {
        self.check_helix(spec)?;
        Ok(self.asked_points(spec))
    }

    /// Waypoints of a straight line of `end` from `from` to `to` (world), axis fixed.
    fn line(
        &self,
        end: EndFrame,
        from: &Point3<f64>,
        to: &Point3<f64>,
        axis: Vector3<f64>,
        seed: &Joints,
    ) -> Result<Vec<Joints>, PlanError> {
        let steps = ((to - from).norm() / self.config.line_step).ceil().max(1.0) as usize;
        let mut out = Vec::with_capacity(steps);
        let mut s = *seed;
        for i in 1..=steps {
            let p = from + (to - from) * (i as f64 / steps as f64);
            let q = self.solve(end, &p, Some(axis), &s, false)?;
            if (q - s).amax() > self.config.max_waypoint_jump {
                return Err(PlanError::Unreachable {
                    reason: "straight-line path flips IK branch".into(),
                    position_error_m: 0.0,
                    orientation_error_deg: 0.0,
                });
            }
            out.push(q);
            s = q;
        }
        Ok(out)
    }

    fn pick(&self, target: &Point3<f64>, current: &Joints) -> Result<Plan, PlanError> {
        self.validate_target("pick target", target)?;
        if target.z < 0.0 {
            return Err(PlanError::OutOfWorkspace {
                x: target.x,
                y: target.y,
                z: target.z,
                reason: "grasp centre below the table top".into(),
            });
        }
        // An object lower than the clearance (a multimeter lying flat) is grasped at the
        // clearance height: the fingers close around its upper part, not into the table.
        let target = &Point3::new(target.x, target.y, target.z.max(self.config.table_clearance));
        // Straight down first; an object near the edge of the reach is approached with the hand
        // tilted away from the shoulder (as a person reaches far), each tilt tried in turn.
        let shoulder = self.shoulder_world();
        let radial = Vector3::new(target.x - shoulder.x, target.y - shoulder.y, 0.0).try_normalize(1e-9).unwrap_or_else(Vector3::x);
        let mut last_err = None;
        for tilt_deg in self.config.pick_tilts_deg {
            let t = tilt_deg.to_radians();
            let axis = Vector3::new(0.0, 0.0, -t.cos()) + radial * t.sin();
            let above = target - axis * self.config.approach_height;
            if above.z < self.config.table_clearance {
                continue;
            }
            match self.pick_along(target, &above, axis, current) {
                Ok(plan) => return Ok(plan),
                Err(e) => last_err = Some(e),
            }
        }
        Err(last_err.unwrap_or(PlanError::Unreachable {
            reason: "no approach direction above the table".into(),
            position_error_m: f64::NAN,
            orientation_error_deg: f64::NAN,
        }))
    }

    /// A pick approaching `target` from `above` along `axis` (the tool's z), then lifting back.
    fn pick_along(&self, target: &Point3<f64>, above: &Point3<f64>, axis: Vector3<f64>, current: &Joints) -> Result<Plan, PlanError> {
        let q_above = self.solve(EndFrame::Grasp, above, Some(axis), &self.forward_seed(target), true)?;
        let descent = self.line(EndFrame::Grasp, above, target, axis, &q_above)?;
        let q_grasp = descent.last().copied().unwrap_or(q_above);
        let lift = self.line(EndFrame::Grasp, target, above, axis, &q_grasp)?;
        let mut wps = vec![Waypoint::stop(*current), Waypoint::stop(q_above)];
        let n_desc = descent.len();
        for (i, q) in descent.into_iter().enumerate() {
            wps.push(if i + 1 == n_desc {
                Waypoint::dwell(q, self.config.hand_time)
            } else {
                Waypoint::via(q)
            });
        }
        let grasp_idx = wps.len() - 1;
        let n_lift = lift.len();
        for (i, q) in lift.into_iter().enumerate() {
            wps.push(if i + 1 == n_lift {
                Waypoint::stop(q)
            } else {
                Waypoint::via(q)
            });
        }
        Ok(self
            .finish("pick", &wps, vec![(grasp_idx, MarkerKind::CloseHand)])?
            .0)
    }

    /// The hand-over point for a person's hand at `to` and the tool axis there: on the
    /// shoulder-hand line, a standoff short of the hand and no farther than `handover_reach`
    /// from the shoulder (the arm meets the person part-way; the point is returned, not hidden).
    pub fn handover_point(
        &self,
        to: &Point3<f64>,
    ) -> Result<(Point3<f64>, Vector3<f64>), PlanError> {
        ensure_finite("hand-over point", to.coords.as_slice())?;
        let b = self.model.world_to_base(to);
        if b.x < 0.0 {
            return Err(PlanError::BehindRobot {
                x: to.x,
                y: to.y,
                z: to.z,
            });
        }
        if to.z < 0.0 {
            return Err(PlanError::OutOfWorkspace {
                x: to.x,
                y: to.y,
                z: to.z,
                reason: "below the table top".into(),
            });
        }
        let shoulder = self.shoulder_world();
        let v = to - shoulder;
        let dist = v.norm();
        let reach = (dist - self.config.handover_standoff).min(self.config.handover_reach);
        if reach < self.config.min_reach {
            return Err(PlanError::OutOfWorkspace {
                x: to.x,
                y: to.y,
                z: to.z,
                reason: "person's hand is too close to the shoulder".into(),
            });
        }
        let dir = v / dist;
        let h = Vector3::new(dir.x, dir.y, 0.0);
        let h = h.try_normalize(1e-9).unwrap_or_else(Vector3::x);
        let t = self.config.handover_tilt;
        let axis = h * t.cos() - Vector3::z() * t.sin();
        Ok((shoulder + dir * reach, axis))
    }

    fn hand_over(&self, to: &Point3<f64>, current: &Joints) -> Result<Plan, PlanError> {
        let (p, dir) = self.handover_point(to)?;
        let q = self.solve(EndFrame::Grasp, &p, Some(dir), &self.forward_seed(&p), true)?;
        let wps = [
            Waypoint::stop(*current),
            Waypoint::dwell(q, self.config.hand_time),
        ];
        Ok(self
            .finish("hand_over", &wps, vec![(1, MarkerKind::OpenHand)])?
            .0)
    }
}
