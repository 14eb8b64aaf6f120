//! Eq. (1) of the paper: w^c times the class log-loss, plus w^bb times the two box
//! regressions, plus w^o times the two objectness log-losses. Each term is averaged over its
//! sampled boxes (the paper sums over k; the mean keeps the weights independent of the sample
//! sizes). The box distance is smooth L1, as in Fast R-CNN.

use serde::{Deserialize, Serialize};
use tch::{Kind, Reduction, Tensor};

use crate::config::LossWeights;
use crate::error::ModelError;

/// The five terms (unweighted) and the weighted total, as plain numbers for logging.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct LossTerms {
    pub class: f64,
    pub bbox1: f64,
    pub bbox2: f64,
    pub objectness1: f64,
    pub objectness2: f64,
    pub total: f64,
}

impl LossTerms {
    /// Adds `other` scaled by `w` (running means).
    pub fn add_scaled(&mut self, other: &LossTerms, w: f64) {
        self.class += w * other.class;
        self.bbox1 += w * other.bbox1;
        self.bbox2 += w * other.bbox2;
        self.objectness1 += w * other.objectness1;
        self.objectness2 += w * other.objectness2;
        self.total += w * other.total;
    }

    /// The first non-finite term, if any.
    pub fn non_finite(&self) -> Option<(&'static str, f64)> {
        [
            ("class", self.class),
            ("bbox1", self.bbox1),
            ("bbox2", self.bbox2),
            ("objectness1", self.objectness1),
            ("objectness2", self.objectness2),
            ("total", self.total),
        ]
        .into_iter()
        .find(|(_, v)| !v.is_finite())
    }
}

/// Inputs of eq. (1) for one image.
#[derive(Debug)]
pub struct LossInputs<'a> {
    /// First objectness logits of the sampled anchors, and their 0/1 labels.
    pub objectness1: &'a Tensor,
    pub objectness1_labels: &'a Tensor,
    /// First box deltas of the positive anchors and their targets (P, 4).
    pub deltas1: &'a Tensor,
    pub targets1: &'a Tensor,
    /// Second objectness logits of the sampled regions and their 0/1 labels.
    pub objectness2: &'a Tensor,
    pub objectness2_labels: &'a Tensor,
    /// Second box deltas of the foreground regions and their targets (F, 4).
    pub deltas2: &'a Tensor,
    pub targets2: &'a Tensor,
    /// Class logits of the sampled regions (R, rows) and their class indices (0 = background).
    pub logits: &'a Tensor,
    pub classes: &'a Tensor,
}

/// Smooth-L1 box distance summed over the 4 coordinates, averaged over boxes; 0 when empty.
fn box_loss(pred: &Tensor, target: &Tensor) -> Result<Tensor, ModelError> {
    let n = pred.size()[0];
    if n == 0 {
        return Ok(Tensor::f_zeros([], (Kind::Float, pred.device()))?);
    }
    Ok(pred.f_smooth_l1_loss(target, Reduction::Sum, 1.0)?.f_div_scalar(n as f64)?)
}

fn log_loss(logits: &Tensor, labels: &Tensor) -> Result<Tensor, ModelError> {
    if logits.size()[0] == 0 {
        return Ok(Tensor::f_zeros([], (Kind::Float, logits.device()))?);
    }
    Ok(logits.f_binary_cross_entropy_with_logits::<Tensor>(labels, None, None, Reduction::Mean)?)
}

/// Weighted total of eq. (1) (differentiable) and its terms.
pub fn detection_loss(w: &LossWeights, x: &LossInputs) -> Result<(Tensor, LossTerms), ModelError> {
    let class = if x.logits.size()[0] == 0 {
        Tensor::f_zeros([], (Kind::Float, x.logits.device()))?
    } else {
        x.logits.f_cross_entropy_loss::<Tensor>(x.classes, None, Reduction::Mean, -100, 0.0)?
    };
    let bbox1 = box_loss(x.deltas1, x.targets1)?;
    let bbox2 = box_loss(x.deltas2, x.targets2)?;
    let obj1 = log_loss(x.objectness1, x.objectness1_labels)?;
    let obj2 = log_loss(x.objectness2, x.objectness2_labels)?;
    let total = class
        .f_mul_scalar(w.class)?
        .f_add(&bbox1.f_add(&bbox2)?.f_mul_scalar(w.bbox)?)?
        .f_add(&obj1.f_add(&obj2)?.f_mul_scalar(w.objectness)?)?;
    let v = |t: &Tensor| t.f_double_value(&[]);
    let terms = LossTerms {
        class: v(&class)?,
        bbox1: v(&bbox1)?,
        bbox2: v(&bbox2)?,
        objectness1: v(&obj1)?,
        objectness2: v(&obj2)?,
        total: v(&total)?,
    };
    Ok((total, terms))
}
