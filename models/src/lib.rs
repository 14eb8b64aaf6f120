//! Detection networks in tch: the trunk, the DenseCap localization layer, the recognition net,
//! the incremental one-vs-all head, training, metrics and COCO-format datasets.

pub mod anchors;
pub mod boxes;
pub mod checkpoint;
pub mod cli;
pub mod config;
pub mod dataset;
pub mod detector;
pub mod error;
pub mod files;
pub mod image;
pub mod layers;
pub mod localization;
pub mod loss;
pub mod metrics;
pub mod model;
pub mod recognition;
pub mod train;
pub mod trunk;

pub use boxes::BBox;
pub use checkpoint::ClassEntry;
pub use config::{DescriptorConfig, DescriptorSource, DetectOptions, ModelConfig, TrunkKind};
pub use detector::{Detection, Detector};
pub use error::ModelError;
pub use image::RgbImage;
pub use model::DetectorNet;
pub use recognition::HeadWeights;
