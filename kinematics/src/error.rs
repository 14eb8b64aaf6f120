//! Typed errors of planning: every rejection of a pose, joint vector or motion carries its reason.

/// Why a kinematic query or a motion request was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// A NaN or infinite number in a target, joint vector or parameter.
    #[error("non-finite value in {what}")]
    NonFinite { what: String },
    /// A joint vector has the wrong number of entries.
    #[error("expected {expected} joint values, got {got}")]
    WrongDof { expected: usize, got: usize },
    /// A joint value lies outside Barrett's joint limits (never clamped).
    #[error("joint {joint} = {value:.4} rad is outside [{lower:.4}, {upper:.4}]")]
    OutOfLimits {
        joint: usize,
        value: f64,
        lower: f64,
        upper: f64,
    },
    /// No joint configuration reaches the pose within tolerance.
    #[error("unreachable: {reason} (best position error {position_error_m:.4} m, orientation error {orientation_error_deg:.2} deg)")]
    Unreachable {
        reason: String,
        position_error_m: f64,
        orientation_error_deg: f64,
    },
    /// The target lies behind the arm's base (negative x in the base frame).
    #[error("target ({x:.3}, {y:.3}, {z:.3}) m is behind the robot")]
    BehindRobot { x: f64, y: f64, z: f64 },
    /// The target lies outside the arm's reachable workspace above the table.
    #[error("target ({x:.3}, {y:.3}, {z:.3}) m is out of the workspace: {reason}")]
    OutOfWorkspace {
        x: f64,
        y: f64,
        z: f64,
        reason: String,
    },
    /// A helix view or waypoint cannot be reached inside the joint limits.
    #[error("helix rejected at waypoint {waypoint} (view {view:?}): {reason}")]
    HelixInfeasible {
        waypoint: usize,
        view: Option<usize>,
        reason: String,
    },
    /// No helix around the object, nor an arc of one with enough views, is reachable: says how
    /// many views the best arc had and what stopped the other waypoints.
    #[error("the best reachable arc has {views} of {asked} helix views ({needed} needed): {reason}")]
    CollectionInfeasible {
        views: usize,
        asked: usize,
        needed: usize,
        reason: String,
    },
    /// A motion parameter is out of its documented range.
    #[error("invalid argument {name}: {reason}")]
    InvalidArgument { name: String, reason: String },
    /// A trajectory could not be timed within the velocity/acceleration/speed limits.
    #[error("trajectory infeasible: {reason}")]
    TrajectoryInfeasible { reason: String },
}

/// Checks that every entry of `values` is finite, naming `what` otherwise.
pub fn ensure_finite(what: &str, values: &[f64]) -> Result<(), PlanError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(PlanError::NonFinite {
            what: what.to_string(),
        })
    }
}
