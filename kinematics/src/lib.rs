//! Barrett WAM 7-DOF kinematics (DH parameters), time-parameterised trajectories and the motion
//! planner (point at, helix collection, pick, hand over): plain code with no bus or threads,
//! shared by the arm actor, `hri arm` and the benchmarks.

pub mod error;
pub mod kinematics;
pub mod motion;
pub mod trajectory;

pub use error::{ensure_finite, PlanError};
pub use kinematics::{EndFrame, IkGoal, IkOptions, Joints, Orientation, WamModel, DOF};
pub use motion::{
    CollectSearch, HelixChoice, HelixSpec, Marker, MarkerKind, Motion, Plan, Planner, PlannerConfig, ViewPose,
};
pub use trajectory::{time_parameterize, Limits, Trajectory, Waypoint};
