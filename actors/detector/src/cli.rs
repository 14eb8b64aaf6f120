//! `hri detector ...`: run the detector on an image file, outside the bus.

use std::path::PathBuf;
use std::time::Instant;

use clap::Subcommand;
use hri_protocol::{CameraFrame, CameraId, Intrinsics};
use nalgebra::Isometry3;

use crate::config::{DetectorConfig, DEFAULT_CHECKPOINT};
use crate::engine::Engine;
use crate::error::DetectorError;

/// Detector commands.
#[derive(Debug, Clone, Subcommand)]
pub enum DetectorCmd {
    /// Detect objects in a PNG image and print them as JSON (no depth, so no centroids).
    Detect {
        /// 8-bit RGB(A) PNG.
        image: PathBuf,
        /// Checkpoint (`.safetensors` with its `.json` sidecar beside it).
        #[arg(long, default_value = DEFAULT_CHECKPOINT)]
        weights: PathBuf,
        /// Smallest class probability reported.
        #[arg(long, default_value_t = 0.5)]
        threshold: f32,
        /// libtorch threads.
        #[arg(long, default_value_t = 2)]
        threads: usize,
    },
}

/// Runs one detector command.
pub fn run(cmd: DetectorCmd) -> Result<(), DetectorError> {
    match cmd {
        DetectorCmd::Detect { image, weights, threshold, threads } => {
            let cfg = DetectorConfig { checkpoint: weights, score_threshold: threshold, threads, ..DetectorConfig::default() };
            cfg.validate()?;
            hri_models::detector::init_threads(threads);
            let engine = Engine::load(&cfg)?;
            let img = hri_models::RgbImage::read_png(&image)?;
            let (w, h) = (f64::from(img.width), f64::from(img.height));
            let k = Intrinsics { width: img.width, height: img.height, fx: 525.0, fy: 525.0, cx: w / 2.0, cy: h / 2.0 };
            let frame = CameraFrame {
                camera: CameraId::Kinect,
                frame_id: 0,
                stamp_ns: 0,
                intrinsics: k,
                pose: Isometry3::identity(),
                rgb: img.data,
                depth_mm: Vec::new(),
            };
            let start = Instant::now();
            let dets = engine.detect(frame)?;
            let ms = start.elapsed().as_secs_f64() * 1e3;
            let text = serde_json::to_string_pretty(&dets.detections).map_err(|e| DetectorError::Frame(e.to_string()))?;
            println!("{text}");
            eprintln!("{} detections in {ms:.1} ms", dets.detections.len());
            Ok(())
        }
    }
}
