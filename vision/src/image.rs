//! Grey images, boxes in pixel coordinates, bilinear patch sampling and the one bilinear RGB
//! resize every crop goes through.


/// A single-channel f32 image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct GreyImage {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl GreyImage {
    /// Luma (BT.601) of a row-major RGB buffer; `None` when the sizes disagree.
    pub fn from_rgb(width: usize, height: usize, rgb: &[u8]) -> Option<Self> {
        if width == 0 || height == 0 || rgb.len() != width * height * 3 {
            return None;
        }
        let data = rgb
            .chunks_exact(3)
            .map(|p| 0.299 * f32::from(p[0]) + 0.587 * f32::from(p[1]) + 0.114 * f32::from(p[2]))
            .collect();
        Some(Self { width, height, data })
    }

    /// Value at integer pixel, clamped to the border.
    #[inline]
    fn at(&self, x: isize, y: isize) -> f32 {
        let x = x.clamp(0, self.width as isize - 1) as usize;
        let y = y.clamp(0, self.height as isize - 1) as usize;
        self.data[y * self.width + x]
    }

    /// Bilinear sample at continuous coordinates (pixel centres at `i + 0.5`), border clamped.
    #[inline]
    pub fn sample(&self, x: f32, y: f32) -> f32 {
        let (fx, fy) = (x - 0.5, y - 0.5);
        let (x0, y0) = (fx.floor(), fy.floor());
        let (ax, ay) = (fx - x0, fy - y0);
        let (x0, y0) = (x0 as isize, y0 as isize);
        let top = self.at(x0, y0) * (1.0 - ax) + self.at(x0 + 1, y0) * ax;
        let bot = self.at(x0, y0 + 1) * (1.0 - ax) + self.at(x0 + 1, y0 + 1) * ax;
        top * (1.0 - ay) + bot * ay
    }

    /// Samples an `n` x `n` patch covering the axis-aligned region centred at `(cx, cy)` of size
    /// `w` x `h`, optionally rotated by `angle` radians, into `out`.
    #[allow(clippy::too_many_arguments)]
    pub fn patch(&self, cx: f32, cy: f32, w: f32, h: f32, angle: f32, n: usize, out: &mut [f32]) {
        let (s, c) = angle.sin_cos();
        let (sx, sy) = (w / n as f32, h / n as f32);
        let half = n as f32 / 2.0;
        for j in 0..n {
            let py = (j as f32 + 0.5 - half) * sy;
            for i in 0..n {
                let px = (i as f32 + 0.5 - half) * sx;
                out[j * n + i] = self.sample(cx + c * px - s * py, cy + s * px + c * py);
            }
        }
    }
}

/// Bilinear resize of a row-major RGB buffer (pixel centres at `i + 0.5`, edges clamped).
pub fn resize_rgb(src: &[u8], sw: usize, sh: usize, dw: usize, dh: usize) -> Option<Vec<u8>> {
    if sw == 0 || sh == 0 || dw == 0 || dh == 0 || src.len() != sw * sh * 3 {
        return None;
    }
    let axis = |d: usize, s: usize, n: usize| -> (usize, usize, f32) {
        let x = ((d as f32 + 0.5) * s as f32 / n as f32 - 0.5).clamp(0.0, (s - 1) as f32);
        let i = x.floor() as usize;
        (i, (i + 1).min(s - 1), x - i as f32)
    };
    let mut out = Vec::with_capacity(dw * dh * 3);
    for y in 0..dh {
        let (y0, y1, fy) = axis(y, sh, dh);
        for x in 0..dw {
            let (x0, x1, fx) = axis(x, sw, dw);
            for c in 0..3 {
                let p = |xx: usize, yy: usize| f32::from(src[(yy * sw + xx) * 3 + c]);
                let top = p(x0, y0) * (1.0 - fx) + p(x1, y0) * fx;
                let bottom = p(x0, y1) * (1.0 - fx) + p(x1, y1) * fx;
                out.push((top * (1.0 - fy) + bottom * fy).round().clamp(0.0, 255.0) as u8);
            }
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_resize_averages_and_keeps_flat_images_flat() {
        let src = [0u8, 0, 0, 100, 100, 100, 200, 200, 200, 100, 100, 100];
        assert_eq!(resize_rgb(&src, 2, 2, 1, 1), Some(vec![100, 100, 100]));
        let flat = vec![77u8; 5 * 3 * 3];
        assert_eq!(resize_rgb(&flat, 5, 3, 8, 8), Some(vec![77u8; 8 * 8 * 3]));
        assert_eq!(resize_rgb(&flat, 5, 4, 8, 8), None);
    }

    #[test]
    fn bilinear_sample_reproduces_pixel_values_at_centres() {
        let img = GreyImage { width: 3, height: 2, data: vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0] };
        assert_eq!(img.sample(1.5, 0.5), 1.0);
        assert_eq!(img.sample(2.0, 1.0), 3.0);
        assert_eq!(GreyImage::from_rgb(2, 2, &[0; 11]), None);
    }
}
