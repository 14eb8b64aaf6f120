//! Pinhole cameras. Camera frame: +z is the optical axis, +x points right in the image and
//! +y down (OpenCV/ROS optical convention). A camera pose maps camera to world coordinates.

use crate::SimError;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// The protocol's pinhole intrinsics (one definition for the bus, the simulator and the
/// detector).
pub use hri_protocol::Intrinsics;

/// Checks an intrinsics configuration value.
pub fn check_intrinsics(k: &Intrinsics) -> Result<(), SimError> {
    hri_protocol::Validate::validate(k).map_err(|e| SimError::InvalidConfig(format!("bad intrinsics {k:?}: {e}")))
}

/// A posed pinhole camera.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Intrinsics.
    pub intrinsics: Intrinsics,
    /// Camera -> world.
    pub pose: Isometry3<f64>,
}

/// Fixed Kinect position: beyond the far edge of the table, facing the robot, 0.65 m up, so it
/// looks down at 42 degrees from 1.0 m (inside the detector's training views; from 1.2 m at
/// 24 degrees the objects were too small and too flat to recognise).
pub const KINECT_EYE: [f64; 3] = [1.35, 0.0, 0.65];
/// Point the fixed Kinect looks at: the middle of the workspace on the table.
pub const KINECT_TARGET: [f64; 3] = [0.65, 0.0, 0.0];

impl Camera {
    /// The fixed person-facing Kinect (640x480, fx = fy = 525).
    pub fn kinect() -> Self {
        Self::fixed(Intrinsics::KINECT_V1)
    }

    /// The fixed camera's pose with other intrinsics (e.g. the 400x400 detector size).
    pub fn fixed(intrinsics: Intrinsics) -> Self {
        let eye = Point3::from(Vector3::from(KINECT_EYE));
        let target = Point3::from(Vector3::from(KINECT_TARGET));
        Camera { intrinsics, pose: look_at(&eye, &target) }
    }

    /// Camera at `eye` with its optical axis through `target`.
    pub fn look_at(intrinsics: Intrinsics, eye: &Point3<f64>, target: &Point3<f64>) -> Self {
        Camera { intrinsics, pose: look_at(eye, target) }
    }

    /// Projects a world point to pixel coordinates and z-depth.
    pub fn project_world(&self, p: &Point3<f64>) -> Option<(f64, f64, f64)> {
        self.intrinsics.project_world(&self.pose, p)
    }
}

/// Camera pose at `eye` looking at `target`, image x to the right of the view direction and
/// image y as close to world -z (down) as possible.
pub fn look_at(eye: &Point3<f64>, target: &Point3<f64>) -> Isometry3<f64> {
    let z = (target - eye).try_normalize(1e-12).unwrap_or_else(Vector3::x);
    let up = if z.cross(&Vector3::z()).norm() < 1e-6 { Vector3::x() } else { Vector3::z() };
    let x = z.cross(&up).normalize();
    let y = z.cross(&x);
    let m = Matrix3::from_columns(&[x, y, z]);
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
    Isometry3::from_parts(Translation3::from(eye.coords), rot)
}

/// Eye-in-hand views along a helix around `center`: `n_views` camera poses evenly spaced over
/// `turns` turns of radius `radius`, starting `HELIX_START_HEIGHT` above the centre and
/// rising by `pitch` per turn, each with the optical axis through `center`.
pub fn helix_views(center: &Point3<f64>, radius: f64, pitch: f64, turns: f64, n_views: usize) -> Vec<Isometry3<f64>> {
    (0..n_views)
        .map(|i| {
            let f = if n_views > 1 { i as f64 / (n_views - 1) as f64 } else { 0.0 };
            let th = f * turns * std::f64::consts::TAU;
            let eye = center + Vector3::new(radius * th.cos(), radius * th.sin(), HELIX_START_HEIGHT + pitch * turns * f);
            look_at(&eye, center)
        })
        .collect()
}

/// Height of the first helix view above the object centre, metres.
pub const HELIX_START_HEIGHT: f64 = 0.15;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_at_puts_target_on_optical_axis_and_world_down_is_image_down() {
        let eye = Point3::new(1.0, 0.5, 0.7);
        let target = Point3::new(0.2, -0.1, 0.0);
        let cam = Camera::look_at(Intrinsics::square(100), &eye, &target);
        let (u, v, z) = cam.project_world(&target).expect("in front");
        assert!((u - 50.0).abs() < 1e-9 && (v - 50.0).abs() < 1e-9 && z > 0.0);
        let below = cam.project_world(&Point3::new(0.2, -0.1, -0.1)).expect("in front");
        assert!(below.1 > 50.0);
    }

    #[test]
    fn helix_rises_and_keeps_radius() {
        let c = Point3::new(0.6, 0.1, 0.03);
        let v = helix_views(&c, 0.3, 0.1, 2.0, 9);
        assert_eq!(v.len(), 9);
        for w in v.windows(2) {
            assert!(w[1].translation.z > w[0].translation.z);
        }
        for p in &v {
            let d = p.translation.vector - c.coords;
            assert!(((d.x * d.x + d.y * d.y).sqrt() - 0.3).abs() < 1e-9);
        }
    }
}
