//! Procedural surface appearance: a base colour plus layered patterns evaluated in the
//! primitive's local frame, so the texture moves with the object.

use crate::geometry::V3;
use serde::{Deserialize, Serialize};

/// Linear RGB in [0, 1].
pub type Rgb = [f32; 3];

/// One texture layer; face decals apply to the face whose outward normal is local +`axis`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Pattern {
    /// Bands of `color` across local `axis` with the given period and duty cycle.
    Stripes { axis: u8, period: f32, duty: f32, color: Rgb },
    /// 3D checkerboard alternating with `color`.
    Checker { period: f32, color: Rgb },
    /// Multiplicative value noise (brightness varies by +-`amp`).
    Noise { scale: f32, amp: f32 },
    /// Wood grain: noisy rings around local z mixing in `color`.
    Wood { scale: f32, color: Rgb },
    /// Grid of cells (keys, holes) on the +`axis` face: cell `period`, gap `gap`.
    Grid { axis: u8, period: f32, gap: f32, half: [f32; 2], color: Rgb },
    /// Rectangular decal (screen, label) on the +`axis` face, centred at `center`.
    Screen { axis: u8, center: [f32; 2], half: [f32; 2], color: Rgb },
    /// Round dial with `ticks` marks and a pointer on the +`axis` face.
    Dial { axis: u8, center: [f32; 2], radius: f32, ticks: u32, face: Rgb, ink: Rgb },
    /// Rubik's-cube stickers: 3x3 cells per face with black borders; colours by face.
    Rubik { cell: f32, seed: u32 },
    /// Pseudo printed text: rows of short dark dashes in the band |coord| < half.
    Marks { axis: u8, half: [f32; 2], line: f32, seed: u32, color: Rgb },
    /// Random round spots of `color` (seeds, speckles).
    Spots { scale: f32, density: f32, color: Rgb },
}

/// Surface appearance of one primitive.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// Albedo before patterns.
    pub color: Rgb,
    /// Layers applied in order.
    pub layers: Vec<Pattern>,
    /// Blinn-Phong specular strength (0 = matte).
    pub specular: f32,
}

impl Material {
    /// Matte single-colour material.
    pub fn plain(color: Rgb) -> Self {
        Material { color, layers: Vec::new(), specular: 0.05 }
    }

    /// Adds a layer (builder style).
    pub fn with(mut self, p: Pattern) -> Self {
        self.layers.push(p);
        self
    }

    /// Sets the specular strength (builder style).
    pub fn shiny(mut self, s: f32) -> Self {
        self.specular = s;
        self
    }

    /// Albedo at local point `p` with local normal `n`.
    pub fn albedo(&self, p: &V3, n: &V3) -> Rgb {
        let mut c = self.color;
        for l in &self.layers {
            c = apply(l, c, p, n);
        }
        c
    }
}

fn face_coords(axis: u8, p: &V3) -> (f32, f32) {
    match axis % 3 {
        0 => (p.y, p.z),
        1 => (p.x, p.z),
        _ => (p.x, p.y),
    }
}

fn on_face(axis: u8, n: &V3) -> bool {
    n[(axis % 3) as usize] > 0.7
}

fn mix(a: Rgb, b: Rgb, t: f32) -> Rgb {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}

// Not inlined: inlined into the layer loop, every arm's set-up is hoisted and paid per call.
#[inline(never)]
fn apply(l: &Pattern, c: Rgb, p: &V3, n: &V3) -> Rgb {
    match *l {
        Pattern::Stripes { axis, period, duty, color } => {
            let x = p[(axis % 3) as usize] / period;
            if ffloor(x).1 < duty {
                color
            } else {
                c
            }
        }
        Pattern::Checker { period, color } => {
            let s = ffloor(p.x / period).0 as i64 + ffloor(p.y / period).0 as i64 + ffloor(p.z / period).0 as i64;
            if s.rem_euclid(2) == 0 {
                color
            } else {
                c
            }
        }
        Pattern::Noise { scale, amp } => {
            let (x, y) = fold(p, scale);
            let v = value_noise2(x, y, 17) * 0.65 + value_noise2(x * 3.1 + 0.5, y * 3.1 + 0.5, 29) * 0.35;
            let k = 1.0 + amp * (2.0 * v - 1.0);
            [c[0] * k, c[1] * k, c[2] * k]
        }
        Pattern::Wood { scale, color } => {
            let (x, y) = fold(p, 6.0);
            let r = (p.x * p.x + (p.y * 0.3) * (p.y * 0.3)).sqrt() * scale + 2.0 * value_noise2(x, y, 5);
            let t = 0.5 + 0.5 * (r * std::f32::consts::TAU).sin();
            mix(c, color, t * t)
        }
        Pattern::Grid { axis, period, gap, half, color } => {
            if !on_face(axis, n) {
                return c;
            }
            let (u, v) = face_coords(axis, p);
            if u.abs() > half[0] || v.abs() > half[1] {
                return c;
            }
            let fu = ((u + half[0]) / period).fract();
            let fv = ((v + half[1]) / period).fract();
            let g = gap / period;
            if fu > g && fv > g {
                color
            } else {
                c
            }
        }
        Pattern::Screen { axis, center, half, color } => {
            if !on_face(axis, n) {
                return c;
            }
            let (u, v) = face_coords(axis, p);
            if (u - center[0]).abs() < half[0] && (v - center[1]).abs() < half[1] {
                color
            } else {
                c
            }
        }
        Pattern::Dial { axis, center, radius, ticks, face, ink } => {
            if !on_face(axis, n) {
                return c;
            }
            let (u, v) = face_coords(axis, p);
            let (du, dv) = (u - center[0], v - center[1]);
            let r = (du * du + dv * dv).sqrt();
            if r > radius {
                return c;
            }
            if r > radius * 0.92 {
                return ink;
            }
            let ang = dv.atan2(du);
            let k = ticks.max(1) as f32;
            let frac = (ang / std::f32::consts::TAU * k).rem_euclid(1.0);
            if r > radius * 0.72 && !(0.08..=0.92).contains(&frac) {
                return ink;
            }
            // pointer at a fixed angle
            let (pu, pv) = (0.6f32.cos(), 0.6f32.sin());
            let along = du * pu + dv * pv;
            let across = (du * pv - dv * pu).abs();
            if along > 0.0 && along < radius * 0.7 && across < radius * 0.06 {
                return ink;
            }
            face
        }
        Pattern::Rubik { cell, seed } => {
            const COLS: [Rgb; 6] = [
                [0.85, 0.1, 0.1],
                [0.95, 0.5, 0.05],
                [0.1, 0.2, 0.8],
                [0.1, 0.6, 0.2],
                [0.95, 0.85, 0.1],
                [0.95, 0.95, 0.95],
            ];
            let a = if n.x.abs() > 0.7 { 0 } else if n.y.abs() > 0.7 { 1 } else { 2 };
            let (u, v) = face_coords(a, p);
            let fu = (u / cell + 1.5).clamp(0.0, 2.999);
            let fv = (v / cell + 1.5).clamp(0.0, 2.999);
            let border = 0.1;
            if fu.fract() < border || fu.fract() > 1.0 - border || fv.fract() < border || fv.fract() > 1.0 - border {
                return [0.03, 0.03, 0.03];
            }
            let face = a as u32 * 2 + u32::from(n[a as usize] < 0.0);
            let h = hash3(fu as i32, fv as i32, face as i32, seed);
            COLS[(h % 6) as usize]
        }
        Pattern::Marks { axis, half, line, seed, color } => {
            if !on_face(axis, n) {
                return c;
            }
            let (u, v) = face_coords(axis, p);
            if u.abs() > half[0] || v.abs() > half[1] {
                return c;
            }
            let row = ((v + half[1]) / line).floor() as i32;
            let fv = ((v + half[1]) / line).fract();
            if !(0.25..=0.75).contains(&fv) {
                return c;
            }
            let col = ((u + half[0]) / (line * 0.6)).floor() as i32;
            if hash3(row, col, 3, seed) % 4 != 0 {
                color
            } else {
                c
            }
        }
        Pattern::Spots { scale, density, color } => {
            let q = p * scale;
            let (cx, cy, cz) = (ffloor(q.x).0, ffloor(q.y).0, ffloor(q.z).0);
            let cell = V3::new(cx as f32, cy as f32, cz as f32);
            let h = hash3(cx, cy, cz, 77);
            if (h & 0xffff) as f32 / 65535.0 > density {
                return c;
            }
            let j = V3::new(
                ((h >> 16) & 0xff) as f32 / 255.0,
                ((h >> 24) & 0xff) as f32 / 255.0,
                0.5,
            );
            let f = q - cell - j * 0.6 - V3::repeat(0.2);
            if f.x * f.x + f.y * f.y < 0.04 {
                color
            } else {
                c
            }
        }
    }
}

/// Integer hash of a lattice point (deterministic across platforms).
#[inline]
pub fn hash3(x: i32, y: i32, z: i32, seed: u32) -> u32 {
    let mut h = seed.wrapping_mul(0x9E37_79B9)
        ^ (x as u32).wrapping_mul(0x85EB_CA6B)
        ^ (y as u32).wrapping_mul(0xC2B2_AE35)
        ^ (z as u32).wrapping_mul(0x27D4_EB2F);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297A_2D39);
    h ^= h >> 15;
    h
}

/// Floor as an integer and the fractional part, without a libm call.
#[inline]
pub fn ffloor(x: f32) -> (i32, f32) {
    let x = x.clamp(-1.0e9, 1.0e9);
    let mut i = x as i32;
    if (i as f32) > x {
        i -= 1;
    }
    (i, x - i as f32)
}

/// Cheap lattice value in [0, 1] for texture noise.
#[inline]
fn lattice(x: i32, y: i32, seed: u32) -> f32 {
    let mut h = (x as u32).wrapping_mul(0x8DA6_B343) ^ (y as u32).wrapping_mul(0xD816_3841) ^ seed.wrapping_mul(0xCB1A_B31F);
    h ^= h >> 13;
    h = h.wrapping_mul(0x5BD1_E995);
    h ^= h >> 15;
    (h & 0xffff) as f32 * (1.0 / 65535.0)
}

/// Projects a 3D point to 2D noise coordinates (planes in any orientation keep variation).
#[inline]
fn fold(p: &V3, scale: f32) -> (f32, f32) {
    ((p.x + 0.37 * p.z) * scale, (p.y + 0.61 * p.z) * scale)
}

/// Smooth 2D value noise in [0, 1] (the renderer's texture noise: 4 hashes a sample).
#[inline(always)]
pub fn value_noise2(x: f32, y: f32, seed: u32) -> f32 {
    let (ix, fx) = ffloor(x);
    let (iy, fy) = ffloor(y);
    let sx = fx * fx * (3.0 - 2.0 * fx);
    let sy = fy * fy * (3.0 - 2.0 * fy);
    let g = |dx: i32, dy: i32| lattice(ix.wrapping_add(dx), iy.wrapping_add(dy), seed);
    let a = g(0, 0) + (g(1, 0) - g(0, 0)) * sx;
    let b = g(0, 1) + (g(1, 1) - g(0, 1)) * sx;
    a + (b - a) * sy
}

/// Smooth value noise in [0, 1].
pub fn value_noise(p: &V3, seed: u32) -> f32 {
    let (x0, y0, z0) = (p.x.floor(), p.y.floor(), p.z.floor());
    let (fx, fy, fz) = (p.x - x0, p.y - y0, p.z - z0);
    let s = |t: f32| t * t * (3.0 - 2.0 * t);
    let (sx, sy, sz) = (s(fx), s(fy), s(fz));
    let (ix, iy, iz) = (x0 as i32, y0 as i32, z0 as i32);
    let g = |dx: i32, dy: i32, dz: i32| (hash3(ix + dx, iy + dy, iz + dz, seed) & 0xffff) as f32 / 65535.0;
    let l = |a: f32, b: f32, t: f32| a + (b - a) * t;
    let x00 = l(g(0, 0, 0), g(1, 0, 0), sx);
    let x10 = l(g(0, 1, 0), g(1, 1, 0), sx);
    let x01 = l(g(0, 0, 1), g(1, 0, 1), sx);
    let x11 = l(g(0, 1, 1), g(1, 1, 1), sx);
    l(l(x00, x10, sy), l(x01, x11, sy), sz)
}

/// HSV (h in turns) to RGB.
pub fn hsv(h: f32, s: f32, v: f32) -> Rgb {
    let h6 = h.rem_euclid(1.0) * 6.0;
    let i = h6.floor();
    let f = h6 - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    match i as i32 {
        0 => [v, t, p],
        1 => [q, v, p],
        2 => [p, v, t],
        3 => [p, q, v],
        4 => [t, p, v],
        _ => [v, p, q],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_bounded_and_varies() {
        let mut lo: f32 = 1.0;
        let mut hi: f32 = 0.0;
        for i in 0..500 {
            let v = value_noise(&V3::new(i as f32 * 0.173, i as f32 * 0.071, 0.3), 1);
            lo = lo.min(v);
            hi = hi.max(v);
        }
        assert!(lo >= 0.0 && hi <= 1.0 && hi - lo > 0.5);
    }

    #[test]
    fn decal_applies_only_on_its_face() {
        let m = Material::plain([1.0, 1.0, 1.0]).with(Pattern::Screen {
            axis: 2,
            center: [0.0, 0.0],
            half: [0.1, 0.1],
            color: [0.0, 0.0, 0.0],
        });
        assert_eq!(m.albedo(&V3::zeros(), &V3::z()), [0.0, 0.0, 0.0]);
        assert_eq!(m.albedo(&V3::zeros(), &V3::x()), [1.0, 1.0, 1.0]);
    }
}
