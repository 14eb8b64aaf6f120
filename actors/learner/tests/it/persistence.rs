//! Teaching through the core learner with its data directory: new columns, corrections,
//! restarts after a stop at every write step, corrupt files falling back to the last good
//! version.

use crate::common;

use common::*;
use hri_learner::{Learner, LearnerError, Plan};
use hri_protocol::LearnPhase;

#[test]
fn teaching_appends_a_row_and_leaves_every_other_weight_bit_identical() -> Result<(), LearnerError> {
    let dir = tempfile::tempdir().map_err(|e| LearnerError::io("tmp", e))?;
    let (mut l, _) = Learner::open(config(dir.path()))?;
    let before = l.model().head.clone();
    assert_eq!(l.model_update().version, 1);
    let mut phases = Vec::new();
    let out = l.teach("", &teach(10, "multimeter", [220, 220, 20], 8), &mut |p| phases.push(p))?;
    assert_eq!(out.plan, Plan::NewClass);
    assert_eq!(out.update.version, 2);
    assert_eq!(out.update.classes.last().map(|c| c.name.as_str()), Some("multimeter"));
    let after = &l.model().head;
    assert_eq!(after.rows, before.rows + 1);
    assert_eq!(bits(&after.weight[..before.weight.len()]), bits(&before.weight));
    assert_eq!(bits(&after.bias[..before.rows]), bits(&before.bias));
    assert!(matches!(phases.first(), Some(LearnPhase::Extracting)));
    assert!(phases.iter().any(|p| matches!(p, LearnPhase::Training { .. })));
    assert_eq!(out.update.trunk, l.trunk());

    // A correction refines the existing row only.
    let mut req = teach(11, "multimeter", [210, 210, 40], 6);
    req.correction_of = Some("cup".into());
    let before = l.model().head.clone();
    let out = l.teach("", &req, &mut |_| {})?;
    assert_eq!(out.plan, Plan::Refine { row: 4 });
    let after = &l.model().head;
    assert_eq!(after.rows, before.rows);
    assert_eq!(bits(&after.weight[..3 * after.cols + after.cols]), bits(&before.weight[..4 * before.cols]));
    assert_ne!(after.row(4), before.row(4));
    assert_eq!(l.model().positives[3].rows(), 14 * l.config().augment.copies(), "8 + 6 crops, each augmented");
    Ok(())
}

#[test]
fn bad_requests_are_rejected_and_change_nothing() -> Result<(), LearnerError> {
    let dir = tempfile::tempdir().map_err(|e| LearnerError::io("tmp", e))?;
    let (mut l, _) = Learner::open(config(dir.path()))?;
    let v = l.model().version;
    let mut cases = vec![teach(1, "multimeter", [1, 2, 3], 2), teach(2, "background", [1, 2, 3], 8), teach(3, "Bad Label", [1, 2, 3], 8)];
    let mut tiny = teach(4, "pliers", [1, 2, 3], 8);
    tiny.crops[3] = crop([1, 2, 3], 4, 0);
    cases.push(tiny);
    let mut wrong = teach(5, "pliers", [1, 2, 3], 8);
    wrong.crops[0].rgb.pop();
    cases.push(wrong);
    let mut unknown = teach(6, "pliers", [1, 2, 3], 8);
    unknown.correction_of = Some("unicorn".into());
    cases.push(unknown);
    for req in cases {
        let r = l.teach("", &req, &mut |_| {});
        assert!(matches!(r, Err(LearnerError::Rejected(_))), "request {} gave {r:?}", req.request_id);
    }
    assert_eq!(l.model().version, v);
    Ok(())
}

/// Writes of one teach of six crops without a scene: four thumbnails, positives, head, registry.
const TEACH_WRITES: usize = hri_learner::learner::LESSON_THUMBNAILS + 3;

#[test]
fn a_stop_after_any_write_step_restarts_with_a_complete_version() -> Result<(), LearnerError> {
    let seed_dir = tempfile::tempdir().map_err(|e| LearnerError::io("tmp", e))?;
    {
        let (mut l, _) = Learner::open(config(seed_dir.path()))?;
        l.teach("", &teach(1, "multimeter", [220, 220, 20], 6), &mut |_| {})?;
    }
    for k in 0..=TEACH_WRITES {
        let (dir, mut l) = copy_stopping_after(seed_dir.path(), k)?;
        let v = l.model().version;
        let r = l.teach("", &teach(2, "pliers", [20, 220, 220], 6), &mut |_| {});
        assert_eq!(r.is_ok(), k >= TEACH_WRITES, "stop after {k} writes");
        drop(l);
        let (l, report) = Learner::open(config(dir.path()))?;
        assert!(report.skipped.is_empty(), "{:?}", report.skipped);
        let names: Vec<&str> = l.model().classes.iter().map(|c| c.name.as_str()).collect();
        assert!(names.contains(&"multimeter"), "class learned before survives (stop after {k})");
        if k >= TEACH_WRITES {
            assert_eq!(l.model().version, v + 1);
            assert!(names.contains(&"pliers"));
        } else {
            assert_eq!(l.model().version, v, "stop after {k} writes keeps the previous version");
            assert!(!names.contains(&"pliers"));
            assert!(!l.is_completed("", 2), "the interrupted request is not marked done");
        }
    }
    Ok(())
}

#[test]
fn corrupt_files_fall_back_to_the_previous_good_version() -> Result<(), LearnerError> {
    let dir = tempfile::tempdir().map_err(|e| LearnerError::io("tmp", e))?;
    let (mut l, _) = Learner::open(config(dir.path()))?;
    l.teach("", &teach(1, "multimeter", [220, 220, 20], 6), &mut |_| {})?;
    l.teach("", &teach(2, "pliers", [20, 220, 220], 6), &mut |_| {})?;
    let v = l.model().version;
    drop(l);
    // Truncated registry of the newest version.
    let newest = dir.path().join(hri_learner::store::registry_name(v));
    let text = std::fs::read(&newest).map_err(|e| LearnerError::io(&newest, e))?;
    std::fs::write(&newest, &text[..text.len() / 2]).map_err(|e| LearnerError::io(&newest, e))?;
    let (l, report) = Learner::open(config(dir.path()))?;
    assert_eq!(report.skipped.len(), 1);
    assert!(report.skipped[0].1.contains("not a registry"), "{}", report.skipped[0].1);
    let names: Vec<&str> = l.model().classes.iter().map(|c| c.name.as_str()).collect();
    assert!(names.contains(&"multimeter") && !names.contains(&"pliers"));
    assert!(l.model().version > v, "versions only go forward after a fallback");
    let v2 = l.model().version;
    drop(l);

    // A damaged feature file named by the newest registry.
    let reg: hri_learner::store::Registry = serde_json::from_slice(
        &std::fs::read(dir.path().join(hri_learner::store::registry_name(v2))).map_err(|e| LearnerError::io("reg", e))?,
    )
    .map_err(|e| LearnerError::json("reg", e))?;
    let f = reg.classes.iter().find_map(|c| c.positives.clone()).ok_or_else(|| LearnerError::Config("no positives".into()))?;
    let p = dir.path().join(&f.file);
    let mut b = std::fs::read(&p).map_err(|e| LearnerError::io(&p, e))?;
    b[30] ^= 0xff;
    std::fs::write(&p, b).map_err(|e| LearnerError::io(&p, e))?;
    let (l, report) = Learner::open(config(dir.path()))?;
    assert!(report.skipped.is_empty(), "a damaged positives file costs that file only: {:?}", report.skipped);
    assert_eq!(report.damaged.len(), 1, "{:?}", report.damaged);
    assert_eq!(report.damaged[0].0, std::path::PathBuf::from(&f.file), "named");
    assert!(report.damaged[0].1.contains("checksum"), "{}", report.damaged[0].1);
    assert!(l.model().classes.iter().any(|c| c.name == "multimeter"), "the class keeps its head row");
    assert!(p.exists(), "the damaged file is kept, not pruned");
    Ok(())
}

/// Names of the classes of the model.
/// A data directory that keeps one version, with the multimeter and the pliers taught; its
/// config and newest version.
fn two_lessons_keeping_one_version() -> Result<(tempfile::TempDir, hri_learner::LearnerConfig, u64), LearnerError> {
    let dir = tempfile::tempdir().map_err(|e| LearnerError::io("tmp", e))?;
    let mut cfg = config(dir.path());
    cfg.keep_versions = 1;
    let (mut l, _) = Learner::open(cfg.clone())?;
    l.teach("", &teach(1, "multimeter", [220, 220, 20], 6), &mut |_| {})?;
    l.teach("", &teach(2, "pliers", [20, 220, 220], 6), &mut |_| {})?;
    Ok((dir, cfg, l.model().version))
}

#[test]
fn a_damaged_bank_is_rebuilt_without_losing_a_taught_class_and_nothing_is_pruned() -> Result<(), LearnerError> {
    let (dir, cfg, v) = two_lessons_keeping_one_version()?;
    let bank: Vec<_> = std::fs::read_dir(dir.path().join("bank")).map_err(|e| LearnerError::io("bank", e))?.flatten().map(|e| e.path()).collect();
    let background = bank.iter().find(|p| p.to_string_lossy().contains("background")).cloned();
    let Some(background) = background else { return Err(LearnerError::Config(format!("no background file in {bank:?}"))) };
    // Four bytes flipped in the bank every registry shares (all three were rejected).
    let mut b = std::fs::read(&background).map_err(|e| LearnerError::io(&background, e))?;
    for i in [40, 41, 42, 43] {
        b[i] ^= 0x5a;
    }
    std::fs::write(&background, b).map_err(|e| LearnerError::io(&background, e))?;
    let (l, report) = Learner::open(cfg.clone())?;
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    assert!(report.damaged.iter().any(|(p, _)| p.to_string_lossy().contains("background")), "{:?}", report.damaged);
    let n = names(&l);
    assert!(n.contains(&"multimeter".into()) && n.contains(&"pliers".into()), "both taught classes kept: {n:?}");
    assert!(l.model().version > v, "the rebuilt bank is a new version");
    assert!(l.model().background.rows() > 0, "the bank is rebuilt");
    assert!(dir.path().join(hri_learner::store::registry_name(v)).exists(), "version {v} is not pruned (keep_versions 1)");
    assert!(background.exists(), "the damaged file is kept for a person to look at");
    drop(l);
    // The next start is clean again and has everything.
    let (l, report) = Learner::open(cfg)?;
    assert!(report.skipped.is_empty() && report.damaged.is_empty(), "{report:?}");
    assert!(names(&l).contains(&"pliers".into()));
    Ok(())
}

#[test]
fn a_damaged_registry_or_head_falls_back_and_holds_pruning() -> Result<(), LearnerError> {
    let (dir, cfg, v) = two_lessons_keeping_one_version()?;
    let reg_path = dir.path().join(hri_learner::store::registry_name(v));
    // A class renamed in place: the registry still parses, its own checksum catches it.
    let text = std::fs::read_to_string(&reg_path).map_err(|e| LearnerError::io(&reg_path, e))?;
    let changed = text.replacen("\"pliers\"", "\"plierz\"", 1);
    assert_ne!(changed, text);
    std::fs::write(&reg_path, changed).map_err(|e| LearnerError::io(&reg_path, e))?;
    let (mut l, report) = Learner::open(cfg.clone())?;
    assert!(report.skipped.iter().any(|(_, why)| why.contains("registry's own")), "{:?}", report.skipped);
    assert!(!names(&l).contains(&"pliers".into()), "the last good version serves");
    // Teaching after the fallback prunes nothing: the damaged version stays for a person.
    l.teach("", &teach(3, "glue gun", [220, 20, 220], 6), &mut |_| {})?;
    assert!(reg_path.exists(), "version {v} was pruned while it failed to load");
    drop(l);
    // A truncated head file of the newest version: the previous version serves, nothing pruned.
    let (l, _) = Learner::open(cfg.clone())?;
    let newest = l.model().version;
    drop(l);
    let head = dir.path().join(format!("heads/head-v{newest:010}.bin"));
    let b = std::fs::read(&head).map_err(|e| LearnerError::io(&head, e))?;
    std::fs::write(&head, &b[..b.len() / 2]).map_err(|e| LearnerError::io(&head, e))?;
    let (l, report) = Learner::open(cfg)?;
    assert!(report.skipped.iter().any(|(p, _)| p.ends_with(hri_learner::store::registry_name(newest))), "{:?}", report.skipped);
    assert!(l.model().version > newest);
    assert!(head.exists() && reg_path.exists(), "nothing pruned");
    Ok(())
}

#[test]
fn a_scene_with_the_request_keeps_the_new_column_off_everything_else_in_it() -> Result<(), LearnerError> {
    let dir = tempfile::tempdir().map_err(|e| LearnerError::io("tmp", e))?;
    // Without the bank's calibration, so that only the scene keeps the column off.
    let mut cfg = config(dir.path());
    cfg.max_false_positive_rate = None;
    let (mut l, _) = Learner::open(cfg)?;
    // The fixed camera's view: the taught object (orange), a look-alike and another object;
    // the column must stay off both, however alike.
    let mut img = hri_models::RgbImage::filled(64, 64, [120, 120, 120]);
    img.fill_rect(4, 4, 24, 24, [250, 140, 20]);
    img.fill_rect(34, 6, 60, 30, [250, 140, 20]);
    img.fill_rect(8, 36, 40, 60, [20, 160, 40]);
    let object = hri_protocol::BBox::from_xywh(4.0, 4.0, 20.0, 20.0);
    let scene = hri_protocol::ImageCrop { width: 64, height: 64, rgb: img.data.clone(), frame_id: 1, bbox: hri_protocol::BBox::from_xywh(0.0, 0.0, 64.0, 64.0), object: Some(object) };
    let mut req = teach(1, "multimeter", [250, 140, 20], 6);
    req.scene = Some(scene);
    // The detector's depth-segment box on the look-alike: scored at inference, so a negative.
    let look_alike = hri_protocol::BBox::from_xywh(34.0, 6.0, 26.0, 24.0);
    req.scene_proposals = vec![look_alike, object, hri_protocol::BBox::from_xywh(50.0, 50.0, 2.0, 2.0)];
    let out = l.teach("", &req, &mut |_| {})?;
    let head = &l.model().head;
    let (pos, neg) = hri_learner::learner::scene_samples(l.detector(), &img, &object, &req.scene_proposals, hri_learner::learner::SCENE_NEGATIVES)?;
    let (pos0, neg0) = hri_learner::learner::scene_samples(l.detector(), &img, &object, &[], hri_learner::learner::SCENE_NEGATIVES)?;
    assert_eq!((pos.rows(), neg.rows()), (pos0.rows() + 1, neg0.rows() + 1), "the box on the object is a positive, the look-alike's a negative, the sliver neither");
    let f = hri_learner::learner::scene_samples(l.detector(), &img, &look_alike, &[], 0)?.0;
    assert!(hri_learner::head::margin(head, out.row, f.row(0)) <= 0.0, "the new column wins on the look-alike's depth box");
    assert!((1..=1 + hri_learner::learner::SCENE_POSITIVES).contains(&pos.rows()), "{} in-frame positives", pos.rows());
    assert!(neg.rows() > 0, "the tiny detector proposes boxes away from the object");
    for i in 0..neg.rows() {
        assert!(hri_learner::head::margin(head, out.row, neg.row(i)) <= 0.0, "the new column wins on scene proposal {i}");
    }
    // The report says whether the column wins on the object as the fixed camera sees it (its
    // middle in-frame positive), after the round against the scene objects it won on if any.
    let mut ms = hri_learner::head::margins(head, out.row, &pos);
    ms.sort_by(|a, b| b.total_cmp(a));
    let middle = ms[ms.len().div_ceil(2) - 1];
    assert_eq!(out.report.scene_won, Some(middle > 0.0), "middle margin {middle}");
    // The in-frame positives were taught with the crops: one copy per augmentation of a crop.
    let copies = l.config().augment.copies();
    assert_eq!(l.model().positives[out.row - 1].rows(), 6 * copies + pos.rows() * copies);
    Ok(())
}

#[test]
fn the_base_bank_is_built_once_then_read_from_its_cache() -> Result<(), LearnerError> {
    use hri_learner::learner::{bank_key, load_or_build_base_bank, BANK_CACHE_DIR};
    let dir = tempfile::tempdir().expect("dir");
    let ds = dir.path().join("base");
    copy_dir(&fixture().dataset, &ds);
    let cfg = config(&dir.path().join("data"));
    let det = hri_models::Detector::load(&cfg.checkpoint, tch::Device::Cpu)?;
    let built = load_or_build_base_bank(&det, &ds, &cfg, false)?;
    let file = ds.join(BANK_CACHE_DIR).join(format!("{}.bin", bank_key(&det, &ds, &cfg)?));
    assert!(file.exists(), "the bank is kept at {}", file.display());
    let stamp = std::fs::metadata(&file).expect("meta").modified().expect("mtime");
    let again = load_or_build_base_bank(&det, &ds, &cfg, false)?;
    assert_eq!((&again.classes, &again.background), (&built.classes, &built.background));
    assert_eq!(std::fs::metadata(&file).expect("meta").modified().expect("mtime"), stamp, "read, not rewritten");
    // Other inputs, another key.
    let other = hri_learner::LearnerConfig { bank_per_class: 2, ..cfg.clone() };
    assert_ne!(bank_key(&det, &ds, &other)?, bank_key(&det, &ds, &cfg)?);
    // A damaged cache is rebuilt, to the same bank.
    std::fs::write(&file, b"HRIBANK1 damaged").expect("write");
    let rebuilt = load_or_build_base_bank(&det, &ds, &cfg, false)?;
    assert_eq!((&rebuilt.classes, &rebuilt.background), (&built.classes, &built.background));
    assert_ne!(std::fs::read(&file).expect("read"), b"HRIBANK1 damaged", "rewritten");
    Ok(())
}
