//! WamController: the fixed-rate control loop over a backend and the arm actor; the planning it
//! runs (kinematics, trajectories, motions) is `hri-kinematics`, re-exported here.
//!
//! [`control`] runs the 500 Hz loop on its own OS thread over a [`backend::Backend`];
//! [`runtime`] owns it across actor restarts and applies the queue and stop rules of
//! [`admission`] (plain functions, unit-tested); [`actor`]
//! puts it on the bus (the thin ractor shell, [`actor::child_spec`]) through [`wire`];
//! [`config`] is its settings; [`cli`] is `hri arm ...`.

pub mod actor;
pub mod admission;
pub mod backend;
pub mod cli;
pub mod config;
pub mod control;
pub mod error;
/// Compiled for the crate's own tests too, so CI checks that the skeleton still builds.
#[cfg(any(test, feature = "libbarrett-skeleton"))]
pub mod libbarrett;
pub mod runtime;
pub mod wire;

pub use hri_kinematics::{kinematics, motion, trajectory, PlanError};

pub use actor::{child_spec, child_spec_with, WamArgs, WamController, WamMsg, ACTOR_NAME};
pub use config::{BackendKind, BasePose, QueueRule, SimParams, WamActorConfig};
pub use runtime::{SharedController, WamRuntime};
pub use backend::{Backend, BackendError, SimArm, SimArmConfig};
pub use control::{
    spawn, ArmEvent, ArmState, ArmStatus, ControlConfig, ControlCore, ControllerHandle,
    ControllerOutputs, LoopStats,
};
pub use error::WamError;
pub use hri_kinematics::kinematics::{EndFrame, IkGoal, IkOptions, Joints, Orientation, WamModel, DOF};
pub use hri_kinematics::motion::{
    CollectSearch, HelixChoice, HelixSpec, Marker, MarkerKind, Motion, Plan, Planner,
    PlannerConfig, ViewPose,
};
pub use hri_kinematics::trajectory::{time_parameterize, Limits, Trajectory, Waypoint};
