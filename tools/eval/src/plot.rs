//! Box plots as PNG without fonts or system libraries: an RGB canvas, lines, boxes and a
//! built-in 3x5 pixel font for digits and the few letters the axis labels use.

use std::path::Path;

use crate::error::EvalError;

/// An RGB canvas.
#[derive(Debug, Clone)]
pub struct Canvas {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

impl Canvas {
    pub fn new(width: u32, height: u32) -> Self {
        Canvas { width, height, rgb: vec![255; width as usize * height as usize * 3] }
    }

    pub fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let i = (y as usize * self.width as usize + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    pub fn line(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, c: [u8; 3], thick: i64) {
        let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as i64).max(1);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let (x, y) = ((x0 + (x1 - x0) * t).round() as i64, (y0 + (y1 - y0) * t).round() as i64);
            for dx in 0..thick {
                for dy in 0..thick {
                    self.put(x + dx - thick / 2, y + dy - thick / 2, c);
                }
            }
        }
    }

    pub fn rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, fill: Option<[u8; 3]>, edge: [u8; 3]) {
        if let Some(f) = fill {
            for y in y0.min(y1).round() as i64..=y0.max(y1).round() as i64 {
                for x in x0.min(x1).round() as i64..=x0.max(x1).round() as i64 {
                    self.put(x, y, f);
                }
            }
        }
        self.line(x0, y0, x1, y0, edge, 1);
        self.line(x1, y0, x1, y1, edge, 1);
        self.line(x1, y1, x0, y1, edge, 1);
        self.line(x0, y1, x0, y0, edge, 1);
    }

    /// Draws `text` with the 3x5 font scaled by `s`, top-left at (x, y).
    pub fn text(&mut self, x: i64, y: i64, text: &str, s: i64, c: [u8; 3]) {
        let mut cx = x;
        for ch in text.chars() {
            let g = glyph(ch);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..3 {
                    if bits & (0b100 >> col) != 0 {
                        for dx in 0..s {
                            for dy in 0..s {
                                self.put(cx + col * s + dx, y + row as i64 * s + dy, c);
                            }
                        }
                    }
                }
            }
            cx += 4 * s;
        }
    }

    pub fn write_png(&self, path: &Path) -> Result<(), EvalError> {
        let file = std::fs::File::create(path).map_err(|e| EvalError::io(path, e))?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), self.width, self.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let bad = |e: png::EncodingError| EvalError::io(path, std::io::Error::other(e.to_string()));
        let mut w = enc.write_header().map_err(bad)?;
        w.write_image_data(&self.rgb).map_err(bad)?;
        w.finish().map_err(bad)
    }
}

fn glyph(c: char) -> [u8; 5] {
    match c.to_ascii_lowercase() {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 3, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 2, 2],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        '-' => [0, 0, 7, 0, 0],
        '=' => [0, 7, 0, 7, 0],
        '(' => [1, 2, 2, 2, 1],
        ')' => [4, 2, 2, 2, 4],
        ':' => [0, 2, 0, 2, 0],
        'a' => [2, 5, 7, 5, 5],
        'b' => [6, 5, 6, 5, 6],
        'c' => [7, 4, 4, 4, 7],
        'd' => [6, 5, 5, 5, 6],
        'e' => [7, 4, 6, 4, 7],
        'f' => [7, 4, 6, 4, 4],
        'g' => [7, 4, 5, 5, 7],
        'h' => [5, 5, 7, 5, 5],
        'i' => [7, 2, 2, 2, 7],
        'k' => [5, 5, 6, 5, 5],
        'l' => [4, 4, 4, 4, 7],
        'm' => [5, 7, 7, 5, 5],
        'n' => [6, 5, 5, 5, 5],
        'o' => [7, 5, 5, 5, 7],
        'p' => [7, 5, 7, 4, 4],
        'r' => [6, 5, 6, 5, 5],
        's' => [7, 4, 7, 1, 7],
        't' => [7, 2, 2, 2, 2],
        'u' => [5, 5, 5, 5, 7],
        'v' => [5, 5, 5, 5, 2],
        'w' => [5, 5, 7, 7, 5],
        'x' => [5, 5, 2, 5, 5],
        'y' => [5, 5, 2, 2, 2],
        'q' => [7, 5, 5, 7, 1],
        _ => [0, 0, 0, 0, 0],
    }
}

/// Five-number summary (min, q1, median, q3, max) of `v`.
pub fn five_numbers(v: &[f64]) -> Option<[f64; 5]> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let x = p * (s.len() - 1) as f64;
        let (i, t) = (x.floor() as usize, x.fract());
        s[i] + (s[(i + 1).min(s.len() - 1)] - s[i]) * t
    };
    Some([s[0], q(0.25), q(0.5), q(0.75), s[s.len() - 1]])
}

/// One series of a box plot: a box per x position, plus a line through `line` values.
#[derive(Debug, Clone)]
pub struct BoxSeries {
    pub name: String,
    pub color: [u8; 3],
    /// Values per x position (index = number of added classes - 1).
    pub boxes: Vec<Vec<f64>>,
    /// The ratio-0.1 line, one value per x position.
    pub line: Vec<f64>,
}

/// Draws side-by-side box plots of `series` over x = 1..=n with y in [y_lo, y_hi].
pub fn box_plot(series: &[BoxSeries], title: &str, y_lo: f64, y_hi: f64, path: &Path) -> Result<(), EvalError> {
    let n = series.iter().map(|s| s.boxes.len()).max().unwrap_or(0).max(1);
    let (w, h) = (120 + 70 * n as u32, 420u32);
    let mut c = Canvas::new(w, h);
    let (l, r, t, b) = (60.0, w as f64 - 20.0, 40.0, h as f64 - 50.0);
    let ink = [0, 0, 0];
    let grid = [225, 225, 225];
    let ymap = |v: f64| b - (v.clamp(y_lo, y_hi) - y_lo) / (y_hi - y_lo) * (b - t);
    for k in 0..=10 {
        let v = y_lo + (y_hi - y_lo) * k as f64 / 10.0;
        let y = ymap(v);
        c.line(l, y, r, y, grid, 1);
        c.text(8, y as i64 - 5, &format!("{v:.2}"), 2, ink);
    }
    let slot = (r - l) / n as f64;
    let ns = series.len().max(1) as f64;
    for (si, s) in series.iter().enumerate() {
        let mut prev: Option<(f64, f64)> = None;
        for (i, vals) in s.boxes.iter().enumerate() {
            let cx = l + slot * (i as f64 + 0.5) + (si as f64 - (ns - 1.0) / 2.0) * slot / (ns + 1.0);
            let half = slot / (ns + 1.0) * 0.4;
            if let Some([mn, q1, md, q3, mx]) = five_numbers(vals) {
                c.line(cx, ymap(mn), cx, ymap(q1), s.color, 1);
                c.line(cx, ymap(q3), cx, ymap(mx), s.color, 1);
                c.line(cx - half / 2.0, ymap(mn), cx + half / 2.0, ymap(mn), s.color, 1);
                c.line(cx - half / 2.0, ymap(mx), cx + half / 2.0, ymap(mx), s.color, 1);
                let light = s.color.map(|v| (v as u16 + 2 * 255).div_ceil(3) as u8);
                c.rect(cx - half, ymap(q3), cx + half, ymap(q1), Some(light), s.color);
                c.line(cx - half, ymap(md), cx + half, ymap(md), ink, 2);
            }
            if let Some(&v) = s.line.get(i) {
                let p = (cx, ymap(v));
                if let Some(q) = prev {
                    c.line(q.0, q.1, p.0, p.1, [30, 160, 60], 2);
                }
                c.rect(p.0 - 2.0, p.1 - 2.0, p.0 + 2.0, p.1 + 2.0, Some([30, 160, 60]), [30, 160, 60]);
                prev = Some(p);
            }
        }
        c.rect(l + 10.0 + 200.0 * si as f64, 12.0, l + 22.0 + 200.0 * si as f64, 24.0, Some(s.color), s.color);
        c.text(l as i64 + 28 + 200 * si as i64, 12, &s.name, 2, ink);
    }
    for i in 0..n {
        c.text((l + slot * (i as f64 + 0.5)) as i64 - 4, b as i64 + 8, &format!("{}", i + 1), 2, ink);
    }
    c.text(l as i64, h as i64 - 20, title, 2, ink);
    c.line(l, t, l, b, ink, 1);
    c.line(l, b, r, b, ink, 1);
    c.write_png(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn five_numbers_of_a_known_set() {
        assert_eq!(five_numbers(&[4.0, 1.0, 3.0, 2.0, 5.0]), Some([1.0, 2.0, 3.0, 4.0, 5.0]));
        assert_eq!(five_numbers(&[]), None);
    }

    #[test]
    fn box_plot_writes_a_png() -> Result<(), EvalError> {
        let dir = tempfile::tempdir().map_err(|e| EvalError::io("tmp", e))?;
        let p = dir.path().join("b.png");
        let s = BoxSeries { name: "eq2".into(), color: [200, 0, 0], boxes: vec![vec![0.5, 0.6, 0.7]; 3], line: vec![0.6; 3] };
        box_plot(&[s], "top-1 vs added classes", 0.0, 1.0, &p)?;
        let bytes = std::fs::read(&p).map_err(|e| EvalError::io(&p, e))?;
        assert_eq!(&bytes[1..4], b"PNG");
        Ok(())
    }
}
