//! Depth segmentation of the object near a known 3D point: pixels whose world point stands
//! above the support plane and within a radius of the point, connected to a seed pixel.
//! Gives the tracker its box extent (the aspect changes as the camera circles) and lets it
//! re-acquire from the projected target.

use hri_protocol::Intrinsics;
use nalgebra::{Isometry3, Point3};

use hri_protocol::BBox;

/// Where to look and what counts as the object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentQuery {
    /// Object centre, world frame.
    pub target: Point3<f64>,
    /// Object points lie within this distance of `target`, metres.
    pub radius: f64,
    /// Support plane height and the margin above it, metres.
    pub support_z: f64,
    pub support_margin: f64,
    /// Seed pixel (continuous coordinates).
    pub seed: (f64, f64),
    /// Search window (clipped to the image).
    pub window: BBox<f64>,
}

/// The segmented object.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    pub rect: BBox<f64>,
    pub pixels: usize,
    /// Median depth of the segment, metres.
    pub median_depth: f64,
}

/// The connected object component nearest the seed, or `None` when too few pixels qualify.
pub fn segment(
    k: &Intrinsics,
    pose: &Isometry3<f64>,
    depth_mm: &[u16],
    q: &SegmentQuery,
    min_pixels: usize,
) -> Option<Segment> {
    let (w, h) = (k.width as usize, k.height as usize);
    if depth_mm.len() != w * h {
        return None;
    }
    let (xs, ys) = q.window.clip(f64::from(k.width), f64::from(k.height)).pixel_ranges();
    if xs.is_empty() || ys.is_empty() {
        return None;
    }
    let (ww, wh) = (xs.len(), ys.len());
    let r2 = q.radius * q.radius;
    let mut mask = vec![false; ww * wh];
    let mut best: Option<(f64, usize)> = None;
    for (j, y) in ys.clone().enumerate() {
        for (i, x) in xs.clone().enumerate() {
            let d = depth_mm[y * w + x];
            if d == 0 {
                continue;
            }
            let p = pose * k.back_project(x as f64 + 0.5, y as f64 + 0.5, f64::from(d) * 1e-3);
            if p.z > q.support_z + q.support_margin && (p - q.target).norm_squared() < r2 {
                mask[j * ww + i] = true;
                let dist = (x as f64 + 0.5 - q.seed.0).powi(2) + (y as f64 + 0.5 - q.seed.1).powi(2);
                if best.is_none_or(|(b, _)| dist < b) {
                    best = Some((dist, j * ww + i));
                }
            }
        }
    }
    let (_, start) = best?;
    let mut stack = vec![start];
    mask[start] = false;
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    let mut depths = Vec::new();
    while let Some(idx) = stack.pop() {
        let (i, j) = (idx % ww, idx / ww);
        x0 = x0.min(i);
        x1 = x1.max(i);
        y0 = y0.min(j);
        y1 = y1.max(j);
        depths.push(depth_mm[(ys.start + j) * w + xs.start + i]);
        let mut push = |ni: usize, nj: usize| {
            let n = nj * ww + ni;
            if mask[n] {
                mask[n] = false;
                stack.push(n);
            }
        };
        if i > 0 {
            push(i - 1, j);
        }
        if i + 1 < ww {
            push(i + 1, j);
        }
        if j > 0 {
            push(i, j - 1);
        }
        if j + 1 < wh {
            push(i, j + 1);
        }
    }
    if depths.len() < min_pixels {
        return None;
    }
    let mid = depths.len() / 2;
    let median = *depths.select_nth_unstable(mid).1;
    let rect = BBox::new((xs.start + x0) as f64, (ys.start + y0) as f64, (xs.start + x1 + 1) as f64, (ys.start + y1 + 1) as f64);
    Some(Segment { rect, pixels: depths.len(), median_depth: f64::from(median) * 1e-3 })
}

/// Without depth: the pixels of `window` whose colour stands out from the window's border
/// (the table around the object), connected to the pixel nearest `seed`; their box, or `None`
/// when fewer than `min_pixels` qualify. `min_diff` is the smallest RGB distance (levels,
/// largest channel difference) from the border's median colour.
pub fn segment_colour(width: u32, height: u32, rgb: &[u8], window: &BBox<f64>, seed: (f64, f64), min_diff: u8, min_pixels: usize) -> Option<BBox<f64>> {
    let (w, h) = (width as usize, height as usize);
    if rgb.len() != w * h * 3 {
        return None;
    }
    let (xs, ys) = window.clip(f64::from(width), f64::from(height)).pixel_ranges();
    let (ww, wh) = (xs.len(), ys.len());
    if ww < 3 || wh < 3 {
        return None;
    }
    let px = |x: usize, y: usize| [rgb[(y * w + x) * 3], rgb[(y * w + x) * 3 + 1], rgb[(y * w + x) * 3 + 2]];
    let mut border: [Vec<u8>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    for y in ys.clone() {
        for x in xs.clone() {
            if y == ys.start || y + 1 == ys.end || x == xs.start || x + 1 == xs.end {
                for (b, v) in border.iter_mut().zip(px(x, y)) {
                    b.push(v);
                }
            }
        }
    }
    let bg: Vec<u8> = border
        .iter_mut()
        .map(|b| {
            let mid = b.len() / 2;
            *b.select_nth_unstable(mid).1
        })
        .collect();
    let mut mask = vec![false; ww * wh];
    let mut best: Option<(f64, usize)> = None;
    for (j, y) in ys.clone().enumerate() {
        for (i, x) in xs.clone().enumerate() {
            let c = px(x, y);
            if c.iter().zip(&bg).map(|(a, b)| a.abs_diff(*b)).max().unwrap_or(0) >= min_diff {
                mask[j * ww + i] = true;
                let dist = (x as f64 + 0.5 - seed.0).powi(2) + (y as f64 + 0.5 - seed.1).powi(2);
                if best.is_none_or(|(b, _)| dist < b) {
                    best = Some((dist, j * ww + i));
                }
            }
        }
    }
    let (_, start) = best?;
    let mut stack = vec![start];
    mask[start] = false;
    let (mut x0, mut y0, mut x1, mut y1, mut n) = (usize::MAX, usize::MAX, 0, 0, 0);
    while let Some(idx) = stack.pop() {
        let (i, j) = (idx % ww, idx / ww);
        (x0, x1, y0, y1, n) = (x0.min(i), x1.max(i), y0.min(j), y1.max(j), n + 1);
        for (di, dj) in [(-1isize, 0isize), (1, 0), (0, -1), (0, 1)] {
            let (ni, nj) = (i as isize + di, j as isize + dj);
            if ni >= 0 && nj >= 0 && (ni as usize) < ww && (nj as usize) < wh {
                let nidx = nj as usize * ww + ni as usize;
                if mask[nidx] {
                    mask[nidx] = false;
                    stack.push(nidx);
                }
            }
        }
    }
    (n >= min_pixels).then(|| BBox::new((xs.start + x0) as f64, (ys.start + y0) as f64, (xs.start + x1 + 1) as f64, (ys.start + y1 + 1) as f64))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn a_box_standing_on_the_table_is_segmented_from_it() {
        // camera 1 m above the table looking straight down (+z optical axis = world -z)
        let k = Intrinsics { width: 40, height: 40, fx: 40.0, fy: 40.0, cx: 20.0, cy: 20.0 };
        let pose = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 1.0),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        );
        let mut depth = vec![1000u16; 40 * 40];
        for y in 15..25 {
            for x in 10..20 {
                depth[y * 40 + x] = 900; // a 10 cm tall block
            }
        }
        let q = SegmentQuery {
            target: Point3::new(-0.125, 0.0, 0.05),
            radius: 0.3,
            support_z: 0.0,
            support_margin: 0.005,
            seed: (16.0, 20.0),
            window: BBox::new(0.0, 0.0, 40.0, 40.0),
        };
        let s = segment(&k, &pose, &depth, &q, 10).expect("segment");
        assert_eq!(s.rect, BBox::new(10.0, 15.0, 20.0, 25.0));
        assert_eq!(s.pixels, 100);
        assert!((s.median_depth - 0.9).abs() < 1e-9);
        let holes = vec![0u16; 40 * 40];
        assert_eq!(segment(&k, &pose, &holes, &q, 10), None);
    }

    #[test]
    fn a_coloured_object_is_segmented_from_the_table_by_colour() {
        let (w, h) = (40usize, 30usize);
        let mut rgb = vec![0u8; w * h * 3];
        for (i, px) in rgb.chunks_exact_mut(3).enumerate() {
            let (x, y) = (i % w, i / w);
            // a slightly noisy wooden table, a red block and a red speck far away
            let t = ((x * 7 + y * 13) % 5) as u8;
            let red = (12..20).contains(&x) && (8..22).contains(&y) || (x, y) == (35, 3);
            px.copy_from_slice(&if red { [200, 30, 30] } else { [150 + t, 110 + t, 70] });
        }
        let win = BBox::new(5.0, 2.0, 30.0, 28.0);
        let r = segment_colour(w as u32, h as u32, &rgb, &win, (15.0, 15.0), 30, 10).expect("segment");
        assert_eq!(r, BBox::new(12.0, 8.0, 20.0, 22.0));
        assert_eq!(segment_colour(w as u32, h as u32, &rgb, &win, (15.0, 15.0), 30, 200), None, "too few pixels");
        assert_eq!(segment_colour(w as u32, h as u32, &rgb[3..], &win, (15.0, 15.0), 30, 10), None, "bad image size");
        let table = BBox::new(22.0, 0.0, 33.0, 30.0);
        assert_eq!(segment_colour(w as u32, h as u32, &rgb, &table, (27.0, 15.0), 30, 1), None, "table only");
    }
}
