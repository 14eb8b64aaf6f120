//! Workbench simulator: object catalog, world, RGB-D renderer, simulated person, and
//! COCO-format dataset generation; everything is seeded. Plain code with no bus: the actors that
//! put the world and the person on the bus (for `hri demo`) are in `hri-sim-actors`.
//!
//! Frames: the world has z up with the table top at z = 0 and the arm's base at the origin;
//! cameras use the optical convention (+z along the optical axis, +x right, +y down) and a
//! camera pose maps camera to world coordinates.

pub mod camera;
pub mod catalog;
pub mod cli;
pub mod dataset;
pub mod geometry;
pub mod image_io;
pub mod material;
pub mod person;
pub mod render;
pub mod scenario;
pub mod scene;
pub mod sim_world;
pub mod tables;
pub mod transcript;
pub mod wire;
pub mod world;

pub use camera::{helix_views, look_at, Camera, Intrinsics};
pub use catalog::{base_classes, novel_classes, ClassInfo, CLASSES, CONFUSABLE_PAIRS};
pub use person::{Person, Skeleton};
pub use render::{Frame, GtObject, RenderConfig, Renderer, RgbdImage};
pub use world::{ClassSet, World, WorldConfig};
pub use scenario::{Scenario, ScenarioError, Step, BUILTIN, DEFAULT_SCENARIO};
pub use scene::{SceneObject, SceneSpec};
pub use sim_world::{GroundTruth, HandedOver, ObjectTruth, Place, SimWorld};
pub use transcript::{Entry, Outcome, Who};

/// Errors of the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A configuration value is out of range.
    #[error("invalid configuration: {0}")]
    InvalidConfig(String),
    /// A class id not in the catalog.
    #[error("unknown class id {0}")]
    UnknownClass(u32),
    /// Filesystem error with the path involved.
    #[error("i/o error on {path}: {source}")]
    Io {
        /// File or directory.
        path: std::path::PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// PNG encoding failed.
    #[error("png encoding of {path}: {source}")]
    Png {
        /// File written.
        path: std::path::PathBuf,
        /// Cause.
        #[source]
        source: png::EncodingError,
    },
    /// A scenario script cannot be used.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A COCO file is malformed or inconsistent.
    #[error(transparent)]
    Coco(#[from] hri_coco::CocoError),
}
