//! Depth blobs standing out of the table in a whole frame: pixels whose world point lies above
//! the table top, grouped into connected surfaces (neighbours within a depth step), each kept
//! when it rests on the table inside its area, is not taller than an object on a workbench, and
//! stays clear of the robot's base. A flat object the detector never boxes (a breadboard) is
//! still one of them, so the detector can propose its box and report it.

use hri_protocol::Intrinsics;
use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

use crate::centroid::hidden_back_correction;
use hri_protocol::BBox;

/// A disc on the table (world x, y and radius, metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Disc {
    pub x: f64,
    pub y: f64,
    pub radius: f64,
}

/// What counts as an object standing on the table, for [`table_blobs`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BlobConfig {
    /// World height of the table top, metres.
    pub support_z: f64,
    /// Points at least this high above the table are raised, metres: under a flat breadboard's
    /// 1-2 cm, over the depth noise on the table.
    pub min_height: f64,
    /// A blob reaching higher than this is not an object on the table (the arm, a person), metres.
    pub max_height: f64,
    /// The blob's lowest points (trimmed) lie at most this high over the table: it rests on it
    /// (a gripper hovering over the table does not; from straight above only an object's top
    /// shows, so this is not much under the tallest object expected), metres.
    pub max_floor_gap: f64,
    /// The table top's x and y ranges in the world, metres; blobs stand inside them, shrunk by
    /// `edge_margin`.
    pub table_x: (f64, f64),
    pub table_y: (f64, f64),
    pub edge_margin: f64,
    /// Where the robot stands on the table: a blob reaching into one of these discs is the
    /// robot (its arm joins its base).
    pub exclude: Vec<Disc>,
    /// Share of a blob's pixels allowed beyond these limits (depth noise, mixed edge pixels).
    pub outlier_fraction: f64,
    /// Largest depth step between neighbouring pixels of one blob, metres; it grows to
    /// `step_pixels` pixel footprints at the pixel's depth.
    pub max_step: f64,
    pub step_pixels: f64,
    /// Fewest pixels in a blob.
    pub min_pixels: usize,
    /// Smallest and largest horizontal extent of a blob (trimmed), metres.
    pub min_size: f64,
    pub max_size: f64,
    /// Drop blobs touching the image border (something entering the view: a person, the arm).
    pub reject_border: bool,
    /// Quantile trimmed at each end of a blob's extent.
    pub trim: f64,
    /// Lowest centre height above the table, metres (as the centroid's `min_height`).
    pub min_center_height: f64,
    /// Blobs at least this tall get the centroid's hidden-back correction, metres.
    pub tall: f64,
    /// Most blobs returned, the largest first.
    pub max_blobs: usize,
}

impl Default for BlobConfig {
    fn default() -> Self {
        Self {
            support_z: 0.0,
            min_height: 0.004,
            max_height: 0.35,
            max_floor_gap: 0.08,
            // The simulator's table (sim/src/world.rs `Table`).
            table_x: (-0.35, 1.45),
            table_y: (-0.8, 0.8),
            edge_margin: 0.01,
            // The WAM's base at the world origin, as far as its minimum reach.
            exclude: vec![Disc { x: 0.0, y: 0.0, radius: 0.2 }],
            outlier_fraction: 0.02,
            max_step: 0.015,
            step_pixels: 4.0,
            min_pixels: 30,
            min_size: 0.02,
            max_size: 0.6,
            reject_border: true,
            trim: 0.02,
            min_center_height: 0.005,
            tall: 0.04,
            max_blobs: 16,
        }
    }
}

/// One object-like blob.
#[derive(Debug, Clone, PartialEq)]
pub struct Blob {
    /// Box around its pixels.
    pub rect: BBox<f64>,
    /// Indices (`y * width + x`) of its pixels.
    pub pixels: Vec<u32>,
    /// Median depth, metres.
    pub median_depth: f64,
    /// Height of its top over the table (trimmed), metres.
    pub height: f64,
    /// Its centre in the world: the middle of its trimmed horizontal extent, half its height
    /// over the table (at least `min_center_height`).
    pub center: Point3<f64>,
}

impl Blob {
    /// Share of its pixels that lie inside any of `rects`.
    pub fn covered_by(&self, width: u32, rects: &[BBox<f64>]) -> f64 {
        if self.pixels.is_empty() {
            return 0.0;
        }
        let w = width.max(1);
        let inside = self
            .pixels
            .iter()
            .filter(|&&i| {
                let (x, y) = (f64::from(i % w) + 0.5, f64::from(i / w) + 0.5);
                rects.iter().any(|r| x >= r.x1 && x < r.x2 && y >= r.y1 && y < r.y2)
            })
            .count();
        inside as f64 / self.pixels.len() as f64
    }
}

/// The `q` quantile of non-empty `v` (reordered in place; no full sort).
fn quantile(v: &mut [f64], q: f64) -> f64 {
    let i = (((v.len() - 1) as f64 * q).round() as usize).min(v.len() - 1);
    *v.select_nth_unstable_by(i, f64::total_cmp).1
}

/// The blobs standing out of the table in a depth image (`depth_mm`, 0 = invalid) seen with
/// intrinsics `k` from camera pose `pose`, largest first; empty when the sizes disagree.
pub fn table_blobs(k: &Intrinsics, pose: &Isometry3<f64>, depth_mm: &[u16], cfg: &BlobConfig) -> Vec<Blob> {
    let (w, h) = (k.width as usize, k.height as usize);
    if w == 0 || h == 0 || depth_mm.len() != w * h {
        return Vec::new();
    }
    // World point of every raised pixel (depth in the fourth slot), compact, with the slot of
    // each pixel (NONE: not raised). The ray of pixel (u, v) at unit depth is
    // R (x_u, y_v, 1) = row part + x_u R e_x, and its height alone decides, so most pixels
    // (the table) cost a few flops.
    const NONE: u32 = u32::MAX;
    let rot = pose.rotation.to_rotation_matrix();
    let (ex, eye) = (rot * nalgebra::Vector3::x(), pose.translation.vector);
    let xn: Vec<f64> = (0..w).map(|x| (x as f64 + 0.5 - k.cx) / k.fx).collect();
    let z_min = cfg.support_z + cfg.min_height;
    let mut slot = vec![NONE; w * h];
    let mut pts: Vec<[f32; 4]> = Vec::new();
    for y in 0..h {
        let row = rot * nalgebra::Vector3::new(0.0, (y as f64 + 0.5 - k.cy) / k.fy, 1.0);
        for (x, &xu) in xn.iter().enumerate() {
            let d = f64::from(depth_mm[y * w + x]) * 1e-3;
            if !(0.1..=8.0).contains(&d) || eye.z + (row.z + ex.z * xu) * d <= z_min {
                continue;
            }
            let p = eye + (row + ex * xu) * d;
            slot[y * w + x] = pts.len() as u32;
            pts.push([p.x as f32, p.y as f32, p.z as f32, d as f32]);
        }
    }
    let footprint = 1.0 / k.fx.min(k.fy).max(1e-9);
    let step = |d: f64| cfg.max_step.max(cfg.step_pixels * d * footprint);
    let mut seen = vec![false; pts.len()];
    let mut out = Vec::new();
    for start in 0..w * h {
        let s0 = slot[start];
        if s0 == NONE || seen[s0 as usize] {
            continue;
        }
        seen[s0 as usize] = true;
        let mut stack = vec![start];
        let mut comp: Vec<u32> = Vec::new();
        while let Some(i) = stack.pop() {
            comp.push(i as u32);
            let p = pts[slot[i] as usize];
            let (x, y) = (i % w, i / w);
            let neighbours = [
                (x > 0).then(|| i - 1),
                (x + 1 < w).then(|| i + 1),
                (y > 0).then(|| i - w),
                (y + 1 < h).then(|| i + w),
            ];
            for n in neighbours.into_iter().flatten() {
                let sn = slot[n];
                if sn == NONE || seen[sn as usize] {
                    continue;
                }
                let q = pts[sn as usize];
                if f64::from((q[3] - p[3]).abs()) <= step(f64::from(p[3].min(q[3]))) {
                    seen[sn as usize] = true;
                    stack.push(n);
                }
            }
        }
        if comp.len() < cfg.min_pixels {
            continue;
        }
        if let Some(b) = judge(&comp, &|i| pts[slot[i as usize] as usize].map(f64::from), w, h, pose, cfg) {
            out.push(b);
        }
    }
    out.sort_by_key(|b| std::cmp::Reverse(b.pixels.len()));
    out.truncate(cfg.max_blobs);
    out
}

/// The blob of the connected pixels `comp`, or `None` when it is not an object on the table;
/// `point(i)` is the world point and depth of pixel `i`.
fn judge(comp: &[u32], point: &dyn Fn(u32) -> [f64; 4], w: usize, h: usize, pose: &Isometry3<f64>, cfg: &BlobConfig) -> Option<Blob> {
    let (tx0, tx1) = (cfg.table_x.0 + cfg.edge_margin, cfg.table_x.1 - cfg.edge_margin);
    let (ty0, ty1) = (cfg.table_y.0 + cfg.edge_margin, cfg.table_y.1 - cfg.edge_margin);
    // The cheap tests first: the room's walls make components of a good part of the image.
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    let mut outliers = 0usize;
    let allowed = (cfg.outlier_fraction * comp.len() as f64) as usize;
    for &i in comp {
        let p = point(i);
        let (x, y) = (i as usize % w, i as usize / w);
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        let off_table = p[0] < tx0 || p[0] > tx1 || p[1] < ty0 || p[1] > ty1;
        let too_high = p[2] > cfg.support_z + cfg.max_height;
        let robot = cfg.exclude.iter().any(|d| (p[0] - d.x).hypot(p[1] - d.y) < d.radius);
        outliers += usize::from(off_table || too_high || robot);
        if outliers > allowed {
            return None;
        }
    }
    if cfg.reject_border && (x0 == 0 || y0 == 0 || x1 + 1 == w || y1 + 1 == h) {
        return None;
    }
    let mut axes: [Vec<f64>; 4] = [Vec::new(), Vec::new(), Vec::new(), Vec::new()];
    let mut surface = Vec::with_capacity(comp.len());
    for p in comp.iter().map(|&i| point(i)) {
        for (a, v) in axes.iter_mut().zip(p) {
            a.push(v);
        }
        surface.push(Point3::new(p[0], p[1], p[2]));
    }
    if surface.len() < cfg.min_pixels {
        return None;
    }
    let trim = cfg.trim;
    let ext = |a: &mut [f64]| (quantile(a, trim), quantile(a, 1.0 - trim));
    let [ax, ay, az, ad] = &mut axes;
    let ((ax0, ax1), (ay0, ay1)) = (ext(ax), ext(ay));
    let size = (ax1 - ax0).max(ay1 - ay0);
    if size < cfg.min_size || size > cfg.max_size {
        return None;
    }
    let floor = quantile(az, trim) - cfg.support_z;
    if floor > cfg.max_floor_gap {
        return None;
    }
    let height = quantile(az, 1.0 - trim / 4.0) - cfg.support_z;
    let mut c = [(ax0 + ax1) / 2.0, (ay0 + ay1) / 2.0, cfg.support_z + (height / 2.0).max(cfg.min_center_height)];
    if height >= cfg.tall {
        // The top band as the centroid's default takes it.
        hidden_back_correction(&mut c, &surface, cfg.support_z + height - 0.006, &pose.translation.vector, trim);
    }
    let median_depth = quantile(ad, 0.5);
    let rect = BBox::new(x0 as f64, y0 as f64, (x1 + 1) as f64, (y1 + 1) as f64);
    Some(Blob { rect, pixels: comp.to_vec(), median_depth, height, center: Point3::new(c[0], c[1], c[2]) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    /// A camera 1 m above the table point (0.6, 0, 0), looking straight down.
    fn top_view() -> (Intrinsics, Isometry3<f64>) {
        let k = Intrinsics { width: 60, height: 60, fx: 60.0, fy: 60.0, cx: 30.0, cy: 30.0 };
        let pose = Isometry3::from_parts(Translation3::new(0.6, 0.0, 1.0), UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0));
        (k, pose)
    }

    #[test]
    fn a_flat_slab_on_the_table_is_one_blob_with_its_centre_above_the_table() {
        let (k, pose) = top_view();
        let mut depth = vec![1000u16; 60 * 60];
        for y in 20..32 {
            for x in 10..30 {
                depth[y * 60 + x] = 991; // 9 mm tall
            }
        }
        let blobs = table_blobs(&k, &pose, &depth, &BlobConfig::default());
        assert_eq!(blobs.len(), 1, "{blobs:?}");
        let b = &blobs[0];
        assert_eq!(b.rect, BBox::new(10.0, 20.0, 30.0, 32.0));
        assert_eq!(b.pixels.len(), 240);
        assert!((b.height - 0.009).abs() < 1e-6, "{}", b.height);
        assert!((b.center.z - 0.005).abs() < 1e-9, "{}", b.center);
        assert!((b.covered_by(60, &[BBox::new(0.0, 0.0, 60.0, 26.0)]) - 0.5).abs() < 1e-9);
        assert_eq!(table_blobs(&k, &pose, &depth[1..], &BlobConfig::default()), Vec::new(), "bad size");
    }

    #[test]
    fn tall_border_tiny_and_robot_blobs_are_not_objects() {
        let (k, pose) = top_view();
        let mut depth = vec![1000u16; 60 * 60];
        let mut block = |x: std::ops::Range<usize>, y: std::ops::Range<usize>, d: u16| {
            for yy in y {
                for xx in x.clone() {
                    depth[yy * 60 + xx] = d;
                }
            }
        };
        block(5..15, 5..15, 600); // 40 cm tall: an arm
        block(0..8, 40..50, 950); // touching the border: entering the view
        block(45..48, 20..23, 950); // a speck of 9 pixels
        block(25..35, 40..50, 950); // a 5 cm block: the only object
        let found: Vec<BBox<f64>> = table_blobs(&k, &pose, &depth, &BlobConfig::default()).iter().map(|b| b.rect).collect();
        assert_eq!(found, vec![BBox::new(25.0, 40.0, 35.0, 50.0)]);
        // Where the robot stands nothing is an object.
        let cfg = BlobConfig { exclude: vec![Disc { x: 0.6, y: 0.0, radius: 0.3 }], ..Default::default() };
        assert!(table_blobs(&k, &pose, &depth, &cfg).is_empty());
        // Off the table neither.
        let cfg = BlobConfig { table_x: (0.7, 1.4), ..Default::default() };
        assert!(table_blobs(&k, &pose, &depth, &cfg).is_empty());
    }
}
