//! MOSSE correlation filter (Bolme et al., CVPR 2010) on grey patches: the frame-to-frame
//! part of the collection tracker, with the peak-to-sidelobe ratio as its confidence.

use crate::fft::{Fft2, C32};
use crate::image::GreyImage;

/// An image region the filter looks at: centre and size in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Region {
    pub cx: f32,
    pub cy: f32,
    pub w: f32,
    pub h: f32,
}

/// Where the filter found the target in a region.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Response {
    /// Displacement of the target from the region centre, image pixels.
    pub dx: f32,
    pub dy: f32,
    /// Correlation peak.
    pub peak: f32,
    /// Peak-to-sidelobe ratio: (peak - mean) / std of the response outside the peak window.
    pub psr: f32,
}

/// A MOSSE filter over `n` x `n` patches.
#[derive(Debug, Clone)]
pub struct Mosse {
    n: usize,
    fft: Fft2,
    window: Vec<f32>,
    g: Vec<C32>,
    a: Vec<C32>,
    b: Vec<f32>,
    lambda: f32,
    rate: f32,
    raw: Vec<f32>,
    buf: Vec<C32>,
}

impl Mosse {
    /// A filter on `n` x `n` patches (a power of two) with a Gaussian target of `sigma` patch
    /// pixels, regulariser `lambda` and learning rate `rate`; `None` if `n` is not a power of two.
    pub fn new(n: usize, sigma: f32, lambda: f32, rate: f32) -> Option<Self> {
        let mut fft = Fft2::new(n)?;
        let hann = |i: usize| 0.5 - 0.5 * (std::f32::consts::TAU * (i as f32 + 0.5) / n as f32).cos();
        let window = (0..n * n).map(|i| hann(i % n) * hann(i / n)).collect();
        let c = (n / 2) as f32;
        let mut g: Vec<C32> = (0..n * n)
            .map(|i| {
                let (x, y) = ((i % n) as f32 - c, (i / n) as f32 - c);
                C32::new((-(x * x + y * y) / (2.0 * sigma * sigma)).exp(), 0.0)
            })
            .collect();
        fft.run(&mut g, false);
        Some(Self {
            n,
            fft,
            window,
            g,
            a: vec![C32::default(); n * n],
            b: vec![0.0; n * n],
            lambda,
            rate,
            raw: vec![0.0; n * n],
            buf: vec![C32::default(); n * n],
        })
    }

    /// Samples, log-transforms, normalises, windows and transforms a patch into `self.buf`.
    fn load(&mut self, img: &GreyImage, r: &Region, angle: f32, scale: f32) {
        img.patch(r.cx, r.cy, r.w * scale, r.h * scale, angle, self.n, &mut self.raw);
        let nn = (self.n * self.n) as f32;
        let mut mean = 0.0;
        for v in self.raw.iter_mut() {
            *v = (1.0 + v.max(0.0)).ln();
            mean += *v;
        }
        mean /= nn;
        let var = self.raw.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / nn;
        let inv = 1.0 / (var.sqrt() + 1e-5);
        for ((o, v), w) in self.buf.iter_mut().zip(&self.raw).zip(&self.window) {
            *o = C32::new((v - mean) * inv * w, 0.0);
        }
        self.fft.run(&mut self.buf, false);
    }

    fn accumulate(&mut self, weight: f32, keep: f32) {
        for ((a, b), (f, g)) in self.a.iter_mut().zip(self.b.iter_mut()).zip(self.buf.iter().zip(&self.g)) {
            let ga = g.times(f.conj());
            a.re = keep * a.re + weight * ga.re;
            a.im = keep * a.im + weight * ga.im;
            *b = keep * *b + weight * f.norm_sqr();
        }
    }

    /// Starts afresh on `r`, from the patch and a few small rotations and scalings of it.
    pub fn init(&mut self, img: &GreyImage, r: &Region) {
        self.a.iter_mut().for_each(|v| *v = C32::default());
        self.b.iter_mut().for_each(|v| *v = 0.0);
        let perturb: [(f32, f32); 5] = [(0.0, 1.0), (0.08, 1.0), (-0.08, 1.0), (0.0, 1.05), (0.0, 0.95)];
        let w = 1.0 / perturb.len() as f32;
        for (angle, scale) in perturb {
            self.load(img, r, angle, scale);
            self.accumulate(w, 1.0);
        }
    }

    /// Starts afresh on `r` from that patch alone (cheap; for the backward check).
    pub fn init_single(&mut self, img: &GreyImage, r: &Region) {
        self.load(img, r, 0.0, 1.0);
        self.accumulate(1.0, 0.0);
    }

    /// Blends the patch at `r` into the filter with the learning rate.
    pub fn update(&mut self, img: &GreyImage, r: &Region) {
        self.load(img, r, 0.0, 1.0);
        self.accumulate(self.rate, 1.0 - self.rate);
    }

    /// Correlates the filter with the patch at `r` (sampled `scale` times larger).
    pub fn respond(&mut self, img: &GreyImage, r: &Region, scale: f32) -> Response {
        self.load(img, r, 0.0, scale);
        let lam = self.lambda;
        for ((o, a), b) in self.buf.iter_mut().zip(&self.a).zip(&self.b) {
            let h = C32::new(a.re / (b + lam), a.im / (b + lam));
            *o = h.times(*o);
        }
        self.fft.run(&mut self.buf, true);
        let n = self.n;
        let (mut best, mut bi) = (f32::NEG_INFINITY, 0);
        for (i, v) in self.buf.iter().enumerate() {
            if v.re > best {
                best = v.re;
                bi = i;
            }
        }
        let (px, py) = (bi % n, bi / n);
        let at = |x: isize, y: isize| self.buf[(y.rem_euclid(n as isize) as usize) * n + x.rem_euclid(n as isize) as usize].re;
        let sub = |m: f32, c: f32, p: f32| {
            let d = m - 2.0 * c + p;
            if d.abs() > 1e-9 {
                (0.5 * (m - p) / d).clamp(-0.5, 0.5)
            } else {
                0.0
            }
        };
        let (xi, yi) = (px as isize, py as isize);
        let ox = sub(at(xi - 1, yi), best, at(xi + 1, yi));
        let oy = sub(at(xi, yi - 1), best, at(xi, yi + 1));
        let excl = (n / 8).max(2) as isize;
        let (mut s, mut s2, mut cnt) = (0.0f64, 0.0f64, 0usize);
        for (i, v) in self.buf.iter().enumerate() {
            let (x, y) = ((i % n) as isize, (i / n) as isize);
            let dx = (x - xi).abs().min(n as isize - (x - xi).abs());
            let dy = (y - yi).abs().min(n as isize - (y - yi).abs());
            if dx <= excl && dy <= excl {
                continue;
            }
            s += f64::from(v.re);
            s2 += f64::from(v.re) * f64::from(v.re);
            cnt += 1;
        }
        let mean = s / cnt.max(1) as f64;
        let std = (s2 / cnt.max(1) as f64 - mean * mean).max(0.0).sqrt();
        let psr = ((f64::from(best) - mean) / (std + 1e-9)) as f32;
        // The peak is at the patch centre when the target has not moved; wrap to +-n/2.
        let wrap = |p: usize| {
            let d = p as isize - (n / 2) as isize;
            (if d > (n / 2) as isize { d - n as isize } else { d }) as f32
        };
        let dxp = wrap(px) + ox;
        let dyp = wrap(py) + oy;
        Response { dx: dxp * r.w * scale / n as f32, dy: dyp * r.h * scale / n as f32, peak: best, psr }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blob_image(cx: f32, cy: f32) -> GreyImage {
        let (w, h) = (96usize, 96usize);
        let data = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32 + 0.5, (i / w) as f32 + 0.5);
                let d2 = (x - cx).powi(2) + (y - cy).powi(2);
                let texture = ((x * 0.9).sin() * (y * 0.7).cos() + 1.0) * 20.0;
                40.0 + texture * 0.2 + 180.0 * (-d2 / 60.0).exp() + 60.0 * (-((x - cx - 6.0).powi(2) + (y - cy + 4.0).powi(2)) / 10.0).exp()
            })
            .collect();
        GreyImage { width: w, height: h, data }
    }

    #[test]
    fn finds_a_shifted_target_with_high_psr() {
        let mut f = Mosse::new(32, 2.0, 0.01, 0.125).expect("power of two");
        let r = Region { cx: 48.0, cy: 48.0, w: 40.0, h: 40.0 };
        f.init(&blob_image(48.0, 48.0), &r);
        let resp = f.respond(&blob_image(53.0, 45.0), &r, 1.0);
        assert!((resp.dx - 5.0).abs() < 1.5 && (resp.dy + 3.0).abs() < 1.5, "{resp:?}");
        assert!(resp.psr > 6.0, "{resp:?}");
        let mut state = 12345u32;
        let noise = (0..96 * 96)
            .map(|_| {
                state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (state >> 24) as f32
            })
            .collect();
        let lost = f.respond(&GreyImage { width: 96, height: 96, data: noise }, &r, 1.0);
        assert!(lost.psr < resp.psr * 0.75, "noise psr {} vs {}", lost.psr, resp.psr);
    }
}
