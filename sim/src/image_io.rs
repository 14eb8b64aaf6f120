//! PNG output: RGB frames, 16-bit depth in millimetres, and a side-by-side RGB | depth
//! preview with ground-truth boxes and class ids drawn for people to look at.

use crate::render::{Frame, RgbdImage};
use crate::SimError;
use std::io::BufWriter;
use std::path::Path;

fn io_err(path: &Path, source: std::io::Error) -> SimError {
    SimError::Io { path: path.to_path_buf(), source }
}

fn write_png(path: &Path, width: u32, height: u32, color: png::ColorType, depth: png::BitDepth, data: &[u8]) -> Result<(), SimError> {
    let file = std::fs::File::create(path).map_err(|e| io_err(path, e))?;
    let mut enc = png::Encoder::new(BufWriter::new(file), width, height);
    enc.set_color(color);
    enc.set_depth(depth);
    enc.set_compression(png::Compression::Fast);
    let png_err = |source| SimError::Png { path: path.to_path_buf(), source };
    let mut w = enc.write_header().map_err(png_err)?;
    w.write_image_data(data).map_err(png_err)?;
    w.finish().map_err(png_err)
}

/// Writes 8-bit RGB.
pub fn write_rgb_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), SimError> {
    write_png(path, width, height, png::ColorType::Rgb, png::BitDepth::Eight, rgb)
}

/// Writes depth as 16-bit grayscale millimetres (PNG stores it big-endian).
pub fn write_depth_png(path: &Path, image: &RgbdImage) -> Result<(), SimError> {
    let bytes: Vec<u8> = image.depth_mm().iter().flat_map(|d| d.to_be_bytes()).collect();
    write_png(path, image.width, image.height, png::ColorType::Grayscale, png::BitDepth::Sixteen, &bytes)
}

/// Reads a PNG written by this module: returns (width, height, channels, bits, raw bytes).
pub fn read_png(path: &Path) -> Result<(u32, u32, usize, u8, Vec<u8>), SimError> {
    let file = std::fs::File::open(path).map_err(|e| io_err(path, e))?;
    let bad = |m: String| SimError::Io { path: path.to_path_buf(), source: std::io::Error::new(std::io::ErrorKind::InvalidData, m) };
    let mut r = png::Decoder::new(std::io::BufReader::new(file)).read_info().map_err(|e| bad(e.to_string()))?;
    let size = r.output_buffer_size().ok_or_else(|| bad("image too large".into()))?;
    let mut buf = vec![0; size];
    let info = r.next_frame(&mut buf).map_err(|e| bad(e.to_string()))?;
    buf.truncate(info.buffer_size());
    Ok((info.width, info.height, info.color_type.samples(), info.bit_depth as u8, buf))
}

/// Side-by-side preview: RGB on the left, depth (near = bright) on the right, boxes on both.
pub fn preview(frame: &Frame) -> (u32, u32, Vec<u8>) {
    let (w, h) = (frame.image.width as usize, frame.image.height as usize);
    let ow = 2 * w;
    let mut out = vec![0u8; ow * h * 3];
    let valid = frame.image.depth.iter().filter(|d| **d > 0.0);
    let (mut lo, mut hi) = (f32::INFINITY, 0f32);
    for &d in valid {
        lo = lo.min(d);
        hi = hi.max(d);
    }
    let span = (hi - lo).max(1e-3);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let o = (y * ow + x) * 3;
            out[o..o + 3].copy_from_slice(&frame.image.rgb[i * 3..i * 3 + 3]);
            let d = frame.image.depth[i];
            let at = |xx: usize, yy: usize| frame.image.depth[yy * w + xx];
            let gx = at((x + 1).min(w - 1), y) - at(x.saturating_sub(1), y);
            let gy = at(x, (y + 1).min(h - 1)) - at(x, y.saturating_sub(1));
            // hill shading from the depth gradient makes shapes visible at any range
            let relief = (0.5 - 40.0 * (gx + gy) / d.max(0.1)).clamp(0.0, 1.0);
            let g = if d > 0.0 { (255.0 * (0.55 * (1.0 - (d - lo) / span) + 0.45 * relief)).round() as u8 } else { 0 };
            let o2 = (y * ow + w + x) * 3;
            out[o2..o2 + 3].copy_from_slice(&[g, g, (g as u16 * 3 / 4 + 40).min(255) as u8]);
        }
    }
    for obj in &frame.objects {
        let col = box_colour(obj.class_id);
        let [bx, by, bw, bh] = obj.bbox.to_xywh();
        for off in [0, w] {
            let x0 = bx as usize + off;
            let y0 = by as usize;
            let x1 = (bx + bw) as usize - 1 + off;
            let y1 = (by + bh) as usize - 1;
            rect(&mut out, ow, h, x0, y0, x1, y1, col);
            text(&mut out, ow, h, x0 + 1, y0.saturating_sub(6), &obj.class_id.to_string(), col);
        }
    }
    (ow as u32, h as u32, out)
}

/// Writes the preview of `frame` to `path`.
pub fn write_preview(path: &Path, frame: &Frame) -> Result<(), SimError> {
    let (w, h, data) = preview(frame);
    write_rgb_png(path, w, h, &data)
}

fn box_colour(class_id: u32) -> [u8; 3] {
    let c = crate::material::hsv(class_id as f32 * 0.618_034, 0.9, 1.0);
    [(c[0] * 255.0) as u8, (c[1] * 255.0) as u8, (c[2] * 255.0) as u8]
}

fn put(img: &mut [u8], w: usize, h: usize, x: usize, y: usize, c: [u8; 3]) {
    if x < w && y < h {
        let o = (y * w + x) * 3;
        img[o..o + 3].copy_from_slice(&c);
    }
}

#[allow(clippy::too_many_arguments)]
fn rect(img: &mut [u8], w: usize, h: usize, x0: usize, y0: usize, x1: usize, y1: usize, c: [u8; 3]) {
    for x in x0..=x1 {
        put(img, w, h, x, y0, c);
        put(img, w, h, x, y1, c);
    }
    for y in y0..=y1 {
        put(img, w, h, x0, y, c);
        put(img, w, h, x1, y, c);
    }
}

/// 3x5 digit glyphs, one row of 3 bits per entry.
const DIGITS: [[u8; 5]; 10] = [
    [7, 5, 5, 5, 7],
    [2, 6, 2, 2, 7],
    [7, 1, 7, 4, 7],
    [7, 1, 7, 1, 7],
    [5, 5, 7, 1, 1],
    [7, 4, 7, 1, 7],
    [7, 4, 7, 5, 7],
    [7, 1, 1, 1, 1],
    [7, 5, 7, 5, 7],
    [7, 5, 7, 1, 7],
];

fn text(img: &mut [u8], w: usize, h: usize, x: usize, y: usize, s: &str, c: [u8; 3]) {
    for (k, ch) in s.chars().enumerate() {
        let Some(d) = ch.to_digit(10) else { continue };
        for (row, bits) in DIGITS[d as usize].iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    put(img, w, h, x + k * 4 + col, y + row, c);
                }
            }
        }
    }
}
