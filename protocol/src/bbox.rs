//! The one box type of the workspace: an axis-aligned image box by its corners, `f32` on the
//! wire and in the networks, `f64` in vision's tracker math; COCO's `[x, y, w, h]` only at the
//! edges (files, results).

use nalgebra::RealField;
use serde::{Deserialize, Serialize};

use crate::validate::{check_range, Validate, ValidationError};

/// An axis-aligned box in pixels: corners (x1, y1) top-left and (x2, y2) bottom-right, the
/// half-open `[x1, x2) x [y1, y2)`. Sizes are floored at 0, so an inverted box is empty.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BBox<T = f32> {
    pub x1: T,
    pub y1: T,
    pub x2: T,
    pub y2: T,
}

fn half<T: RealField + Copy>() -> T {
    nalgebra::convert(0.5)
}

impl<T: RealField + Copy> BBox<T> {
    pub fn new(x1: T, y1: T, x2: T, y2: T) -> Self {
        BBox { x1, y1, x2, y2 }
    }

    /// From COCO's `[x, y, width, height]`.
    pub fn from_xywh(x: T, y: T, w: T, h: T) -> Self {
        BBox { x1: x, y1: y, x2: x + w, y2: y + h }
    }

    /// As COCO's `[x, y, width, height]`.
    pub fn to_xywh(&self) -> [T; 4] {
        [self.x1, self.y1, self.width(), self.height()]
    }

    /// The box of size `w` x `h` centred on (`cx`, `cy`).
    pub fn from_center(cx: T, cy: T, w: T, h: T) -> Self {
        let (hw, hh) = (w * half(), h * half());
        BBox { x1: cx - hw, y1: cy - hh, x2: cx + hw, y2: cy + hh }
    }

    pub fn width(&self) -> T {
        (self.x2 - self.x1).max(T::zero())
    }

    pub fn height(&self) -> T {
        (self.y2 - self.y1).max(T::zero())
    }

    pub fn area(&self) -> T {
        self.width() * self.height()
    }

    pub fn center(&self) -> (T, T) {
        ((self.x1 + self.x2) * half(), (self.y1 + self.y2) * half())
    }

    pub fn as_array(&self) -> [T; 4] {
        [self.x1, self.y1, self.x2, self.y2]
    }

    pub fn is_finite(&self) -> bool {
        self.as_array().iter().all(|v| v.is_finite())
    }

    /// The overlap with `o`; a zero-size box (never an inverted one) when they do not overlap.
    pub fn intersect(&self, o: &Self) -> Self {
        let (x1, y1) = (self.x1.max(o.x1), self.y1.max(o.y1));
        BBox { x1, y1, x2: self.x2.min(o.x2).max(x1), y2: self.y2.min(o.y2).max(y1) }
    }

    /// Area of the overlap with `o` (0 when they do not overlap).
    pub fn intersection(&self, o: &Self) -> T {
        self.intersect(o).area()
    }

    /// Intersection over union (0 for two empty boxes).
    pub fn iou(&self, o: &Self) -> T {
        let i = self.intersection(o);
        let u = self.area() + o.area() - i;
        if u > T::zero() {
            i / u
        } else {
            T::zero()
        }
    }

    /// Share of this box's area that lies inside `o` (0 for an empty box).
    pub fn share_inside(&self, o: &Self) -> T {
        let a = self.area();
        if a > T::zero() {
            self.intersection(o) / a
        } else {
            T::zero()
        }
    }

    /// Each corner clamped to `[0, width] x [0, height]`.
    pub fn clip(&self, width: T, height: T) -> Self {
        let (z, w, h) = (T::zero(), width, height);
        BBox { x1: self.x1.clamp(z, w), y1: self.y1.clamp(z, h), x2: self.x2.clamp(z, w), y2: self.y2.clamp(z, h) }
    }

    /// Scaled by `sx` horizontally and `sy` vertically about the image origin (image resizing).
    pub fn scale(&self, sx: T, sy: T) -> Self {
        BBox { x1: self.x1 * sx, y1: self.y1 * sy, x2: self.x2 * sx, y2: self.y2 * sy }
    }

    /// The box with the same centre and its sides scaled by `frac`.
    pub fn scaled(&self, frac: T) -> Self {
        let (cx, cy) = self.center();
        BBox::from_center(cx, cy, self.width() * frac, self.height() * frac)
    }
}

impl BBox<f32> {
    pub fn to_f64(&self) -> BBox<f64> {
        BBox { x1: f64::from(self.x1), y1: f64::from(self.y1), x2: f64::from(self.x2), y2: f64::from(self.y2) }
    }
}

impl BBox<f64> {
    pub fn to_f32(&self) -> BBox<f32> {
        BBox { x1: self.x1 as f32, y1: self.y1 as f32, x2: self.x2 as f32, y2: self.y2 as f32 }
    }

    /// Integer pixel ranges `(x1..x2, y1..y2)` whose centres lie inside the box.
    pub fn pixel_ranges(&self) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        let lo = |v: f64| (v - 0.5).ceil().max(0.0) as usize;
        let hi = |v: f64| ((v - 0.5).floor() + 1.0).max(0.0) as usize;
        (lo(self.x1)..hi(self.x2), lo(self.y1)..hi(self.y2))
    }
}

impl Validate for BBox<f32> {
    fn validate(&self) -> Result<(), ValidationError> {
        for (f, v) in [("x1", self.x1), ("y1", self.y1), ("x2", self.x2), ("y2", self.y2)] {
            check_range(f, f64::from(v), -1e4, 1e4)?;
        }
        if self.x2 < self.x1 || self.y2 < self.y1 {
            return Err(ValidationError::new("x2", "inverted corners"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_and_overlap_of_known_boxes() {
        let a = BBox::new(0.0f32, 0.0, 10.0, 10.0);
        let b = BBox::new(5.0, 0.0, 15.0, 10.0);
        assert!((a.iou(&b) - 50.0 / 150.0).abs() < 1e-6);
        assert!((a.iou(&a) - 1.0).abs() < 1e-6);
        assert_eq!(a.iou(&BBox::new(20.0, 20.0, 30.0, 30.0)), 0.0);
        assert_eq!(a.intersection(&b), 50.0);
        assert_eq!(b.share_inside(&a), 0.5);
        let apart = a.intersect(&BBox::new(20.0, 20.0, 30.0, 30.0));
        assert!(apart.x2 >= apart.x1 && apart.y2 >= apart.y1 && apart.area() == 0.0, "{apart:?}");
        assert_eq!(BBox::new(3.0f32, 3.0, 3.0, 3.0).share_inside(&a), 0.0);
    }

    #[test]
    fn xywh_centre_and_scaling_round_trip() {
        let b = BBox::from_xywh(2.0f64, 4.0, 6.0, 8.0);
        assert_eq!(b, BBox::new(2.0, 4.0, 8.0, 12.0));
        assert_eq!(b.to_xywh(), [2.0, 4.0, 6.0, 8.0]);
        assert_eq!(b.center(), (5.0, 8.0));
        assert_eq!(BBox::from_center(5.0, 8.0, 6.0, 8.0), b);
        assert_eq!(b.scaled(0.5), BBox::new(3.5, 6.0, 6.5, 10.0));
        assert_eq!(b.scale(2.0, 0.5), BBox::new(4.0, 2.0, 16.0, 6.0));
        assert_eq!(b.to_f32().to_f64(), b);
    }

    #[test]
    fn clip_keeps_corners_inside_and_inverted_boxes_are_empty() {
        let b = BBox::new(-5.0f32, 2.0, 50.0, 20.0).clip(40.0, 10.0);
        assert_eq!(b, BBox::new(0.0, 2.0, 40.0, 10.0));
        let off = BBox::new(60.0f32, 0.0, 70.0, 5.0).clip(40.0, 10.0);
        assert_eq!(off.area(), 0.0);
        assert_eq!(BBox::new(5.0f32, 5.0, 1.0, 9.0).area(), 0.0);
    }

    #[test]
    fn pixel_ranges_follow_pixel_centres() {
        assert_eq!(BBox::new(2.0, 3.0, 5.0, 4.0).pixel_ranges(), (2..5, 3..4));
        assert_eq!(BBox::new(-3.0, 0.6, 1.4, 1.6).pixel_ranges(), (0..1, 1..2));
    }

    #[test]
    fn validate_rejects_nan_huge_and_inverted() {
        assert!(BBox::new(0.0f32, 0.0, 1.0, 1.0).validate().is_ok());
        assert!(BBox::new(f32::NAN, 0.0, 1.0, 1.0).validate().is_err());
        assert!(BBox::new(0.0f32, 0.0, 1e5, 1.0).validate().is_err());
        assert!(BBox::new(5.0f32, 0.0, 1.0, 1.0).validate().is_err());
        assert!(!BBox::new(0.0f64, f64::INFINITY, 1.0, 1.0).is_finite());
    }
}
