//! The detector actor's configuration (serde, every field defaulted), as read from the role
//! files in `deploy/`.

use std::path::PathBuf;
use std::time::Duration;

use hri_protocol::MAX_CROP_SIDE;
use hri_vision::{BlobConfig, CentroidConfig, TrackerConfig};
use serde::{Deserialize, Serialize};

use crate::error::DetectorError;
use crate::held::HeldFilter;

/// The checkpoint the project ships (trained by `hri train --config compact`).
pub const DEFAULT_CHECKPOINT: &str = "models/weights/compact.safetensors";

/// How the collection tracker starts on the first eye-in-hand view.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackerInit {
    /// On the whole image, the camera being close to the object (the paper's choice); with
    /// depth the box shrinks to the object's segment around the projected target.
    WholeImage,
    /// On a box around the target projected through the view's camera pose.
    ProjectedTarget,
}

/// Depth-segment proposals on the fixed camera's frames: blobs standing out of the table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DepthProposals {
    /// Add the blobs' boxes to the model's proposals, so that the recognition net scores them
    /// too (a taught flat object the localization layer misses still gets its box).
    pub propose: bool,
    /// Report a blob that no detection covers as an `unknown object` detection, so that it can
    /// be pointed at and taught.
    pub report_unknown: bool,
    /// A blob is covered when at least this share of its pixels lies inside reported boxes.
    pub covered_fraction: f64,
    /// Score of an `unknown object` detection (its objectness is the network's for its box).
    pub unknown_score: f32,
    /// What counts as a blob.
    pub blobs: BlobConfig,
}

impl Default for DepthProposals {
    fn default() -> Self {
        Self { propose: true, report_unknown: true, covered_fraction: 0.5, unknown_score: 0.3, blobs: BlobConfig::default() }
    }
}

impl DepthProposals {
    /// Whether the blobs are needed at all.
    pub fn enabled(&self) -> bool {
        self.propose || self.report_unknown
    }
}

/// Everything the detector actor needs; rebuilt into a fresh actor on every restart.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DetectorConfig {
    /// `.safetensors` checkpoint with its JSON sidecar beside it.
    pub checkpoint: PathBuf,
    /// Run on CUDA when libtorch sees a GPU.
    pub use_cuda: bool,
    /// libtorch intra-op threads, set once per process.
    pub threads: usize,
    /// Smallest class probability published (overrides the checkpoint's option).
    pub score_threshold: f32,
    /// Most detections per frame (overrides the checkpoint's option; at most 256).
    pub max_detections: usize,
    /// A detection overlapping a higher-scoring one of the same label by at least this share of
    /// the smaller box is the same object (a part of it, or a loose box around it) and is
    /// dropped; 1 keeps all.
    pub max_containment: f32,
    /// A detection with at least half its box inside a higher-scoring one's, whatever its
    /// label, whose 3D centroid lies within this distance (metres) of that one's, is the same
    /// object seen as another class or a part of it, and is dropped: one box per object.
    /// 0 turns this off (only `max_containment` of the same label applies).
    pub same_object_m: f64,
    /// The object in the robot's hand is not reported as on the table.
    pub held: HeldFilter,
    /// Robust-depth centroid parameters.
    pub centroid: CentroidConfig,
    /// Depth blobs on the table as extra proposals and `unknown object` detections.
    pub depth_proposals: DepthProposals,
    /// Collection tracker parameters.
    pub tracker: TrackerConfig,
    pub tracker_init: TrackerInit,
    /// Side of the square crops sent to the learner, pixels.
    pub crop_size: u32,
    /// Context kept around the tracked box before cropping, as a fraction of its side.
    pub crop_context: f64,
    /// Fewest crops for a teach request; fewer and the collection fails.
    pub min_crops: usize,
    /// A helix view's tracked box whose 3D centroid lies farther from the collection's target
    /// than the larger of this (metres) and `crop_target_tolerance_extent` times the box's
    /// metric half-diagonal is of another object: its crop is rejected.
    pub crop_target_tolerance_m: f64,
    pub crop_target_tolerance_extent: f64,
    /// An eye-in-hand frame belongs to a view when its camera is this close (metres) ...
    pub view_pose_tolerance_m: f64,
    /// ... and this close in orientation (degrees) to the pose of `ViewReached`.
    pub view_angle_tolerance_deg: f64,
    /// After `Finished`, how long to wait for the frames of views still unmatched, ms.
    pub view_frame_wait_ms: u64,
    /// A collection with no arm event for this long fails, ms.
    pub collection_timeout_ms: u64,
    /// How long the learner may take to answer a teach request, ms.
    pub teach_timeout_ms: u64,
    /// Period of the bus-status publication and the counters log, ms.
    pub status_period_ms: u64,
    /// The installation's model key (the learner's, created by whichever starts first): only
    /// model updates signed with it are applied. `None`: unsigned updates are applied too
    /// (a warning at start; `hri run` sets the learner's key when both run in one role).
    pub model_key: Option<PathBuf>,
    /// Within one learner instance (epoch), an update more than this many versions ahead of
    /// the head in use is refused as implausible.
    pub max_version_jump: u64,
    /// Every applied model update is kept here (atomically) and applied again at start, so a
    /// restarted detector serves the taught classes before the learner republishes; `None`:
    /// it starts from the checkpoint's head. `hri run` sets it beside the learner.
    pub head_cache: Option<PathBuf>,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            checkpoint: PathBuf::from(DEFAULT_CHECKPOINT),
            use_cuda: true,
            threads: 2,
            score_threshold: 0.5,
            max_detections: 50,
            max_containment: 0.7,
            same_object_m: 0.05,
            held: HeldFilter::default(),
            centroid: CentroidConfig::default(),
            depth_proposals: DepthProposals::default(),
            tracker: TrackerConfig::default(),
            tracker_init: TrackerInit::WholeImage,
            crop_size: 128,
            crop_context: 1.5,
            min_crops: 5,
            crop_target_tolerance_m: 0.04,
            crop_target_tolerance_extent: 1.0,
            view_pose_tolerance_m: 0.01,
            view_angle_tolerance_deg: 2.0,
            view_frame_wait_ms: 2000,
            collection_timeout_ms: 120_000,
            teach_timeout_ms: 10_000,
            status_period_ms: 1000,
            model_key: None,
            max_version_jump: 1000,
            head_cache: None,
        }
    }
}

impl DetectorConfig {
    /// Checks ranges so that a bad role file fails at start with the field named.
    pub fn validate(&self) -> Result<(), DetectorError> {
        let bad = |field: &'static str, why: String| Err(DetectorError::Config { field, reason: why });
        if self.threads == 0 || self.threads > 256 {
            return bad("threads", format!("{} not in 1..=256", self.threads));
        }
        if !(0.0..=1.0).contains(&self.score_threshold) {
            return bad("score_threshold", format!("{} not in [0, 1]", self.score_threshold));
        }
        if self.max_detections == 0 || self.max_detections > hri_protocol::MAX_DETECTIONS {
            return bad("max_detections", format!("{} not in 1..={}", self.max_detections, hri_protocol::MAX_DETECTIONS));
        }
        if !(0.0..=1.0).contains(&self.same_object_m) {
            return bad("same_object_m", format!("{} not in [0, 1] m", self.same_object_m));
        }
        if !(0.0..=1.0).contains(&self.max_containment) {
            return bad("max_containment", format!("{} not in [0, 1]", self.max_containment));
        }
        if !(0.0..=1.0).contains(&self.held.radius_m) || !(-1.0..=1.0).contains(&self.held.offset_m) {
            return bad("held", format!("radius {} m not in [0, 1] or offset {} m not in [-1, 1]", self.held.radius_m, self.held.offset_m));
        }
        let dp = &self.depth_proposals;
        if !(0.0..=1.0).contains(&dp.covered_fraction) {
            return bad("depth_proposals.covered_fraction", format!("{} not in [0, 1]", dp.covered_fraction));
        }
        if !(0.0..=1.0).contains(&dp.unknown_score) {
            return bad("depth_proposals.unknown_score", format!("{} not in [0, 1]", dp.unknown_score));
        }
        let b = &dp.blobs;
        if !(b.min_height.is_finite() && b.max_height.is_finite() && 0.0 <= b.min_height && b.min_height < b.max_height) {
            return bad("depth_proposals.blobs.min_height", format!("{} must be in [0, max_height = {})", b.min_height, b.max_height));
        }
        if !(b.table_x.0 < b.table_x.1 && b.table_y.0 < b.table_y.1) {
            return bad("depth_proposals.blobs.table_x", format!("empty table {:?} x {:?}", b.table_x, b.table_y));
        }
        if self.crop_size < 8 || self.crop_size > MAX_CROP_SIDE {
            return bad("crop_size", format!("{} not in 8..={MAX_CROP_SIDE}", self.crop_size));
        }
        if !(0.0..=2.0).contains(&self.crop_context) {
            return bad("crop_context", format!("{} not in [0, 2]", self.crop_context));
        }
        if self.min_crops == 0 || self.min_crops > hri_protocol::MAX_CROPS {
            return bad("min_crops", format!("{} not in 1..={}", self.min_crops, hri_protocol::MAX_CROPS));
        }
        for (field, v) in [
            ("view_pose_tolerance_m", self.view_pose_tolerance_m),
            ("view_angle_tolerance_deg", self.view_angle_tolerance_deg),
            ("crop_target_tolerance_m", self.crop_target_tolerance_m),
            ("crop_target_tolerance_extent", self.crop_target_tolerance_extent),
        ] {
            if !v.is_finite() || v <= 0.0 {
                return bad(field, format!("{v} must be positive"));
            }
        }
        if self.status_period_ms == 0 {
            return bad("status_period_ms", "must be positive".into());
        }
        Ok(())
    }

    pub fn teach_timeout(&self) -> Duration {
        Duration::from_millis(self.teach_timeout_ms)
    }

    pub fn view_frame_wait(&self) -> Duration {
        Duration::from_millis(self.view_frame_wait_ms)
    }

    pub fn collection_timeout(&self) -> Duration {
        Duration::from_millis(self.collection_timeout_ms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_partial_files_fill_in() {
        DetectorConfig::default().validate().expect("defaults");
        let cfg: DetectorConfig = serde_json::from_str(r#"{"threads": 4, "crop_size": 96}"#).expect("partial config");
        assert_eq!((cfg.threads, cfg.crop_size, cfg.min_crops), (4, 96, 5));
        assert_eq!(cfg.checkpoint, PathBuf::from(DEFAULT_CHECKPOINT));
        let cfg: DetectorConfig = serde_json::from_str(r#"{"depth_proposals": {"report_unknown": false, "blobs": {"min_height": 0.01}}}"#)
            .expect("nested partial config");
        let dp = &cfg.depth_proposals;
        assert!(dp.propose && !dp.report_unknown && dp.blobs.min_height == 0.01 && dp.blobs.max_height == 0.35);
    }

    #[test]
    fn out_of_range_fields_are_named() {
        for (cfg, field) in [
            (DetectorConfig { threads: 0, ..Default::default() }, "threads"),
            (DetectorConfig { crop_size: MAX_CROP_SIDE + 1, ..Default::default() }, "crop_size"),
            (DetectorConfig { score_threshold: 1.5, ..Default::default() }, "score_threshold"),
            (DetectorConfig { max_detections: 1000, ..Default::default() }, "max_detections"),
            (DetectorConfig { view_pose_tolerance_m: f64::NAN, ..Default::default() }, "view_pose_tolerance_m"),
            (DetectorConfig { crop_target_tolerance_m: -1.0, ..Default::default() }, "crop_target_tolerance_m"),
            (
                DetectorConfig {
                    depth_proposals: DepthProposals { covered_fraction: 2.0, ..Default::default() },
                    ..Default::default()
                },
                "depth_proposals.covered_fraction",
            ),
        ] {
            match cfg.validate() {
                Err(DetectorError::Config { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{field}: {other:?}"),
            }
        }
    }
}
