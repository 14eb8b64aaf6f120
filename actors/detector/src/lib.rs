//! Detector actor: runs the detection model on camera frames, publishes `Detections` with
//! 3D centroids, swaps the classification head on `ModelUpdate`, and tracks the object during a
//! helix collection to crop the views sent to the learner.
//!
//! The model, centroid and tracker live in `hri-models` and `hri-vision`; this crate wires them:
//! [`engine`] (model + head swap), [`worker`] (the inference thread), [`collect`] (one helix
//! collection as a plain state machine), [`held`] (the self-filter for the object in hand), [`actor`] (the thin bus shell).

pub mod actor;
pub mod cli;
pub mod collect;
pub mod config;
pub mod engine;
pub mod error;
pub mod fixtures;
pub mod held;
pub mod worker;

pub use actor::{child_spec, DetectorActor, DetectorArgs, DetectorMsg, ACTOR_NAME};
pub use config::{DepthProposals, DetectorConfig, TrackerInit, DEFAULT_CHECKPOINT};
pub use engine::{Engine, UpdateOutcome};
pub use error::DetectorError;
pub use worker::StatsSnapshot;
