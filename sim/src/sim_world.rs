//! The live simulated world shared in-process by the world actor, the simulated person and the
//! demo harness: object poses (a grasped object follows the tool), what the person was handed,
//! and frame counters. This is ground truth for tests and reports, never bus traffic.

use std::sync::{Arc, Mutex, MutexGuard};

use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use serde::{Deserialize, Serialize};
use tokio::sync::watch;

use crate::catalog;
use crate::scene::{BuiltScene, SceneSpec};
use crate::world::World;
use crate::SimError;

/// Where an object is now.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Place {
    /// On the table (or wherever it was last released).
    OnTable,
    /// In the robot's hand, moving with the tool.
    Held,
    /// Handed over: the person has it; it is no longer rendered.
    WithPerson,
}

/// Ground truth of one object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectTruth {
    /// Instance id in the world (1-based).
    pub instance_id: u32,
    /// The scene's name for it.
    pub name: String,
    /// Catalog class label.
    pub class_name: String,
    /// True for classes the shipped detector does not know.
    pub novel: bool,
    /// Centre of its 3D box, world frame.
    pub center: Point3<f64>,
    /// Half extents of its 3D box.
    pub half_extents: Vector3<f64>,
    pub place: Place,
}

/// An object the person received from the robot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HandedOver {
    pub instance_id: u32,
    pub name: String,
    pub class_name: String,
    /// The arm motion whose `Released` event handed it over.
    pub motion_id: u64,
    /// When, ns since the Unix epoch.
    pub stamp_ns: u64,
}

/// Frames rendered and published by the world actor.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameStats {
    pub kinect_frames: u64,
    /// Eye-in-hand frames, periodic and on `ViewReached`.
    pub eye_frames: u64,
    /// Eye-in-hand frames rendered for a `ViewReached` event.
    pub view_frames: u64,
    /// Periodic frames replaced by a newer one before the renderer got to them.
    pub dropped: u64,
    /// Frames that rendered but could not be published.
    pub publish_errors: u64,
    /// Total render time, ms (divide by the frame count for the mean).
    pub render_ms_total: f64,
    /// Render time of the last frame, ms.
    pub render_ms_last: f64,
}

impl FrameStats {
    /// Mean render time per frame, ms.
    pub fn render_ms_mean(&self) -> f64 {
        let n = self.kinect_frames + self.eye_frames;
        if n == 0 {
            0.0
        } else {
            self.render_ms_total / n as f64
        }
    }
}

/// Snapshot of everything the harness may ask about the world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    pub seed: u64,
    pub objects: Vec<ObjectTruth>,
    /// Instance id of the object in the robot's hand.
    pub held: Option<u32>,
    /// Everything handed over, in order.
    pub handed_over: Vec<HandedOver>,
    /// `Grasped` events with no object near the grasp centre.
    pub grasps_missed: u32,
    pub frames: FrameStats,
}

impl GroundTruth {
    /// The last object handed over, if any.
    pub fn last_handed_over(&self) -> Option<&HandedOver> {
        self.handed_over.last()
    }

    /// The object called `name` (scene name) or, when exactly one object has it, of class `name`.
    pub fn find(&self, name: &str) -> Option<&ObjectTruth> {
        let key = name.trim().to_lowercase();
        if let Some(o) = self.objects.iter().find(|o| o.name == key) {
            return Some(o);
        }
        let mut of_class = self.objects.iter().filter(|o| o.class_name == key);
        match (of_class.next(), of_class.next()) {
            (Some(o), None) => Some(o),
            _ => None,
        }
    }
}

/// What a `Grasped` event did.
#[derive(Clone, Debug, PartialEq)]
pub enum GraspOutcome {
    /// This object now moves with the tool; `distance` from the grasp centre to its box, m.
    Attached { instance_id: u32, name: String, distance: f64 },
    /// No object within the grasp radius; `nearest` is the closest box distance, m.
    Missed { nearest: Option<f64> },
    /// Already holding one.
    AlreadyHolding { instance_id: u32 },
    /// No arm state received yet: the tool pose is unknown.
    NoToolPose,
}

struct Held {
    index: usize,
    /// Object pose in the tool frame, fixed at the grasp.
    in_tool: Isometry3<f64>,
}

struct State {
    world: World,
    names: Vec<String>,
    places: Vec<Place>,
    held: Option<Held>,
    tool_pose: Option<Isometry3<f64>>,
    camera_pose: Option<Isometry3<f64>>,
    handed_over: Vec<HandedOver>,
    grasps_missed: u32,
    frames: FrameStats,
}

struct Inner {
    state: Mutex<State>,
    /// Bumped on every grasp, release and hand-over, for waiters.
    events: watch::Sender<u64>,
}

/// Shared handle on the live world. Cheap to clone.
#[derive(Clone)]
pub struct SimWorld {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for SimWorld {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimWorld").field("seed", &self.lock().world.seed).finish_non_exhaustive()
    }
}

/// Distance from `p` to the box of half extents `half` at `pose` (0 inside).
fn box_distance(pose: &Isometry3<f64>, half: &Vector3<f64>, p: &Point3<f64>) -> f64 {
    let l = pose.inverse_transform_point(p);
    let q = Vector3::new((l.x.abs() - half.x).max(0.0), (l.y.abs() - half.y).max(0.0), (l.z.abs() - half.z).max(0.0));
    q.norm()
}

impl SimWorld {
    /// Wraps a world; `names[i]` names `world.objects[i]` (missing names become the class).
    pub fn new(world: World, names: Vec<String>) -> Self {
        let names = world
            .objects
            .iter()
            .enumerate()
            .map(|(i, o)| names.get(i).cloned().unwrap_or_else(|| o.class_name.clone()))
            .collect();
        let places = vec![Place::OnTable; world.objects.len()];
        let state = State {
            world,
            names,
            places,
            held: None,
            tool_pose: None,
            camera_pose: None,
            handed_over: Vec::new(),
            grasps_missed: 0,
            frames: FrameStats::default(),
        };
        let (events, _) = watch::channel(0);
        Self { inner: Arc::new(Inner { state: Mutex::new(state), events }) }
    }

    /// Builds the scene from `seed` (the scene's own when `None`).
    pub fn from_scene(scene: &SceneSpec, seed: Option<u64>) -> Result<Self, SimError> {
        let BuiltScene { world, names } = scene.build(seed)?;
        Ok(Self::new(world, names))
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.inner.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn bump(&self) {
        self.inner.events.send_modify(|n| *n += 1);
    }

    /// Ground truth now.
    pub fn truth(&self) -> GroundTruth {
        let s = self.lock();
        let objects = s
            .world
            .objects
            .iter()
            .enumerate()
            .map(|(i, o)| ObjectTruth {
                instance_id: o.instance_id,
                name: s.names[i].clone(),
                class_name: o.class_name.clone(),
                novel: catalog::class_by_id(o.class_id).is_some_and(|c| c.novel),
                center: o.center(),
                half_extents: o.half_extents(),
                place: s.places[i],
            })
            .collect();
        GroundTruth {
            seed: s.world.seed,
            objects,
            held: s.held.as_ref().map(|h| s.world.objects[h.index].instance_id),
            handed_over: s.handed_over.clone(),
            grasps_missed: s.grasps_missed,
            frames: s.frames.clone(),
        }
    }

    /// The world as the cameras see it now: held objects at the tool, handed-over ones gone.
    pub fn render_world(&self) -> World {
        let s = self.lock();
        let mut w = s.world.clone();
        let places = &s.places;
        let mut i = 0;
        w.objects.retain(|_| {
            let keep = places[i] != Place::WithPerson;
            i += 1;
            keep
        });
        w
    }

    /// Centre of the object called `name` (scene name, or a class with one instance).
    pub fn center_of(&self, name: &str) -> Option<Point3<f64>> {
        self.truth().find(name).map(|o| o.center)
    }

    /// Moves the object called `name` (on the table, not held) to (x, y), keeping its height
    /// and yaw: the person putting it down elsewhere.
    pub fn move_object(&self, name: &str, x: f64, y: f64) -> Result<(), SimError> {
        if !(x.is_finite() && y.is_finite()) {
            return Err(SimError::InvalidConfig(format!("cannot move {name:?} to a non-finite position")));
        }
        {
            let mut s = self.lock();
            let i = s.names.iter().position(|n| n == name).or_else(|| {
                let same: Vec<usize> = s.world.objects.iter().enumerate().filter(|(_, o)| o.class_name == name).map(|(i, _)| i).collect();
                (same.len() == 1).then(|| same[0])
            });
            let Some(i) = i else { return Err(SimError::InvalidConfig(format!("no object {name:?} in the world"))) };
            if s.places[i] != Place::OnTable || s.held.as_ref().is_some_and(|h| h.index == i) {
                return Err(SimError::InvalidConfig(format!("the {name} is not on the table")));
            }
            let t = &mut s.world.objects[i].pose.translation;
            t.x = x;
            t.y = y;
        }
        self.bump();
        Ok(())
    }

    /// Latest tool pose from the arm state.
    pub fn tool_pose(&self) -> Option<Isometry3<f64>> {
        self.lock().tool_pose
    }

    /// The object on the table the tool's z axis points at (smallest angle to its centre,
    /// in front of the tool), with that angle in degrees: what a person sees the arm point at.
    pub fn pointed_at(&self) -> Option<(String, f64)> {
        let tool = self.tool_pose()?;
        let origin = Point3::from(tool.translation.vector);
        let axis = tool.rotation * Vector3::z();
        self.truth()
            .objects
            .into_iter()
            .filter(|o| o.place == Place::OnTable && (o.center - origin).dot(&axis) > 0.0)
            .map(|o| {
                let a = (o.center - origin).angle(&axis).to_degrees();
                (o.name, a)
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// Latest eye-in-hand camera pose from the arm state.
    pub fn camera_pose(&self) -> Option<Isometry3<f64>> {
        self.lock().camera_pose
    }

    /// Counter bumped on every grasp, release and hand-over.
    pub fn events(&self) -> watch::Receiver<u64> {
        self.inner.events.subscribe()
    }

    /// The `i`-th object handed over (0-based), once it has been.
    pub fn handed_over(&self, i: usize) -> Option<HandedOver> {
        self.lock().handed_over.get(i).cloned()
    }

    /// New arm state: the held object follows the tool.
    pub fn on_arm_state(&self, tool_pose: Isometry3<f64>, camera_pose: Isometry3<f64>) {
        let mut s = self.lock();
        s.tool_pose = Some(tool_pose);
        s.camera_pose = Some(camera_pose);
        if let Some(h) = &s.held {
            let (index, pose) = (h.index, tool_pose * h.in_tool);
            s.world.objects[index].pose = pose;
        }
    }

    /// The gripper closed: attaches the object whose box is nearest the grasp centre
    /// (`grasp_offset` along the tool's z axis), if within `radius` metres.
    pub fn on_grasped(&self, grasp_offset: f64, radius: f64) -> GraspOutcome {
        let outcome = {
            let mut s = self.lock();
            if let Some(h) = &s.held {
                return GraspOutcome::AlreadyHolding { instance_id: s.world.objects[h.index].instance_id };
            }
            let Some(tool) = s.tool_pose else { return GraspOutcome::NoToolPose };
            let grasp = tool * Translation3::new(0.0, 0.0, grasp_offset) * Point3::origin();
            let nearest = s
                .world
                .objects
                .iter()
                .enumerate()
                .filter(|(i, _)| s.places[*i] == Place::OnTable)
                .map(|(i, o)| (i, box_distance(&o.pose, &o.half_extents(), &grasp)))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            match nearest {
                Some((index, d)) if d <= radius => {
                    let in_tool = tool.inverse() * s.world.objects[index].pose;
                    s.held = Some(Held { index, in_tool });
                    s.places[index] = Place::Held;
                    GraspOutcome::Attached {
                        instance_id: s.world.objects[index].instance_id,
                        name: s.names[index].clone(),
                        distance: d,
                    }
                }
                other => {
                    s.grasps_missed += 1;
                    GraspOutcome::Missed { nearest: other.map(|(_, d)| d) }
                }
            }
        };
        self.bump();
        outcome
    }

    /// The gripper opened at the end of a hand-over: the held object goes to the person.
    pub fn on_released(&self, motion_id: u64, stamp_ns: u64) -> Option<HandedOver> {
        let h = {
            let mut s = self.lock();
            let held = s.held.take()?;
            s.places[held.index] = Place::WithPerson;
            let o = &s.world.objects[held.index];
            let h = HandedOver {
                instance_id: o.instance_id,
                name: s.names[held.index].clone(),
                class_name: o.class_name.clone(),
                motion_id,
                stamp_ns,
            };
            s.handed_over.push(h.clone());
            h
        };
        self.bump();
        Some(h)
    }

    /// Records frame counters (called by the render thread).
    pub fn update_frames(&self, f: impl FnOnce(&mut FrameStats)) {
        f(&mut self.lock().frames);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn world() -> SimWorld {
        SimWorld::from_scene(&SceneSpec::default(), None).expect("scene")
    }

    /// Tool pose whose grasp centre (0.15 m along z, pointing down) is at `p`.
    fn tool_over(p: Point3<f64>) -> Isometry3<f64> {
        let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        Isometry3::from_parts(Translation3::new(p.x, p.y, p.z + 0.15), down)
    }

    #[test]
    fn the_object_pointed_at_is_the_one_nearest_the_tool_axis() {
        let w = world();
        assert_eq!(w.pointed_at(), None, "no arm state yet");
        for name in ["cup", "book", "multimeter"] {
            let c = w.center_of(name).expect("object");
            let tool = tool_over(c + Vector3::new(0.0, 0.0, 0.2));
            w.on_arm_state(tool, tool);
            let (got, angle) = w.pointed_at().expect("something below the tool");
            assert_eq!(got, name);
            assert!(angle < 1e-6, "{angle}");
        }
        let up = Isometry3::from_parts(Translation3::new(0.6, 0.0, 0.5), UnitQuaternion::identity());
        w.on_arm_state(up, up);
        assert_eq!(w.pointed_at(), None, "pointing at the ceiling");
    }

    #[test]
    fn grasp_attaches_the_nearest_object_and_release_hands_it_over() {
        let w = world();
        let cup = w.center_of("cup").expect("cup");
        let tool = tool_over(cup + Vector3::new(0.01, 0.0, 0.0));
        w.on_arm_state(tool, tool);
        match w.on_grasped(0.15, 0.04) {
            GraspOutcome::Attached { name, .. } => assert_eq!(name, "cup"),
            o => panic!("expected the cup, got {o:?}"),
        }
        assert_eq!(w.truth().held, w.truth().find("cup").map(|o| o.instance_id));
        let lifted = Isometry3::translation(0.0, 0.0, 0.2) * tool;
        w.on_arm_state(lifted, lifted);
        let moved = w.center_of("cup").expect("cup");
        assert!((moved - (cup + Vector3::new(0.0, 0.0, 0.2))).norm() < 1e-9, "{moved}");
        assert_eq!(w.render_world().objects.len(), 4);
        let h = w.on_released(9, 1).expect("handed over");
        assert_eq!((h.name.as_str(), h.class_name.as_str(), h.motion_id), ("cup", "cup", 9));
        let t = w.truth();
        assert_eq!(t.held, None);
        assert_eq!(t.find("cup").map(|o| o.place), Some(Place::WithPerson));
        assert_eq!(w.render_world().objects.len(), 3);
        assert!(w.on_released(10, 2).is_none(), "nothing held, nothing handed over");
    }

    #[test]
    fn grasp_far_from_every_object_attaches_nothing() {
        let w = world();
        assert_eq!(w.on_grasped(0.15, 0.04), GraspOutcome::NoToolPose);
        let tool = tool_over(Point3::new(0.3, 0.6, 0.05));
        w.on_arm_state(tool, tool);
        assert!(matches!(w.on_grasped(0.15, 0.04), GraspOutcome::Missed { nearest: Some(d) } if d > 0.04));
        assert_eq!(w.truth().grasps_missed, 1);
        assert_eq!(w.truth().held, None);
    }
}
