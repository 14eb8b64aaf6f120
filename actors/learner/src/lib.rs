//! Learner actor: turns a `TeachRequest` into a new (or refined) one-vs-all column of the
//! classification layer, persists it, and publishes a `ModelUpdate`.
//!
//! The incremental head lives here rather than in `hri-models` (where DESIGN.md first put
//! it): only the learner trains heads, and `hri-models` stays the network.

pub mod actor;
pub mod classes;
pub mod config;
pub mod crops;
pub mod error;
pub mod export;
pub mod fsio;
pub mod head;
pub mod learner;
pub mod sampler;
pub mod store;

pub use actor::{child_spec, LearnerActor, LearnerArgs, LearnerMsg, ACTOR_NAME};
pub use config::{LearnerConfig, SamplerKind, SgdConfig};
pub use error::LearnerError;
pub use learner::{Learner, ModelState, Plan, TeachOutcome, VersionInfo};
pub use store::{Change, Lesson};
