//! Convolutional trunks (stride 16, with their stride-4 and -8 maps for thin objects): torchvision's VGG-16 `features[:30]` and a compact CNN.

use tch::nn::Path;
use tch::Tensor;

use crate::config::{ModelConfig, TrunkKind};
use crate::error::ModelError;
use crate::layers::{Conv, HE_INIT};

/// VGG-16 configuration "D": conv widths, `0` marks a 2x2 max-pool.
const VGG16_LAYERS: [i64; 17] = [64, 64, 0, 128, 128, 0, 256, 256, 256, 0, 512, 512, 512, 0, 512, 512, 512];

/// torchvision's `vgg16().features[:30]`: 13 3x3 convs with ReLU and 4 max-pools, ending at
/// conv5_3 + ReLU. Parameters are `features.<index>.weight|bias` with torchvision's indices.
#[derive(Debug)]
pub struct Vgg16Trunk {
    /// (index in torchvision's Sequential, conv); a pool follows the ReLU where the next
    /// index jumps by 3.
    convs: Vec<(usize, Conv)>,
}

impl Vgg16Trunk {
    /// `p` is the path the `features` block hangs from (e.g. `root / "trunk"`).
    pub fn new(p: &Path) -> Result<Self, ModelError> {
        let f = p / "features";
        let mut convs = Vec::new();
        let mut index = 0usize;
        let mut c_in = 3;
        for &c in &VGG16_LAYERS {
            if c == 0 {
                index += 1;
            } else {
                convs.push((index, Conv::new(&(&f / index), c_in, c, 3, 1, 1, HE_INIT)?));
                c_in = c;
                index += 2;
            }
        }
        Ok(Vgg16Trunk { convs })
    }

    /// Parameter names in torchvision's `features` state_dict.
    pub fn torchvision_names() -> Vec<String> {
        let mut names = Vec::new();
        let mut index = 0usize;
        for &c in &VGG16_LAYERS {
            if c == 0 {
                index += 1;
            } else {
                names.push(format!("features.{index}.weight"));
                names.push(format!("features.{index}.bias"));
                index += 2;
            }
        }
        names
    }

    /// conv3_3 (stride 4), conv4_3 (stride 8) and conv5_3 (stride 16), each after its ReLU.
    pub fn forward_levels(&self, x: &Tensor) -> Result<Levels, ModelError> {
        let mut x = x.shallow_clone();
        let mut prev: Option<usize> = None;
        let mut pooled = Vec::new();
        for (index, conv) in &self.convs {
            if let Some(p) = prev {
                if *index == p + 3 {
                    pooled.push(x.shallow_clone());
                    x = x.f_max_pool2d([2, 2], [2, 2], [0, 0], [1, 1], false)?;
                }
            }
            x = conv.forward(&x)?.f_relu()?;
            prev = Some(*index);
        }
        let at = |i: usize| pooled.get(i).map(|t| t.shallow_clone()).unwrap_or_else(|| x.shallow_clone());
        Ok(Levels { s4: at(2), s8: at(3), s16: x.shallow_clone() })
    }
}

/// A trunk's feature maps at strides 4, 8 and 16.
#[derive(Debug)]
pub struct Levels {
    pub s4: Tensor,
    pub s8: Tensor,
    pub s16: Tensor,
}

/// Compact CPU trunk: six 3x3 convs with ReLU, four of them stride 2 (total stride 16),
/// widths w, 2w, 4w, 4w, 8w, 8w.
#[derive(Debug)]
pub struct CompactTrunk {
    convs: Vec<Conv>,
}

impl CompactTrunk {
    pub fn new(p: &Path, width: i64) -> Result<Self, ModelError> {
        let spec = [(width, 2), (2 * width, 2), (4 * width, 2), (4 * width, 1), (8 * width, 2), (8 * width, 1)];
        let mut convs = Vec::new();
        let mut c_in = 3;
        for (i, (c, s)) in spec.into_iter().enumerate() {
            convs.push(Conv::new(&(p / format!("conv{}", i + 1)), c_in, c, 3, s, 1, HE_INIT)?);
            c_in = c;
        }
        Ok(CompactTrunk { convs })
    }

    /// conv2 (stride 4, 2w channels), conv4 (stride 8, 4w) and conv6 (stride 16, 8w).
    pub fn forward_levels(&self, x: &Tensor) -> Result<Levels, ModelError> {
        let mut x = x.shallow_clone();
        let mut taps = Vec::new();
        for conv in &self.convs {
            x = conv.forward(&x)?.f_relu()?;
            taps.push(x.shallow_clone());
        }
        let at = |i: usize| taps.get(i).map(|t| t.shallow_clone()).unwrap_or_else(|| x.shallow_clone());
        Ok(Levels { s4: at(1), s8: at(3), s16: x.shallow_clone() })
    }
}

/// Either trunk, chosen by the config.
#[derive(Debug)]
pub enum Trunk {
    Compact(CompactTrunk),
    Vgg16(Vgg16Trunk),
}

impl Trunk {
    pub fn new(p: &Path, cfg: &ModelConfig) -> Result<Self, ModelError> {
        Ok(match cfg.trunk {
            TrunkKind::Compact => Trunk::Compact(CompactTrunk::new(p, cfg.compact_width)?),
            TrunkKind::Vgg16 => Trunk::Vgg16(Vgg16Trunk::new(p)?),
        })
    }

    /// The stride-16 feature map.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor, ModelError> {
        Ok(self.forward_levels(x)?.s16)
    }

    /// The stride-4, -8 and -16 maps.
    pub fn forward_levels(&self, x: &Tensor) -> Result<Levels, ModelError> {
        match self {
            Trunk::Compact(t) => t.forward_levels(x),
            Trunk::Vgg16(t) => t.forward_levels(x),
        }
    }
}
