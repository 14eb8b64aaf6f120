//! The learner's configuration (serde, every field defaulted) and its SGD parameters.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::crops::Augment;
use crate::error::LearnerError;

/// How negatives are drawn from the negative bank.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum SamplerKind {
    /// Eq. (2): P_draw(C_i) = P(pred(X_new) = C_i), with a floor.
    Confusion,
    /// Every class of the bank equally likely.
    Uniform,
}

/// SGD on one class column (row of the head).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SgdConfig {
    pub lr: f32,
    pub momentum: f32,
    /// L2 penalty on the trained row.
    pub weight_decay: f32,
    /// Passes over positives + negatives (per round: see `hard_negative_copies`).
    pub epochs: usize,
    pub batch: usize,
}

impl Default for SgdConfig {
    fn default() -> Self {
        SgdConfig { lr: 0.05, momentum: 0.9, weight_decay: 1e-4, epochs: 20, batch: 32 }
    }
}

/// Everything the learner needs; `Default` gives a working setup under `data/learner`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LearnerConfig {
    /// Registry, heads, feature files and in-flight requests live here.
    pub data_dir: PathBuf,
    /// Trunk + base head checkpoint (`.safetensors` with its `.json` sidecar).
    pub checkpoint: PathBuf,
    /// COCO dataset of base-class images the base part of the negative bank is built from
    /// (once, on first start); `None`: only classes taught since are in the bank.
    pub base_dataset: Option<PathBuf>,
    /// Base-bank samples kept per base class.
    pub bank_per_class: usize,
    pub sgd: SgdConfig,
    /// Negatives drawn per positive.
    pub negatives_per_positive: usize,
    /// Share of those drawn from the bank's background proposals (the rest from classes).
    pub background_share: f64,
    /// After training, the new column's bias is lowered until it wins on at most this share
    /// of held-out bank samples (other classes, background); `None`: no calibration.
    pub max_false_positive_rate: Option<f64>,
    pub sampler: SamplerKind,
    /// After training, the bank samples (of the training split) the column wins on or comes
    /// within `hard_negative_margin` of are added this many times to the negatives and the
    /// column is trained again from where it stopped (0: one round, no bootstrapping).
    pub hard_negative_copies: usize,
    pub hard_negative_margin: f32,
    /// Share of the negatives (relative to the bank draw) taken from a request's scene
    /// negatives, the other objects seen where the class was taught.
    pub scene_negative_share: f64,
    /// Share of the held-out bank a new column may win on so that it wins on the object the
    /// person pointed at, in the fixed camera's view (above `max_false_positive_rate`).
    pub scene_max_false_positive_rate: f64,
    /// Logit margin by which a new column loses on the scene's other objects and, where that
    /// allows, wins on the pointed object (1.0: a two-way tie's 0.5 becomes at most 0.27, under
    /// the detector's 0.3 threshold).
    pub scene_gap: f32,
    /// When the new class wins on another object of the scene as much as on its own, train it
    /// once more against those objects (false: publish it as placed).
    pub scene_round: bool,
    /// Smallest P_draw of any class in the bank (eq. (2) floor).
    pub draw_floor: f64,
    /// Seed of initialisation, sampling and SGD order.
    pub seed: u64,
    /// Fewest crops a teach request must carry.
    pub min_crops: usize,
    /// Smallest crop side in pixels.
    pub min_crop_side: u32,
    /// Fewest bank samples needed to train a column.
    pub min_negatives: usize,
    /// Crop pixels to network-input pixels (1.0: crops come from frames of the network's
    /// input size, so they are pasted into the feature mosaic at their own scale).
    pub crop_scale: f32,
    /// Scales and mirroring each teaching crop is shown at (every copy is a positive).
    pub augment: Augment,
    /// Context around the object in the crops the base bank is cut with (as the detector's
    /// collection cuts them: the box squared and grown by this share of its side).
    pub crop_context: f32,
    /// Side of those crops, pixels (the detector's `crop_size`).
    pub crop_size: u32,
    /// Most requests waiting; more are rejected.
    pub queue_capacity: usize,
    /// Seconds between republications of the current model on every robot's key (so that a
    /// detector that starts late catches up); each costs a whole head per robot served.
    pub republish_s: u64,
    /// Times an interrupted request is re-run after a restart before it is failed.
    pub max_attempts: u32,
    /// libtorch intra-op threads.
    pub threads: usize,
    /// Registries kept on disk, so many versions back a rollback can reach (older ones and the
    /// files only they name are deleted; a version's own files are a head of about 0.4 MB and
    /// the positives of the class it changed).
    pub keep_versions: usize,
    /// The installation's model key, which signs every model update (created when absent);
    /// `None`: `model.key` in `data_dir`. The detector must be given the same file.
    pub model_key: Option<PathBuf>,
}

impl LearnerConfig {
    /// Where the model key is.
    pub fn model_key_path(&self) -> PathBuf {
        self.model_key.clone().unwrap_or_else(|| self.data_dir.join("model.key"))
    }
}

impl Default for LearnerConfig {
    fn default() -> Self {
        LearnerConfig {
            data_dir: PathBuf::from("data/learner"),
            checkpoint: PathBuf::from("models/weights/compact.safetensors"),
            base_dataset: None,
            bank_per_class: 40,
            sgd: SgdConfig::default(),
            negatives_per_positive: 10,
            background_share: 0.25,
            max_false_positive_rate: Some(0.004),
            sampler: SamplerKind::Confusion,
            hard_negative_copies: 6,
            hard_negative_margin: 0.0,
            scene_negative_share: 0.2,
            scene_max_false_positive_rate: 0.02,
            scene_gap: 1.0,
            scene_round: true,
            draw_floor: 0.01,
            seed: 0,
            min_crops: 5,
            min_crop_side: 8,
            min_negatives: 10,
            crop_scale: 1.0,
            augment: Augment::default(),
            crop_context: 1.5,
            crop_size: 128,
            queue_capacity: 8,
            republish_s: 10,
            max_attempts: 2,
            threads: 2,
            keep_versions: 32,
            model_key: None,
        }
    }
}

impl LearnerConfig {
    /// Bank rows per base object: its box in the frame and its crop at every augment scale.
    pub fn bank_group(&self) -> usize {
        1 + self.augment.scales.len()
    }

    pub fn validate(&self) -> Result<(), LearnerError> {
        let bad = |m: String| Err(LearnerError::Config(m));
        let s = &self.sgd;
        if !(s.lr.is_finite() && s.lr > 0.0 && (0.0..1.0).contains(&s.momentum) && s.weight_decay.is_finite() && s.weight_decay >= 0.0) {
            return bad(format!("sgd lr {} / momentum {} / weight_decay {} out of range", s.lr, s.momentum, s.weight_decay));
        }
        if s.epochs == 0 || s.batch == 0 {
            return bad("sgd epochs and batch must be positive".into());
        }
        if self.max_false_positive_rate.is_some_and(|f| !(0.0..=0.5).contains(&f)) {
            return bad(format!("max_false_positive_rate {:?} not in [0, 0.5]", self.max_false_positive_rate));
        }
        if !(0.0..=1.0).contains(&self.background_share) {
            return bad(format!("background_share {} not in [0, 1]", self.background_share));
        }
        if !(self.hard_negative_margin.is_finite() && self.hard_negative_margin >= 0.0) {
            return bad(format!("hard_negative_margin {} must be finite and not negative", self.hard_negative_margin));
        }
        if self.negatives_per_positive == 0 {
            return bad("negatives_per_positive must be positive".into());
        }
        if !(0.0..0.5).contains(&self.draw_floor) {
            return bad(format!("draw_floor {} not in [0, 0.5)", self.draw_floor));
        }
        if self.min_crops == 0 || self.min_crop_side == 0 || self.queue_capacity == 0 || self.keep_versions == 0 || self.republish_s == 0 {
            return bad("min_crops, min_crop_side, queue_capacity, keep_versions and republish_s must be positive".into());
        }
        if !(self.crop_scale.is_finite() && self.crop_scale >= 0.05 && self.crop_scale <= 20.0) {
            return bad(format!("crop_scale {} not in [0.05, 20]", self.crop_scale));
        }
        if self.augment.scales.is_empty() || self.augment.scales.iter().any(|s| !(s.is_finite() && *s >= 0.05 && *s <= 4.0)) {
            return bad(format!("augment.scales {:?}: need at least one, each in [0.05, 4]", self.augment.scales));
        }
        if !(self.scene_gap.is_finite() && (0.0..=10.0).contains(&self.scene_gap)) {
            return bad(format!("scene_gap {} not in [0, 10]", self.scene_gap));
        }
        if !(0.0..=1.0).contains(&self.scene_negative_share) || !(0.0..=1.0).contains(&self.scene_max_false_positive_rate) {
            return bad(format!("scene_negative_share {} or scene_max_false_positive_rate {} not in [0, 1]", self.scene_negative_share, self.scene_max_false_positive_rate));
        }
        if !(0.0..=2.0).contains(&self.crop_context) || !(8..=512).contains(&self.crop_size) {
            return bad(format!("crop_context {} not in [0, 2] or crop_size {} not in 8..=512", self.crop_context, self.crop_size));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_hold_and_out_of_range_settings_are_refused_by_name() {
        assert!(LearnerConfig::default().validate().is_ok());
        for (cfg, name) in [
            (LearnerConfig { republish_s: 0, ..Default::default() }, "republish_s"),
            (LearnerConfig { queue_capacity: 0, ..Default::default() }, "queue_capacity"),
            (LearnerConfig { draw_floor: 0.7, ..Default::default() }, "draw_floor"),
            (LearnerConfig { crop_scale: f32::NAN, ..Default::default() }, "crop_scale"),
        ] {
            let e = cfg.validate().expect_err(name).to_string();
            assert!(e.contains(name), "{name}: {e}");
        }
    }
}
