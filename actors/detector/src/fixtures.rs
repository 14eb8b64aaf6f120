//! Small random-weight models for tests and benchmarks, saved as real checkpoints so the actor
//! loads them exactly as it loads the shipped one.

use std::path::{Path, PathBuf};

use hri_models::checkpoint::{self, ClassEntry};
use hri_models::config::ModelConfig;
use hri_models::DetectorNet;
use tch::Device;

use crate::error::DetectorError;

/// A compact network small enough to run in a few milliseconds (64x64 input, fc7 of 32).
pub fn tiny_config() -> ModelConfig {
    ModelConfig::tiny()
}

/// Classes of the fixture checkpoints.
pub fn classes(n: usize) -> Vec<ClassEntry> {
    const NAMES: [&str; 4] = ["cup", "cell phone", "book", "scissors"];
    (0..n).map(|i| ClassEntry { id: i as u32 + 1, name: NAMES.get(i).map_or_else(|| format!("class {i}"), |s| (*s).to_owned()) }).collect()
}

/// Saves a network of `cfg` with seeded random weights and `n_classes` classes under `dir`.
pub fn random_checkpoint(dir: &Path, cfg: &ModelConfig, n_classes: usize, seed: i64) -> Result<PathBuf, DetectorError> {
    tch::manual_seed(seed);
    let net = DetectorNet::new(cfg, n_classes, Device::Cpu)?;
    let path = dir.join("random.safetensors");
    checkpoint::save(&net, &classes(n_classes), "random-fixture", 0, serde_json::json!({}), &path)?;
    Ok(path)
}
