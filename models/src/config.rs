//! Model, sampling, loss and detection options; serialised into every checkpoint's sidecar.

use serde::{Deserialize, Serialize};

use crate::error::ModelError;

/// Which convolutional trunk extracts the feature map (both have stride 16).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum TrunkKind {
    /// Small CNN trained from scratch on the simulator's base classes; the CPU default.
    Compact,
    /// torchvision's VGG-16 `features[:30]` (conv5_3 + ReLU), frozen when pretrained.
    Vgg16,
}

/// Initialisation of the hidden layers of the localization layer and recognition net.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HiddenInit {
    /// N(0, 0.01), the paper's choice (suits the 4096-wide VGG fc layers).
    Paper,
    /// He (Kaiming) normal: keeps activations from shrinking in the narrow compact layers.
    He,
}

/// Weights w^c, w^bb, w^o of eq. (1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LossWeights {
    pub class: f64,
    pub bbox: f64,
    pub objectness: f64,
}

impl Default for LossWeights {
    fn default() -> Self {
        LossWeights { class: 1.0, bbox: 1.0, objectness: 1.0 }
    }
}

/// Training-time IoU-based sampling of anchors (localization layer) and proposals
/// (recognition net).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SamplingConfig {
    /// Anchors sampled per image for the first objectness / box loss.
    pub anchors_per_image: usize,
    /// Largest fraction of positives among the sampled anchors.
    pub anchor_positive_fraction: f32,
    /// IoU with a ground-truth box at or above which an anchor is positive.
    pub anchor_positive_iou: f32,
    /// IoU below which an anchor is negative (in between: ignored).
    pub anchor_negative_iou: f32,
    /// Proposals kept after NMS at training time, before sampling.
    pub train_proposals: usize,
    /// Regions sampled per image for the recognition net.
    pub regions_per_image: usize,
    /// Largest fraction of foreground among the sampled regions.
    pub region_positive_fraction: f32,
    /// IoU at or above which a region is foreground (its ground truth's class).
    pub region_positive_iou: f32,
}

impl Default for SamplingConfig {
    fn default() -> Self {
        SamplingConfig {
            anchors_per_image: 256,
            anchor_positive_fraction: 0.5,
            anchor_positive_iou: 0.7,
            anchor_negative_iou: 0.3,
            train_proposals: 300,
            regions_per_image: 64,
            region_positive_fraction: 0.25,
            region_positive_iou: 0.5,
        }
    }
}

/// Post-processing of the recognition net's outputs into detections.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DetectOptions {
    /// Smallest class probability reported.
    pub score_threshold: f32,
    /// IoU above which the lower-scored of two detections is dropped (class-agnostic).
    pub nms_iou: f32,
    /// Most detections returned per frame.
    pub max_detections: usize,
}

impl Default for DetectOptions {
    fn default() -> Self {
        DetectOptions { score_threshold: 0.5, nms_iou: 0.4, max_detections: 50 }
    }
}

/// Which map the appearance descriptor is pooled from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum DescriptorSource {
    /// The map the recognition net samples (after the optional 1x1 reduction): no extra sampling.
    #[default]
    Sampling,
    /// The trunk's own channels, sampled a second time.
    Trunk,
}

/// An appearance descriptor of each box appended to fc7 as the class head's input: fc7 of a
/// trunk trained on the base classes alone maps novel objects onto base classes, the pooled
/// conv features keep what tells them apart. Base rows are zero on it, so base scores do not
/// change; only rows the learner adds use it. `pool` 0 turns it off (the paper's head).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct DescriptorConfig {
    pub source: DescriptorSource,
    /// Side of the average-pooled grid (0: no descriptor).
    pub pool: i64,
    /// L2 norm each box's descriptor is scaled to.
    pub scale: f64,
}

/// The whole architecture and its options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelConfig {
    pub trunk: TrunkKind,
    /// Base channel count of the compact trunk (its output has 8x this many channels).
    pub compact_width: i64,
    /// Side of the square network input; every image is resized to it.
    pub image_size: i64,
    /// Anchor sizes (sqrt of the area, pixels of the network input).
    pub anchor_sizes: Vec<f32>,
    /// Anchor aspect ratios (height / width).
    pub anchor_aspects: Vec<f32>,
    /// Channels of the localization layer's 3x3 conv.
    pub rpn_channels: i64,
    /// Best-scoring anchors decoded before proposal NMS.
    pub pre_nms: usize,
    /// IoU threshold of proposal NMS.
    pub proposal_nms_iou: f32,
    /// Proposals kept at test time (the paper: 200).
    pub test_proposals: usize,
    /// Smallest proposal side in pixels.
    pub min_proposal_size: f32,
    /// Side of the fixed grid each box is bilinearly sampled to.
    pub grid: i64,
    /// Channels of the 1x1 conv applied before sampling (None: sample the trunk's channels).
    pub reduce_channels: Option<i64>,
    /// Widths of fc6 and fc7; fc7's width is the feature dimension the learner sees.
    pub fc_dims: [i64; 2],
    /// Dropout probability after fc6 and fc7 during training.
    pub dropout: f64,
    /// Hidden-layer initialisation (output layers are always N(0, 0.01)).
    pub hidden_init: HiddenInit,
    pub loss: LossWeights,
    pub sampling: SamplingConfig,
    pub detect: DetectOptions,
    /// Descriptor appended to fc7 for the class head (absent in older sidecars: off).
    #[serde(default)]
    pub descriptor: DescriptorConfig,
    /// Channels of a 1x1 conv on the trunk's stride-8 map, sampled on the same grid and
    /// appended to the stride-16 samples: thin objects (cutlery) span under one stride-16
    /// cell across. None (older sidecars): stride 16 only.
    #[serde(default)]
    pub fine_channels: Option<i64>,
    /// The same from the stride-4 map (compact conv2, VGG-16 conv3_3), appended after them.
    #[serde(default)]
    pub finest_channels: Option<i64>,
}

/// Stride of both trunks' feature maps in input pixels.
pub const FEATURE_STRIDE: i64 = 16;

/// Stride of the trunks' finer map (compact conv4, VGG-16 conv4_3) that `fine_channels` samples.
pub const FINE_STRIDE: i64 = 8;

/// Stride of the finest map (compact conv2, VGG-16 conv3_3) that `finest_channels` samples.
pub const FINEST_STRIDE: i64 = 4;

impl ModelConfig {
    /// A compact network small enough to train or run in a few milliseconds (64x64 input, fc7
    /// of 32): the fixture of tests and benchmarks.
    pub fn tiny() -> Self {
        ModelConfig {
            compact_width: 4,
            image_size: 64,
            anchor_sizes: vec![16.0, 32.0],
            anchor_aspects: vec![1.0],
            rpn_channels: 16,
            pre_nms: 50,
            test_proposals: 20,
            grid: 3,
            reduce_channels: Some(8),
            fc_dims: [32, 32],
            sampling: SamplingConfig { anchors_per_image: 32, train_proposals: 20, regions_per_image: 16, ..SamplingConfig::default() },
            ..ModelConfig::compact()
        }
    }

    /// The CPU default: compact trunk, narrow recognition net, 400x400 input.
    pub fn compact() -> Self {
        ModelConfig {
            trunk: TrunkKind::Compact,
            compact_width: 16,
            image_size: 400,
            anchor_sizes: vec![16.0, 32.0, 64.0, 128.0, 256.0],
            anchor_aspects: vec![0.5, 1.0, 2.0],
            rpn_channels: 128,
            pre_nms: 1000,
            proposal_nms_iou: 0.7,
            test_proposals: 200,
            min_proposal_size: 4.0,
            grid: 7,
            reduce_channels: Some(32),
            fc_dims: [256, 256],
            dropout: 0.0,
            hidden_init: HiddenInit::He,
            loss: LossWeights::default(),
            sampling: SamplingConfig::default(),
            detect: DetectOptions::default(),
            descriptor: DescriptorConfig::default(),
            fine_channels: None,
            finest_channels: None,
        }
    }

    /// The paper's network: VGG-16 conv trunk, fc6/fc7 of 4096, 7x7 bilinear grid.
    pub fn vgg16() -> Self {
        ModelConfig {
            trunk: TrunkKind::Vgg16,
            rpn_channels: 512,
            reduce_channels: None,
            fc_dims: [4096, 4096],
            dropout: 0.5,
            hidden_init: HiddenInit::Paper,
            ..ModelConfig::compact()
        }
    }

    pub fn for_trunk(kind: TrunkKind) -> Self {
        match kind {
            TrunkKind::Compact => ModelConfig::compact(),
            TrunkKind::Vgg16 => ModelConfig::vgg16(),
        }
    }

    /// Number of anchors per feature-map cell.
    pub fn anchors_per_cell(&self) -> i64 {
        (self.anchor_sizes.len() * self.anchor_aspects.len()) as i64
    }

    /// The tch initialiser of hidden layers.
    pub fn hidden_init(&self) -> tch::nn::Init {
        match self.hidden_init {
            HiddenInit::Paper => crate::layers::PAPER_INIT,
            HiddenInit::He => crate::layers::HE_INIT,
        }
    }

    /// Channels of the trunk's output.
    pub fn trunk_channels(&self) -> i64 {
        match self.trunk {
            TrunkKind::Compact => 8 * self.compact_width,
            TrunkKind::Vgg16 => 512,
        }
    }

    /// Dimension of the class head's input: fc7 plus the descriptor.
    pub fn feature_dim(&self) -> i64 {
        self.fc_dims[1] + self.descriptor_dim()
    }

    /// Channels of the trunk's stride-8 map.
    pub fn trunk_fine_channels(&self) -> i64 {
        match self.trunk {
            TrunkKind::Compact => 4 * self.compact_width,
            TrunkKind::Vgg16 => 512,
        }
    }

    /// Channels of the trunk's stride-4 map.
    pub fn trunk_finest_channels(&self) -> i64 {
        match self.trunk {
            TrunkKind::Compact => 2 * self.compact_width,
            TrunkKind::Vgg16 => 256,
        }
    }

    /// Channels of each sampled box: the stride-16 samples, then the stride-8 and -4 ones.
    pub fn sampled_channels(&self) -> i64 {
        self.reduce_channels.unwrap_or_else(|| self.trunk_channels()) + self.fine_channels.unwrap_or(0) + self.finest_channels.unwrap_or(0)
    }

    /// Channels of the map the descriptor is pooled from.
    pub fn descriptor_channels(&self) -> i64 {
        match self.descriptor.source {
            DescriptorSource::Sampling => self.sampled_channels(),
            DescriptorSource::Trunk => self.trunk_channels(),
        }
    }

    /// Length of the descriptor (0 when off).
    pub fn descriptor_dim(&self) -> i64 {
        self.descriptor_channels() * self.descriptor.pool * self.descriptor.pool
    }

    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |m: String| Err(ModelError::InvalidConfig(m));
        if self.image_size < FEATURE_STRIDE || self.image_size > 4096 {
            return bad(format!("image_size {} not in [16, 4096]", self.image_size));
        }
        if self.anchor_sizes.is_empty() || self.anchor_aspects.is_empty() {
            return bad("anchor sizes and aspects must be non-empty".into());
        }
        if self.anchor_sizes.iter().chain(&self.anchor_aspects).any(|v| !v.is_finite() || *v <= 0.0) {
            return bad("anchor sizes and aspects must be positive".into());
        }
        if self.compact_width < 1 || self.rpn_channels < 1 || self.grid < 1 || self.fc_dims.iter().any(|d| *d < 1) {
            return bad("widths, grid and fc dims must be positive".into());
        }
        if matches!(self.reduce_channels, Some(c) if c < 1) {
            return bad("reduce_channels must be positive".into());
        }
        if [self.fine_channels, self.finest_channels].iter().any(|c| matches!(c, Some(c) if *c < 1)) {
            return bad("fine_channels and finest_channels must be positive".into());
        }
        if self.test_proposals == 0 || self.pre_nms == 0 {
            return bad("test_proposals and pre_nms must be positive".into());
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad(format!("dropout {} not in [0, 1)", self.dropout));
        }
        let s = &self.sampling;
        if s.anchors_per_image == 0 || s.regions_per_image == 0 || s.train_proposals == 0 {
            return bad("sampling sizes must be positive".into());
        }
        if s.anchor_negative_iou > s.anchor_positive_iou {
            return bad("anchor_negative_iou above anchor_positive_iou".into());
        }
        let d = &self.descriptor;
        if d.pool < 0 || d.pool > self.grid || (d.pool > 0 && !(d.scale.is_finite() && d.scale > 0.0)) {
            return bad(format!("descriptor pool {} must be in [0, grid {}] with a positive scale, got {}", d.pool, self.grid, d.scale));
        }
        let l = &self.loss;
        if [l.class, l.bbox, l.objectness].iter().any(|w| !w.is_finite() || *w < 0.0) {
            return bad("loss weights must be finite and non-negative".into());
        }
        Ok(())
    }
}
