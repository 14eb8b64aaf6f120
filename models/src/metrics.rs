//! The paper's metrics: AP at IoU 0.5 (area under the interpolated precision-recall curve,
//! per class, then mean), top-1 recognition on ground-truth boxes, "total accuracy" (the
//! precision of detections that have IoU > 0.5 and the right class), inference latency;
//! and a COCO results writer.

use std::path::Path;

use hri_coco::DetectionResult;
use serde::{Deserialize, Serialize};

use crate::boxes::BBox;
use crate::checkpoint::ClassEntry;
use crate::detector::Detection;
use crate::error::ModelError;

/// Area under the precision-recall curve with all-point interpolation (precision made
/// monotone from the right), as PASCAL VOC 2010+. `scored` = (score, is true positive);
/// None when there is no ground truth.
pub fn average_precision(scored: &[(f32, bool)], num_gt: usize) -> Option<f32> {
    if num_gt == 0 {
        return None;
    }
    let mut s: Vec<(f32, bool)> = scored.to_vec();
    s.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut recall = vec![0.0f64];
    let mut precision = vec![1.0f64];
    let (mut tp, mut fp) = (0usize, 0usize);
    for (_, hit) in &s {
        if *hit {
            tp += 1;
        } else {
            fp += 1;
        }
        recall.push(tp as f64 / num_gt as f64);
        precision.push(tp as f64 / (tp + fp) as f64);
    }
    for i in (0..precision.len() - 1).rev() {
        precision[i] = precision[i].max(precision[i + 1]);
    }
    let mut ap = 0.0;
    for i in 1..recall.len() {
        ap += (recall[i] - recall[i - 1]) * precision[i];
    }
    Some(ap as f32)
}

/// Ground truth and detections of one image (class indices 0-based).
#[derive(Debug, Clone, Default)]
pub struct ImageResult {
    pub gt_boxes: Vec<BBox>,
    pub gt_classes: Vec<usize>,
    pub detections: Vec<Detection>,
}

/// AP at IoU >= `iou_threshold` for each class (None: no ground truth of that class).
/// Detections are matched greedily by score to the unmatched ground truth of their class
/// with the highest IoU.
pub fn ap_per_class(images: &[ImageResult], num_classes: usize, iou_threshold: f32) -> Vec<Option<f32>> {
    (0..num_classes)
        .map(|c| {
            let mut scored = Vec::new();
            let mut num_gt = 0;
            for im in images {
                let gts: Vec<&BBox> = im.gt_boxes.iter().zip(&im.gt_classes).filter(|(_, &k)| k == c).map(|(b, _)| b).collect();
                num_gt += gts.len();
                let mut dets: Vec<&Detection> = im.detections.iter().filter(|d| d.class == c).collect();
                dets.sort_by(|a, b| b.score.total_cmp(&a.score));
                let mut used = vec![false; gts.len()];
                for d in dets {
                    let best = gts.iter().enumerate().map(|(j, g)| (j, d.bbox.iou(g))).max_by(|a, b| a.1.total_cmp(&b.1));
                    let hit = match best {
                        Some((j, v)) if v >= iou_threshold && !used[j] => {
                            used[j] = true;
                            true
                        }
                        _ => false,
                    };
                    scored.push((d.score, hit));
                }
            }
            average_precision(&scored, num_gt)
        })
        .collect()
}

/// Mean of the defined per-class APs (0 when none is defined).
pub fn mean_ap(aps: &[Option<f32>]) -> f32 {
    let v: Vec<f32> = aps.iter().flatten().copied().collect();
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f32>() / v.len() as f32
    }
}

/// "Total accuracy" of the paper: among detections with score >= `min_score`, the fraction
/// that have IoU > 0.5 with a not yet matched ground truth and the right class (greedy by
/// score). Also returns the recall of those correct detections.
pub fn total_accuracy(images: &[ImageResult], min_score: f32) -> (f32, f32) {
    let (mut correct, mut predicted, mut num_gt) = (0usize, 0usize, 0usize);
    for im in images {
        num_gt += im.gt_boxes.len();
        let mut dets: Vec<&Detection> = im.detections.iter().filter(|d| d.score >= min_score).collect();
        dets.sort_by(|a, b| b.score.total_cmp(&a.score));
        let mut used = vec![false; im.gt_boxes.len()];
        for d in dets {
            predicted += 1;
            let best = im
                .gt_boxes
                .iter()
                .enumerate()
                .filter(|(j, _)| !used[*j])
                .map(|(j, g)| (j, d.bbox.iou(g)))
                .max_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((j, v)) = best {
                if v > 0.5 {
                    used[j] = true;
                    if im.gt_classes[j] == d.class {
                        correct += 1;
                    }
                }
            }
        }
    }
    let precision = if predicted == 0 { 0.0 } else { correct as f32 / predicted as f32 };
    let recall = if num_gt == 0 { 0.0 } else { correct as f32 / num_gt as f32 };
    (precision, recall)
}

/// The `q`-quantile (0..=1, nearest rank) of `values`; 0 when empty.
pub fn quantile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let mut v = values.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[rank - 1]
}

/// Everything `hri eval detect` reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    pub images: usize,
    pub objects: usize,
    /// (class name, AP50) per class; None when the class has no ground truth.
    pub ap50_per_class: Vec<(String, Option<f32>)>,
    pub map50: f32,
    /// Top-1 recognition accuracy on ground-truth boxes.
    pub top1: f32,
    /// (class name, top-1 on that class's ground-truth boxes); None without ground truth.
    #[serde(default)]
    pub top1_per_class: Vec<(String, Option<f32>)>,
    /// Precision of detections at the operating threshold (IoU > 0.5 and right class).
    pub total_accuracy: f32,
    /// Recall of those correct detections.
    pub total_recall: f32,
    /// Score threshold used for total accuracy.
    pub operating_threshold: f32,
    pub ms_median: f64,
    pub ms_p90: f64,
}

/// COCO results entries for one image's detections.
pub fn coco_results(image_id: u64, detections: &[Detection], classes: &[ClassEntry]) -> Vec<DetectionResult> {
    detections
        .iter()
        .filter_map(|d| {
            classes.get(d.class).map(|c| DetectionResult {
                image_id,
                category_id: u64::from(c.id),
                bbox: d.bbox.to_xywh().map(f64::from),
                score: f64::from(d.score),
            })
        })
        .collect()
}

/// Writes a COCO results JSON array.
pub fn write_coco_results(path: &Path, results: &[DetectionResult]) -> Result<(), ModelError> {
    Ok(hri_coco::write_results(path, results)?)
}
