//! Command line of `hri sim`.

use crate::camera::{Camera, Intrinsics};
use crate::render::Renderer;
use crate::world::{ClassSet, World, WorldConfig};
use crate::SimError;
use clap::Subcommand;
use std::path::PathBuf;

/// `hri sim ...` subcommands.
#[derive(Debug, Clone, Subcommand)]
pub enum SimCommand {
    /// Render one frame of a random world from the fixed camera: RGB | depth with boxes.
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
