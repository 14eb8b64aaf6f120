//! The paper's incremental-learning experiments (Figs. 6 and 7) on simulator data: add K
//! novel classes one by one, positives from helix collections (`robot`) or independently
//! rendered views of other instances (`heldout`); after each addition measure top-1 on the
//! base test set plus the added classes' test portions, sweeping the ratio of new to old test
//! samples from 0.05 to 0.5 in steps of 0.02; the eq. (2) sampler and uniform sampling run
//! side by side on the same features.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use hri_models::{BBox, Detector, RgbImage};
use hri_sim::camera::{helix_views, look_at, Camera, Intrinsics};
use hri_sim::catalog;
use hri_sim::dataset::{self, DatasetConfig, Views, HELIX};
use hri_sim::{ClassSet, Frame, Renderer, World};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::{Point3, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use hri_learner::config::{LearnerConfig, SamplerKind};
use hri_learner::crops::{augmented_features, context_crop, tensor_rows, TeachCrop};
use crate::error::EvalError;
use hri_learner::fsio::Features;
use hri_learner::head;
use hri_learner::learner::{background_samples, object_samples, scene_samples as scene_samples_of, BaseBank, Learner, BACKGROUND_PER_IMAGE, SCENE_NEGATIVES};
use crate::plot::{box_plot, BoxSeries};

/// Where the positives of a novel class come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Source {
    /// Eye-in-hand views along a helix around one instance (the robot's collection).
    Robot,
    /// Independently rendered views of other instances of the class (a generic dataset).
    Heldout,
    /// Other instances in cluttered base scenes, features of their boxes in the frame (no
    /// crop path): the test set's own distribution, an upper bound for the other sources.
    Scene,
    /// The scenes of `scene`, taught through the crop path (context crop, mosaic, scales).
    SceneCrops,
}

/// Parameters of one run.
#[derive(Debug, Clone)]
pub struct ExperimentConfig {
    pub checkpoint: PathBuf,
    /// Replaces the checkpoint's class-head descriptor.
    pub descriptor: Option<hri_models::DescriptorConfig>,
    /// With `robot`: also teach from the fixed camera's view of the collection's table (the
    /// object's in-frame box and the proposals away from it), as the live system does.
    pub with_scene: bool,
    pub added: usize,
    pub source: Source,
    pub seed: u64,
    pub out: PathBuf,
    /// Positives per novel class.
    pub views: usize,
    /// Test scenes per novel class.
    pub test_views: usize,
    /// Base scenes for the negative bank and for the base test set (each).
    pub base_images: usize,
    pub image_size: u32,
    pub learner: LearnerConfig,
    pub progress: bool,
}

/// Ratios of new to old test samples (0.05 to 0.5, step 0.02).
pub fn ratios() -> Vec<f64> {
    (0..).map(|k| 0.05 + 0.02 * k as f64).take_while(|r| *r <= 0.5 + 1e-9).collect()
}

/// One labelled feature set: features and their head rows.
#[derive(Debug, Clone, Default)]
pub struct Labelled {
    pub features: Features,
    pub rows: Vec<usize>,
}

impl Labelled {
    /// Appends every row of `f`, labelled `row`.
    fn extend(&mut self, f: &Features, row: usize) {
        self.features.extend(f);
        self.rows.extend(std::iter::repeat_n(row, f.rows()));
    }
}

/// Summary of a run, per sampler.
#[derive(Debug, Clone)]
pub struct SamplerSummary {
    pub sampler: SamplerKind,
    /// Base-class top-1 before any addition and after each.
    pub base_top1: Vec<f64>,
    /// Top-1 on the added classes' test samples after each addition.
    pub added_top1: Vec<f64>,
    /// With `robot`: top-1 on the taught instances in base scenes seen from the workbench
    /// viewpoints (what the fixed camera sees in the dialogue), after each addition.
    pub workbench_top1: Vec<f64>,
    /// With `robot`: top-1 on other instances of the added classes (not the taught one) in
    /// base scenes, after each addition; a harder test than the paper's.
    pub other_instances_top1: Vec<f64>,
    /// Mixed accuracy at ratio 0.1 after each addition.
    pub mixed_at_0_1: Vec<f64>,
    /// Accuracy on the new samples drawn at ratio 0.1.
    pub added_at_0_1: Vec<f64>,
    /// Mixed accuracies over the ratio sweep, per addition.
    pub sweep: Vec<Vec<f64>>,
    pub teach_ms: Vec<f64>,
}

fn bar(n: usize, msg: &'static str, show: bool) -> ProgressBar {
    let b = if show { ProgressBar::new(n as u64) } else { ProgressBar::hidden() };
    if let Ok(s) = ProgressStyle::with_template("{msg:>18} [{bar:30}] {pos}/{len} {elapsed}") {
        b.set_style(s.progress_chars("=> "));
    }
    b.set_message(msg);
    b
}

fn to_image(f: &Frame) -> RgbImage {
    RgbImage { width: f.image.width, height: f.image.height, data: f.image.rgb.clone() }
}

fn random_view(k: Intrinsics, target: Point3<f64>, dist: (f64, f64), rng: &mut ChaCha8Rng) -> Camera {
    let az: f64 = rng.gen_range(-1.0..1.0);
    let el: f64 = rng.gen_range(0.35..1.0);
    let d = rng.gen_range(dist.0..dist.1);
    let eye = target + Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()) * d;
    Camera { intrinsics: k, pose: look_at(&eye, &target) }
}

/// Runs the experiment, writes `incremental.csv` and `incremental.png` under `cfg.out`.
pub fn run(cfg: &ExperimentConfig) -> Result<Vec<SamplerSummary>, EvalError> {
    cfg.learner.validate()?;
    hri_models::detector::init_threads(cfg.learner.threads);
    std::fs::create_dir_all(&cfg.out).map_err(|e| EvalError::io(&cfg.out, e))?;
    let det = Detector::load_with_descriptor(&cfg.checkpoint, tch::Device::Cpu, cfg.descriptor)?;
    let names: Vec<String> = det.classes().iter().map(|c| c.name.clone()).collect();
    let row_of = |name: &str| names.iter().position(|n| n == name).map(|i| i + 1);
    let renderer = Renderer::default();
    let k = Intrinsics::square(cfg.image_size);
    let t0 = Instant::now();

    // Base scenes: bank (first seed) and test set (second seed).
    let scene = |seed: u64| DatasetConfig { out: PathBuf::new(), images: cfg.base_images, seed, classes: ClassSet::Base, size: cfg.image_size, views: Views::Scene };
    let mut base_sets = Vec::new();
    // Bank scenes that teaching crops are pasted into (with `augment.scene_cells`).
    const SCENES: usize = 16;
    let mut backgrounds: Vec<RgbImage> = Vec::new();
    for (which, seed) in [("bank scenes", cfg.seed.wrapping_mul(31).wrapping_add(1)), ("base test scenes", cfg.seed.wrapping_mul(31).wrapping_add(2))] {
        let sc = scene(seed);
        let b = bar(cfg.base_images, which, cfg.progress);
        let frames: Vec<Frame> = (0..cfg.base_images)
            .into_par_iter()
            .map(|i| {
                let (w, c) = dataset::view(&sc, i)?;
                b.inc(1);
                Ok(renderer.render(&w, &c))
            })
            .collect::<Result<_, hri_sim::SimError>>()?;
        b.finish_and_clear();
        let is_bank = base_sets.is_empty();
        if is_bank {
            backgrounds = frames.iter().take(SCENES).map(to_image).collect();
        }
        let mut set = Labelled { features: Features::new(det.feature_dim()), rows: vec![] };
        let mut taken = vec![0usize; names.len() + 1];
        for f in &frames {
            let keep: Vec<_> = f.objects.iter().filter(|o| o.bbox.width() >= 8.0 && o.bbox.height() >= 8.0 && row_of(&o.class_name).is_some()).collect();
            if keep.is_empty() {
                continue;
            }
            let img = to_image(f);
            let boxes: Vec<BBox> = keep.iter().map(|o| o.bbox.to_f32()).collect();
            if is_bank {
                // As `build_base_bank`: up to `bank_per_class` objects of each class.
                let rows: Vec<usize> = keep.iter().map(|o| row_of(&o.class_name).unwrap_or(0)).collect();
                if rows.iter().all(|&r| taken[r] >= cfg.learner.bank_per_class) {
                    continue;
                }
                for (j, fs) in object_samples(&det, &img, &boxes, &cfg.learner)?.into_iter().enumerate() {
                    if taken[rows[j]] >= cfg.learner.bank_per_class || fs.rows() == 0 {
                        continue;
                    }
                    taken[rows[j]] += 1;
                    set.features.extend(&fs);
                    set.rows.extend(std::iter::repeat_n(rows[j], fs.rows()));
                }
                set.features.extend(&background_samples(&det, &img, &boxes, BACKGROUND_PER_IMAGE)?);
                set.rows.extend(std::iter::repeat_n(0, set.features.rows() - set.rows.len()));
            } else {
                let feats = tensor_rows(&det.features(&img, &boxes)?)?;
                for (j, o) in keep.iter().enumerate() {
                    set.features.push(feats.row(j));
                    set.rows.push(row_of(&o.class_name).unwrap_or(0));
                }
            }
        }
        base_sets.push(set);
    }
    let base_test = base_sets.pop().unwrap_or_default();
    let bank_set = base_sets.pop().unwrap_or_default();
    let mut bank = BaseBank::empty(det.feature_dim(), names.len());
    for (i, &r) in bank_set.rows.iter().enumerate() {
        match r {
            0 => bank.background.push(bank_set.features.row(i)),
            r => bank.classes[r - 1].push(bank_set.features.row(i)),
        }
    }

    // Novel classes in a seeded order.
    let mut novel = catalog::novel_classes();
    novel.shuffle(&mut ChaCha8Rng::seed_from_u64(cfg.seed));
    if cfg.added > novel.len() {
        return Err(EvalError::Config(format!("--added {} but the catalog has {} novel classes", cfg.added, novel.len())));
    }
    let novel = &novel[..cfg.added];
    let mut positives: Vec<Features> = Vec::new();
    let mut scenes: Vec<hri_learner::learner::SceneSamples> = Vec::new();
    let mut tests: Vec<Features> = Vec::new();
    let mut others: Vec<Features> = Vec::new();
    let mut workbench: Vec<Features> = Vec::new();
    let b = bar(novel.len(), "novel classes", cfg.progress);
    for (ci, class) in novel.iter().enumerate() {
        let cseed = cfg.seed.wrapping_mul(1000).wrapping_add(ci as u64 * 17 + 5);
        // Positives.
        let lc = &cfg.learner;
        if cfg.source == Source::Scene {
            let (_, feats) = scene_samples(&det, &renderer, k, Placed::Class(class.id), cseed ^ 0x5CE7E, cfg.views, 0.55)?;
            positives.push(feats);
        }
        let (mut scene_pos, mut scene_neg) = (Features::new(det.feature_dim()), Features::new(det.feature_dim()));
        let mut taught = None;
        let crops: Vec<TeachCrop> = match cfg.source {
            Source::Scene => vec![],
            Source::SceneCrops => scene_frames(&renderer, k, Placed::Class(class.id), cseed ^ 0x5CE7E, cfg.views, 0.55)
                .iter()
                .filter_map(|(f, id)| {
                    let o = f.objects.iter().find(|o| o.instance_id == *id)?;
                    context_crop(&to_image(f), &o.bbox.to_f32(), lc.crop_context, lc.crop_size, lc.min_crop_side)
                })
                .collect(),
            Source::Robot => {
                let mut rng = ChaCha8Rng::seed_from_u64(cseed);
                let model = catalog::build_instance(class.id, &mut rng).ok_or(hri_sim::SimError::UnknownClass(class.id))?;
                let c = helix_collection(&renderer, k, &model, cseed, &mut rng, cfg.views)?;
                taught = Some(model);
                if cfg.with_scene {
                    let f = renderer.render(&c.world, &Camera::kinect());
                    if let Some(o) = f.objects.iter().find(|o| o.instance_id == c.id) {
                        let (pos, neg) = scene_samples_of(&det, &to_image(&f), &o.bbox.to_f32(), &[], SCENE_NEGATIVES)?;
                        scene_pos = pos;
                        scene_neg = neg;
                    }
                }
                c.frames.iter().filter_map(|(f, o)| context_crop(&to_image(f), o, lc.crop_context, lc.crop_size, lc.min_crop_side)).collect()
            }
            Source::Heldout => (0..cfg.views)
                .into_par_iter()
                .filter_map(|j| {
                    let s = cseed ^ (j as u64 + 1).wrapping_mul(0x9E37_79B9);
                    let mut rng = ChaCha8Rng::seed_from_u64(s);
                    let world = World::single(s, class.id, rng.gen_range(0.5..0.75), rng.gen_range(-0.2..0.2), rng.gen_range(-3.1..3.1)).ok()?;
                    let target = world.objects.first()?.center();
                    let f = renderer.render(&world, &random_view(k, target, (0.35, 0.9), &mut rng));
                    let o = f.objects.first()?;
                    context_crop(&to_image(&f), &o.bbox.to_f32(), lc.crop_context, lc.crop_size, lc.min_crop_side)
                })
                .collect(),
        };
        if cfg.source != Source::Scene {
            let mut p = augmented_features(&det, &crops, lc.crop_scale, &lc.augment, &backgrounds)?;
            for _ in 0..lc.augment.copies() {
                p.extend(&scene_pos);
            }
            positives.push(p);
        }
        scenes.push(hri_learner::learner::SceneSamples { positive: scene_pos, negatives: scene_neg });
        // Test portion. Robot: as in the paper, part of the robot's own collection of the
        // object: a second helix collection of the taught instance (another table, light,
        // spot, yaw and clutter), its box in each eye-in-hand frame; beside it the same
        // instance and other instances in base scenes from the workbench viewpoints. Other
        // sources: other instances from the workbench viewpoints.
        let (_, t) = scene_samples(&det, &renderer, k, Placed::Class(class.id), cseed ^ 0x7E57, cfg.test_views, 0.55)?;
        match &taught {
            Some(m) => {
                let tseed = cseed ^ 0x7E59;
                let c = helix_collection(&renderer, k, m, tseed, &mut ChaCha8Rng::seed_from_u64(tseed), cfg.test_views)?;
                tests.push(box_features(&det, c.frames.iter().map(|(f, o)| (f, *o)))?);
                workbench.push(scene_samples(&det, &renderer, k, Placed::Instance(m), cseed ^ 0x7E58, cfg.test_views, 0.55)?.1);
                others.push(t);
            }
            None => tests.push(t),
        }
        b.inc(1);
    }
    b.finish_and_clear();
    let data_s = t0.elapsed().as_secs_f64();

    // Teach both learners and evaluate after each addition.
    let ratios = ratios();
    let csv_path = cfg.out.join("incremental.csv");
    let mut csv = std::fs::File::create(&csv_path).map_err(|e| EvalError::io(&csv_path, e))?;
    let w = |csv: &mut std::fs::File, s: String| csv.write_all(s.as_bytes()).map_err(|e| EvalError::io(&csv_path, e));
    w(&mut csv, "sampler,source,seed,added,ratio,accuracy,base_top1,added_top1,drawn_added_top1,workbench_top1,other_instances_top1,teach_ms\n".into())?;
    let mut summaries = Vec::new();
    for kind in [SamplerKind::Confusion, SamplerKind::Uniform] {
        let mut lc = cfg.learner.clone();
        lc.sampler = kind;
        let det_k = Detector::load_with_descriptor(&cfg.checkpoint, tch::Device::Cpu, cfg.descriptor)?;
        let mut learner = Learner::in_memory(lc, det_k, bank.clone())?;
        let base_acc = |l: &Learner| top1(&l.model().head, &base_test);
        let mut s = SamplerSummary {
            sampler: kind,
            base_top1: vec![base_acc(&learner)],
            added_top1: vec![],
            workbench_top1: vec![],
            other_instances_top1: vec![],
            mixed_at_0_1: vec![],
            added_at_0_1: vec![],
            sweep: vec![],
            teach_ms: vec![],
        };
        let mut added_test = Labelled { features: Features::new(det.feature_dim()), rows: vec![] };
        let mut other_test = Labelled { features: Features::new(det.feature_dim()), rows: vec![] };
        let mut workbench_test = Labelled { features: Features::new(det.feature_dim()), rows: vec![] };
        for (ci, class) in novel.iter().enumerate() {
            let t = Instant::now();
            let out = learner.teach_features(ci as u64 + 1, class.name, None, &positives[ci], &scenes[ci], &mut |_| {})?;
            let ms = t.elapsed().as_secs_f64() * 1e3;
            added_test.extend(&tests[ci], out.row);
            if let Some(o) = others.get(ci) {
                other_test.extend(o, out.row);
            }
            if let Some(o) = workbench.get(ci) {
                workbench_test.extend(o, out.row);
            }
            let h = &learner.model().head;
            let base_correct = correct(h, &base_test);
            let new_correct = correct(h, &added_test);
            let nb = base_test.rows.len();
            let na = added_test.rows.len();
            let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ ((ci as u64 + 1) * 0x51));
            let mix = |r: f64, rng: &mut ChaCha8Rng| -> (f64, f64) {
                let n_new = ((r * nb as f64).round() as usize).max(1);
                let hits = if na == 0 { 0 } else { (0..n_new).filter(|_| new_correct[rng.gen_range(0..na)]).count() };
                let base_hits = base_correct.iter().filter(|c| **c).count();
                ((base_hits + hits) as f64 / (nb + n_new) as f64, hits as f64 / n_new as f64)
            };
            let top1_or_nan = |set: &Labelled| if set.rows.is_empty() { f64::NAN } else { top1(h, set) };
            let (bench, other) = (top1_or_nan(&workbench_test), top1_or_nan(&other_test));
            let mut sweep = Vec::new();
            for &r in &ratios {
                let (acc, drawn) = mix(r, &mut rng);
                sweep.push(acc);
                let b1 = frac(&base_correct);
                let a1 = frac(&new_correct);
                w(&mut csv, format!("{kind:?},{:?},{},{},{r:.2},{acc:.4},{b1:.4},{a1:.4},{drawn:.4},{bench:.4},{other:.4},{ms:.1}\n", cfg.source, cfg.seed, ci + 1))?;
            }
            let (m01, d01) = mix(0.1, &mut rng);
            s.base_top1.push(frac(&base_correct));
            s.added_top1.push(frac(&new_correct));
            s.workbench_top1.push(bench);
            s.other_instances_top1.push(other);
            s.mixed_at_0_1.push(m01);
            s.added_at_0_1.push(d01);
            s.sweep.push(sweep);
            s.teach_ms.push(ms);
        }
        write_confusion(&cfg.out.join(format!("confusion-{kind:?}.csv").to_lowercase()), learner.model(), &added_test)?;
        summaries.push(s);
    }
    let series: Vec<BoxSeries> = summaries
        .iter()
        .map(|s| BoxSeries {
            name: format!("{:?}", s.sampler),
            color: if s.sampler == SamplerKind::Confusion { [200, 40, 40] } else { [40, 70, 200] },
            boxes: s.sweep.clone(),
            line: s.mixed_at_0_1.clone(),
        })
        .collect();
    let png = cfg.out.join("incremental.png");
    box_plot(&series, &format!("top-1 vs added classes ({:?})", cfg.source), 0.0, 1.0, &png)?;
    if cfg.progress {
        eprintln!("data {data_s:.0} s; base test {} boxes; {} novel classes; wrote {} and {}", base_test.rows.len(), novel.len(), csv_path.display(), png.display());
    }
    Ok(summaries)
}

/// One helix collection: the world the object stands in, its instance id, and each
/// eye-in-hand frame in which it is seen with its box.
struct Collection {
    world: World,
    id: u32,
    frames: Vec<(Frame, BBox)>,
}

/// The robot's collection of `model`: the instance on a table drawn from `seed` (spot and yaw
/// from `rng`, 0 to 4 base objects around it) and `views` eye-in-hand frames along the helix.
fn helix_collection(renderer: &Renderer, k: Intrinsics, model: &hri_sim::catalog::ObjectModel, seed: u64, rng: &mut ChaCha8Rng, views: usize) -> Result<Collection, EvalError> {
    let mut world = World::empty(seed, true);
    let id = world.add_object(model.clone(), rng.gen_range(0.55..0.7), rng.gen_range(-0.15..0.15), rng.gen_range(-3.1..3.1))?;
    let base = catalog::base_classes();
    for _ in 0..rng.gen_range(0..5) {
        world.place_random(base[rng.gen_range(0..base.len())].id, rng)?;
    }
    let center = world.objects.iter().find(|o| o.instance_id == id).map(|o| o.center()).unwrap_or(Point3::new(0.6, 0.0, 0.05));
    let (r, pitch, turns) = HELIX;
    let frames = helix_views(&center, r, pitch, turns, views)
        .par_iter()
        .filter_map(|pose| {
            let f = renderer.render(&world, &Camera { intrinsics: k, pose: *pose });
            let b = f.objects.iter().find(|o| o.instance_id == id)?.bbox.to_f32();
            Some((f, b))
        })
        .collect();
    Ok(Collection { world, id, frames })
}

/// What is placed in each test scene.
#[derive(Clone, Copy)]
enum Placed<'a> {
    /// A fresh instance of the class.
    Class(u32),
    /// This instance (the one the robot was taught).
    Instance(&'a hri_sim::catalog::ObjectModel),
}

/// In-frame features of `what` placed in `n` random base scenes, each seen from a random
/// viewpoint `near`..`near + 0.65` m away (objects under 8 px are skipped).
fn scene_samples(det: &Detector, renderer: &Renderer, k: Intrinsics, what: Placed, seed: u64, n: usize, near: f64) -> Result<(usize, Features), EvalError> {
    let frames = scene_frames(renderer, k, what, seed, n, near);
    let boxes = frames.iter().filter_map(|(f, id)| f.objects.iter().find(|o| o.instance_id == *id).map(|o| (f, o.bbox.to_f32())));
    Ok((frames.len(), box_features(det, boxes)?))
}

/// In-frame features of one box per frame; boxes under 8 px on a side are skipped.
fn box_features<'a>(det: &Detector, boxes: impl IntoIterator<Item = (&'a Frame, BBox)>) -> Result<Features, EvalError> {
    let mut t = Features::new(det.feature_dim());
    for (f, b) in boxes {
        if b.x2 - b.x1 >= 8.0 && b.y2 - b.y1 >= 8.0 {
            t.extend(&tensor_rows(&det.features(&to_image(f), &[b])?)?);
        }
    }
    Ok(t)
}

/// `n` random base scenes with `what` placed in each (and its instance id).
fn scene_frames(renderer: &Renderer, k: Intrinsics, what: Placed, seed: u64, n: usize, near: f64) -> Vec<(Frame, u32)> {
    (0..n)
        .into_par_iter()
        .filter_map(|j| {
            let s = seed.wrapping_add(j as u64 * 7919);
            let mut rng = ChaCha8Rng::seed_from_u64(s);
            let mut world = World::random(s, &hri_sim::WorldConfig { max_objects: 6, ..Default::default() }).ok()?;
            let id = match what {
                Placed::Class(c) => world.place_random(c, &mut rng),
                Placed::Instance(m) => world.place_model_random(m.clone(), &mut rng),
            }
            .ok()??;
            let target = world.objects.iter().find(|o| o.instance_id == id)?.center();
            let f = renderer.render(&world, &random_view(k, target, (near, near + 0.65), &mut rng));
            Some((f, id))
        })
        .collect()
}

/// Writes, per added class, how its test samples were predicted (class, predicted, count).
fn write_confusion(path: &Path, model: &hri_learner::learner::ModelState, set: &Labelled) -> Result<(), EvalError> {
    let name = |row: usize| model.classes.get(row.wrapping_sub(1)).map(|c| c.name.clone()).unwrap_or_else(|| format!("row{row}"));
    let mut counts: std::collections::BTreeMap<(usize, usize), usize> = Default::default();
    for i in 0..set.rows.len() {
        *counts.entry((set.rows[i], head::predict(&model.head, set.features.row(i)))).or_default() += 1;
    }
    let mut text = String::from("class,predicted,count\n");
    for ((t, p), n) in counts {
        text.push_str(&format!("{},{},{n}\n", name(t), name(p)));
    }
    std::fs::write(path, text).map_err(|e| EvalError::io(path, e))
}

fn correct(h: &hri_models::HeadWeights, set: &Labelled) -> Vec<bool> {
    (0..set.rows.len()).map(|i| head::predict(h, set.features.row(i)) == set.rows[i]).collect()
}

fn frac(v: &[bool]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().filter(|c| **c).count() as f64 / v.len() as f64
    }
}

/// Top-1 accuracy of `h` on `set`.
pub fn top1(h: &hri_models::HeadWeights, set: &Labelled) -> f64 {
    frac(&correct(h, set))
}

/// Writes a short text summary of `s` (also printed by the CLI).
pub fn summary_text(s: &[SamplerSummary]) -> String {
    let mut t = String::new();
    for x in s {
        let k = x.added_top1.len();
        let b0 = x.base_top1.first().copied().unwrap_or(0.0);
        let bk = x.base_top1.last().copied().unwrap_or(0.0);
        let mean_ms = x.teach_ms.iter().sum::<f64>() / x.teach_ms.len().max(1) as f64;
        t.push_str(&format!(
            "{:?}: base top-1 {b0:.3} -> {bk:.3} after {k} classes (drop {:.1} points); added-class top-1 {:.3} (drawn at ratio 0.1: {:.3}){}{}; mixed top-1 at ratio 0.1 {:.3}; head training {mean_ms:.0} ms/class\n",
            x.sampler,
            (b0 - bk) * 100.0,
            x.added_top1.last().copied().unwrap_or(0.0),
            x.added_at_0_1.last().copied().unwrap_or(0.0),
            match x.workbench_top1.last() {
                Some(o) if o.is_finite() => format!("; the taught objects from the workbench viewpoints {o:.3}"),
                _ => String::new(),
            },
            match x.other_instances_top1.last() {
                Some(o) if o.is_finite() => format!("; other instances of the added classes {o:.3}"),
                _ => String::new(),
            },
            x.mixed_at_0_1.last().copied().unwrap_or(0.0),
        ));
    }
    t
}

/// Default output directory of the experiments.
pub fn default_out() -> PathBuf {
    Path::new("results").join("incremental")
}
