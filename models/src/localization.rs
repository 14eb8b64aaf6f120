//! DenseCap's localization layer: a 3x3 conv over the trunk's features, per-anchor
//! objectness and box deltas, proposals by NMS, training-time IoU sampling, and bilinear
//! sampling of boxes to a fixed grid.

use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use tch::nn::Path;
use tch::{Kind, Tensor};

use crate::anchors;
use crate::boxes::{self, BBox};
use crate::config::{ModelConfig, SamplingConfig, FEATURE_STRIDE};
use crate::error::ModelError;
use crate::layers::{Conv, PAPER_INIT};

/// Per-anchor outputs for one image, rows in anchor order (row, column, shape).
#[derive(Debug)]
pub struct AnchorOutputs {
    /// (A,) objectness logits.
    pub objectness: Tensor,
    /// (A, 4) deltas relative to the anchors.
    pub deltas: Tensor,
    /// The A anchors, in network-input pixels.
    pub anchors: Vec<BBox>,
}

/// 3x3 conv + ReLU, then 1x1 convs to k objectness logits and 4k deltas per cell.
#[derive(Debug)]
pub struct LocalizationLayer {
    conv: Conv,
    objectness: Conv,
    deltas: Conv,
    k: i64,
    sizes: Vec<f32>,
    aspects: Vec<f32>,
}

impl LocalizationLayer {
    pub fn new(p: &Path, cfg: &ModelConfig) -> Result<Self, ModelError> {
        let k = cfg.anchors_per_cell();
        Ok(LocalizationLayer {
            conv: Conv::new(&(p / "conv"), cfg.trunk_channels(), cfg.rpn_channels, 3, 1, 1, cfg.hidden_init())?,
            objectness: Conv::new(&(p / "objectness"), cfg.rpn_channels, k, 1, 1, 0, PAPER_INIT)?,
            deltas: Conv::new(&(p / "deltas"), cfg.rpn_channels, 4 * k, 1, 1, 0, PAPER_INIT)?,
            k,
            sizes: cfg.anchor_sizes.clone(),
            aspects: cfg.anchor_aspects.clone(),
        })
    }

    /// `features` is (1, C, H, W).
    pub fn forward(&self, features: &Tensor) -> Result<AnchorOutputs, ModelError> {
        let size = features.size();
        if size.len() != 4 || size[0] != 1 {
            return Err(ModelError::InvalidConfig(format!("localization layer wants (1, C, H, W), got {size:?}")));
        }
        let (h, w) = (size[2], size[3]);
        let x = self.conv.forward(features)?.f_relu()?;
        let objectness = self.objectness.forward(&x)?.f_permute([0, 2, 3, 1])?.f_reshape([-1])?;
        let deltas = self
            .deltas
            .forward(&x)?
            .f_view([1, self.k, 4, h, w])?
            .f_permute([0, 3, 4, 1, 2])?
            .f_reshape([-1, 4])?;
        let anchors = anchors::generate(h, w, FEATURE_STRIDE as f32, &self.sizes, &self.aspects);
        Ok(AnchorOutputs { objectness, deltas, anchors })
    }
}

/// Proposals: the `pre_nms` best anchors by objectness, decoded, clipped to the
/// `image_size` square, boxes thinner than `min_size` dropped, NMS at `nms_iou`, at most `keep`.
/// Returns the boxes and their objectness logits.
pub fn proposals(
    out: &AnchorOutputs,
    image_size: f32,
    pre_nms: usize,
    nms_iou: f32,
    keep: usize,
    min_size: f32,
) -> Result<(Vec<BBox>, Vec<f32>), ModelError> {
    let _guard = tch::no_grad_guard();
    let n = out.anchors.len();
    let top = pre_nms.min(n) as i64;
    let (scores, idx) = out.objectness.f_detach()?.f_topk(top, 0, true, true)?;
    let idx_v: Vec<i64> = Vec::<i64>::try_from(idx.f_to_device(tch::Device::Cpu)?)?;
    let scores_v: Vec<f32> = Vec::<f32>::try_from(scores.f_to_device(tch::Device::Cpu)?.f_to_kind(Kind::Float)?)?;
    let sel_anchors: Vec<BBox> = idx_v.iter().map(|&i| out.anchors[i as usize]).collect();
    let anchor_t = boxes::boxes_to_tensor(&sel_anchors)?.f_to_device(out.deltas.device())?;
    let deltas = out.deltas.f_detach()?.f_index_select(0, &idx)?.f_to_kind(Kind::Float)?;
    let decoded = boxes::boxes_from_tensor(&boxes::decode_tensor(&anchor_t, &deltas)?.f_to_device(tch::Device::Cpu)?)?;
    let mut cand = Vec::with_capacity(decoded.len());
    let mut cand_scores = Vec::with_capacity(decoded.len());
    for (b, s) in decoded.iter().zip(&scores_v) {
        let c = b.clip(image_size, image_size);
        if c.width() >= min_size && c.height() >= min_size && s.is_finite() {
            cand.push(c);
            cand_scores.push(*s);
        }
    }
    let kept = boxes::nms(&cand, &cand_scores, nms_iou, keep);
    Ok((kept.iter().map(|&i| cand[i]).collect(), kept.iter().map(|&i| cand_scores[i]).collect()))
}

/// Bilinearly samples each box of `boxes` (N, 4), in input pixels, from `features`
/// (1, C, H, W) whose cells are `stride` pixels wide, to a (N, C, grid, grid) tensor.
/// Sample (i, j) sits at the centre of cell (i, j) of a grid x grid split of the box;
/// points outside the map read zero. Built on `affine_grid` + `grid_sampler`.
pub fn bilinear_sample(features: &Tensor, boxes: &Tensor, stride: f64, grid: i64) -> Result<Tensor, ModelError> {
    let fs = features.size();
    if fs.len() != 4 || fs[0] != 1 {
        return Err(ModelError::InvalidConfig(format!("bilinear_sample wants (1, C, H, W), got {fs:?}")));
    }
    let (c, h, w) = (fs[1], fs[2], fs[3]);
    let n = boxes.size()[0];
    if n == 0 {
        return Ok(Tensor::f_zeros([0, c, grid, grid], (features.kind(), features.device()))?);
    }
    let span_w = stride * w as f64;
    let span_h = stride * h as f64;
    let x1 = boxes.f_select(1, 0)?;
    let y1 = boxes.f_select(1, 1)?;
    let x2 = boxes.f_select(1, 2)?;
    let y2 = boxes.f_select(1, 3)?;
    let zeros = x1.f_zeros_like()?;
    let sx = x2.f_sub(&x1)?.f_div_scalar(span_w)?;
    let tx = x1.f_add(&x2)?.f_div_scalar(span_w)?.f_sub_scalar(1.0)?;
    let sy = y2.f_sub(&y1)?.f_div_scalar(span_h)?;
    let ty = y1.f_add(&y2)?.f_div_scalar(span_h)?.f_sub_scalar(1.0)?;
    let row0 = Tensor::f_stack(&[&sx, &zeros, &tx], 1)?;
    let row1 = Tensor::f_stack(&[&zeros, &sy, &ty], 1)?;
    let theta = Tensor::f_stack(&[row0, row1], 1)?.f_to_kind(features.kind())?;
    let g = Tensor::f_affine_grid_generator(&theta, [n, c, grid, grid], false)?;
    // All boxes as one tall grid over the single feature map: (1, N*G, G, 2).
    let g = g.f_reshape([1, n * grid, grid, 2])?;
    let sampled = features.f_grid_sampler(&g, 0, 0, false)?;
    Ok(sampled.f_view([c, n, grid, grid])?.f_permute([1, 0, 2, 3])?.f_contiguous()?)
}

/// Anchors chosen for the first objectness and box losses.
#[derive(Debug, Clone, PartialEq)]
pub struct AnchorSample {
    /// Indices of the sampled anchors (positives first).
    pub indices: Vec<i64>,
    /// 1 for positives, 0 for negatives, aligned with `indices`.
    pub labels: Vec<f32>,
    /// Number of positives at the front of `indices`.
    pub num_positive: usize,
    /// Box regression targets of the positives.
    pub targets: Vec<[f32; 4]>,
}

/// Max IoU and the arg-max ground truth for every box.
fn best_match(boxes: &[BBox], gts: &[BBox]) -> Vec<(f32, usize)> {
    boxes
        .iter()
        .map(|b| {
            gts.iter().enumerate().fold((0.0f32, 0usize), |acc, (j, g)| {
                let v = b.iou(g);
                if v > acc.0 {
                    (v, j)
                } else {
                    acc
                }
            })
        })
        .collect()
}

/// Faster R-CNN anchor labelling: positive when IoU >= positive threshold or the best anchor
/// of some ground truth, negative when IoU < negative threshold; then a random subset of at
/// most `anchors_per_image`, positives capped at the positive fraction.
pub fn sample_anchors(anchors: &[BBox], gts: &[BBox], cfg: &SamplingConfig, rng: &mut ChaCha8Rng) -> AnchorSample {
    let matches = best_match(anchors, gts);
    let mut is_pos = vec![false; anchors.len()];
    for (i, &(v, _)) in matches.iter().enumerate() {
        if v >= cfg.anchor_positive_iou {
            is_pos[i] = true;
        }
    }
    for g in gts {
        let best = anchors.iter().map(|a| a.iou(g)).fold(0.0f32, f32::max);
        if best > 0.0 {
            for (i, a) in anchors.iter().enumerate() {
                if a.iou(g) >= best - 1e-6 {
                    is_pos[i] = true;
                }
            }
        }
    }
    let mut pos: Vec<usize> = (0..anchors.len()).filter(|&i| is_pos[i]).collect();
    let mut neg: Vec<usize> =
        (0..anchors.len()).filter(|&i| !is_pos[i] && matches[i].0 < cfg.anchor_negative_iou).collect();
    pos.shuffle(rng);
    neg.shuffle(rng);
    let max_pos = (cfg.anchors_per_image as f32 * cfg.anchor_positive_fraction) as usize;
    pos.truncate(max_pos);
    neg.truncate(cfg.anchors_per_image.saturating_sub(pos.len()));
    let targets = pos.iter().map(|&i| boxes::encode(&anchors[i], &gts[matches[i].1])).collect();
    let num_positive = pos.len();
    let mut labels = vec![1.0; num_positive];
    labels.resize(num_positive + neg.len(), 0.0);
    let indices = pos.into_iter().chain(neg).map(|i| i as i64).collect();
    AnchorSample { indices, labels, num_positive, targets }
}

/// Regions chosen for the recognition net.
#[derive(Debug, Clone, PartialEq)]
pub struct RegionSample {
    /// Region boxes, foreground first.
    pub boxes: Vec<BBox>,
    /// Class index per region, 0 = background.
    pub classes: Vec<i64>,
    /// Number of foreground regions at the front.
    pub num_positive: usize,
    /// Box regression targets of the foreground regions.
    pub targets: Vec<[f32; 4]>,
}

/// IoU-based sampling of regions from `proposals` plus the ground-truth boxes themselves:
/// foreground when IoU >= `region_positive_iou` (labelled with that ground truth's class),
/// background otherwise; foreground capped at the positive fraction.
pub fn sample_regions(
    proposals: &[BBox],
    gts: &[BBox],
    gt_classes: &[i64],
    cfg: &SamplingConfig,
    rng: &mut ChaCha8Rng,
) -> RegionSample {
    let cands: Vec<BBox> = proposals.iter().chain(gts.iter()).copied().collect();
    let matches = best_match(&cands, gts);
    let mut fg: Vec<usize> = (0..cands.len()).filter(|&i| !gts.is_empty() && matches[i].0 >= cfg.region_positive_iou).collect();
    let mut bg: Vec<usize> = (0..cands.len()).filter(|&i| gts.is_empty() || matches[i].0 < cfg.region_positive_iou).collect();
    fg.shuffle(rng);
    bg.shuffle(rng);
    let max_fg = ((cfg.regions_per_image as f32 * cfg.region_positive_fraction) as usize).max(1);
    fg.truncate(max_fg);
    bg.truncate(cfg.regions_per_image.saturating_sub(fg.len()));
    let targets = fg.iter().map(|&i| boxes::encode(&cands[i], &gts[matches[i].1])).collect();
    let mut classes: Vec<i64> = fg.iter().map(|&i| gt_classes.get(matches[i].1).copied().unwrap_or(0)).collect();
    classes.resize(fg.len() + bg.len(), 0);
    let num_positive = fg.len();
    let boxes = fg.into_iter().chain(bg).map(|i| cands[i]).collect();
    RegionSample { boxes, classes, num_positive, targets }
}
