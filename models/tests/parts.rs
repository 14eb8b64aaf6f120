//! Tests of the parts: anchors, box coding, NMS, bilinear sampling, AP, head API.

mod common;

use hri_models::anchors;
use hri_models::boxes::{self, decode, encode, nms, BBox};
use hri_models::detector::Detection;
use hri_models::localization::{bilinear_sample, sample_anchors, sample_regions};
use hri_models::metrics::{ap_per_class, average_precision, mean_ap, quantile, total_accuracy, ImageResult};
use hri_models::{DetectorNet, HeadWeights, ModelError};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::{Device, Tensor};

#[test]
fn anchors_are_centred_on_cells_with_the_right_shapes() {
    let a = anchors::generate(2, 3, 16.0, &[32.0, 64.0], &[0.5, 1.0, 2.0]);
    assert_eq!(a.len(), 2 * 3 * 6);
    // Index (y * W + x) * k + shape: cell (y=1, x=2), shape 4 = size 64, aspect 1.
    let b = a[(3 + 2) * 6 + 4];
    assert_eq!(b.center(), (2.5 * 16.0, 1.5 * 16.0));
    assert!((b.width() - 64.0).abs() < 1e-4 && (b.height() - 64.0).abs() < 1e-4);
    // Aspect 2 (height / width) keeps the area of size 32.
    let t = a[6 + 2];
    assert!((t.height() / t.width() - 2.0).abs() < 1e-4);
    assert!((t.area() - 32.0 * 32.0).abs() < 1e-2);
    assert_eq!(t.center(), (1.5 * 16.0, 0.5 * 16.0));
}

fn arb_box() -> impl Strategy<Value = BBox> {
    (0.0f32..300.0, 0.0f32..300.0, 4.0f32..200.0, 4.0f32..200.0).prop_map(|(x, y, w, h)| BBox::new(x, y, x + w, y + h))
}

proptest! {
    #[test]
    fn box_coding_round_trips(r in arb_box(), t in arb_box()) {
        let d = encode(&r, &t);
        let back = decode(&r, &d);
        for (a, b) in back.as_array().iter().zip(t.as_array()) {
                prop_assert!((a - b).abs() < 1e-2, "{back:?} vs {t:?}");
        }
    }

    #[test]
    fn nms_matches_the_definition(bs in prop::collection::vec(arb_box(), 0..40), seed in 0u64..1000, thr in 0.1f32..0.9) {
        let scores: Vec<f32> = (0..bs.len()).map(|i| ((i as u64 * 7919 + seed * 104729) % 1000) as f32 / 1000.0).collect();
        let keep = nms(&bs, &scores, thr, usize::MAX);
        // Brute force: walk boxes by descending score, keep one iff it overlaps no kept box.
        let mut order: Vec<usize> = (0..bs.len()).collect();
        order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
        let mut reference: Vec<usize> = Vec::new();
        for i in order {
            if reference.iter().all(|&k| bs[k].iou(&bs[i]) <= thr) {
                reference.push(i);
            }
        }
        prop_assert_eq!(&keep, &reference);
        let capped = nms(&bs, &scores, thr, 3);
        prop_assert_eq!(&capped[..], &reference[..reference.len().min(3)]);
    }
}

#[test]
fn decoding_clamps_runaway_scale_deltas() {
    let b = decode(&BBox::new(0.0, 0.0, 16.0, 16.0), &[0.0, 0.0, 50.0, 50.0]);
    assert!(b.width().is_finite() && (b.width() - 1000.0).abs() < 1.0);
}

#[test]
fn tensor_decode_matches_scalar_decode() -> Result<(), ModelError> {
    let refs = vec![BBox::new(0.0, 0.0, 10.0, 20.0), BBox::new(5.0, 5.0, 50.0, 25.0)];
    let deltas = [[0.1f32, -0.2, 0.3, -0.1], [-0.5, 0.25, 0.0, 0.7]];
    let dt = Tensor::from_slice(&deltas.concat()).view([2, 4]);
    let got = boxes::boxes_from_tensor(&boxes::decode_tensor(&boxes::boxes_to_tensor(&refs)?, &dt)?)?;
    for ((r, d), g) in refs.iter().zip(&deltas).zip(&got) {
        let want = decode(r, d);
        for (a, b) in want.as_array().iter().zip(g.as_array()) {
            assert!((a - b).abs() < 1e-4);
        }
    }
    Ok(())
}

#[test]
fn bilinear_sampling_matches_hand_computed_values() -> Result<(), ModelError> {
    // Feature map [[0, 1], [2, 3]], one cell per pixel (stride 1).
    let f = Tensor::from_slice(&[0.0f32, 1.0, 2.0, 3.0]).view([1, 1, 2, 2]);
    // Box (0.5, 0.5)-(1.5, 1.5) split 2x2: samples at pixel positions 0.75 and 1.25, i.e.
    // 0.25 and 0.75 in cell-centre coordinates: value = x + 2y there.
    let b = Tensor::from_slice(&[0.5f32, 0.5, 1.5, 1.5]).view([1, 4]);
    let s = bilinear_sample(&f, &b, 1.0, 2)?;
    assert_eq!(s.size(), vec![1, 1, 2, 2]);
    let got: Vec<f32> = Vec::<f32>::try_from(s.reshape([-1]))?;
    let want = [0.75f32, 1.25, 1.75, 2.25];
    for (g, w) in got.iter().zip(want) {
        assert!((g - w).abs() < 1e-5, "{got:?}");
    }
    // Stride 16: the whole 32x32 image sampled to one point reads the map's centre, 1.5;
    // a second box in the same batch, (0,0)-(16,16) at 1x1, reads cell (0,0) = 0.
    let b = Tensor::from_slice(&[0.0f32, 0.0, 32.0, 32.0, 0.0, 0.0, 16.0, 16.0]).view([2, 4]);
    let s = bilinear_sample(&f, &b, 16.0, 1)?;
    let got: Vec<f32> = Vec::<f32>::try_from(s.reshape([-1]))?;
    assert!((got[0] - 1.5).abs() < 1e-5 && got[1].abs() < 1e-5, "{got:?}");
    Ok(())
}

#[test]
fn anchor_sampling_respects_iou_thresholds_and_budget() {
    let cfg = common::tiny_config().sampling;
    let a = anchors::generate(4, 4, 16.0, &[16.0, 32.0], &[1.0]);
    let gt = vec![BBox::new(16.0, 16.0, 48.0, 48.0)];
    let s = sample_anchors(&a, &gt, &cfg, &mut ChaCha8Rng::seed_from_u64(1));
    assert!(s.num_positive >= 1 && s.indices.len() <= cfg.anchors_per_image);
    let best = a.iter().map(|b| b.iou(&gt[0])).fold(0.0f32, f32::max);
    for (k, &i) in s.indices.iter().enumerate() {
        let v = a[i as usize].iou(&gt[0]);
        if k < s.num_positive {
            // Positive: above the threshold, or the ground truth's best anchor.
            assert!(v >= cfg.anchor_positive_iou || (v - best).abs() < 1e-6, "positive with IoU {v}");
            assert_eq!(s.labels[k], 1.0);
        } else {
            assert!(v < cfg.anchor_negative_iou);
            assert_eq!(s.labels[k], 0.0);
        }
    }
    let r = sample_regions(&[BBox::new(0.0, 0.0, 10.0, 10.0)], &gt, &[2], &cfg, &mut ChaCha8Rng::seed_from_u64(2));
    assert_eq!(r.num_positive, 1);
    assert_eq!(r.classes, vec![2, 0]);
}

#[test]
fn average_precision_of_a_hand_made_ranking() {
    // 3 ground truths; ranked hits T F T F: PR points (1/3, 1) (1/3, 1/2) (2/3, 2/3) (2/3, 1/2).
    // Interpolated area = 1/3 * 1 + 1/3 * 2/3 = 5/9.
    let scored = [(0.9, true), (0.8, false), (0.7, true), (0.6, false)];
    let ap = average_precision(&scored, 3).expect("has ground truth");
    assert!((ap - 5.0 / 9.0).abs() < 1e-6, "{ap}");
    assert_eq!(average_precision(&[], 0), None);
    assert_eq!(average_precision(&[(0.5, false)], 2), Some(0.0));
}

#[test]
fn ap_per_class_and_total_accuracy_on_boxes() {
    let det = |x: f32, class, score| Detection { bbox: BBox::new(x, 0.0, x + 10.0, 10.0), class, score, objectness: 1.0 };
    let im = ImageResult {
        gt_boxes: vec![BBox::new(0.0, 0.0, 10.0, 10.0), BBox::new(20.0, 0.0, 30.0, 10.0)],
        gt_classes: vec![0, 1],
        // class 0: hit (0.9), duplicate (0.8) -> FP; class 1: wrong place (0.7) then hit (0.6).
        detections: vec![det(0.0, 0, 0.9), det(1.0, 0, 0.8), det(50.0, 1, 0.7), det(20.0, 1, 0.6)],
    };
    let aps = ap_per_class(std::slice::from_ref(&im), 3, 0.5);
    assert!((aps[0].expect("class 0") - 1.0).abs() < 1e-6);
    assert!((aps[1].expect("class 1") - 0.5).abs() < 1e-6);
    assert_eq!(aps[2], None);
    assert!((mean_ap(&aps) - 0.75).abs() < 1e-6);
    // Above 0.65: three detections, one correct (the duplicate and the miss are wrong).
    let (precision, recall) = total_accuracy(&[im], 0.65);
    assert!((precision - 1.0 / 3.0).abs() < 1e-6 && (recall - 0.5).abs() < 1e-6);
    assert_eq!(quantile(&[3.0, 1.0, 2.0, 4.0], 0.5), 2.0);
    assert_eq!(quantile(&[3.0, 1.0, 2.0, 4.0], 0.9), 4.0);
}

#[test]
fn head_can_grow_by_one_class_and_be_swapped() -> Result<(), ModelError> {
    tch::manual_seed(3);
    let mut net = DetectorNet::new(&common::tiny_config(), 2, Device::Cpu)?;
    let mut head = net.recognition().head()?;
    assert_eq!((head.rows, head.cols, head.num_classes()), (3, 32, 2));
    assert!(head.append_class(&[0.0; 5], 0.0).is_err());
    head.append_class(&[0.5; 32], 2.0)?;
    net.recognition_mut().set_head(&head)?;
    assert_eq!(net.recognition().num_classes(), 3);
    let f = Tensor::ones([1, 32], (tch::Kind::Float, Device::Cpu));
    let logits = net.recognition().logits(&f)?;
    assert_eq!(logits.size(), vec![1, 4]);
    assert!((logits.double_value(&[0, 3]) - (0.5 * 32.0 + 2.0)).abs() < 1e-4);
    let bad = HeadWeights { rows: 2, cols: 31, weight: vec![0.0; 62], bias: vec![0.0; 2] };
    assert!(matches!(net.recognition_mut().set_head(&bad), Err(ModelError::InvalidHead(_))));
    let nan = HeadWeights { rows: 2, cols: 32, weight: vec![f32::NAN; 64], bias: vec![0.0; 2] };
    assert!(nan.validate().is_err());
    Ok(())
}
