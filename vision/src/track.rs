//! The collection tracker (the paper uses TLD): tracking-by-detection on the eye-in-hand
//! frames of a helix collection. A MOSSE filter follows the object frame to frame with the
//! camera motion compensated through the known poses; its peak-to-sidelobe ratio and a
//! forward-backward check detect failure; with depth, the box extent comes from the object's
//! segment near the known 3D target, and after a failure the target projected through the
//! camera pose re-acquires it. Without depth but with a known target, the projected target
//! places the box (the filter may refine it by `rgb_max_shift`) and the object's colour
//! against the table around it gives the box's extent. Every tracked frame yields the crop
//! for the teach request.

use hri_protocol::{BBox, CameraFrame, Intrinsics};
use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

use crate::centroid::{centroid_raw, CentroidConfig};
use crate::image::GreyImage;
use crate::mosse::{Mosse, Region};
use crate::segment::{segment, segment_colour, SegmentQuery};

/// Tracker parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrackerConfig {
    /// Filter patch side (a power of two).
    pub patch: usize,
    /// Search region side over box side.
    pub padding: f32,
    /// Gaussian target width, patch pixels.
    pub sigma: f32,
    pub lambda: f32,
    /// Filter learning rate per frame.
    pub learning_rate: f32,
    /// Relative scales tried each frame (around the scale change the pose predicts).
    pub scales: Vec<f32>,
    /// Below this peak-to-sidelobe ratio the track is lost.
    pub psr_lost: f32,
    /// Above this forward-backward error (fraction of the box diagonal) the track is lost.
    pub fb_max: f32,
    /// Depth at the box centre farther than this from the target's (metres, plus the object
    /// radius) means something occludes it.
    pub depth_tolerance: f64,
    /// Height of the support plane (table top) in the world, metres.
    pub support_z: f64,
    pub support_margin: f64,
    /// Object radius assumed when initialised on the whole image, metres.
    pub default_radius: f64,
    /// Fewest segment pixels for a depth box or a re-acquisition.
    pub min_segment_pixels: usize,
    /// Margin kept inside the image by a whole-image initial box without depth (fraction).
    pub whole_image_margin: f64,
    /// Without depth, the largest shift (fraction of the box diagonal) the filter may make
    /// from the box the camera motion predicts (0: the prediction alone; the filter's shifts
    /// hurt at the helix's 24 degree view steps).
    pub rgb_max_shift: f32,
    /// Without depth, the colour segment is searched in the predicted box scaled by this.
    pub rgb_window: f64,
    /// Without depth, the colour distance from the table (levels) that marks object pixels.
    pub rgb_min_diff: u8,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            patch: 32,
            padding: 1.6,
            sigma: 2.0,
            lambda: 0.01,
            learning_rate: 0.15,
            scales: vec![0.95, 1.0, 1.05],
            psr_lost: 5.0,
            fb_max: 0.15,
            depth_tolerance: 0.05,
            support_z: 0.0,
            support_margin: 0.002,
            default_radius: 0.2,
            min_segment_pixels: 30,
            whole_image_margin: 0.05,
            rgb_max_shift: 0.0,
            rgb_window: 2.2,
            rgb_min_diff: 40,
        }
    }
}

/// Why tracking failed in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LostReason {
    /// The filter's peak-to-sidelobe ratio fell under the threshold.
    LowConfidence,
    /// Tracking back to the previous frame did not return to the previous box.
    ForwardBackward,
    /// Something is in front of the target (depth at the box much nearer than the target).
    Occluded,
    /// The projected target is outside the image.
    OutOfView,
    /// Not re-acquired yet.
    NotFound,
}

/// What the tracker says about one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum TrackState {
    Tracked,
    /// Found again after a failure, from the projected target.
    Reacquired,
    Lost(LostReason),
}

/// The result for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackStep {
    pub frame_id: u64,
    pub state: TrackState,
    /// The object's box; `None` when lost.
    pub rect: Option<BBox<f64>>,
    /// Filter confidence (0 when the filter did not run).
    pub psr: f32,
}

/// Errors of the tracker's inputs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackError {
    #[error("frame has {got} RGB bytes for a {w}x{h} image")]
    BadFrame { got: usize, w: u32, h: u32 },
    #[error("patch side {0} is not a power of two of at least 8")]
    BadPatch(usize),
    #[error("initial box {0:?} does not overlap the image")]
    BadBox(BBox<f64>),
    #[error("the tracker has not been initialised")]
    NotInitialised,
}

/// The object in 3D, for motion compensation, depth boxes and re-acquisition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target3 {
    pub center: Point3<f64>,
    pub radius: f64,
}

/// The collection tracker. Create, initialise on the first frame, then [`Self::step`] each view.
#[derive(Debug)]
pub struct CollectionTracker {
    cfg: TrackerConfig,
    filter: Mosse,
    back: Mosse,
    target: Option<Target3>,
    rect: Option<BBox<f64>>,
    prev: Option<(GreyImage, BBox<f64>, Isometry3<f64>)>,
    initialised: bool,
}

fn grey_of(f: &CameraFrame) -> Result<GreyImage, TrackError> {
    let k = f.intrinsics;
    GreyImage::from_rgb(k.width as usize, k.height as usize, &f.rgb).ok_or(TrackError::BadFrame {
        got: f.rgb.len(),
        w: k.width,
        h: k.height,
    })
}

fn region(r: &BBox<f64>, pad: f32) -> Region {
    let (cx, cy) = r.center();
    Region { cx: cx as f32, cy: cy as f32, w: (r.width() as f32 * pad).max(4.0), h: (r.height() as f32 * pad).max(4.0) }
}

fn has_depth(f: &CameraFrame) -> bool {
    !f.depth_mm.is_empty() && f.depth_mm.len() == f.intrinsics.pixels()
}

/// Median of valid depth in the central fifth of `r`, metres.
fn center_depth(f: &CameraFrame, r: &BBox<f64>) -> Option<f64> {
    let (xs, ys) = r.scaled(0.2).clip(f64::from(f.intrinsics.width), f64::from(f.intrinsics.height)).pixel_ranges();
    let w = f.intrinsics.width as usize;
    let mut d: Vec<u16> = ys.flat_map(|y| xs.clone().map(move |x| (x, y))).map(|(x, y)| f.depth_mm[y * w + x]).filter(|&d| d > 0).collect();
    if d.is_empty() {
        return None;
    }
    let mid = d.len() / 2;
    Some(f64::from(*d.select_nth_unstable(mid).1) * 1e-3)
}

impl CollectionTracker {
    pub fn new(cfg: TrackerConfig) -> Result<Self, TrackError> {
        let mk = |c: &TrackerConfig| Mosse::new(c.patch, c.sigma, c.lambda, c.learning_rate);
        let (Some(filter), Some(back)) = (mk(&cfg), mk(&cfg)) else { return Err(TrackError::BadPatch(cfg.patch)) };
        if cfg.patch < 8 {
            return Err(TrackError::BadPatch(cfg.patch));
        }
        Ok(Self { cfg, filter, back, target: None, rect: None, prev: None, initialised: false })
    }

    /// The 3D target in use.
    pub fn target(&self) -> Option<Target3> {
        self.target
    }

    /// Forgets the current box (the caller found it holds something other than the target):
    /// the next [`Self::step`] re-acquires the object from the projected target.
    pub fn drop_track(&mut self) {
        self.rect = None;
    }

    /// Initialises on `rect` in `frame`. With depth and no `target`, the target comes from the
    /// box's centroid; its radius from the box's metric size.
    pub fn init_box(&mut self, frame: &CameraFrame, rect: BBox<f64>, target: Option<Point3<f64>>) -> Result<TrackStep, TrackError> {
        let grey = grey_of(frame)?;
        let k = frame.intrinsics;
        let r = rect.clip(f64::from(k.width), f64::from(k.height));
        if !r.is_finite() || r.area() < 4.0 {
            return Err(TrackError::BadBox(rect));
        }
        let mut t = target.map(|c| Target3 { center: c, radius: self.cfg.default_radius });
        if let (Some(c), false) = (target, has_depth(frame)) {
            // Without depth the box's metric size comes from the target's distance.
            if let Some((_, _, z)) = k.project_world(&frame.pose, &c) {
                let metric = 0.5 * r.width().hypot(r.height()) * z / k.fx.min(k.fy);
                t = Some(Target3 { center: c, radius: (1.3 * metric).clamp(0.04, 0.4) });
            }
        }
        if has_depth(frame) {
            let cc = CentroidConfig { support_z: Some(self.cfg.support_z), ..Default::default() };
            if let Ok(c) = centroid_raw(&k, &frame.pose, &frame.depth_mm, &r.to_f32(), &cc) {
                let metric = 0.5 * r.width().hypot(r.height()) * c.median_depth / k.fx.min(k.fy);
                let radius = (1.3 * metric).clamp(0.04, 0.4);
                t = Some(Target3 { center: target.unwrap_or(c.world), radius });
            }
        }
        self.target = t;
        Ok(self.start(frame, grey, r, TrackState::Tracked))
    }

    /// Initialises on the whole image (the camera starts close to the object, as in the
    /// paper); with depth and a target the box shrinks to the object's segment.
    pub fn init_whole_image(&mut self, frame: &CameraFrame, target: Option<Point3<f64>>) -> Result<TrackStep, TrackError> {
        let grey = grey_of(frame)?;
        let k = frame.intrinsics;
        let (w, h) = (f64::from(k.width), f64::from(k.height));
        let m = self.cfg.whole_image_margin;
        let whole = BBox::new(w * m, h * m, w * (1.0 - m), h * (1.0 - m));
        self.target = target.map(|c| Target3 { center: c, radius: self.cfg.default_radius });
        let mut r = whole;
        if let (Some(t), true) = (self.target, has_depth(frame)) {
            let seed = k.project_world(&frame.pose, &t.center).map_or((w / 2.0, h / 2.0), |(u, v, _)| (u, v));
            if let Some(s) = self.segment_at(frame, &t, seed, BBox::new(0.0, 0.0, w, h)) {
                r = s;
                if let Ok(c) = centroid_raw(&k, &frame.pose, &frame.depth_mm, &r.to_f32(), &CentroidConfig::default()) {
                    let metric = 0.5 * r.width().hypot(r.height()) * c.median_depth / k.fx.min(k.fy);
                    self.target = Some(Target3 { center: t.center, radius: (1.5 * metric).clamp(0.1, 0.4) });
                }
            }
        }
        Ok(self.start(frame, grey, r, TrackState::Tracked))
    }

    fn start(&mut self, frame: &CameraFrame, grey: GreyImage, r: BBox<f64>, state: TrackState) -> TrackStep {
        self.filter.init(&grey, &region(&r, self.cfg.padding));
        self.rect = Some(r);
        self.prev = Some((grey, r, frame.pose));
        self.initialised = true;
        TrackStep { frame_id: frame.frame_id, state, rect: Some(r), psr: 0.0 }
    }

    fn segment_at(&self, frame: &CameraFrame, t: &Target3, seed: (f64, f64), window: BBox<f64>) -> Option<BBox<f64>> {
        let q = SegmentQuery {
            target: t.center,
            radius: t.radius,
            support_z: self.cfg.support_z,
            support_margin: self.cfg.support_margin,
            seed,
            window,
        };
        segment(&frame.intrinsics, &frame.pose, &frame.depth_mm, &q, self.cfg.min_segment_pixels).map(|s| s.rect)
    }

    /// Where the target projects in a frame: pixel and depth, if in front of the camera.
    fn project(&self, k: &Intrinsics, pose: &Isometry3<f64>) -> Option<(f64, f64, f64)> {
        self.target.and_then(|t| k.project_world(pose, &t.center))
    }

    /// Tracks the object into `frame`.
    pub fn step(&mut self, frame: &CameraFrame) -> Result<TrackStep, TrackError> {
        if !self.initialised {
            return Err(TrackError::NotInitialised);
        }
        let grey = grey_of(frame)?;
        let k = frame.intrinsics;
        let (w, h) = (f64::from(k.width), f64::from(k.height));
        let now = self.project(&k, &frame.pose);
        let in_view = now.map(|(u, v, _)| u >= 0.0 && v >= 0.0 && u < w && v < h);
        if in_view == Some(false) || (self.target.is_some() && now.is_none()) {
            self.rect = None;
            return Ok(self.lost(frame, grey, LostReason::OutOfView, 0.0));
        }
        match self.rect {
            Some(r) => self.follow(frame, grey, r, now),
            None => Ok(self.reacquire(frame, grey, now)),
        }
    }

    fn lost(&mut self, frame: &CameraFrame, grey: GreyImage, reason: LostReason, psr: f32) -> TrackStep {
        if let Some((_, r, _)) = &self.prev {
            let r = *r;
            self.prev = Some((grey, r, frame.pose));
        }
        TrackStep { frame_id: frame.frame_id, state: TrackState::Lost(reason), rect: None, psr }
    }

    fn follow(&mut self, frame: &CameraFrame, grey: GreyImage, r: BBox<f64>, now: Option<(f64, f64, f64)>) -> Result<TrackStep, TrackError> {
        let k = frame.intrinsics;
        let (mut cx, mut cy) = r.center();
        let mut scale_prior = 1.0;
        // Camera motion: shift (and scale) the box as the target's projection moves.
        if let (Some((u1, v1, z1)), Some((_, _, pose0))) = (now, &self.prev) {
            if let Some((u0, v0, z0)) = self.project(&k, pose0) {
                cx += u1 - u0;
                cy += v1 - v0;
                scale_prior = (z0 / z1).clamp(0.7, 1.4);
            }
        }
        let pred = BBox::from_center(cx, cy, r.width() * scale_prior, r.height() * scale_prior);
        let reg = region(&pred, self.cfg.padding);
        let mut best = None;
        for &s in &self.cfg.scales.clone() {
            let resp = self.filter.respond(&grey, &reg, s);
            if best.is_none_or(|(_, b): (f32, crate::mosse::Response)| resp.peak > b.peak) {
                best = Some((s, resp));
            }
        }
        let Some((s, resp)) = best else { return Ok(self.lost(frame, grey, LostReason::LowConfidence, 0.0)) };
        let (ncx, ncy) = (cx + f64::from(resp.dx), cy + f64::from(resp.dy));
        let mut nr = BBox::from_center(ncx, ncy, pred.width() * f64::from(s), pred.height() * f64::from(s));
        let mut failure = (resp.psr < self.cfg.psr_lost).then_some(LostReason::LowConfidence);
        if let (None, Some((pg, pr, _))) = (failure, &self.prev) {
            // Forward-backward: a filter trained here must find the previous box again.
            let here = region(&nr, self.cfg.padding);
            self.back.init_single(&grey, &here);
            let (p0x, p0y) = pr.center();
            let (mx, my) = (cx - p0x, cy - p0y);
            let there = Region { cx: (ncx - mx) as f32, cy: (ncy - my) as f32, ..here };
            let b = self.back.respond(pg, &there, 1.0);
            let (qx, qy) = (ncx - mx + f64::from(b.dx), ncy - my + f64::from(b.dy));
            let fb = (qx - p0x).hypot(qy - p0y) / nr.width().hypot(nr.height()).max(1.0);
            if fb > f64::from(self.cfg.fb_max) {
                failure = Some(LostReason::ForwardBackward);
            }
        }
        let mut redetected = false;
        if let (Some(t), true, Some((u, v, z))) = (self.target, has_depth(frame), now) {
            // Tracking by detection: the object's depth segment near the filter's answer (or,
            // when the filter failed, near the projected target) gives the box.
            if let Some(d) = center_depth(frame, &pred) {
                if d < z - t.radius - self.cfg.depth_tolerance {
                    self.rect = None;
                    return Ok(self.lost(frame, grey, LostReason::Occluded, resp.psr));
                }
            }
            let seed = if failure.is_none() { nr.center() } else { (u, v) };
            match self.segment_at(frame, &t, seed, pred.scaled(2.0)) {
                Some(seg) => {
                    redetected = failure.is_some();
                    nr = seg;
                    failure = None;
                }
                None => failure = Some(failure.unwrap_or(LostReason::NotFound)),
            }
        }
        if let (Some(_), false, Some(_)) = (self.target, has_depth(frame), now) {
            // Without depth the known target and camera motion place the box; the filter may
            // only refine it by a fraction of its size, and relearns the view when it fails.
            let shift = (nr.center().0 - pred.center().0).hypot(nr.center().1 - pred.center().1);
            if failure.is_some() || shift > f64::from(self.cfg.rgb_max_shift) * pred.width().hypot(pred.height()) {
                nr = pred;
                redetected = true;
                failure = None;
            }
            // The box extent from the object's colour against the table around it: the aspect
            // turns as the camera circles, which the predicted box cannot follow.
            let window = pred.scaled(self.cfg.rgb_window);
            if let Some(seg) = segment_colour(k.width, k.height, &frame.rgb, &window, nr.center(), self.cfg.rgb_min_diff, self.cfg.min_segment_pixels) {
                let ratio = seg.area() / pred.area().max(1.0);
                if (0.1..=2.0).contains(&ratio) && seg.intersect(&pred).area() > 0.0 {
                    nr = seg;
                }
            }
        }
        if let Some(reason) = failure {
            self.rect = None;
            return Ok(self.lost(frame, grey, reason, resp.psr));
        }
        let nr = nr.clip(f64::from(k.width), f64::from(k.height));
        if nr.area() < 4.0 {
            self.rect = None;
            return Ok(self.lost(frame, grey, LostReason::OutOfView, resp.psr));
        }
        if redetected {
            self.filter.init(&grey, &region(&nr, self.cfg.padding));
        } else {
            self.filter.update(&grey, &region(&nr, self.cfg.padding));
        }
        self.rect = Some(nr);
        self.prev = Some((grey, nr, frame.pose));
        Ok(TrackStep { frame_id: frame.frame_id, state: TrackState::Tracked, rect: Some(nr), psr: resp.psr })
    }

    fn reacquire(&mut self, frame: &CameraFrame, grey: GreyImage, now: Option<(f64, f64, f64)>) -> TrackStep {
        let k = frame.intrinsics;
        let (Some(t), Some((u, v, z))) = (self.target, now) else {
            return self.lost(frame, grey, LostReason::NotFound, 0.0);
        };
        let side = 2.0 * t.radius * k.fx.min(k.fy) / z.max(1e-3);
        let guess = BBox::from_center(u, v, side, side);
        if has_depth(frame) {
            // The target must be what the camera sees there, not an occluder in front of it.
            if let Some(d) = center_depth(frame, &BBox::from_center(u, v, side * 0.5, side * 0.5)) {
                if d < z - t.radius - self.cfg.depth_tolerance {
                    return self.lost(frame, grey, LostReason::Occluded, 0.0);
                }
            }
            if let Some(seg) = self.segment_at(frame, &t, (u, v), guess.scaled(1.5)) {
                return self.start(frame, grey, seg, TrackState::Reacquired);
            }
            return self.lost(frame, grey, LostReason::NotFound, 0.0);
        }
        let resp = self.filter.respond(&grey, &region(&guess, self.cfg.padding), 1.0);
        if resp.psr >= self.cfg.psr_lost * 1.5 {
            let r = BBox::from_center(u + f64::from(resp.dx), v + f64::from(resp.dy), side, side).clip(f64::from(k.width), f64::from(k.height));
            let step = self.start(frame, grey, r, TrackState::Reacquired);
            return TrackStep { psr: resp.psr, ..step };
        }
        self.lost(frame, grey, LostReason::NotFound, resp.psr)
    }
}

