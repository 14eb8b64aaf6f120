//! A small radix-2 complex FFT for square power-of-two patches (the correlation filter's
//! only transform), with precomputed twiddles and bit reversal.

/// A complex number, f32.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct C32 {
    pub re: f32,
    pub im: f32,
}

impl C32 {
    pub const fn new(re: f32, im: f32) -> Self {
        Self { re, im }
    }
    #[inline]
    pub fn times(self, o: C32) -> C32 {
        C32::new(self.re * o.re - self.im * o.im, self.re * o.im + self.im * o.re)
    }
    #[inline]
    pub fn conj(self) -> C32 {
        C32::new(self.re, -self.im)
    }
    #[inline]
    pub fn norm_sqr(self) -> f32 {
        self.re * self.re + self.im * self.im
    }
}

/// 2D FFT plan for `n` x `n` row-major buffers.
#[derive(Debug, Clone)]
pub struct Fft2 {
    n: usize,
    twiddles: Vec<C32>,
    rev: Vec<usize>,
    col: Vec<C32>,
}

impl Fft2 {
    /// A plan for side `n`; `None` unless `n` is a power of two of at least 2.
    pub fn new(n: usize) -> Option<Self> {
        if n < 2 || !n.is_power_of_two() {
            return None;
        }
        let bits = n.trailing_zeros();
        let rev = (0..n).map(|i| i.reverse_bits() >> (usize::BITS - bits)).collect();
        let twiddles = (0..n / 2)
            .map(|k| {
                let a = -std::f64::consts::TAU * k as f64 / n as f64;
                C32::new(a.cos() as f32, a.sin() as f32)
            })
            .collect();
        Some(Self { n, twiddles, rev, col: vec![C32::default(); n] })
    }

    pub fn n(&self) -> usize {
        self.n
    }

    fn fft1(n: usize, tw: &[C32], rev: &[usize], x: &mut [C32], inverse: bool) {
        for (i, &j) in rev.iter().enumerate().take(n) {
            if j > i {
                x.swap(i, j);
            }
        }
        let mut len = 2;
        while len <= n {
            let step = n / len;
            for start in (0..n).step_by(len) {
                for k in 0..len / 2 {
                    let t = tw[k * step];
                    let t = if inverse { t.conj() } else { t };
                    let a = x[start + k];
                    let b = x[start + k + len / 2].times(t);
                    x[start + k] = C32::new(a.re + b.re, a.im + b.im);
                    x[start + k + len / 2] = C32::new(a.re - b.re, a.im - b.im);
                }
            }
            len <<= 1;
        }
    }

    /// In-place 2D transform; the inverse is scaled by `1 / n^2`.
    pub fn run(&mut self, data: &mut [C32], inverse: bool) {
        let n = self.n;
        debug_assert_eq!(data.len(), n * n);
        for row in data.chunks_exact_mut(n) {
            Self::fft1(n, &self.twiddles, &self.rev, row, inverse);
        }
        for c in 0..n {
            for r in 0..n {
                self.col[r] = data[r * n + c];
            }
            Self::fft1(n, &self.twiddles, &self.rev, &mut self.col, inverse);
            for r in 0..n {
                data[r * n + c] = self.col[r];
            }
        }
        if inverse {
            let s = 1.0 / (n * n) as f32;
            for v in data.iter_mut() {
                v.re *= s;
                v.im *= s;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_then_inverse_is_identity_and_matches_dft() {
        let n = 8;
        let mut plan = Fft2::new(n).expect("power of two");
        let orig: Vec<C32> = (0..n * n).map(|i| C32::new((i as f32 * 0.37).sin(), (i as f32 * 0.11).cos())).collect();
        let mut x = orig.clone();
        plan.run(&mut x, false);
        // naive DFT of one coefficient
        let (ku, kv) = (3usize, 5usize);
        let mut acc = (0.0f64, 0.0f64);
        for r in 0..n {
            for c in 0..n {
                let a = -std::f64::consts::TAU * ((kv * r + ku * c) as f64) / n as f64;
                let v = orig[r * n + c];
                acc.0 += v.re as f64 * a.cos() - v.im as f64 * a.sin();
                acc.1 += v.re as f64 * a.sin() + v.im as f64 * a.cos();
            }
        }
        let got = x[kv * n + ku];
        assert!((got.re as f64 - acc.0).abs() < 1e-3 && (got.im as f64 - acc.1).abs() < 1e-3);
        plan.run(&mut x, true);
        for (a, b) in x.iter().zip(&orig) {
            assert!((a.re - b.re).abs() < 1e-5 && (a.im - b.im).abs() < 1e-5);
        }
        assert!(Fft2::new(12).is_none());
    }
}
