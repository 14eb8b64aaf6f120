//! `hri train` and `hri eval detect`: the clap subcommands the `hri` binary mounts.

use std::path::PathBuf;

use clap::{Args, Subcommand};

use crate::checkpoint::Fnv64;
use crate::config::{ModelConfig, TrunkKind};
use crate::dataset::Dataset;
use crate::detector::{auto_device, init_threads, Detector};
use crate::error::ModelError;
use crate::metrics::{self, EvalReport};
use crate::train::{self, LrSchedule, TrainJob, TrainOptions};

/// Model commands.
// Parsed once per process: the variants' size difference does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Train the detector on a COCO-format dataset and write a .safetensors checkpoint.
    Train(TrainArgs),
    /// Evaluate a model.
    Eval {
        #[command(subcommand)]
        what: EvalCommand,
    },
}

#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// AP50, top-1 recognition, total accuracy and inference time on a COCO-format dataset.
    Detect(EvalDetectArgs),
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Dataset directory (annotations.json + images).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Architecture.
    #[arg(long, value_enum, default_value_t = TrunkKind::Compact)]
    pub config: TrunkKind,
    /// Output checkpoint (.safetensors; the .json sidecar is written beside it).
    #[arg(long)]
    pub out: PathBuf,
    /// Training steps (one image each).
    #[arg(long, default_value_t = 3000)]
    pub steps: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = 1e-4)]
    pub lr: f64,
    /// Seed of the initialisation, sampling and augmentation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Validate and checkpoint every this many steps (0: only at the end).
    #[arg(long, default_value_t = 500)]
    pub val_every: usize,
    /// Images held out for validation.
    #[arg(long, default_value_t = 50)]
    pub val_images: usize,
    /// Network input side (the paper: 400).
    #[arg(long)]
    pub image_size: Option<i64>,
    /// CPU threads for libtorch.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// torchvision VGG-16 weights as safetensors (vgg16 config; the trunk is then frozen).
    #[arg(long)]
    pub vgg_weights: Option<PathBuf>,
    /// Continue training from this checkpoint (its config and classes are kept).
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Initialise from this checkpoint (its classes are kept) with this command's config;
    /// unlike --resume the anchor set may change (new shapes start from the nearest old one).
    #[arg(long, conflicts_with = "resume")]
    pub init: Option<PathBuf>,
    /// Learning-rate schedule from --lr.
    #[arg(long, value_enum, default_value_t = LrSchedule::Constant)]
    pub lr_schedule: LrSchedule,
    /// Floor of the cosine and step schedules.
    #[arg(long, default_value_t = 0.0)]
    pub lr_min: f64,
    /// Colour jitter strength (brightness, contrast, channel gains within +-this; 0: none).
    #[arg(long, default_value_t = 0.0)]
    pub jitter: f32,
    /// Anchor sizes (sqrt of area, network pixels), comma-separated; default: the config's.
    #[arg(long, value_delimiter = ',')]
    pub anchor_sizes: Option<Vec<f32>>,
    /// Anchor aspect ratios (height / width), comma-separated; default: the config's.
    #[arg(long, value_delimiter = ',')]
    pub anchor_aspects: Option<Vec<f32>>,
    /// Channels sampled from the trunk's stride-8 map beside the stride-16 one (thin
    /// objects); with --init from a checkpoint without them, training starts from its outputs.
    #[arg(long)]
    pub fine_channels: Option<i64>,
    /// The same from the stride-4 map, appended after them.
    #[arg(long)]
    pub finest_channels: Option<i64>,
    /// Class names whose images are drawn --oversample-factor times per epoch (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub oversample: Vec<String>,
    #[arg(long, default_value_t = 2)]
    pub oversample_factor: usize,
    /// More training datasets (all of their images train; validation comes from --dataset).
    #[arg(long)]
    pub extra_dataset: Vec<PathBuf>,
    /// Train only the variables whose names start with one of these (comma-separated), e.g.
    /// `recognition.cls` to fit the class layer of a --resume'd checkpoint on its descriptor.
    #[arg(long, value_delimiter = ',')]
    pub train_only: Vec<String>,
    /// Hide the progress bar.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct EvalDetectArgs {
    /// Checkpoint (.safetensors with its .json sidecar).
    #[arg(long)]
    pub weights: PathBuf,
    /// Dataset directory (annotations.json + images).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Directory for eval_report.json and detections_coco.json.
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    /// CPU threads for libtorch.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Most images evaluated (0: all).
    #[arg(long, default_value_t = 0)]
    pub limit: usize,
    /// Operating score threshold for total accuracy (default: the checkpoint's).
    #[arg(long)]
    pub score_threshold: Option<f32>,
    /// Score AP COCO-style: every class of a box above 0.01 is a detection, NMS per class
    /// (default: one label per box and class-agnostic NMS, as the robot's detector reports).
    #[arg(long)]
    pub per_class: bool,
}

/// Runs one model command, printing a summary to stdout.
pub fn run(cmd: Command) -> Result<(), ModelError> {
    match cmd {
        Command::Train(a) => run_train(a),
        Command::Eval { what: EvalCommand::Detect(a) } => run_eval(a).map(|_| ()),
    }
}

fn run_train(a: TrainArgs) -> Result<(), ModelError> {
    init_threads(a.threads);
    train::check_out_path(&a.out)?;
    let mut config = match &a.init {
        Some(p) => crate::checkpoint::read_sidecar(p)?.config,
        None => ModelConfig::for_trunk(a.config),
    };
    if let Some(s) = a.image_size {
        config.image_size = s;
    }
    if let Some(v) = a.anchor_sizes {
        config.anchor_sizes = v;
    }
    if let Some(v) = a.anchor_aspects {
        config.anchor_aspects = v;
    }
    if a.fine_channels.is_some() {
        config.fine_channels = a.fine_channels;
    }
    if a.finest_channels.is_some() {
        config.finest_channels = a.finest_channels;
    }
    config.validate()?;
    let job = TrainJob {
        dataset: a.dataset,
        config,
        out: a.out.clone(),
        options: TrainOptions {
            steps: a.steps,
            lr: a.lr,
            schedule: a.lr_schedule,
            lr_min: a.lr_min,
            jitter: a.jitter,
            oversample: vec![],
            oversample_factor: a.oversample_factor,
            seed: a.seed,
            val_every: a.val_every,
            progress: !a.quiet,
            ..TrainOptions::default()
        },
        val_images: a.val_images,
        vgg_weights: a.vgg_weights,
        resume: a.resume,
        init: a.init,
        extra_datasets: a.extra_dataset,
        oversample_names: a.oversample,
        train_only: a.train_only,
    };
    let r = train::run_job(&job)?;
    println!("trained {} steps in {:.0} s on {:?}", r.steps, r.seconds, auto_device());
    println!("loss first {} steps {:.4} -> last {:.4}", job.options.window, r.first.total, r.last.total);
    if let Some(v) = &r.validation {
        print_report(v);
    }
    println!("wrote {}", a.out.display());
    Ok(())
}

/// Evaluates a checkpoint on a dataset; writes the report and COCO results into `a.out`.
pub fn run_eval(a: EvalDetectArgs) -> Result<EvalReport, ModelError> {
    init_threads(a.threads);
    let mut det = Detector::load(&a.weights, auto_device())?;
    if let Some(t) = a.score_threshold {
        let mut o = det.options();
        o.score_threshold = t;
        det.set_options(o);
    }
    let ds = Dataset::open(&a.dataset)?;
    let class_map = ds.class_map(det.classes())?;
    let n = if a.limit == 0 { ds.len() } else { a.limit.min(ds.len()) };
    let idx: Vec<usize> = (0..n).collect();
    let mut hash = Fnv64::default();
    let samples = train::prepare_samples(&ds, &idx, det.net().cfg.image_size, &class_map, &mut hash, true)?;
    let mut results = Vec::new();
    let report = train::evaluate_prepared_mode(det.net(), det.classes(), &samples, Some(&mut results), det.options(), a.per_class)?;
    std::fs::create_dir_all(&a.out).map_err(|e| ModelError::io(&a.out, e))?;
    let rp = a.out.join("eval_report.json");
    let text = serde_json::to_string_pretty(&report).map_err(|e| ModelError::json(&rp, e))?;
    std::fs::write(&rp, text).map_err(|e| ModelError::io(&rp, e))?;
    let cp = a.out.join("detections_coco.json");
    metrics::write_coco_results(&cp, &results)?;
    print_report(&report);
    println!("wrote {} and {}", rp.display(), cp.display());
    Ok(report)
}

fn print_report(r: &EvalReport) {
    println!("images {} objects {}", r.images, r.objects);
    for (name, ap) in &r.ap50_per_class {
        match ap {
            Some(v) => println!("  AP50 {name:<20} {v:.3}"),
            None => println!("  AP50 {name:<20} (no ground truth)"),
        }
    }
    let top1: Vec<String> =
        r.top1_per_class.iter().filter_map(|(n, v)| v.map(|v| format!("{n} {v:.2}"))).collect();
    if !top1.is_empty() {
        println!("  top-1 per class: {}", top1.join(", "));
    }
    println!(
        "mAP50 {:.3}  top-1 {:.3}  total accuracy {:.3} (recall {:.3} at score >= {})  ms median {:.1} p90 {:.1}",
        r.map50, r.top1, r.total_accuracy, r.total_recall, r.operating_threshold, r.ms_median, r.ms_p90
    );
}
