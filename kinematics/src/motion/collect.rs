//! Collection planning for [`Motion::CollectHelix`](super::Motion::CollectHelix): searches the
//! helix's free parameters for a path reachable at every waypoint, else keeps its best arc.
//!
//! The asked helix is walked first exactly as before (forward seed with IK restarts at the
//! first waypoint, then tracked) and returned when every waypoint is reached. Otherwise
//! candidates that change the start phase, the direction, the start height (camera tilt), the
//! radius and, last, the arm's redundancy (null-space relaxed tracking, elbow-swung seeds) are
//! walked in order of closeness to the asked helix; the first fully reachable one is planned.
//! Failing that, the best contiguous run of reached waypoints over all candidates (most views,
//! then widest arc, then closest candidate) is planned, its views re-indexed 0..n-1. Every
//! waypoint is checked for joint limits (IK inside the limits), continuity
//! (`max_waypoint_jump`), the camera and the arm's link origins above the table clearance.
//! Work is counted in candidates and IK starts, so the search is deterministic and bounded
//! (`benches/collect_plan.rs` times it).

use nalgebra::{Matrix5, Point3, SMatrix, Vector3};
use std::f64::consts::{PI, TAU};

use super::{HelixPoint, HelixSpec, MarkerKind, Plan, Planner, ViewPose};
use crate::error::{ensure_finite, PlanError};
use crate::kinematics::{EndFrame, IkOptions, Joints, DOF};
use crate::trajectory::Waypoint;

/// Bounds of the collection search (deterministic: counted in candidates and IK starts).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollectSearch {
    /// Spacing of the start-phase offsets tried from the shoulder direction (rad): 45 deg gives
    /// 0, +-45, +-90, +-135 and 180 deg.
    pub phase_step: f64,
    /// Start-height changes tried after the asked height (m), each clamped into 0..=0.5.
    pub height_offsets: [f64; 2],
    /// Radius changes tried after the asked radius (m), each clamped into 0.05..=0.40.
    pub radius_offsets: [f64; 2],
    /// Redundancy variants per geometry: 0 tracks as the asked helix does, 1 relaxes the null
    /// space towards mid-range joints between waypoints, 2.. also swing the elbow of the seed.
    /// Variants 1.. are tried after every geometry, only where variant 0 hit a joint limit or
    /// a branch flip.
    pub redundancy_variants: usize,
    /// Most candidate helices walked (the asked one included).
    pub max_candidates: usize,
    /// Most IK descent iterations the search may spend (about 1 us each on one core); the
    /// asked helix is walked in full while it is unbroken, whatever the budget.
    pub max_ik_iterations: usize,
    /// Most IK iterations spent re-walking the best candidate to say why a refused
    /// collection failed.
    pub diagnose_iterations: usize,
    /// Random IK restarts at the first waypoint of a candidate other than the asked helix
    /// (the asked one keeps `IkOptions::restarts`).
    pub first_restarts: usize,
    /// Random IK restarts when a run starts again after an unreached waypoint.
    pub reacquire_restarts: usize,
    /// Iterations of one IK descent while searching (the asked helix keeps
    /// `IkOptions::max_iterations`); a tracked waypoint converges in a handful.
    pub search_iterations: usize,
}

impl Default for CollectSearch {
    fn default() -> Self {
        Self {
            phase_step: 45_f64.to_radians(),
            height_offsets: [-0.07, 0.08],
            radius_offsets: [-0.05, 0.05],
            redundancy_variants: 2,
            max_candidates: 200,
            max_ik_iterations: 120_000,
            diagnose_iterations: 30_000,
            first_restarts: 6,
            reacquire_restarts: 2,
            search_iterations: 100,
        }
    }
}

/// The helix (or arc of one) the collection planner chose, for logs, tests and benches.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HelixChoice {
    /// Start-phase offset from the shoulder direction (deg; positive counter-clockwise).
    pub phase_deg: f64,
    /// The camera goes round clockwise seen from above (the asked helix goes counter-clockwise).
    pub clockwise: bool,
    /// Radius used (m).
    pub radius: f64,
    /// Start height above the centre used (m).
    pub height: f64,
    /// Redundancy variant (0: tracked as asked; see [`CollectSearch::redundancy_variants`]).
    pub redundancy: usize,
    /// Position of the chosen candidate in the search order (0: the asked helix).
    pub rank: usize,
    /// Every waypoint of the helix is reached (otherwise an arc of it is kept).
    pub full: bool,
    /// Views kept.
    pub views: usize,
    /// Angle the kept views span about the vertical axis through the centre (deg).
    pub arc_deg: f64,
    /// Candidate helices walked.
    pub candidates: usize,
    /// IK descent iterations spent.
    pub ik_iterations: usize,
}

/// Why a helix waypoint was not reached.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Blocked {
    /// The camera or a link origin is below the table clearance.
    Table { what: &'static str },
    /// IK meets the pose only with this joint outside its limits.
    JointLimit { joint: usize },
    /// No IK solution inside the limits (while searching: not told apart from a limit).
    NoSolution,
    /// Farther from the shoulder than the arm is long (no IK tried).
    OutOfReach,
    /// The solution jumps from the previous waypoint's (an IK branch flip).
    Jump,
}

impl Blocked {
    /// A redundancy variant (another elbow posture) might get past this.
    fn redundancy_may_help(self) -> bool {
        matches!(
            self,
            Blocked::JointLimit { .. } | Blocked::NoSolution | Blocked::Jump
        )
    }
}

/// How a candidate is walked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// The asked helix: today's IK (all restarts, the limit diagnosis), pruned once broken.
    Asked,
    /// A search candidate: cheaper IK, pruned against the best run so far.
    Search,
    /// Every waypoint with the diagnosing IK, to say why a refused collection failed.
    Diagnose,
}

/// One candidate: the helix's free parameters and its distance from the asked helix.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Candidate {
    phase: f64,
    dir: f64,
    radius: f64,
    height: f64,
    redundancy: usize,
    /// Index of (phase, dir, radius, height) among the geometries.
    geometry: usize,
    cost: f64,
}

/// A waypoint of a candidate helix.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pt {
    camera: Point3<f64>,
    view: Option<usize>,
    /// Angle travelled about the vertical axis from the helix start (rad, >= 0).
    travel: f64,
}

/// A contiguous run of reached waypoints, trimmed to its first and last view.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Run {
    first: usize,
    last: usize,
    views: usize,
    arc: f64,
}

/// What walking one candidate gave.
#[derive(Debug, Clone)]
struct Walk {
    cand: Candidate,
    rank: usize,
    pts: Vec<Pt>,
    joints: Vec<Option<Joints>>,
    blocked: Vec<Option<Blocked>>,
    best: Option<Run>,
    full: bool,
}

/// IK iterations left and spent.
#[derive(Debug, Clone, Copy)]
struct Budget {
    left: usize,
    spent: usize,
}

impl Budget {
    /// A budget of `n` iterations.
    fn new(n: usize) -> Self {
        Self { left: n, spent: 0 }
    }

    /// Counts `n` spent iterations.
    fn charge(&mut self, n: usize) {
        self.left = self.left.saturating_sub(n);
        self.spent = self.spent.saturating_add(n);
    }
}

impl Planner {
    /// Plans a helix collection around `spec.center` from `current` and says which helix (or
    /// arc of it) was chosen; refused only when no arc with enough views is reachable.
    pub fn plan_collection(
        &self,
        spec: &HelixSpec,
        current: &Joints,
    ) -> Result<(Plan, HelixChoice), PlanError> {
        self.model.check_joints(current)?;
        self.check_helix(spec)?;
        let search = self.config.collect;
        let needed = self.config.min_helix_views.max(1).min(spec.views);
        let mut budget = Budget::new(search.max_ik_iterations);
        let cands = self.candidates(spec);
        let n_geom = cands.iter().map(|c| c.geometry + 1).max().unwrap_or(0);
        // Per geometry: variant 0 broke where another elbow posture might get through.
        let mut may_help = vec![false; n_geom];
        let mut best: Option<Walk> = None;
        let mut walked = 0usize;
        for cand in &cands {
            if walked >= search.max_candidates.max(1) || (walked > 0 && budget.left == 0) {
                break;
            }
            if cand.redundancy > 0 && !may_help[cand.geometry] {
                continue;
            }
            let mode = if walked == 0 { Mode::Asked } else { Mode::Search };
            let floor = best.as_ref().and_then(|w| w.best).map_or(0, |r| r.views);
            let mut walk = self.walk(spec, cand, floor, mode, &mut budget);
            walk.rank = walked;
            walked += 1;
            if walk.full {
                return self.collection_plan(spec, &walk, current, walked, budget.spent);
            }
            if cand.redundancy == 0 {
                may_help[cand.geometry] = walk
                    .blocked
                    .iter()
                    .flatten()
                    .any(|b| b.redundancy_may_help());
            }
            let better = match (best.as_ref().and_then(|b| b.best), walk.best) {
                (_, None) => best.is_none(),
                (None, Some(_)) => true,
                (Some(b), Some(r)) => beats(&r, &b),
            };
            if better {
                best = Some(walk);
            }
        }
        match best {
            Some(w) if w.best.is_some_and(|r| r.views >= needed) => {
                self.collection_plan(spec, &w, current, walked, budget.spent)
            }
            other => {
                // Walk the best candidate again, in full and with the diagnosing IK, to say
                // why its other waypoints failed.
                let cand = match (&other, cands.first()) {
                    (Some(w), _) => w.cand,
                    (None, Some(c)) => *c,
                    (None, None) => return Err(refusal(spec, None, needed, 0)),
                };
                let mut free = Budget::new(search.diagnose_iterations);
                let found = other.as_ref().and_then(|w| w.best).map_or(0, |r| r.views);
                let mut diag = self.walk(spec, &cand, 0, Mode::Diagnose, &mut free);
                diag.rank = other.as_ref().map_or(0, |w| w.rank);
                if diag.full || diag.best.is_some_and(|r| r.views >= needed) {
                    // The full IK got further than the search's (its budget ran out first).
                    let spent = budget.spent + free.spent;
                    return self.collection_plan(spec, &diag, current, walked, spent);
                }
                Err(refusal(spec, Some(&diag), needed, found))
            }
        }
    }

    /// Checks the helix parameters against their documented ranges and the centre's reach.
    pub(super) fn check_helix(&self, spec: &HelixSpec) -> Result<(), PlanError> {
        ensure_finite(
            "helix parameters",
            &[spec.radius, spec.pitch, spec.turns, spec.height],
        )?;
        self.validate_target("helix center", &spec.center)?;
        let range = |name: &str, v: f64, lo: f64, hi: f64| {
            if v < lo || v > hi {
                Err(PlanError::InvalidArgument {
                    name: name.into(),
                    reason: format!("{v} not in [{lo}, {hi}]"),
                })
            } else {
                Ok(())
            }
        };
        range("radius", spec.radius, 0.05, 0.40)?;
        range("pitch", spec.pitch, -0.3, 0.3)?;
        range("height", spec.height, 0.0, 0.5)?;
        if !(spec.turns > 0.0 && spec.turns <= 1.5) {
            return Err(PlanError::InvalidArgument {
                name: "turns".into(),
                reason: format!("{} not in (0, 1.5]", spec.turns),
            });
        }
        if spec.views == 0 || spec.views > 120 {
            return Err(PlanError::InvalidArgument {
                name: "views".into(),
                reason: format!("{} not in [1, 120]", spec.views),
            });
        }
        Ok(())
    }

    /// The asked helix's waypoints as [`HelixPoint`]s (start towards the shoulder, ccw).
    pub(super) fn asked_points(&self, spec: &HelixSpec) -> Vec<HelixPoint> {
        self.helix_points(spec, 0.0, 1.0)
            .into_iter()
            .map(|p| HelixPoint {
                camera: p.camera,
                view: p.view,
            })
            .collect()
    }

    /// The waypoints of `spec` started `phase` rad from the shoulder direction, going round
    /// counter-clockwise (`dir` = 1) or clockwise (-1); views evenly spaced, ends included.
    fn helix_points(&self, spec: &HelixSpec, phase: f64, dir: f64) -> Vec<Pt> {
        let shoulder = self.shoulder_world();
        let phi0 = (shoulder.y - spec.center.y).atan2(shoulder.x - spec.center.x) + phase;
        let total = TAU * spec.turns;
        let intervals = spec.views.saturating_sub(1).max(1);
        let per = ((total / intervals as f64) / self.config.helix_step)
            .ceil()
            .max(1.0) as usize;
        let n_seg = intervals * per;
        (0..=n_seg)
            .map(|i| {
                let frac = i as f64 / n_seg as f64;
                let phi = phi0 + dir * total * frac;
                let camera = Point3::new(
                    spec.center.x + spec.radius * phi.cos(),
                    spec.center.y + spec.radius * phi.sin(),
                    spec.center.z + spec.height + spec.pitch * spec.turns * frac,
                );
                let view = if spec.views == 1 {
                    (i == 0).then_some(0)
                } else {
                    (i % per == 0).then_some(i / per)
                };
                Pt {
                    camera,
                    view,
                    travel: total * frac,
                }
            })
            .collect()
    }

    /// Every candidate of the search, the asked helix first, then by closeness to it.
    fn candidates(&self, spec: &HelixSpec) -> Vec<Candidate> {
        let s = self.config.collect;
        let step = if s.phase_step.is_finite() && s.phase_step > 1e-3 {
            s.phase_step
        } else {
            PI
        };
        let mut phases = vec![0.0];
        for k in 1..=(PI / step + 1e-9).floor() as usize {
            let a = k as f64 * step;
            phases.push(a);
            if a < PI - 1e-9 {
                phases.push(-a);
            }
        }
        let mut radii = vec![spec.radius];
        for d in s.radius_offsets {
            let r = (spec.radius + d).clamp(0.05, 0.40);
            if d.is_finite() && radii.iter().all(|x| (x - r).abs() > 1e-6) {
                radii.push(r);
            }
        }
        let mut heights = vec![spec.height];
        for d in s.height_offsets {
            let h = (spec.height + d).clamp(0.0, 0.5);
            if d.is_finite() && heights.iter().all(|x| (x - h).abs() > 1e-6) {
                heights.push(h);
            }
        }
        let mut out = Vec::new();
        let mut geometry = 0;
        for &phase in &phases {
            for dir in [1.0, -1.0] {
                for &radius in &radii {
                    for &height in &heights {
                        // Cheapest first: the start phase and direction (same views, other
                        // order), the height (tilt), the radius (view distance); the
                        // redundancy variants after every geometry.
                        let cost = 0.5 * phase.abs() / step
                            + if dir < 0.0 { 0.75 } else { 0.0 }
                            + 1.5 * (height - spec.height).abs() / 0.05
                            + 2.0 * (radius - spec.radius).abs() / 0.05;
                        for redundancy in 0..s.redundancy_variants.max(1) {
                            out.push(Candidate {
                                phase,
                                dir,
                                radius,
                                height,
                                redundancy,
                                geometry,
                                cost: cost + 1000.0 * redundancy as f64,
                            });
                        }
                        geometry += 1;
                    }
                }
            }
        }
        // Stable: equal costs keep the enumeration order (the asked helix has cost 0, first).
        out.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        out
    }

    /// Walks one candidate helix; a search walk stops where no run of it can beat `floor`
    /// views (nor its own best run).
    fn walk(
        &self,
        spec: &HelixSpec,
        cand: &Candidate,
        floor: usize,
        mode: Mode,
        budget: &mut Budget,
    ) -> Walk {
        let vspec = HelixSpec {
            radius: cand.radius,
            height: cand.height,
            ..*spec
        };
        let pts = self.helix_points(&vspec, cand.phase, cand.dir);
        let n = pts.len();
        let mut views_from = vec![0usize; n + 1];
        for k in (0..n).rev() {
            views_from[k] = views_from[k + 1] + usize::from(pts[k].view.is_some());
        }
        let mut w = Walk {
            cand: *cand,
            rank: 0,
            pts,
            joints: vec![None; n],
            blocked: vec![None; n],
            best: None,
            full: false,
        };
        let mut prev: Option<Joints> = None;
        let mut last_good: Option<Joints> = None;
        let mut run_start = 0usize;
        let mut run_views = 0usize;
        let mut reached = 0usize;
        for (k, &remaining) in views_from.iter().enumerate().take(n) {
            let beat = floor.max(w.best.map_or(0, |r| r.views));
            let in_run = if prev.is_some() { run_views } else { 0 };
            // Even reaching every remaining waypoint could not beat the best run: stop. The
            // asked helix goes on while unbroken (it may still be full).
            let prune = match mode {
                Mode::Diagnose => false,
                Mode::Asked => reached < k,
                Mode::Search => true,
            };
            if prune && in_run + remaining <= beat {
                break;
            }
            // The asked helix keeps today's IK while unbroken, so a full one is planned as before.
            let exact = match mode {
                Mode::Asked => reached == k,
                Mode::Search => false,
                Mode::Diagnose => true,
            };
            if !(mode == Mode::Asked && exact) && budget.left == 0 {
                break;
            }
            match self.reach(spec, &w, k, prev, last_good, exact, budget) {
                Ok(q) => {
                    if prev.is_none() {
                        run_start = k;
                        run_views = 0;
                    }
                    reached += 1;
                    prev = Some(q);
                    last_good = Some(q);
                    w.joints[k] = Some(q);
                    if w.pts[k].view.is_some() {
                        run_views += 1;
                        if let Some(run) = trimmed(&w.pts, run_start, k) {
                            if w.best.is_none_or(|b| beats(&run, &b)) {
                                w.best = Some(run);
                            }
                        }
                    }
                }
                Err(b) => {
                    w.blocked[k] = Some(b);
                    prev = None;
                    run_views = 0;
                }
            }
        }
        w.full = reached == n;
        w
    }

    /// Solves waypoint `k` of a walk: tracked from `prev`, else (re)acquired from the last
    /// reached joints and the candidate's seed.
    #[allow(clippy::too_many_arguments)]
    fn reach(
        &self,
        spec: &HelixSpec,
        w: &Walk,
        k: usize,
        prev: Option<Joints>,
        last_good: Option<Joints>,
        exact: bool,
        budget: &mut Budget,
    ) -> Result<Joints, Blocked> {
        let c = w.pts[k].camera;
        if c.z < self.config.table_clearance {
            return Err(Blocked::Table { what: "camera" });
        }
        let axis = spec.center - c;
        if !self.within_arm_length(&c, &axis) {
            return Err(Blocked::OutOfReach);
        }
        let search = self.config.collect;
        let q = match prev {
            Some(p) => {
                let seed = if w.cand.redundancy > 0 {
                    self.relaxed(&p)
                } else {
                    p
                };
                self.camera_ik(&c, axis, &seed, 0, exact, budget)?
            }
            None => {
                let restarts = match (k, exact) {
                    (0, true) => self.config.ik.restarts,
                    (0, false) => search.first_restarts,
                    _ => search.reacquire_restarts,
                };
                let mut res = Err(Blocked::NoSolution);
                if let Some(g) = last_good {
                    res = self.camera_ik(&c, axis, &g, 0, exact, budget);
                }
                if res.is_err() && (exact || budget.left > 0) {
                    let seed = self.variant_seed(&spec.center, w.cand.redundancy);
                    res = self.camera_ik(&c, axis, &seed, restarts, exact, budget);
                }
                res?
            }
        };
        if prev.is_some_and(|p| (q - p).amax() > self.config.max_waypoint_jump) {
            return Err(Blocked::Jump);
        }
        self.above_table(&q)?;
        Ok(q)
    }

    /// IK of the camera at `c` (world) with its optical axis along `axis`, from `seed` and
    /// `restarts` random starts, charged to `budget`; `exact` is the planner's usual IK (it
    /// tells joint limits apart), otherwise a shorter one that only says "no solution".
    fn camera_ik(
        &self,
        c: &Point3<f64>,
        axis: Vector3<f64>,
        seed: &Joints,
        restarts: usize,
        exact: bool,
        budget: &mut Budget,
    ) -> Result<Joints, Blocked> {
        let goal = self
            .goal(EndFrame::Camera, c, Some(axis))
            .map_err(|_| Blocked::NoSolution)?;
        let mut opts = IkOptions {
            restarts,
            ..self.config.ik
        };
        if !exact {
            opts.max_iterations = self.config.collect.search_iterations.max(1);
        }
        let (r, iterations) = self.model.ik_counted(&goal, seed, &opts, exact);
        budget.charge(iterations);
        r.map_err(|e| match e {
            PlanError::OutOfLimits { joint, .. } => Blocked::JointLimit { joint },
            _ => Blocked::NoSolution,
        })
    }

    /// A necessary condition for the camera at `c` looking along `axis`: the wrist centre
    /// it implies lies within the arm's length of the shoulder (skips hopeless IK).
    fn within_arm_length(&self, c: &Point3<f64>, axis: &Vector3<f64>) -> bool {
        let Some(a) = axis.try_normalize(1e-12) else {
            return false;
        };
        let m = &self.model;
        // The wrist centre (J5-J7 axes) in the camera frame: along the optical axis and beside it.
        let wrist_in_flange = Vector3::new(0.0, 0.0, -m.dh[DOF - 1].d);
        let cam = m.flange_from_camera;
        let wc = cam.rot.transpose() * (wrist_in_flange - cam.pos);
        let lateral = wc.x.hypot(wc.y);
        let arm: f64 = m.dh[..DOF - 1].iter().map(|r| r.a.hypot(r.d)).sum();
        let on_axis = m.world_to_base(&(c + a * wc.z));
        on_axis.coords.norm() <= arm + lateral + 1e-3
    }

    /// Rejects joints that put the elbow, the wrist, the flange or the grasp centre below the
    /// table clearance (link origins: a cheap stand-in for the links themselves).
    fn above_table(&self, q: &Joints) -> Result<(), Blocked> {
        let lf = self.model.link_frames(q);
        let to_world = &self.model.world_from_base;
        let fl = lf.flange();
        let points = [
            ("elbow", lf.frames[3].pos),
            ("wrist", lf.frames[5].pos),
            ("flange", fl.pos),
            ("hand", fl.compose(&self.model.flange_from_grasp).pos),
        ];
        for (what, p) in points {
            if (to_world.rot * p + to_world.pos).z < self.config.table_clearance {
                return Err(Blocked::Table { what });
            }
        }
        Ok(())
    }

    /// The first-waypoint seed of redundancy variant `v`: the forward seed, with the elbow
    /// swung about the shoulder-wrist line (J3) one way or the other for `v` >= 2.
    fn variant_seed(&self, center: &Point3<f64>, v: usize) -> Joints {
        let mut q = self.forward_seed(center);
        if v >= 2 {
            let side = if v % 2 == 0 { 1.0 } else { -1.0 };
            q[2] = (side * 0.7 * (v / 2) as f64).clamp(self.model.lower[2], self.model.upper[2]);
        }
        q
    }

    /// `q` moved a little in the null space of the camera position and optical axis, towards
    /// mid-range joints: the next waypoint is tracked with more margin to the limits.
    fn relaxed(&self, q: &Joints) -> Joints {
        let m = &self.model;
        let j = m.jacobian(q, EndFrame::Camera);
        let cam = m.fk_frame(q, EndFrame::Camera);
        let (x, y) = (cam.rot.column(0), cam.rot.column(1));
        let mut t = SMatrix::<f64, 5, DOF>::zeros();
        t.fixed_rows_mut::<3>(0).copy_from(&j.fixed_rows::<3>(0));
        let ang = j.fixed_rows::<3>(3);
        t.row_mut(3).copy_from(&(x.transpose() * ang));
        t.row_mut(4).copy_from(&(y.transpose() * ang));
        let a: Matrix5<f64> = t * t.transpose() + Matrix5::identity() * 1e-4;
        let Some(chol) = a.cholesky() else {
            return *q;
        };
        let z = Joints::from_fn(|i, _| {
            let mid = 0.5 * (m.upper[i] + m.lower[i]);
            let half = 0.5 * (m.upper[i] - m.lower[i]);
            let u = ((q[i] - mid) / half).clamp(-1.0, 1.0);
            -0.3 * u * u * u
        });
        let mut dq = z - t.transpose() * chol.solve(&(t * z));
        let big = dq.amax();
        if big > 0.05 {
            dq *= 0.05 / big;
        }
        q + dq
    }

    /// The plan of walk `w`: all of it when full, else its best run; views re-indexed from 0.
    fn collection_plan(
        &self,
        spec: &HelixSpec,
        w: &Walk,
        current: &Joints,
        candidates: usize,
        ik_iterations: usize,
    ) -> Result<(Plan, HelixChoice), PlanError> {
        let run = if w.full {
            Run {
                first: 0,
                last: w.pts.len() - 1,
                views: spec.views,
                arc: w.pts.last().map_or(0.0, |p| p.travel),
            }
        } else {
            w.best.ok_or_else(|| refusal(spec, Some(w), spec.views, 0))?
        };
        let mut wps = vec![Waypoint::stop(*current)];
        let mut marks = Vec::new();
        let mut kept = Vec::new();
        for k in run.first..=run.last {
            let Some(q) = w.joints[k] else {
                return Err(PlanError::HelixInfeasible {
                    waypoint: k,
                    view: w.pts[k].view,
                    reason: "the kept arc has an unreached waypoint".into(),
                });
            };
            wps.push(if k == run.first || k == run.last {
                Waypoint::stop(q)
            } else {
                Waypoint::via(q)
            });
            if w.pts[k].view.is_some() {
                marks.push((wps.len() - 1, MarkerKind::View(kept.len())));
                kept.push(wps.len() - 1);
            }
        }
        let (mut plan, arrivals) =
            self.finish("collect_helix", &wps, marks)
                .map_err(|e| PlanError::HelixInfeasible {
                    waypoint: run.first,
                    view: None,
                    reason: e.to_string(),
                })?;
        plan.views = kept
            .iter()
            .enumerate()
            .map(|(index, &i)| {
                let joints = wps[i].q;
                ViewPose {
                    index,
                    t: arrivals[i],
                    joints,
                    camera: self.model.fk_world(&joints, EndFrame::Camera),
                }
            })
            .collect();
        plan.arc_deg = run.arc.to_degrees();
        let choice = HelixChoice {
            phase_deg: w.cand.phase.to_degrees(),
            clockwise: w.cand.dir < 0.0,
            radius: w.cand.radius,
            height: w.cand.height,
            redundancy: w.cand.redundancy,
            rank: w.rank,
            full: w.full,
            views: plan.views.len(),
            arc_deg: plan.arc_deg,
            candidates,
            ik_iterations,
        };
        if w.rank > 0 || !w.full {
            tracing::info!(?choice, "helix collection differs from the asked helix");
        }
        Ok((plan, choice))
    }
}

/// The refusal for a diagnosed walk: its best arc's views and what stopped the other
/// waypoints (joint limits, reach, table, branch flips).
fn refusal(spec: &HelixSpec, diag: Option<&Walk>, needed: usize, found: usize) -> PlanError {
    let mut limits = [0usize; DOF + 1];
    let (mut reach, mut flips) = (0usize, 0usize);
    let mut table: Vec<(&'static str, usize)> = Vec::new();
    for b in diag.iter().flat_map(|d| d.blocked.iter().flatten()) {
        match *b {
            Blocked::JointLimit { joint } => limits[joint.min(DOF)] += 1,
            Blocked::NoSolution | Blocked::OutOfReach => reach += 1,
            Blocked::Table { what } => match table.iter_mut().find(|(w, _)| *w == what) {
                Some((_, n)) => *n += 1,
                None => table.push((what, 1)),
            },
            Blocked::Jump => flips += 1,
        }
    }
    let mut why = Vec::new();
    let mut joints: Vec<(usize, usize)> = limits
        .iter()
        .enumerate()
        .filter(|(_, n)| **n > 0)
        .map(|(j, n)| (j, *n))
        .collect();
    joints.sort_by_key(|j| std::cmp::Reverse(j.1));
    for (j, n) in joints {
        why.push(format!("{n} past joint {j}'s limit"));
    }
    if reach > 0 {
        why.push(format!("{reach} out of reach"));
    }
    for (what, n) in table {
        why.push(format!("{n} with the {what} under the table"));
    }
    if flips > 0 {
        why.push(format!("{flips} with an IK branch flip"));
    }
    if why.is_empty() {
        why.push("the search budget ran out".into());
    }
    PlanError::CollectionInfeasible {
        views: diag.and_then(|d| d.best).map_or(0, |r| r.views).max(found),
        asked: spec.views,
        needed,
        reason: format!(
            "of its {} waypoints {}",
            diag.map_or(0, |d| d.pts.len()),
            why.join(", ")
        ),
    }
}

/// `a` is a better run than `b`: more views, then a wider arc.
fn beats(a: &Run, b: &Run) -> bool {
    a.views > b.views || (a.views == b.views && a.arc > b.arc + 1e-9)
}

/// The run of waypoints `start..=end` trimmed to its first and last view.
fn trimmed(pts: &[Pt], start: usize, end: usize) -> Option<Run> {
    let first = (start..=end).find(|&i| pts[i].view.is_some())?;
    let last = (start..=end).rev().find(|&i| pts[i].view.is_some())?;
    let views = (first..=last).filter(|&i| pts[i].view.is_some()).count();
    Some(Run {
        first,
        last,
        views,
        arc: pts[last].travel - pts[first].travel,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn pt(view: Option<usize>, travel: f64) -> Pt {
        Pt {
            camera: Point3::origin(),
            view,
            travel,
        }
    }

    #[test]
    fn runs_are_trimmed_to_their_views_and_ranked_by_views_then_arc() {
        let pts = [
            pt(Some(0), 0.0),
            pt(None, 0.1),
            pt(Some(1), 0.2),
            pt(None, 0.3),
            pt(Some(2), 0.4),
            pt(None, 0.5),
        ];
        let r = trimmed(&pts, 1, 5).expect("a run with views");
        assert_eq!((r.first, r.last, r.views), (2, 4, 2));
        assert!((r.arc - 0.2).abs() < 1e-12);
        assert!(trimmed(&pts, 1, 1).is_none());
        let more = Run { views: 3, ..r };
        let wider = Run { arc: 0.3, ..r };
        assert!(beats(&more, &r) && beats(&wider, &r) && !beats(&r, &r));
    }

    #[test]
    fn the_asked_helix_comes_first_and_every_candidate_stays_in_range() {
        let p = Planner::default();
        let spec = HelixSpec::new(Point3::new(0.6, 0.1, 0.05), 0.15, 0.03, 0.75, 14);
        let c = p.candidates(&spec);
        let first = c.first().copied().expect("candidates");
        assert_eq!((first.phase, first.dir, first.radius, first.height, first.redundancy), (0.0, 1.0, 0.15, 0.15, 0));
        // 8 phases x 2 directions x 3 radii x 3 heights, each with every redundancy variant.
        assert_eq!(c.len(), 8 * 2 * 3 * 3 * p.config.collect.redundancy_variants);
        assert!(c.windows(2).all(|w| w[0].cost <= w[1].cost));
        assert!(c.iter().all(|k| (0.05..=0.40).contains(&k.radius) && (0.0..=0.5).contains(&k.height)));
        assert!(c.iter().all(|k| k.phase.abs() <= PI + 1e-9));
        // The helix points of a candidate: ends are views, and the travel is the full turn.
        let pts = p.helix_points(&spec, first.phase, first.dir);
        assert!(pts.first().is_some_and(|q| q.view == Some(0)));
        assert!(pts.last().is_some_and(|q| q.view == Some(13) && (q.travel - 1.5 * PI).abs() < 1e-12));
    }

    /// The reach prefilter never discards a camera pose the arm can take.
    #[test]
    fn the_arm_length_test_accepts_every_reachable_camera_pose() {
        let p = Planner::default();
        let m = &p.model;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..5000 {
            let q = Joints::from_fn(|i, _| rng.gen_range(m.lower[i]..m.upper[i]));
            let cam = m.fk_world(&q, EndFrame::Camera);
            let c = Point3::from(cam.translation.vector);
            let axis = cam.rotation * Vector3::z();
            assert!(p.within_arm_length(&c, &axis), "{q:?}");
        }
        // A camera 1.2 m from the shoulder is not.
        let c = Point3::new(1.2, 0.0, crate::kinematics::SHOULDER_HEIGHT);
        assert!(!p.within_arm_length(&c, &Vector3::x()));
    }

    /// Relaxing moves the joints without moving the camera or its optical axis (to first order).
    #[test]
    fn relaxing_keeps_the_camera_pose() {
        let p = Planner::default();
        let q = Joints::from([0.3, 1.1, 0.4, 1.5, 0.2, 1.45, -0.3]);
        let r = p.relaxed(&q);
        assert!((r - q).amax() > 1e-4 && (r - q).amax() <= 0.05 + 1e-12);
        assert!(r[5].abs() < q[5].abs(), "J6 moves away from its limit");
        let (a, b) = (p.model.fk_frame(&q, EndFrame::Camera), p.model.fk_frame(&r, EndFrame::Camera));
        assert!((a.pos - b.pos).norm() < 2e-3);
        assert!(a.z_axis().angle(&b.z_axis()) < 0.3_f64.to_radians());
    }
}
