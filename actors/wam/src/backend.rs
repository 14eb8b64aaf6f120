//! Backends the control loop drives: the [`Backend`] trait and [`SimArm`], a simulated plant.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use hri_kinematics::kinematics::{Joints, DOF};

/// A backend failure (bus fault, safety-board fault, lost heartbeat).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BackendError {
    /// The arm stopped answering or reported a fault.
    #[error("arm fault: {0}")]
    Fault(String),
    /// A command was rejected by the backend.
    #[error("command rejected: {0}")]
    Rejected(String),
}

/// What the control loop needs from an arm.
///
/// A real WAM driver implements this over libbarrett (`ProductManager::getWam7()`): its own
/// 500 Hz real-time execution manager runs the joint-position PID of `wam7w.conf`;
/// `read_joints` returns `wam.getJointPositions()`, `command_joints` writes the set point that
/// `wam.trackReferenceSignal()` follows (with `qd` as velocity feed-forward), `set_hand`
/// drives the BarrettHand (`hand.close()/open()`). Calls come once per control tick from the
/// control thread and must not block longer than a fraction of the 2 ms period; a safety-board
/// fault or lost CAN heartbeat must surface as `BackendError::Fault`.
pub trait Backend: Send {
    /// Measured joint positions (rad).
    fn read_joints(&mut self) -> Result<Joints, BackendError>;
    /// Commands joint positions `q` with velocity feed-forward `qd` for the next `dt` seconds.
    fn command_joints(&mut self, q: &Joints, qd: &Joints, dt: f64) -> Result<(), BackendError>;
    /// Closes (`true`) or opens the hand.
    fn set_hand(&mut self, closed: bool) -> Result<(), BackendError>;
}

/// A boxed backend is a backend: the actor takes one through its arguments
/// ([`crate::runtime::SharedController::with_backend`]).
impl<B: Backend + ?Sized> Backend for Box<B> {
    fn read_joints(&mut self) -> Result<Joints, BackendError> {
        (**self).read_joints()
    }
    fn command_joints(&mut self, q: &Joints, qd: &Joints, dt: f64) -> Result<(), BackendError> {
        (**self).command_joints(q, qd, dt)
    }
    fn set_hand(&mut self, closed: bool) -> Result<(), BackendError> {
        (**self).set_hand(closed)
    }
}

/// Parameters of the simulated arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimArmConfig {
    /// Time constant (s) of the first-order joint tracking.
    pub time_constant: f64,
    /// Standard deviation (rad) of measurement noise on each joint; 0 for none.
    pub noise_std: f64,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for SimArmConfig {
    fn default() -> Self {
        Self {
            time_constant: 0.02,
            noise_std: 0.0,
            seed: 1,
        }
    }
}

/// Simulated WAM: each joint tracks its command as a first-order lag, measured with optional
/// seeded Gaussian noise. The simulator reads its state for the eye-in-hand camera pose.
#[derive(Debug, Clone)]
pub struct SimArm {
    config: SimArmConfig,
    q: Joints,
    hand_closed: bool,
    rng: ChaCha8Rng,
}

impl SimArm {
    /// A simulated arm at rest at `q0`.
    pub fn new(q0: Joints, config: SimArmConfig) -> Self {
        Self {
            config,
            q: q0,
            hand_closed: false,
            rng: ChaCha8Rng::seed_from_u64(config.seed),
        }
    }

    /// True joint positions (without measurement noise).
    pub fn joints(&self) -> Joints {
        self.q
    }

    /// Whether the hand is closed.
    pub fn hand_closed(&self) -> bool {
        self.hand_closed
    }

    fn gaussian(&mut self) -> f64 {
        let u1: f64 = self.rng.gen_range(f64::MIN_POSITIVE..1.0);
        let u2: f64 = self.rng.gen::<f64>();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

impl Backend for SimArm {
    fn read_joints(&mut self) -> Result<Joints, BackendError> {
        if self.config.noise_std > 0.0 {
            let mut m = self.q;
            for i in 0..DOF {
                m[i] += self.config.noise_std * self.gaussian();
            }
            Ok(m)
        } else {
            Ok(self.q)
        }
    }

    fn command_joints(&mut self, q: &Joints, _qd: &Joints, dt: f64) -> Result<(), BackendError> {
        if !q.iter().all(|v| v.is_finite()) || !dt.is_finite() || dt < 0.0 {
            return Err(BackendError::Rejected("non-finite command".into()));
        }
        let alpha = if self.config.time_constant > 0.0 {
            1.0 - (-dt / self.config.time_constant).exp()
        } else {
            1.0
        };
        self.q += (q - self.q) * alpha;
        Ok(())
    }

    fn set_hand(&mut self, closed: bool) -> Result<(), BackendError> {
        self.hand_closed = closed;
        Ok(())
    }
}
