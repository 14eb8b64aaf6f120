//! Settings of the WamController actor: base pose, simulated arm, publish rate, queue rule and
//! timeouts, all defaulted and checked before anything starts.

use hri_kinematics::kinematics::{Frame, Joints, WamModel, DOF, HOME, SHOULDER_HEIGHT};
use hri_kinematics::PlanError;
use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::backend::{Backend, SimArm, SimArmConfig};
use crate::control::ControlConfig;
use crate::error::WamError;

/// How a motion request meets one that is running.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QueueRule {
    /// Stop the running motion, wait for rest, run the new one from there.
    Preempt,
    /// Run the new motion after the ones already accepted.
    Queue,
}

/// Pose of the arm's base (shoulder) frame in the world: position and yaw about world z.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BasePose {
    /// Shoulder position in the world (m); the default stands it 0.346 m above the table origin.
    pub xyz: [f64; 3],
    /// Rotation about the world z axis (rad).
    pub yaw: f64,
}

impl Default for BasePose {
    fn default() -> Self {
        Self {
            xyz: [0.0, 0.0, SHOULDER_HEIGHT],
            yaw: 0.0,
        }
    }
}

/// Parameters of the simulated arm backend.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimParams {
    /// Time constant of the first-order joint tracking (s).
    pub time_constant: f64,
    /// Standard deviation of joint measurement noise (rad).
    pub noise_std: f64,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for SimParams {
    fn default() -> Self {
        let d = SimArmConfig::default();
        Self {
            time_constant: d.time_constant,
            noise_std: d.noise_std,
            seed: d.seed,
        }
    }
}

/// Which arm the actor drives when none is passed in ([`SharedController::with_backend`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BackendKind {
    /// The simulated arm of `[sim]` below (a real driver is passed in by the binary that links it).
    #[default]
    Sim,
}

/// Settings of the WamController actor (serde, every field defaulted).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WamActorConfig {
    /// The arm driven when the actor is given none (`sim`).
    pub backend: BackendKind,
    pub base: BasePose,
    /// Joints the simulated arm starts at (rad); defaults to libbarrett's home.
    pub initial_joints: [f64; DOF],
    pub sim: SimParams,
    /// `ArmState` publish rate (Hz), 100..=500; the loop sends every `floor(500 / rate)` ticks.
    pub state_rate_hz: f64,
    pub queue: QueueRule,
    /// Motions allowed to wait behind the running one under [`QueueRule::Queue`].
    pub max_queued: usize,
    /// How long a caller waits for the reply to a motion request (ms).
    pub reply_timeout_ms: u64,
    /// How long a request waits for the arm to come to rest after a stop (ms).
    pub settle_timeout_ms: u64,
    /// SCHED_FIFO priority of the control thread; `None` keeps the normal scheduler.
    pub realtime_priority: Option<i32>,
    /// Period of the actor's bus-health status (ms).
    pub status_period_ms: u64,
}

impl Default for WamActorConfig {
    fn default() -> Self {
        Self {
            backend: BackendKind::Sim,
            base: BasePose::default(),
            initial_joints: HOME,
            sim: SimParams::default(),
            state_rate_hz: 125.0,
            queue: QueueRule::Preempt,
            max_queued: 4,
            reply_timeout_ms: 3000,
            settle_timeout_ms: 2000,
            realtime_priority: Some(50),
            status_period_ms: 1000,
        }
    }
}

pub(crate) fn invalid(name: &str, reason: impl Into<String>) -> WamError {
    WamError::Plan(PlanError::InvalidArgument { name: name.into(), reason: reason.into() })
}

impl WamActorConfig {
    /// Checks every field before anything starts.
    pub fn validate(&self) -> Result<(), WamError> {
        let base: Vec<f64> = self.base.xyz.iter().copied().chain([self.base.yaw]).collect();
        if !base.iter().all(|v| v.is_finite()) {
            return Err(PlanError::NonFinite { what: "base pose".into() }.into());
        }
        if !(100.0..=500.0).contains(&self.state_rate_hz) {
            return Err(invalid("state_rate_hz", format!("{} not in [100, 500]", self.state_rate_hz)));
        }
        let s = &self.sim;
        if !(s.time_constant.is_finite() && (0.0..=1.0).contains(&s.time_constant)) {
            return Err(invalid("sim.time_constant", format!("{} s not in [0, 1]", s.time_constant)));
        }
        if !(s.noise_std.is_finite() && (0.0..=0.01).contains(&s.noise_std)) {
            return Err(invalid("sim.noise_std", format!("{} rad not in [0, 0.01]", s.noise_std)));
        }
        let cap = ControlConfig::default().command_capacity;
        if self.max_queued == 0 || self.max_queued >= cap {
            return Err(invalid("max_queued", format!("{} not in 1..{cap}", self.max_queued)));
        }
        if self.reply_timeout_ms == 0 || self.settle_timeout_ms == 0 || self.status_period_ms == 0 {
            return Err(invalid("timeouts", "reply, settle and status periods must be positive"));
        }
        Ok(self.model().check_joints(&self.initial())?)
    }

    /// The arm model with this base pose.
    pub fn model(&self) -> WamModel {
        let mut m = WamModel::wam7();
        let rot: Matrix3<f64> = Rotation3::from_axis_angle(&Vector3::z_axis(), self.base.yaw).into_inner();
        m.world_from_base = Frame {
            rot,
            pos: Vector3::from(self.base.xyz),
        };
        m
    }

    /// The initial joints as a vector.
    pub fn initial(&self) -> Joints {
        Joints::from(self.initial_joints)
    }

    /// The control loop's settings.
    pub fn control(&self) -> ControlConfig {
        let d = ControlConfig::default();
        let ticks_per_s = 1.0 / d.period.as_secs_f64();
        let every = (ticks_per_s / self.state_rate_hz).floor().max(1.0) as u32;
        ControlConfig {
            state_every: every,
            realtime_priority: self.realtime_priority,
            ..d
        }
    }

    /// The backend of [`Self::backend`].
    pub fn build_backend(&self) -> Box<dyn Backend> {
        match self.backend {
            BackendKind::Sim => Box::new(SimArm::new(self.initial(), self.sim_config())),
        }
    }

    fn sim_config(&self) -> SimArmConfig {
        SimArmConfig {
            time_constant: self.sim.time_constant,
            noise_std: self.sim.noise_std,
            seed: self.sim.seed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn config_defaults_round_trip_and_unknown_fields_are_refused() {
        let d = WamActorConfig::default();
        assert!(d.validate().is_ok());
        assert_eq!(d.control().state_every, 4);
        let json = serde_json::to_string(&d).expect("serialise");
        let back: WamActorConfig = serde_json::from_str(&json).expect("parse");
        assert_eq!(back, d);
        let partial: WamActorConfig = serde_json::from_str(r#"{"queue": "queue", "sim": {"time_constant": 0.01}}"#).expect("partial");
        assert_eq!((partial.queue, partial.sim.time_constant, partial.state_rate_hz), (QueueRule::Queue, 0.01, 125.0));
        assert!(serde_json::from_str::<WamActorConfig>(r#"{"state_rate": 100}"#).is_err());
    }

    #[test]
    fn bad_configs_are_rejected() {
        let bad = [
            WamActorConfig { state_rate_hz: 50.0, ..Default::default() },
            WamActorConfig { state_rate_hz: f64::NAN, ..Default::default() },
            WamActorConfig { initial_joints: [0.0, 0.0, 0.0, 4.0, 0.0, 0.0, 0.0], ..Default::default() },
            WamActorConfig { base: BasePose { xyz: [0.0, f64::INFINITY, 0.3], yaw: 0.0 }, ..Default::default() },
            WamActorConfig { sim: SimParams { time_constant: -1.0, ..Default::default() }, ..Default::default() },
            WamActorConfig { max_queued: 0, ..Default::default() },
        ];
        for c in bad {
            assert!(c.validate().is_err(), "{c:?}");
        }
        assert_eq!(WamActorConfig { state_rate_hz: 100.0, ..Default::default() }.control().state_every, 5);
    }

    #[test]
    fn base_pose_moves_the_model() {
        let c = WamActorConfig { base: BasePose { xyz: [1.0, 0.5, 0.4], yaw: std::f64::consts::FRAC_PI_2 }, ..Default::default() };
        let m = c.model();
        let p = m.world_to_base(&Point3::new(1.0, 1.5, 0.4));
        assert!((p - Point3::new(1.0, 0.0, 0.0)).norm() < 1e-12, "{p}");
    }
}
