//! Solid primitives (cuboid, cylinder, ellipsoid, capsule, torus) with ray intersection and
//! signed distance, all in the primitive's local frame (f32: the renderer's hot path).

use nalgebra::{Isometry3, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Single-precision 3-vector used by the renderer.
pub type V3 = Vector3<f32>;

/// A solid primitive in its local frame; axes of revolution are local +z.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Shape {
    /// Axis-aligned box with the given half extents.
    Cuboid { half: [f32; 3] },
    /// Capped cylinder along z.
    Cylinder { radius: f32, half_height: f32 },
    /// Ellipsoid with the given radii, optionally cut by the plane z = `clip_top` (keeps z below).
    Ellipsoid { radii: [f32; 3], clip_top: Option<f32> },
    /// Capsule: segment from z = -half_length to +half_length swept by a sphere.
    Capsule { radius: f32, half_length: f32 },
    /// Torus in the xy plane.
    Torus { major: f32, minor: f32 },
}

/// A ray hit in the primitive's local frame.
#[derive(Clone, Copy, Debug)]
pub struct LocalHit {
    /// Ray parameter (distance along the unit direction).
    pub t: f32,
    /// Outward unit normal, local frame.
    pub normal: V3,
}

const EPS: f32 = 1e-5;

impl Shape {
    /// Half extents of the local axis-aligned bounding box (centred at the local origin).
    pub fn half_extents(&self) -> V3 {
        match *self {
            Shape::Cuboid { half } => V3::new(half[0], half[1], half[2]),
            Shape::Cylinder { radius, half_height } => V3::new(radius, radius, half_height),
            Shape::Ellipsoid { radii, .. } => V3::new(radii[0], radii[1], radii[2]),
            Shape::Capsule { radius, half_length } => V3::new(radius, radius, half_length + radius),
            Shape::Torus { major, minor } => V3::new(major + minor, major + minor, minor),
        }
    }

    /// Signed distance from local point `p` to the surface (negative inside); exact except
    /// for the ellipsoid, whose first-order estimate is exact on the surface.
    pub fn sdf(&self, p: &V3) -> f32 {
        match *self {
            Shape::Cuboid { half } => {
                let q = V3::new(p.x.abs() - half[0], p.y.abs() - half[1], p.z.abs() - half[2]);
                let outside = V3::new(q.x.max(0.0), q.y.max(0.0), q.z.max(0.0)).norm();
                outside + q.x.max(q.y).max(q.z).min(0.0)
            }
            Shape::Cylinder { radius, half_height } => {
                let dx = (p.x * p.x + p.y * p.y).sqrt() - radius;
                let dz = p.z.abs() - half_height;
                dx.max(dz).min(0.0) + (dx.max(0.0).powi(2) + dz.max(0.0).powi(2)).sqrt()
            }
            Shape::Ellipsoid { radii, clip_top } => {
                let r = V3::new(radii[0], radii[1], radii[2]);
                let k0 = p.component_div(&r).norm();
                let k1 = p.component_div(&r.component_mul(&r)).norm();
                let d = if k1 > 1e-12 { k0 * (k0 - 1.0) / k1 } else { -r.min() };
                match clip_top {
                    Some(c) => d.max(p.z - c),
                    None => d,
                }
            }
            Shape::Capsule { radius, half_length } => {
                let z = p.z.clamp(-half_length, half_length);
                (p - V3::new(0.0, 0.0, z)).norm() - radius
            }
            Shape::Torus { major, minor } => {
                let qx = (p.x * p.x + p.y * p.y).sqrt() - major;
                (qx * qx + p.z * p.z).sqrt() - minor
            }
        }
    }

    /// Nearest hit with t in (t_min, t_max) of the ray `o + t d` (`d` unit, local frame).
    pub fn intersect(&self, o: &V3, d: &V3, t_min: f32, t_max: f32) -> Option<LocalHit> {
        match *self {
            Shape::Cuboid { half } => intersect_box(o, d, &V3::new(half[0], half[1], half[2]), t_min, t_max),
            Shape::Cylinder { radius, half_height } => intersect_cylinder(o, d, radius, half_height, t_min, t_max),
            Shape::Ellipsoid { radii, clip_top } => {
                intersect_ellipsoid(o, d, &V3::new(radii[0], radii[1], radii[2]), clip_top, t_min, t_max)
            }
            Shape::Capsule { radius, half_length } => intersect_capsule(o, d, radius, half_length, t_min, t_max),
            Shape::Torus { .. } => self.intersect_march(o, d, t_min, t_max),
        }
    }

    /// Sphere tracing for shapes without a closed-form hit (the torus).
    fn intersect_march(&self, o: &V3, d: &V3, t_min: f32, t_max: f32) -> Option<LocalHit> {
        let h = self.half_extents();
        let r = h.norm();
        let (t0, t1) = sphere_interval(o, d, r)?;
        let mut t = t0.max(t_min);
        let end = t1.min(t_max);
        for _ in 0..96 {
            if t > end {
                return None;
            }
            let p = o + d * t;
            let s = self.sdf(&p);
            if s < 2e-5 {
                return Some(LocalHit { t, normal: self.gradient(&p) });
            }
            t += s;
        }
        None
    }

    /// Unit outward normal at (or near) the surface point `p`, from the SDF gradient.
    pub fn gradient(&self, p: &V3) -> V3 {
        if let Shape::Torus { major, .. } = *self {
            let l = (p.x * p.x + p.y * p.y).sqrt().max(1e-9);
            let qx = l - major;
            let g = V3::new(qx * p.x / l, qx * p.y / l, p.z);
            return g.try_normalize(1e-12).unwrap_or_else(V3::z);
        }
        let e = 1e-4;
        let g = V3::new(
            self.sdf(&(p + V3::x() * e)) - self.sdf(&(p - V3::x() * e)),
            self.sdf(&(p + V3::y() * e)) - self.sdf(&(p - V3::y() * e)),
            self.sdf(&(p + V3::z() * e)) - self.sdf(&(p - V3::z() * e)),
        );
        g.try_normalize(1e-12).unwrap_or_else(V3::z)
    }
}

/// Entry and exit parameters of a ray with the sphere of radius `r` at the origin.
#[inline]
pub fn sphere_interval(o: &V3, d: &V3, r: f32) -> Option<(f32, f32)> {
    let b = o.dot(d);
    let c = o.norm_squared() - r * r;
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    Some((-b - s, -b + s))
}

#[inline]
fn intersect_box(o: &V3, d: &V3, h: &V3, t_min: f32, t_max: f32) -> Option<LocalHit> {
    /// Slab of one axis: the ray's entry and exit parameters, None when parallel and outside,
    /// (-inf, inf) when parallel and inside.
    #[inline(always)]
    fn slab(o: f32, d: f32, h: f32) -> Option<(f32, f32)> {
        if d.abs() < 1e-12 {
            return if o.abs() > h { None } else { Some((f32::NEG_INFINITY, f32::INFINITY)) };
        }
        let inv = 1.0 / d;
        let ta = (-h - o) * inv;
        let tb = (h - o) * inv;
        Some(if ta > tb { (tb, ta) } else { (ta, tb) })
    }
    // Axes in order x, y, z; a later axis replaces the entry (exit) only when strictly later
    // (earlier), as the loop it replaces did.
    let (ax, bx) = slab(o.x, d.x, h.x)?;
    let (mut t0, mut t1, mut axis0, mut axis1) = (ax, bx, 0usize, 0usize);
    if t0 > t1 {
        return None;
    }
    let (ay, by) = slab(o.y, d.y, h.y)?;
    if ay > t0 {
        t0 = ay;
        axis0 = 1;
    }
    if by < t1 {
        t1 = by;
        axis1 = 1;
    }
    if t0 > t1 {
        return None;
    }
    let (az, bz) = slab(o.z, d.z, h.z)?;
    if az > t0 {
        t0 = az;
        axis0 = 2;
    }
    if bz < t1 {
        t1 = bz;
        axis1 = 2;
    }
    if t0 > t1 {
        return None;
    }
    let (t, axis, sign) = if t0 > t_min {
        (t0, axis0, -d[axis0].signum())
    } else {
        (t1, axis1, d[axis1].signum())
    };
    if t <= t_min || t >= t_max {
        return None;
    }
    let normal = match axis {
        0 => V3::new(sign, 0.0, 0.0),
        1 => V3::new(0.0, sign, 0.0),
        _ => V3::new(0.0, 0.0, sign),
    };
    Some(LocalHit { t, normal })
}

#[inline]
fn intersect_cylinder(o: &V3, d: &V3, r: f32, hh: f32, t_min: f32, t_max: f32) -> Option<LocalHit> {
    let mut best: Option<LocalHit> = None;
    let mut best_t = t_max;
    let a = d.x * d.x + d.y * d.y;
    if a > 1e-12 {
        let b = o.x * d.x + o.y * d.y;
        let c = o.x * o.x + o.y * o.y - r * r;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let s = disc.sqrt();
            for t in [(-b - s) / a, (-b + s) / a] {
                if t > t_min && t < best_t {
                    let z = o.z + t * d.z;
                    if z.abs() <= hh {
                        let p = o + d * t;
                        best_t = t;
                        best = Some(LocalHit { t, normal: V3::new(p.x / r, p.y / r, 0.0) });
                        break;
                    }
                }
            }
        }
    }
    if d.z.abs() > 1e-12 {
        for (zc, nz) in [(hh, 1.0f32), (-hh, -1.0f32)] {
            let t = (zc - o.z) / d.z;
            if t > t_min && t < best_t {
                let x = o.x + t * d.x;
                let y = o.y + t * d.y;
                if x * x + y * y <= r * r + EPS {
                    best_t = t;
                    best = Some(LocalHit { t, normal: V3::new(0.0, 0.0, nz) });
                }
            }
        }
    }
    best
}

#[inline]
fn intersect_ellipsoid(o: &V3, d: &V3, r: &V3, clip: Option<f32>, t_min: f32, t_max: f32) -> Option<LocalHit> {
    let os = o.component_div(r);
    let ds = d.component_div(r);
    let a = ds.norm_squared();
    let b = os.dot(&ds);
    let c = os.norm_squared() - 1.0;
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    let (mut t0, mut t1) = ((-b - s) / a, (-b + s) / a);
    let mut n0 = (o + d * t0).component_div(&r.component_mul(r)).normalize();
    let mut n1 = (o + d * t1).component_div(&r.component_mul(r)).normalize();
    if let Some(cz) = clip {
        if d.z.abs() < 1e-12 {
            if o.z > cz {
                return None;
            }
        } else {
            let tp = (cz - o.z) / d.z;
            if d.z < 0.0 {
                if tp > t0 {
                    t0 = tp;
                    n0 = V3::z();
                }
            } else if tp < t1 {
                t1 = tp;
                n1 = V3::z();
            }
        }
        if t0 > t1 {
            return None;
        }
    }
    if t0 > t_min && t0 < t_max {
        Some(LocalHit { t: t0, normal: n0 })
    } else if t1 > t_min && t1 < t_max {
        Some(LocalHit { t: t1, normal: n1 })
    } else {
        None
    }
}

#[inline]
fn intersect_capsule(o: &V3, d: &V3, r: f32, hl: f32, t_min: f32, t_max: f32) -> Option<LocalHit> {
    let mut best: Option<LocalHit> = None;
    let mut best_t = t_max;
    let a = d.x * d.x + d.y * d.y;
    if a > 1e-12 {
        let b = o.x * d.x + o.y * d.y;
        let c = o.x * o.x + o.y * o.y - r * r;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let t = (-b - disc.sqrt()) / a;
            if t > t_min && t < best_t && (o.z + t * d.z).abs() <= hl {
                let p = o + d * t;
                best_t = t;
                best = Some(LocalHit { t, normal: V3::new(p.x / r, p.y / r, 0.0) });
            }
        }
    }
    if best.is_none() {
        for zc in [hl, -hl] {
            let c = V3::new(0.0, 0.0, zc);
            if let Some((t0, _)) = sphere_interval(&(o - c), d, r) {
                if t0 > t_min && t0 < best_t {
                    let p = o + d * t0;
                    best_t = t0;
                    best = Some(LocalHit { t: t0, normal: (p - c) / r });
                }
            }
        }
    }
    best
}

/// A shape placed in some parent frame by a rigid transform.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Placed {
    /// The primitive.
    pub shape: Shape,
    /// Primitive frame -> parent frame.
    pub pose: Isometry3<f32>,
}

/// A primitive ready for ray casting in world coordinates.
#[derive(Clone, Debug)]
pub struct WorldPrim {
    /// World -> local rotation (transpose of the primitive's orientation).
    pub rot_inv: Matrix3<f32>,
    /// Local -> world rotation.
    pub rot: Matrix3<f32>,
    /// Primitive origin in world coordinates.
    pub origin: V3,
    /// The primitive.
    pub shape: Shape,
}

impl WorldPrim {
    /// Prepares `shape` posed by `pose` (primitive -> world).
    pub fn new(shape: Shape, pose: &Isometry3<f32>) -> Self {
        let rot = *pose.rotation.to_rotation_matrix().matrix();
        WorldPrim { rot_inv: rot.transpose(), rot, origin: pose.translation.vector, shape }
    }

    /// Ray in world coordinates; returns the hit with the local point and local normal.
    #[inline]
    pub fn intersect(&self, o: &V3, d: &V3, t_min: f32, t_max: f32) -> Option<(LocalHit, V3)> {
        let ol = self.rot_inv * (o - self.origin);
        let dl = self.rot_inv * d;
        self.shape.intersect(&ol, &dl, t_min, t_max).map(|h| {
            let pl = ol + dl * h.t;
            (h, pl)
        })
    }

    /// Signed distance of a world point to this primitive.
    pub fn sdf_world(&self, p: &V3) -> f32 {
        self.shape.sdf(&(self.rot_inv * (p - self.origin)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shapes() -> Vec<Shape> {
        vec![
            Shape::Cuboid { half: [0.1, 0.05, 0.02] },
            Shape::Cylinder { radius: 0.04, half_height: 0.06 },
            Shape::Ellipsoid { radii: [0.05, 0.03, 0.04], clip_top: None },
            Shape::Ellipsoid { radii: [0.05, 0.05, 0.05], clip_top: Some(0.01) },
            Shape::Capsule { radius: 0.01, half_length: 0.07 },
            Shape::Torus { major: 0.05, minor: 0.012 },
        ]
    }

    #[test]
    fn hits_lie_on_the_surface_from_many_directions() {
        for s in shapes() {
            let mut hits = 0;
            for i in 0..200 {
                let a = i as f32 * 0.37;
                let b = i as f32 * 0.11 - 1.0;
                let o = V3::new(a.cos() * b.cos(), a.sin() * b.cos(), b.sin()) * 0.5;
                let mut target = V3::new((i % 7) as f32 * 0.004 - 0.012, (i % 5) as f32 * 0.004 - 0.008, 0.0);
                if let Shape::Torus { major, .. } = s {
                    target += V3::new(major * (i as f32).cos(), major * (i as f32).sin(), 0.0);
                }
                let d = (target - o).normalize();
                if let Some(h) = s.intersect(&o, &d, 0.0, 10.0) {
                    hits += 1;
                    let p = o + d * h.t;
                    assert!(s.sdf(&p).abs() < 1e-3, "{s:?} sdf {}", s.sdf(&p));
                    assert!(h.normal.dot(&d) < 0.0, "{s:?} normal faces away");
                }
            }
            assert!(hits > 50, "{s:?} only {hits} hits");
        }
    }

    #[test]
    fn ray_away_from_shape_misses() {
        for s in shapes() {
            let o = V3::new(0.0, 0.0, 1.0);
            assert!(s.intersect(&o, &V3::z(), 0.0, 10.0).is_none());
        }
    }
}
