//! Skeleton of a real WAM driver (cargo feature `libbarrett-skeleton`): the shape a backend over
//! libbarrett takes, to copy into the binary that links libbarrett. It compiles without it and
//! refuses to start, naming each call still to be written, so it can never move an arm.

use hri_kinematics::kinematics::Joints;

use crate::backend::{Backend, BackendError};

/// A WAM on a CAN bus, driven through libbarrett's `ProductManager`.
#[derive(Debug)]
pub struct LibbarrettWam {
    /// The CAN port (`can0`).
    port: String,
}

impl LibbarrettWam {
    /// Opens the arm on `port`: `ProductManager::waitForWam()`, `wakeAllPucks()`, then
    /// `getWam7()` with the gravity compensation of `wam7w.conf`, and the BarrettHand if one is
    /// found. Here: an error that says what is missing.
    pub fn open(port: &str) -> Result<Self, BackendError> {
        Err(missing(port, "open (ProductManager::getWam7)"))
    }
}

fn missing(port: &str, call: &str) -> BackendError {
    BackendError::Fault(format!("WAM on {port}: {call} is not written yet in this skeleton driver"))
}

impl Backend for LibbarrettWam {
    /// `wam.getJointPositions()`: the encoders' joint angles, rad.
    fn read_joints(&mut self) -> Result<Joints, BackendError> {
        Err(missing(&self.port, "read_joints (wam.getJointPositions)"))
    }

    /// The set point `wam.trackReferenceSignal()` follows, with `qd` as velocity feed-forward;
    /// libbarrett's 500 Hz execution manager runs the joint PID.
    fn command_joints(&mut self, _q: &Joints, _qd: &Joints, _dt: f64) -> Result<(), BackendError> {
        Err(missing(&self.port, "command_joints (wam.trackReferenceSignal)"))
    }

    /// `hand.close()` / `hand.open()` on the BarrettHand.
    fn set_hand(&mut self, _closed: bool) -> Result<(), BackendError> {
        Err(missing(&self.port, "set_hand (Hand::close/open)"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_skeleton_refuses_to_start_and_says_what_is_missing() {
        let e = LibbarrettWam::open("can0").expect_err("skeleton");
        assert!(e.to_string().contains("can0") && e.to_string().contains("getWam7"), "{e}");
        let mut arm = LibbarrettWam { port: "can0".into() };
        let e = arm.read_joints().expect_err("skeleton");
        assert!(e.to_string().contains("getJointPositions"), "{e}");
    }
}
