//! fc7 features of teaching crops. Crops are pasted at their own scale (times `crop_scale`,
//! times each augmentation scale, and mirrored) into mosaics of the network's input size,
//! several per mosaic, and the object's box inside each crop is sampled from the mosaic's
//! feature map: the same sampling path as an object in a frame, with the crop's own context
//! around the box, at one trunk pass per mosaic instead of one per crop.

use hri_models::{BBox, Detector, RgbImage};
use hri_vision::image::resize_rgb;
use serde::{Deserialize, Serialize};
use tch::Kind;

use crate::error::LearnerError;
use crate::fsio::Features;

/// Grey of the mosaic between crops.
pub const MOSAIC_FILL: [u8; 3] = [118, 118, 118];
/// Pixels between crops and around the mosaic's edge.
pub const MOSAIC_PAD: u32 = 8;

/// A teaching crop: its pixels and the object's box inside it (crop pixels).
#[derive(Debug, Clone)]
pub struct TeachCrop {
    pub image: RgbImage,
    pub object: BBox,
}

impl TeachCrop {
    /// A crop the object fills.
    pub fn whole(image: RgbImage) -> Self {
        let object = BBox::new(0.0, 0.0, image.width as f32, image.height as f32);
        TeachCrop { image, object }
    }

    /// The crop mirrored left to right (box too).
    pub fn mirrored(&self) -> Self {
        let (w, h) = (self.image.width as usize, self.image.height as usize);
        let mut data = Vec::with_capacity(self.image.data.len());
        for y in 0..h {
            for x in (0..w).rev() {
                let k = (y * w + x) * 3;
                data.extend_from_slice(&self.image.data[k..k + 3]);
            }
        }
        let o = &self.object;
        let wf = w as f32;
        TeachCrop { image: RgbImage { width: self.image.width, height: self.image.height, data }, object: BBox::new(wf - o.x2, o.y1, wf - o.x1, o.y2) }
    }
}

/// The crop with its object box, each half of it and its centre (60%): a negative object's
/// parts are negatives too (the detector scores boxes on parts of objects as well).
pub fn parts(c: &TeachCrop) -> Vec<TeachCrop> {
    let o = c.object;
    let (cx, cy) = ((o.x1 + o.x2) / 2.0, (o.y1 + o.y2) / 2.0);
    let (w, h) = (o.x2 - o.x1, o.y2 - o.y1);
    [
        o,
        BBox::new(o.x1, o.y1, cx, o.y2),
        BBox::new(cx, o.y1, o.x2, o.y2),
        BBox::new(o.x1, o.y1, o.x2, cy),
        BBox::new(o.x1, cy, o.x2, o.y2),
        BBox::new(cx - 0.3 * w, cy - 0.3 * h, cx + 0.3 * w, cy + 0.3 * h),
    ]
    .into_iter()
    .filter(|b| b.x2 - b.x1 >= 1.0 && b.y2 - b.y1 >= 1.0)
    .map(|object| TeachCrop { image: c.image.clone(), object })
    .collect()
}

/// How each teaching crop is shown to the trunk: at every scale in `scales` (times
/// `crop_scale`) and, with `mirror`, mirrored too, so one helix covers the object sizes and
/// orientations seen at detection time. Every augmented copy is one positive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Augment {
    pub scales: Vec<f32>,
    pub mirror: bool,
    /// With background scenes given: crops are pasted into a `scene_cells` x `scene_cells`
    /// grid of cells over a scene, one per cell at a seeded spot, so each is seen with clutter
    /// around it as objects in frames are (0: shelf-packed on grey, no scene).
    pub scene_cells: u32,
}

impl Default for Augment {
    fn default() -> Self {
        Augment { scales: vec![3.0, 1.0, 0.6], mirror: false, scene_cells: 0 }
    }
}

impl Augment {
    /// No augmentation: each crop once at `crop_scale`.
    pub fn none() -> Self {
        Augment { scales: vec![1.0], mirror: false, scene_cells: 0 }
    }

    /// Copies per crop.
    pub fn copies(&self) -> usize {
        self.scales.len() * if self.mirror { 2 } else { 1 }
    }
}

/// Bilinear resize of an RGB image to `w` x `h` (`hri_vision::image::resize_rgb`).
pub fn resize(img: &RgbImage, w: u32, h: u32) -> RgbImage {
    let (w, h) = (w.max(1), h.max(1));
    if img.width == w && img.height == h {
        return img.clone();
    }
    match resize_rgb(&img.data, img.width as usize, img.height as usize, w as usize, h as usize) {
        Some(data) => RgbImage { width: w, height: h, data },
        None => RgbImage::filled(w, h, [0, 0, 0]),
    }
}

/// One mosaic and the object boxes of the crops placed in it (in the order given).
#[derive(Debug, Clone)]
pub struct Mosaic {
    pub image: RgbImage,
    pub boxes: Vec<BBox>,
    /// Index of each placed crop in the input.
    pub crops: Vec<usize>,
}

/// The size of `c` scaled by `scale`, shrunk (aspect kept) to fit a `room` x `room` square.
fn fitted(c: &RgbImage, scale: f32, room: u32) -> (u32, u32) {
    let w = (c.width as f32 * scale).round().max(1.0);
    let h = (c.height as f32 * scale).round().max(1.0);
    let fit = (room as f32 / w).min(room as f32 / h).min(1.0);
    ((w * fit).floor().max(1.0) as u32, (h * fit).floor().max(1.0) as u32)
}

/// Shelf-packs `crops`, scaled by `scale` (and shrunk to fit when too large), into square
/// mosaics of side `side`; each box is the crop's object box where the crop landed.
pub fn mosaics(crops: &[TeachCrop], side: u32, scale: f32) -> Vec<Mosaic> {
    let room = side.saturating_sub(2 * MOSAIC_PAD).max(1);
    let mut out: Vec<Mosaic> = Vec::new();
    let mut cur: Option<Mosaic> = None;
    let (mut x, mut y, mut shelf) = (MOSAIC_PAD, MOSAIC_PAD, 0u32);
    for (i, tc) in crops.iter().enumerate() {
        let (w, h) = fitted(&tc.image, scale, room);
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
        if let Some(m) = cur.as_mut() {
            paste(m, i, tc, x, y, w, h);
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

/// fc7 features of every crop, in input order: shelf-packed on grey, or pasted into scenes
/// (`cells` x `cells` per scene, scenes taken in turn from `backgrounds`) when both are given.
pub fn crop_features(det: &Detector, crops: &[TeachCrop], scale: f32, backgrounds: &[RgbImage], cells: u32) -> Result<Features, LearnerError> {
    let side = det.net().cfg.image_size as u32;
    let dim = det.feature_dim();
    let mut rows: Vec<Option<Vec<f32>>> = vec![None; crops.len()];
    let ms = if backgrounds.is_empty() || cells == 0 { mosaics(crops, side, scale) } else { scene_mosaics(crops, side, scale, backgrounds, cells) };
    for m in ms {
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

/// fc7 features of every augmented copy of every crop ([`Augment::copies`] rows per crop,
/// scale-major: all crops at the first scale, then their mirrors, then the next scale).
/// `backgrounds` are the scenes of [`Augment::scene_cells`] (none: grey mosaics).
pub fn augmented_features(det: &Detector, crops: &[TeachCrop], scale: f32, aug: &Augment, backgrounds: &[RgbImage]) -> Result<Features, LearnerError> {
    let mirrored: Vec<TeachCrop> = if aug.mirror { crops.iter().map(TeachCrop::mirrored).collect() } else { vec![] };
    let mut out = Features::new(det.feature_dim());
    for (k, &s) in aug.scales.iter().enumerate() {
        // Each scale starts at another scene, so copies of one crop get different surroundings.
        let bg = rotate(backgrounds, 2 * k);
        out.extend(&crop_features(det, crops, scale * s, &bg, aug.scene_cells)?);
        if aug.mirror {
            out.extend(&crop_features(det, &mirrored, scale * s, &rotate(backgrounds, 2 * k + 1), aug.scene_cells)?);
        }
    }
    Ok(out)
}

fn rotate(v: &[RgbImage], k: usize) -> Vec<RgbImage> {
    if v.is_empty() {
        return vec![];
    }
    let k = k % v.len();
    v[k..].iter().chain(&v[..k]).cloned().collect()
}

/// One crop per cell of a `cells` x `cells` grid over each scene (resized to `side`), each
/// scaled by `scale` (shrunk to fit its cell) at a spot in the cell seeded by its index.
pub fn scene_mosaics(crops: &[TeachCrop], side: u32, scale: f32, backgrounds: &[RgbImage], cells: u32) -> Vec<Mosaic> {
    let cells = cells.max(1);
    let cell = (side / cells).max(1);
    let per = (cells * cells) as usize;
    let mut out = Vec::new();
    for (mi, chunk) in crops.chunks(per).enumerate() {
        let bg = &backgrounds[mi % backgrounds.len().max(1)];
        let mut m = Mosaic { image: resize(bg, side, side), boxes: vec![], crops: vec![] };
        for (k, tc) in chunk.iter().enumerate() {
            let i = mi * per + k;
            let (w, h) = fitted(&tc.image, scale, cell);
            // A spot in the cell from a hash of the crop's index (no RNG state to carry).
            let hash = (i as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let (fx, fy) = ((hash >> 40) as f32 / (1u64 << 24) as f32, ((hash >> 16) & 0xFF_FFFF) as f32 / (1u64 << 24) as f32);
            let (cx, cy) = ((k as u32 % cells) * cell, (k as u32 / cells) * cell);
            let x = cx + ((cell - w) as f32 * fx) as u32;
            let y = cy + ((cell - h) as f32 * fy) as u32;
            paste(&mut m, i, tc, x, y, w, h);
        }
        out.push(m);
    }
    out
}

fn paste(m: &mut Mosaic, i: usize, tc: &TeachCrop, x: u32, y: u32, w: u32, h: u32) {
    let c = &tc.image;
    let r = resize(c, w, h);
    for yy in 0..h {
        for xx in 0..w {
            let k = (yy as usize * w as usize + xx as usize) * 3;
            m.image.put(x + xx, y + yy, [r.data[k], r.data[k + 1], r.data[k + 2]]);
        }
    }
    let (fx, fy) = (w as f32 / c.width.max(1) as f32, h as f32 / c.height.max(1) as f32);
    let o = &tc.object;
    let clip = |v: f32, hi: u32| v.clamp(0.0, hi as f32);
    m.boxes.push(BBox::new(
        x as f32 + clip(o.x1 * fx, w),
        y as f32 + clip(o.y1 * fy, h),
        x as f32 + clip(o.x2 * fx, w).max(clip(o.x1 * fx, w) + 1.0),
        y as f32 + clip(o.y2 * fy, h).max(clip(o.y1 * fy, h) + 1.0),
    ));
    m.crops.push(i);
}

/// A crop the way the detector's collection cuts one ([`hri_vision::context_crop`]), with the
/// box mapped into it; `None` when the cut is at most `min` pixels a side or the box misses it.
pub fn context_crop(img: &RgbImage, b: &BBox, context: f32, size: u32, min: u32) -> Option<TeachCrop> {
    let c = hri_vision::context_crop(&img.data, img.width, img.height, &b.to_f64(), f64::from(context), size)?;
    if c.region.width() <= f64::from(min) || c.region.height() <= f64::from(min) {
        return None;
    }
    Some(TeachCrop { image: RgbImage { width: c.width, height: c.height, data: c.rgb }, object: c.object? })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mosaics_place_every_crop_inside_without_overlap() {
        let crops: Vec<TeachCrop> = (0..30).map(|i| TeachCrop::whole(RgbImage::filled(40 + i, 60 - i, [i as u8, 0, 0]))).collect();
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
        let big = mosaics(&[TeachCrop::whole(RgbImage::filled(500, 100, [1, 2, 3]))], 200, 1.0);
        assert_eq!(big.len(), 1);
        assert!(big[0].boxes[0].x2 <= 200.0 - MOSAIC_PAD as f32);
    }

    #[test]
    fn resize_keeps_flat_colour() {
        let r = resize(&RgbImage::filled(7, 5, [10, 20, 30]), 13, 3);
        assert_eq!((r.width, r.height), (13, 3));
        assert!(r.data.chunks(3).all(|p| p == [10, 20, 30]));
    }

    #[test]
    fn object_boxes_follow_the_crop_into_the_mosaic_and_the_mirror() {
        let c = TeachCrop { image: RgbImage::filled(100, 50, [9, 9, 9]), object: BBox::new(10.0, 5.0, 30.0, 45.0) };
        let m = &mosaics(std::slice::from_ref(&c), 200, 0.5)[0];
        let b = m.boxes[0];
        let p = MOSAIC_PAD as f32;
        assert_eq!((b.x1, b.y1, b.x2, b.y2), (p + 5.0, p + 2.5, p + 15.0, p + 22.5));
        let r = c.mirrored();
        assert_eq!((r.object.x1, r.object.x2, r.object.y1), (70.0, 90.0, 5.0));
        assert_eq!(r.mirrored().image.data, c.image.data);
    }

    #[test]
    fn context_crops_keep_the_object_box_and_the_context() {
        let img = RgbImage::filled(200, 100, [50, 60, 70]);
        let c = context_crop(&img, &BBox::new(40.0, 30.0, 80.0, 50.0), 0.5, 60, 4).expect("crop");
        assert_eq!((c.image.width, c.image.height), (60, 60));
        // Square of side 60 around (60, 40): x 30..90, y 10..70; the box is 10..50 x 20..40 in it.
        assert_eq!((c.object.x1, c.object.y1, c.object.x2, c.object.y2), (10.0, 20.0, 50.0, 40.0));
        assert!(context_crop(&img, &BBox::new(-50.0, 0.0, -40.0, 5.0), 0.1, 60, 4).is_none());
    }
}

/// `n` crops of a square of colour `rgb` on grey, each shifted a pixel: a lesson without a
/// camera, for benchmarks and bus tests around the learner.
pub fn square_lesson(rgb: [u8; 3], n: usize) -> Vec<hri_protocol::ImageCrop> {
    (0..n)
        .map(|i| {
            let mut img = RgbImage::filled(64, 64, [128, 128, 128]);
            img.fill_rect(12 + (i % 16) as u32, 16, 32, 32, rgb);
            let bbox = hri_protocol::BBox::from_xywh(0.0, 0.0, 64.0, 64.0);
            hri_protocol::ImageCrop { width: 64, height: 64, rgb: img.data, frame_id: i as u64, bbox, object: None }
        })
        .collect()
}
