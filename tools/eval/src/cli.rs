//! `hri eval incremental`: the clap subcommand the `hri` binary mounts.

use std::path::PathBuf;

use clap::{Args, Subcommand};

use hri_learner::config::LearnerConfig;
use crate::error::EvalError;
use crate::experiment::{self, ExperimentConfig, Source};

/// Learner evaluations.
#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// Add novel classes one by one and measure top-1 (paper Figs. 6 and 7), eq. (2) vs uniform.
    Incremental(IncrementalArgs),
}

#[derive(Debug, Args)]
pub struct IncrementalArgs {
    /// Novel classes to add (at most 10).
    #[arg(long, default_value_t = 10)]
    pub added: usize,
    /// Positives from the robot's helix collection or from independent views.
    #[arg(long, value_enum, default_value_t = Source::Robot)]
    pub source: Source,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Trunk + base head checkpoint.
    #[arg(long, default_value = "models/weights/compact.safetensors")]
    pub checkpoint: PathBuf,
    /// Output directory (incremental.csv, incremental.png).
    #[arg(long, default_value = "results/incremental")]
    pub out: PathBuf,
    /// Positive views per novel class.
    #[arg(long, default_value_t = 40)]
    pub views: usize,
    /// Test scenes per novel class.
    #[arg(long, default_value_t = 30)]
    pub test_views: usize,
    /// Base scenes for the bank and for the base test set (each).
    #[arg(long, default_value_t = 240)]
    pub base_images: usize,
    /// Rendered image side (the network's input size).
    #[arg(long, default_value_t = 400)]
    pub image_size: u32,
    /// Base-bank samples kept per base class.
    #[arg(long, default_value_t = 40)]
    pub bank_per_class: usize,
    /// Negatives drawn per positive.
    #[arg(long, default_value_t = 10)]
    pub negatives_per_positive: usize,
    /// L2 penalty of the trained row.
    #[arg(long, default_value_t = 1e-4)]
    pub weight_decay: f32,
    /// SGD epochs per class and round.
    #[arg(long, default_value_t = 20)]
    pub epochs: usize,
    /// Calibrate each new column's bias to win on at most this share of held-out bank
    /// samples (0 turns calibration off).
    #[arg(long, default_value_t = 0.004)]
    pub max_fpr: f64,
    /// Copies of each hard negative in the second round of training (0: one round only).
    #[arg(long, default_value_t = 6)]
    pub hard_negative_copies: usize,
    /// Bank samples within this logit margin of the new column count as hard negatives.
    #[arg(long, default_value_t = 0.0)]
    pub hard_negative_margin: f32,
    /// Scales each teaching crop is shown at (comma separated).
    #[arg(long, value_delimiter = ',', default_values_t = vec![3.0f32, 1.0, 0.6])]
    pub scales: Vec<f32>,
    /// Add mirrored copies of the teaching crops (the helix already sees both sides).
    #[arg(long)]
    pub mirror: bool,
    /// Context around the object in each teaching crop, as a share of its side.
    #[arg(long, default_value_t = 1.5)]
    pub crop_context: f32,
    /// With `--source robot`: also teach from the fixed camera's view of the table, as the
    /// live system does (the object's box in it, the proposals away from it as negatives).
    #[arg(long)]
    pub with_scene: bool,
    /// Paste teaching crops into base scenes, N x N per scene (0: grey mosaics).
    #[arg(long, default_value_t = 0)]
    pub scene_cells: u32,
    /// Replace the checkpoint's class-head descriptor: side of its pooled grid (0: off).
    #[arg(long)]
    pub descriptor_pool: Option<i64>,
    /// Norm of the descriptor (with --descriptor-pool).
    #[arg(long, default_value_t = 10.0)]
    pub descriptor_scale: f64,
    /// Map the descriptor is pooled from (with --descriptor-pool).
    #[arg(long, value_enum, default_value_t = hri_models::DescriptorSource::Sampling)]
    pub descriptor_source: hri_models::DescriptorSource,
    /// libtorch threads.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Hide progress bars.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(cmd: EvalCommand) -> Result<(), EvalError> {
    match cmd {
        EvalCommand::Incremental(a) => {
            let mut learner = LearnerConfig { negatives_per_positive: a.negatives_per_positive, bank_per_class: a.bank_per_class, threads: a.threads, seed: a.seed, ..LearnerConfig::default() };
            learner.sgd.weight_decay = a.weight_decay;
            learner.sgd.epochs = a.epochs;
            learner.max_false_positive_rate = (a.max_fpr > 0.0).then_some(a.max_fpr);
            learner.crop_context = a.crop_context;
            learner.hard_negative_copies = a.hard_negative_copies;
            learner.hard_negative_margin = a.hard_negative_margin;
            learner.augment = hri_learner::crops::Augment { scales: a.scales, mirror: a.mirror, scene_cells: a.scene_cells };
            let cfg = ExperimentConfig {
                checkpoint: a.checkpoint,
                descriptor: a.descriptor_pool.map(|pool| hri_models::DescriptorConfig { source: a.descriptor_source, pool, scale: a.descriptor_scale }),
                with_scene: a.with_scene,
                added: a.added,
                source: a.source,
                seed: a.seed,
                out: a.out,
                views: a.views,
                test_views: a.test_views,
                base_images: a.base_images,
                image_size: a.image_size,
                learner,
                progress: !a.quiet,
            };
            let s = experiment::run(&cfg)?;
            print!("{}", experiment::summary_text(&s));
            Ok(())
        }
    }
}
