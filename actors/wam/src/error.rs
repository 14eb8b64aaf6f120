//! Typed errors of the WamController: a refused plan, a full queue, a gone control thread or a
//! failed backend, each with its reason.

use hri_kinematics::PlanError;

use crate::backend::BackendError;

/// Why a motion request or a controller command was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WamError {
    /// The pose, joint vector or motion cannot be planned.
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// The controller's bounded command queue is full.
    #[error("controller command queue is full")]
    QueueFull,
    /// The control thread has exited.
    #[error("controller is not running")]
    ControllerGone,
    /// The hardware or simulated backend failed.
    #[error("backend: {0}")]
    Backend(#[from] BackendError),
}
