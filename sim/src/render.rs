//! Ray-casting RGB-D renderer: one primary ray per pixel, Lambert + Blinn-Phong shading under
//! a directional light with hard shadows, z-depth in metres, instance masks and ground-truth
//! boxes from the visible pixels. Rows are rendered in parallel with rayon; the output depends
//! only on the world and the camera (byte-identical for the same seed).

use crate::camera::Camera;
use crate::geometry::{Shape, WorldPrim, V3};
use crate::material::{hash3, Material};
use crate::world::World;
use hri_protocol::BBox;
use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// An RGB-D image: interleaved RGB u8 and z-depth in metres (0 = no return), row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbdImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// RGB, 3 bytes per pixel.
    pub rgb: Vec<u8>,
    /// Depth along the optical axis, metres.
    pub depth: Vec<f32>,
}

impl RgbdImage {
    /// Depth in millimetres as a Kinect writes it (0 = invalid, saturates at 65535).
    pub fn depth_mm(&self) -> Vec<u16> {
        self.depth
            .iter()
            .map(|&d| if d.is_finite() && d > 0.0 { (d * 1000.0).round().min(65535.0) as u16 } else { 0 })
            .collect()
    }
}

/// Ground truth of one object in one frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GtObject {
    /// Class label.
    pub class_name: String,
    /// Catalog class id.
    pub class_id: u32,
    /// Instance id within the world (also its value in the instance mask).
    pub instance_id: u32,
    /// Object box centre -> world.
    pub pose: Isometry3<f64>,
    /// Half extents of the 3D box, object frame.
    pub half_extents: Vector3<f64>,
    /// Tight box around the visible pixels.
    pub bbox: BBox<f64>,
    /// Visible pixels over the pixels it would cover unoccluded and untruncated.
    pub visible_fraction: f64,
    /// Number of visible pixels.
    pub visible_pixels: u32,
}

/// One rendered frame with its ground truth.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// The RGB-D image.
    pub image: RgbdImage,
    /// Per pixel: instance id of the visible object, 0 for table, room and fixtures.
    pub instance_mask: Vec<u16>,
    /// Objects visible enough to annotate (at least `min_visible_fraction`).
    pub objects: Vec<GtObject>,
    /// Every object with at least one visible pixel, including those dropped from `objects`.
    pub all_visible: Vec<GtObject>,
}

/// Renderer settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RenderConfig {
    /// Cast shadow rays.
    pub shadows: bool,
    /// Amplitude of per-pixel sensor noise in RGB levels (0 = none).
    pub rgb_noise: f32,
    /// Objects less visible than this get no box.
    pub min_visible_fraction: f64,
}

impl Default for RenderConfig {
    fn default() -> Self {
        RenderConfig { shadows: true, rgb_noise: 2.0, min_visible_fraction: 0.2 }
    }
}

/// The RGB-D renderer.
#[derive(Clone, Debug, Default)]
pub struct Renderer {
    /// Settings.
    pub config: RenderConfig,
}

struct RObj<'a> {
    prims: Vec<RPrim<'a>>,
    center: V3,
    radius2: f32,
    /// Screen rectangle [x0, y0, x1, y1) that may contain the object.
    rect: [i32; 4],
    /// Index into the world's objects, None for scenery.
    gt: Option<usize>,
    /// Casts shadows (objects and fixtures; the table and its legs do not).
    caster: bool,
}

/// One primitive of an object with what the primary rays need precomputed.
struct RPrim<'a> {
    prim: WorldPrim,
    mat: &'a Material,
    /// Screen rectangle [x0, y0, x1, y1) that may contain the primitive.
    rect: [i32; 4],
    /// The camera centre in the primitive's frame (the common origin of every primary ray).
    eye_local: V3,
}

#[derive(Clone, Copy)]
struct Hit {
    t: f32,
    obj: usize,
    prim: usize,
    pl: V3,
    nl: V3,
}

const NONE: usize = usize::MAX;

/// Per-object pixel statistics: visible, unoccluded, min x, max x, min y, max y.
type Stats = Vec<[u32; 6]>;

fn merge(mut a: Stats, b: Stats) -> Stats {
    for (x, y) in a.iter_mut().zip(b) {
        x[0] += y[0];
        x[1] += y[1];
        x[2] = x[2].min(y[2]);
        x[3] = x[3].max(y[3]);
        x[4] = x[4].min(y[4]);
        x[5] = x[5].max(y[5]);
    }
    a
}

impl Renderer {
    /// Renderer with the given settings.
    pub fn new(config: RenderConfig) -> Self {
        Renderer { config }
    }

    /// Renders `world` seen by `camera`.
    pub fn render(&self, world: &World, camera: &Camera) -> Frame {
        let k = camera.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        let objs = prepare(world, camera);
        let n_gt = world.objects.len();
        let rot = camera.pose.rotation.to_rotation_matrix().matrix().cast::<f32>();
        let eye: V3 = camera.pose.translation.vector.cast::<f32>();
        let light = world.light.direction.normalize().cast::<f32>();
        let lc = world.light.color;
        let (amb, dif) = (world.light.ambient as f32, world.light.intensity as f32);
        let room_min = world.room.min.cast::<f32>();
        let room_max = world.room.max.cast::<f32>();
        let room_lo = [room_min.x - eye.x, room_min.y - eye.y, room_min.z - eye.z];
        let room_hi = [room_max.x - eye.x, room_max.y - eye.y, room_max.z - eye.z];
        let noise_seed = (world.seed as u32) ^ ((world.seed >> 32) as u32).wrapping_mul(0x9E37_79B9);
        let cfg = &self.config;
        let grid = ShadowGrid::new(&objs, &light);

        let mut rgb = vec![0u8; w * h * 3];
        let mut depth = vec![0f32; w * h];
        let mut mask = vec![0u16; w * h];
        let dxs: Vec<f32> = (0..w).map(|u| ((u as f64 + 0.5 - k.cx) / k.fx) as f32).collect();
        let init: Stats = vec![[0, 0, u32::MAX, 0, u32::MAX, 0]; n_gt];

        let stats = rgb
            .par_chunks_mut(w * 3)
            .zip(depth.par_chunks_mut(w))
            .zip(mask.par_chunks_mut(w))
            .enumerate()
            .map(|(v, ((rgb_row, depth_row), mask_row))| {
                let mut st = init.clone();
                let vi = v as i32;
                let cand: Vec<(usize, &RObj)> = objs.iter().enumerate().filter(|(_, o)| o.rect[1] <= vi && vi < o.rect[3]).collect();
                let dy = ((v as f64 + 0.5 - k.cy) / k.fy) as f32;
                let pixels = dxs.iter().zip(rgb_row.chunks_exact_mut(3)).zip(depth_row.iter_mut()).zip(mask_row.iter_mut());
                for (u, (((&dx, px), depth_px), mask_px)) in pixels.enumerate() {
                    let dc = V3::new(dx, dy, 1.0);
                    let inv_len = 1.0 / dc.norm();
                    let d = rot * (dc * inv_len);
                    let (room_t, room_n) = room_exit(&d, &room_lo, &room_hi);
                    let mut best = Hit { t: room_t, obj: NONE, prim: 0, pl: V3::zeros(), nl: room_n };
                    let ui = u as i32;
                    for &(oi, o) in &cand {
                        if ui < o.rect[0] || ui >= o.rect[2] {
                            continue;
                        }
                        let oc = eye - o.center;
                        let b = oc.dot(&d);
                        let c = oc.norm_squared() - o.radius2;
                        let disc = b * b - c;
                        if disc < 0.0 || -b + disc.sqrt() < 0.0 {
                            continue;
                        }
                        let limit = if o.gt.is_some() { f32::INFINITY } else { best.t };
                        let mut ob = Hit { t: limit, obj: NONE, prim: 0, pl: V3::zeros(), nl: V3::zeros() };
                        for (pi, p) in o.prims.iter().enumerate() {
                            if ui < p.rect[0] || ui >= p.rect[2] || vi < p.rect[1] || vi >= p.rect[3] {
                                continue;
                            }
                            // WorldPrim::intersect with the ray origin's local image precomputed.
                            let dl = p.prim.rot_inv * d;
                            if let Some(lh) = p.prim.shape.intersect(&p.eye_local, &dl, 1e-4, ob.t) {
                                ob = Hit { t: lh.t, obj: oi, prim: pi, pl: p.eye_local + dl * lh.t, nl: lh.normal };
                            }
                        }
                        if ob.obj == NONE {
                            continue;
                        }
                        if let Some(g) = o.gt {
                            st[g][1] += 1;
                        }
                        if ob.t < best.t {
                            best = ob;
                        }
                    }
                    let (albedo, n, spec) = if best.obj == NONE {
                        let p = eye + d * best.t;
                        let m = if best.nl.z > 0.5 { &world.room.floor } else { &world.room.wall };
                        (m.albedo(&p, &best.nl), best.nl, m.specular)
                    } else {
                        let o = &objs[best.obj];
                        let RPrim { prim: p, mat: m, .. } = &o.prims[best.prim];
                        if let Some(g) = o.gt {
                            let s = &mut st[g];
                            s[0] += 1;
                            s[2] = s[2].min(u as u32);
                            s[3] = s[3].max(u as u32);
                            s[4] = s[4].min(v as u32);
                            s[5] = s[5].max(v as u32);
                            *mask_px = world.objects[g].instance_id as u16;
                        }
                        (m.albedo(&best.pl, &best.nl), p.rot * best.nl, m.specular)
                    };
                    let hit_p = eye + d * best.t;
                    let ndl = n.dot(&light);
                    let mut lit = 0.0;
                    let mut spec_term = 0.0;
                    if ndl > 0.0 {
                        let shadowed = cfg.shadows && occluded(&objs, &grid, &(hit_p + n * 2e-3), &light);
                        if !shadowed {
                            lit = ndl * dif;
                            let hv = (light - d).normalize();
                            let nh = n.dot(&hv).max(0.0);
                            let nh2 = nh * nh;
                            let nh8 = nh2 * nh2 * nh2 * nh2;
                            spec_term = spec * dif * nh8 * nh8 * nh8 * nh8;
                        }
                    }
                    let shade = amb + lit;
                    let hsh = if cfg.rgb_noise > 0.0 { hash3(u as i32, v as i32, 0, noise_seed) } else { 0 };
                    for (ch, out) in px.iter_mut().enumerate() {
                        let mut c = albedo[ch] * lc[ch] * shade + spec_term;
                        c = c.clamp(0.0, 1.0) * 255.0;
                        if cfg.rgb_noise > 0.0 {
                            let bits = (hsh >> (10 * ch)) & 0x3ff;
                            c += cfg.rgb_noise * (bits as f32 / 511.5 - 1.0);
                        }
                        // Through i32: the same value as `as u8` for [0, 255] and NaN, without u8 saturation.
                        *out = (c + 0.5).clamp(0.0, 255.0) as i32 as u8;
                    }
                    *depth_px = best.t * inv_len;
                }
                st
            })
            .reduce(|| init.clone(), merge);

        let mut objects = Vec::new();
        let mut all_visible = Vec::new();
        for (g, s) in stats.iter().enumerate() {
            if s[0] == 0 {
                continue;
            }
            let o = &world.objects[g];
            let vis = s[0] as f64 / s[1].max(1) as f64 * in_image_fraction(camera, o.pose, &o.half_extents());
            let gt = GtObject {
                class_name: o.class_name.clone(),
                class_id: o.class_id,
                instance_id: o.instance_id,
                pose: o.pose,
                half_extents: o.half_extents(),
                bbox: BBox::new(s[2] as f64, s[4] as f64, (s[3] + 1) as f64, (s[5] + 1) as f64),
                visible_fraction: vis,
                visible_pixels: s[0],
            };
            if vis >= cfg.min_visible_fraction {
                objects.push(gt.clone());
            }
            all_visible.push(gt);
        }
        Frame { image: RgbdImage { width: k.width, height: k.height, rgb, depth }, instance_mask: mask, objects, all_visible }
    }
}

/// Shadow casters binned by where their bounding spheres fall in a plane perpendicular to the
/// light: a shadow ray from `p` can only hit casters listed in the cell `p` projects to.
struct ShadowGrid {
    e1: V3,
    e2: V3,
    x0: f32,
    y0: f32,
    inv_cell: f32,
    n: usize,
    /// Start of each cell's run in `items` (n * n + 1 entries).
    start: Vec<u32>,
    /// Caster indices into the renderer's object list, ascending within a cell.
    items: Vec<u32>,
}

/// Cells per side of the shadow grid.
const SHADOW_CELLS: usize = 48;

impl ShadowGrid {
    fn new(objs: &[RObj], l: &V3) -> Self {
        let helper = if l.x.abs() < 0.9 { V3::x() } else { V3::y() };
        let e1 = l.cross(&helper).normalize();
        let e2 = l.cross(&e1);
        // Disks in light space, widened so rounding in the projections can never drop a caster.
        let disks: Vec<(u32, f32, f32, f32)> = objs
            .iter()
            .enumerate()
            .filter(|(_, o)| o.caster)
            .map(|(i, o)| (i as u32, o.center.dot(&e1), o.center.dot(&e2), o.radius2.sqrt() * 1.01 + 1e-3))
            .collect();
        let mut lo = (f32::INFINITY, f32::INFINITY);
        let mut hi = (f32::NEG_INFINITY, f32::NEG_INFINITY);
        for &(_, x, y, r) in &disks {
            lo = (lo.0.min(x - r), lo.1.min(y - r));
            hi = (hi.0.max(x + r), hi.1.max(y + r));
        }
        let n = SHADOW_CELLS;
        let span = (hi.0 - lo.0).max(hi.1 - lo.1).max(1e-3);
        let inv_cell = n as f32 / span;
        let cell = |v: f32, o: f32| (((v - o) * inv_cell).floor().max(0.0) as usize).min(n - 1);
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); n * n];
        for &(i, x, y, r) in &disks {
            for cy in cell(y - r, lo.1)..=cell(y + r, lo.1) {
                for cx in cell(x - r, lo.0)..=cell(x + r, lo.0) {
                    lists[cy * n + cx].push(i);
                }
            }
        }
        let mut start = Vec::with_capacity(n * n + 1);
        let mut items = Vec::new();
        for l in &lists {
            start.push(items.len() as u32);
            items.extend_from_slice(l);
        }
        start.push(items.len() as u32);
        ShadowGrid { e1, e2, x0: lo.0, y0: lo.1, inv_cell, n, start, items }
    }

    /// Casters whose widened disk may contain the projection of `p`.
    #[inline]
    fn candidates(&self, p: &V3) -> &[u32] {
        let fx = (p.dot(&self.e1) - self.x0) * self.inv_cell;
        let fy = (p.dot(&self.e2) - self.y0) * self.inv_cell;
        let n = self.n as f32;
        // Also false for NaN.
        if !(fx >= 0.0 && fy >= 0.0 && fx < n && fy < n) {
            return &[];
        }
        let c = fy as usize * self.n + fx as usize;
        &self.items[self.start[c] as usize..self.start[c + 1] as usize]
    }
}

/// Any caster between `p` and the light `l`.
fn occluded(objs: &[RObj], grid: &ShadowGrid, p: &V3, l: &V3) -> bool {
    for &i in grid.candidates(p) {
        let o = &objs[i as usize];
        let oc = p - o.center;
        let b = oc.dot(l);
        let c = oc.norm_squared() - o.radius2;
        if c > 0.0 && (b > 0.0 || b * b < c) {
            continue;
        }
        if o.prims.iter().any(|pr| pr.prim.intersect(p, l, 1e-4, f32::INFINITY).is_some()) {
            return true;
        }
    }
    false
}

/// Where a ray from inside the room leaves it, with the inward normal of that face; `lo` and
/// `hi` are the room's corners relative to the ray origin. Ties go to the lower axis.
#[inline]
fn room_exit(d: &V3, lo: &[f32; 3], hi: &[f32; 3]) -> (f32, V3) {
    #[inline(always)]
    fn axis(d: f32, lo: f32, hi: f32) -> (f32, f32) {
        if d.abs() < 1e-12 {
            (f32::INFINITY, 0.0)
        } else if d > 0.0 {
            (hi / d, -1.0)
        } else {
            (lo / d, 1.0)
        }
    }
    let (tx, sx) = axis(d.x, lo[0], hi[0]);
    let (ty, sy) = axis(d.y, lo[1], hi[1]);
    let (tz, sz) = axis(d.z, lo[2], hi[2]);
    let mut best = f32::INFINITY;
    let mut n = V3::z();
    if tx < best {
        best = tx;
        n = V3::new(sx, 0.0, 0.0);
    }
    if ty < best {
        best = ty;
        n = V3::new(0.0, sy, 0.0);
    }
    if tz < best {
        best = tz;
        n = V3::new(0.0, 0.0, sz);
    }
    (best.max(0.0), n)
}

/// Fraction of the object's projected 3D box that lies inside the image (1 if it crosses
/// the camera plane).
fn in_image_fraction(cam: &Camera, pose: Isometry3<f64>, half: &Vector3<f64>) -> f64 {
    let mut lo = (f64::INFINITY, f64::INFINITY);
    let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for c in corners(half) {
        match cam.project_world(&(pose * c)) {
            Some((u, v, z)) if z > 1e-3 => {
                lo = (lo.0.min(u), lo.1.min(v));
                hi = (hi.0.max(u), hi.1.max(v));
            }
            _ => return 1.0,
        }
    }
    let (w, h) = (cam.intrinsics.width as f64, cam.intrinsics.height as f64);
    let full = (hi.0 - lo.0) * (hi.1 - lo.1);
    let cw = (hi.0.min(w) - lo.0.max(0.0)).max(0.0);
    let ch = (hi.1.min(h) - lo.1.max(0.0)).max(0.0);
    if full <= 0.0 {
        1.0
    } else {
        (cw * ch / full).clamp(0.0, 1.0)
    }
}

fn corners(half: &Vector3<f64>) -> [Point3<f64>; 8] {
    let mut out = [Point3::origin(); 8];
    for (i, c) in out.iter_mut().enumerate() {
        let sx = if i & 1 == 0 { -1.0 } else { 1.0 };
        let sy = if i & 2 == 0 { -1.0 } else { 1.0 };
        let sz = if i & 4 == 0 { -1.0 } else { 1.0 };
        *c = Point3::new(sx * half.x, sy * half.y, sz * half.z);
    }
    out
}

fn prepare<'a>(world: &'a World, camera: &Camera) -> Vec<RObj<'a>> {
    let mut out = Vec::new();
    let table_mat = &world.table.material;
    static LEG: std::sync::OnceLock<Material> = std::sync::OnceLock::new();
    let leg_mat = LEG.get_or_init(|| Material::plain([0.3, 0.3, 0.32]).shiny(0.3));
    let t = &world.table;
    let (cx, cy) = ((t.x.0 + t.x.1) / 2.0, (t.y.0 + t.y.1) / 2.0);
    let (hx, hy) = ((t.x.1 - t.x.0) / 2.0, (t.y.1 - t.y.0) / 2.0);
    let top = Shape::Cuboid { half: [hx as f32, hy as f32, 0.02] };
    out.push(make(vec![(top, Isometry3::translation(cx, cy, -0.02), table_mat)], None, false, camera));
    let leg_h = (-world.room.min.z - 0.04) / 2.0;
    for (sx, sy) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
        let leg = Shape::Cuboid { half: [0.025, 0.025, leg_h as f32] };
        let pose = Isometry3::translation(cx + sx * (hx - 0.06), cy + sy * (hy - 0.06), -0.04 - leg_h);
        out.push(make(vec![(leg, pose, leg_mat)], None, false, camera));
    }
    for f in &world.fixtures {
        out.push(make(vec![(f.placed.shape.clone(), f.placed.pose.cast::<f64>(), &f.material)], None, true, camera));
    }
    for (g, o) in world.objects.iter().enumerate() {
        let prims = o.model.parts.iter().map(|p| (p.placed.shape.clone(), o.pose * p.placed.pose.cast::<f64>(), &p.material)).collect();
        out.push(make(prims, Some(g), true, camera));
    }
    out
}

fn make<'a>(parts: Vec<(Shape, Isometry3<f64>, &'a Material)>, gt: Option<usize>, caster: bool, camera: &Camera) -> RObj<'a> {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    let mut prims = Vec::with_capacity(parts.len());
    let eye: V3 = camera.pose.translation.vector.cast::<f32>();
    for (shape, pose, mat) in parts {
        let h = shape.half_extents().cast::<f64>();
        let e = pose.rotation.to_rotation_matrix().matrix().abs() * h;
        lo = lo.inf(&(pose.translation.vector - e));
        hi = hi.sup(&(pose.translation.vector + e));
        let prim = WorldPrim::new(shape, &pose.cast::<f32>());
        let eye_local = prim.rot_inv * (eye - prim.origin);
        let rect = screen_rect(camera, &pose.translation.vector, &e);
        prims.push(RPrim { prim, mat, rect, eye_local });
    }
    let center = (lo + hi) * 0.5;
    let half = (hi - lo) * 0.5;
    let r = half.norm() * 1.001 + 1e-4;
    let rect = screen_rect(camera, &center, &half);
    RObj { prims, center: center.cast::<f32>(), radius2: (r * r) as f32, rect, gt, caster }
}

/// Pixel rectangle [x0, y0, x1, y1) holding the projection of the world-axis-aligned box
/// `center +- half` (with a pixel of margin); the whole image when the box reaches behind
/// the camera.
fn screen_rect(camera: &Camera, center: &Vector3<f64>, half: &Vector3<f64>) -> [i32; 4] {
    let k = camera.intrinsics;
    let full = [0, 0, k.width as i32, k.height as i32];
    let mut rect = [i32::MAX, i32::MAX, i32::MIN, i32::MIN];
    for c in corners(half) {
        let pw = Point3::from(center + c.coords);
        match camera.project_world(&pw) {
            Some((u, v, z)) if z > 0.01 => {
                rect[0] = rect[0].min(u.floor() as i32 - 1);
                rect[1] = rect[1].min(v.floor() as i32 - 1);
                rect[2] = rect[2].max(u.ceil() as i32 + 2);
                rect[3] = rect[3].max(v.ceil() as i32 + 2);
            }
            _ => return full,
        }
    }
    [rect[0].max(0), rect[1].max(0), rect[2].min(full[2]), rect[3].min(full[3])]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Intrinsics;
    use crate::world::{ClassSet, WorldConfig};

    /// Any caster between `p` and the light, testing every caster (what the grid culls).
    fn occluded_brute(objs: &[RObj], p: &V3, l: &V3) -> bool {
        objs.iter().filter(|o| o.caster).any(|o| o.prims.iter().any(|pr| pr.prim.intersect(p, l, 1e-4, f32::INFINITY).is_some()))
    }

    #[test]
    fn shadow_grid_never_drops_an_occluder() {
        let cfg = WorldConfig { classes: ClassSet::All, min_objects: 12, max_objects: 12, robot_base: true };
        let cam = Camera::fixed(Intrinsics::square(64));
        let (mut shadowed, mut n) = (0, 0);
        for seed in 0..4 {
            let world = World::random(seed, &cfg).expect("world");
            let objs = prepare(&world, &cam);
            let light = world.light.direction.normalize().cast::<f32>();
            let grid = ShadowGrid::new(&objs, &light);
            // Points on and above the table, on a lattice fine enough to graze objects' edges.
            for i in 0..120 {
                for j in 0..120 {
                    for z in [0.002f32, 0.03, 0.08] {
                        let p = V3::new(0.2 + i as f32 * 0.006, -0.6 + j as f32 * 0.01, z);
                        let a = occluded(&objs, &grid, &p, &light);
                        assert_eq!(a, occluded_brute(&objs, &p, &light), "seed {seed} point {p:?}");
                        shadowed += usize::from(a);
                        n += 1;
                    }
                }
            }
        }
        assert!(shadowed > n / 50, "only {shadowed} of {n} points in shadow: the test would not see a dropped caster");
    }
}
