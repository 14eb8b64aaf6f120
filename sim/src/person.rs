//! The simulated person: a standing skeleton (head, shoulder, elbow, hand) that points at
//! objects with angular noise, and the scripted utterances of the main scenario.

use nalgebra::{Point3, Unit, UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Default pointing noise, degrees (standard deviation per axis).
pub const DEFAULT_POINTING_NOISE_DEG: f64 = 2.0;

/// Tracked joints in world coordinates, as a skeleton tracker reports them.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Skeleton {
    /// Head (between the eyes).
    pub head: Point3<f64>,
    /// Right shoulder.
    pub shoulder: Point3<f64>,
    /// Right elbow.
    pub elbow: Point3<f64>,
    /// Right hand (fingertip end of the pointing ray).
    pub hand: Point3<f64>,
}

impl Skeleton {
    /// The pointing ray: origin at the head, unit direction through the hand.
    pub fn pointing_ray(&self) -> (Point3<f64>, Vector3<f64>) {
        let d = (self.hand - self.head).try_normalize(1e-12).unwrap_or_else(|| -Vector3::x());
        (self.head, d)
    }
}

/// A person standing at the far side of the table.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Person {
    /// Point on the floor between the feet.
    pub feet: Point3<f64>,
    /// Eye height above the floor, metres.
    pub eye_height: f64,
    /// Shoulder to hand, metres.
    pub arm_length: f64,
}

impl Default for Person {
    /// Beside the fixed Kinect, beyond the far edge of the table, facing the robot.
    fn default() -> Self {
        Person { feet: Point3::new(1.65, 0.45, -0.75), eye_height: 1.62, arm_length: 0.62 }
    }
}

/// A line the person says at a time in the script.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Utterance {
    /// Seconds from the start of the scenario.
    pub at_ms: u64,
    /// Words, lower case, as the speech recogniser would return them.
    pub text: String,
}

impl Person {
    /// Head position.
    pub fn head(&self) -> Point3<f64> {
        self.feet + Vector3::new(0.0, 0.0, self.eye_height)
    }

    /// Right shoulder position (0.18 m right of and 0.22 m below the head, facing -x).
    pub fn shoulder(&self) -> Point3<f64> {
        self.head() + Vector3::new(0.0, 0.18, -0.22)
    }

    /// Resting pose: arm hanging down.
    pub fn rest(&self) -> Skeleton {
        let s = self.shoulder();
        Skeleton { head: self.head(), shoulder: s, elbow: s - Vector3::z() * 0.3, hand: s - Vector3::z() * self.arm_length }
    }

    /// Points at `target`: the head-to-hand ray deviates from the exact direction by an
    /// angle drawn from a 2D Gaussian with `noise_deg` standard deviation per axis.
    pub fn point_at(&self, target: &Point3<f64>, noise_deg: f64, rng: &mut ChaCha8Rng) -> Skeleton {
        let head = self.head();
        let shoulder = self.shoulder();
        let exact = (target - head).try_normalize(1e-9).unwrap_or_else(|| -Vector3::x());
        let dir = if noise_deg > 0.0 && noise_deg.is_finite() {
            let sigma = noise_deg.to_radians();
            let (a, b) = gaussian_pair(rng);
            let e1 = exact.cross(&Vector3::z()).try_normalize(1e-9).unwrap_or_else(Vector3::y);
            let e2 = exact.cross(&e1);
            let axis = e1 * b - e2 * a;
            let angle = sigma * (a * a + b * b).sqrt();
            match Unit::try_new(axis, 1e-12) {
                Some(ax) => UnitQuaternion::from_axis_angle(&ax, angle) * exact,
                None => exact,
            }
        } else {
            exact
        };
        // the hand lies on the ray at arm's length from the shoulder
        let oc = head - shoulder;
        let bq = oc.dot(&dir);
        let cq = oc.norm_squared() - self.arm_length * self.arm_length;
        let disc = (bq * bq - cq).max(0.0);
        let t = -bq + disc.sqrt();
        let hand = head + dir * t;
        let mid = Point3::from((shoulder.coords + hand.coords) * 0.5);
        let elbow = mid - Vector3::z() * 0.06;
        Skeleton { head, shoulder, elbow, hand }
    }
}

/// Two independent standard normal samples (Box-Muller).
fn gaussian_pair(rng: &mut ChaCha8Rng) -> (f64, f64) {
    let u1: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.gen_range(0.0..1.0);
    let r = (-2.0 * u1.ln()).sqrt();
    let th = std::f64::consts::TAU * u2;
    (r * th.cos(), r * th.sin())
}

/// The scripted dialogue of the main scenario (Fig. 1 of the paper) for teaching `label`.
pub fn main_scenario(label: &str) -> Vec<Utterance> {
    let lines = [
        (0, format!("bring me the {label}")),
        (4000, "what do you see".to_string()),
        (20000, format!("this is a {label}")),
        (45000, format!("bring me the {label}")),
    ];
    lines.into_iter().map(|(at_ms, text)| Utterance { at_ms, text }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn angle_to(s: &Skeleton, target: &Point3<f64>) -> f64 {
        let (o, d) = s.pointing_ray();
        d.angle(&(target - o)).to_degrees()
    }

    #[test]
    fn noiseless_ray_passes_through_the_target_and_hand_is_at_arm_length() {
        let p = Person::default();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let target = Point3::new(0.6, -0.2, 0.03);
        let s = p.point_at(&target, 0.0, &mut rng);
        assert!(angle_to(&s, &target) < 1e-6);
        assert!(((s.hand - s.shoulder).norm() - p.arm_length).abs() < 1e-9);
    }

    #[test]
    fn noisy_pointing_has_the_configured_spread() {
        let p = Person::default();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let target = Point3::new(0.7, 0.1, 0.03);
        let n = 4000;
        let mean: f64 = (0..n).map(|_| angle_to(&p.point_at(&target, 2.0, &mut rng), &target)).sum::<f64>() / n as f64;
        // Rayleigh mean = sigma * sqrt(pi / 2) = 2.507 degrees
        assert!((mean - 2.507).abs() < 0.15, "mean angular error {mean}");
    }

    #[test]
    fn scenario_mentions_the_label() {
        let s = main_scenario("multimeter");
        assert_eq!(s.len(), 4);
        assert!(s.iter().any(|u| u.text == "this is a multimeter"));
        assert!(s.windows(2).all(|w| w[0].at_ms < w[1].at_ms));
    }
}
