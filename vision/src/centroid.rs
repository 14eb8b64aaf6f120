//! 3D centroid of an image box: robust depth (median over the box's inner region, invalid
//! depth ignored), back-projection through the intrinsics, transform to the world with the
//! camera pose, then the midpoint of the object's visible 3D extent.
//!
//! The visible surface lies in front of the object's centre; the midpoint of the trimmed
//! world-frame extent of the object's surface points (above the support plane, so the table
//! around the object does not count) puts the centre back inside the object: from above, the
//! top face spans the whole footprint and the front face reaches the table. The surface is
//! grown in the image from the inner region's median depth across small depth steps between
//! neighbours, so an object lying along the view (long in depth, short in the image) keeps
//! its far end and an object behind it in the box does not join.
//! A tall object hides its back half; there the horizontal centre along the view is taken no
//! nearer than the middle of its top (the top of a sphere, a bottle's cap, a cup's rim lie
//! over the centre and are seen whole from above).

use hri_protocol::{BBox, CameraFrame, Intrinsics};
use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};


/// Why no centroid could be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CentroidError {
    #[error("the frame has no depth image")]
    NoDepth,
    #[error("depth image has {got} values for {expected} pixels")]
    DepthSize { got: usize, expected: usize },
    #[error("box {0:?} is not finite or has no area")]
    BadBox(BBox),
    #[error("box {0:?} lies outside the {1}x{2} image")]
    OutsideImage(BBox, u32, u32),
    #[error("only {valid} valid depth readings in the box's inner region, {needed} needed")]
    TooFewValid { valid: usize, needed: usize },
}

/// Parameters of [`centroid`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CentroidConfig {
    /// Side fraction of the box whose depth gives the median.
    pub inner: f64,
    /// Fewest valid readings in the inner region, as a fraction of its pixels.
    pub min_valid_fraction: f64,
    /// Fewest valid readings in the inner region, absolute.
    pub min_valid: usize,
    /// Readings outside this range (metres) count as invalid.
    pub depth_range: (f64, f64),
    /// Points farther than this from the median depth, in units of the box's metric size,
    /// belong to the background.
    pub band_scale: f64,
    /// Smallest depth band, metres.
    pub band_min: f64,
    /// World height of the support plane (the table top); points within `support_margin` of
    /// it or below are not the object. `None` when nothing is known about the scene.
    pub support_z: Option<f64>,
    pub support_margin: f64,
    /// Quantile trimmed at each end of the extent on every axis.
    pub trim: f64,
    /// Smallest depth step (metres) allowed between neighbouring pixels of one surface; the
    /// step grows to six pixel footprints at the median depth.
    pub max_gap: f64,
    /// Objects at least this tall above the support (metres) get the hidden-back correction.
    pub tall: f64,
    /// Points within this height of the top (metres) are the top whose middle is used.
    pub top_band: f64,
    /// Lowest centroid height above the support plane, metres: the centre of a thin or flat
    /// object is never on or below the table (the arm refuses targets below it).
    pub min_height: f64,
}

impl Default for CentroidConfig {
    fn default() -> Self {
        Self {
            inner: 0.5,
            min_valid_fraction: 0.1,
            min_valid: 5,
            depth_range: (0.1, 8.0),
            band_scale: 1.0,
            band_min: 0.03,
            support_z: Some(0.0),
            support_margin: 0.004,
            trim: 0.02,
            max_gap: 0.02,
            tall: 0.04,
            top_band: 0.006,
            min_height: 0.005,
        }
    }
}

/// A centroid with what it was computed from.
#[derive(Debug, Clone, PartialEq)]
pub struct Centroid {
    /// World frame.
    pub world: Point3<f64>,
    /// Median depth of the inner region, metres.
    pub median_depth: f64,
    /// Valid readings over pixels in the inner region.
    pub valid_fraction: f64,
    /// Surface points the extent was taken over.
    pub points: usize,
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// The 3D centroid of the object in `bbox` of `frame`, in the world frame.
pub fn centroid(frame: &CameraFrame, bbox: &BBox, cfg: &CentroidConfig) -> Result<Centroid, CentroidError> {
    centroid_raw(&frame.intrinsics, &frame.pose, &frame.depth_mm, bbox, cfg)
}

/// [`centroid`] on the parts of a frame.
pub fn centroid_raw(
    k: &Intrinsics,
    pose: &Isometry3<f64>,
    depth_mm: &[u16],
    bbox: &BBox,
    cfg: &CentroidConfig,
) -> Result<Centroid, CentroidError> {
    if depth_mm.is_empty() {
        return Err(CentroidError::NoDepth);
    }
    let (w, h) = (k.width as usize, k.height as usize);
    if depth_mm.len() != w * h {
        return Err(CentroidError::DepthSize { got: depth_mm.len(), expected: w * h });
    }
    let r = bbox.to_f64();
    if !r.is_finite() || r.area() <= 0.0 {
        return Err(CentroidError::BadBox(*bbox));
    }
    let clipped = r.clip(f64::from(k.width), f64::from(k.height));
    let (xs, ys) = clipped.pixel_ranges();
    if xs.is_empty() || ys.is_empty() {
        return Err(CentroidError::OutsideImage(*bbox, k.width, k.height));
    }
    let depth_of = |x: usize, y: usize| -> Option<f64> {
        let d = f64::from(depth_mm[y * w + x]) * 1e-3;
        (d >= cfg.depth_range.0 && d <= cfg.depth_range.1).then_some(d)
    };

    let (ixs, iys) = r.scaled(cfg.inner.clamp(0.05, 1.0)).clip(f64::from(k.width), f64::from(k.height)).pixel_ranges();
    let (ixs, iys) = if ixs.is_empty() || iys.is_empty() { (xs.clone(), ys.clone()) } else { (ixs, iys) };
    let inner_pixels = ixs.len() * iys.len();
    let (ixs_c, iys_c) = (ixs.clone(), iys.clone());
    let mut inner: Vec<f64> = iys.flat_map(|y| ixs.clone().map(move |x| (x, y))).filter_map(|(x, y)| depth_of(x, y)).collect();
    let needed = cfg.min_valid.max((cfg.min_valid_fraction * inner_pixels as f64).ceil() as usize).min(inner_pixels.max(1));
    if inner.len() < needed {
        return Err(CentroidError::TooFewValid { valid: inner.len(), needed });
    }
    inner.sort_by(f64::total_cmp);
    let median = quantile(&inner, 0.5);

    let metric = clipped.width().max(clipped.height()) * median / k.fx.min(k.fy);
    // A generous band (a box seen along the table can hide a long depth range) bounds the
    // region grown from the median.
    let band = (cfg.band_scale * metric).max(cfg.band_min) * 3.0;
    let (x0, y0) = (xs.start, ys.start);
    let (bw, bh) = (xs.len(), ys.len());
    let mut cells: Vec<Option<(f64, Point3<f64>)>> = vec![None; bw * bh];
    for y in ys.clone() {
        for x in xs.clone() {
            let Some(d) = depth_of(x, y) else { continue };
            if (d - median).abs() > band {
                continue;
            }
            let p = pose * k.back_project(x as f64 + 0.5, y as f64 + 0.5, d);
            if cfg.support_z.is_some_and(|z0| p.z <= z0 + cfg.support_margin) {
                continue;
            }
            cells[(y - y0) * bw + (x - x0)] = Some((d, p));
        }
    }
    // Depth step allowed between neighbours: a surface seen at a grazing angle changes depth
    // by several pixel footprints per pixel.
    let step = cfg.max_gap.max(6.0 * median / k.fx.min(k.fy));
    let mut surface = grow(&cells, bw, bh, (ixs_c.clone(), iys_c.clone(), x0, y0), median, step);
    let valid_fraction = inner.len() as f64 / inner_pixels.max(1) as f64;
    if surface.len() < cfg.min_valid {
        // A thin object over the table: the inner median is the table behind or under it, so
        // seed the surface from the median depth of what stands above the support in the
        // inner region instead (not the whole box: a loose box reaches other objects).
        if let Some(raised) = raised_median(&cells, bw, bh, (&ixs_c, &iys_c, x0, y0)) {
            surface = grow(&cells, bw, bh, (ixs_c, iys_c, x0, y0), raised, step);
        }
    }
    if surface.len() < cfg.min_valid {
        // Nothing stands above the support plane: the inner median ray (the table under a flat
        // object gives its place), no lower than `min_height` over the support.
        let (cu, cv) = r.center();
        let mut world = pose * k.back_project(cu, cv, median);
        if let Some(z0) = cfg.support_z {
            world.z = world.z.max(z0 + cfg.min_height);
        }
        return Ok(Centroid { world, median_depth: median, valid_fraction, points: inner.len() });
    }
    let n = surface.len();
    let mut pts: [Vec<f64>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    for p in &surface {
        for (a, v) in pts.iter_mut().zip([p.x, p.y, p.z]) {
            a.push(v);
        }
    }
    let mut c = [0.0; 3];
    let mut top = f64::NEG_INFINITY;
    for (axis, a) in pts.iter_mut().enumerate() {
        a.sort_by(f64::total_cmp);
        let (lo, hi) = (quantile(a, cfg.trim), quantile(a, 1.0 - cfg.trim));
        c[axis] = (lo + hi) / 2.0;
        if axis == 2 {
            // The top is small on round objects: trim it less than the other ends.
            top = quantile(a, 1.0 - cfg.trim / 4.0);
            if let Some(z0) = cfg.support_z {
                // Resting on the support: the bottom is the plane, not the lowest visible point.
                if lo - z0 < 0.03 {
                    c[2] = (z0 + top) / 2.0;
                }
            }
        }
    }
    if let Some(z0) = cfg.support_z {
        if top - z0 >= cfg.tall {
            hidden_back_correction(&mut c, &surface, top - cfg.top_band, &pose.translation.vector, cfg.trim);
        }
        c[2] = c[2].max(z0 + cfg.min_height);
    }
    Ok(Centroid { world: Point3::new(c[0], c[1], c[2]), median_depth: median, valid_fraction, points: n })
}

/// Median depth of the cells in the given ranges that stand above the support, if any do.
fn raised_median(
    cells: &[Option<(f64, Point3<f64>)>],
    bw: usize,
    bh: usize,
    (ixs, iys, x0, y0): (&std::ops::Range<usize>, &std::ops::Range<usize>, usize, usize),
) -> Option<f64> {
    let mut d: Vec<f64> = iys
        .clone()
        .flat_map(|y| ixs.clone().map(move |x| (x.wrapping_sub(x0), y.wrapping_sub(y0))))
        .filter(|&(i, j)| i < bw && j < bh)
        .filter_map(|(i, j)| cells[j * bw + i].map(|(d, _)| d))
        .collect();
    if d.is_empty() {
        return None;
    }
    d.sort_by(f64::total_cmp);
    Some(quantile(&d, 0.5))
}

/// The surface connected to the inner region's median depth: seeds are inner pixels within
/// `step` of the median; a pixel joins when one within two pixels of it has joined and their
/// depths differ by at most `step` per pixel of distance (two-pixel reach bridges dropouts).
fn grow(
    cells: &[Option<(f64, Point3<f64>)>],
    bw: usize,
    bh: usize,
    (ixs, iys, x0, y0): (std::ops::Range<usize>, std::ops::Range<usize>, usize, usize),
    median: f64,
    step: f64,
) -> Vec<Point3<f64>> {
    let mut seen = vec![false; cells.len()];
    let mut queue = Vec::new();
    for y in iys {
        for x in ixs.clone() {
            let (i, j) = (x.wrapping_sub(x0), y.wrapping_sub(y0));
            if i >= bw || j >= bh {
                continue;
            }
            let c = j * bw + i;
            if let Some((d, _)) = cells[c] {
                if (d - median).abs() <= step && !seen[c] {
                    seen[c] = true;
                    queue.push(c);
                }
            }
        }
    }
    let mut out = Vec::new();
    while let Some(c) = queue.pop() {
        let Some((d, p)) = cells[c] else { continue };
        out.push(p);
        let (i, j) = ((c % bw) as isize, (c / bw) as isize);
        for dj in -2isize..=2 {
            for di in -2isize..=2 {
                let (ni, nj) = (i + di, j + dj);
                if ni < 0 || nj < 0 || ni >= bw as isize || nj >= bh as isize {
                    continue;
                }
                let n = nj as usize * bw + ni as usize;
                if seen[n] {
                    continue;
                }
                if let Some((dn, _)) = cells[n] {
                    if (dn - d).abs() <= step * di.abs().max(dj.abs()) as f64 {
                        seen[n] = true;
                        queue.push(n);
                    }
                }
            }
        }
    }
    out
}

/// Moves the horizontal centre `c` away from the camera at `eye`, along the horizontal viewing
/// direction, to the middle of the points at least `top_z` high when that lies farther: the
/// visible surface of a tall object stops at its silhouette, short of its back. The centre
/// goes no farther behind the front than half the object's width across the view (trimmed by
/// `trim`), so a top that overhangs the base (leaves, a handle) cannot drag it away.
pub(crate) fn hidden_back_correction(c: &mut [f64; 3], surface: &[Point3<f64>], top_z: f64, eye: &nalgebra::Vector3<f64>, trim: f64) {
    let Some(view) = nalgebra::Vector2::new(c[0] - eye.x, c[1] - eye.y).try_normalize(1e-9) else { return };
    let along = |x: f64, y: f64| (x - eye.x) * view.x + (y - eye.y) * view.y;
    let across = |x: f64, y: f64| -(x - eye.x) * view.y + (y - eye.y) * view.x;
    let mut top: Vec<f64> = surface.iter().filter(|p| p.z >= top_z).map(|p| along(p.x, p.y)).collect();
    if top.is_empty() {
        return;
    }
    top.sort_by(f64::total_cmp);
    let top_mid = (top[0] + top[top.len() - 1]) / 2.0;
    let mut al: Vec<f64> = surface.iter().map(|p| along(p.x, p.y)).collect();
    let mut ac: Vec<f64> = surface.iter().map(|p| across(p.x, p.y)).collect();
    al.sort_by(f64::total_cmp);
    ac.sort_by(f64::total_cmp);
    let front = quantile(&al, trim);
    let half_width = (quantile(&ac, 1.0 - trim) - quantile(&ac, trim)) / 2.0;
    let shift = top_mid.min(front + half_width) - along(c[0], c[1]);
    if shift > 0.0 {
        c[0] += view.x * shift;
        c[1] += view.y * shift;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k() -> Intrinsics {
        Intrinsics { width: 40, height: 30, fx: 50.0, fy: 50.0, cx: 20.0, cy: 15.0 }
    }

    #[test]
    fn flat_wall_facing_the_camera_back_projects_to_its_depth() {
        let depth = vec![2000u16; 40 * 30];
        let cfg = CentroidConfig { support_z: None, ..Default::default() };
        let c = centroid_raw(&k(), &Isometry3::identity(), &depth, &BBox::from_xywh(10.0, 5.0, 20.0, 20.0), &cfg)
            .expect("centroid");
        assert!((c.world - Point3::new(0.0, 0.0, 2.0)).norm() < 1e-9, "{:?}", c.world);
        assert_eq!(c.median_depth, 2.0);
    }

    #[test]
    fn holes_boxes_outside_and_missing_depth_are_errors() {
        let id = Isometry3::identity();
        let cfg = CentroidConfig::default();
        let b = BBox::from_xywh(10.0, 5.0, 20.0, 20.0);
        assert_eq!(centroid_raw(&k(), &id, &[], &b, &cfg), Err(CentroidError::NoDepth));
        let holes = vec![0u16; 40 * 30];
        assert!(matches!(centroid_raw(&k(), &id, &holes, &b, &cfg), Err(CentroidError::TooFewValid { valid: 0, .. })));
        let depth = vec![1000u16; 40 * 30];
        let out = BBox::from_xywh(100.0, 5.0, 20.0, 20.0);
        assert!(matches!(centroid_raw(&k(), &id, &depth, &out, &cfg), Err(CentroidError::OutsideImage(..))));
        let nan = BBox::from_xywh(f32::NAN, 5.0, 20.0, 20.0);
        assert!(matches!(centroid_raw(&k(), &id, &depth, &nan, &cfg), Err(CentroidError::BadBox(_))));
        assert!(matches!(centroid_raw(&k(), &id, &depth[1..], &b, &cfg), Err(CentroidError::DepthSize { .. })));
    }

    #[test]
    fn a_few_holes_do_not_move_the_median() {
        let mut depth = vec![1500u16; 40 * 30];
        for (i, d) in depth.iter_mut().enumerate() {
            if i % 3 == 0 {
                *d = 0;
            }
        }
        let cfg = CentroidConfig { support_z: None, ..Default::default() };
        let c = centroid_raw(&k(), &Isometry3::identity(), &depth, &BBox::from_xywh(10.0, 5.0, 20.0, 20.0), &cfg)
            .expect("centroid");
        assert_eq!(c.median_depth, 1.5);
        assert!(c.valid_fraction < 0.7);
    }

    /// Depth (mm) of the table seen from `pose`, with a flat box of `top` height over the
    /// table region `[x0, x1] x [y0, y1]` (its top only: the sides of a thin object are a pixel).
    fn table_with_slab(k: &Intrinsics, pose: &Isometry3<f64>, (x0, x1, y0, y1): (f64, f64, f64, f64), top: f64) -> Vec<u16> {
        let eye = pose.translation.vector;
        let mut depth = vec![0u16; (k.width * k.height) as usize];
        for v in 0..k.height {
            for u in 0..k.width {
                let ray = k.back_project(f64::from(u) + 0.5, f64::from(v) + 0.5, 1.0);
                let dir = pose.rotation * ray.coords;
                let at = |z: f64| (dir.z < 0.0).then(|| (z - eye.z) / dir.z).map(|t| (t, eye + dir * t));
                let hit = at(top).filter(|(_, p)| (x0..=x1).contains(&p.x) && (y0..=y1).contains(&p.y)).or_else(|| at(0.0));
                if let Some((t, _)) = hit {
                    // z-depth: the ray was scaled to z = 1 in the camera frame.
                    depth[(v * k.width + u) as usize] = (t * 1000.0).round() as u16;
                }
            }
        }
        depth
    }

    #[test]
    fn a_thin_object_has_its_centroid_above_the_table_top() {
        // The fixed camera's view (from 1.35, 0, 0.65 towards 0.65, 0, 0) at 160x120.
        let k = Intrinsics { width: 160, height: 120, fx: 131.25, fy: 131.25, cx: 80.0, cy: 60.0 };
        let pose = hri_sim::look_at(&Point3::new(1.35, 0.0, 0.65), &Point3::new(0.65, 0.0, 0.0));
        let cfg = CentroidConfig::default();
        let at = Point3::new(0.6, 0.1, 0.0);
        // A 3 mm strip (under the support margin) and a 7 mm one, each 10 cm by 1.5 cm, in a
        // loose box: the inner region's median depth is the table around them.
        for top in [0.003, 0.007] {
            let depth = table_with_slab(&k, &pose, (at.x - 0.0075, at.x + 0.0075, at.y - 0.05, at.y + 0.05), top);
            let corners = [(-0.0075, -0.05), (0.0075, -0.05), (-0.0075, 0.05), (0.0075, 0.05)]
                .map(|(dx, dy)| k.project_world(&pose, &Point3::new(at.x + dx, at.y + dy, top)).expect("in view"));
            let (u0, u1) = corners.iter().fold((f64::MAX, f64::MIN), |(a, b), c| (a.min(c.0), b.max(c.0)));
            let (v0, v1) = corners.iter().fold((f64::MAX, f64::MIN), |(a, b), c| (a.min(c.1), b.max(c.1)));
            let loose = BBox::new(u0, v0, u1, v1).scaled(1.6).to_f32();
            let c = centroid_raw(&k, &pose, &depth, &loose, &cfg).expect("centroid");
            assert!(c.world.z >= cfg.min_height - 1e-9 && c.world.z <= 0.01, "{top} m strip: centroid {}", c.world);
            let off = (c.world.x - at.x).hypot(c.world.y - at.y);
            assert!(off < 0.015, "{top} m strip: centroid {} is {off:.3} m from it", c.world);
        }
    }
}
