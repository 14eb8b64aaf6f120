//! Pointing geometry and its decision: the ray from the head through the hand, smoothed over
//! the last skeleton frames, and the detection whose centroid has the smallest angle to it.

use hri_protocol::{Detection, PointedObject, PointingOutcome, Skeleton};
use nalgebra::{Point3, Unit, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Parameters of the pointing decision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PointingConfig {
    /// Largest angle between the ray and the direction to a centroid, degrees.
    pub threshold_deg: f64,
    /// Expected angular pointing error (standard deviation per axis), degrees.
    pub noise_deg: f64,
    /// Under this posterior of the best candidate (Gaussian angular error of `noise_deg`
    /// over the candidates) the answer is `Ambiguous`: the robot should ask.
    pub min_posterior: f64,
    /// Skeleton frames averaged into the ray.
    pub smooth_frames: usize,
    /// Skeletons older than this do not count, ms.
    pub max_skeleton_age_ms: u64,
    /// Skeletons with a lower tracker confidence are ignored.
    pub min_confidence: f32,
    /// Head-to-hand distance below which there is no usable ray, metres.
    pub min_head_hand_m: f64,
    /// A ray closer than this to straight down is an arm at rest, not pointing, degrees.
    pub min_from_down_deg: f64,
    /// A pointing pose held this long (ms) within `steady_spread_deg` publishes a target.
    pub steady_hold_ms: u64,
    pub steady_spread_deg: f64,
    /// Detections older than this are not pointed at, ms.
    pub max_detections_age_ms: u64,
    /// Detections whose centroids lie closer than this are one object seen twice (two boxes,
    /// two labels): only the higher-scoring one is a candidate, metres.
    pub same_object_m: f64,
}

impl Default for PointingConfig {
    fn default() -> Self {
        Self {
            threshold_deg: 10.0,
            noise_deg: 2.5,
            min_posterior: 0.9,
            smooth_frames: 5,
            max_skeleton_age_ms: 500,
            min_confidence: 0.3,
            min_head_hand_m: 0.15,
            min_from_down_deg: 25.0,
            steady_hold_ms: 800,
            steady_spread_deg: 3.0,
            max_detections_age_ms: 2000,
            same_object_m: 0.035,
        }
    }
}

/// Why a skeleton frame gives no ray.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SkeletonIssue {
    #[error("a joint is not finite")]
    NonFinite,
    #[error("hand is {0:.3} m from the head: no pointing ray")]
    HandAtHead(f64),
    #[error("tracker confidence {0} is below the minimum")]
    LowConfidence(f32),
}

/// A pointing ray: from the head through the hand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub head: Point3<f64>,
    pub hand: Point3<f64>,
    pub dir: Unit<Vector3<f64>>,
}

impl Ray {
    /// The ray of one skeleton frame.
    pub fn from_skeleton(s: &Skeleton, cfg: &PointingConfig) -> Result<Ray, SkeletonIssue> {
        let finite = |p: &Point3<f64>| p.iter().all(|v| v.is_finite());
        if !finite(&s.head) || !finite(&s.hand) || !s.confidence.is_finite() {
            return Err(SkeletonIssue::NonFinite);
        }
        if s.confidence < cfg.min_confidence {
            return Err(SkeletonIssue::LowConfidence(s.confidence));
        }
        let v = s.hand - s.head;
        let d = v.norm();
        if d < cfg.min_head_hand_m {
            return Err(SkeletonIssue::HandAtHead(d));
        }
        Ok(Ray { head: s.head, hand: s.hand, dir: Unit::new_normalize(v) })
    }

    /// Angle from the ray to the direction head -> `p`, degrees.
    pub fn angle_to(&self, p: &Point3<f64>) -> f64 {
        (p - self.head).angle(&self.dir).to_degrees()
    }

    /// Whether `p` lies beyond the hand along the ray.
    pub fn in_front_of_hand(&self, p: &Point3<f64>) -> bool {
        (p - self.hand).dot(&self.dir) > 0.0
    }

    /// Whether the arm is raised to point rather than hanging at rest.
    pub fn is_pointing_pose(&self, cfg: &PointingConfig) -> bool {
        self.dir.angle(&-Vector3::z()).to_degrees() >= cfg.min_from_down_deg
    }
}

/// Picks the detection the ray points at. Detections without a centroid, or whose centroid
/// is behind the hand, are not candidates; of two within `same_object_m` only the
/// higher-scoring one is.
pub fn resolve(ray: &Ray, detections: &[Detection], cfg: &PointingConfig) -> PointingOutcome {
    let mut by_score: Vec<&Detection> = detections.iter().collect();
    by_score.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut distinct: Vec<&Detection> = Vec::with_capacity(by_score.len());
    for d in by_score {
        let seen = d.centroid.as_ref().is_some_and(|c| {
            distinct.iter().any(|k| k.centroid.as_ref().is_some_and(|kc| (kc - c).norm() < cfg.same_object_m))
        });
        if !seen {
            distinct.push(d);
        }
    }
    let mut cands: Vec<(f64, &Detection)> = distinct
        .into_iter()
        .filter_map(|d| {
            let c = d.centroid.as_ref()?;
            if !c.iter().all(|v| v.is_finite()) || !ray.in_front_of_hand(c) {
                return None;
            }
            let a = ray.angle_to(c);
            a.is_finite().then_some((a, d))
        })
        .collect();
    cands.sort_by(|a, b| a.0.total_cmp(&b.0));
    let pointed = |(a, d): (f64, &Detection)| PointedObject { detection: d.clone(), angle_deg: a.clamp(0.0, 180.0) };
    match cands.as_slice() {
        [first, ..] if first.0 > cfg.threshold_deg => PointingOutcome::NothingThere,
        [first, second, ..] if posterior(first.0, &cands, cfg) < cfg.min_posterior => {
            PointingOutcome::Ambiguous { first: pointed(*first), second: pointed(*second) }
        }
        [first, ..] => PointingOutcome::Target(pointed(*first)),
        [] => PointingOutcome::NothingThere,
    }
}

/// Posterior of the candidate at angle `best` among all, with a Gaussian angular error.
fn posterior(best: f64, cands: &[(f64, &Detection)], cfg: &PointingConfig) -> f64 {
    let two_s2 = 2.0 * cfg.noise_deg.max(0.1).powi(2);
    let z: f64 = cands.iter().map(|(a, _)| (-(a * a - best * best) / two_s2).exp()).sum();
    1.0 / z
}

/// The last skeleton frames of the pointing person, smoothed into one ray.
#[derive(Debug, Clone, Default)]
pub struct SkeletonWindow {
    frames: VecDeque<(u64, Ray)>,
    /// Frames dropped as unusable, by reason, for status.
    pub rejected: u64,
}

impl SkeletonWindow {
    /// Adds one frame received at `now_ns` (a monotonic clock); an unusable one is counted
    /// and returned as the error.
    pub fn push(&mut self, s: &Skeleton, now_ns: u64, cfg: &PointingConfig) -> Result<(), SkeletonIssue> {
        match Ray::from_skeleton(s, cfg) {
            Ok(r) => {
                self.frames.push_back((now_ns, r));
                while self.frames.len() > cfg.smooth_frames.max(1) {
                    self.frames.pop_front();
                }
                Ok(())
            }
            Err(e) => {
                self.rejected += 1;
                Err(e)
            }
        }
    }

    /// The mean ray of the recent frames, `None` when no frame is recent enough.
    pub fn ray(&self, now_ns: u64, cfg: &PointingConfig) -> Option<Ray> {
        let max_age = cfg.max_skeleton_age_ms.saturating_mul(1_000_000);
        let recent: Vec<&Ray> = self.frames.iter().filter(|(t, _)| now_ns.saturating_sub(*t) <= max_age).map(|(_, r)| r).collect();
        if recent.is_empty() {
            return None;
        }
        let n = recent.len() as f64;
        let head = recent.iter().fold(Vector3::zeros(), |a, r| a + r.head.coords) / n;
        let hand = recent.iter().fold(Vector3::zeros(), |a, r| a + r.hand.coords) / n;
        let dir = recent.iter().fold(Vector3::zeros(), |a, r| a + r.dir.into_inner());
        let dir = Unit::try_new(dir, 1e-9)?;
        Some(Ray { head: Point3::from(head), hand: Point3::from(hand), dir })
    }
}

/// Detects a pointing pose held steady, firing once per hold.
#[derive(Debug, Clone, Default)]
pub struct SteadyPose {
    anchor: Option<(u64, Unit<Vector3<f64>>)>,
    fired: bool,
}

impl SteadyPose {
    /// Feeds the current smoothed ray; true exactly once when the pose has been held for
    /// `steady_hold_ms` within `steady_spread_deg` of where it started.
    pub fn update(&mut self, ray: Option<&Ray>, now_ns: u64, cfg: &PointingConfig) -> bool {
        let Some(r) = ray.filter(|r| r.is_pointing_pose(cfg)) else {
            *self = Self::default();
            return false;
        };
        match self.anchor {
            Some((_, d)) if d.angle(&r.dir).to_degrees() <= cfg.steady_spread_deg => {}
            _ => {
                self.anchor = Some((now_ns, r.dir));
                self.fired = false;
            }
        }
        let Some((t0, _)) = self.anchor else { return false };
        if !self.fired && now_ns.saturating_sub(t0) >= cfg.steady_hold_ms.saturating_mul(1_000_000) {
            self.fired = true;
            return true;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hri_protocol::BBox;

    fn det(label: &str, c: [f64; 3]) -> Detection {
        Detection {
            bbox: BBox::from_xywh(0.0, 0.0, 10.0, 10.0),
            label_id: 1,
            label: label.into(),
            score: 0.9,
            objectness: 0.9,
            centroid: Some(Point3::new(c[0], c[1], c[2])),
        }
    }

    fn skel(head: [f64; 3], hand: [f64; 3]) -> Skeleton {
        Skeleton { person_id: 1, stamp_ns: 0, head: head.into(), hand: hand.into(), confidence: 1.0 }
    }

    fn toward(head: [f64; 3], target: [f64; 3], t: f64) -> [f64; 3] {
        [head[0] + (target[0] - head[0]) * t, head[1] + (target[1] - head[1]) * t, head[2] + (target[2] - head[2]) * t]
    }

    const HEAD: [f64; 3] = [1.6, 0.4, 0.9];

    #[test]
    fn picks_the_object_on_the_ray_and_reports_ties_and_misses() {
        let cfg = PointingConfig::default();
        let dets = vec![det("cup", [0.6, 0.0, 0.05]), det("book", [0.6, -0.4, 0.05])];
        let ray = Ray::from_skeleton(&skel(HEAD, toward(HEAD, [0.6, 0.0, 0.05], 0.4)), &cfg).expect("ray");
        match resolve(&ray, &dets, &cfg) {
            PointingOutcome::Target(t) => assert_eq!(t.detection.label, "cup"),
            other => panic!("{other:?}"),
        }
        // Two objects one behind the other along the ray.
        let close = vec![det("cup", [0.6, 0.0, 0.05]), det("mouse", [0.55, 0.0, 0.04])];
        assert!(matches!(resolve(&ray, &close, &cfg), PointingOutcome::Ambiguous { .. }));
        // Pointing at the empty middle of the table.
        let ray = Ray::from_skeleton(&skel(HEAD, toward(HEAD, [0.6, 0.7, 0.0], 0.4)), &cfg).expect("ray");
        assert_eq!(resolve(&ray, &dets, &cfg), PointingOutcome::NothingThere);
        assert_eq!(resolve(&ray, &[], &cfg), PointingOutcome::NothingThere);
    }

    #[test]
    fn two_boxes_on_one_object_are_one_candidate() {
        let cfg = PointingConfig::default();
        let ray = Ray::from_skeleton(&skel(HEAD, toward(HEAD, [0.65, 0.1, 0.02], 0.4)), &cfg).expect("ray");
        let mut banana = det("banana", [0.65, 0.1, 0.02]);
        banana.score = 0.53;
        let mut scissors = det("scissors", [0.63, 0.105, 0.02]);
        scissors.score = 0.30;
        match resolve(&ray, &[scissors.clone(), banana.clone()], &cfg) {
            PointingOutcome::Target(t) => assert_eq!(t.detection.label, "banana"),
            other => panic!("{other:?}"),
        }
        let apart = PointingConfig { same_object_m: 0.0, ..cfg };
        assert!(matches!(resolve(&ray, &[scissors, banana], &apart), PointingOutcome::Ambiguous { .. }));
    }

    #[test]
    fn hand_behind_the_head_points_at_nothing() {
        let cfg = PointingConfig::default();
        let dets = vec![det("cup", [0.6, 0.0, 0.05])];
        let fwd = toward(HEAD, [0.6, 0.0, 0.05], 0.4);
        let back = [2.0 * HEAD[0] - fwd[0], 2.0 * HEAD[1] - fwd[1], 2.0 * HEAD[2] - fwd[2]];
        let ray = Ray::from_skeleton(&skel(HEAD, back), &cfg).expect("ray");
        assert_eq!(resolve(&ray, &dets, &cfg), PointingOutcome::NothingThere);
        // An object between the head and the hand is not in front of the hand.
        let ray = Ray::from_skeleton(&skel(HEAD, toward(HEAD, [0.6, 0.0, 0.05], 1.2)), &cfg).expect("ray");
        assert_eq!(resolve(&ray, &dets, &cfg), PointingOutcome::NothingThere);
    }

    #[test]
    fn bad_skeletons_give_no_ray_and_stale_ones_expire() {
        let cfg = PointingConfig::default();
        let mut s = skel(HEAD, [1.2, 0.3, 0.7]);
        s.hand.x = f64::NAN;
        assert_eq!(Ray::from_skeleton(&s, &cfg), Err(SkeletonIssue::NonFinite));
        assert!(matches!(Ray::from_skeleton(&skel(HEAD, [1.6, 0.4, 0.85]), &cfg), Err(SkeletonIssue::HandAtHead(_))));
        let mut w = SkeletonWindow::default();
        assert!(w.push(&s, 0, &cfg).is_err());
        assert_eq!(w.rejected, 1);
        w.push(&skel(HEAD, [1.2, 0.3, 0.7]), 1_000_000_000, &cfg).expect("valid");
        assert!(w.ray(1_100_000_000, &cfg).is_some());
        assert!(w.ray(2_000_000_000, &cfg).is_none());
    }

    #[test]
    fn smoothing_averages_jitter_and_steady_pose_fires_once() {
        let cfg = PointingConfig::default();
        let target = [0.6, 0.0, 0.05];
        let mut w = SkeletonWindow::default();
        let mut steady = SteadyPose::default();
        let mut fired = 0;
        for i in 0..40u64 {
            let jitter = if i % 2 == 0 { 0.01 } else { -0.01 };
            let mut hand = toward(HEAD, target, 0.4);
            hand[1] += jitter;
            let t = i * 33_000_000;
            w.push(&skel(HEAD, hand), t, &cfg).expect("valid");
            let ray = w.ray(t, &cfg);
            if steady.update(ray.as_ref(), t, &cfg) {
                fired += 1;
                assert!(t >= 800_000_000);
            }
        }
        assert_eq!(fired, 1);
        let ray = w.ray(39 * 33_000_000, &cfg).expect("ray");
        assert!(ray.angle_to(&target.into()) < 0.5, "{}", ray.angle_to(&target.into()));
        // An arm hanging down is not a pointing pose.
        let rest = Ray::from_skeleton(&skel(HEAD, [1.6, 0.58, 0.05]), &cfg).expect("ray");
        assert!(!rest.is_pointing_pose(&cfg));
        assert!(!SteadyPose::default().update(Some(&rest), 0, &cfg));
    }
}
