//! The model side of the actor, without the bus: runs the network on a camera frame, turns its
//! boxes into protocol detections with 3D centroids, and swaps the class head on a
//! `ModelUpdate` after checking version order and shape. Depth blobs standing out of the table
//! join the model's proposals, and a blob no detection covers is reported as an
//! [`UNKNOWN_OBJECT`] so that it can be pointed at and taught.

use std::path::Path;

use hri_models::checkpoint::ClassEntry;
use hri_models::{Detector, DetectorNet, HeadWeights};
use hri_protocol::signing::ModelKey;
use hri_protocol::validate::check_label;
use hri_protocol::{BBox, CameraFrame, ClassInfo, Detection, Detections, Intrinsics, ModelUpdate, UNKNOWN_OBJECT};
use hri_vision::{centroid_raw, table_blobs, Blob, CentroidConfig};
use nalgebra::Isometry3;
use tch::Device;

use crate::config::{DepthProposals, DetectorConfig};
use crate::error::DetectorError;

/// Name of head row 0 in the class lists this actor reports.
pub const BACKGROUND: &str = "background";
/// `label_id` of an [`UNKNOWN_OBJECT`] detection: the background row, no class of the model.
pub const UNKNOWN_LABEL_ID: u32 = 0;

/// Without a model key, an update whose learner epoch (start time) lies further ahead of this
/// clock is refused: it would outrank every real learner.
const FUTURE_EPOCH_NS: u64 = 60_000_000_000;

/// What became of a `ModelUpdate`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum UpdateOutcome {
    /// The new head serves from the next frame on.
    Applied { from: u64, to: u64, classes: usize },
    /// Not newer (by learner epoch, then version) than the head in use; ignored.
    Stale { current: u64, got: u64 },
    /// Does not fit this network; the current head keeps serving.
    Rejected { version: u64, reason: String },
    /// Not from this installation's learner (unsigned, forged or altered, or an implausible
    /// version jump); the current head keeps serving.
    Refused { version: u64, reason: String },
}

/// A loaded detector with the version of its head.
#[derive(Debug)]
pub struct Engine {
    detector: Detector,
    version: u64,
    /// Learner instance of the head in use (0: the checkpoint's).
    epoch: u64,
    /// Only updates signed with it are applied; `None`: any.
    key: Option<ModelKey>,
    max_version_jump: u64,
    head_cache: Option<std::path::PathBuf>,
    /// Fingerprint of the checkpoint's weights file (its sidecar's); `None` for a bare network.
    trunk: Option<String>,
    centroid: CentroidConfig,
    max_containment: f32,
    same_object_m: f64,
    depth: DepthProposals,
}

/// Where inference runs.
pub fn device(use_cuda: bool) -> Device {
    if use_cuda {
        Device::cuda_if_available()
    } else {
        Device::Cpu
    }
}

impl Engine {
    /// Loads the configured checkpoint and applies the configured detection options.
    pub fn load(cfg: &DetectorConfig) -> Result<Self, DetectorError> {
        Self::load_path(&cfg.checkpoint, cfg)
    }

    fn load_path(path: &Path, cfg: &DetectorConfig) -> Result<Self, DetectorError> {
        let detector = Detector::load(path, device(cfg.use_cuda)).map_err(|source| DetectorError::Load { path: path.to_owned(), source })?;
        Self::new(detector, cfg)
    }

    /// Wraps a detector (head version 0: the checkpoint as trained).
    pub fn new(mut detector: Detector, cfg: &DetectorConfig) -> Result<Self, DetectorError> {
        for (index, c) in detector.classes().iter().enumerate() {
            check_label("class", &c.name)
                .map_err(|e| DetectorError::BadClassName { index, name: c.name.clone(), reason: e.to_string() })?;
        }
        let mut opt = detector.options();
        opt.score_threshold = cfg.score_threshold;
        opt.max_detections = cfg.max_detections;
        detector.set_options(opt);
        let trunk = detector.trunk_id();
        let key = cfg.model_key.as_deref().map(ModelKey::load_or_create).transpose()?;
        Ok(Self {
            detector,
            version: 0,
            epoch: 0,
            key,
            max_version_jump: cfg.max_version_jump,
            head_cache: cfg.head_cache.clone(),
            trunk,
            centroid: cfg.centroid.clone(),
            max_containment: cfg.max_containment,
            same_object_m: cfg.same_object_m,
            depth: cfg.depth_proposals.clone(),
        })
    }

    /// Wraps a bare network (tests and benchmarks).
    pub fn from_net(net: DetectorNet, classes: Vec<ClassEntry>, cfg: &DetectorConfig) -> Result<Self, DetectorError> {
        Self::new(Detector::from_net(net, classes)?, cfg)
    }

    pub fn detector(&self) -> &Detector {
        &self.detector
    }

    /// Version of the head in use (0 until the first update).
    pub fn version(&self) -> u64 {
        self.version
    }

    /// Fingerprint of the trunk checkpoint; updates must carry the same.
    pub fn trunk(&self) -> Option<&str> {
        self.trunk.as_deref()
    }

    /// Classes in head-row order with background as row 0, as `ModelUpdate` lists them.
    pub fn classes(&self) -> Vec<ClassInfo> {
        std::iter::once(BACKGROUND.to_owned())
            .chain(self.detector.classes().iter().map(|c| c.name.clone()))
            .enumerate()
            .map(|(i, name)| ClassInfo { id: i as u32, name })
            .collect()
    }

    /// Why `u` cannot replace the head, if it cannot.
    pub fn check_update(&self, u: &ModelUpdate) -> Result<(), String> {
        if let Some(mine) = &self.trunk {
            if u.trunk.is_empty() {
                return Err(format!("the update names no trunk; this detector's trunk is {mine}"));
            }
            if &u.trunk != mine {
                return Err(format!("the head was trained on trunk {}, this detector runs trunk {mine}", u.trunk));
            }
        }
        let dim = self.detector.feature_dim();
        if u.head.cols as usize != dim {
            return Err(format!("head has {} columns, this trunk's fc7 features have {dim}", u.head.cols));
        }
        if u.head.rows < 2 {
            return Err(format!("head has {} rows: background plus at least one class needed", u.head.rows));
        }
        if u.classes.len() != u.head.rows as usize {
            return Err(format!("{} classes for {} head rows", u.classes.len(), u.head.rows));
        }
        Ok(())
    }

    /// Applies the head kept in the head cache, if any (checked like any update: a cache
    /// from another trunk, key or a damaged file is reported and the checkpoint's head serves).
    pub fn restore_head(&mut self) -> Option<UpdateOutcome> {
        let path = self.head_cache.clone()?;
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return None,
            Err(e) => return Some(UpdateOutcome::Rejected { version: 0, reason: format!("head cache {}: {e}", path.display()) }),
        };
        match hri_protocol::decode::<ModelUpdate>(&bytes) {
            Ok(env) => Some(self.apply_update(&env.body)),
            Err(e) => Some(UpdateOutcome::Rejected { version: 0, reason: format!("head cache {}: {e}", path.display()) }),
        }
    }

    /// Keeps `u` (just applied) in the head cache, replaced atomically.
    pub fn keep_head(&self, u: &ModelUpdate) -> Result<(), DetectorError> {
        let Some(path) = &self.head_cache else { return Ok(()) };
        let env = hri_protocol::Envelope::new("detector", 0, hri_protocol::envelope::now_ns(), u.clone());
        let bytes = hri_protocol::encode(&env).map_err(|e| DetectorError::Worker(format!("head cache: {e}")))?;
        hri_models::files::atomic_write(path, &bytes).map_err(|e| DetectorError::Io { path: e.path, source: e.source })
    }

    /// Whether updates must carry the model key's signature.
    pub fn authenticates(&self) -> bool {
        self.key.is_some()
    }

    /// Swaps in the head of `u` if it is this installation's learner's, newer (by epoch, then
    /// version) and fits; the old head stays otherwise.
    pub fn apply_update(&mut self, u: &ModelUpdate) -> UpdateOutcome {
        if let Some(k) = &self.key {
            if !k.verify(u) {
                let why = if u.signature.is_empty() { "unsigned" } else { "signature does not verify" };
                return UpdateOutcome::Refused { version: u.version, reason: format!("{why}: not from this installation's learner") };
            }
        }
        if self.key.is_none() && u.epoch > hri_protocol::envelope::now_ns().saturating_add(FUTURE_EPOCH_NS) {
            return UpdateOutcome::Refused { version: u.version, reason: format!("learner epoch {} is in the future", u.epoch) };
        }
        if (u.epoch, u.version) <= (self.epoch, self.version) {
            return UpdateOutcome::Stale { current: self.version, got: u.version };
        }
        if u.epoch == self.epoch && u.version - self.version > self.max_version_jump {
            let reason = format!("version {} is {} ahead of {} (at most {})", u.version, u.version - self.version, self.version, self.max_version_jump);
            return UpdateOutcome::Refused { version: u.version, reason };
        }
        if let Err(reason) = self.check_update(u) {
            return UpdateOutcome::Rejected { version: u.version, reason };
        }
        let head = HeadWeights {
            rows: u.head.rows as usize,
            cols: u.head.cols as usize,
            weight: u.head.weight.clone(),
            bias: u.head.bias.clone(),
        };
        if let Err(e) = head.validate() {
            return UpdateOutcome::Rejected { version: u.version, reason: e.to_string() };
        }
        let classes = entries_for(self.detector.classes(), &u.classes[1..]);
        let n = classes.len();
        match self.detector.set_head(&head, classes) {
            Ok(()) => {
                let from = self.version;
                self.version = u.version;
                self.epoch = u.epoch;
                UpdateOutcome::Applied { from, to: u.version, classes: n }
            }
            Err(e) => UpdateOutcome::Rejected { version: u.version, reason: e.to_string() },
        }
    }

    /// Detections in `frame` with their world centroids, tagged with the head version; with
    /// depth, the table's blobs are proposed to the model and those left uncovered reported as
    /// unknown objects (as configured).
    pub fn detect(&self, frame: CameraFrame) -> Result<Detections, DetectorError> {
        let k = frame.intrinsics;
        let blobs = if self.depth.enabled() { table_blobs(&k, &frame.pose, &frame.depth_mm, &self.depth.blobs) } else { Vec::new() };
        let image = hri_models::RgbImage::new(k.width, k.height, frame.rgb).map_err(|e| DetectorError::Frame(e.to_string()))?;
        let extra: Vec<BBox> = if self.depth.propose {
            blobs.iter().map(|b| b.rect.to_f32()).collect()
        } else {
            Vec::new()
        };
        let (found, own) = if extra.is_empty() { (self.detector.detect(&image)?, Vec::new()) } else { self.detector.detect_with_extra_boxes(&image, &extra)? };
        let view = View { intrinsics: &k, pose: &frame.pose, depth_mm: &frame.depth_mm };
        let mut detections = one_box_per_object(describe(&found, self.detector.classes(), &view, &self.centroid), self.max_containment, self.same_object_m);
        if self.depth.report_unknown {
            let objectness: Vec<Option<f32>> = (0..blobs.len()).map(|i| own.get(i).map(|d| d.objectness)).collect();
            let unknown = unknown_objects(&blobs, &objectness, &detections, k.width, &self.depth);
            if !unknown.is_empty() {
                tracing::debug!(n = unknown.len(), blobs = blobs.len(), "depth blobs without a detection reported as unknown objects");
            }
            detections.extend(unknown);
            detections.truncate(self.detector.options().max_detections.min(hri_protocol::MAX_DETECTIONS));
        }
        Ok(Detections { camera: frame.camera, frame_id: frame.frame_id, stamp_ns: frame.stamp_ns, model_version: self.version, detections })
    }
}

/// The blobs of which less than `cfg.covered_fraction` lies inside the boxes of `detections`,
/// as [`UNKNOWN_OBJECT`] detections: the blob's box and centre, score `cfg.unknown_score`,
/// objectness the network's for the blob's box (`objectness[i]`) or that score.
pub fn unknown_objects(blobs: &[Blob], objectness: &[Option<f32>], detections: &[Detection], width: u32, cfg: &DepthProposals) -> Vec<Detection> {
    let boxes: Vec<BBox<f64>> = detections.iter().map(|d| d.bbox.to_f64()).collect();
    blobs
        .iter()
        .enumerate()
        .filter(|(_, b)| b.covered_by(width, &boxes) < cfg.covered_fraction)
        .map(|(i, b)| {
            let score = cfg.unknown_score.clamp(0.0, 1.0);
            let objectness = objectness.get(i).copied().flatten().filter(|o| o.is_finite()).map_or(score, |o| o.clamp(0.0, 1.0));
            Detection {
                bbox: b.rect.to_f32(),
                label_id: UNKNOWN_LABEL_ID,
                label: UNKNOWN_OBJECT.to_owned(),
                score,
                objectness,
                centroid: Some(b.center),
            }
        })
        .collect()
}

/// The parts of a frame a centroid needs.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    pub intrinsics: &'a Intrinsics,
    pub pose: &'a Isometry3<f64>,
    pub depth_mm: &'a [u16],
}

/// Model detections as protocol detections: boxes clipped to the image, label id = head row
/// (background is row 0), world centroid from the depth inside each box where it is valid.
pub fn describe(found: &[hri_models::Detection], classes: &[ClassEntry], view: &View<'_>, cfg: &CentroidConfig) -> Vec<Detection> {
    let k = view.intrinsics;
    let (w, h) = (k.width as f32, k.height as f32);
    let mut out = Vec::with_capacity(found.len());
    for d in found {
        let b = d.bbox.clip(w, h);
        let Some(entry) = classes.get(d.class) else { continue };
        if b.width() <= 0.0 || b.height() <= 0.0 || !d.score.is_finite() || !d.objectness.is_finite() {
            continue;
        }
        let centroid = centroid_raw(k, view.pose, view.depth_mm, &b, cfg).ok().map(|c| c.world);
        out.push(Detection {
            bbox: b,
            label_id: d.class as u32 + 1,
            label: entry.name.clone(),
            score: d.score.clamp(0.0, 1.0),
            objectness: d.objectness.clamp(0.0, 1.0),
            centroid,
        });
    }
    out
}

/// Share of the smaller box inside the other, above which two detections whose centroids lie
/// within `same_object_m` are one object.
pub const SAME_OBJECT_OVERLAP: f32 = 0.5;

/// One box per object. Drops each detection that a higher-scoring one already covers: of the
/// same label, with at least `max_containment` of the smaller box inside the other (a part,
/// or a loose box around it, which class-agnostic NMS keeps when their IoU is small); of any
/// label, with at least [`SAME_OBJECT_OVERLAP`] inside and the two 3D centroids within
/// `same_object_m` (the object seen as a second class; 0 turns this off). Boxes of objects
/// standing in front of others overlap too, but their centroids lie apart. Of two boxes with
/// the same score the smaller is kept.
pub fn one_box_per_object(mut dets: Vec<Detection>, max_containment: f32, same_object_m: f64) -> Vec<Detection> {
    // Best score first (to 1e-3: saturated scores differ only by the float sums of the
    // threads); of equal scores the tighter box, which a loose box around it would drop.
    let key = |d: &Detection| ((d.score * 1000.0).round() as i64, d.bbox.area());
    dets.sort_by(|a, b| {
        let (ka, kb) = (key(a), key(b));
        kb.0.cmp(&ka.0).then(ka.1.total_cmp(&kb.1))
    });
    let mut kept: Vec<Detection> = Vec::with_capacity(dets.len());
    for d in dets {
        let covered = |k: &Detection| {
            let inside = containment(&d.bbox, &k.bbox);
            let same_place = match (d.centroid, k.centroid) {
                (Some(a), Some(b)) => same_object_m > 0.0 && (a - b).norm() <= same_object_m,
                _ => false,
            };
            (k.label_id == d.label_id && max_containment < 1.0 && inside >= max_containment) || (same_place && inside >= SAME_OBJECT_OVERLAP)
        };
        if !kept.iter().any(covered) {
            kept.push(d);
        }
    }
    kept
}

/// Share of the smaller of two boxes that lies inside the other.
fn containment(a: &BBox, b: &BBox) -> f32 {
    a.share_inside(b).max(b.share_inside(a))
}

/// Model class entries for the update's classes (background excluded): a class the model
/// already knows keeps its category id, a new one gets the next free id.
fn entries_for(current: &[ClassEntry], names: &[ClassInfo]) -> Vec<ClassEntry> {
    let mut next = current.iter().map(|c| c.id).max().unwrap_or(0);
    names
        .iter()
        .map(|c| match current.iter().find(|e| e.name == c.name) {
            Some(e) => e.clone(),
            None => {
                next += 1;
                ClassEntry { id: next, name: c.name.clone() }
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(label_id: u32, score: f32, x: f32, y: f32, w: f32, h: f32) -> Detection {
        Detection { bbox: BBox::from_xywh(x, y, w, h), label_id, label: format!("c{label_id}"), score, objectness: 1.0, centroid: None }
    }

    #[test]
    fn boxes_nested_with_a_better_detection_of_their_label_are_dropped() {
        let whole = det(5, 0.9, 100.0, 100.0, 60.0, 40.0);
        let part = det(5, 0.5, 110.0, 105.0, 20.0, 20.0);
        let other_label = det(3, 0.6, 112.0, 106.0, 20.0, 20.0);
        let half_out = det(5, 0.4, 140.0, 100.0, 40.0, 40.0);
        let around = det(5, 0.3, 90.0, 90.0, 90.0, 60.0);
        let got = one_box_per_object(vec![part.clone(), other_label.clone(), whole.clone(), half_out.clone(), around], 0.8, 0.05);
        assert_eq!(got, vec![whole.clone(), other_label.clone(), half_out.clone()], "without centroids only the label rule applies");
        assert_eq!(one_box_per_object(vec![whole.clone(), part.clone()], 1.0, 0.0).len(), 2, "1 and 0 keep everything");
    }

    #[test]
    fn a_second_label_on_the_same_object_is_dropped_and_an_object_in_front_is_kept() {
        let at = |d: Detection, x: f64| Detection { centroid: Some(nalgebra::Point3::new(x, 0.1, 0.05)), ..d };
        let clock = at(det(5, 0.9, 100.0, 100.0, 60.0, 60.0), 0.60);
        // The clock also seen as a tape measure: most of its box inside, centroid 2 cm away.
        let tape = at(det(3, 0.6, 105.0, 110.0, 50.0, 40.0), 0.62);
        // A cup standing in front of the clock: its box inside the clock's, 15 cm nearer.
        let cup = at(det(7, 0.7, 110.0, 120.0, 20.0, 30.0), 0.45);
        // A part of the clock with the clock's label, under max_containment but in one place.
        let part = at(det(5, 0.55, 140.0, 100.0, 40.0, 40.0), 0.61);
        let got = one_box_per_object(vec![tape, cup.clone(), clock.clone(), part], 0.8, 0.05);
        assert_eq!(got, vec![clock.clone(), cup.clone()]);
        assert_eq!(one_box_per_object(vec![clock.clone(), at(det(3, 0.6, 105.0, 110.0, 50.0, 40.0), 0.62)], 0.8, 0.0).len(), 2, "0 m turns it off");
        // Saturated scores: the tight box on the object is kept, the loose one around it dropped.
        let loose = det(5, 1.0, 90.0, 90.0, 80.0, 80.0);
        let tight = det(5, 0.99999994, 100.0, 100.0, 60.0, 60.0);
        assert_eq!(one_box_per_object(vec![loose, tight.clone()], 0.7, 0.05), vec![tight]);
    }

    #[test]
    fn known_classes_keep_their_ids_and_new_ones_get_fresh_ids() {
        let current = vec![ClassEntry { id: 3, name: "cell phone".into() }, ClassEntry { id: 7, name: "book".into() }];
        let names: Vec<ClassInfo> = ["book", "multimeter", "cell phone", "pliers"]
            .iter()
            .enumerate()
            .map(|(i, n)| ClassInfo { id: i as u32 + 1, name: (*n).into() })
            .collect();
        let got: Vec<(u32, String)> = entries_for(&current, &names).into_iter().map(|e| (e.id, e.name)).collect();
        assert_eq!(got, vec![(7, "book".into()), (8, "multimeter".into()), (3, "cell phone".into()), (9, "pliers".into())]);
    }
}
