//! Crash-safe files: atomic replace (temp, fsync, rename, fsync dir) and checksummed binary
//! containers for feature matrices and heads.

use std::path::Path;

use hri_models::checkpoint::Fnv64;

use crate::error::LearnerError;

/// Writes `bytes` to `path` so that a crash leaves either the old file or the new one
/// ([`hri_models::files::atomic_write`]).
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), LearnerError> {
    hri_models::files::atomic_write(path, bytes).map_err(|e| LearnerError::io(&e.path, e.source))
}

/// Makes a rename or unlink in `dir` durable.
pub fn sync_dir(dir: &Path) -> Result<(), LearnerError> {
    hri_models::files::sync_dir(dir).map_err(|e| LearnerError::io(&e.path, e.source))
}

/// FNV-1a 64 of `bytes`, hex.
pub fn fnv_hex(bytes: &[u8]) -> String {
    let mut h = Fnv64::default();
    h.update(bytes);
    h.hex()
}

/// An RGB image as PNG bytes (a lesson's thumbnail); the reason when the buffer does not fit.
pub fn encode_png(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>, String> {
    if width == 0 || height == 0 || rgb.len() != width as usize * height as usize * 3 {
        return Err(format!("{}-byte buffer for a {width}x{height} RGB image", rgb.len()));
    }
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().map_err(|e| e.to_string())?;
    w.write_image_data(rgb).map_err(|e| e.to_string())?;
    w.finish().map_err(|e| e.to_string())?;
    Ok(out)
}

const FEAT_MAGIC: &[u8; 8] = b"HRIFEAT1";
const HEAD_MAGIC: &[u8; 8] = b"HRIHEAD1";

/// A row-major matrix of `rows` feature vectors of `dim` values.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Features {
    pub dim: usize,
    pub data: Vec<f32>,
}

impl Features {
    pub fn new(dim: usize) -> Self {
        Features { dim, data: Vec::new() }
    }
    pub fn from_vec(dim: usize, data: Vec<f32>) -> Result<Self, LearnerError> {
        if dim == 0 || data.len() % dim != 0 {
            return Err(LearnerError::Config(format!("{} values do not make rows of {dim}", data.len())));
        }
        Ok(Features { dim, data })
    }
    pub fn rows(&self) -> usize {
        if self.dim == 0 {
            0
        } else {
            self.data.len() / self.dim
        }
    }
    pub fn row(&self, i: usize) -> &[f32] {
        &self.data[i * self.dim..(i + 1) * self.dim]
    }
    pub fn push(&mut self, row: &[f32]) {
        self.data.extend_from_slice(row);
    }
    pub fn extend(&mut self, other: &Features) {
        self.data.extend_from_slice(&other.data);
    }
}

fn seal(mut body: Vec<u8>) -> Vec<u8> {
    let mut h = Fnv64::default();
    h.update(&body);
    let sum = u64::from_str_radix(&h.hex(), 16).unwrap_or(0);
    body.extend_from_slice(&sum.to_le_bytes());
    body
}

fn unseal<'a>(path: &Path, bytes: &'a [u8], magic: &[u8; 8]) -> Result<&'a [u8], LearnerError> {
    if bytes.len() < 16 + 8 {
        return Err(LearnerError::corrupt(path, format!("{} bytes is too short", bytes.len())));
    }
    let (body, tail) = bytes.split_at(bytes.len() - 8);
    let mut h = Fnv64::default();
    h.update(body);
    let want = u64::from_str_radix(&h.hex(), 16).unwrap_or(0).to_le_bytes();
    if tail != want {
        return Err(LearnerError::corrupt(path, "checksum mismatch (truncated or damaged file)"));
    }
    if &body[..8] != magic {
        return Err(LearnerError::corrupt(path, "wrong file type"));
    }
    Ok(&body[8..])
}

fn u32_at(path: &Path, b: &[u8], at: usize) -> Result<u32, LearnerError> {
    let s = b.get(at..at + 4).ok_or_else(|| LearnerError::corrupt(path, "header cut short"))?;
    Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
}

fn f32s(path: &Path, b: &[u8], n: usize) -> Result<Vec<f32>, LearnerError> {
    if b.len() != n * 4 {
        return Err(LearnerError::corrupt(path, format!("{} payload bytes for {n} values", b.len())));
    }
    let v: Vec<f32> = b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    if v.iter().any(|x| !x.is_finite()) {
        return Err(LearnerError::corrupt(path, "non-finite value"));
    }
    Ok(v)
}

/// Encodes a feature matrix: magic, dim, rows, values, checksum.
pub fn encode_features(f: &Features) -> Vec<u8> {
    let mut b = Vec::with_capacity(24 + f.data.len() * 4);
    b.extend_from_slice(FEAT_MAGIC);
    b.extend_from_slice(&(f.dim as u32).to_le_bytes());
    b.extend_from_slice(&(f.rows() as u32).to_le_bytes());
    for v in &f.data {
        b.extend_from_slice(&v.to_le_bytes());
    }
    seal(b)
}

pub fn decode_features(path: &Path, bytes: &[u8]) -> Result<Features, LearnerError> {
    let body = unseal(path, bytes, FEAT_MAGIC)?;
    let dim = u32_at(path, body, 0)? as usize;
    let rows = u32_at(path, body, 4)? as usize;
    if dim == 0 {
        return Err(LearnerError::corrupt(path, "zero feature dimension"));
    }
    let data = f32s(path, &body[8..], rows.checked_mul(dim).ok_or_else(|| LearnerError::corrupt(path, "size overflow"))?)?;
    Ok(Features { dim, data })
}

/// Encodes a head: magic, rows, cols, weights, biases, checksum.
pub fn encode_head(h: &hri_models::HeadWeights) -> Vec<u8> {
    let mut b = Vec::with_capacity(24 + (h.weight.len() + h.bias.len()) * 4);
    b.extend_from_slice(HEAD_MAGIC);
    b.extend_from_slice(&(h.rows as u32).to_le_bytes());
    b.extend_from_slice(&(h.cols as u32).to_le_bytes());
    for v in h.weight.iter().chain(&h.bias) {
        b.extend_from_slice(&v.to_le_bytes());
    }
    seal(b)
}

pub fn decode_head(path: &Path, bytes: &[u8]) -> Result<hri_models::HeadWeights, LearnerError> {
    let body = unseal(path, bytes, HEAD_MAGIC)?;
    let rows = u32_at(path, body, 0)? as usize;
    let cols = u32_at(path, body, 4)? as usize;
    let n = rows.checked_mul(cols).and_then(|n| n.checked_add(rows)).ok_or_else(|| LearnerError::corrupt(path, "size overflow"))?;
    let mut v = f32s(path, &body[8..], n)?;
    let bias = v.split_off(rows * cols);
    let head = hri_models::HeadWeights { rows, cols, weight: v, bias };
    head.validate().map_err(|e| LearnerError::corrupt(path, e.to_string()))?;
    Ok(head)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn features_round_trip_and_detect_damage() -> Result<(), LearnerError> {
        let f = Features::from_vec(3, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0])?;
        let p = Path::new("x.feat");
        let mut b = encode_features(&f);
        assert_eq!(decode_features(p, &b)?, f);
        b[12] ^= 1;
        assert!(matches!(decode_features(p, &b), Err(LearnerError::Corrupt { .. })));
        let b = encode_features(&f);
        assert!(decode_features(p, &b[..b.len() - 3]).is_err());
        assert!(decode_head(p, &b).is_err(), "a feature file is not a head");
        Ok(())
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_temp() -> Result<(), LearnerError> {
        let dir = tempfile::tempdir().map_err(|e| LearnerError::io("tmp", e))?;
        let p = dir.path().join("a.bin");
        atomic_write(&p, b"one")?;
        atomic_write(&p, b"two")?;
        assert_eq!(std::fs::read(&p).map_err(|e| LearnerError::io(&p, e))?, b"two");
        let n = std::fs::read_dir(dir.path()).map_err(|e| LearnerError::io(dir.path(), e))?.count();
        assert_eq!(n, 1);
        Ok(())
    }
}
