//! Training: Adam (lr 1e-4) on eq. (1), one image per step with random horizontal flips,
//! a progress bar with the loss terms, periodic validation and checkpointing.

use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::{COptimizer, Device, Tensor};

use crate::boxes::BBox;
use crate::checkpoint::{self, ClassEntry, Fnv64};
use crate::config::{ModelConfig, TrunkKind};
use crate::dataset::Dataset;
use crate::detector::{postprocess, postprocess_per_class};
use crate::error::ModelError;
use crate::image::{normalize, resize_u8};
use crate::loss::LossTerms;
use crate::metrics::{self, EvalReport, ImageResult};
use crate::model::DetectorNet;

/// One image resized to the network input, with its ground truth.
#[derive(Debug)]
pub struct PreparedSample {
    pub image_id: u64,
    /// (3, S, S) uint8.
    pub image: Tensor,
    /// Scale from network pixels back to the image's pixels.
    pub sx: f32,
    pub sy: f32,
    /// Ground truth in the image's pixels, classes 0-based.
    pub boxes: Vec<BBox>,
    pub classes: Vec<usize>,
}

impl PreparedSample {
    /// Ground truth in network pixels.
    pub fn net_boxes(&self) -> Vec<BBox> {
        self.boxes.iter().map(|b| b.scale(1.0 / self.sx, 1.0 / self.sy)).collect()
    }
}

/// Loads and resizes the samples `indices` of `ds`, mapping classes through `class_map`.
/// Also folds every image file into `hash`.
pub fn prepare_samples(ds: &Dataset, indices: &[usize], size: i64, class_map: &[usize], hash: &mut Fnv64, progress: bool) -> Result<Vec<PreparedSample>, ModelError> {
    let bar = if progress { ProgressBar::new(indices.len() as u64) } else { ProgressBar::hidden() };
    bar.set_message("loading images");
    let mut out = Vec::with_capacity(indices.len());
    for &i in indices {
        let s = ds.samples.get(i).ok_or_else(|| ModelError::dataset(&ds.root, format!("sample {i} out of range")))?;
        let bytes = std::fs::read(&s.file).map_err(|e| ModelError::io(&s.file, e))?;
        hash.update(&bytes);
        let img = ds.load_image(s)?;
        let t = resize_u8(&img.to_tensor_u8()?, size)?;
        out.push(PreparedSample {
            image_id: s.image_id,
            image: t,
            sx: s.width as f32 / size as f32,
            sy: s.height as f32 / size as f32,
            boxes: s.boxes.clone(),
            classes: s.classes.iter().map(|&c| class_map.get(c).copied().unwrap_or(c)).collect(),
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(out)
}

/// How the learning rate moves from `lr` over the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum LrSchedule {
    /// `lr` throughout.
    #[default]
    Constant,
    /// Half a cosine from `lr` at step 0 down to `lr_min` at the last step.
    Cosine,
    /// `lr` for the first 2/3 of the steps, then `lr / 10` (floored at `lr_min`).
    Step,
}

/// Learning rate at `step` (0-based) of a `steps`-long run.
pub fn lr_at(schedule: LrSchedule, lr: f64, lr_min: f64, step: usize, steps: usize) -> f64 {
    let t = if steps <= 1 { 0.0 } else { step.min(steps - 1) as f64 / (steps - 1) as f64 };
    match schedule {
        LrSchedule::Constant => lr,
        LrSchedule::Cosine => lr_min + 0.5 * (lr - lr_min) * (1.0 + (std::f64::consts::PI * t).cos()),
        LrSchedule::Step => {
            if 3 * step < 2 * steps {
                lr
            } else {
                (lr / 10.0).max(lr_min)
            }
        }
    }
}

/// Colour jitter of a (3, H, W) uint8 image: one brightness offset, one contrast factor and a
/// gain per channel, each drawn within +-`strength`; `strength` 0 returns the image unchanged.
pub fn color_jitter(img_u8: &Tensor, strength: f32, rng: &mut ChaCha8Rng) -> Result<Tensor, ModelError> {
    if strength <= 0.0 {
        return Ok(img_u8.shallow_clone());
    }
    let s = strength.min(0.9);
    let contrast = 1.0 + rng.gen_range(-s..=s);
    let brightness = 255.0 * 0.5 * rng.gen_range(-s..=s);
    let gains: Vec<f32> = (0..3).map(|_| 1.0 + 0.5 * rng.gen_range(-s..=s)).collect();
    let x = img_u8.f_to_kind(tch::Kind::Float)?;
    let mean = x.f_mean(tch::Kind::Float)?;
    let g = Tensor::from_slice(&gains).f_view([3, 1, 1])?.f_to_device(x.device())?;
    let y = x.f_sub(&mean)?.f_mul_scalar(contrast as f64)?.f_add(&mean)?.f_mul(&g)?.f_add_scalar(brightness as f64)?;
    Ok(y.f_clamp(0.0, 255.0)?.f_round()?.f_to_kind(tch::Kind::Uint8)?)
}

/// One epoch's image indices: each image once, or `factor` times when it shows one of the
/// `oversample` classes (0-based).
pub fn epoch_indices(train: &[PreparedSample], oversample: &[usize], factor: usize) -> Vec<usize> {
    let mut out = Vec::with_capacity(train.len());
    for (i, s) in train.iter().enumerate() {
        let hit = s.classes.iter().any(|c| oversample.contains(c));
        out.extend(std::iter::repeat_n(i, if hit { factor.max(1) } else { 1 }));
    }
    out
}

/// Options of a training run.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    pub steps: usize,
    /// Peak (initial) Adam learning rate.
    pub lr: f64,
    pub schedule: LrSchedule,
    /// Floor of the decaying schedules.
    pub lr_min: f64,
    /// Colour jitter strength (0: none), see [`color_jitter`].
    pub jitter: f32,
    /// Classes (0-based) whose images are drawn `oversample_factor` times per epoch.
    pub oversample: Vec<usize>,
    pub oversample_factor: usize,
    pub seed: u64,
    /// Validate (and checkpoint when `out` is set) every this many steps; 0 = only at the end.
    pub val_every: usize,
    pub flip: bool,
    pub progress: bool,
    /// Steps over which the reported first/last loss windows are averaged.
    pub window: usize,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            steps: 3000,
            lr: 1e-4,
            schedule: LrSchedule::Constant,
            lr_min: 0.0,
            jitter: 0.0,
            oversample: Vec::new(),
            oversample_factor: 1,
            seed: 0, val_every: 500, flip: true, progress: true, window: 50 }
    }
}

/// Loss of the first and last windows, and the last validation.
#[derive(Debug, Clone)]
pub struct TrainReport {
    pub steps: usize,
    pub first: LossTerms,
    pub last: LossTerms,
    pub validation: Option<EvalReport>,
    pub seconds: f64,
}

/// Trains `net` on `train` with Adam; calls `on_validate(net, step, report)` after each
/// validation on `val` (nothing when `val` is empty).
pub fn train(
    net: &mut DetectorNet,
    classes: &[ClassEntry],
    train: &[PreparedSample],
    val: &[PreparedSample],
    opts: &TrainOptions,
    mut on_validate: impl FnMut(&DetectorNet, usize, &EvalReport) -> Result<(), ModelError>,
) -> Result<TrainReport, ModelError> {
    if train.is_empty() {
        return Err(ModelError::InvalidConfig("no training images".into()));
    }
    let device = net.device();
    let mut opt = COptimizer::adam(opts.lr, 0.9, 0.999, 0.0, 1e-8, false)?;
    for t in net.vs.trainable_variables() {
        if t.requires_grad() {
            opt.add_parameters(&t, 0)?;
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let bar = if opts.progress { ProgressBar::new(opts.steps as u64) } else { ProgressBar::hidden() };
    if let Ok(style) = ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} eta {eta} {msg}") {
        bar.set_style(style.progress_chars("=> "));
    }
    let window = opts.window.max(1);
    let (mut first, mut last_sum) = (LossTerms::default(), LossTerms::default());
    let mut recent: std::collections::VecDeque<LossTerms> = std::collections::VecDeque::new();
    let mut ema: Option<LossTerms> = None;
    let mut validation = None;
    let size = net.cfg.image_size as f32;
    let start = Instant::now();
    let epoch = epoch_indices(train, &opts.oversample, opts.oversample_factor);
    let mut order: Vec<usize> = Vec::new();
    for step in 0..opts.steps {
        if order.is_empty() {
            order = epoch.clone();
            for i in (1..order.len()).rev() {
                let j = rng.gen_range(0..=i);
                order.swap(i, j);
            }
        }
        let Some(idx) = order.pop() else { break };
        if opts.schedule != LrSchedule::Constant {
            opt.set_learning_rate(lr_at(opts.schedule, opts.lr, opts.lr_min, step, opts.steps))?;
        }
        let s = &train[idx];
        let mut gts = s.net_boxes();
        let mut img = color_jitter(&s.image, opts.jitter, &mut rng)?;
        if opts.flip && rng.gen_bool(0.5) {
            img = img.f_flip([2])?;
            gts = gts.iter().map(|b| BBox::new(size - b.x2, b.y1, size - b.x1, b.y2)).collect();
        }
        let cls: Vec<i64> = s.classes.iter().map(|&c| c as i64 + 1).collect();
        let x = normalize(&img, device)?;
        let (loss, terms) = net.loss(&x, &gts, &cls, &mut rng)?;
        if let Some((term, value)) = terms.non_finite() {
            return Err(ModelError::Diverged { step, term, value });
        }
        opt.zero_grad()?;
        loss.f_backward()?;
        opt.step()?;
        if step < window {
            first.add_scaled(&terms, 1.0 / window.min(opts.steps) as f64);
        }
        recent.push_back(terms);
        last_sum.add_scaled(&terms, 1.0);
        if recent.len() > window {
            if let Some(old) = recent.pop_front() {
                last_sum.add_scaled(&old, -1.0);
            }
        }
        let e = ema.get_or_insert(terms);
        let mut upd = LossTerms::default();
        upd.add_scaled(e, 0.98);
        upd.add_scaled(&terms, 0.02);
        *e = upd;
        bar.set_message(format!(
            "loss {:.3} (cls {:.3} bb1 {:.3} bb2 {:.3} o1 {:.3} o2 {:.3})",
            e.total, e.class, e.bbox1, e.bbox2, e.objectness1, e.objectness2
        ));
        bar.inc(1);
        let at_val = opts.val_every > 0 && (step + 1) % opts.val_every == 0;
        if (at_val || step + 1 == opts.steps) && !val.is_empty() {
            let r = evaluate_prepared(net, classes, val, None)?;
            let line = format!(
                "step {}: loss {:.3} (cls {:.3} bb1 {:.3} bb2 {:.3} o1 {:.3} o2 {:.3}) | val AP50 {:.3} top-1 {:.3} total acc {:.3} ({} images)",
                step + 1,
                e.total,
                e.class,
                e.bbox1,
                e.bbox2,
                e.objectness1,
                e.objectness2,
                r.map50,
                r.top1,
                r.total_accuracy,
                val.len()
            );
            bar.suspend(|| println!("{line}"));
            on_validate(net, step + 1, &r)?;
            validation = Some(r);
        }
    }
    bar.finish_and_clear();
    let mut last = LossTerms::default();
    last.add_scaled(&last_sum, 1.0 / recent.len().max(1) as f64);
    Ok(TrainReport { steps: opts.steps, first, last, validation, seconds: start.elapsed().as_secs_f64() })
}

/// Evaluates `net` on prepared samples: AP50 per class (all detections above 0.01),
/// top-1 on ground-truth boxes, total accuracy at the config's score threshold, and the
/// network's per-frame time. COCO results are appended to `results` when given.
pub fn evaluate_prepared(
    net: &DetectorNet,
    classes: &[ClassEntry],
    samples: &[PreparedSample],
    results: Option<&mut Vec<hri_coco::DetectionResult>>,
) -> Result<EvalReport, ModelError> {
    evaluate_prepared_with(net, classes, samples, results, net.cfg.detect)
}

/// [`evaluate_prepared`] with explicit detection options (their threshold is the operating one).
pub fn evaluate_prepared_with(
    net: &DetectorNet,
    classes: &[ClassEntry],
    samples: &[PreparedSample],
    results: Option<&mut Vec<hri_coco::DetectionResult>>,
    options: crate::config::DetectOptions,
) -> Result<EvalReport, ModelError> {
    evaluate_prepared_mode(net, classes, samples, results, options, false)
}

/// [`evaluate_prepared_with`]; `per_class` scores AP on [`postprocess_per_class`] detections
/// (every class of a box, per-class NMS) instead of one label per box. Top-1 is the same
/// either way; total accuracy differs only where boxes of different classes overlap.
pub fn evaluate_prepared_mode(
    net: &DetectorNet,
    classes: &[ClassEntry],
    samples: &[PreparedSample],
    mut results: Option<&mut Vec<hri_coco::DetectionResult>>,
    options: crate::config::DetectOptions,
    per_class: bool,
) -> Result<EvalReport, ModelError> {
    let device = net.device();
    let mut eval_opts = options;
    let operating = eval_opts.score_threshold;
    eval_opts.score_threshold = 0.01;
    eval_opts.max_detections = eval_opts.max_detections.max(100);
    let mut images = Vec::with_capacity(samples.len());
    let mut times = Vec::with_capacity(samples.len());
    let (mut top1_hits, mut objects) = (0usize, 0usize);
    let mut class_hits = vec![(0usize, 0usize); classes.len()];
    for s in samples {
        let t0 = Instant::now();
        let x = normalize(&s.image, device)?;
        let raw = net.infer(&x)?;
        let dets = if per_class {
            postprocess_per_class(&raw, &eval_opts, s.sx, s.sy)
        } else {
            postprocess(&raw, &eval_opts, s.sx, s.sy)
        };
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        if !s.boxes.is_empty() {
            let (_, probs) = net.region_features(&x, &s.net_boxes())?;
            let fg = probs.f_narrow(1, 1, probs.size()[1] - 1)?.f_argmax(1, false)?.f_to_device(Device::Cpu)?;
            let pred: Vec<i64> = Vec::<i64>::try_from(fg)?;
            for (p, c) in pred.iter().zip(&s.classes) {
                let hit = *p as usize == *c;
                top1_hits += usize::from(hit);
                if let Some(e) = class_hits.get_mut(*c) {
                    e.0 += usize::from(hit);
                    e.1 += 1;
                }
            }
            objects += s.boxes.len();
        }
        if let Some(r) = results.as_deref_mut() {
            r.extend(metrics::coco_results(s.image_id, &dets, classes));
        }
        images.push(ImageResult { gt_boxes: s.boxes.clone(), gt_classes: s.classes.clone(), detections: dets });
    }
    let aps = metrics::ap_per_class(&images, classes.len(), 0.5);
    let (total_accuracy, total_recall) = metrics::total_accuracy(&images, operating);
    Ok(EvalReport {
        images: samples.len(),
        objects,
        ap50_per_class: classes.iter().map(|c| c.name.clone()).zip(aps.iter().copied()).collect(),
        map50: metrics::mean_ap(&aps),
        top1: if objects == 0 { 0.0 } else { top1_hits as f32 / objects as f32 },
        top1_per_class: classes
            .iter()
            .zip(&class_hits)
            .map(|(c, &(h, n))| (c.name.clone(), (n > 0).then(|| h as f32 / n as f32)))
            .collect(),
        total_accuracy,
        total_recall,
        operating_threshold: operating,
        ms_median: metrics::quantile(&times, 0.5),
        ms_p90: metrics::quantile(&times, 0.9),
    })
}

/// What `hri train` does: open the dataset, hold out a validation split, train, and write
/// the checkpoint (at every validation and at the end).
#[derive(Debug, Clone)]
pub struct TrainJob {
    pub dataset: PathBuf,
    pub config: ModelConfig,
    pub out: PathBuf,
    pub options: TrainOptions,
    /// Images held out for validation (taken from the end of the dataset).
    pub val_images: usize,
    /// torchvision VGG-16 weights (safetensors) for the vgg16 config; the trunk is then frozen.
    pub vgg_weights: Option<PathBuf>,
    /// Continue from this checkpoint instead of a fresh initialisation.
    pub resume: Option<PathBuf>,
    /// Initialise `config`'s network from this checkpoint (its classes are kept); unlike
    /// `resume`, the anchor set may differ (see [`checkpoint::init_from`]).
    pub init: Option<PathBuf>,
    /// More datasets whose images are all used for training (validation comes from `dataset`).
    pub extra_datasets: Vec<PathBuf>,
    /// Names of classes to oversample (resolved into `options.oversample`).
    pub oversample_names: Vec<String>,
    /// When not empty, only variables whose names start with one of these are trained.
    pub train_only: Vec<String>,
}

pub fn run_job(job: &TrainJob) -> Result<TrainReport, ModelError> {
    let device = crate::detector::auto_device();
    let ds = Dataset::open(&job.dataset)?;
    if ds.len() < 2 {
        return Err(ModelError::dataset(&job.dataset, "need at least two images"));
    }
    tch::manual_seed(job.options.seed as i64);
    let (mut net, classes) = match (&job.resume, &job.init) {
        (Some(p), _) => {
            let (net, sc) = checkpoint::load(p, device)?;
            (net, sc.classes)
        }
        (None, Some(p)) => {
            let sc = checkpoint::read_sidecar(p)?;
            let mut net = DetectorNet::new(&job.config, sc.classes.len(), device)?;
            let remapped = checkpoint::init_from(&mut net, p)?;
            if !remapped.is_empty() {
                tracing::info!("anchor head rows remapped from {}: {remapped:?}", p.display());
            }
            (net, sc.classes)
        }
        (None, None) => {
            let classes = ds.annotated_classes();
            (DetectorNet::new(&job.config, classes.len(), device)?, classes)
        }
    };
    let class_map = ds.class_map(&classes)?;
    if let Some(w) = &job.vgg_weights {
        checkpoint::load_torchvision_vgg16(&mut net, w, true)?;
        net.freeze_trunk()?;
    } else if net.cfg.trunk == TrunkKind::Vgg16 {
        tracing::warn!("vgg16 config without --vgg-weights: the trunk is trained from scratch");
    }
    if !job.train_only.is_empty() {
        let mut trained = Vec::new();
        for (name, t) in net.vs.variables() {
            if job.train_only.iter().any(|p| name.starts_with(p.as_str())) {
                trained.push(name);
            } else {
                let _ = t.f_set_requires_grad(false)?;
            }
        }
        if trained.is_empty() {
            return Err(ModelError::InvalidConfig(format!("--train-only {:?} matches no variable", job.train_only)));
        }
        trained.sort();
        tracing::info!(?trained, "training only these variables");
    }
    let n_val = job.val_images.min(ds.len() / 5).max(1);
    let train_idx: Vec<usize> = (0..ds.len() - n_val).collect();
    let val_idx: Vec<usize> = (ds.len() - n_val..ds.len()).collect();
    let mut hash = Fnv64::default();
    hash.update(ds.annotations_hash.as_bytes());
    let size = net.cfg.image_size;
    let mut train_s = prepare_samples(&ds, &train_idx, size, &class_map, &mut hash, job.options.progress)?;
    for extra in &job.extra_datasets {
        let eds = Dataset::open(extra)?;
        hash.update(eds.annotations_hash.as_bytes());
        let emap = eds.class_map(&classes)?;
        let all: Vec<usize> = (0..eds.len()).collect();
        train_s.extend(prepare_samples(&eds, &all, size, &emap, &mut hash, job.options.progress)?);
    }
    let val_s = prepare_samples(&ds, &val_idx, size, &class_map, &mut hash, job.options.progress)?;
    let dataset_hash = hash.hex();
    let mut options = job.options.clone();
    for name in &job.oversample_names {
        let i = classes
            .iter()
            .position(|c| &c.name == name)
            .ok_or_else(|| ModelError::InvalidConfig(format!("--oversample: no class {name:?}")))?;
        options.oversample.push(i);
    }
    let out = job.out.clone();
    let report = train(&mut net, &classes, &train_s, &val_s, &options, |net, step, r| {
        let metrics = serde_json::json!({ "validation": r, "step": step });
        checkpoint::save(net, &classes, &dataset_hash, step, metrics, &out)?;
        Ok(())
    })?;
    if report.validation.is_none() {
        checkpoint::save(&net, &classes, &dataset_hash, report.steps, serde_json::json!({}), &job.out)?;
    }
    Ok(report)
}

/// Checks that `out` is a writable `.safetensors` path before hours of training.
pub fn check_out_path(out: &Path) -> Result<(), ModelError> {
    if out.extension().and_then(|e| e.to_str()) != Some("safetensors") {
        return Err(ModelError::checkpoint(out, "output must end in .safetensors"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedules_start_at_lr_and_decay_to_their_floor() {
        assert_eq!(lr_at(LrSchedule::Constant, 1e-3, 0.0, 99, 100), 1e-3);
        assert!((lr_at(LrSchedule::Cosine, 1e-3, 1e-5, 0, 100) - 1e-3).abs() < 1e-12);
        assert!((lr_at(LrSchedule::Cosine, 1e-3, 1e-5, 99, 100) - 1e-5).abs() < 1e-12);
        let mid = lr_at(LrSchedule::Cosine, 1e-3, 0.0, 50, 101);
        assert!((mid - 5e-4).abs() < 1e-9, "{mid}");
        let cos: Vec<f64> = (0..100).map(|s| lr_at(LrSchedule::Cosine, 1e-3, 0.0, s, 100)).collect();
        assert!(cos.windows(2).all(|w| w[1] <= w[0]));
        assert_eq!(lr_at(LrSchedule::Step, 1e-3, 0.0, 66, 100), 1e-3);
        assert!((lr_at(LrSchedule::Step, 1e-3, 0.0, 67, 100) - 1e-4).abs() < 1e-15);
        assert_eq!(lr_at(LrSchedule::Step, 1e-3, 5e-4, 99, 100), 5e-4);
        assert_eq!(lr_at(LrSchedule::Cosine, 1e-3, 0.0, 0, 1), 1e-3);
    }

    #[test]
    fn oversampled_classes_repeat_their_images() -> Result<(), ModelError> {
        let sample = |classes: Vec<usize>| -> Result<PreparedSample, ModelError> {
            Ok(PreparedSample { image_id: 1, image: Tensor::f_zeros([3, 2, 2], (tch::Kind::Uint8, Device::Cpu))?, sx: 1.0, sy: 1.0, boxes: vec![], classes })
        };
        let train = vec![sample(vec![0])?, sample(vec![1, 2])?, sample(vec![])?];
        assert_eq!(epoch_indices(&train, &[], 3), vec![0, 1, 2]);
        assert_eq!(epoch_indices(&train, &[2], 3), vec![0, 1, 1, 1, 2]);
        assert_eq!(epoch_indices(&train, &[2, 0], 0), vec![0, 1, 2]);
        Ok(())
    }

    #[test]
    fn color_jitter_is_identity_at_zero_and_stays_in_range() -> Result<(), ModelError> {
        let img = Tensor::from_slice(&(0..48u8).map(|v| v * 5).collect::<Vec<_>>()).f_view([3, 4, 4])?;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let same = color_jitter(&img, 0.0, &mut rng)?;
        assert!(same.equal(&img));
        let mut changed = 0;
        for _ in 0..10 {
            let j = color_jitter(&img, 0.3, &mut rng)?;
            assert_eq!((j.size(), j.kind()), (vec![3, 4, 4], tch::Kind::Uint8));
            changed += usize::from(!j.equal(&img));
        }
        assert!(changed >= 9, "jitter changed only {changed} of 10 images");
        Ok(())
    }
}
