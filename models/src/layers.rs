//! Minimal conv and fully connected layers with fallible forwards; parameters are named
//! `<path>.weight` / `<path>.bias` like torchvision's state_dict.

use tch::nn::{Init, Path};
use tch::Tensor;

use crate::error::ModelError;

/// The paper's initialisation of new layers: N(0, 0.01) weights, zero bias.
pub const PAPER_INIT: Init = Init::Randn { mean: 0.0, stdev: 0.01 };

/// He initialisation for layers trained from scratch behind ReLUs (the compact trunk).
pub const HE_INIT: Init = tch::nn::init::DEFAULT_KAIMING_NORMAL;

/// A 2-D convolution with square kernel, stride and padding.
#[derive(Debug)]
pub struct Conv {
    pub weight: Tensor,
    pub bias: Tensor,
    pub stride: i64,
    pub padding: i64,
}

impl Conv {
    pub fn new(p: &Path, c_in: i64, c_out: i64, kernel: i64, stride: i64, padding: i64, init: Init) -> Result<Self, ModelError> {
        let weight = p.f_var("weight", &[c_out, c_in, kernel, kernel], init)?;
        let bias = p.f_var("bias", &[c_out], Init::Const(0.0))?;
        Ok(Conv { weight, bias, stride, padding })
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor, ModelError> {
        Ok(x.f_conv2d(&self.weight, Some(&self.bias), [self.stride, self.stride], [self.padding, self.padding], [1, 1], 1)?)
    }
}

/// A fully connected layer, weight (out, in).
#[derive(Debug)]
pub struct Fc {
    pub weight: Tensor,
    pub bias: Tensor,
}

impl Fc {
    pub fn new(p: &Path, d_in: i64, d_out: i64, init: Init) -> Result<Self, ModelError> {
        let weight = p.f_var("weight", &[d_out, d_in], init)?;
        let bias = p.f_var("bias", &[d_out], Init::Const(0.0))?;
        Ok(Fc { weight, bias })
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor, ModelError> {
        Ok(x.f_linear(&self.weight, Some(&self.bias))?)
    }
}
