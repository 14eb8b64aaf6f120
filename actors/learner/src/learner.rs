//! The learner's core, without the actor: checks teach requests, extracts the crops' fc7
//! features, draws negatives from the bank (eq. (2) or uniform), trains the class's row,
//! commits the new version to the data directory and produces the `ModelUpdate`.

use std::path::Path;

use hri_models::dataset::Dataset;
use hri_models::{BBox, ClassEntry, Detector, HeadWeights, RgbImage};
use hri_protocol::{ClassInfo, LearnPhase, ModelUpdate, TeachRequest, Validate};
use indicatif::ProgressBar;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::config::{LearnerConfig, SamplerKind};
use crate::crops::{augmented_features, context_crop, tensor_rows, TeachCrop};
use crate::error::LearnerError;
use crate::fsio::{self, Features};
use crate::head::{self, RowReport};
use crate::sampler;
use crate::crops::Augment;
use crate::export::{ClassExport, ExportedLesson, EXPORT_FORMAT};
use crate::store::{registry_name, Change, ClassRecord, Done, FileRef, Lesson, LoadReport, Loaded, Registry, Store, COMPLETED_KEPT, REGISTRY_FORMAT};

/// Name of head row 0 in model updates.
pub const BACKGROUND: &str = "background";

/// The current model: classes, head and negative bank, at `version`.
#[derive(Debug, Clone)]
pub struct ModelState {
    pub version: u64,
    pub classes: Vec<ClassRecord>,
    pub head: HeadWeights,
    /// Per class (index = row - 1): base-dataset samples.
    pub bank: Vec<Features>,
    /// Per class: every positive taught.
    pub positives: Vec<Features>,
    /// Background proposals of base images (boxes on no object), negatives for every class.
    pub background: Features,
    /// Where `background` is stored, once written.
    pub background_ref: Option<FileRef>,
    pub completed: Vec<Done>,
}

impl ModelState {
    /// The model of a registry read from disk, with `completed` as its done requests.
    fn from_loaded(l: Loaded, completed: Vec<Done>) -> Self {
        ModelState {
            version: l.registry.version,
            classes: l.registry.classes,
            head: l.head,
            bank: l.bank,
            positives: l.positives,
            background: l.background,
            background_ref: l.registry.background,
            completed,
        }
    }

    /// Head row of `label`, if known.
    pub fn row_of(&self, label: &str) -> Option<usize> {
        self.classes.iter().position(|c| c.name == label).map(|i| i + 1)
    }

    /// Every bank sample of row `row`: base samples and taught positives.
    pub fn pool(&self, row: usize) -> Features {
        let mut f = self.bank[row - 1].clone();
        f.extend(&self.positives[row - 1]);
        f
    }
}

/// What a teach request will do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Plan {
    /// Append a row for a new label.
    NewClass,
    /// Retrain the row of a known label with the new positives added.
    Refine { row: usize },
}

/// Result of one teach request.
#[derive(Debug, Clone)]
pub struct TeachOutcome {
    pub update: ModelUpdate,
    pub row: usize,
    pub plan: Plan,
    pub report: RowReport,
    /// P_draw over `drawn_rows`.
    pub p_draw: Vec<f64>,
    pub drawn_rows: Vec<usize>,
    pub negatives: usize,
    /// What made the new version (a lesson, or an import).
    pub change: Change,
}

/// The learner: detector (trunk, frozen), current model, store.
#[derive(Debug)]
pub struct Learner {
    cfg: LearnerConfig,
    detector: Detector,
    trunk: String,
    store: Option<Store>,
    model: ModelState,
    rng: ChaCha8Rng,
}

/// Where a lesson's positives came from, for its record: the robot whose person taught it (empty
/// for offline teaching), the crops sent and their thumbnails.
#[derive(Debug, Clone)]
struct Origin {
    robot: String,
    crops: usize,
    /// What the person said.
    words: String,
    thumbnails: Vec<String>,
    /// An imported class: the robots that taught it in the exporting installation.
    imported_from: Option<String>,
}

/// Crops of a lesson kept as PNG thumbnails.
pub const LESSON_THUMBNAILS: usize = 4;

/// One version on disk, for `hri classes` and the history of a class.
#[derive(Debug, Clone, PartialEq)]
pub struct VersionInfo {
    pub version: u64,
    pub parent: Option<u64>,
    pub change: Option<Change>,
}

impl Learner {
    /// Loads the checkpoint and the newest good version under `cfg.data_dir` (building the
    /// base bank and version 1 on first start). A version older than the newest registry
    /// seen on disk (after a fallback) is re-committed as a newer one, so versions only rise.
    pub fn open(cfg: LearnerConfig) -> Result<(Self, LoadReport), LearnerError> {
        cfg.validate()?;
        hri_models::detector::init_threads(cfg.threads);
        let detector = Detector::load(&cfg.checkpoint, tch::Device::Cpu)?;
        let trunk = trunk_of(&detector)?;
        let mut store = Store::open(&cfg.data_dir)?;
        let (loaded, report) = store.load_latest(&trunk)?;
        let rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ report.max_seen_version.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let (model, fresh) = match loaded {
            Some(mut l) => {
                if l.head.cols != detector.feature_dim() {
                    return Err(LearnerError::corrupt(store.dir(), format!("head of {} columns, trunk gives {} features", l.head.cols, detector.feature_dim())));
                }
                for (file, why) in &report.damaged {
                    tracing::error!(file = %store.dir().join(file).display(), reason = %why, "damaged file: loaded without it, kept on disk");
                }
                let rebuild_bank = l.bank_damaged();
                if rebuild_bank {
                    // The bank is derived from the base dataset: rebuilt, every taught class kept.
                    let base = base_bank(&detector, &cfg)?;
                    for (i, f) in base.classes.into_iter().enumerate() {
                        if let (Some(b), Some(c)) = (l.bank.get_mut(i), l.registry.classes.get_mut(i)) {
                            *b = f;
                            c.bank = None;
                        }
                    }
                    l.background = base.background;
                    l.registry.background = None;
                }
                let completed = std::mem::take(&mut l.registry.completed);
                (ModelState::from_loaded(l, completed), rebuild_bank)
            }
            None => (base_state(&detector, base_bank(&detector, &cfg)?)?, true),
        };
        let mut learner = Learner { cfg, detector, trunk, store: Some(store), model, rng };
        if fresh || learner.model.version < report.max_seen_version {
            let mut m = learner.model.clone();
            m.version = report.max_seen_version + 1;
            learner.commit(&mut m, None, fresh, Change::Start)?;
            learner.model = m;
        }
        Ok((learner, report))
    }

    /// A learner without a data directory (experiments, benchmarks): nothing is persisted.
    pub fn in_memory(cfg: LearnerConfig, detector: Detector, bank: BaseBank) -> Result<Self, LearnerError> {
        cfg.validate()?;
        let trunk = trunk_of(&detector).unwrap_or_default();
        let mut model = base_state(&detector, bank)?;
        model.version = 1;
        let rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        Ok(Learner { cfg, detector, trunk, store: None, model, rng })
    }

    pub fn config(&self) -> &LearnerConfig {
        &self.cfg
    }

    pub fn detector(&self) -> &Detector {
        &self.detector
    }
    pub fn model(&self) -> &ModelState {
        &self.model
    }
    pub fn trunk(&self) -> &str {
        &self.trunk
    }
    pub fn store_mut(&mut self) -> Option<&mut Store> {
        self.store.as_mut()
    }

    /// Sets the sampler (the experiments run both on the same data).
    pub fn set_sampler(&mut self, kind: SamplerKind) {
        self.cfg.sampler = kind;
    }

    /// The current model as the message the detector swaps in.
    pub fn model_update(&self) -> ModelUpdate {
        to_update(&self.model, &self.trunk)
    }

    /// Checks a request against the current classes without running it.
    pub fn check(&self, req: &TeachRequest) -> Result<Plan, LearnerError> {
        check_request(&self.cfg, &self.model, req)
    }

    /// Runs a teach request: features of its crops, then [`Learner::teach_features`].
    pub fn teach(&mut self, robot: &str, req: &TeachRequest, progress: &mut dyn FnMut(LearnPhase)) -> Result<TeachOutcome, LearnerError> {
        self.check(req)?;
        progress(LearnPhase::Extracting);
        let thumbnails = self.write_thumbnails(robot, req)?;
        let origin = Origin { robot: robot.to_owned(), crops: req.crops.len(), words: req.words.clone(), thumbnails, imported_from: None };
        let crops: Vec<TeachCrop> = req.crops.iter().map(teach_crop).collect::<Result<_, _>>()?;
        let mut feats = augmented_features(&self.detector, &crops, self.cfg.crop_scale, &self.cfg.augment, &[])?;
        let mut scene = SceneSamples::empty(feats.dim);
        if let Some(w) = &req.scene {
            let tc = teach_crop(w)?;
            let (pos, neg) = scene_samples(&self.detector, &tc.image, &tc.object, &req.scene_proposals, SCENE_NEGATIVES)?;
            for _ in 0..self.cfg.augment.copies() {
                feats.extend(&pos);
            }
            scene = SceneSamples { positive: pos, negatives: neg };
        }
        self.train(req.request_id, &req.label, req.correction_of.as_deref(), &feats, &scene, origin, progress)
    }

    /// Teaches `label` from the features of its positives (one row each). `scene` is what the
    /// fixed camera saw where it was taught (may be empty): its negatives are trained against
    /// at `scene_negative_share` of the negatives and the column wins on none of them; it wins
    /// on the scene's object when that costs at most `scene_max_false_positive_rate` of the bank.
    pub fn teach_features(
        &mut self,
        request_id: u64,
        label: &str,
        correction_of: Option<&str>,
        feats: &Features,
        scene: &SceneSamples,
        progress: &mut dyn FnMut(LearnPhase),
    ) -> Result<TeachOutcome, LearnerError> {
        let origin = Origin { robot: String::new(), crops: feats.rows() / self.cfg.augment.copies().max(1), words: String::new(), thumbnails: Vec::new(), imported_from: None };
        self.train(request_id, label, correction_of, feats, scene, origin, progress)
    }

    /// [`Learner::teach_features`], recording `origin` in the lesson.
    #[allow(clippy::too_many_arguments)]
    fn train(
        &mut self,
        request_id: u64,
        label: &str,
        correction_of: Option<&str>,
        feats: &Features,
        scene: &SceneSamples,
        origin: Origin,
        progress: &mut dyn FnMut(LearnPhase),
    ) -> Result<TeachOutcome, LearnerError> {
        let plan = check_plan(&self.model, label, correction_of)?;
        let d = self.model.head.cols;
        let (scene_pos, scene) = (&scene.positive, &scene.negatives);
        if feats.dim != d || feats.rows() == 0 || (scene.rows() > 0 && scene.dim != d) || (scene_pos.rows() > 0 && scene_pos.dim != d) {
            return Err(LearnerError::rejected(format!(
                "{} features of dimension {} and {} scene negatives of {}, head has {d}",
                feats.rows(),
                feats.dim,
                scene.rows(),
                scene.dim
            )));
        }
        let correction_row = correction_of.and_then(|c| self.model.row_of(c));
        let m = &self.model;
        let predicted: Vec<usize> = (0..feats.rows()).map(|i| head::predict(&m.head, feats.row(i))).collect();
        let (row, grown, mut positives) = match plan {
            Plan::NewClass => (m.head.rows, head::append_row(&m.head, &mut self.rng)?, Features::new(d)),
            Plan::Refine { row } => (row, m.head.clone(), m.pool(row)),
        };
        positives.extend(feats);
        let drawn_rows: Vec<usize> = (1..=m.classes.len()).filter(|&r| r != row && m.bank[r - 1].rows() + m.positives[r - 1].rows() > 0).collect();
        let mut held_out = Features::new(d);
        let group = self.cfg.bank_group();
        let pools: Vec<Features> = drawn_rows
            .iter()
            .map(|&r| {
                let (train, calib) = split_held_out(&m.pool(r), group);
                held_out.extend(&calib);
                train
            })
            .collect();
        let (background, calib) = split_held_out(&m.background, 1);
        held_out.extend(&calib);
        let available: usize = pools.iter().map(|p| p.rows()).sum();
        if available < self.cfg.min_negatives {
            return Err(LearnerError::rejected(format!(
                "negative bank holds {available} samples, need {}: configure base_dataset or teach more classes",
                self.cfg.min_negatives
            )));
        }
        let p_draw = sampler::draw_probabilities(self.cfg.sampler, &predicted, &drawn_rows, self.cfg.draw_floor);
        let n = self.cfg.negatives_per_positive * feats.rows();
        let classes = sampler::draw_classes(&p_draw, n, &mut self.rng);
        let mut counts = vec![0usize; drawn_rows.len()];
        for k in classes {
            counts[k] += 1;
        }
        let sizes: Vec<usize> = pools.iter().map(|p| p.rows()).collect();
        let mut negatives = Features::new(d);
        for (k, i) in sampler::pick_samples(&counts, &sizes, &mut self.rng) {
            negatives.push(pools[k].row(i));
        }
        let n_bg = ((n as f64 * self.cfg.background_share).round() as usize).min(background.rows());
        if n_bg > 0 {
            let mut idx: Vec<usize> = (0..background.rows()).collect();
            idx.shuffle(&mut self.rng);
            for i in idx.into_iter().take(n_bg) {
                negatives.push(background.row(i));
            }
        }
        if let Some(cr) = correction_row.filter(|&r| r != row) {
            if let Some(k) = drawn_rows.iter().position(|&r| r == cr) {
                let mut idx: Vec<usize> = (0..pools[k].rows()).collect();
                idx.shuffle(&mut self.rng);
                for i in idx.into_iter().take(n) {
                    negatives.push(pools[k].row(i));
                }
            }
        }
        let n_scene = (n as f64 * self.cfg.scene_negative_share).round() as usize;
        for k in 0..if scene.rows() > 0 { n_scene } else { 0 } {
            negatives.push(scene.row(k % scene.rows()));
        }
        let rounds = if self.cfg.hard_negative_copies > 0 { 2.0 } else { 1.0 };
        let mut last = -1.0f32;
        let mut report_progress = |round: f32, p: f32, loss: f32| {
            let p = ((round + p) / rounds).clamp(0.0, 1.0);
            if p - last >= 0.1 || p >= 1.0 {
                last = p;
                progress(LearnPhase::Training { progress: p, loss });
            }
        };
        let (mut trained, mut report) = head::train_row(&grown, row, &positives, &negatives, &self.cfg.sgd, &mut self.rng, &mut |p, l| report_progress(0.0, p, l))?;
        if self.cfg.hard_negative_copies > 0 {
            let mut searched: Vec<&Features> = pools.iter().collect();
            searched.push(&background);
            let hard = head::hard_negatives(&trained, row, &searched, self.cfg.hard_negative_margin);
            tracing::debug!(label, hard = hard.rows(), searched = searched.iter().map(|f| f.rows()).sum::<usize>(), "hard negatives");
            for _ in 0..self.cfg.hard_negative_copies {
                negatives.extend(&hard);
            }
            let first = report;
            (trained, report) = head::train_row(&trained, row, &positives, &negatives, &self.cfg.sgd, &mut self.rng, &mut |p, l| report_progress(1.0, p, l))?;
            report.initial_loss = first.initial_loss;
            report.steps += first.steps;
            report.hard_negatives = hard.rows();
        }
        if let Some(fpr) = self.cfg.max_false_positive_rate {
            let c = head::calibrate_bias(&mut trained, row, &held_out, fpr);
            tracing::debug!(label, shift = c.shift, fpr_before = c.fpr_before, fpr_after = c.fpr_after, held_out = held_out.rows(), "bias calibrated");
            report.calibration = Some(c);
        }
        if scene.rows() > 0 || scene_pos.rows() > 0 {
            let before = trained.clone();
            let mut p = head::place_bias(&mut trained, row, scene_pos, scene, &held_out, self.cfg.scene_max_false_positive_rate, self.cfg.scene_gap);
            tracing::debug!(label, positive = ?p.positive, negative = ?p.negative, shift = p.shift, bank_room = p.bank_room, won = p.won, scene = scene.rows(), "bias placed between the pointed object and the scene's other objects");
            // The class wins on another object of the scene as much as on its own: train it again
            // against those objects (and for the object as the fixed camera sees it), then place
            // the bias again.
            let rivals = if !p.won && scene_pos.rows() > 0 && self.cfg.scene_round { head::hard_negatives(&before, row, &[scene], self.cfg.scene_gap) } else { Features::new(d) };
            if rivals.rows() > 0 {
                let (mut pos2, mut neg2) = (positives.clone(), negatives.clone());
                for _ in 0..self.cfg.hard_negative_copies.max(1) * SCENE_ROUND_COPIES {
                    neg2.extend(&rivals);
                    pos2.extend(scene_pos);
                }
                let (mut again, r) = head::train_row(&before, row, &pos2, &neg2, &self.cfg.sgd, &mut self.rng, &mut |_, _| {})?;
                report.steps += r.steps;
                if let Some(fpr) = self.cfg.max_false_positive_rate {
                    head::calibrate_bias(&mut again, row, &held_out, fpr);
                }
                let p2 = head::place_bias(&mut again, row, scene_pos, scene, &held_out, self.cfg.scene_max_false_positive_rate, self.cfg.scene_gap);
                tracing::debug!(label, rivals = rivals.rows(), positive = ?p2.positive, negative = ?p2.negative, shift = p2.shift, won = p2.won, "trained again against the scene objects it won on");
                trained = again;
                p = p2;
            }
            report.scene_won = Some(p.won);
        }
        let mut next = self.model.clone();
        next.head = trained;
        next.version += 1;
        match plan {
            Plan::NewClass => {
                let id = next.classes.iter().map(|c| c.id).max().unwrap_or(0) + 1;
                next.classes.push(ClassRecord { id, name: label.to_owned(), base: false, bank: None, positives: None, lessons: Vec::new() });
                next.bank.push(Features::new(d));
                next.positives.push(feats.clone());
            }
            Plan::Refine { row } => next.positives[row - 1].extend(feats),
        }
        next.classes[row - 1].lessons.push(Lesson {
            version: next.version,
            request_id,
            robot: match &origin.imported_from {
                Some(from) => format!("{} (import of {from})", origin.robot),
                None => origin.robot.clone(),
            },
            stamp_ns: hri_protocol::envelope::now_ns(),
            correction_of: correction_of.map(str::to_owned),
            crops: origin.crops,
            thumbnails: origin.thumbnails,
            words: origin.words,
        });
        next.completed.push(Done::Request { robot: origin.robot, request_id });
        if next.completed.len() > COMPLETED_KEPT {
            next.completed.remove(0);
        }
        let change = match origin.imported_from {
            Some(from) => Change::Imported { label: label.to_owned(), from },
            None => Change::Taught { label: label.to_owned(), request_id, correction_of: correction_of.map(str::to_owned) },
        };
        self.commit(&mut next, Some(row), false, change.clone())?;
        self.model = next;
        Ok(TeachOutcome { update: self.model_update(), row, plan, report, p_draw, drawn_rows, negatives: negatives.rows(), change })
    }

    /// PNGs of the request's first crops and its scene under `lessons/`, written before the
    /// registry that names them; none without a data directory.
    fn write_thumbnails(&mut self, robot: &str, req: &TeachRequest) -> Result<Vec<String>, LearnerError> {
        let Some(store) = self.store.as_mut() else { return Ok(Vec::new()) };
        // Request ids are unique per robot: a fleet's learner keeps each robot's lessons apart.
        let dir = match robot {
            "" => format!("lessons/r{:010}", req.request_id),
            r => format!("lessons/{r}/r{:010}", req.request_id),
        };
        let mut out = Vec::new();
        let named = req.crops.iter().take(LESSON_THUMBNAILS).enumerate().map(|(i, c)| (format!("{dir}/crop-{i}.png"), c));
        for (rel, c) in named.chain(req.scene.iter().map(|c| (format!("{dir}/scene.png"), c))) {
            let bytes = fsio::encode_png(c.width, c.height, &c.rgb).map_err(|e| LearnerError::corrupt(store.dir().join(&rel), e))?;
            store.write_file(&rel, &bytes)?;
            out.push(rel);
        }
        Ok(out)
    }

    /// Forgets a taught class: a new version without its row. Older versions keep it, so a
    /// rollback brings it back until they are pruned. Base classes of the checkpoint stay.
    pub fn forget(&mut self, label: &str) -> Result<ModelUpdate, LearnerError> {
        let Some(row) = self.model.row_of(label) else {
            return Err(LearnerError::rejected(format!("there is no class {label:?} to forget")));
        };
        if self.model.classes[row - 1].base {
            return Err(LearnerError::rejected(format!("{label:?} is a class of the shipped model; only taught classes can be forgotten")));
        }
        let mut next = self.model.clone();
        next.version += 1;
        next.head.remove_class(row)?;
        next.classes.remove(row - 1);
        next.bank.remove(row - 1);
        next.positives.remove(row - 1);
        self.commit(&mut next, None, false, Change::Forgot { label: label.to_owned() })?;
        self.model = next;
        Ok(self.model_update())
    }

    /// Restores `version` (one still on disk): a new version with its classes, head and
    /// samples, so the versions in between stay in the history.
    pub fn rollback(&mut self, version: u64) -> Result<ModelUpdate, LearnerError> {
        let Some(store) = self.store.as_ref() else {
            return Err(LearnerError::rejected("this learner keeps no versions (no data directory)"));
        };
        let on_disk: Vec<u64> = store.registries()?.into_iter().map(|(v, _)| v).collect();
        if version == self.model.version {
            return Err(LearnerError::rejected(format!("version {version} is the current one")));
        }
        if !on_disk.contains(&version) {
            let mut kept = on_disk;
            kept.sort_unstable();
            return Err(LearnerError::rejected(format!("version {version} does not exist; the versions kept are {kept:?}")));
        }
        let l = store.load_registry(&store.dir().join(registry_name(version)))?;
        if let Some((file, why)) = l.damaged.first() {
            return Err(LearnerError::corrupt(store.dir().join(file), format!("version {version} cannot be restored whole: {why}")));
        }
        if l.registry.trunk != self.trunk || l.head.cols != self.model.head.cols {
            return Err(LearnerError::rejected(format!("version {version} belongs to another trunk")));
        }
        // Lessons done since stay done: a restarted request is not taught again.
        let mut next = ModelState::from_loaded(l, self.model.completed.clone());
        next.version = self.model.version + 1;
        self.commit(&mut next, None, false, Change::RolledBack { to: version })?;
        self.model = next;
        Ok(self.model_update())
    }

    /// Every registry on disk, newest first (unreadable ones left out, with a warning).
    fn registries(&self) -> Result<Vec<Registry>, LearnerError> {
        let Some(store) = self.store.as_ref() else { return Ok(Vec::new()) };
        let mut out = Vec::new();
        for (_, path) in store.registries()? {
            match store.read_registry(&path) {
                Ok(r) => out.push(r),
                Err(e) => tracing::warn!(registry = %path.display(), error = %e, "unreadable version left out of the history"),
            }
        }
        Ok(out)
    }

    /// Every version on disk, newest first (unreadable ones left out).
    pub fn versions(&self) -> Result<Vec<VersionInfo>, LearnerError> {
        Ok(self.registries()?.into_iter().map(|r| VersionInfo { version: r.version, parent: r.parent, change: r.change }).collect())
    }

    /// The versions that taught, forgot or imported `label`, or (a rollback, a restart) made it
    /// appear or disappear, newest first.
    pub fn history(&self, label: &str) -> Result<Vec<VersionInfo>, LearnerError> {
        let all: Vec<(VersionInfo, bool)> = self
            .registries()?
            .into_iter()
            .map(|r| {
                let has = r.classes.iter().any(|c| c.name == label);
                (VersionInfo { version: r.version, parent: r.parent, change: r.change }, has)
            })
            .collect();
        let had = |v: Option<u64>| v.and_then(|v| all.iter().find(|(i, _)| i.version == v)).map(|(_, has)| *has);
        let names = |c: &Option<Change>| match c {
            Some(Change::Taught { label: l, .. } | Change::Forgot { label: l } | Change::Imported { label: l, .. }) => l == label,
            _ => false,
        };
        Ok(all
            .iter()
            .filter(|(i, has)| names(&i.change) || had(i.parent).is_some_and(|before| before != *has))
            .map(|(i, _)| i.clone())
            .collect())
    }

    /// The PNG bytes of a lesson's thumbnails; an unreadable one is left out, with a warning.
    pub fn thumbnails<'a>(&'a self, lesson: &'a Lesson) -> impl Iterator<Item = Vec<u8>> + 'a {
        lesson.thumbnails.iter().filter_map(move |t| {
            let path = self.cfg.data_dir.join(t);
            std::fs::read(&path).map_err(|e| tracing::warn!(file = %path.display(), error = %e, "lesson thumbnail unreadable")).ok()
        })
    }

    /// The export file of the taught class `label`: its positives and lessons with thumbnails.
    pub fn export(&self, label: &str) -> Result<Vec<u8>, LearnerError> {
        let Some(row) = self.model.row_of(label) else {
            return Err(LearnerError::rejected(format!("there is no class {label:?} to export")));
        };
        let c = &self.model.classes[row - 1];
        if c.base {
            return Err(LearnerError::rejected(format!("{label:?} is a class of the shipped model, which every installation has")));
        }
        let lessons = c
            .lessons
            .iter()
            .map(|l| ExportedLesson {
                version: l.version,
                request_id: l.request_id,
                robot: l.robot.clone(),
                stamp_ns: l.stamp_ns,
                correction_of: l.correction_of.clone(),
                crops: l.crops,
                thumbnails: self.thumbnails(l).collect(),
                words: l.words.clone(),
            })
            .collect();
        let positives = &self.model.positives[row - 1];
        ClassExport {
            format: EXPORT_FORMAT.into(),
            protocol: hri_protocol::PROTOCOL_VERSION,
            trunk: self.trunk.clone(),
            feature_dim: positives.dim,
            label: label.to_owned(),
            positives: positives.data.clone(),
            lessons,
        }
        .encode()
    }

    /// A new version with the class of export `file`, trained against this installation's
    /// negatives (a known label gets the file's positives added, as a lesson would).
    pub fn import(&mut self, robot: &str, file: &[u8], progress: &mut dyn FnMut(LearnPhase)) -> Result<TeachOutcome, LearnerError> {
        let e = ClassExport::decode(file, &self.trunk, self.model.head.cols)?;
        let feats = e.features()?;
        let request_id = hri_protocol::envelope::now_ns();
        let thumbnails = match self.store.as_mut() {
            Some(store) => {
                let mut out = Vec::new();
                let pngs = e.lessons.iter().flat_map(|l| l.thumbnails.iter()).take(LESSON_THUMBNAILS);
                for (i, png) in pngs.enumerate() {
                    let rel = format!("lessons/import-{request_id:020}/crop-{i}.png");
                    store.write_file(&rel, png)?;
                    out.push(rel);
                }
                out
            }
            None => Vec::new(),
        };
        let crops = e.lessons.iter().map(|l| l.crops).sum();
        // The words of the exporting installation's lessons travel with the class.
        let origin = Origin { robot: robot.to_owned(), crops, words: e.words(), thumbnails, imported_from: Some(e.robots()) };
        let scene = SceneSamples::empty(feats.dim);
        self.train(request_id, &e.label, None, &feats, &scene, origin, progress)
    }

    /// Writes `m`: the changed class's positives (or, with `all`, every bank and positives
    /// file), then the head, then the registry (naming its parent, the current version, and
    /// `change`); then prunes old versions.
    fn commit(&mut self, m: &mut ModelState, changed: Option<usize>, all: bool, change: Change) -> Result<(), LearnerError> {
        let parent = (self.model.version != m.version && self.model.version > 0).then_some(self.model.version);
        let Some(store) = self.store.as_mut() else { return Ok(()) };
        let v = m.version;
        for (i, c) in m.classes.iter_mut().enumerate() {
            let row = i + 1;
            if all || changed == Some(row) {
                if (all && c.bank.is_none()) && m.bank[i].rows() > 0 {
                    // Named by version: a rebuilt bank never overwrites the one older versions name.
                    c.bank = Some(store.write_features(&format!("bank/base-c{row:03}-v{v:010}.feat"), &m.bank[i])?);
                }
                if m.positives[i].rows() > 0 && (changed == Some(row) || c.positives.is_none()) {
                    c.positives = Some(store.write_features(&format!("features/c{row:03}-v{v:010}.feat"), &m.positives[i])?);
                }
            }
        }
        if all && m.background_ref.is_none() && m.background.rows() > 0 {
            m.background_ref = Some(store.write_features(&format!("bank/background-v{v:010}.feat"), &m.background)?);
        }
        let head = store.write_head(v, &m.head)?;
        let reg = Registry {
            format: REGISTRY_FORMAT.into(),
            version: v,
            trunk: self.trunk.clone(),
            feature_dim: m.head.cols,
            classes: m.classes.clone(),
            head,
            completed: m.completed.clone(),
            background: m.background_ref.clone(),
            parent,
            change: Some(change),
            checksum: None,
        };
        store.write_registry(&reg)?;
        if let Err(e) = store.prune(self.cfg.keep_versions) {
            tracing::warn!(error = %e, "pruning old versions failed");
        }
        Ok(())
    }

    /// Whether request `request_id` of `robot` is already part of the current model.
    pub fn is_completed(&self, robot: &str, request_id: u64) -> bool {
        self.model.completed.iter().any(|d| d.is(robot, request_id))
    }
}

/// A teach request's crop with its object box (the whole crop when it has none).
pub fn teach_crop(c: &hri_protocol::ImageCrop) -> Result<TeachCrop, LearnerError> {
    let image = RgbImage::new(c.width, c.height, c.rgb.clone())?;
    Ok(match &c.object {
        Some(o) => TeachCrop { image, object: *o },
        None => TeachCrop::whole(image),
    })
}

fn trunk_of(det: &Detector) -> Result<String, LearnerError> {
    det.trunk_id()
        .ok_or_else(|| LearnerError::Config("the detector has no checkpoint sidecar (trunk fingerprint unknown)".into()))
}

/// The base part of the negative bank: from `cfg.base_dataset`, else empty.
fn base_bank(det: &Detector, cfg: &LearnerConfig) -> Result<BaseBank, LearnerError> {
    match &cfg.base_dataset {
        Some(ds) => load_or_build_base_bank(det, ds, cfg, false),
        None => Ok(BaseBank::empty(det.feature_dim(), det.num_classes())),
    }
}

fn base_state(det: &Detector, bank: BaseBank) -> Result<ModelState, LearnerError> {
    let head = det.head()?;
    let n = det.num_classes();
    let BaseBank { classes: bank, background } = bank;
    if bank.len() != n {
        return Err(LearnerError::Config(format!("bank for {} classes, model has {n}", bank.len())));
    }
    let classes = det
        .classes()
        .iter()
        .map(|c: &ClassEntry| ClassRecord { id: c.id, name: c.name.clone(), base: true, bank: None, positives: None, lessons: Vec::new() })
        .collect();
    Ok(ModelState {
        version: 0,
        classes,
        head,
        bank,
        positives: vec![Features::new(det.feature_dim()); n],
        background,
        background_ref: None,
        completed: vec![],
    })
}

/// Checks a request's crops and labels against `m` (what [`Learner::check`] does).
pub fn check_request(cfg: &LearnerConfig, m: &ModelState, req: &TeachRequest) -> Result<Plan, LearnerError> {
    req.validate().map_err(|e| LearnerError::rejected(e.to_string()))?;
    if req.crops.len() < cfg.min_crops {
        return Err(LearnerError::rejected(format!("{} crops, need at least {}", req.crops.len(), cfg.min_crops)));
    }
    if let Some((i, c)) = req.crops.iter().enumerate().find(|(_, c)| c.width.min(c.height) < cfg.min_crop_side) {
        return Err(LearnerError::rejected(format!("crop {i} is {}x{}, smaller than {} px", c.width, c.height, cfg.min_crop_side)));
    }
    check_plan(m, &req.label, req.correction_of.as_deref())
}

/// Whether `label` is new or known, and whether `correction_of` makes sense.
pub fn check_plan(m: &ModelState, label: &str, correction_of: Option<&str>) -> Result<Plan, LearnerError> {
    hri_protocol::validate::check_label("label", label).map_err(|e| LearnerError::rejected(e.to_string()))?;
    if label == BACKGROUND {
        return Err(LearnerError::rejected("\"background\" is row 0 and cannot be taught"));
    }
    if let Some(c) = correction_of {
        if c == label {
            return Err(LearnerError::rejected(format!("correction of {c:?} into itself")));
        }
        if m.row_of(c).is_none() {
            return Err(LearnerError::rejected(format!("correction of {c:?}, which the model does not know")));
        }
    }
    Ok(match m.row_of(label) {
        Some(row) => Plan::Refine { row },
        None => Plan::NewClass,
    })
}

/// The model as a protocol message (row 0 is background).
pub fn to_update(m: &ModelState, trunk: &str) -> ModelUpdate {
    let mut classes = vec![ClassInfo { id: 0, name: BACKGROUND.into() }];
    classes.extend(m.classes.iter().enumerate().map(|(i, c)| ClassInfo { id: i as u32 + 1, name: c.name.clone() }));
    ModelUpdate {
        version: m.version,
        classes,
        head: hri_protocol::HeadWeights {
            rows: m.head.rows as u32,
            cols: m.head.cols as u32,
            weight: m.head.weight.clone(),
            bias: m.head.bias.clone(),
        },
        trunk: trunk.to_owned(),
        epoch: 0,
        signature: Vec::new(),
    }
}

/// Splits bank samples into those training may draw (three in four) and those held out to
/// calibrate the trained column's bias (every fourth), the same way every time; rows come in
/// groups of `group` (one object's views, see [`object_samples`]) and a group is never split,
/// so the held-out objects are seen neither in the frame nor as crops in training.
pub fn split_held_out(f: &Features, group: usize) -> (Features, Features) {
    let (mut train, mut calib) = (Features::new(f.dim), Features::new(f.dim));
    let group = group.max(1);
    for i in 0..f.rows() {
        if (i / group) % 4 == 3 {
            calib.push(f.row(i));
        } else {
            train.push(f.row(i));
        }
    }
    (train, calib)
}

/// The base part of the negative bank: per base class (index = row - 1) and background.
#[derive(Debug, Clone)]
pub struct BaseBank {
    pub classes: Vec<Features>,
    pub background: Features,
}

impl BaseBank {
    pub fn empty(dim: usize, classes: usize) -> Self {
        BaseBank { classes: vec![Features::new(dim); classes], background: Features::new(dim) }
    }
}

/// Largest IoU with any ground-truth box for a proposal to count as background.
pub const BACKGROUND_IOU: f32 = 0.5;

/// Bank samples of the ground-truth objects `boxes` of one base image, one set per box: the
/// box's fc7 features in the frame and, through the path teaching crops take (context crop,
/// mosaic, every augmentation scale), those of its crop; so a column cannot tell positives
/// from negatives by how their features were taken. Each set holds
/// [`LearnerConfig::bank_group`] rows, or none for a box too small to crop.
pub fn object_samples(det: &Detector, img: &RgbImage, boxes: &[BBox], cfg: &LearnerConfig) -> Result<Vec<Features>, LearnerError> {
    let dim = det.feature_dim();
    let mut out = vec![Features::new(dim); boxes.len()];
    let crops: Vec<(usize, TeachCrop)> =
        boxes.iter().enumerate().filter_map(|(j, b)| context_crop(img, b, cfg.crop_context, cfg.crop_size, cfg.min_crop_side).map(|c| (j, c))).collect();
    if crops.is_empty() {
        return Ok(out);
    }
    let kept: Vec<BBox> = crops.iter().map(|(j, _)| boxes[*j]).collect();
    let f = tensor_rows(&det.features(img, &kept)?)?;
    for (k, (j, _)) in crops.iter().enumerate() {
        out[*j].push(f.row(k));
    }
    let aug = Augment { scales: cfg.augment.scales.clone(), mirror: false, scene_cells: cfg.augment.scene_cells };
    let tc: Vec<TeachCrop> = crops.iter().map(|(_, c)| c.clone()).collect();
    let cf = augmented_features(det, &tc, cfg.crop_scale, &aug, std::slice::from_ref(img))?;
    for r in 0..cf.rows() {
        out[crops[r % crops.len()].0].push(cf.row(r));
    }
    Ok(out)
}

/// Up to `n` of the detector's own proposals in `img` that overlap no ground-truth box by
/// more than [`BACKGROUND_IOU`] (parts of objects and the table), highest objectness first: what the new column
/// must not fire on.
pub fn background_samples(det: &Detector, img: &RgbImage, gt: &[BBox], n: usize) -> Result<Features, LearnerError> {
    let (raw, sx, sy) = det.raw(img)?;
    let mut cands: Vec<(f32, BBox)> = raw
        .boxes
        .iter()
        .enumerate()
        .map(|(i, b)| (raw.objectness.get(i).copied().unwrap_or(0.0), b.scale(sx, sy)))
        .filter(|(_, b)| b.width() >= 8.0 && b.height() >= 8.0 && gt.iter().all(|g| b.iou(g) <= BACKGROUND_IOU))
        .collect();
    cands.sort_by(|a, b| b.0.total_cmp(&a.0));
    let boxes: Vec<BBox> = cands.into_iter().take(n).map(|(_, b)| b).collect();
    if boxes.is_empty() {
        return Ok(Features::new(det.feature_dim()));
    }
    tensor_rows(&det.features(img, &boxes)?)
}


/// What the fixed camera saw where a class was taught: the object's in-frame features (its box
/// and the proposals on it, or none) and the proposals away from it ([`scene_samples`]).
#[derive(Debug, Clone)]
pub struct SceneSamples {
    pub positive: Features,
    pub negatives: Features,
}

impl SceneSamples {
    pub fn empty(dim: usize) -> Self {
        SceneSamples { positive: Features::new(dim), negatives: Features::new(dim) }
    }
}

/// Scene negatives taken from a request's scene window.
pub const SCENE_NEGATIVES: usize = 256;
/// Largest IoU with the taught object for a proposal in its scene to be a negative.
pub const SCENE_NEGATIVE_IOU: f32 = 0.1;
/// Proposals on the taught object taken as extra in-frame positives.
pub const SCENE_POSITIVES: usize = 8;
/// Smallest IoU of a proposal's refined box with the taught object for it to be a positive.
pub const SCENE_POSITIVE_IOU: f32 = 0.6;

/// In a window of the fixed camera's view: the in-frame features of the taught object's box
/// and of up to [`SCENE_POSITIVES`] proposals the detector refines onto it (IoU >=
/// [`SCENE_POSITIVE_IOU`]: what it scores when it looks for the object there), and those of up
/// to `n` proposals whose refined boxes overlap it by at most [`SCENE_NEGATIVE_IOU`] (the other
/// objects, their parts, the table) and, refined or not, lie on it by less than
/// [`SCENE_PART_INSIDE`] of their area (its own parts are no negatives: a small box on it has
/// a small IoU with it), most objectness first. `extra` are the boxes the detector
/// proposes there beside the localization layer's (depth segments): each is a positive or a
/// negative by the same IoU rules, so the class cannot win on a box only they bring.
pub fn scene_samples(det: &Detector, img: &RgbImage, object: &BBox, extra: &[BBox], n: usize) -> Result<(Features, Features), LearnerError> {
    let (raw, sx, sy) = det.raw(img)?;
    let (mut on, mut away): (Vec<(f32, BBox)>, Vec<(f32, BBox)>) = (Vec::new(), Vec::new());
    for (i, (p, b)) in raw.proposals.iter().zip(&raw.boxes).enumerate() {
        let p = p.scale(sx, sy);
        if p.width() < 4.0 || p.height() < 4.0 {
            continue;
        }
        let o = raw.objectness.get(i).copied().unwrap_or(0.0);
        let refined = b.scale(sx, sy);
        let iou = refined.iou(object);
        if iou <= SCENE_NEGATIVE_IOU && !on_object(&refined, object) && !on_object(&p, object) {
            away.push((o, p));
        } else if iou >= SCENE_POSITIVE_IOU {
            on.push((o, p));
        }
    }
    on.sort_by(|a, b| b.0.total_cmp(&a.0));
    away.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut on: Vec<BBox> = on.into_iter().take(SCENE_POSITIVES).map(|(_, b)| b).collect();
    let mut away: Vec<BBox> = away.into_iter().take(n).map(|(_, b)| b).collect();
    for b in extra.iter().filter(|b| b.width() >= 4.0 && b.height() >= 4.0 && b.validate().is_ok()) {
        let iou = b.iou(object);
        if iou <= SCENE_NEGATIVE_IOU && !on_object(b, object) {
            away.push(*b);
        } else if iou >= SCENE_POSITIVE_IOU {
            on.push(*b);
        }
    }
    away.extend(table_boxes(object, img.width as f32, img.height as f32, SCENE_TABLE_BOXES));
    let n_on = on.len();
    // The object and its proposals first, then the negatives: one trunk pass for all of them.
    let boxes: Vec<BBox> = std::iter::once(*object).chain(on).chain(away).collect();
    let all = tensor_rows(&det.features(img, &boxes)?)?;
    let (mut pos, mut neg) = (Features::new(all.dim), Features::new(all.dim));
    for i in 0..all.rows() {
        if i <= n_on {
            pos.push(all.row(i));
        } else {
            neg.push(all.row(i));
        }
    }
    Ok((pos, neg))
}

/// Boxes of the object's size elsewhere in the scene, as negatives.
pub const SCENE_TABLE_BOXES: usize = 24;

/// Up to `n` copies of `object`'s box moved by whole box sizes to where they do not touch it,
/// nearest first: mostly bare table at the object's scale. The localization layer proposes
/// objects, rarely bare table, so without them a class learned from crops with their table
/// around wins on the empty table where the object stood once it has been taken away.
pub fn table_boxes(object: &BBox, width: f32, height: f32, n: usize) -> Vec<BBox> {
    let (w, h) = (object.width(), object.height());
    if w < 4.0 || h < 4.0 || n == 0 {
        return Vec::new();
    }
    let reach = 6i32;
    let mut out: Vec<(i32, BBox)> = Vec::new();
    for j in -reach..=reach {
        for i in -reach..=reach {
            let (x1, y1) = (object.x1 + i as f32 * w, object.y1 + j as f32 * h);
            let b = BBox { x1, y1, x2: x1 + w, y2: y1 + h };
            let inside = x1 >= 0.0 && y1 >= 0.0 && b.x2 <= width && b.y2 <= height;
            let apart = b.x1 >= object.x2 || b.x2 <= object.x1 || b.y1 >= object.y2 || b.y2 <= object.y1;
            if inside && apart {
                out.push((i * i + j * j, b));
            }
        }
    }
    out.sort_by_key(|(d, _)| *d);
    out.into_iter().take(n).map(|(_, b)| b).collect()
}

/// Copies (times `hard_negative_copies`) of the scene's rival objects and of the object's
/// in-frame samples in the round that trains a class again when it won on a rival.
const SCENE_ROUND_COPIES: usize = 4;

/// Share of a proposal inside the taught object's box above which it is a part of the object
/// (a small box on it has a small IoU with it) and no scene negative.
pub const SCENE_PART_INSIDE: f32 = 0.5;

/// Whether `b` lies on `object` by at least [`SCENE_PART_INSIDE`] of its own area.
fn on_object(b: &BBox, object: &BBox) -> bool {
    let w = b.x2.min(object.x2) - b.x1.max(object.x1);
    let h = b.y2.min(object.y2) - b.y1.max(object.y1);
    let area = b.width() * b.height();
    area > 0.0 && w > 0.0 && h > 0.0 && w * h / area >= SCENE_PART_INSIDE
}

/// Background proposals taken per base image.
pub const BACKGROUND_PER_IMAGE: usize = 16;

/// The base bank from the COCO dataset `dir`: [`object_samples`] of up to
/// `cfg.bank_per_class` ground-truth boxes of every class of `det`, and
/// [`background_samples`] of the same images (images visited in an order seeded by `cfg.seed`).
pub fn build_base_bank(det: &Detector, dir: &Path, cfg: &LearnerConfig, progress: bool) -> Result<BaseBank, LearnerError> {
    let ds = Dataset::open(dir)?;
    let map = ds.class_map(det.classes())?;
    let n = det.num_classes();
    let per_class = cfg.bank_per_class;
    let mut bank = BaseBank::empty(det.feature_dim(), n);
    let mut taken = vec![0usize; n];
    let mut order: Vec<usize> = (0..ds.len()).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(cfg.seed));
    let bar = if progress { ProgressBar::new(order.len() as u64) } else { ProgressBar::hidden() };
    bar.set_message("negative bank");
    for i in order {
        bar.inc(1);
        if taken.iter().all(|t| *t >= per_class) {
            break;
        }
        let s = &ds.samples[i];
        let keep: Vec<usize> = (0..s.boxes.len()).filter(|&k| map.get(s.classes[k]).is_some_and(|&c| c < n && taken[c] < per_class)).collect();
        if keep.is_empty() {
            continue;
        }
        let img = ds.load_image(s)?;
        let boxes: Vec<_> = keep.iter().map(|&k| s.boxes[k]).collect();
        for (j, f) in object_samples(det, &img, &boxes, cfg)?.into_iter().enumerate() {
            let c = map[s.classes[keep[j]]];
            if taken[c] < per_class && f.rows() > 0 {
                taken[c] += 1;
                bank.classes[c].extend(&f);
            }
        }
        bank.background.extend(&background_samples(det, &img, &s.boxes, BACKGROUND_PER_IMAGE)?);
    }
    bar.finish_and_clear();
    Ok(bank)
}

/// Folder under a base dataset where its built banks are kept, one file per input hash.
pub const BANK_CACHE_DIR: &str = ".bank-cache";
const BANK_MAGIC: &[u8; 8] = b"HRIBANK1";

/// Hash of everything a base bank is built from: the trunk, the dataset's annotations and
/// image sizes, the learner settings that cut and sample it, and the crop rule's version.
pub fn bank_key(det: &Detector, dir: &Path, cfg: &LearnerConfig) -> Result<String, LearnerError> {
    let ann = dir.join("annotations.json");
    let mut bytes = std::fs::read(&ann).map_err(|e| LearnerError::io(&ann, e))?;
    let ds = Dataset::open(dir)?;
    for s in &ds.samples {
        bytes.extend_from_slice(&std::fs::metadata(&s.file).map(|m| m.len()).unwrap_or(0).to_le_bytes());
    }
    let settings = serde_json::json!({
        "format": BANK_MAGIC.escape_ascii().to_string(), "trunk": trunk_of(det)?, "bank_per_class": cfg.bank_per_class, "seed": cfg.seed,
        "augment": cfg.augment, "crop_context": cfg.crop_context, "crop_size": cfg.crop_size, "min_crop_side": cfg.min_crop_side,
        "crop_scale": cfg.crop_scale, "background_per_image": BACKGROUND_PER_IMAGE, "cut": hri_vision::CONTEXT_CROP_VERSION,
    });
    bytes.extend_from_slice(settings.to_string().as_bytes());
    Ok(fsio::fnv_hex(&bytes))
}

fn encode_bank(b: &BaseBank) -> Vec<u8> {
    let mut out = BANK_MAGIC.to_vec();
    out.extend_from_slice(&(b.classes.len() as u32).to_le_bytes());
    for f in b.classes.iter().chain(std::iter::once(&b.background)) {
        let e = fsio::encode_features(f);
        out.extend_from_slice(&(e.len() as u64).to_le_bytes());
        out.extend_from_slice(&e);
    }
    out
}

fn decode_bank(path: &Path, bytes: &[u8]) -> Result<BaseBank, LearnerError> {
    let bad = |why: &str| LearnerError::corrupt(path, why.to_owned());
    let rest = bytes.strip_prefix(BANK_MAGIC.as_slice()).ok_or_else(|| bad("not a bank file"))?;
    let n = u32::from_le_bytes(rest.get(..4).ok_or_else(|| bad("truncated"))?.try_into().map_err(|_| bad("truncated"))?) as usize;
    let mut at = 4;
    let mut blobs = Vec::new();
    for _ in 0..=n {
        let len = u64::from_le_bytes(rest.get(at..at + 8).ok_or_else(|| bad("truncated"))?.try_into().map_err(|_| bad("truncated"))?) as usize;
        at += 8;
        let blob = rest.get(at..at.checked_add(len).ok_or_else(|| bad("size overflow"))?).ok_or_else(|| bad("truncated"))?;
        blobs.push(fsio::decode_features(path, blob)?);
        at += len;
    }
    if at != rest.len() {
        return Err(bad("trailing bytes"));
    }
    let background = blobs.pop().ok_or_else(|| bad("no background"))?;
    Ok(BaseBank { classes: blobs, background })
}

/// [`build_base_bank`], kept in `dir/.bank-cache/<bank_key>.bin` (atomic write) and read back
/// on later starts with the same inputs; a damaged or unreadable cache file is rebuilt (and a
/// dataset folder that cannot be written to only costs the rebuild next time).
pub fn load_or_build_base_bank(det: &Detector, dir: &Path, cfg: &LearnerConfig, progress: bool) -> Result<BaseBank, LearnerError> {
    let key = bank_key(det, dir, cfg)?;
    let path = dir.join(BANK_CACHE_DIR).join(format!("{key}.bin"));
    if let Ok(bytes) = std::fs::read(&path) {
        match decode_bank(&path, &bytes) {
            Ok(b) if b.classes.len() == det.num_classes() && b.background.dim == det.feature_dim() => {
                tracing::info!(file = %path.display(), "negative bank read from its cache");
                return Ok(b);
            }
            Ok(_) => tracing::warn!(file = %path.display(), "cached negative bank does not fit the checkpoint: rebuilding it"),
            Err(e) => tracing::warn!(error = %e, "cached negative bank is damaged: rebuilding it"),
        }
    }
    let bank = build_base_bank(det, dir, cfg, progress)?;
    if let Err(e) = fsio::atomic_write(&path, &encode_bank(&bank)) {
        tracing::warn!(error = %e, "cannot keep the negative bank's cache: it is built again next start");
    }
    Ok(bank)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_boxes_are_the_objects_size_apart_from_it_inside_the_image_nearest_first() {
        let object = BBox { x1: 100.0, y1: 50.0, x2: 120.0, y2: 60.0 };
        let boxes = table_boxes(&object, 200.0, 100.0, 24);
        assert_eq!(boxes.len(), 24);
        for b in &boxes {
            assert!((b.width() - 20.0).abs() < 1e-4 && (b.height() - 10.0).abs() < 1e-4, "{b:?}");
            assert!(b.x1 >= 0.0 && b.y1 >= 0.0 && b.x2 <= 200.0 && b.y2 <= 100.0, "{b:?}");
            assert_eq!(b.iou(&object), 0.0, "{b:?}");
        }
        // The eight neighbours come first.
        assert!(boxes[..8].iter().all(|b| (b.x1 - 100.0).abs() <= 20.0 && (b.y1 - 50.0).abs() <= 10.0), "{boxes:?}");
        assert!(table_boxes(&BBox { x1: 0.0, y1: 0.0, x2: 200.0, y2: 100.0 }, 200.0, 100.0, 24).is_empty(), "no room");
        assert!(table_boxes(&object, 200.0, 100.0, 0).is_empty());
    }

    #[test]
    fn a_bank_file_round_trips_and_damage_is_refused() {
        let mut a = Features::new(2);
        a.push(&[1.0, 2.0]);
        let bank = BaseBank { classes: vec![a.clone(), Features::new(2)], background: a };
        let bytes = encode_bank(&bank);
        let p = Path::new("bank.bin");
        let back = decode_bank(p, &bytes).expect("decodes");
        assert_eq!((back.classes, back.background), (bank.classes.clone(), bank.background.clone()));
        assert!(decode_bank(p, &bytes[..bytes.len() - 1]).is_err(), "truncated");
        let mut flipped = bytes.clone();
        let last = flipped.len() - 9;
        flipped[last] ^= 1;
        assert!(decode_bank(p, &flipped).is_err(), "checksum");
        assert!(decode_bank(p, b"HRIBANK1").is_err());
    }

    #[test]
    fn the_held_out_split_keeps_each_object_whole_and_holds_out_every_fourth() {
        let mut f = Features::new(1);
        for i in 0..26 {
            f.push(&[i as f32]);
        }
        let (train, calib) = split_held_out(&f, 3);
        let held: Vec<f32> = (0..calib.rows()).map(|i| calib.row(i)[0]).collect();
        assert_eq!(held, vec![9.0, 10.0, 11.0, 21.0, 22.0, 23.0], "objects 3 and 7 of 3 rows each");
        assert_eq!(train.rows() + calib.rows(), 26);
        let (t1, c1) = split_held_out(&f, 0);
        assert_eq!((t1.rows(), c1.rows()), (20, 6), "group 0 counts as single rows");
    }
}
