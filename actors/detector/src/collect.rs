//! One helix collection, without the bus: pairs each `ViewReached` of the arm's motion with the
//! eye-in-hand frame taken at that pose, tracks the object through the views with the
//! hri-vision collection tracker, keeps a fixed-size crop per tracked view, and turns the crops
//! into a `TeachRequest` when the motion finishes.

use std::collections::VecDeque;

use hri_protocol::{
    ArmEventKind, BBox, CameraFrame, CollectPhase, CollectRequest, CollectionStatus, Detections, ImageCrop, TeachRequest, MAX_CROPS,
};
use hri_vision::crop::object_in_crop;
use hri_vision::{centroid_raw, CentroidConfig, CollectionTracker, TrackState, TrackerConfig};
use nalgebra::Isometry3;

use crate::config::{DetectorConfig, TrackerInit};

/// Eye-in-hand frames kept while no view waits for them (a frame may arrive before its
/// `ViewReached`: the two travel on different keys).
const RECENT_FRAMES: usize = 4;

/// The parameters of a collection, from the actor's config.
#[derive(Debug, Clone, PartialEq)]
pub struct CollectParams {
    pub tracker: TrackerConfig,
    pub init: TrackerInit,
    pub crop_size: u32,
    pub crop_context: f64,
    pub min_crops: usize,
    pub pose_tolerance_m: f64,
    pub angle_tolerance_rad: f64,
    /// A tracked box whose 3D centroid lies farther from the request's target than the larger
    /// of this (metres) ...
    pub target_tolerance_m: f64,
    /// ... and this many times the box's metric half-diagonal holds something else: no crop.
    pub target_tolerance_extent: f64,
    /// Centroid parameters for that check.
    pub centroid: CentroidConfig,
}

impl From<&DetectorConfig> for CollectParams {
    fn from(c: &DetectorConfig) -> Self {
        Self {
            tracker: c.tracker.clone(),
            init: c.tracker_init,
            crop_size: c.crop_size,
            crop_context: c.crop_context,
            min_crops: c.min_crops,
            pose_tolerance_m: c.view_pose_tolerance_m,
            angle_tolerance_rad: c.view_angle_tolerance_deg.to_radians(),
            target_tolerance_m: c.crop_target_tolerance_m,
            target_tolerance_extent: c.crop_target_tolerance_extent,
            centroid: c.centroid.clone(),
        }
    }
}

/// What the actor must do after an input.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// Publish this progress.
    Status(CollectionStatus),
    /// The arm finished but some views have no frame yet: wake me with
    /// [`Collection::frames_overdue`] if they do not come.
    AwaitFrames,
    /// Send this to the learner; the collection is over.
    Teach(TeachRequest),
    /// The collection failed; publish it and forget it.
    Failed(String),
}

/// How the views of a collection went.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TrackTally {
    pub tracked: u32,
    pub reacquired: u32,
    pub lost: u32,
    /// Views whose frame never came.
    pub missed: u32,
    /// Tracked views whose box lay too far from the target in 3D: no crop kept.
    pub rejected: u32,
}

/// A collection in progress.
#[derive(Debug)]
pub struct Collection {
    req: CollectRequest,
    params: CollectParams,
    of: u32,
    views: u32,
    pending: VecDeque<(u32, Isometry3<f64>)>,
    seen_index: Vec<u32>,
    recent: VecDeque<CameraFrame>,
    tracker: Option<CollectionTracker>,
    crops: Vec<ImageCrop>,
    /// Crops of the object in the fixed camera's view, sent with the helix crops.
    scene_crops: Vec<ImageCrop>,
    /// A window of that view around the object, sent as the request's scene.
    scene: Option<ImageCrop>,
    /// The depth-segment proposals in that window (its pixels).
    scene_proposals: Vec<BBox>,
    /// Crops kept so far (they leave `crops` with the teach request).
    kept: u32,
    finished: bool,
    done: bool,
    tally: TrackTally,
}

/// Whether two camera poses are the same view within the tolerances.
pub fn same_view(a: &Isometry3<f64>, b: &Isometry3<f64>, tol_m: f64, tol_rad: f64) -> bool {
    (a.translation.vector - b.translation.vector).norm() <= tol_m && a.rotation.angle_to(&b.rotation) <= tol_rad
}

impl Collection {
    pub fn new(req: CollectRequest, params: CollectParams) -> Self {
        Self {
            req,
            params,
            of: 0,
            views: 0,
            pending: VecDeque::new(),
            seen_index: Vec::new(),
            recent: VecDeque::new(),
            tracker: None,
            crops: Vec::new(),
            scene_crops: Vec::new(),
            scene: None,
            scene_proposals: Vec::new(),
            kept: 0,
            finished: false,
            done: false,
            tally: TrackTally::default(),
        }
    }

    pub fn request(&self) -> &CollectRequest {
        &self.req
    }

    pub fn crops(&self) -> &[ImageCrop] {
        &self.crops
    }

    /// Adds a crop of the object as the fixed (Kinect) camera sees it: the viewpoint the
    /// detector will look for it from later. It travels with the helix crops but does not
    /// count towards `min_crops`.
    pub fn add_scene_crop(&mut self, crop: ImageCrop) {
        self.scene_crops.push(crop);
    }

    /// Sets the window of the fixed camera's view around the object ([`scene_window`]) and
    /// the extra proposals the detector scores in it ([`proposals_in_window`]).
    pub fn set_scene(&mut self, scene: ImageCrop, proposals: Vec<BBox>) {
        self.scene = Some(scene);
        self.scene_proposals = proposals;
    }

    pub fn tally(&self) -> TrackTally {
        self.tally
    }

    /// Over: taught or failed; later inputs are ignored.
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// Progress in `phase`.
    pub fn status(&self, phase: CollectPhase) -> CollectionStatus {
        let of = self.of.max(self.views);
        CollectionStatus {
            collection_id: self.req.collection_id,
            label: self.req.label.clone(),
            views: self.views,
            of,
            crops: self.kept.min(self.views),
            phase,
        }
    }

    /// An event of the motion of arm request `req.arm_request_id` (the caller filters by request id).
    pub fn on_arm_event(&mut self, kind: &ArmEventKind) -> Vec<Output> {
        if self.done {
            return Vec::new();
        }
        match kind {
            ArmEventKind::ViewReached { index, of, camera_pose } => {
                self.of = self.of.max(*of);
                if self.seen_index.contains(index) {
                    return Vec::new();
                }
                self.seen_index.push(*index);
                self.pending.push_back((*index, *camera_pose));
                let hit = self.recent.iter().rposition(|f| self.matches(&f.pose, camera_pose));
                match hit.and_then(|i| self.recent.remove(i)) {
                    Some(frame) => self.on_frame(frame),
                    None => Vec::new(),
                }
            }
            ArmEventKind::Finished => {
                self.finished = true;
                if self.pending.is_empty() {
                    vec![self.finish()]
                } else {
                    vec![Output::AwaitFrames]
                }
            }
            ArmEventKind::Preempted => self.fail("the arm's helix motion was preempted".into()),
            ArmEventKind::Failed { reason } => self.fail(format!("the arm failed: {reason}")),
            ArmEventKind::Started | ArmEventKind::Grasped | ArmEventKind::Released => Vec::new(),
        }
    }

    /// An eye-in-hand frame: used for the first pending view whose pose it matches (views
    /// queued before that one never got their frame), kept for a later view otherwise.
    pub fn on_frame(&mut self, frame: CameraFrame) -> Vec<Output> {
        if self.done {
            return Vec::new();
        }
        let Some(j) = self.pending.iter().position(|(_, p)| self.matches(&frame.pose, p)) else {
            if self.recent.len() == RECENT_FRAMES {
                self.recent.pop_front();
            }
            self.recent.push_back(frame);
            return Vec::new();
        };
        for _ in 0..j {
            self.pending.pop_front();
            self.views += 1;
            self.tally.missed += 1;
        }
        self.pending.pop_front();
        self.views += 1;
        self.track(&frame);
        let mut out = vec![Output::Status(self.status(CollectPhase::Collecting))];
        if self.finished && self.pending.is_empty() {
            out.push(self.finish());
        }
        out
    }

    /// The wait after `Finished` ran out: the views still without a frame are missed.
    pub fn frames_overdue(&mut self) -> Vec<Output> {
        if self.done {
            return Vec::new();
        }
        let n = self.pending.len() as u32;
        self.pending.clear();
        self.views += n;
        self.tally.missed += n;
        vec![Output::Status(self.status(CollectPhase::Collecting)), self.finish()]
    }

    /// No arm event came for too long.
    pub fn timed_out(&mut self) -> Vec<Output> {
        if self.done {
            return Vec::new();
        }
        self.fail("no event from the arm's helix motion in time".into())
    }

    /// A newer collection replaces this one.
    pub fn superseded(&mut self, by: u64) -> Vec<Output> {
        if self.done {
            return Vec::new();
        }
        self.fail(format!("superseded by collection {by}"))
    }

    fn fail(&mut self, reason: String) -> Vec<Output> {
        self.done = true;
        vec![Output::Failed(reason)]
    }

    fn matches(&self, a: &Isometry3<f64>, b: &Isometry3<f64>) -> bool {
        same_view(a, b, self.params.pose_tolerance_m, self.params.angle_tolerance_rad)
    }

    fn finish(&mut self) -> Output {
        self.done = true;
        if self.crops.len() < self.params.min_crops {
            let rejected = match self.tally.rejected {
                0 => String::new(),
                n => format!(" ({n} views showed something other than the object at the target)"),
            };
            return Output::Failed(format!(
                "only {} crops from {} views, {} needed{rejected}",
                self.crops.len(),
                self.views,
                self.params.min_crops
            ));
        }
        let scene = std::mem::take(&mut self.scene_crops);
        let mut crops = evenly(std::mem::take(&mut self.crops), MAX_CROPS.saturating_sub(scene.len()));
        crops.extend(scene.into_iter().take(MAX_CROPS));
        Output::Teach(TeachRequest {
            request_id: self.req.collection_id,
            label: self.req.label.clone(),
            correction_of: self.req.correction_of.clone(),
            crops,
            scene: self.scene.take(),
            scene_proposals: std::mem::take(&mut self.scene_proposals),
            words: self.req.words.clone(),
        })
    }

    /// Tracks the object into this view's frame and keeps its crop when it is held.
    fn track(&mut self, frame: &CameraFrame) {
        let step = match self.tracker.as_mut() {
            Some(t) => t.step(frame),
            None => match CollectionTracker::new(self.params.tracker.clone()) {
                Ok(mut t) => {
                    let r = self.init(&mut t, frame);
                    if r.is_ok() {
                        self.tracker = Some(t);
                    }
                    r
                }
                Err(e) => Err(e),
            },
        };
        let rect = match step {
            Ok(s) => {
                match s.state {
                    TrackState::Tracked => self.tally.tracked += 1,
                    TrackState::Reacquired => self.tally.reacquired += 1,
                    TrackState::Lost(_) => self.tally.lost += 1,
                }
                s.rect
            }
            Err(e) => {
                tracing::debug!(error = %e, frame_id = frame.frame_id, "tracker could not use the frame");
                self.tally.lost += 1;
                None
            }
        };
        let rect = rect.filter(|r| match self.off_target(frame, r) {
            Some((dist, tol)) => {
                self.tally.rejected += 1;
                tracing::info!(
                    frame_id = frame.frame_id,
                    dist_m = dist,
                    tolerance_m = tol,
                    rejected = self.tally.rejected,
                    "crop rejected: the tracked box is not at the target"
                );
                if let Some(t) = self.tracker.as_mut() {
                    t.drop_track();
                }
                false
            }
            None => true,
        });
        if let Some(c) = rect.and_then(|r| fixed_crop(frame, &r, self.params.crop_context, self.params.crop_size)) {
            self.crops.push(c);
            self.kept += 1;
        }
    }

    /// `Some((distance, tolerance))` when the 3D centroid of `rect` in `frame` (from its depth
    /// and camera pose) lies farther from the request's target than the tolerance; `None` when
    /// it is near or cannot be computed (no depth).
    fn off_target(&self, frame: &CameraFrame, rect: &BBox<f64>) -> Option<(f64, f64)> {
        let k = frame.intrinsics;
        let c = centroid_raw(&k, &frame.pose, &frame.depth_mm, &rect.to_f32(), &self.params.centroid).ok()?;
        let half_diag = 0.5 * rect.width().hypot(rect.height()) * c.median_depth / k.fx.min(k.fy);
        let tol = self.params.target_tolerance_m.max(self.params.target_tolerance_extent * half_diag);
        let dist = (c.world - self.req.target).norm();
        (dist > tol).then_some((dist, tol))
    }

    fn init(&self, t: &mut CollectionTracker, frame: &CameraFrame) -> Result<hri_vision::TrackStep, hri_vision::TrackError> {
        let target = Some(self.req.target);
        if self.params.init == TrackerInit::ProjectedTarget {
            let k = frame.intrinsics;
            if let Some((u, v, z)) = k.project_world(&frame.pose, &self.req.target) {
                let side = 2.0 * self.params.tracker.default_radius * k.fx.min(k.fy) / z.max(1e-3);
                let inside = u >= 0.0 && v >= 0.0 && u < f64::from(k.width) && v < f64::from(k.height);
                if inside {
                    return t.init_box(frame, BBox::from_center(u, v, side, side), target);
                }
            }
        }
        t.init_whole_image(frame, target)
    }
}

/// The crop, in the fixed camera's view, of the detection whose centroid lies nearest
/// `target` (within `radius_m`), cut from the frame those detections came from at the
/// frame's own resolution (so the object keeps the size the detector sees it at).
pub fn scene_crop<'a>(
    frames: impl IntoIterator<Item = &'a CameraFrame>,
    dets: &Detections,
    target: &nalgebra::Point3<f64>,
    radius_m: f64,
    context: f64,
) -> Option<ImageCrop> {
    let (frame, best) = nearest_detection(frames, dets, target, radius_m)?;
    let rect = best.bbox.to_f64();
    let side = (rect.width().max(rect.height()) * (1.0 + context)).round().clamp(8.0, f64::from(hri_protocol::MAX_CROP_SIDE));
    fixed_crop(frame, &rect, context, side as u32)
}

/// The detection whose centroid lies nearest `target` (within `radius_m`) and the frame its
/// detections came from.
fn nearest_detection<'a, 'b>(
    frames: impl IntoIterator<Item = &'a CameraFrame>,
    dets: &'b Detections,
    target: &nalgebra::Point3<f64>,
    radius_m: f64,
) -> Option<(&'a CameraFrame, &'b hri_protocol::Detection)> {
    let frame = frames.into_iter().find(|f| f.frame_id == dets.frame_id && f.camera == dets.camera)?;
    let best = dets
        .detections
        .iter()
        .filter_map(|d| d.centroid.map(|c| ((c - target).norm(), d)))
        .filter(|(dist, _)| *dist <= radius_m)
        .min_by(|a, b| a.0.total_cmp(&b.0))?;
    Some((frame, best.1))
}

/// The fixed camera's whole frame (scaled down uniformly to `MAX_CROP_SIDE` when larger, so
/// that the detector's resize to its input distorts it exactly as it does the frame), with
/// the box of the detection nearest `target` as its object: the scene the learner takes
/// negatives from.
pub fn scene_window<'a>(
    frames: impl IntoIterator<Item = &'a CameraFrame>,
    dets: &Detections,
    target: &nalgebra::Point3<f64>,
    radius_m: f64,
) -> Option<ImageCrop> {
    let (frame, det) = nearest_detection(frames, dets, target, radius_m)?;
    let rect = det.bbox.to_f64();
    let (fw, fh) = (f64::from(frame.intrinsics.width), f64::from(frame.intrinsics.height));
    let cut = hri_vision::crop(frame, &BBox::from_center(fw / 2.0, fh / 2.0, fw, fh))?;
    let object = object_in_crop(&rect, &cut.bbox.to_f64(), cut.width, cut.height);
    object.is_some().then_some(ImageCrop { object, ..cut })
}

/// `boxes` (frame pixels) in the pixels of `window` (a [`scene_window`] of that frame), those
/// left with at least 4 px a side, at most [`hri_protocol::MAX_SCENE_PROPOSALS`].
pub fn proposals_in_window(boxes: &[BBox<f64>], window: &ImageCrop) -> Vec<BBox> {
    boxes
        .iter()
        .filter_map(|r| object_in_crop(r, &window.bbox.to_f64(), window.width, window.height))
        .filter(|b| b.width() >= 4.0 && b.height() >= 4.0)
        .take(hri_protocol::MAX_SCENE_PROPOSALS)
        .collect()
}

/// `items` thinned to at most `max`, evenly over the sequence.
fn evenly<T>(items: Vec<T>, max: usize) -> Vec<T> {
    let n = items.len();
    if n <= max {
        return items;
    }
    let keep: Vec<usize> = (0..max).map(|i| i * n / max).collect();
    items.into_iter().enumerate().filter(|(i, _)| keep.binary_search(i).is_ok()).map(|(_, x)| x).collect()
}

/// The teaching crop of `rect` in `frame` ([`hri_vision::context_crop`]): the box squared
/// about its centre, grown by `context` of its side, its longer side resized to `size`.
pub fn fixed_crop(frame: &CameraFrame, rect: &BBox<f64>, context: f64, size: u32) -> Option<ImageCrop> {
    let k = frame.intrinsics;
    let c = hri_vision::context_crop(&frame.rgb, k.width, k.height, rect, context, size)?;
    Some(ImageCrop { width: c.width, height: c.height, rgb: c.rgb, frame_id: frame.frame_id, bbox: c.region.to_f32(), object: c.object })
}

#[cfg(test)]
mod tests {
    use super::*;
    use hri_protocol::{CameraId, Intrinsics};
    use nalgebra::{Point3, UnitQuaternion, Vector3};

    fn params(min_crops: usize) -> CollectParams {
        CollectParams::from(&DetectorConfig { min_crops, crop_size: 16, ..DetectorConfig::default() })
    }

    fn request() -> CollectRequest {
        CollectRequest {
            collection_id: 9,
            arm_request_id: 4,
            label: "multimeter".into(),
            correction_of: None,
            target: Point3::new(0.6, 0.0, 0.05),
            words: "this is a multimeter".into(),
        }
    }

    /// View `i`: on a circle around the target, looking at it.
    fn pose(i: u32) -> Isometry3<f64> {
        let t = request().target;
        let th = 0.1 * f64::from(i);
        hri_sim::look_at(&(t + Vector3::new(0.3 * th.cos(), 0.3 * th.sin(), 0.15)), &t)
    }

    /// A textured 64x64 frame (a bright square on noise), at the pose of view `i`.
    fn frame(i: u32) -> CameraFrame {
        let k = Intrinsics { width: 64, height: 64, fx: 52.0, fy: 52.0, cx: 32.0, cy: 32.0 };
        let mut rgb = Vec::with_capacity(64 * 64 * 3);
        for y in 0..64u32 {
            for x in 0..64u32 {
                let inside = (20..44).contains(&x) && (20..44).contains(&y);
                let v = if inside { 200 + ((x * 7 + y * 3) % 50) as u8 } else { ((x * 13 + y * 29) % 60) as u8 };
                rgb.extend_from_slice(&[v, v / 2, 255 - v]);
            }
        }
        CameraFrame { camera: CameraId::EyeInHand, frame_id: u64::from(i), stamp_ns: 0, intrinsics: k, pose: pose(i), rgb, depth_mm: Vec::new() }
    }

    fn view(i: u32, of: u32) -> ArmEventKind {
        ArmEventKind::ViewReached { index: i, of, camera_pose: pose(i) }
    }

    #[test]
    fn frames_pair_with_views_in_either_order_and_finish_teaches() {
        let mut c = Collection::new(request(), params(2));
        assert!(c.on_arm_event(&ArmEventKind::Started).is_empty());
        assert!(c.on_arm_event(&view(0, 3)).is_empty());
        let out = c.on_frame(frame(0));
        assert!(matches!(&out[..], [Output::Status(s)] if s.views == 1 && s.of == 3 && s.crops == 1));
        // Frame before its event.
        assert!(c.on_frame(frame(1)).is_empty());
        let out = c.on_arm_event(&view(1, 3));
        assert!(matches!(&out[..], [Output::Status(s)] if s.views == 2));
        // A frame from no view is kept aside, not used.
        assert!(c.on_frame(frame(7)).is_empty());
        assert!(c.on_arm_event(&view(2, 3)).is_empty());
        assert_eq!(c.on_arm_event(&ArmEventKind::Finished), vec![Output::AwaitFrames]);
        let out = c.on_frame(frame(2));
        let [Output::Status(s), Output::Teach(t)] = &out[..] else { panic!("{out:?}") };
        assert_eq!((s.views, s.of), (3, 3));
        assert_eq!((t.request_id, t.label.as_str(), t.words.as_str()), (9, "multimeter", "this is a multimeter"));
        assert!(t.crops.len() >= 2);
        assert!(t.crops.iter().all(|c| c.width == 16 && c.height == 16 && c.rgb.len() == 16 * 16 * 3));
        assert!(c.is_done() && c.on_frame(frame(2)).is_empty());
    }

    #[test]
    fn a_later_frame_skips_views_whose_frame_was_lost() {
        let mut c = Collection::new(request(), params(1));
        c.on_arm_event(&view(0, 3));
        c.on_arm_event(&view(1, 3));
        let out = c.on_frame(frame(1));
        assert!(matches!(&out[..], [Output::Status(s)] if s.views == 2 && s.crops == 1));
        assert_eq!(c.tally().missed, 1);
        c.on_arm_event(&view(2, 3));
        assert_eq!(c.on_arm_event(&ArmEventKind::Finished), vec![Output::AwaitFrames]);
        let out = c.frames_overdue();
        assert!(matches!(&out[..], [Output::Status(s), Output::Teach(_)] if s.views == 3));
    }

    #[test]
    fn too_few_crops_or_an_arm_failure_fail_the_collection() {
        let mut c = Collection::new(request(), params(5));
        c.on_arm_event(&view(0, 2));
        c.on_frame(frame(0));
        let out = c.on_arm_event(&ArmEventKind::Finished);
        assert!(matches!(&out[..], [Output::Failed(r)] if r.contains("only 1 crops")), "{out:?}");

        let mut c = Collection::new(request(), params(1));
        c.on_arm_event(&view(0, 2));
        let out = c.on_arm_event(&ArmEventKind::Failed { reason: "joint limit".into() });
        assert!(matches!(&out[..], [Output::Failed(r)] if r.contains("joint limit")));
        assert!(c.on_arm_event(&ArmEventKind::Finished).is_empty());
    }

    #[test]
    fn same_view_tolerates_only_small_pose_differences() {
        let a = pose(0);
        let mut b = a;
        b.translation.vector.x += 0.005;
        assert!(same_view(&a, &b, 0.01, 0.01));
        b.translation.vector.x += 0.01;
        assert!(!same_view(&a, &b, 0.01, 0.01));
        let c = Isometry3::from_parts(a.translation, a.rotation * UnitQuaternion::from_euler_angles(0.0, 0.05, 0.0));
        assert!(!same_view(&a, &c, 0.01, 0.01));
    }

    #[test]
    fn crops_are_square_fixed_size_and_remember_their_box() {
        let f = frame(0);
        let c = fixed_crop(&f, &BBox::new(20.0, 24.0, 44.0, 40.0), 0.0, 32).expect("crop");
        assert_eq!((c.width, c.height, c.rgb.len()), (32, 32, 32 * 32 * 3));
        assert_eq!((c.bbox.x1, c.bbox.y1, c.bbox.width(), c.bbox.height()), (20.0, 20.0, 24.0, 24.0));
        let o = c.object.expect("object box");
        let near = |a: f32, b: f32| (a - b).abs() < 1e-3;
        assert!(near(o.x1, 0.0) && near(o.width(), 32.0) && near(o.y1, 16.0 / 3.0) && near(o.height(), 64.0 / 3.0), "{o:?}");
        assert!(fixed_crop(&f, &BBox::new(100.0, 100.0, 120.0, 120.0), 0.0, 32).is_none());
    }

    #[test]
    fn the_scene_crop_is_the_detection_nearest_the_target_in_its_own_frame() {
        let det = |x: f32, c: Option<nalgebra::Point3<f64>>| hri_protocol::Detection {
            bbox: BBox::from_xywh(x, 20.0, 10.0, 10.0),
            label_id: 1,
            label: "cup".into(),
            score: 0.9,
            objectness: 0.9,
            centroid: c,
        };
        let p = nalgebra::Point3::new;
        let dets = |frame_id| Detections {
            camera: CameraId::EyeInHand,
            frame_id,
            stamp_ns: 0,
            model_version: 1,
            detections: vec![det(2.0, Some(p(0.5, 0.0, 0.0))), det(30.0, Some(p(0.6, 0.0, 0.0))), det(40.0, None)],
        };
        let frames = [frame(3), frame(4)];
        let c = scene_crop(&frames, &dets(4), &p(0.58, 0.0, 0.0), 0.05, 0.0).expect("crop");
        assert_eq!((c.frame_id, c.bbox.x1, c.width), (4, 30.0, 10));
        let wide = scene_crop(&frames, &dets(4), &p(0.58, 0.0, 0.0), 0.05, 1.0).expect("crop with context");
        assert_eq!((wide.width, wide.height, wide.bbox.x1), (20, 20, 25.0));
        assert!(scene_crop(&frames, &dets(4), &p(0.9, 0.0, 0.0), 0.05, 0.0).is_none(), "nothing near");
        assert!(scene_crop(&frames, &dets(7), &p(0.58, 0.0, 0.0), 0.05, 0.0).is_none(), "frame gone");
        // The scene window is the whole frame with the nearest detection's box as its object.
        let w = scene_window(&frames, &dets(4), &p(0.58, 0.0, 0.0), 0.05).expect("window");
        let f = &frames[1];
        assert_eq!((w.frame_id, w.width, w.height), (4, f.intrinsics.width, f.intrinsics.height));
        let o = w.object.expect("object box");
        assert_eq!((o.x1, o.y1, o.width(), o.height()), (30.0, 20.0, 10.0, 10.0));
        assert!(scene_window(&frames, &dets(4), &p(0.9, 0.0, 0.0), 0.05).is_none(), "nothing near");
        // Depth-segment proposals in the window's pixels: clipped to it, slivers and boxes
        // outside dropped.
        let (fw, fh) = (f64::from(f.intrinsics.width), f64::from(f.intrinsics.height));
        let r = |x0, y0, x1, y1| BBox::new(x0, y0, x1, y1);
        let rects = [r(5.0, 6.0, 25.0, 30.0), r(fw - 10.0, 0.0, fw + 20.0, 12.0), r(fw + 5.0, 0.0, fw + 30.0, 9.0), r(0.0, 0.0, 2.0, fh)];
        let got = proposals_in_window(&rects, &w);
        assert_eq!(got.len(), 2, "{got:?}");
        assert_eq!((got[0].x1, got[0].y1, got[0].width(), got[0].height()), (5.0, 6.0, 20.0, 24.0));
        assert_eq!((got[1].x1, got[1].width()), (fw as f32 - 10.0, 10.0));
        let many = vec![r(5.0, 6.0, 25.0, 30.0); hri_protocol::MAX_SCENE_PROPOSALS + 3];
        assert_eq!(proposals_in_window(&many, &w).len(), hri_protocol::MAX_SCENE_PROPOSALS);
    }

    #[test]
    fn thinning_keeps_the_first_and_spreads_the_rest() {
        assert_eq!(evenly((0..10).collect(), 4), vec![0, 2, 5, 7]);
        assert_eq!(evenly((0..3).collect(), 4), vec![0, 1, 2]);
    }
}
