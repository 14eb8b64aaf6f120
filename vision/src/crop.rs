//! The crops every path cuts: a frame scaled to fit the teach request ([`crop`]) and the
//! context crop a teaching crop is made of ([`context_crop`]), which the detector's collection
//! and the learner's negative bank both call so their pixels cannot drift apart.

use hri_protocol::{BBox, CameraFrame, ImageCrop, MAX_CROP_SIDE};

use crate::image::resize_rgb;

/// Changes whenever [`context_crop`] cuts other pixels, so that caches of features computed
/// from its crops (the learner's negative bank) are rebuilt.
pub const CONTEXT_CROP_VERSION: u32 = 2;

/// Cuts `rect` out of `frame` and scales it to fit `MAX_CROP_SIDE` (nearest pixel), for the
/// teach request; `None` when the box misses the image.
pub fn crop(frame: &CameraFrame, rect: &BBox<f64>) -> Option<ImageCrop> {
    let k = frame.intrinsics;
    if frame.rgb.len() != k.pixels() * 3 {
        return None;
    }
    let r = rect.clip(f64::from(k.width), f64::from(k.height));
    let (xs, ys) = r.pixel_ranges();
    if xs.is_empty() || ys.is_empty() {
        return None;
    }
    let (cw, ch) = (xs.len(), ys.len());
    let s = (f64::from(MAX_CROP_SIDE) / cw.max(ch) as f64).min(1.0);
    let (ow, oh) = (((cw as f64 * s).round() as usize).max(1), ((ch as f64 * s).round() as usize).max(1));
    let mut rgb = Vec::with_capacity(ow * oh * 3);
    let w = k.width as usize;
    for j in 0..oh {
        let y = ys.start + ((j as f64 + 0.5) / s) as usize;
        for i in 0..ow {
            let x = xs.start + ((i as f64 + 0.5) / s) as usize;
            let o = (y.min(ys.end - 1) * w + x.min(xs.end - 1)) * 3;
            rgb.extend_from_slice(&frame.rgb[o..o + 3]);
        }
    }
    Some(ImageCrop { width: ow as u32, height: oh as u32, rgb, frame_id: frame.frame_id, bbox: r.to_f32(), object: None })
}

/// A context crop: RGB pixels, the image region they were cut from, and the object's box in
/// the crop's pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct ContextCrop {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
    /// The pixels cut, in image pixels (whole pixels, clipped to the image).
    pub region: BBox<f64>,
    /// `rect` in the crop's pixels, clipped to it; `None` when less than a pixel is left.
    pub object: Option<BBox>,
}

/// `rect` squared about its centre and grown by `context` of its side, cut out of the
/// `width` x `height` RGB image (clipped to it, the pixels whose centres fall inside), then
/// resized bilinearly so that its longer side is `size` (a crop clipped by the image keeps its
/// aspect). `None` for a box that is not finite, is empty, or misses the image.
pub fn context_crop(rgb: &[u8], width: u32, height: u32, rect: &BBox<f64>, context: f64, size: u32) -> Option<ContextCrop> {
    let (iw, ih) = (width as usize, height as usize);
    if !rect.is_finite() || rect.area() <= 0.0 || !context.is_finite() || size == 0 || rgb.len() != iw * ih * 3 {
        return None;
    }
    let (cx, cy) = rect.center();
    let side = rect.width().max(rect.height()) * (1.0 + context.max(0.0));
    let (xs, ys) = BBox::from_center(cx, cy, side, side).clip(f64::from(width), f64::from(height)).pixel_ranges();
    if xs.is_empty() || ys.is_empty() {
        return None;
    }
    let (cw, ch) = (xs.len(), ys.len());
    let mut cut = Vec::with_capacity(cw * ch * 3);
    for y in ys.clone() {
        let row = (y * iw + xs.start) * 3;
        cut.extend_from_slice(&rgb[row..row + cw * 3]);
    }
    let (w, h) = fit_side(cw as u32, ch as u32, size);
    let rgb = resize_rgb(&cut, cw, ch, w as usize, h as usize)?;
    let region = BBox::new(xs.start as f64, ys.start as f64, xs.end as f64, ys.end as f64);
    let object = object_in_crop(rect, &region, w, h);
    Some(ContextCrop { width: w, height: h, rgb, region, object })
}

/// `w` x `h` scaled so that the longer side is `size`, each side at least 1.
pub fn fit_side(w: u32, h: u32, size: u32) -> (u32, u32) {
    let s = f64::from(size) / f64::from(w.max(h).max(1));
    (((f64::from(w) * s).round() as u32).clamp(1, size), ((f64::from(h) * s).round() as u32).clamp(1, size))
}

/// `rect` (image pixels) in the pixels of a `w` x `h` crop of the image region `region`,
/// clipped to the crop; `None` when less than a pixel is left.
pub fn object_in_crop(rect: &BBox<f64>, region: &BBox<f64>, w: u32, h: u32) -> Option<BBox> {
    if region.width() <= 0.0 || region.height() <= 0.0 {
        return None;
    }
    let (sw, sh) = (f64::from(w), f64::from(h));
    let o = BBox::new(rect.x1 - region.x1, rect.y1 - region.y1, rect.x2 - region.x1, rect.y2 - region.y1)
        .scale(sw / region.width(), sh / region.height())
        .clip(sw, sh);
    (o.width() >= 1.0 && o.height() >= 1.0).then_some(o.to_f32())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `w` x `h` image whose pixel (x, y) is (x, y, 7).
    fn ramp(w: u32, h: u32) -> Vec<u8> {
        (0..h).flat_map(|y| (0..w).flat_map(move |x| [x as u8, y as u8, 7])).collect()
    }

    #[test]
    fn context_crop_cuts_the_squared_box_and_maps_it_in() {
        let img = ramp(100, 80);
        let c = context_crop(&img, 100, 80, &BBox::new(40.0, 30.0, 60.0, 40.0), 0.5, 30).expect("crop");
        // A 20 px box grown to 30 px, about (50, 35): pixels 35..65 x 20..50, at full size.
        assert_eq!(c.region, BBox::new(35.0, 20.0, 65.0, 50.0));
        assert_eq!((c.width, c.height), (30, 30));
        assert_eq!(&c.rgb[..3], &[35, 20, 7]);
        assert_eq!(c.object, Some(BBox::new(5.0, 10.0, 25.0, 20.0)));
    }

    #[test]
    fn context_crop_clipped_by_the_image_keeps_its_aspect() {
        let img = ramp(100, 80);
        let c = context_crop(&img, 100, 80, &BBox::new(0.0, 10.0, 20.0, 30.0), 1.0, 20).expect("crop");
        assert_eq!(c.region, BBox::new(0.0, 0.0, 30.0, 40.0));
        assert_eq!((c.width, c.height), (15, 20));
        let o = c.object.expect("object");
        assert_eq!((o.x1, o.y1, o.x2, o.y2), (0.0, 5.0, 10.0, 15.0));
    }

    #[test]
    fn context_crop_refuses_what_it_cannot_cut() {
        let img = ramp(100, 80);
        assert!(context_crop(&img, 100, 80, &BBox::new(200.0, 10.0, 220.0, 30.0), 0.5, 20).is_none(), "off the image");
        assert!(context_crop(&img, 100, 80, &BBox::new(f64::NAN, 10.0, 20.0, 30.0), 0.5, 20).is_none(), "NaN");
        assert!(context_crop(&img, 100, 80, &BBox::new(10.0, 10.0, 10.0, 30.0), 0.5, 20).is_none(), "empty");
        assert!(context_crop(&img[..30], 100, 80, &BBox::new(10.0, 10.0, 20.0, 30.0), 0.5, 20).is_none(), "short buffer");
    }
}
