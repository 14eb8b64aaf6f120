//! The simulator on the bus (for `hri demo` and the scenario tests): the world actor
//! ([`world`]) publishes camera frames and plays the physics of fetching, the person actor
//! ([`person`]) plays a scenario script against the robot. The simulation itself is `hri-sim`.

pub mod person;
pub mod render_queue;
pub mod world;

use std::time::Duration;

use hri_sim::{HandedOver, SimWorld};

pub use person::{person_child_spec, person_child_spec_with_voice, PersonConfig, PersonHandle, Voice, PERSON_ACTOR};
pub use world::{world_child_spec, CameraStream, WorldActorConfig, WORLD_ACTOR};

/// Waits until the person has been handed something new (more entries than `already`), up to
/// `timeout`; returns that entry.
pub async fn wait_handed_over(world: &SimWorld, already: usize, timeout: Duration) -> Option<HandedOver> {
    let mut rx = world.events();
    let deadline = tokio::time::Instant::now() + timeout;
    loop {
        if let Some(h) = world.handed_over(already) {
            return Some(h);
        }
        match tokio::time::timeout_at(deadline, rx.changed()).await {
            Ok(Ok(())) => continue,
            _ => return world.handed_over(already),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hri_sim::sim_world::GraspOutcome;
    use hri_sim::SceneSpec;
    use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};

    /// Tool pose whose grasp centre (0.15 m along z, pointing down) is at `p`.
    fn tool_over(p: Point3<f64>) -> Isometry3<f64> {
        let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        Isometry3::from_parts(Translation3::new(p.x, p.y, p.z + 0.15), down)
    }

    #[tokio::test]
    async fn waiting_for_a_handover_sees_it() {
        let w = SimWorld::from_scene(&SceneSpec::default(), None).expect("scene");
        let book = w.center_of("book").expect("book");
        w.on_arm_state(tool_over(book), tool_over(book));
        assert!(matches!(w.on_grasped(0.15, 0.04), GraspOutcome::Attached { .. }));
        let w2 = w.clone();
        let waiter = tokio::spawn(async move { wait_handed_over(&w2, 0, Duration::from_secs(5)).await });
        tokio::time::sleep(Duration::from_millis(20)).await;
        w.on_released(3, 4);
        let got = waiter.await.expect("join").expect("handed over");
        assert_eq!(got.class_name, "book");
        assert!(wait_handed_over(&w, 1, Duration::from_millis(10)).await.is_none());
    }
}
