//! Training lowers the loss; checkpoints round-trip; corrupt checkpoints give clear errors;
//! the detector API works end to end on a tiny network.

mod common;

use hri_models::boxes::BBox;
use hri_models::checkpoint::{self, sidecar_path};
use hri_models::dataset::{write_annotations, write_png, Dataset};
use hri_models::train::{self, TrainOptions};
use hri_models::{Detector, DetectorNet, ModelError, RgbImage};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::Device;

fn quick(steps: usize) -> TrainOptions {
    TrainOptions { steps, lr: 1e-3, seed: 5, val_every: 0, flip: true, progress: false, window: 10, ..TrainOptions::default() }
}

#[test]
fn a_short_training_run_lowers_the_loss() -> Result<(), ModelError> {
    tch::manual_seed(11);
    let mut net = DetectorNet::new(&common::tiny_config(), 2, Device::Cpu)?;
    let data = common::prepared_squares(12, 1);
    let val = common::prepared_squares(3, 2);
    let mut validations = 0;
    let r = train::train(&mut net, &common::two_classes(), &data, &val, &quick(80), |_, step, rep| {
        validations += 1;
        assert_eq!(step, 80);
        assert_eq!(rep.images, 3);
        Ok(())
    })?;
    assert_eq!(validations, 1);
    assert!(r.last.total < 0.8 * r.first.total, "loss {:.4} -> {:.4}", r.first.total, r.last.total);
    assert!(r.last.objectness1 < r.first.objectness1);
    assert!(r.validation.is_some());
    Ok(())
}

fn trained_detector(dir: &std::path::Path) -> Result<(Detector, std::path::PathBuf), ModelError> {
    tch::manual_seed(12);
    let mut net = DetectorNet::new(&common::tiny_config(), 2, Device::Cpu)?;
    train::train(&mut net, &common::two_classes(), &common::prepared_squares(6, 3), &[], &quick(10), |_, _, _| Ok(()))?;
    let path = dir.join("tiny.safetensors");
    checkpoint::save(&net, &common::two_classes(), "abc", 10, serde_json::json!({"note": "test"}), &path)?;
    Ok((Detector::from_net(net, common::two_classes())?, path))
}

#[test]
fn checkpoint_round_trip_gives_identical_outputs() -> Result<(), ModelError> {
    let dir = tempfile::tempdir().map_err(|e| ModelError::Io { path: "tmp".into(), source: e })?;
    let (det, path) = trained_detector(dir.path())?;
    let loaded = Detector::load(&path, Device::Cpu)?;
    let sc = loaded.sidecar().expect("sidecar");
    assert_eq!((sc.dataset_hash.as_str(), sc.steps), ("abc", 10));
    assert_eq!(loaded.classes(), det.classes());
    assert_eq!(loaded.head()?, det.head()?);
    let (img, _, _) = common::square_image(&mut ChaCha8Rng::seed_from_u64(9));
    let boxes = [BBox::new(2.0, 3.0, 30.0, 40.0), BBox::new(10.0, 10.0, 20.0, 20.0)];
    let a = det.features(&img, &boxes)?;
    let b = loaded.features(&img, &boxes)?;
    assert_eq!(a.size(), vec![2, det.feature_dim() as i64]);
    assert_eq!(f64::try_from((a - b).abs().max()).unwrap_or(f64::NAN), 0.0);
    let (ra, _, _) = det.raw(&img)?;
    let (rb, _, _) = loaded.raw(&img)?;
    assert_eq!(ra.boxes, rb.boxes);
    assert_eq!(ra.probs, rb.probs);
    Ok(())
}

#[test]
fn corrupt_checkpoints_give_clear_errors() -> Result<(), ModelError> {
    let dir = tempfile::tempdir().map_err(|e| ModelError::Io { path: "tmp".into(), source: e })?;
    let (_, path) = trained_detector(dir.path())?;
    let bytes = std::fs::read(&path).map_err(|e| ModelError::Io { path: path.clone(), source: e })?;
    let write = |b: &[u8]| std::fs::write(&path, b).map_err(|e| ModelError::Io { path: path.clone(), source: e });

    // One flipped byte in the tensor data: the fingerprint catches it.
    let mut flipped = bytes.clone();
    let last = flipped.len() - 1;
    flipped[last] ^= 0xff;
    write(&flipped)?;
    let e = Detector::load(&path, Device::Cpu).expect_err("flipped byte");
    assert!(matches!(e, ModelError::Checkpoint { .. }) && e.to_string().contains("fingerprint"), "{e}");

    // Truncated file whose sidecar fingerprint was updated: safetensors itself rejects it.
    let truncated = &bytes[..bytes.len() / 2];
    write(truncated)?;
    let mut sc = checkpoint::read_sidecar(&path)?;
    let mut h = checkpoint::Fnv64::default();
    h.update(truncated);
    sc.weights_fnv1a64 = h.hex();
    let sp = sidecar_path(&path);
    std::fs::write(&sp, serde_json::to_string(&sc).unwrap_or_default()).map_err(|e| ModelError::Io { path: sp.clone(), source: e })?;
    let e = Detector::load(&path, Device::Cpu).expect_err("truncated");
    assert!(e.to_string().contains("not a valid safetensors file"), "{e}");

    // Sidecar that is not JSON, and a missing sidecar.
    std::fs::write(&sp, b"{ not json").map_err(|e| ModelError::Io { path: sp.clone(), source: e })?;
    assert!(matches!(Detector::load(&path, Device::Cpu), Err(ModelError::Json { .. })));
    std::fs::remove_file(&sp).map_err(|e| ModelError::Io { path: sp.clone(), source: e })?;
    assert!(matches!(Detector::load(&path, Device::Cpu), Err(ModelError::Io { .. })));
    Ok(())
}

#[test]
fn detector_api_rejects_bad_input_and_swaps_heads() -> Result<(), ModelError> {
    let dir = tempfile::tempdir().map_err(|e| ModelError::Io { path: "tmp".into(), source: e })?;
    let (mut det, _) = trained_detector(dir.path())?;
    let bad = RgbImage { width: 4, height: 4, data: vec![0; 5] };
    assert!(matches!(det.detect(&bad), Err(ModelError::InvalidImage(_))));
    let img = RgbImage::filled(80, 50, [100, 100, 100]);
    assert!(matches!(det.features(&img, &[BBox::new(5.0, 5.0, f32::NAN, 9.0)]), Err(ModelError::InvalidBox(_))));
    // Any image size works: it is resized to the network input and boxes scaled back.
    let mut opts = det.options();
    opts.score_threshold = 0.0;
    det.set_options(opts);
    for d in det.detect(&img)? {
        assert!(d.bbox.x2 <= 80.0 + 1e-3 && d.bbox.y2 <= 50.0 + 1e-3 && d.class < 2);
    }
    let mut head = det.head()?;
    head.append_class(&vec![0.0; det.feature_dim()], -5.0)?;
    let mut classes = det.classes().to_vec();
    assert!(det.set_head(&head, classes.clone()).is_err(), "rows and classes must agree");
    classes.push(hri_models::ClassEntry { id: 99, name: "multimeter".into() });
    det.set_head(&head, classes)?;
    assert_eq!(det.num_classes(), 3);
    let p = det.classify(&img, &[BBox::new(0.0, 0.0, 40.0, 40.0)])?;
    assert_eq!(p.size(), vec![1, 4]);
    Ok(())
}

#[test]
fn coco_dataset_trains_and_evaluates_through_the_cli() -> Result<(), ModelError> {
    let dir = tempfile::tempdir().map_err(|e| ModelError::Io { path: "tmp".into(), source: e })?;
    let root = dir.path();
    std::fs::create_dir_all(root.join("images")).map_err(|e| ModelError::Io { path: root.into(), source: e })?;
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut entries = Vec::new();
    let names: Vec<String> = (1..=6).map(|i| format!("{i:06}.png")).collect();
    for (i, name) in names.iter().enumerate() {
        let (img, boxes, classes) = common::square_image(&mut rng);
        write_png(&root.join("images").join(name), &img)?;
        entries.push((i as u64 + 1, name.as_str(), 64, 64, boxes.into_iter().zip(classes).collect::<Vec<_>>()));
    }
    let mut classes = common::two_classes();
    classes.push(hri_models::ClassEntry { id: 7, name: "never_annotated".into() });
    write_annotations(root, &classes, &entries)?;
    let ds = Dataset::open(root)?;
    assert_eq!((ds.len(), ds.classes.len(), ds.annotated_classes().len()), (6, 3, 2));

    let out = root.join("w.safetensors");
    let job = train::TrainJob {
        dataset: root.to_path_buf(),
        config: common::tiny_config(),
        out: out.clone(),
        options: quick(6),
        val_images: 2,
        vgg_weights: None,
        resume: None,
        init: None,
        extra_datasets: vec![],
        oversample_names: vec!["blue_block".into()],
        train_only: vec![],
    };
    let r = train::run_job(&job)?;
    assert!(r.validation.is_some());

    // Resumed with --train-only recognition.cls: the class layer moves, nothing else does.
    let head_only = root.join("head-only.safetensors");
    let job2 = train::TrainJob { out: head_only.clone(), resume: Some(out.clone()), train_only: vec!["recognition.cls".into()], ..job.clone() };
    train::run_job(&job2)?;
    let before: std::collections::HashMap<String, tch::Tensor> = tch::Tensor::read_safetensors(&out)?.into_iter().collect();
    let after = tch::Tensor::read_safetensors(&head_only)?;
    assert_eq!(before.len(), after.len());
    let mut moved = Vec::new();
    for (name, t) in &after {
        if !before[name].equal(t) {
            moved.push(name.clone());
        }
    }
    moved.sort();
    assert_eq!(moved, ["recognition.cls.bias", "recognition.cls.weight"]);
    let bad = train::TrainJob { train_only: vec!["nothing.like.this".into()], ..job2.clone() };
    assert!(train::run_job(&bad).is_err(), "a prefix matching no variable is refused");
    let sc = checkpoint::read_sidecar(&out)?;
    assert_eq!(sc.classes.len(), 2);
    assert_eq!(sc.dataset_hash.len(), 16);
    let rep = hri_models::cli::run_eval(hri_models::cli::EvalDetectArgs {
        weights: out,
        dataset: root.to_path_buf(),
        out: root.join("eval"),
        threads: 1,
        limit: 0,
        score_threshold: Some(0.1),
        per_class: false,
    })?;
    assert_eq!(rep.images, 6);
    assert!(root.join("eval/detections_coco.json").is_file() && root.join("eval/eval_report.json").is_file());
    let text = std::fs::read_to_string(root.join("eval/detections_coco.json")).map_err(|e| ModelError::Io { path: root.into(), source: e })?;
    let v: Vec<hri_coco::DetectionResult> = serde_json::from_str(&text).map_err(|e| ModelError::Json { path: root.into(), source: e })?;
    assert!(v.iter().all(|d| d.category_id == 1 || d.category_id == 2));
    // A malformed annotation file is a typed error.
    std::fs::write(root.join("annotations.json"), b"{\"images\": 3}").map_err(|e| ModelError::Io { path: root.into(), source: e })?;
    assert!(matches!(Dataset::open(root), Err(ModelError::Coco(hri_coco::CocoError::Invalid { .. }))));
    Ok(())
}

#[test]
fn nearest_anchor_shapes_match_in_log_space() {
    let old = [(16.0, 16.0), (32.0, 16.0), (64.0, 64.0)];
    let new = [(16.0, 16.0), (40.0, 15.0), (70.0, 60.0), (8.0, 8.0)];
    assert_eq!(checkpoint::nearest_shapes(&old, &new), vec![0, 1, 2, 0]);
}

#[test]
fn init_from_a_checkpoint_with_a_new_anchor_set_keeps_its_proposals() -> Result<(), ModelError> {
    let dir = tempfile::tempdir().map_err(|e| ModelError::Io { path: "tmp".into(), source: e })?;
    let (det, path) = trained_detector(dir.path())?;
    let mut cfg = common::tiny_config();
    cfg.pre_nms = 1000;
    cfg.anchor_sizes = vec![16.0, 24.0, 32.0];
    cfg.anchor_aspects = vec![0.25, 1.0, 4.0];
    let mut net = DetectorNet::new(&cfg, 2, Device::Cpu)?;
    let moved = checkpoint::init_from(&mut net, &path)?;
    assert_eq!(moved.len(), 9, "every shape changes index or size: {moved:?}");
    // The old network with every anchor decoded, for a like-for-like comparison.
    let mut old_cfg = det.net().cfg.clone();
    old_cfg.pre_nms = 1000;
    let mut old = DetectorNet::new(&old_cfg, 2, Device::Cpu)?;
    checkpoint::init_from(&mut old, &path)?;
    let (img, _, _) = common::square_image(&mut ChaCha8Rng::seed_from_u64(4));
    let x = hri_models::image::normalize(&img.to_tensor_u8()?, Device::Cpu)?;
    let (a, b) = (old.infer(&x)?, net.infer(&x)?);
    assert!(!a.proposals.is_empty());
    let key = |v: &BBox| (v.x1 * 1e3).round() as i64;
    let (mut pa, mut pb) = (a.proposals.clone(), b.proposals.clone());
    pa.sort_by_key(key);
    pb.sort_by_key(key);
    assert_eq!(pa.len(), pb.len());
    for (p, q) in pa.iter().zip(&pb) {
        assert!(p.iou(q) > 0.999, "{p:?} vs {q:?}");
    }
    // A checkpoint for another class count is refused.
    let mut wrong = DetectorNet::new(&cfg, 3, Device::Cpu)?;
    assert!(matches!(checkpoint::init_from(&mut wrong, &path), Err(ModelError::Checkpoint { .. })));
    Ok(())
}

#[test]
fn a_descriptor_appended_to_a_trained_head_leaves_base_scores_unchanged() -> Result<(), ModelError> {
    let dir = tempfile::tempdir().map_err(|e| ModelError::Io { path: "tmp".into(), source: e })?;
    let (_, path) = trained_detector(dir.path())?;
    let plain = Detector::load(&path, Device::Cpu)?;
    let d = hri_models::DescriptorConfig { source: hri_models::DescriptorSource::Sampling, pool: 2, scale: 10.0 };
    let desc = Detector::load_with_descriptor(&path, Device::Cpu, Some(d))?;
    let cfg = common::tiny_config();
    let extra = (cfg.reduce_channels.unwrap_or(0) * 4) as usize;
    assert_eq!(desc.feature_dim(), plain.feature_dim() + extra);
    // The base rows are zero on the descriptor, so every probability is the plain head's.
    let head = desc.head()?;
    for r in 0..head.rows {
        assert!(head.row(r).is_some_and(|w| w[plain.feature_dim()..].iter().all(|v| *v == 0.0)), "row {r}");
    }
    let (img, _, _) = common::square_image(&mut ChaCha8Rng::seed_from_u64(9));
    let (ra, _, _) = plain.raw(&img)?;
    let (rb, _, _) = desc.raw(&img)?;
    assert_eq!(ra.boxes, rb.boxes);
    let worst = ra.probs.iter().zip(&rb.probs).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "probabilities moved by {worst}");
    // The descriptor part of a feature row has the configured norm.
    let f = Vec::<f32>::try_from(desc.features(&img, &[BBox::new(2.0, 3.0, 30.0, 40.0)])?.reshape([-1])).unwrap_or_default();
    let norm = f[plain.feature_dim()..].iter().map(|v| v * v).sum::<f32>().sqrt();
    assert!((norm - 10.0).abs() < 1e-3, "descriptor norm {norm}");
    // The class head is trained for this descriptor: its trunk id says so.
    assert_ne!(desc.trunk_id(), plain.trunk_id());
    assert!(desc.trunk_id().is_some_and(|t| t.chars().all(|c| c.is_ascii_alphanumeric())));
    // A descriptor larger than the grid is refused.
    let bad = hri_models::DescriptorConfig { pool: cfg.grid + 1, ..d };
    assert!(Detector::load_with_descriptor(&path, Device::Cpu, Some(bad)).is_err());
    Ok(())
}

#[test]
fn a_checkpoint_widened_with_the_stride8_and_stride4_branches_starts_from_its_outputs_and_learns_them() -> Result<(), ModelError> {
    let dir = tempfile::tempdir().map_err(|e| ModelError::Io { path: "tmp".into(), source: e })?;
    let (det, path) = trained_detector(dir.path())?;
    let mut cfg = common::tiny_config();
    cfg.fine_channels = Some(4);
    cfg.finest_channels = Some(2);
    let mut net = DetectorNet::new(&cfg, 2, Device::Cpu)?;
    checkpoint::init_from(&mut net, &path)?;
    let (img, _, _) = common::square_image(&mut ChaCha8Rng::seed_from_u64(9));
    let x = hri_models::image::normalize(&img.to_tensor_u8()?, Device::Cpu)?;
    let (a, b) = (det.net().infer(&x)?, net.infer(&x)?);
    assert_eq!(a.proposals, b.proposals);
    let worst = a.probs.iter().zip(&b.probs).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "probabilities moved by {worst}");
    // fc6 reads the stride-16 samples, then the stride-8 and stride-4 ones: these start at zero.
    let coarse = cfg.reduce_channels.unwrap_or(0) * cfg.grid * cfg.grid;
    let fc6 = |n: &DetectorNet| n.vs.variables().get("recognition.fc6.weight").map(|w| w.narrow(1, coarse, 6 * cfg.grid * cfg.grid).abs().sum(tch::Kind::Float).double_value(&[]));
    assert_eq!(fc6(&net), Some(0.0));
    train::train(&mut net, &common::two_classes(), &common::prepared_squares(6, 3), &[], &quick(5), |_, _, _| Ok(()))?;
    assert!(fc6(&net).is_some_and(|s| s > 0.0), "the stride-8 and -4 columns did not learn");
    // The widened network saves and loads like any other.
    let wide = dir.path().join("wide.safetensors");
    checkpoint::save(&net, &common::two_classes(), "abc", 5, serde_json::json!({}), &wide)?;
    let loaded = Detector::load(&wide, Device::Cpu)?;
    assert_eq!((loaded.net().cfg.fine_channels, loaded.net().cfg.finest_channels), (Some(4), Some(2)));
    let boxes = [BBox::new(2.0, 3.0, 30.0, 40.0)];
    let f = Detector::from_net(net, common::two_classes())?.features(&img, &boxes)?;
    assert!(f.allclose(&loaded.features(&img, &boxes)?, 1e-6, 1e-6, false));
    Ok(())
}
