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
    /// Check a scenario script, list its steps, and render its table from the Kinect.
    Scenario {
        /// Scenario file; the built-in one named by --name when absent.
        #[arg(long)]
        file: Option<PathBuf>,
        /// Built-in scenario: fig1, correct_existing, ambiguous, not_on_table.
        #[arg(long, default_value = crate::scenario::DEFAULT_SCENARIO)]
        name: String,
        /// World seed (the scenario's own when absent).
        #[arg(long)]
        seed: Option<u64>,
        /// Write the table as seen by the Kinect (RGB | depth, GT boxes) to this PNG.
        #[arg(long)]
        out: Option<PathBuf>,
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
            let k = if size == 0 { Intrinsics::KINECT_V1 } else { Intrinsics::square(size) };
            crate::camera::check_intrinsics(&k)?;
            let world = World::random(seed, &WorldConfig { classes, ..Default::default() })?;
            let frame = Renderer::default().render(&world, &Camera::fixed(k));
            crate::image_io::write_preview(&out, &frame)?;
            for o in &frame.objects {
                println!("{:>3} {:<20} bbox {:?} visible {:.2}", o.class_id, o.class_name, o.bbox, o.visible_fraction);
            }
            Ok(())
        }
        SimCommand::Scenario { file, name, seed, out } => {
            let sc = match file {
                Some(f) => crate::scenario::Scenario::load(&f)?,
                None => crate::scenario::Scenario::builtin(&name)?,
            };
            let built = sc.scene.build(seed)?;
            println!("scenario {}: {}", sc.name, sc.description);
            for (n, o) in built.names.iter().zip(&built.world.objects) {
                let c = o.center();
                println!("  object {:<14} {:<12} at ({:.2}, {:.2})", n, o.class_name, c.x, c.y);
            }
            for r in &sc.rules {
                match &r.reply {
                    crate::scenario::Reply::Say(t) => println!("  rule: on a line with {:?} say {:?}", r.when.all, t),
                    crate::scenario::Reply::Confirm(o) => println!("  rule: on a line with {:?} answer whether the arm points at the {o}", r.when.all),
                    crate::scenario::Reply::Name { dont_know } => {
                        println!("  rule: on a line with {:?} name what the arm points at (not: {dont_know:?})", r.when.all)
                    }
                }
            }
            for (i, st) in sc.steps.iter().enumerate() {
                println!("  {:>2}. {}", i + 1, st.describe());
            }
            if let Some(out) = out {
                let frame = Renderer::default().render(&built.world, &Camera::kinect());
                crate::image_io::write_preview(&out, &frame)?;
                println!("table written to {}", out.display());
            }
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenario_command_checks_files_and_renders_the_table() {
        let dir = tempfile::tempdir().expect("tempdir");
        let png = dir.path().join("table.png");
        run(SimCommand::Scenario { file: None, name: "not_on_table".into(), seed: None, out: Some(png.clone()) }).expect("built-in runs");
        assert!(std::fs::metadata(&png).expect("png written").len() > 1000);
        let bad = dir.path().join("bad.toml");
        std::fs::write(&bad, "name = \"b\"\n[[step]]\npoint = \"unicorn\"\n").expect("write");
        let e = run(SimCommand::Scenario { file: Some(bad), name: String::new(), seed: None, out: None }).expect_err("rejected");
        assert!(e.to_string().contains("unicorn"), "{e}");
        let e = run(SimCommand::Scenario { file: None, name: "nope".into(), seed: None, out: None }).expect_err("unknown");
        assert!(e.to_string().contains("built-in"), "{e}");
    }
}
