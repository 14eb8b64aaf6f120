//! The inference API: load a checkpoint, detect objects in an image, extract fc7 features of
//! boxes for the Learner, and swap the class head at run time.

use std::path::Path;
use std::sync::Once;

use serde::{Deserialize, Serialize};
use tch::{Device, Tensor};

use crate::boxes::{self, BBox};
use crate::checkpoint::{self, ClassEntry, Sidecar};
use crate::config::DetectOptions;
use crate::error::ModelError;
use crate::image::{prepare, RgbImage};
use crate::model::{DetectorNet, RawDetections};
use crate::recognition::HeadWeights;

/// One detected object, box in the image's own pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    pub bbox: BBox,
    /// Index into [`Detector::classes`].
    pub class: usize,
    /// Probability of that class (softmax over background and all classes).
    pub score: f32,
    /// Second-stage objectness (sigmoid).
    pub objectness: f32,
}

static THREADS: Once = Once::new();

/// Sets libtorch's intra-op thread count, once per process (later calls are ignored).
/// On shared CPUs also start the process with OMP_WAIT_POLICY=PASSIVE (read by libgomp at load).
pub fn init_threads(n: usize) {
    THREADS.call_once(|| tch::set_num_threads(n.max(1) as i32));
}

/// CUDA when available, else CPU.
pub fn auto_device() -> Device {
    Device::cuda_if_available()
}

/// A trained network with its class list and detection options.
#[derive(Debug)]
pub struct Detector {
    net: DetectorNet,
    classes: Vec<ClassEntry>,
    options: DetectOptions,
    sidecar: Option<Sidecar>,
}

impl Detector {
    /// Wraps a network; `classes` must match its head rows.
    pub fn from_net(net: DetectorNet, classes: Vec<ClassEntry>) -> Result<Self, ModelError> {
        if classes.len() != net.recognition().num_classes() {
            return Err(ModelError::InvalidHead(format!("{} classes for {} head rows", classes.len(), net.recognition().num_classes() + 1)));
        }
        let options = net.cfg.detect;
        Ok(Detector { net, classes, options, sidecar: None })
    }

    /// Loads a `.safetensors` checkpoint and its sidecar.
    pub fn load(path: &Path, device: Device) -> Result<Self, ModelError> {
        Self::load_with_descriptor(path, device, None)
    }

    /// Loads a checkpoint with its class-head descriptor replaced by `descriptor` (when given):
    /// base rows stay zero on the descriptor, so base scores are those of the checkpoint.
    pub fn load_with_descriptor(path: &Path, device: Device, descriptor: Option<crate::config::DescriptorConfig>) -> Result<Self, ModelError> {
        let (net, sidecar) = checkpoint::load_with_descriptor(path, device, descriptor)?;
        let options = net.cfg.detect;
        Ok(Detector { net, classes: sidecar.classes.clone(), options, sidecar: Some(sidecar) })
    }

    /// What a class head must have been trained for: the weights' fingerprint, plus the
    /// descriptor when one is configured (a head over another descriptor does not fit).
    pub fn trunk_id(&self) -> Option<String> {
        let d = self.net.cfg.descriptor;
        self.sidecar.as_ref().map(|s| match d.pool {
            0 => s.weights_fnv1a64.clone(),
            // Letters and digits only (the protocol's trunk field): "d", source, pool, "x", scale in thousandths.
            p => {
                let src = match d.source {
                    crate::config::DescriptorSource::Sampling => 's',
                    crate::config::DescriptorSource::Trunk => 't',
                };
                format!("{}d{src}{p}x{}", s.weights_fnv1a64, (d.scale * 1000.0).round() as u64)
            }
        })
    }

    pub fn net(&self) -> &DetectorNet {
        &self.net
    }

    pub fn sidecar(&self) -> Option<&Sidecar> {
        self.sidecar.as_ref()
    }

    pub fn classes(&self) -> &[ClassEntry] {
        &self.classes
    }

    pub fn num_classes(&self) -> usize {
        self.classes.len()
    }

    /// Dimension of the fc7 features (columns of the head).
    pub fn feature_dim(&self) -> usize {
        self.net.recognition().feature_dim()
    }

    pub fn options(&self) -> DetectOptions {
        self.options
    }

    pub fn set_options(&mut self, options: DetectOptions) {
        self.options = options;
    }

    /// The class head (background row first).
    pub fn head(&self) -> Result<HeadWeights, ModelError> {
        self.net.recognition().head()
    }

    /// Replaces the class head and class list together (rows = classes + 1).
    pub fn set_head(&mut self, head: &HeadWeights, classes: Vec<ClassEntry>) -> Result<(), ModelError> {
        if head.num_classes() != classes.len() {
            return Err(ModelError::InvalidHead(format!("{} rows for {} classes", head.rows, classes.len())));
        }
        self.net.recognition_mut().set_head(head)?;
        self.classes = classes;
        Ok(())
    }

    /// Raw per-proposal outputs in network pixels, and the (sx, sy) scale back to the image.
    pub fn raw(&self, image: &RgbImage) -> Result<(RawDetections, f32, f32), ModelError> {
        let (x, sx, sy) = prepare(image, self.net.cfg.image_size, self.net.device())?;
        Ok((self.net.infer(&x)?, sx, sy))
    }

    /// Objects in `image`: best class per proposal, score threshold, class-agnostic NMS.
    pub fn detect(&self, image: &RgbImage) -> Result<Vec<Detection>, ModelError> {
        let (raw, sx, sy) = self.raw(image)?;
        Ok(postprocess(&raw, &self.options, sx, sy))
    }

    /// [`Self::detect`] with `extra` boxes (image pixels, e.g. depth segments of objects the
    /// localization layer may miss) added to the proposals before scoring and NMS. Also
    /// returns, per extra box, what the network made of it alone (refined box, best class
    /// with its probability, objectness), whatever the threshold.
    pub fn detect_with_extra_boxes(&self, image: &RgbImage, extra: &[BBox]) -> Result<(Vec<Detection>, Vec<Detection>), ModelError> {
        for b in extra {
            boxes::check(b)?;
        }
        let (x, sx, sy) = prepare(image, self.net.cfg.image_size, self.net.device())?;
        let scaled: Vec<BBox> = extra.iter().map(|b| b.scale(1.0 / sx, 1.0 / sy)).collect();
        let raw = self.net.infer_with_extra(&x, &scaled)?;
        let first = raw.boxes.len().saturating_sub(extra.len());
        let rows = raw.rows;
        let own = (first..first + extra.len())
            .map(|i| {
                let p = raw.probs.get(i * rows..(i + 1) * rows).unwrap_or(&[]);
                let (c, score) = p.iter().copied().enumerate().skip(1).max_by(|a, b| a.1.total_cmp(&b.1)).unwrap_or((1, 0.0));
                let bbox = raw.boxes.get(i).map_or(extra[i - first], |b| b.scale(sx, sy));
                Detection { bbox, class: c - 1, score, objectness: raw.objectness.get(i).copied().unwrap_or(0.0) }
            })
            .collect();
        Ok((postprocess(&raw, &self.options, sx, sy), own))
    }

    /// fc7 features (N, D) of `boxes` given in the image's pixels.
    pub fn features(&self, image: &RgbImage, boxes: &[BBox]) -> Result<Tensor, ModelError> {
        Ok(self.region_outputs(image, boxes)?.0)
    }

    /// Class probabilities (N, classes + 1; column 0 background) of `boxes` in image pixels.
    pub fn classify(&self, image: &RgbImage, boxes: &[BBox]) -> Result<Tensor, ModelError> {
        Ok(self.region_outputs(image, boxes)?.1)
    }

    fn region_outputs(&self, image: &RgbImage, boxes: &[BBox]) -> Result<(Tensor, Tensor), ModelError> {
        for b in boxes {
            boxes::check(b)?;
        }
        let (x, sx, sy) = prepare(image, self.net.cfg.image_size, self.net.device())?;
        let scaled: Vec<BBox> = boxes.iter().map(|b| b.scale(1.0 / sx, 1.0 / sy)).collect();
        self.net.region_features(&x, &scaled)
    }

    /// Saves weights and sidecar (keeping the dataset hash and metrics given).
    pub fn save(&self, path: &Path, dataset_hash: &str, steps: usize, metrics: serde_json::Value) -> Result<Sidecar, ModelError> {
        checkpoint::save(&self.net, &self.classes, dataset_hash, steps, metrics, path)
    }
}

/// Turns raw per-proposal outputs into detections in image pixels.
pub fn postprocess(raw: &RawDetections, opt: &DetectOptions, sx: f32, sy: f32) -> Vec<Detection> {
    let rows = raw.rows;
    let mut cands: Vec<Detection> = Vec::new();
    for (i, b) in raw.boxes.iter().enumerate() {
        let Some(p) = raw.probs.get(i * rows..(i + 1) * rows) else { continue };
        let Some((c, &score)) = p.iter().enumerate().skip(1).max_by(|a, b| a.1.total_cmp(b.1)) else { continue };
        if score >= opt.score_threshold && b.width() > 0.0 && b.height() > 0.0 {
            cands.push(Detection {
                bbox: b.scale(sx, sy),
                class: c - 1,
                score,
                objectness: raw.objectness.get(i).copied().unwrap_or(0.0),
            });
        }
    }
    let bxs: Vec<BBox> = cands.iter().map(|d| d.bbox).collect();
    let scores: Vec<f32> = cands.iter().map(|d| d.score).collect();
    boxes::nms(&bxs, &scores, opt.nms_iou, opt.max_detections).into_iter().map(|i| cands[i].clone()).collect()
}

/// COCO-style variant of [`postprocess`] for AP: every class whose probability reaches the
/// threshold makes a detection of its box, and NMS runs per class, so one box can count
/// for two classes. The robot's detector keeps [`postprocess`] (one label per object).
pub fn postprocess_per_class(raw: &RawDetections, opt: &DetectOptions, sx: f32, sy: f32) -> Vec<Detection> {
    let rows = raw.rows;
    let mut out: Vec<Detection> = Vec::new();
    for c in 1..rows {
        let mut cands: Vec<Detection> = Vec::new();
        for (i, b) in raw.boxes.iter().enumerate() {
            let Some(&score) = raw.probs.get(i * rows + c) else { continue };
            if score >= opt.score_threshold && b.width() > 0.0 && b.height() > 0.0 {
                let objectness = raw.objectness.get(i).copied().unwrap_or(0.0);
                cands.push(Detection { bbox: b.scale(sx, sy), class: c - 1, score, objectness });
            }
        }
        let bxs: Vec<BBox> = cands.iter().map(|d| d.bbox).collect();
        let scores: Vec<f32> = cands.iter().map(|d| d.score).collect();
        out.extend(boxes::nms(&bxs, &scores, opt.nms_iou, opt.max_detections).into_iter().map(|i| cands[i].clone()));
    }
    out.sort_by(|a, b| b.score.total_cmp(&a.score));
    out.truncate(opt.max_detections);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw() -> RawDetections {
        let b = BBox::new(10.0, 10.0, 30.0, 30.0);
        let near = BBox::new(11.0, 10.0, 31.0, 30.0);
        RawDetections {
            proposals: vec![b, near],
            boxes: vec![b, near],
            // Rows: background, class 0, class 1.
            probs: vec![0.1, 0.5, 0.4, 0.2, 0.7, 0.1],
            rows: 3,
            objectness: vec![0.9, 0.8],
        }
    }

    #[test]
    fn per_class_postprocess_keeps_each_class_of_a_box() {
        let opt = DetectOptions { score_threshold: 0.3, nms_iou: 0.4, max_detections: 10 };
        let one = postprocess(&raw(), &opt, 1.0, 1.0);
        assert_eq!(one.iter().map(|d| (d.class, d.score)).collect::<Vec<_>>(), vec![(0, 0.7)]);
        let all = postprocess_per_class(&raw(), &opt, 2.0, 2.0);
        assert_eq!(all.iter().map(|d| (d.class, d.score)).collect::<Vec<_>>(), vec![(0, 0.7), (1, 0.4)]);
        assert_eq!(all[1].bbox, BBox::new(20.0, 20.0, 60.0, 60.0));
        let capped = postprocess_per_class(&raw(), &DetectOptions { max_detections: 1, ..opt }, 1.0, 1.0);
        assert_eq!(capped.len(), 1);
    }
}
