//! The whole network: trunk -> localization layer -> bilinear sampling -> recognition net,
//! with a training forward (eq. (1) on IoU-sampled anchors and regions) and an inference
//! forward (200 proposals -> scored, refined boxes).

use rand_chacha::ChaCha8Rng;
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use crate::boxes::{self, BBox};
use crate::config::{DescriptorSource, ModelConfig, FEATURE_STRIDE, FINEST_STRIDE, FINE_STRIDE};
use crate::error::ModelError;
use crate::localization::{self, bilinear_sample, LocalizationLayer};
use crate::loss::{detection_loss, LossInputs, LossTerms};
use crate::recognition::RecognitionNet;
use crate::trunk::Trunk;

/// Raw per-proposal outputs of the inference forward, in network-input pixels.
#[derive(Debug, Clone)]
pub struct RawDetections {
    /// Proposals of the localization layer.
    pub proposals: Vec<BBox>,
    /// Boxes after the second regression.
    pub boxes: Vec<BBox>,
    /// Row-major (N, rows) class probabilities, column 0 = background.
    pub probs: Vec<f32>,
    pub rows: usize,
    /// Sigmoid of the second objectness.
    pub objectness: Vec<f32>,
}

/// The maps boxes are sampled from: the (reduced) stride-16 map and the optional stride-8
/// and stride-4 ones.
struct Maps {
    sampling: Tensor,
    fine: Option<Tensor>,
    finest: Option<Tensor>,
}

/// Trunk, localization layer and recognition net in one VarStore.
#[derive(Debug)]
pub struct DetectorNet {
    pub vs: VarStore,
    pub cfg: ModelConfig,
    trunk: Trunk,
    loc: LocalizationLayer,
    rec: RecognitionNet,
}

impl DetectorNet {
    /// A freshly initialised network for `num_classes` object classes.
    pub fn new(cfg: &ModelConfig, num_classes: usize, device: Device) -> Result<Self, ModelError> {
        cfg.validate()?;
        if num_classes == 0 {
            return Err(ModelError::InvalidConfig("need at least one class".into()));
        }
        let vs = VarStore::new(device);
        let root = vs.root();
        let trunk = Trunk::new(&(&root / "trunk"), cfg)?;
        let loc = LocalizationLayer::new(&(&root / "localization"), cfg)?;
        let rec = RecognitionNet::new(&(&root / "recognition"), cfg, num_classes)?;
        Ok(DetectorNet { vs, cfg: cfg.clone(), trunk, loc, rec })
    }

    pub fn device(&self) -> Device {
        self.vs.device()
    }

    pub fn recognition(&self) -> &RecognitionNet {
        &self.rec
    }

    pub fn recognition_mut(&mut self) -> &mut RecognitionNet {
        &mut self.rec
    }

    /// Stops gradients into the trunk (pretrained VGG-16 stays frozen, as in the paper).
    pub fn freeze_trunk(&mut self) -> Result<(), ModelError> {
        for (name, t) in self.vs.variables() {
            if name.starts_with("trunk.") {
                let _ = t.f_set_requires_grad(false)?;
            }
        }
        Ok(())
    }

    /// The trunk's feature map (1, C, S/16, S/16) of a normalised input.
    pub fn trunk_features(&self, input: &Tensor) -> Result<Tensor, ModelError> {
        self.trunk.forward(input)
    }

    /// Trunk features and the maps boxes are sampled from.
    fn maps(&self, input: &Tensor) -> Result<(Tensor, Maps), ModelError> {
        let levels = self.trunk.forward_levels(input)?;
        let sampling = self.rec.sampling_map(&levels.s16)?;
        let (fine, finest) = self.rec.fine_maps(&levels)?;
        Ok((levels.s16, Maps { sampling, fine, finest }))
    }

    /// (N, C, G, G) samples of `boxes` (N, 4): the stride-16 map's channels, then the
    /// stride-8 and stride-4 maps'.
    fn sample(&self, maps: &Maps, boxes: &Tensor) -> Result<Tensor, ModelError> {
        let g = self.rec.grid();
        let mut parts = vec![bilinear_sample(&maps.sampling, boxes, FEATURE_STRIDE as f64, g)?];
        for (map, stride) in [(&maps.fine, FINE_STRIDE), (&maps.finest, FINEST_STRIDE)] {
            if let Some(m) = map {
                parts.push(bilinear_sample(m, boxes, stride as f64, g)?);
            }
        }
        match parts.len() {
            1 => Ok(parts.remove(0)),
            _ => Ok(Tensor::f_cat(&parts, 1)?),
        }
    }

    /// Eq. (1) for one image `input` (1, 3, S, S) with ground truth `gts` (network pixels)
    /// and `classes` (1-based).
    pub fn loss(&self, input: &Tensor, gts: &[BBox], classes: &[i64], rng: &mut ChaCha8Rng) -> Result<(Tensor, LossTerms), ModelError> {
        let cfg = &self.cfg;
        let device = self.device();
        let (feats, sampling) = self.maps(input)?;
        let out = self.loc.forward(&feats)?;
        let s = localization::sample_anchors(&out.anchors, gts, &cfg.sampling, rng);
        let idx = Tensor::from_slice(&s.indices).f_to_device(device)?;
        let obj1 = out.objectness.f_index_select(0, &idx)?;
        let obj1_labels = Tensor::from_slice(&s.labels).f_to_device(device)?;
        let pos_idx = Tensor::from_slice(&s.indices[..s.num_positive]).f_to_device(device)?;
        let deltas1 = out.deltas.f_index_select(0, &pos_idx)?;
        let targets1 = targets_tensor(&s.targets, device)?;

        let size = cfg.image_size as f32;
        let (props, _) = localization::proposals(
            &out,
            size,
            cfg.pre_nms,
            cfg.proposal_nms_iou,
            cfg.sampling.train_proposals,
            cfg.min_proposal_size,
        )?;
        let r = localization::sample_regions(&props, gts, classes, &cfg.sampling, rng);
        let region_t = boxes::boxes_to_tensor(&r.boxes)?.f_to_device(device)?;
        let sampled = self.sample(&sampling, &region_t)?;
        let described = self.described(&feats, &region_t)?;
        let ro = self.rec.forward(&sampled, described.as_ref(), true)?;
        let labels2: Vec<f32> = r.classes.iter().map(|&c| if c > 0 { 1.0 } else { 0.0 }).collect();
        let obj2_labels = Tensor::from_slice(&labels2).f_to_device(device)?;
        let deltas2 = ro.deltas.f_narrow(0, 0, r.num_positive as i64)?;
        let targets2 = targets_tensor(&r.targets, device)?;
        let cls = Tensor::from_slice(&r.classes).f_to_device(device)?;
        detection_loss(
            &cfg.loss,
            &LossInputs {
                objectness1: &obj1,
                objectness1_labels: &obj1_labels,
                deltas1: &deltas1,
                targets1: &targets1,
                objectness2: &ro.objectness,
                objectness2_labels: &obj2_labels,
                deltas2: &deltas2,
                targets2: &targets2,
                logits: &ro.logits,
                classes: &cls,
            },
        )
    }

    /// Inference forward: proposals, their refined boxes, class probabilities, objectness.
    pub fn infer(&self, input: &Tensor) -> Result<RawDetections, ModelError> {
        self.infer_with_extra(input, &[])
    }

    /// [`Self::infer`] with `extra` boxes (network pixels, e.g. depth segments) appended to the
    /// localization layer's proposals (clipped to the input), so the recognition net scores
    /// and refines them too; their outputs are the last `extra.len()` rows.
    pub fn infer_with_extra(&self, input: &Tensor, extra: &[BBox]) -> Result<RawDetections, ModelError> {
        let _guard = tch::no_grad_guard();
        let cfg = &self.cfg;
        let (feats, sampling) = self.maps(input)?;
        let out = self.loc.forward(&feats)?;
        let size = cfg.image_size as f32;
        let (mut props, _) =
            localization::proposals(&out, size, cfg.pre_nms, cfg.proposal_nms_iou, cfg.test_proposals, cfg.min_proposal_size)?;
        props.extend(extra.iter().map(|b| b.clip(size, size)));
        let rows = self.rec.num_classes() + 1;
        if props.is_empty() {
            return Ok(RawDetections { proposals: vec![], boxes: vec![], probs: vec![], rows, objectness: vec![] });
        }
        let prop_t = boxes::boxes_to_tensor(&props)?.f_to_device(self.device())?;
        let sampled = self.sample(&sampling, &prop_t)?;
        let described = self.described(&feats, &prop_t)?;
        let ro = self.rec.forward(&sampled, described.as_ref(), false)?;
        let refined = boxes::decode_tensor(&prop_t, &ro.deltas)?;
        let cpu = |t: Tensor| -> Result<Vec<f32>, ModelError> {
            Ok(Vec::<f32>::try_from(t.f_to_device(Device::Cpu)?.f_to_kind(Kind::Float)?.f_contiguous()?.f_reshape([-1])?)?)
        };
        let boxes: Vec<BBox> =
            boxes::boxes_from_tensor(&refined.f_to_device(Device::Cpu)?)?.into_iter().map(|b| b.clip(size, size)).collect();
        Ok(RawDetections {
            proposals: props,
            boxes,
            probs: cpu(ro.logits.f_softmax(1, Kind::Float)?)?,
            rows,
            objectness: cpu(ro.objectness.f_sigmoid()?)?,
        })
    }

    /// The trunk-sampled boxes the descriptor is pooled from, when its source is the trunk.
    fn described(&self, trunk_features: &Tensor, boxes: &Tensor) -> Result<Option<Tensor>, ModelError> {
        let d = self.cfg.descriptor;
        if d.pool == 0 || d.source != DescriptorSource::Trunk {
            return Ok(None);
        }
        Ok(Some(bilinear_sample(trunk_features, boxes, FEATURE_STRIDE as f64, self.rec.grid())?))
    }

    /// Class-head inputs (N, D) of `regions` (network pixels): fc7 and the descriptor, and
    /// their class probabilities (N, rows).
    pub fn region_features(&self, input: &Tensor, regions: &[BBox]) -> Result<(Tensor, Tensor), ModelError> {
        let _guard = tch::no_grad_guard();
        let (feats, sampling) = self.maps(input)?;
        let t = boxes::boxes_to_tensor(regions)?.f_to_device(self.device())?;
        let sampled = self.sample(&sampling, &t)?;
        let described = self.described(&feats, &t)?;
        let f = self.rec.features(&sampled, described.as_ref(), false)?;
        let probs = self.rec.logits(&f)?.f_softmax(1, Kind::Float)?;
        Ok((f, probs))
    }

    /// All parameters by name, with the (possibly replaced) class head.
    pub fn named_tensors(&self) -> Vec<(String, Tensor)> {
        let mut v: Vec<(String, Tensor)> = self
            .vs
            .variables()
            .into_iter()
            .filter(|(n, _)| !n.starts_with("recognition.cls."))
            .collect();
        let (w, b) = self.rec.head_tensors();
        v.push(("recognition.cls.weight".into(), w.shallow_clone()));
        v.push(("recognition.cls.bias".into(), b.shallow_clone()));
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }
}

fn targets_tensor(targets: &[[f32; 4]], device: Device) -> Result<Tensor, ModelError> {
    let flat: Vec<f32> = targets.iter().flatten().copied().collect();
    Ok(Tensor::from_slice(&flat).f_view([targets.len() as i64, 4])?.f_to_device(device)?)
}
