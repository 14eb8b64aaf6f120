//! Shared fixtures: a tiny randomly initialised checkpoint (3 base classes, 64x64 input) and
//! a small COCO dataset of coloured boxes for the base negative bank, built once per test
//! binary; teach requests of coloured crops.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use hri_learner::LearnerConfig;
use hri_models::checkpoint::{self, ClassEntry};
use hri_models::config::ModelConfig;
use hri_models::dataset::{write_annotations, write_png};
use hri_models::{BBox, DetectorNet, RgbImage};
use hri_protocol::{ImageCrop, TeachRequest};

pub const BASE: [&str; 3] = ["cup", "bottle", "book"];
pub const COLOURS: [[u8; 3]; 3] = [[200, 30, 30], [30, 200, 30], [30, 30, 200]];

pub struct Fixture {
    _dir: tempfile::TempDir,
    pub checkpoint: PathBuf,
    pub dataset: PathBuf,
}

pub fn tiny_config() -> ModelConfig {
    let mut c = ModelConfig::compact();
    c.image_size = 64;
    c.compact_width = 4;
    c.rpn_channels = 8;
    c.reduce_channels = Some(8);
    c.fc_dims = [32, 32];
    c.grid = 3;
    c.pre_nms = 50;
    c.test_proposals = 20;
    c
}

pub fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        tch::manual_seed(7);
        let net = DetectorNet::new(&tiny_config(), BASE.len(), tch::Device::Cpu).expect("net");
        let classes: Vec<ClassEntry> = BASE.iter().enumerate().map(|(i, n)| ClassEntry { id: i as u32 + 1, name: (*n).into() }).collect();
        let checkpoint = dir.path().join("tiny.safetensors");
        checkpoint::save(&net, &classes, "tiny", 0, serde_json::json!({}), &checkpoint).expect("save");
        let dataset = dir.path().join("base");
        std::fs::create_dir_all(&dataset).expect("mkdir");
        let mut samples = Vec::new();
        let names: Vec<String> = (0..8).map(|i| format!("{i:03}.png")).collect();
        for (i, name) in names.iter().enumerate() {
            let mut img = RgbImage::filled(64, 64, [120, 120, 120]);
            let a = i % 3;
            let b = (i + 1) % 3;
            img.fill_rect(4, 4, 28, 28, COLOURS[a]);
            img.fill_rect(34, 30, 60, 60, COLOURS[b]);
            write_png(&dataset.join(name), &img).expect("png");
            samples.push((i as u64 + 1, name.as_str(), 64, 64, vec![(BBox::new(4.0, 4.0, 28.0, 28.0), a), (BBox::new(34.0, 30.0, 60.0, 60.0), b)]));
        }
        write_annotations(&dataset, &classes, &samples).expect("annotations");
        Fixture { _dir: dir, checkpoint, dataset }
    })
}

pub fn config(data_dir: &Path) -> LearnerConfig {
    let f = fixture();
    let mut cfg = LearnerConfig {
        data_dir: data_dir.to_path_buf(),
        checkpoint: f.checkpoint.clone(),
        base_dataset: Some(f.dataset.clone()),
        bank_per_class: 6,
        min_negatives: 5,
        threads: 1,
        ..LearnerConfig::default()
    };
    cfg.sgd.epochs = 20;
    cfg
}

pub fn crop(rgb: [u8; 3], side: u32, i: u64) -> ImageCrop {
    let mut img = RgbImage::filled(side, side, rgb);
    img.fill_rect(0, 0, (i % 5) as u32 + 1, side, [90, 90, 90]);
    ImageCrop { width: side, height: side, rgb: img.data, frame_id: i, bbox: hri_protocol::BBox::from_xywh(0.0, 0.0, side as f32, side as f32), object: None }
}

pub fn teach(id: u64, label: &str, rgb: [u8; 3], n: usize) -> TeachRequest {
    TeachRequest { request_id: id, label: label.into(), correction_of: None, crops: (0..n as u64).map(|i| crop(rgb, 20, i)).collect(), scene: None, scene_proposals: Vec::new(), words: String::new() }
}

/// Copies a data directory (to replay a crash from the same starting point).
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for e in std::fs::read_dir(from).expect("read_dir").flatten() {
        let p = e.path();
        let t = to.join(e.file_name());
        if p.is_dir() {
            copy_dir(&p, &t);
        } else {
            std::fs::copy(&p, &t).expect("copy");
        }
    }
}

/// The learner's class names in row order.
pub fn names(l: &hri_learner::Learner) -> Vec<String> {
    l.model().classes.iter().map(|c| c.name.clone()).collect()
}

/// Weights as bit patterns, to compare them exactly.
pub fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// A copy of the data directory `seed` and a learner opened on it that may write `writes` more
/// files before every write fails as a killed process's would.
pub fn copy_stopping_after(seed: &Path, writes: usize) -> Result<(tempfile::TempDir, hri_learner::Learner), hri_learner::LearnerError> {
    let dir = tempfile::tempdir().map_err(|e| hri_learner::LearnerError::io("tmp", e))?;
    copy_dir(seed, dir.path());
    let (mut l, _) = hri_learner::Learner::open(config(dir.path()))?;
    if let Some(s) = l.store_mut() {
        s.stop_after_writes(Some(writes));
    }
    Ok((dir, l))
}
