//! Depth-segment proposals on the fixed camera's frames (tiny random model, rendered scenes):
//! a flat object the model has no box for is reported as an `unknown object` with a centroid,
//! the arm and a person over the table are not, and a taught flat object is boxed through the
//! blob's proposal.

use crate::common;

use common::*;
use hri_detector::engine::{unknown_objects, UNKNOWN_LABEL_ID};
use hri_detector::{DepthProposals, DetectorConfig, Engine};
use hri_protocol::{BBox, CameraFrame, CameraId, ClassInfo, HeadWeights, ModelUpdate, Validate, UNKNOWN_OBJECT};
use hri_sim::Renderer;
use hri_vision::table_blobs;
use nalgebra::Point3;

/// The fixed camera's 320x240 frame of `world` and the objects' centres by class.
fn kinect(world: &hri_sim::World) -> (CameraFrame, Vec<(String, Point3<f64>, BBox<f64>)>) {
    let cam = small_kinect(320, 240);
    let f = Renderer::default().render(world, &cam);
    let objects = f
        .objects
        .iter()
        .map(|o| {
            let r = o.bbox;
            (o.class_name.clone(), Point3::from(o.pose.translation.vector), r)
        })
        .collect();
    (to_frame(&f, &cam, CameraId::Kinect, 3), objects)
}

/// The tiny model reporting nothing (no class probability reaches 1): every object on the
/// table is one the model has no box for.
fn blind_engine(depth: DepthProposals) -> (tempfile::TempDir, Engine) {
    let (dir, ckpt) = tiny_checkpoint();
    let cfg = DetectorConfig { score_threshold: 1.0, depth_proposals: depth, ..test_config(ckpt) };
    (dir, Engine::load(&cfg).expect("engine"))
}

fn near(c: &Point3<f64>, p: &Point3<f64>, m: f64) -> bool {
    (c.x - p.x).hypot(c.y - p.y) < m
}

#[test]
fn a_flat_object_without_a_box_is_reported_as_an_unknown_object_with_a_centroid() {
    let (frame, objects) = kinect(&flat_object_world(false));
    let (_dir, engine) = blind_engine(DepthProposals::default());
    let got = engine.detect(frame.clone()).expect("detect");
    got.validate().expect("the detections pass the protocol's checks");
    let (_, board, board_box) = objects.iter().find(|o| o.0 == "breadboard").expect("breadboard in view").clone();
    assert_eq!(got.detections.len(), 2, "the breadboard and the cup: {:?}", got.detections);
    let d = got.detections.iter().find(|d| d.centroid.is_some_and(|c| near(&c, &board, 0.02))).expect("an unknown object at the breadboard");
    assert_eq!((d.label.as_str(), d.label_id, d.score), (UNKNOWN_OBJECT, UNKNOWN_LABEL_ID, 0.3));
    assert!((0.0..=1.0).contains(&d.objectness));
    let c = d.centroid.expect("centroid");
    assert!(c.z >= 0.005 && c.z < 0.012, "centroid {c} above the table, within the 9 mm board");
    assert!(d.bbox.to_f64().iou(&board_box) > 0.6, "box {:?} on the board {board_box:?}", d.bbox);

    // Switched off: nothing.
    let (_dir, off) = blind_engine(DepthProposals { propose: false, report_unknown: false, ..Default::default() });
    assert!(off.detect(frame).expect("detect").detections.is_empty());
}

#[test]
fn a_blob_inside_a_reported_box_is_not_an_unknown_object() {
    let (frame, objects) = kinect(&flat_object_world(false));
    let cfg = DepthProposals::default();
    let blobs = table_blobs(&frame.intrinsics, &frame.pose, &frame.depth_mm, &cfg.blobs);
    assert_eq!(blobs.len(), 2);
    let (_, cup, cup_box) = objects.iter().find(|o| o.0 == "cup").expect("cup in view").clone();
    let cup_det = hri_protocol::Detection {
        bbox: cup_box.to_f32(),
        label_id: 1,
        label: "cup".into(),
        score: 0.9,
        objectness: 0.9,
        centroid: Some(cup),
    };
    let unknown = unknown_objects(&blobs, &[None, None], &[cup_det], frame.intrinsics.width, &cfg);
    assert_eq!(unknown.len(), 1, "{unknown:?}");
    assert!(unknown[0].centroid.is_some_and(|c| !near(&c, &cup, 0.05)), "the remaining one is the breadboard");
    assert_eq!(unknown[0].objectness, cfg.unknown_score, "no network output: the fixed score");
}

#[test]
fn the_arm_and_a_person_over_the_table_are_not_reported() {
    let (frame, objects) = kinect(&flat_object_world(true));
    let (_dir, engine) = blind_engine(DepthProposals::default());
    let got = engine.detect(frame).expect("detect");
    let at: Vec<Point3<f64>> = got.detections.iter().filter_map(|d| d.centroid).collect();
    assert_eq!(at.len(), 2, "only the two objects: {at:?}");
    for (class, c, _) in &objects {
        assert!(at.iter().any(|a| near(a, c, 0.02)), "no unknown object at the {class} ({c}): {at:?}");
    }
}

/// A head with a class that wins on the breadboard's blob box, as teaching makes one: the
/// blob's proposal is scored by it, so the board gets a box with its label (and is no longer
/// an unknown object).
#[test]
fn a_taught_flat_object_is_detected_through_its_depth_proposal() {
    let (frame, objects) = kinect(&flat_object_world(false));
    let (_dir, ckpt) = tiny_checkpoint();
    let mut engine = Engine::load(&DetectorConfig { score_threshold: 0.9, ..test_config(ckpt.clone()) }).expect("engine");
    let (_, board, _) = objects.iter().find(|o| o.0 == "breadboard").expect("breadboard in view").clone();
    let blobs = table_blobs(&frame.intrinsics, &frame.pose, &frame.depth_mm, &hri_vision::BlobConfig::default());
    let blob = blobs.iter().find(|b| near(&b.center, &board, 0.02)).expect("the board's blob");
    let k = frame.intrinsics;
    let image = hri_models::RgbImage::new(k.width, k.height, frame.rgb.clone()).expect("image");
    let r = blob.rect;
    let board_box = hri_models::BBox::new(r.x1 as f32, r.y1 as f32, r.x2 as f32, r.y2 as f32);
    // Features of the board's box and the mean over boxes all over the image.
    let others: Vec<hri_models::BBox> = (0..6)
        .flat_map(|i| (0..4).map(move |j| hri_models::BBox::from_xywh(i as f32 * 50.0, j as f32 * 55.0, 40.0 + (i * 7 % 30) as f32, 35.0)))
        .collect();
    let feats = |b: &[hri_models::BBox]| -> Vec<Vec<f32>> {
        let t = engine.detector().features(&image, b).expect("features");
        let d = t.size()[1] as usize;
        let flat = Vec::<f32>::try_from(t.reshape([-1])).expect("to vec");
        flat.chunks(d).map(<[f32]>::to_vec).collect()
    };
    let f = feats(&[board_box]).remove(0);
    let all = feats(&others);
    let dim = f.len();
    let mean: Vec<f32> = (0..dim).map(|i| all.iter().map(|v| v[i]).sum::<f32>() / all.len() as f32).collect();
    let dir: Vec<f32> = f.iter().zip(&mean).map(|(a, b)| a - b).collect();
    let n2: f32 = dir.iter().map(|v| v * v).sum();
    // logit(g) = s ((g - mean) . dir / |dir|^2 - 1/2): +s/2 on the board's box, -s/2 at the mean.
    let s = 60.0f32;
    let row: Vec<f32> = dir.iter().map(|v| s * v / n2).collect();
    let bias = -s * (mean.iter().zip(&dir).map(|(a, b)| a * b).sum::<f32>() / n2 + 0.5);
    let head = engine.detector().head().expect("head");
    let mut weight = head.weight.clone();
    weight.extend(row);
    let mut biases = head.bias.clone();
    biases.push(bias);
    let names = ["background", "cup", "cell phone", "breadboard"];
    let update = ModelUpdate {
        version: 1,
        classes: names.iter().enumerate().map(|(i, n)| ClassInfo { id: i as u32, name: (*n).into() }).collect(),
        head: HeadWeights { rows: head.rows as u32 + 1, cols: dim as u32, weight, bias: biases },
        trunk: engine.trunk().unwrap_or_default().to_owned(),
        epoch: 0,
        signature: Vec::new(),
    };
    assert!(matches!(engine.apply_update(&update), hri_detector::UpdateOutcome::Applied { .. }));
    let got = engine.detect(frame.clone()).expect("detect");
    let boxed = got.detections.iter().find(|d| d.label == "breadboard" && d.bbox.to_f64().iou(&r) > 0.5);
    assert!(boxed.is_some(), "no breadboard box on the board's blob {r:?}: {:?}", got.detections);
    let unknown_there = got.detections.iter().any(|d| d.label == UNKNOWN_OBJECT && d.centroid.is_some_and(|c| near(&c, &board, 0.02)));
    assert!(!unknown_there, "the board is boxed, so not unknown");

    // Without the depth proposals the localization layer alone must find the board's box.
    let mut plain = Engine::load(&DetectorConfig {
        score_threshold: 0.9,
        depth_proposals: DepthProposals { propose: false, ..Default::default() },
        ..test_config(ckpt)
    })
    .expect("engine");
    assert!(matches!(plain.apply_update(&update), hri_detector::UpdateOutcome::Applied { .. }));
    let without = plain.detect(frame).expect("detect");
    let boxed = without.detections.iter().filter(|d| d.label == "breadboard" && d.bbox.to_f64().iou(&r) > 0.5).count();
    eprintln!("without depth proposals: {boxed} breadboard boxes on the board (random localization layer)");
}
