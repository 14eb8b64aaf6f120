//! fc7 features of teaching crops. Crops are pasted at their own scale (times `crop_scale`)
//! into mosaics of the network's input size, several per mosaic, and each crop's box is
//! sampled from the mosaic's feature map: the same scale and the same sampling path as an
//! object in a frame, at one trunk pass per mosaic instead of one per crop.

use hri_models::{BBox, Detector, RgbImage};
use tch::Kind;

use crate::error::LearnerError;
use crate::fsio::Features;

/// Grey of the mosaic between crops.
pub const MOSAIC_FILL: [u8; 3] = [118, 118, 118];
/// Pixels between crops and around the mosaic's edge.
pub const MOSAIC_PAD: u32 = 8;

/// Bilinear resize of an RGB image to `w` x `h`.
pub fn resize(img: &RgbImage, w: u32, h: u32) -> RgbImage {
    let (w, h) = (w.max(1), h.max(1));
    if img.width == w && img.height == h {
        return img.clone();
    }
    let mut out = RgbImage::filled(w, h, [0, 0, 0]);
    let sx = img.width as f32 / w as f32;
    let sy = img.height as f32 / h as f32;
    let px = |x: u32, y: u32, c: usize| img.data[(y as usize * img.width as usize + x as usize) * 3 + c] as f32;
    for y in 0..h {
        let fy = ((y as f32 + 0.5) * sy - 0.5).clamp(0.0, (img.height - 1) as f32);
        let (y0, ty) = (fy.floor() as u32, fy.fract());
        let y1 = (y0 + 1).min(img.height - 1);
        for x in 0..w {
            let fx = ((x as f32 + 0.5) * sx - 0.5).clamp(0.0, (img.width - 1) as f32);
            let (x0, tx) = (fx.floor() as u32, fx.fract());
            let x1 = (x0 + 1).min(img.width - 1);
            let mut rgb = [0u8; 3];
            for (c, v) in rgb.iter_mut().enumerate() {
                let a = px(x0, y0, c) * (1.0 - tx) + px(x1, y0, c) * tx;
                let b = px(x0, y1, c) * (1.0 - tx) + px(x1, y1, c) * tx;
                *v = (a * (1.0 - ty) + b * ty).round().clamp(0.0, 255.0) as u8;
            }
            out.put(x, y, rgb);
        }
    }
    out
}

/// One mosaic and the boxes of the crops placed in it (in the order given).
#[derive(Debug, Clone)]
pub struct Mosaic {
    pub image: RgbImage,
    pub boxes: Vec<BBox>,
    /// Index of each placed crop in the input.
    pub crops: Vec<usize>,
}

/// Shelf-packs `crops`, scaled by `scale` (and shrunk to fit when too large), into square
/// mosaics of side `side`.
pub fn mosaics(crops: &[RgbImage], side: u32, scale: f32) -> Vec<Mosaic> {
    let room = side.saturating_sub(2 * MOSAIC_PAD).max(1);
    let mut out: Vec<Mosaic> = Vec::new();
    let mut cur: Option<Mosaic> = None;
    let (mut x, mut y, mut shelf) = (MOSAIC_PAD, MOSAIC_PAD, 0u32);
    for (i, c) in crops.iter().enumerate() {
        let mut w = (c.width as f32 * scale).round().max(1.0);
        let mut h = (c.height as f32 * scale).round().max(1.0);
        let fit = (room as f32 / w).min(room as f32 / h).min(1.0);
        w = (w * fit).floor().max(1.0);
        h = (h * fit).floor().max(1.0);
        let (w, h) = (w as u32, h as u32);
        if x + w + MOSAIC_PAD > side {
            x = MOSAIC_PAD;
            y += shelf + MOSAIC_PAD;
            shelf = 0;
        }
        if cur.is_none() || y + h + MOSAIC_PAD > side {
            if let Some(m) = cur.take() {
                out.push(m);
            }
            cur = Some(Mosaic { image: RgbImage::filled(side, side, MOSAIC_FILL), boxes: vec![], crops: vec![] });
            (x, y, shelf) = (MOSAIC_PAD, MOSAIC_PAD, 0);
        }
        let r = resize(c, w, h);
        if let Some(m) = cur.as_mut() {
            for yy in 0..h {
                for xx in 0..w {
                    let k = (yy as usize * w as usize + xx as usize) * 3;
                    m.image.put(x + xx, y + yy, [r.data[k], r.data[k + 1], r.data[k + 2]]);
                }
            }
            m.boxes.push(BBox::new(x as f32, y as f32, (x + w) as f32, (y + h) as f32));
            m.crops.push(i);
        }
        x += w + MOSAIC_PAD;
        shelf = shelf.max(h);
    }
    if let Some(m) = cur {
        out.push(m);
    }
    out
}

/// Row-major (N, D) f32 values of a feature tensor.
pub fn tensor_rows(t: &tch::Tensor) -> Result<Features, LearnerError> {
    let size = t.size();
    let dim = *size.last().unwrap_or(&0) as usize;
    let v = Vec::<f32>::try_from(t.f_to_device(tch::Device::Cpu)?.f_to_kind(Kind::Float)?.f_contiguous()?.f_reshape([-1])?)?;
    let f = Features::from_vec(dim.max(1), v)?;
    if f.data.iter().any(|x| !x.is_finite()) {
        return Err(LearnerError::rejected("features are not finite"));
    }
    Ok(f)
}

/// fc7 features of every crop, in input order.
pub fn crop_features(det: &Detector, crops: &[RgbImage], scale: f32) -> Result<Features, LearnerError> {
    let side = det.net().cfg.image_size as u32;
    let dim = det.feature_dim();
    let mut rows: Vec<Option<Vec<f32>>> = vec![None; crops.len()];
    for m in mosaics(crops, side, scale) {
        let f = tensor_rows(&det.features(&m.image, &m.boxes)?)?;
        for (k, &ci) in m.crops.iter().enumerate() {
            rows[ci] = Some(f.row(k).to_vec());
        }
    }
    let mut out = Features::new(dim);
    for r in rows {
        out.push(&r.ok_or_else(|| LearnerError::rejected("a crop was not placed"))?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mosaics_place_every_crop_inside_without_overlap() {
        let crops: Vec<RgbImage> = (0..30).map(|i| RgbImage::filled(40 + i, 60 - i, [i as u8, 0, 0])).collect();
        let ms = mosaics(&crops, 200, 1.0);
        let mut placed: Vec<usize> = ms.iter().flat_map(|m| m.crops.clone()).collect();
        placed.sort();
        assert_eq!(placed, (0..30).collect::<Vec<_>>());
        for m in &ms {
            for (a, b) in m.boxes.iter().enumerate() {
                assert!(b.x1 >= 0.0 && b.y1 >= 0.0 && b.x2 <= 200.0 && b.y2 <= 200.0);
                for c in &m.boxes[a + 1..] {
                    let overlap = b.x1 < c.x2 && c.x1 < b.x2 && b.y1 < c.y2 && c.y1 < b.y2;
                    assert!(!overlap, "{b:?} overlaps {c:?}");
                }
            }
        }
        let big = mosaics(&[RgbImage::filled(500, 100, [1, 2, 3])], 200, 1.0);
        assert_eq!(big.len(), 1);
        assert!(big[0].boxes[0].x2 <= 200.0 - MOSAIC_PAD as f32);
    }

    #[test]
    fn resize_keeps_flat_colour() {
        let r = resize(&RgbImage::filled(7, 5, [10, 20, 30]), 13, 3);
        assert_eq!((r.width, r.height), (13, 3));
        assert!(r.data.chunks(3).all(|p| p == [10, 20, 30]));
    }
}
