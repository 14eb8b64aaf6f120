//! GestureTracker actor: builds the pointing ray from the head through the hand and picks
//! the detection whose 3D centroid lies closest to it.
//!
//! # The skeleton message (for external skeleton trackers)
//! Any skeleton tracker (a Kinect SDK/NiTE/OpenPose bridge, the simulator) feeds this actor by
//! publishing [`hri_protocol::Skeleton`] on `hri/<robot>/skeleton/body`
//! ([`hri_protocol::keys::skeleton`]) at its frame rate (15-30 Hz is plenty):
//! - `head`: centre of the head (between the eyes), and `hand`: tip of the pointing hand, both
//!   in the **world frame** (metres, z up, table top at z = 0): transform from the sensor
//!   frame with the sensor's calibrated pose before publishing.
//! - `confidence` in [0, 1]; frames under [`PointingConfig::min_confidence`] are ignored.
//! - `person_id` identifies the tracked person; `stamp_ns` is the capture time. Staleness is
//!   judged by the time of arrival (the tracker's clock may differ), so publish promptly.
//! - Non-finite joints or a hand within 1 mm of the head fail validation on the bus; a hand
//!   closer than [`PointingConfig::min_head_hand_m`] gives no ray here. A hand behind the head
//!   (a ray away from the table) finds nothing in front of the hand: `NothingThere`.
//!
//! # Answers
//! A [`hri_protocol::PointingRequest`] on `hri/<robot>/gesture/point` is answered with a
//! [`hri_protocol::PointingTarget`]: `Target` (the detection with the smallest angle between
//! the ray and the direction from the head to its centroid, beyond the hand, under
//! [`PointingConfig::threshold_deg`]), `Ambiguous` (the best candidate's posterior under a
//! Gaussian angular error of [`PointingConfig::noise_deg`] is below
//! [`PointingConfig::min_posterior`]: the robot should ask), `NothingThere`, or
//! `NoPerson` (no usable skeleton in the last [`PointingConfig::max_skeleton_age_ms`]).
//! The ray is the mean over the last [`PointingConfig::smooth_frames`] frames. A pointing pose
//! (arm raised) held for [`PointingConfig::steady_hold_ms`] also publishes a target with
//! `request_id: None`; answers to requests are published too, on `hri/<robot>/gesture/target`.

pub mod actor;
pub mod pointing;

pub use actor::{child_spec, GestureArgs, ACTOR_NAME, GestureConfig, GestureMsg, GestureTracker};
pub use pointing::{resolve, PointingConfig, Ray, SkeletonIssue, SkeletonWindow, SteadyPose};
