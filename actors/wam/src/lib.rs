//! WamController: Barrett WAM 7-DOF kinematics (DH parameters), time-parameterised motions
//! (point at, helix collection, pick, hand over) and a fixed-rate control loop over a backend.
//!
//! [`kinematics`], [`trajectory`], [`motion`] plan; [`control`] runs the 500 Hz loop on its
//! own OS thread over a [`backend::Backend`]; [`actor`] puts it on the bus (the thin ractor
//! shell, [`actor::child_spec`]); [`cli`] is `hri arm ...`.

pub mod actor;
pub mod backend;
pub mod cli;
pub mod control;
pub mod error;
pub mod kinematics;
pub mod motion;
pub mod trajectory;

pub use actor::{child_spec, BackendKind, QueueRule, WamActorConfig, WamController, ACTOR_NAME};
pub use backend::{Backend, BackendError, SimArm, SimArmConfig};
pub use control::{
    spawn, ArmEvent, ArmState, ArmStatus, ControlConfig, ControlCore, ControllerHandle,
    ControllerOutputs, LoopStats,
};
pub use error::WamError;
pub use kinematics::{EndFrame, IkGoal, IkOptions, Joints, Orientation, WamModel, DOF};
pub use motion::{
    CollectSearch, HelixChoice, HelixSpec, Marker, MarkerKind, Motion, Plan, Planner,
    PlannerConfig, ViewPose,
};
pub use trajectory::{time_parameterize, Limits, Trajectory, Waypoint};
