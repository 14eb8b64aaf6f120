//! The recognition net: fc6/fc7 over each bilinearly sampled box, a second objectness and
//! box regression, and the class head whose rows the Learner extends one class at a time.

use serde::{Deserialize, Serialize};
use tch::nn::Path;
use tch::{Kind, Tensor};

use crate::config::{DescriptorConfig, ModelConfig};
use crate::error::ModelError;
use crate::layers::{Conv, Fc, PAPER_INIT};

/// The class layer as plain numbers: `rows` outputs (row 0 = background, row i = class i)
/// over `cols` fc7 features, row-major; the paper's column theta_i is row i here.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeadWeights {
    pub rows: usize,
    pub cols: usize,
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

impl HeadWeights {
    /// Checks that the buffers match `rows x cols` and `rows`, values finite, >= 2 rows.
    pub fn validate(&self) -> Result<(), ModelError> {
        if self.rows < 2 {
            return Err(ModelError::InvalidHead(format!("{} rows: need background plus one class", self.rows)));
        }
        if self.weight.len() != self.rows * self.cols || self.bias.len() != self.rows {
            return Err(ModelError::InvalidHead(format!(
                "{}x{} head with {} weights and {} biases",
                self.rows,
                self.cols,
                self.weight.len(),
                self.bias.len()
            )));
        }
        if self.weight.iter().chain(&self.bias).any(|v| !v.is_finite()) {
            return Err(ModelError::InvalidHead("non-finite weight".into()));
        }
        Ok(())
    }

    /// Number of object classes (rows minus background).
    pub fn num_classes(&self) -> usize {
        self.rows.saturating_sub(1)
    }

    /// Appends the row of a new class (one-vs-all column theta_{n+1} of the paper).
    pub fn append_class(&mut self, weight: &[f32], bias: f32) -> Result<(), ModelError> {
        if weight.len() != self.cols {
            return Err(ModelError::InvalidHead(format!("new row has {} weights, head has {} cols", weight.len(), self.cols)));
        }
        self.weight.extend_from_slice(weight);
        self.bias.push(bias);
        self.rows += 1;
        Ok(())
    }

    /// Removes the row of class `index` (1-based; background stays): the classes after it move
    /// up one row.
    pub fn remove_class(&mut self, index: usize) -> Result<(), ModelError> {
        if index == 0 || index >= self.rows {
            return Err(ModelError::InvalidHead(format!("no class row {index} in a head of {} rows", self.rows)));
        }
        if self.rows <= 2 {
            return Err(ModelError::InvalidHead("the last class cannot be removed: a head keeps background plus one class".into()));
        }
        self.weight.drain(index * self.cols..(index + 1) * self.cols);
        self.bias.remove(index);
        self.rows -= 1;
        Ok(())
    }

    /// The row of class `index` (0 = background).
    pub fn row(&self, index: usize) -> Option<&[f32]> {
        (index < self.rows).then(|| &self.weight[index * self.cols..(index + 1) * self.cols])
    }
}

/// Outputs of the recognition net for N regions.
#[derive(Debug)]
pub struct RegionOutputs {
    /// (N, D) class-head input: fc7, then the descriptor when configured.
    pub features: Tensor,
    /// (N,) second objectness logits.
    pub objectness: Tensor,
    /// (N, 4) second box deltas, relative to the regions.
    pub deltas: Tensor,
    /// (N, rows) class logits, column 0 = background.
    pub logits: Tensor,
}

/// fc6 -> ReLU -> fc7 -> ReLU, then objectness, box and class layers.
#[derive(Debug)]
pub struct RecognitionNet {
    reduce: Option<Conv>,
    /// 1x1 convs on the trunk's stride-8 and stride-4 maps (`fine_channels`, `finest_channels`).
    fine: Option<Conv>,
    finest: Option<Conv>,
    fc6: Fc,
    fc7: Fc,
    objectness: Fc,
    deltas: Fc,
    head_weight: Tensor,
    head_bias: Tensor,
    dropout: f64,
    grid: i64,
    descriptor: DescriptorConfig,
}

impl RecognitionNet {
    /// `num_classes` object classes plus background.
    pub fn new(p: &Path, cfg: &ModelConfig, num_classes: usize) -> Result<Self, ModelError> {
        let c = cfg.trunk_channels();
        let reduce = match cfg.reduce_channels {
            Some(r) => Some(Conv::new(&(p / "reduce"), c, r, 1, 1, 0, cfg.hidden_init())?),
            None => None,
        };
        let branch = |name: &str, c_in: i64, c: Option<i64>| c.map(|c| Conv::new(&(p / name), c_in, c, 1, 1, 0, cfg.hidden_init())).transpose();
        let fine = branch("fine", cfg.trunk_fine_channels(), cfg.fine_channels)?;
        let finest = branch("finest", cfg.trunk_finest_channels(), cfg.finest_channels)?;
        let d_in = cfg.sampled_channels() * cfg.grid * cfg.grid;
        let [d6, d7] = cfg.fc_dims;
        let cls = p / "cls";
        Ok(RecognitionNet {
            reduce,
            fine,
            finest,
            fc6: Fc::new(&(p / "fc6"), d_in, d6, cfg.hidden_init())?,
            fc7: Fc::new(&(p / "fc7"), d6, d7, cfg.hidden_init())?,
            objectness: Fc::new(&(p / "objectness"), d7, 1, PAPER_INIT)?,
            deltas: Fc::new(&(p / "deltas"), d7, 4, PAPER_INIT)?,
            head_weight: cls.f_var("weight", &[num_classes as i64 + 1, cfg.feature_dim()], PAPER_INIT)?,
            head_bias: cls.f_var("bias", &[num_classes as i64 + 1], tch::nn::Init::Const(0.0))?,
            dropout: cfg.dropout,
            grid: cfg.grid,
            descriptor: cfg.descriptor,
        })
    }

    pub fn grid(&self) -> i64 {
        self.grid
    }

    /// The feature map the boxes are sampled from (after the optional 1x1 reduction).
    pub fn sampling_map(&self, trunk_features: &Tensor) -> Result<Tensor, ModelError> {
        match &self.reduce {
            Some(r) => Ok(r.forward(trunk_features)?.f_relu()?),
            None => Ok(trunk_features.shallow_clone()),
        }
    }

    /// The stride-8 and stride-4 maps sampled beside it, where configured.
    pub fn fine_maps(&self, levels: &crate::trunk::Levels) -> Result<(Option<Tensor>, Option<Tensor>), ModelError> {
        let map = |conv: &Option<Conv>, x: &Tensor| -> Result<Option<Tensor>, ModelError> {
            match conv {
                Some(c) => Ok(Some(c.forward(x)?.f_relu()?)),
                None => Ok(None),
            }
        };
        Ok((map(&self.fine, &levels.s8)?, map(&self.finest, &levels.s4)?))
    }

    /// fc7 features of (N, C, G, G) sampled boxes.
    pub fn fc7(&self, sampled: &Tensor, train: bool) -> Result<Tensor, ModelError> {
        let x = sampled.f_flatten(1, -1)?;
        let x = self.fc6.forward(&x)?.f_relu()?.f_dropout(self.dropout, train)?;
        Ok(self.fc7.forward(&x)?.f_relu()?.f_dropout(self.dropout, train)?)
    }

    /// fc7, with the descriptor of `described` (the (N, C, G, G) boxes it is pooled from;
    /// `sampled` itself for the sampling source) appended when one is configured.
    pub fn features(&self, sampled: &Tensor, described: Option<&Tensor>, train: bool) -> Result<Tensor, ModelError> {
        let f = self.fc7(sampled, train)?;
        let d = self.descriptor;
        if d.pool == 0 {
            return Ok(f);
        }
        let x = described.unwrap_or(sampled);
        let p = x.f_adaptive_avg_pool2d([d.pool, d.pool])?.f_flatten(1, -1)?;
        let norm = p.f_norm_scalaropt_dim(2, [1i64].as_slice(), true)?.f_clamp_min(1e-6)?;
        let p = p.f_div(&norm)?.f_mul_scalar(d.scale)?;
        Ok(Tensor::f_cat(&[f, p], 1)?)
    }

    /// Class logits (N, rows) of class-head inputs.
    pub fn logits(&self, features: &Tensor) -> Result<Tensor, ModelError> {
        Ok(features.f_linear(&self.head_weight, Some(&self.head_bias))?)
    }

    pub fn forward(&self, sampled: &Tensor, described: Option<&Tensor>, train: bool) -> Result<RegionOutputs, ModelError> {
        let features = self.features(sampled, described, train)?;
        let fc7 = features.f_narrow(1, 0, self.fc7_dim())?;
        let objectness = self.objectness.forward(&fc7)?.f_squeeze_dim(1)?;
        let deltas = self.deltas.forward(&fc7)?;
        let logits = self.logits(&features)?;
        Ok(RegionOutputs { features, objectness, deltas, logits })
    }

    pub fn feature_dim(&self) -> usize {
        self.head_weight.size()[1] as usize
    }

    /// Width of fc7 (the first columns of the class-head input).
    pub fn fc7_dim(&self) -> i64 {
        self.fc7.weight.size()[0]
    }

    pub fn num_classes(&self) -> usize {
        (self.head_weight.size()[0] as usize).saturating_sub(1)
    }

    /// The head tensors (weight (rows, D), bias (rows)).
    pub fn head_tensors(&self) -> (&Tensor, &Tensor) {
        (&self.head_weight, &self.head_bias)
    }

    pub fn head(&self) -> Result<HeadWeights, ModelError> {
        let w = self.head_weight.f_detach()?.f_to_device(tch::Device::Cpu)?.f_to_kind(Kind::Float)?;
        let b = self.head_bias.f_detach()?.f_to_device(tch::Device::Cpu)?.f_to_kind(Kind::Float)?;
        let rows = w.size()[0] as usize;
        let cols = w.size()[1] as usize;
        Ok(HeadWeights {
            rows,
            cols,
            weight: Vec::<f32>::try_from(w.f_reshape([-1])?)?,
            bias: Vec::<f32>::try_from(b)?,
        })
    }

    /// Replaces the head (any number of rows, `cols` must equal the feature dimension).
    /// The new tensors are not trainable; the rest of the net is untouched.
    pub fn set_head(&mut self, head: &HeadWeights) -> Result<(), ModelError> {
        head.validate()?;
        if head.cols != self.feature_dim() {
            return Err(ModelError::InvalidHead(format!("{} cols, feature dim is {}", head.cols, self.feature_dim())));
        }
        let device = self.head_weight.device();
        let w = Tensor::from_slice(&head.weight).f_view([head.rows as i64, head.cols as i64])?.f_to_device(device)?;
        let b = Tensor::from_slice(&head.bias).f_to_device(device)?;
        if w.size() == self.head_weight.size() {
            tch::no_grad(|| -> Result<(), ModelError> {
                self.head_weight.f_copy_(&w)?;
                self.head_bias.f_copy_(&b)?;
                Ok(())
            })?;
        } else {
            self.head_weight = w;
            self.head_bias = b;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn removing_a_class_row_moves_the_later_rows_up_and_keeps_background() {
        let mut h = HeadWeights { rows: 4, cols: 2, weight: vec![0.0, 0.0, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5], bias: vec![0.0, 1.0, 2.0, 3.0] };
        h.remove_class(2).expect("remove");
        assert_eq!((h.rows, h.weight.clone(), h.bias.clone()), (3, vec![0.0, 0.0, 1.0, 1.5, 3.0, 3.5], vec![0.0, 1.0, 3.0]));
        assert!(h.validate().is_ok());
        assert!(h.remove_class(0).is_err(), "background stays");
        assert!(h.remove_class(3).is_err(), "no such row");
        h.remove_class(1).expect("remove");
        assert!(h.remove_class(1).is_err(), "the last class stays");
    }
}
