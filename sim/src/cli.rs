//! Command line of `hri sim`.

use crate::camera::{Camera, Intrinsics};
use crate::dataset::{self, DatasetConfig, Views};
use crate::render::Renderer;
use crate::world::{ClassSet, World, WorldConfig};
use crate::SimError;
use clap::Subcommand;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

/// `hri sim ...` subcommands.
#[derive(Debug, Clone, Subcommand)]
pub enum SimCommand {
    /// Write a COCO-format RGB-D dataset: DIR/images, DIR/depth (16-bit mm), DIR/annotations.json.
    Dataset {
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
        /// Number of images.
        #[arg(long, default_value_t = 1000)]
        images: usize,
        /// Seed; the same seed gives byte-identical files.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Classes to draw objects from.
        #[arg(long, value_enum, default_value_t = ClassSet::Base)]
        classes: ClassSet,
        /// Square image side in pixels (the detector's input size).
        #[arg(long, default_value_t = 400)]
        size: u32,
        /// Random scenes, or eye-in-hand views of one object along a helix.
        #[arg(long, value_enum, default_value_t = Views::Scene)]
        views: Views,
    },
    /// Render one frame of a random world from the fixed camera: RGB | depth with GT boxes.
    Render {
        /// World seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output PNG.
        #[arg(long, default_value = "frame.png")]
        out: PathBuf,
        /// Classes to draw objects from.
        #[arg(long, value_enum, default_value_t = ClassSet::All)]
        classes: ClassSet,
        /// Image side in pixels (square, Kinect field of view); 0 = Kinect 640x480.
        #[arg(long, default_value_t = 0)]
        size: u32,
    },
}

/// Runs a `hri sim` subcommand.
pub fn run(cmd: SimCommand) -> Result<(), SimError> {
    match cmd {
        SimCommand::Dataset { out, images, seed, classes, size, views } => {
            let cfg = DatasetConfig { out, images, seed, classes, size, views };
            let bar = ProgressBar::new(images as u64);
            if let Ok(style) = ProgressStyle::with_template("{bar:40} {pos}/{len} images {per_sec} eta {eta}") {
                bar.set_style(style);
            }
            let t = std::time::Instant::now();
            let summary = dataset::generate(&cfg, Some(&bar))?;
            bar.finish();
            println!(
                "wrote {} images, {} annotations to {} in {:.1} s",
                summary.images,
                summary.annotations,
                cfg.out.display(),
                t.elapsed().as_secs_f64()
            );
            Ok(())
        }
        SimCommand::Render { seed, out, classes, size } => {
            let k = if size == 0 { Intrinsics::kinect() } else { Intrinsics::square(size) };
            k.validate()?;
            let world = World::random(seed, &WorldConfig { classes, ..Default::default() })?;
            let frame = Renderer::default().render(&world, &Camera::fixed(k));
            crate::image_io::write_preview(&out, &frame)?;
            for o in &frame.objects {
                println!("{:>3} {:<20} bbox {:?} visible {:.2}", o.class_id, o.class_name, o.bbox, o.visible_fraction);
            }
            Ok(())
        }
    }
}
