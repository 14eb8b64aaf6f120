//! Convolutional anchors: k boxes (sizes x aspect ratios) centred on every feature-map cell.

use crate::boxes::BBox;

/// The k anchor shapes (width, height) for sizes x aspects; aspect is height / width and a
/// shape keeps the area size^2.
pub fn anchor_shapes(sizes: &[f32], aspects: &[f32]) -> Vec<(f32, f32)> {
    let mut shapes = Vec::with_capacity(sizes.len() * aspects.len());
    for &s in sizes {
        for &a in aspects {
            let r = a.sqrt();
            shapes.push((s / r, s * r));
        }
    }
    shapes
}

/// Anchors for a `feat_h` x `feat_w` map at `stride` pixels per cell, in the order
/// (row, column, shape): index = (y * feat_w + x) * k + shape, matching the head's layout.
pub fn generate(feat_h: i64, feat_w: i64, stride: f32, sizes: &[f32], aspects: &[f32]) -> Vec<BBox> {
    let shapes = anchor_shapes(sizes, aspects);
    let mut out = Vec::with_capacity((feat_h * feat_w) as usize * shapes.len());
    for y in 0..feat_h {
        let cy = (y as f32 + 0.5) * stride;
        for x in 0..feat_w {
            let cx = (x as f32 + 0.5) * stride;
            for &(w, h) in &shapes {
                out.push(BBox::new(cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h));
            }
        }
    }
    out
}
