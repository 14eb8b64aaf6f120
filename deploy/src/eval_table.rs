//! `hri eval table`: the learner's quality where a person sees it. On N random tables (3-6
//! base objects and K novel ones at seeded free spots) the K novel classes are taught one
//! after another as the live system teaches them (helix crops of the object, its crop and the
//! whole view from the fixed camera with the depth proposals, the negative bank), and before
//! the first and after each lesson the robot's detector labels the fixed camera's view:
//! precision and recall of labelled boxes against the simulator's ground truth (IoU 0.5, the
//! detector's score threshold), duplicates per object, boxes on objects not yet taught, the
//! taught objects' top-1; after the last lesson, other instances of the taught classes.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use hri_detector::collect::{fixed_crop, proposals_in_window};
use hri_detector::{DetectorConfig, Engine, UpdateOutcome};
use hri_learner::learner::{load_or_build_base_bank, BaseBank};
use hri_eval::plot::{box_plot, BoxSeries};
use hri_learner::{Learner, LearnerConfig};
use hri_protocol::{BBox, CameraFrame, CameraId, Detection, ImageCrop, TeachRequest, MAX_CROPS, MAX_CROP_SIDE};

use crate::output::{csv_field, write_atomic};
use crate::scoring::{judge, misses, ratio, Judged, Miss, Score, Truth};
use hri_sim::camera::{helix_views, Camera, Intrinsics};
use hri_sim::wire::to_camera_frame;
use hri_sim::scene::{SceneObject, SceneSpec};
use hri_sim::{catalog, Renderer, World};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// Options of `hri eval table`.
#[derive(Debug, clap::Args)]
pub struct TableEvalArgs {
    /// Number of random tables.
    #[arg(long, visible_alias = "tables", default_value_t = 10)]
    pub n: usize,
    /// Novel classes taught on each table, one after another (1 to 10).
    #[arg(long, visible_alias = "classes", default_value_t = 3)]
    pub k: usize,
    /// Seed of the run: table i uses `hri_sim::tables::table_seed(seed, i)`.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Eye-in-hand views per collection (the live helix takes 10).
    #[arg(long, default_value_t = 10)]
    pub views: usize,
    /// Output folder: table.csv (a row per table and step), boxes.csv (each box's verdict),
    /// summary.json, summary.md, table.png, and the last view of each table annotated.
    #[arg(long, default_value = "results/eval-table")]
    pub out: PathBuf,
    /// Folder of the negative bank's base scenes, rendered once and reused (default: OUT).
    #[arg(long)]
    pub bank: Option<PathBuf>,
    /// The detector's score threshold (the demo's and the shipped roles').
    #[arg(long, default_value_t = crate::roles::SCORE_THRESHOLD)]
    pub score_threshold: f32,
    /// The detector's one-box-per-object distance (`same_object_m`; 0 turns it off).
    #[arg(long, default_value_t = DetectorConfig::default().same_object_m)]
    pub same_object_m: f64,
    /// The learner's second round against scene objects the new class wins on (`scene_round`).
    #[arg(long, default_value_t = LearnerConfig::default().scene_round, action = clap::ArgAction::Set)]
    pub scene_round: bool,
    /// The learner's settings: a TOML file of its fields, as `[actors.learner]` of a role file
    /// (default: the built-in ones); `--scene-round` overrides the file.
    #[arg(long)]
    pub learner_config: Option<PathBuf>,
}

/// Fewest and most base objects on a table.
const BASE_OBJECTS: (usize, usize) = (3, 6);
/// Most novel classes per table.
pub const MAX_K: usize = 10;

/// One CSV row: a table before its first lesson (step 0) or after lesson `step`.
#[derive(Debug, Clone, Serialize)]
struct Row {
    table: usize,
    seed: u64,
    step: usize,
    taught: String,
    #[serde(flatten)]
    score: Score,
    teach_ms: f64,
    error: String,
    #[serde(skip)]
    boxes: Vec<Judged>,
    #[serde(skip)]
    misses: Vec<Miss>,
}

/// What one table gave: its rows, the moved and other-instance scores, and the misses there.
struct TableRun {
    rows: Vec<Row>,
    moved: Score,
    others: Option<Score>,
    /// Misses after the last lesson: ("moved" or "other instances", the miss).
    later_misses: Vec<(&'static str, Miss)>,
}

/// A random table with `k` novel objects.
pub(crate) struct EvalTable {
    pub world: World,
    /// The novel classes, in teaching order.
    pub novel: Vec<String>,
}

pub(crate) fn random_table(seed: u64, k: usize) -> Result<EvalTable> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xE7A1_7AB1_E000_0001);
    let mut base = catalog::base_classes();
    base.shuffle(&mut rng);
    let mut novel = catalog::novel_classes();
    novel.shuffle(&mut rng);
    let novel: Vec<String> = novel.iter().take(k).map(|c| c.name.to_owned()).collect();
    let mut n_base = rng.gen_range(BASE_OBJECTS.0..=BASE_OBJECTS.1);
    loop {
        let mut objects: Vec<SceneObject> = base.iter().take(n_base).map(|c| SceneObject { class: c.name.into(), name: None, at: None, yaw_deg: None }).collect();
        for n in &novel {
            let at = rng.gen_range(0..=objects.len());
            objects.insert(at, SceneObject { class: n.clone(), name: None, at: None, yaw_deg: None });
        }
        match (SceneSpec { seed, robot_base: true, objects }).build(None) {
            Ok(built) => return Ok(EvalTable { world: built.world, novel }),
            // A crowded table: one base object fewer.
            Err(e) if n_base > 0 && e.to_string().contains("no free spot") => n_base -= 1,
            Err(e) => return Err(e).with_context(|| format!("table seed {seed}")),
        }
    }
}

/// The fixed camera's frame of `world` and its objects.
pub(crate) fn kinect_view(renderer: &Renderer, world: &World, frame_id: u64) -> (CameraFrame, Vec<(u32, String, BBox)>) {
    let cam = Camera::fixed(Intrinsics::square(400));
    let f = renderer.render(world, &cam);
    let objects = f.objects.iter().map(|o| (o.instance_id, o.class_name.clone(), o.bbox.to_f32())).collect();
    (to_camera_frame(CameraId::Kinect, frame_id, 0, &cam, &f.image), objects)
}

/// The teach request the live detector would send for instance `id`: a crop per helix view
/// the object is seen in, its crop in the fixed camera's view, and that view as the scene
/// with the depth proposals in it (`kinect` and its `objects`). Boxes are the simulator's (the
/// live collection tracks them).
#[allow(clippy::too_many_arguments)]
fn teach_request(
    renderer: &Renderer,
    world: &World,
    id: u32,
    label: &str,
    kinect: &CameraFrame,
    objects: &[(u32, String, BBox)],
    views: usize,
    dcfg: &DetectorConfig,
    request_id: u64,
) -> Result<TeachRequest> {
    let Some(obj) = world.objects.iter().find(|o| o.instance_id == id) else { bail!("instance {id} is not on the table") };
    let (r, pitch, turns) = hri_sim::dataset::HELIX;
    let k = Intrinsics::square(400);
    let mut crops: Vec<ImageCrop> = Vec::new();
    for (j, pose) in helix_views(&obj.center(), r, pitch, turns, views).iter().enumerate() {
        let cam = Camera { intrinsics: k, pose: *pose };
        let f = renderer.render(world, &cam);
        let Some(o) = f.objects.iter().find(|o| o.instance_id == id) else { continue };
        let frame = to_camera_frame(CameraId::EyeInHand, j as u64 + 1, 0, &cam, &f.image);
        if let Some(c) = fixed_crop(&frame, &o.bbox, dcfg.crop_context, dcfg.crop_size) {
            crops.push(c);
        }
    }
    let (mut scene, mut scene_proposals) = (None, Vec::new());
    if let Some((_, _, bbox)) = objects.iter().find(|(i, _, _)| *i == id) {
        let rect = bbox.to_f64();
        let side = (rect.width().max(rect.height()) * (1.0 + dcfg.crop_context)).round().clamp(8.0, f64::from(MAX_CROP_SIDE));
        crops.extend(fixed_crop(kinect, &rect, dcfg.crop_context, side as u32));
        let (w, h) = (f64::from(kinect.intrinsics.width), f64::from(kinect.intrinsics.height));
        if let Some(mut window) = hri_vision::crop(kinect, &BBox::from_center(w / 2.0, h / 2.0, w, h)) {
            let s = f64::from(window.width) / w;
            window.object = Some(rect.scale(s, s).to_f32());
            let dp = &dcfg.depth_proposals;
            if dp.propose {
                let blobs: Vec<BBox<f64>> = hri_vision::table_blobs(&kinect.intrinsics, &kinect.pose, &kinect.depth_mm, &dp.blobs).into_iter().map(|b| b.rect).collect();
                scene_proposals = proposals_in_window(&blobs, &window);
            }
            scene = Some(window);
        }
    }
    crops.truncate(MAX_CROPS);
    if crops.is_empty() {
        bail!("the {label} is seen in no view");
    }
    Ok(TeachRequest { request_id, label: label.to_owned(), correction_of: None, crops, scene, scene_proposals, words: String::new() })
}

/// The fixed camera's objects as truths: `known` are the model's classes.
pub(crate) fn truths(objects: &[(u32, String, BBox)], known: &[String], taught: &[String]) -> Vec<Truth> {
    objects
        .iter()
        .map(|(_, class, bbox)| Truth { class: class.clone(), bbox: *bbox, known: known.contains(class), taught: taught.contains(class) })
        .collect()
}

/// Teaches and scores one table: rows for steps 0..=k, then the same objects moved to another
/// table, and other instances of the taught classes.
#[allow(clippy::too_many_arguments)]
fn run_table(
    i: usize,
    seed: u64,
    args: &TableEvalArgs,
    dcfg: &DetectorConfig,
    lcfg: &LearnerConfig,
    bank: &BaseBank,
    renderer: &Renderer,
    bar: &indicatif::ProgressBar,
) -> Result<TableRun> {
    let table = random_table(seed, args.k)?;
    let mut engine = Engine::load(dcfg).context("loading the detector")?;
    let det = hri_models::Detector::load(&lcfg.checkpoint, hri_detector::engine::device(false)).context("loading the learner's detector")?;
    let mut learner = Learner::in_memory(lcfg.clone(), det, bank.clone()).context("the learner")?;
    let mut known: Vec<String> = engine.classes().iter().map(|c| c.name.clone()).collect();
    let mut taught: Vec<String> = Vec::new();
    let (kinect, objects) = kinect_view(renderer, &table.world, 1);
    let detect = |engine: &Engine| -> Result<Vec<Detection>> { Ok(engine.detect(kinect.clone()).context("detecting")?.detections) };
    let d0 = detect(&engine)?;
    let t0 = truths(&objects, &known, &taught);
    let (s0, b0, f0) = judge(&d0, &t0);
    let mut rows = vec![Row { table: i, seed, step: 0, taught: String::new(), score: s0, teach_ms: 0.0, error: String::new(), boxes: b0, misses: misses(&d0, &t0, &f0) }];
    let mut last = Vec::new();
    for (step, label) in table.novel.iter().enumerate() {
        bar.set_message(format!("table {i}: the {label}"));
        let id = table.world.objects.iter().find(|o| o.class_name == *label).map(|o| o.instance_id);
        let t = Instant::now();
        let outcome = id
            .context("not on the table")
            .and_then(|id| teach_request(renderer, &table.world, id, label, &kinect, &objects, args.views, dcfg, step as u64 + 1))
            .and_then(|req| learner.teach("", &req, &mut |_| {}).map_err(anyhow::Error::from));
        let teach_ms = t.elapsed().as_secs_f64() * 1e3;
        let error = match outcome {
            Ok(_) => match engine.apply_update(&learner.model_update()) {
                UpdateOutcome::Applied { .. } => {
                    known.push(label.clone());
                    taught.push(label.clone());
                    String::new()
                }
                other => format!("the detector did not apply the update: {other:?}"),
            },
            Err(e) => format!("{e:#}"),
        };
        last = detect(&engine)?;
        let truth = truths(&objects, &known, &taught);
        let (sc, boxes, found) = judge(&last, &truth);
        rows.push(Row { table: i, seed, step: step + 1, taught: label.clone(), score: sc, teach_ms, error, boxes, misses: misses(&last, &truth, &found) });
        bar.inc(1);
    }
    let dir = args.out.join("tables");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let dets = hri_protocol::Detections { camera: CameraId::Kinect, frame_id: 1, stamp_ns: 0, model_version: engine.version(), detections: last };
    crate::annotate::write(&dir.join(format!("table-{i:03}.png")), &kinect, &dets).context("writing the annotated view")?;
    // The same objects moved to other free spots on another table (its light and surface).
    let mut later_misses = Vec::new();
    let moved = {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x30FE);
        let mut world = World::empty(seed ^ 0x30FE, true);
        for o in &table.world.objects {
            world.place_model_random(o.model.clone(), &mut rng).context("moving the objects")?;
        }
        let (frame, objs) = kinect_view(renderer, &world, 3);
        let (dets, truth) = (engine.detect(frame).context("detecting")?.detections, truths(&objs, &known, &taught));
        let (sc, _, found) = judge(&dets, &truth);
        later_misses.extend(misses(&dets, &truth, &found).into_iter().map(|m| ("moved", m)));
        sc
    };
    // Other instances of the taught classes, with two base objects, on a fresh table.
    let others = if taught.is_empty() {
        None
    } else {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x07E5);
        let mut base = catalog::base_classes();
        base.shuffle(&mut rng);
        let objects: Vec<SceneObject> = taught.iter().cloned().chain(base.iter().take(2).map(|c| c.name.to_owned())).map(|class| SceneObject { class, name: None, at: None, yaw_deg: None }).collect();
        let world = (SceneSpec { seed: seed ^ 0x07E5, robot_base: true, objects }).build(None).context("the other-instances table")?.world;
        let (frame, objs) = kinect_view(renderer, &world, 2);
        let (dets, truth) = (engine.detect(frame).context("detecting")?.detections, truths(&objs, &known, &taught));
        let (sc, _, found) = judge(&dets, &truth);
        later_misses.extend(misses(&dets, &truth, &found).into_iter().filter(|m| m.taught).map(|m| ("other instances", m)));
        Some(sc)
    };
    Ok(TableRun { rows, moved, others, later_misses })
}

/// Figures over all tables at one step.
#[derive(Debug, Clone, Serialize)]
struct StepSummary {
    step: usize,
    tables: usize,
    #[serde(flatten)]
    pooled: Score,
    precision: f64,
    recall: f64,
    duplicates_per_object: f64,
    /// Recall of the checkpoint's classes alone: what teaching costs the rest of the table.
    base_recall: f64,
    untaught_boxes_per_table: f64,
    taught_top1: f64,
    lessons_failed: usize,
    teach_ms_median: Option<f64>,
}

#[derive(Debug, Serialize)]
struct Summary {
    n: usize,
    k: usize,
    seed: u64,
    views: usize,
    tables_failed: Vec<String>,
    steps: Vec<StepSummary>,
    /// After the last lesson, the table's objects moved to other spots on another table.
    moved: Score,
    moved_taught_top1: f64,
    /// Other instances of the taught classes on a fresh table, after the last lesson.
    other_instances: Score,
    other_instances_recall_of_taught: f64,
    wall_s: f64,
}

pub fn run(args: &TableEvalArgs) -> Result<()> {
    if args.n == 0 || args.k == 0 || args.k > MAX_K {
        bail!("--n must be at least 1 and --k between 1 and {MAX_K}");
    }
    if args.views == 0 {
        bail!("--views must be at least 1");
    }
    let started = Instant::now();
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let mut dcfg = DetectorConfig { score_threshold: args.score_threshold, same_object_m: args.same_object_m, ..DetectorConfig::default() };
    dcfg.checkpoint = crate::home::resolve(&dcfg.checkpoint);
    dcfg.validate().context("detector options")?;
    let mut lcfg = match &args.learner_config {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            toml::from_str::<LearnerConfig>(&text).with_context(|| format!("parsing {}", p.display()))?
        }
        None => LearnerConfig::default(),
    };
    lcfg.scene_round = args.scene_round;
    lcfg.checkpoint = crate::home::resolve(&lcfg.checkpoint);
    lcfg.validate().context("learner options")?;
    hri_models::detector::init_threads(lcfg.threads);
    let bank_dir = crate::roles::negative_bank_dataset(args.bank.as_deref().unwrap_or(&args.out), 0)?;
    println!("building the negative bank from {}", bank_dir.display());
    let det = hri_models::Detector::load(&lcfg.checkpoint, hri_detector::engine::device(false)).with_context(|| format!("loading {}", lcfg.checkpoint.display()))?;
    let bank = load_or_build_base_bank(&det, &bank_dir, &lcfg, true).context("building the negative bank")?;
    drop(det);
    let renderer = Renderer::default();
    let bar = indicatif::ProgressBar::new((args.n * args.k) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} lessons, {elapsed} (eta {eta}) {msg}").unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut rows: Vec<Row> = Vec::new();
    let mut others = Score::default();
    let mut moved = Score::default();
    let mut failed = Vec::new();
    let mut later_misses: Vec<(usize, &'static str, Miss)> = Vec::new();
    for i in 0..args.n {
        let seed = hri_sim::tables::table_seed(args.seed, i);
        match run_table(i, seed, args, &dcfg, &lcfg, &bank, &renderer, &bar) {
            Ok(t) => {
                rows.extend(t.rows);
                moved.add(&t.moved);
                if let Some(o) = t.others {
                    others.add(&o);
                }
                later_misses.extend(t.later_misses.into_iter().map(|(step, m)| (i, step, m)));
            }
            Err(e) => {
                bar.println(format!("table {i} (seed {seed}) failed: {e:#}"));
                failed.push(format!("table {i} (seed {seed}): {e:#}"));
            }
        }
    }
    bar.finish_and_clear();

    let csv_path = args.out.join("table.csv");
    let mut csv = String::from("table,seed,step,taught,objects,labelled,correct,precision,known,found,recall,base,base_found,duplicates,on_untaught,mislabelled,on_nothing,taught,taught_top1,teach_ms,error\n");
    for r in &rows {
        let s = &r.score;
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{:.4},{},{},{:.4},{},{},{},{},{},{},{},{},{:.0},{}\n",
            r.table, r.seed, r.step, r.taught, s.objects, s.labelled, s.correct, s.precision(), s.known, s.found, s.recall(), s.base, s.base_found, s.duplicates, s.on_untaught, s.mislabelled, s.on_nothing, s.taught, s.taught_top1, r.teach_ms, csv_field(&r.error)
        ));
    }
    write_atomic(&csv_path, csv.as_bytes())?;
    let boxes_path = args.out.join("boxes.csv");
    let mut boxes = String::from("table,step,label,score,object,verdict\n");
    for r in &rows {
        for b in &r.boxes {
            boxes.push_str(&format!("{},{},{},{:.3},{},{}\n", r.table, r.step, csv_field(&b.label), b.score, csv_field(b.object.as_deref().unwrap_or("")), b.verdict));
        }
    }
    write_atomic(&boxes_path, boxes.as_bytes())?;
    let misses_path = args.out.join("misses.csv");
    let mut miss_csv = String::from("table,step,class,taught,width_px,height_px,nearest_label,nearest_score,nearest_iou\n");
    let step_misses = rows.iter().flat_map(|r| r.misses.iter().map(move |m| (r.table, r.step.to_string(), m)));
    for (table, step, m) in step_misses.chain(later_misses.iter().map(|(t, s, m)| (*t, s.to_string(), m))) {
        let (label, score, iou) = m.nearest.as_ref().map(|(l, s, v)| (l.as_str(), format!("{s:.3}"), format!("{v:.3}"))).unwrap_or(("", String::new(), String::new()));
        miss_csv.push_str(&format!("{table},{step},{},{},{:.0},{:.0},{label},{score},{iou}\n", m.class, m.taught, m.bbox.width(), m.bbox.height()));
    }
    write_atomic(&misses_path, miss_csv.as_bytes())?;

    let steps: Vec<StepSummary> = (0..=args.k)
        .map(|step| {
            let at: Vec<&Row> = rows.iter().filter(|r| r.step == step).collect();
            let mut pooled = Score::default();
            at.iter().for_each(|r| pooled.add(&r.score));
            StepSummary {
                step,
                tables: at.len(),
                pooled,
                precision: pooled.precision(),
                recall: pooled.recall(),
                duplicates_per_object: ratio(pooled.duplicates, pooled.objects),
                base_recall: ratio(pooled.base_found, pooled.base),
                untaught_boxes_per_table: ratio(pooled.on_untaught, at.len()),
                taught_top1: ratio(pooled.taught_top1, pooled.taught),
                lessons_failed: at.iter().filter(|r| !r.error.is_empty()).count(),
                teach_ms_median: crate::bench::median(at.iter().filter(|r| r.step > 0).map(|r| r.teach_ms).collect()),
            }
        })
        .collect();
    let summary = Summary {
        n: args.n,
        k: args.k,
        seed: args.seed,
        views: args.views,
        tables_failed: failed,
        other_instances_recall_of_taught: ratio(others.taught_top1, others.taught),
        moved_taught_top1: ratio(moved.taught_top1, moved.taught),
        moved,
        other_instances: others,
        steps,
        wall_s: started.elapsed().as_secs_f64(),
    };
    let json_path = args.out.join("summary.json");
    write_atomic(&json_path, serde_json::to_string_pretty(&summary)?.as_bytes())?;

    let per_step = |f: &dyn Fn(&Score) -> f64| -> Vec<Vec<f64>> {
        (1..=args.k).map(|step| rows.iter().filter(|r| r.step == step).map(|r| f(&r.score)).filter(|v| v.is_finite()).collect()).collect()
    };
    let line = |f: &dyn Fn(&StepSummary) -> f64| summary.steps.iter().skip(1).map(f).collect::<Vec<f64>>();
    let series = [
        BoxSeries { name: "precision".into(), color: [200, 40, 40], boxes: per_step(&Score::precision), line: line(&|s| s.precision) },
        BoxSeries { name: "recall".into(), color: [40, 70, 200], boxes: per_step(&Score::recall), line: line(&|s| s.recall) },
    ];
    let png = args.out.join("table.png");
    box_plot(&series, "labelled boxes on the table vs classes taught", 0.0, 1.0, &png).context("writing table.png")?;

    let mut md = format!(
        "# hri eval table --n {} --k {} --seed {} --views {} --score-threshold {} --same-object-m {} --scene-round {}{}\n\n| classes taught | tables | precision | recall | base-class recall | wrong label on a known object | labelled box on nothing | duplicates / object | boxes on untaught objects / table | taught top-1 | lessons failed |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
        args.n,
        args.k,
        args.seed,
        args.views,
        args.score_threshold,
        args.same_object_m,
        args.scene_round,
        args.learner_config.as_ref().map(|p| format!(" --learner-config {}", p.display())).unwrap_or_default()
    );
    for s in &summary.steps {
        md.push_str(&format!(
            "| {} | {} | {:.3} ({}/{}) | {:.3} ({}/{}) | {:.3} ({}/{}) | {} | {} | {:.3} | {:.2} | {} | {} |\n",
            s.step,
            s.tables,
            s.precision,
            s.pooled.correct,
            s.pooled.labelled,
            s.recall,
            s.pooled.found,
            s.pooled.known,
            s.base_recall,
            s.pooled.base_found,
            s.pooled.base,
            s.pooled.mislabelled,
            s.pooled.on_nothing,
            s.duplicates_per_object,
            s.untaught_boxes_per_table,
            if s.taught_top1.is_finite() { format!("{:.3} ({}/{})", s.taught_top1, s.pooled.taught_top1, s.pooled.taught) } else { "-".into() },
            s.lessons_failed
        ));
    }
    md.push_str(&format!(
        "\nThe same objects moved to other spots on another table after the last lesson: precision {:.3} ({}/{}), recall {:.3} ({}/{}), base-class recall {:.3}, taught top-1 {:.3} ({}/{}).\n",
        summary.moved.precision(),
        summary.moved.correct,
        summary.moved.labelled,
        summary.moved.recall(),
        summary.moved.found,
        summary.moved.known,
        ratio(summary.moved.base_found, summary.moved.base),
        summary.moved_taught_top1,
        summary.moved.taught_top1,
        summary.moved.taught
    ));
    md.push_str(&format!(
        "Other instances of the taught classes (fresh table after the last lesson): {}/{} found with their label ({:.3}); precision there {:.3}.\n",
        summary.other_instances.taught_top1,
        summary.other_instances.taught,
        summary.other_instances_recall_of_taught,
        summary.other_instances.precision()
    ));
    if !summary.tables_failed.is_empty() {
        md.push_str(&format!("\nTables that failed: {}\n", summary.tables_failed.join("; ")));
    }
    md.push_str(&format!("\nWall time {:.0} s.\n", summary.wall_s));
    let md_path = args.out.join("summary.md");
    write_atomic(&md_path, md.as_bytes())?;
    std::io::stdout().write_all(md.as_bytes())?;
    println!("wrote {}, {}, {}, {}, {} and {}", csv_path.display(), boxes_path.display(), misses_path.display(), json_path.display(), png.display(), md_path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_are_seeded_and_hold_k_distinct_novel_classes() -> Result<()> {
        let a = random_table(5, 4)?;
        let b = random_table(5, 4)?;
        assert_eq!(a.novel, b.novel);
        assert_eq!(a.world.objects.len(), b.world.objects.len());
        let distinct: std::collections::BTreeSet<&String> = a.novel.iter().collect();
        assert_eq!(distinct.len(), 4);
        let names: Vec<&String> = a.world.objects.iter().map(|o| &o.class_name).collect();
        assert!(a.novel.iter().all(|c| names.contains(&c)), "{names:?}");
        Ok(())
    }
}
