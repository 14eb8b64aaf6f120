//! COCO object-detection format (<https://cocodataset.org/#format-data>): types, a reader that
//! loads official COCO annotation files (instances and person keypoints, polygon and RLE
//! segmentations) with validation, a writer, detection results files, and RLE mask coding.
//! The one COCO schema of the workspace: the simulator writes it, the models crate reads it.

use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

/// Why a COCO file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CocoError {
    /// The file cannot be read or written.
    #[error("COCO file {path}: {source}")]
    Io {
        /// File read or written.
        path: PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// The text is not COCO, or its ids and boxes are inconsistent.
    #[error("COCO dataset {origin}: {reason}")]
    Invalid {
        /// File (or other origin) read.
        origin: String,
        /// What is wrong.
        reason: String,
    },
}

/// A whole annotation file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CocoDataset {
    /// Dataset description.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub info: Option<Info>,
    /// Image licences.
    #[serde(default)]
    pub licenses: Vec<License>,
    /// Images.
    pub images: Vec<Image>,
    /// Object annotations (absent in image-info-only files).
    #[serde(default)]
    pub annotations: Vec<Annotation>,
    /// Categories.
    #[serde(default)]
    pub categories: Vec<Category>,
}

/// `info` block.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
pub struct Info {
    /// Year.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub year: Option<u32>,
    /// Version string.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub version: Option<String>,
    /// Description.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Contributor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contributor: Option<String>,
    /// URL.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub url: Option<String>,
    /// Creation date.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub date_created: Option<String>,
}

/// `licenses[]` entry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct License {
    /// Licence id.
    pub id: u64,
    /// Name.
    #[serde(default)]
    pub name: String,
    /// URL.
    #[serde(default)]
    pub url: String,
}

/// `images[]` entry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Image {
    /// Image id.
    pub id: u64,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// File name relative to the image directory.
    pub file_name: String,
    /// Licence id.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub license: Option<u64>,
    /// Flickr URL.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flickr_url: Option<String>,
    /// COCO URL.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coco_url: Option<String>,
    /// Capture date.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub date_captured: Option<String>,
}

/// `annotations[]` entry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Annotation {
    /// Annotation id.
    pub id: u64,
    /// Image it belongs to.
    pub image_id: u64,
    /// Category id.
    pub category_id: u64,
    /// Polygons or RLE mask.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub segmentation: Option<Segmentation>,
    /// Mask area in pixels.
    #[serde(default)]
    pub area: f64,
    /// [x, y, width, height] in pixels, x and y of the top-left corner.
    pub bbox: [f64; 4],
    /// 1 for a crowd region (RLE), 0 for a single object.
    #[serde(default)]
    pub iscrowd: u8,
    /// Person keypoints: x, y, visibility triples.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub keypoints: Option<Vec<f64>>,
    /// Number of labelled keypoints.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub num_keypoints: Option<u32>,
}

/// Segmentation: polygon list (x1, y1, x2, y2, ...) or run-length mask.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Segmentation {
    /// One or more polygons.
    Polygons(Vec<Vec<f64>>),
    /// Run-length encoded mask.
    Rle(Rle),
}

/// Run-length mask in column-major order, runs alternating 0s and 1s starting with 0s.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rle {
    /// Runs, plain or compressed to the COCO string form.
    pub counts: RleCounts,
    /// [height, width].
    pub size: [u32; 2],
}

/// RLE counts in either encoding.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum RleCounts {
    /// Plain run lengths.
    Uncompressed(Vec<u64>),
    /// pycocotools' compressed string.
    Compressed(String),
}

/// `categories[]` entry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Category {
    /// Category id.
    pub id: u64,
    /// Name.
    pub name: String,
    /// Supercategory.
    #[serde(default)]
    pub supercategory: String,
    /// Keypoint names (person keypoints files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub keypoints: Option<Vec<String>>,
    /// Keypoint skeleton edges (1-based).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skeleton: Option<Vec<[u32; 2]>>,
}

fn coco_err(origin: &str, reason: impl Into<String>) -> CocoError {
    CocoError::Invalid { origin: origin.to_string(), reason: reason.into() }
}

impl Image {
    /// An image entry with none of the optional fields.
    pub fn new(id: u64, file_name: String, width: u32, height: u32) -> Self {
        Image { id, width, height, file_name, license: None, flickr_url: None, coco_url: None, date_captured: None }
    }
}

impl Annotation {
    /// A box annotation (`bbox` is `[x, y, width, height]`) without segmentation or keypoints.
    pub fn new(id: u64, image_id: u64, category_id: u64, bbox: [f64; 4], area: f64) -> Self {
        Annotation { id, image_id, category_id, segmentation: None, area, bbox, iscrowd: 0, keypoints: None, num_keypoints: None }
    }
}

impl Category {
    /// An object category without keypoints.
    pub fn new(id: u64, name: String, supercategory: String) -> Self {
        Category { id, name, supercategory, keypoints: None, skeleton: None }
    }
}

impl CocoDataset {
    /// Parses and validates COCO JSON; `origin` names the source in errors.
    pub fn from_json(json: &str, origin: &str) -> Result<Self, CocoError> {
        let ds: CocoDataset = serde_json::from_str(json).map_err(|e| coco_err(origin, e.to_string()))?;
        ds.validate(origin)?;
        Ok(ds)
    }

    /// Reads and validates a COCO annotation file.
    pub fn read(path: &Path) -> Result<Self, CocoError> {
        let text = std::fs::read_to_string(path).map_err(|source| CocoError::Io { path: path.to_path_buf(), source })?;
        Self::from_json(&text, &path.display().to_string())
    }

    /// Writes compact JSON (field order fixed, so equal datasets give equal bytes).
    pub fn write(&self, path: &Path) -> Result<(), CocoError> {
        let json = serde_json::to_vec(self).map_err(|e| coco_err(&path.display().to_string(), e.to_string()))?;
        std::fs::write(path, json).map_err(|source| CocoError::Io { path: path.to_path_buf(), source })
    }

    /// Checks ids are unique and referenced ids exist, and boxes are finite and non-negative.
    pub fn validate(&self, origin: &str) -> Result<(), CocoError> {
        let mut images = HashMap::new();
        for im in &self.images {
            if images.insert(im.id, im).is_some() {
                return Err(coco_err(origin, format!("duplicate image id {}", im.id)));
            }
            if im.width == 0 || im.height == 0 {
                return Err(coco_err(origin, format!("image {} has zero size", im.id)));
            }
        }
        let mut cats = HashSet::new();
        for c in &self.categories {
            if !cats.insert(c.id) {
                return Err(coco_err(origin, format!("duplicate category id {}", c.id)));
            }
        }
        let mut anns = HashSet::new();
        for a in &self.annotations {
            if !anns.insert(a.id) {
                return Err(coco_err(origin, format!("duplicate annotation id {}", a.id)));
            }
            if !images.contains_key(&a.image_id) {
                return Err(coco_err(origin, format!("annotation {} refers to missing image {}", a.id, a.image_id)));
            }
            if !cats.contains(&a.category_id) {
                return Err(coco_err(origin, format!("annotation {} has unknown category {}", a.id, a.category_id)));
            }
            let [x, y, w, h] = a.bbox;
            if !(x.is_finite() && y.is_finite() && w.is_finite() && h.is_finite()) || w < 0.0 || h < 0.0 {
                return Err(coco_err(origin, format!("annotation {} has a bad bbox {:?}", a.id, a.bbox)));
            }
            if !a.area.is_finite() || a.area < 0.0 || a.iscrowd > 1 {
                return Err(coco_err(origin, format!("annotation {} has a bad area or iscrowd", a.id)));
            }
            if let Some(Segmentation::Rle(r)) = &a.segmentation {
                r.decode().map_err(|e| coco_err(origin, format!("annotation {}: {e}", a.id)))?;
            }
        }
        Ok(())
    }

    /// Annotations grouped by image id, in file order.
    pub fn annotations_by_image(&self) -> HashMap<u64, Vec<&Annotation>> {
        let mut m: HashMap<u64, Vec<&Annotation>> = HashMap::new();
        for a in &self.annotations {
            m.entry(a.image_id).or_default().push(a);
        }
        m
    }

    /// Category name by id.
    pub fn category_name(&self, id: u64) -> Option<&str> {
        self.categories.iter().find(|c| c.id == id).map(|c| c.name.as_str())
    }
}

/// One entry of a COCO detection results file (what `pycocotools`' `loadRes` reads).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectionResult {
    /// Image id in the annotation file.
    pub image_id: u64,
    /// Category id in the annotation file.
    pub category_id: u64,
    /// `[x, y, width, height]` in image pixels.
    pub bbox: [f64; 4],
    /// Detector score.
    pub score: f64,
}

/// Writes a detection results file (a JSON array of [`DetectionResult`]).
pub fn write_results(path: &Path, results: &[DetectionResult]) -> Result<(), CocoError> {
    let json = serde_json::to_vec(results).map_err(|e| coco_err(&path.display().to_string(), e.to_string()))?;
    std::fs::write(path, json).map_err(|source| CocoError::Io { path: path.to_path_buf(), source })
}

impl Rle {
    /// Encodes a row-major binary mask (`height` x `width`, nonzero = set) as plain RLE.
    pub fn encode(mask: &[bool], width: u32, height: u32) -> Rle {
        let (w, h) = (width as usize, height as usize);
        let mut counts = Vec::new();
        let mut cur = false;
        let mut run = 0u64;
        for x in 0..w {
            for y in 0..h {
                let v = mask[y * w + x];
                if v != cur {
                    counts.push(run);
                    run = 0;
                    cur = v;
                }
                run += 1;
            }
        }
        counts.push(run);
        Rle { counts: RleCounts::Uncompressed(counts), size: [height, width] }
    }

    /// Decodes to a row-major mask of `size[0]` rows by `size[1]` columns.
    pub fn decode(&self) -> Result<Vec<bool>, String> {
        let [h, w] = [self.size[0] as usize, self.size[1] as usize];
        let n = h.checked_mul(w).filter(|&n| n <= 1 << 28).ok_or("RLE size too large")?;
        let counts = match &self.counts {
            RleCounts::Uncompressed(c) => c.clone(),
            RleCounts::Compressed(s) => decompress(s)?,
        };
        let mut out = vec![false; n];
        let mut pos = 0usize;
        for (i, &c) in counts.iter().enumerate() {
            let c = usize::try_from(c).map_err(|_| "RLE run too long")?;
            let end = pos.checked_add(c).filter(|&e| e <= n).ok_or("RLE runs exceed the mask size")?;
            if i % 2 == 1 {
                for k in pos..end {
                    out[(k % h) * w + k / h] = true;
                }
            }
            pos = end;
        }
        if pos != n {
            return Err(format!("RLE runs cover {pos} of {n} pixels"));
        }
        Ok(out)
    }
}

impl Rle {
    /// The same mask with counts in pycocotools' compressed string form.
    pub fn compressed(&self) -> Rle {
        match &self.counts {
            RleCounts::Uncompressed(c) => Rle { counts: RleCounts::Compressed(compress(c)), size: self.size },
            RleCounts::Compressed(_) => self.clone(),
        }
    }
}

/// pycocotools `rleToString`.
fn compress(counts: &[u64]) -> String {
    let mut s = String::new();
    for i in 0..counts.len() {
        let mut x = counts[i] as i64;
        if i > 2 {
            x -= counts[i - 2] as i64;
        }
        loop {
            let mut c = x & 0x1f;
            x >>= 5;
            let more = if c & 0x10 != 0 { x != -1 } else { x != 0 };
            if more {
                c |= 0x20;
            }
            s.push((c as u8 + 48) as char);
            if !more {
                break;
            }
        }
    }
    s
}

/// pycocotools `rleFrString`: LEB128-like 6-bit groups with offset 48, runs after the
/// second stored as differences from the run two before.
fn decompress(s: &str) -> Result<Vec<u64>, String> {
    let b = s.as_bytes();
    let mut counts: Vec<i64> = Vec::new();
    let mut p = 0;
    while p < b.len() {
        let mut x: i64 = 0;
        let mut k = 0;
        loop {
            let c = i64::from(*b.get(p).ok_or("truncated RLE string")?) - 48;
            if !(0..64).contains(&c) || k > 12 {
                return Err("bad RLE string".into());
            }
            x |= (c & 0x1f) << (5 * k);
            p += 1;
            k += 1;
            if c & 0x20 == 0 {
                if c & 0x10 != 0 {
                    x |= -1i64 << (5 * k);
                }
                break;
            }
        }
        if counts.len() > 2 {
            x += counts[counts.len() - 2];
        }
        counts.push(x);
    }
    counts.into_iter().map(|c| u64::try_from(c).map_err(|_| "negative RLE run".to_string())).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Excerpt shaped exactly like `instances_val2017.json` (values from the real file).
    const REAL: &str = r#"{"info": {"description": "COCO 2017 Dataset","url": "http://cocodataset.org","version": "1.0","year": 2017,"contributor": "COCO Consortium","date_created": "2017/09/01"},"licenses": [{"url": "http://creativecommons.org/licenses/by-nc-sa/2.0/","id": 1,"name": "Attribution-NonCommercial-ShareAlike License"}],"images": [{"license": 4,"file_name": "000000397133.jpg","coco_url": "http://images.cocodataset.org/val2017/000000397133.jpg","height": 427,"width": 640,"date_captured": "2013-11-14 17:02:52","flickr_url": "http://farm7.staticflickr.com/6116/6255196340_da26cf2c9e_z.jpg","id": 397133}],"annotations": [{"segmentation": [[510.66,423.01,511.72,420.03,510.45,416.0,510.34,413.02,510.77,410.26]],"area": 702.1057499999998,"iscrowd": 0,"image_id": 397133,"bbox": [473.07,395.93,38.65,28.67],"category_id": 18,"id": 1768},{"segmentation": {"counts": [272,2,4,4,4,4,2,9,1,2,16,43,143,24,272750],"size": [427,640]},"area": 220834,"iscrowd": 1,"image_id": 397133,"bbox": [0,34,639,388],"category_id": 1,"id": 900100397133}],"categories": [{"supercategory": "person","id": 1,"name": "person","keypoints": ["nose","left_eye"],"skeleton": [[16,14],[14,12]]},{"supercategory": "animal","id": 18,"name": "dog"}]}"#;

    #[test]
    fn reads_official_coco_layout() {
        let ds = CocoDataset::from_json(REAL, "real").expect("valid COCO");
        assert_eq!(ds.images[0].id, 397133);
        assert_eq!(ds.annotations[1].id, 900100397133);
        assert_eq!(ds.category_name(18), Some("dog"));
        assert!(matches!(ds.annotations[0].segmentation, Some(Segmentation::Polygons(_))));
        match &ds.annotations[1].segmentation {
            Some(Segmentation::Rle(r)) => {
                let m = r.decode().expect("runs cover the image");
                assert_eq!(m.len(), 427 * 640);
                assert_eq!(m.iter().filter(|b| **b).count(), 2 + 4 + 4 + 9 + 2 + 43 + 24);
            }
            other => panic!("expected RLE, got {other:?}"),
        }
    }

    #[test]
    fn rle_round_trips_and_matches_pycocotools_strings() {
        let (w, h) = (5u32, 4u32);
        let mask: Vec<bool> = (0..20).map(|i| (i % 5) >= 2 && (i / 5) < 3).collect();
        let r = Rle::encode(&mask, w, h);
        assert_eq!(r.decode().expect("valid"), mask);
        assert_eq!(r.counts, RleCounts::Uncompressed(vec![8, 3, 1, 3, 1, 3, 1]));
        // strings produced by pycocotools 2.0 mask.encode / frPyObjects for the same runs
        assert_eq!(r.compressed().counts, RleCounts::Compressed("8310000".into()));
        assert_eq!(compress(&[100, 50, 20, 30, 1000]), "T3b1d0\\Odn0");
        assert_eq!(decompress("T3b1d0\\Odn0"), Ok(vec![100, 50, 20, 30, 1000]));
        // 30x40 mask: rows 3..20 x cols 5..33 plus rows 10..25 x cols 30..38, area 566
        let mut m2 = vec![false; 30 * 40];
        for y in 0..30 {
            for x in 0..40 {
                m2[y * 40 + x] = (3..20).contains(&y) && (5..33).contains(&x) || (10..25).contains(&y) && (30..38).contains(&x);
            }
        }
        let py = Rle {
            counts: RleCounts::Compressed("i4a0=0000000000000000000000000000000000000000000000005K0007I00000000b1".into()),
            size: [30, 40],
        };
        assert_eq!(py.decode().expect("valid"), m2);
        assert_eq!(Rle::encode(&m2, 40, 30).compressed(), py);
        assert_eq!(m2.iter().filter(|b| **b).count(), 566);
    }

    #[test]
    fn rejects_inconsistent_files() {
        let short_rle = REAL.replace(",272750]", "]");
        assert!(CocoDataset::from_json(&short_rle, "x").is_err());
        let bad_ref = REAL.replace("\"image_id\": 289343", "").replace("\"image_id\": 397133,\"bbox\": [473", "\"image_id\": 5,\"bbox\": [473");
        assert!(CocoDataset::from_json(&bad_ref, "x").is_err());
        let bad_box = REAL.replace("[473.07,395.93,38.65,28.67]", "[473.07,395.93,-38.65,28.67]");
        assert!(CocoDataset::from_json(&bad_box, "x").is_err());
        assert!(CocoDataset::from_json("{\"images\": 3}", "x").is_err());
        assert!(CocoDataset::from_json("not json", "x").is_err());
    }
}
