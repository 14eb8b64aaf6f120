//! The Faster R-CNN box coding (center offsets and log-scale
//! deltas relative to an anchor or proposal) and greedy non-maximum suppression.

use tch::Tensor;

use crate::error::ModelError;

/// Largest log-scale delta accepted when decoding, so a wild regression cannot overflow `exp`.
pub const MAX_LOG_DELTA: f32 = 4.135_166_6; // ln(1000 / 16)

pub use hri_protocol::BBox;

/// Rejects non-finite or out-of-range coordinates and inverted corners.
pub fn check(b: &BBox) -> Result<(), ModelError> {
    hri_protocol::Validate::validate(b).map_err(|e| ModelError::InvalidBox(format!("{e} in {:?}", b.as_array())))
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
            if !suppressed[j] && bi.iou(&boxes[j]) > iou_threshold {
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
    fn check_rejects_nan_and_inverted() {
        assert!(check(&BBox::new(f32::NAN, 0.0, 1.0, 1.0)).is_err());
        assert!(check(&BBox::new(5.0, 0.0, 1.0, 1.0)).is_err());
        assert!(check(&BBox::new(0.0, 0.0, 1.0, 1.0)).is_ok());
    }
}
