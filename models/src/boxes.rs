//! Axis-aligned boxes, IoU, the Faster R-CNN box coding (center offsets and log-scale
//! deltas relative to an anchor or proposal) and greedy non-maximum suppression.

use serde::{Deserialize, Serialize};
use tch::Tensor;

use crate::error::ModelError;

/// Largest log-scale delta accepted when decoding, so a wild regression cannot overflow `exp`.
pub const MAX_LOG_DELTA: f32 = 4.135_166_6; // ln(1000 / 16)

/// A box in pixel coordinates, corners (x1, y1) top-left and (x2, y2) bottom-right.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BBox {
    pub x1: f32,
    pub y1: f32,
    pub x2: f32,
    pub y2: f32,
}

impl BBox {
    pub fn new(x1: f32, y1: f32, x2: f32, y2: f32) -> Self {
        BBox { x1, y1, x2, y2 }
    }

    /// From COCO's `[x, y, width, height]`.
    pub fn from_xywh(x: f32, y: f32, w: f32, h: f32) -> Self {
        BBox { x1: x, y1: y, x2: x + w, y2: y + h }
    }

    /// As COCO's `[x, y, width, height]`.
    pub fn to_xywh(&self) -> [f32; 4] {
        [self.x1, self.y1, self.width(), self.height()]
    }

    pub fn width(&self) -> f32 {
        (self.x2 - self.x1).max(0.0)
    }

    pub fn height(&self) -> f32 {
        (self.y2 - self.y1).max(0.0)
    }

    pub fn area(&self) -> f32 {
        self.width() * self.height()
    }

    pub fn center(&self) -> (f32, f32) {
        (0.5 * (self.x1 + self.x2), 0.5 * (self.y1 + self.y2))
    }

    /// Rejects non-finite coordinates and inverted corners.
    pub fn validate(&self) -> Result<(), ModelError> {
        let c = [self.x1, self.y1, self.x2, self.y2];
        if c.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::InvalidBox(format!("non-finite coordinates {c:?}")));
        }
        if self.x2 < self.x1 || self.y2 < self.y1 {
            return Err(ModelError::InvalidBox(format!("inverted corners {c:?}")));
        }
        Ok(())
    }

    /// Clipped to `[0, width] x [0, height]`.
    pub fn clip(&self, width: f32, height: f32) -> BBox {
        BBox {
            x1: self.x1.clamp(0.0, width),
            y1: self.y1.clamp(0.0, height),
            x2: self.x2.clamp(0.0, width),
            y2: self.y2.clamp(0.0, height),
        }
    }

    /// Scaled by `sx` horizontally and `sy` vertically (image resizing).
    pub fn scale(&self, sx: f32, sy: f32) -> BBox {
        BBox { x1: self.x1 * sx, y1: self.y1 * sy, x2: self.x2 * sx, y2: self.y2 * sy }
    }

    pub fn as_array(&self) -> [f32; 4] {
        [self.x1, self.y1, self.x2, self.y2]
    }
}

/// Intersection over union; 0 when both boxes are empty.
pub fn iou(a: &BBox, b: &BBox) -> f32 {
    let iw = (a.x2.min(b.x2) - a.x1.max(b.x1)).max(0.0);
    let ih = (a.y2.min(b.y2) - a.y1.max(b.y1)).max(0.0);
    let inter = iw * ih;
    let union = a.area() + b.area() - inter;
    if union <= 0.0 {
        0.0
    } else {
        inter / union
    }
}

/// Regression target that takes `reference` to `target`: (dx, dy, dw, dh) with
/// dx = (tx - rx) / rw, dw = ln(tw / rw); widths are floored at one pixel.
pub fn encode(reference: &BBox, target: &BBox) -> [f32; 4] {
    let rw = reference.width().max(1.0);
    let rh = reference.height().max(1.0);
    let tw = target.width().max(1.0);
    let th = target.height().max(1.0);
    let (rx, ry) = reference.center();
    let (tx, ty) = target.center();
    [(tx - rx) / rw, (ty - ry) / rh, (tw / rw).ln(), (th / rh).ln()]
}

/// Inverse of [`encode`]: applies deltas to `reference`.
pub fn decode(reference: &BBox, d: &[f32; 4]) -> BBox {
    let rw = reference.width().max(1.0);
    let rh = reference.height().max(1.0);
    let (rx, ry) = reference.center();
    let cx = rx + d[0] * rw;
    let cy = ry + d[1] * rh;
    let w = rw * d[2].min(MAX_LOG_DELTA).exp();
    let h = rh * d[3].min(MAX_LOG_DELTA).exp();
    BBox::new(cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h)
}

/// Tensor form of [`decode`]: `reference` (N, 4) corners, `deltas` (N, 4) -> (N, 4) corners.
pub fn decode_tensor(reference: &Tensor, deltas: &Tensor) -> Result<Tensor, ModelError> {
    let x1 = reference.f_select(1, 0)?;
    let y1 = reference.f_select(1, 1)?;
    let x2 = reference.f_select(1, 2)?;
    let y2 = reference.f_select(1, 3)?;
    let rw = x2.f_sub(&x1)?.f_clamp_min(1.0)?;
    let rh = y2.f_sub(&y1)?.f_clamp_min(1.0)?;
    let rx = x1.f_add(&x2)?.f_mul_scalar(0.5)?;
    let ry = y1.f_add(&y2)?.f_mul_scalar(0.5)?;
    let cx = rx.f_add(&deltas.f_select(1, 0)?.f_mul(&rw)?)?;
    let cy = ry.f_add(&deltas.f_select(1, 1)?.f_mul(&rh)?)?;
    let w = rw.f_mul(&deltas.f_select(1, 2)?.f_clamp_max(MAX_LOG_DELTA as f64)?.f_exp()?)?;
    let h = rh.f_mul(&deltas.f_select(1, 3)?.f_clamp_max(MAX_LOG_DELTA as f64)?.f_exp()?)?;
    let hw = w.f_mul_scalar(0.5)?;
    let hh = h.f_mul_scalar(0.5)?;
    Ok(Tensor::f_stack(&[cx.f_sub(&hw)?, cy.f_sub(&hh)?, cx.f_add(&hw)?, cy.f_add(&hh)?], 1)?)
}

/// Greedy NMS: indices of the kept boxes, best score first, at most `max_keep`.
/// A box is suppressed when its IoU with an already kept box exceeds `iou_threshold`.
pub fn nms(boxes: &[BBox], scores: &[f32], iou_threshold: f32, max_keep: usize) -> Vec<usize> {
    let n = boxes.len().min(scores.len());
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
    let mut keep: Vec<usize> = Vec::new();
    let mut suppressed = vec![false; n];
    for (pos, &i) in order.iter().enumerate() {
        if keep.len() >= max_keep {
            break;
        }
        if suppressed[i] {
            continue;
        }
        keep.push(i);
        let bi = &boxes[i];
        for &j in &order[pos + 1..] {
            if !suppressed[j] && iou(bi, &boxes[j]) > iou_threshold {
                suppressed[j] = true;
            }
        }
    }
    keep
}

/// Boxes from a (N, 4) float tensor of corners.
pub fn boxes_from_tensor(t: &Tensor) -> Result<Vec<BBox>, ModelError> {
    let flat: Vec<f32> = Vec::<f32>::try_from(t.f_to_kind(tch::Kind::Float)?.f_contiguous()?.f_view([-1])?)?;
    Ok(flat.chunks_exact(4).map(|c| BBox::new(c[0], c[1], c[2], c[3])).collect())
}

/// A (N, 4) float tensor of corners.
pub fn boxes_to_tensor(boxes: &[BBox]) -> Result<Tensor, ModelError> {
    let flat: Vec<f32> = boxes.iter().flat_map(|b| b.as_array()).collect();
    Ok(Tensor::from_slice(&flat).f_view([boxes.len() as i64, 4])?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_of_known_boxes() {
        let a = BBox::new(0.0, 0.0, 10.0, 10.0);
        let b = BBox::new(5.0, 0.0, 15.0, 10.0);
        assert!((iou(&a, &b) - 50.0 / 150.0).abs() < 1e-6);
        assert_eq!(iou(&a, &BBox::new(20.0, 20.0, 30.0, 30.0)), 0.0);
        assert!((iou(&a, &a) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn validate_rejects_nan_and_inverted() {
        assert!(BBox::new(f32::NAN, 0.0, 1.0, 1.0).validate().is_err());
        assert!(BBox::new(5.0, 0.0, 1.0, 1.0).validate().is_err());
        assert!(BBox::new(0.0, 0.0, 1.0, 1.0).validate().is_ok());
    }
}
