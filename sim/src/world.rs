//! The workbench world. World frame: z up, table top at z = 0, the arm's base at the origin
//! facing +x; objects lie 0.4-0.9 m from the base in front of it, and the fixed Kinect looks
//! back at them from beyond the far edge of the table (+x).

use crate::catalog::{self, ClassInfo, ObjectModel, Part};
use crate::geometry::{Placed, Shape};
use crate::material::{hsv, Material, Pattern, Rgb};
use crate::SimError;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Which classes a world or dataset draws from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum ClassSet {
    /// The base classes the shipped detector knows.
    Base,
    /// The novel classes used for teaching.
    Novel,
    /// Both.
    All,
}

impl ClassSet {
    /// Classes in this set, in id order.
    pub fn classes(self) -> Vec<ClassInfo> {
        match self {
            ClassSet::Base => catalog::base_classes(),
            ClassSet::Novel => catalog::novel_classes(),
            ClassSet::All => catalog::CLASSES.to_vec(),
        }
    }
}

/// Parameters of [`World::random`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldConfig {
    /// Classes objects are drawn from.
    pub classes: ClassSet,
    /// Fewest objects (at least 1).
    pub min_objects: usize,
    /// Most objects (at most [`MAX_OBJECTS`]).
    pub max_objects: usize,
    /// Draw the arm's base (a fixture, not ground truth) at the origin.
    pub robot_base: bool,
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig { classes: ClassSet::Base, min_objects: 1, max_objects: 12, robot_base: true }
    }
}

/// Largest number of objects in one world.
pub const MAX_OBJECTS: usize = 64;
/// Object placement: distance from the base, metres.
pub const PLACE_RADIUS: (f64, f64) = (0.4, 0.9);
/// Object placement: bearing from +x, radians (either side).
pub const PLACE_BEARING: f64 = 0.95;

/// Directional light plus ambient.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Light {
    /// Unit vector from the scene towards the light.
    pub direction: Vector3<f64>,
    /// Direct light strength.
    pub intensity: f64,
    /// Ambient light strength.
    pub ambient: f64,
    /// Light colour (white balance).
    pub color: Rgb,
}

/// The table: a slab whose top is the plane z = 0, on four legs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Table {
    /// x range of the top.
    pub x: (f64, f64),
    /// y range of the top.
    pub y: (f64, f64),
    /// Surface appearance.
    pub material: Material,
}

/// The room around the table (an axis-aligned box seen from inside).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Room {
    /// Minimum corner (z is the floor).
    pub min: Vector3<f64>,
    /// Maximum corner.
    pub max: Vector3<f64>,
    /// Wall appearance.
    pub wall: Material,
    /// Floor appearance.
    pub floor: Material,
}

/// One object with its ground truth.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldObject {
    /// Unique within the world, from 1.
    pub instance_id: u32,
    /// Catalog class id.
    pub class_id: u32,
    /// Catalog class label.
    pub class_name: String,
    /// Object frame (centre of its 3D box) -> world.
    pub pose: Isometry3<f64>,
    /// Geometry and appearance.
    pub model: ObjectModel,
}

impl WorldObject {
    /// Half extents of the object's 3D box (object frame).
    pub fn half_extents(&self) -> Vector3<f64> {
        self.model.half_extents.cast::<f64>()
    }

    /// Centre of the 3D box in the world.
    pub fn center(&self) -> Point3<f64> {
        Point3::from(self.pose.translation.vector)
    }

    /// Signed distance (metres) from a world point to the object's surface.
    pub fn sdf(&self, p: &Point3<f64>) -> f64 {
        let local = self.pose.inverse_transform_point(p).coords.cast::<f32>();
        self.model
            .parts
            .iter()
            .map(|part| part.placed.shape.sdf(&(part.placed.pose.inverse_transform_point(&local.into()).coords)))
            .fold(f32::INFINITY, f32::min) as f64
    }
}

/// A seeded workbench scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct World {
    /// Seed it was generated from (also seeds sensor noise).
    pub seed: u64,
    /// Table.
    pub table: Table,
    /// Room.
    pub room: Room,
    /// Light.
    pub light: Light,
    /// Objects on the table.
    pub objects: Vec<WorldObject>,
    /// Scenery that is drawn but not annotated (the arm's base), world frame.
    pub fixtures: Vec<Part>,
}

fn iso(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_euler_angles(0.0, 0.0, yaw))
}

impl World {
    /// A world with table, room and light drawn from `seed` and no objects.
    pub fn empty(seed: u64, robot_base: bool) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x05EE_D0F7_AB1E);
        let table_mat = match rng.gen_range(0..3) {
            0 => {
                let c = hsv(rng.gen_range(0.05..0.1), rng.gen_range(0.4..0.7), rng.gen_range(0.45..0.75));
                Material::plain(c).with(Pattern::Wood { scale: rng.gen_range(20.0..45.0), color: [c[0] * 0.7, c[1] * 0.65, c[2] * 0.6] })
            }
            1 => {
                let v = rng.gen_range(0.55..0.9);
                Material::plain(hsv(rng.gen_range(0.0..1.0), rng.gen_range(0.0..0.15), v)).with(Pattern::Noise { scale: rng.gen_range(20.0..80.0), amp: 0.12 })
            }
            _ => {
                let v = rng.gen_range(0.25..0.45);
                Material::plain(hsv(rng.gen_range(0.5..0.7), rng.gen_range(0.0..0.2), v))
                    .with(Pattern::Spots { scale: 200.0, density: 0.3, color: [v * 0.7, v * 0.7, v * 0.75] })
                    .with(Pattern::Noise { scale: 30.0, amp: 0.1 })
            }
        }
        .shiny(rng.gen_range(0.02..0.25));
        let wall = Material::plain(hsv(rng.gen_range(0.0..1.0), rng.gen_range(0.05..0.3), rng.gen_range(0.6..0.9)))
            .with(Pattern::Noise { scale: 3.0, amp: 0.1 });
        let fv = rng.gen_range(0.2..0.5);
        let floor = Material::plain(hsv(rng.gen_range(0.0..1.0), rng.gen_range(0.0..0.3), fv))
            .with(Pattern::Checker { period: rng.gen_range(0.3..0.6), color: [fv * 0.8, fv * 0.8, fv * 0.8] })
            .with(Pattern::Noise { scale: 8.0, amp: 0.15 });
        let az: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
        let el: f64 = rng.gen_range(0.6..1.35);
        let direction = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        let warm: f32 = rng.gen_range(-0.08..0.08);
        let light = Light {
            direction,
            intensity: rng.gen_range(0.55..0.95),
            ambient: rng.gen_range(0.25..0.45),
            color: [1.0 + warm, 1.0, 1.0 - warm],
        };
        let mut fixtures = Vec::new();
        if robot_base {
            let grey = Material::plain([0.25, 0.26, 0.28]).shiny(0.4);
            fixtures.push(Part {
                placed: Placed { shape: Shape::Cylinder { radius: 0.09, half_height: 0.06 }, pose: Isometry3::translation(0.0, 0.0, 0.06) },
                material: grey.clone(),
            });
            fixtures.push(Part {
                placed: Placed { shape: Shape::Cylinder { radius: 0.06, half_height: 0.1 }, pose: Isometry3::translation(0.0, 0.0, 0.22) },
                material: Material::plain([0.85, 0.85, 0.87]).shiny(0.4),
            });
        }
        World {
            seed,
            table: Table { x: (-0.35, 1.45), y: (-0.8, 0.8), material: table_mat },
            room: Room { min: Vector3::new(-1.6, -2.2, -0.75), max: Vector3::new(3.2, 2.2, 2.2), wall, floor },
            light,
            objects: Vec::new(),
            fixtures,
        }
    }

    /// A random world: 1 to 12 (by `cfg`) objects in random stable poses on the table,
    /// without interpenetration; occlusion comes from the viewpoint.
    pub fn random(seed: u64, cfg: &WorldConfig) -> Result<Self, SimError> {
        if cfg.min_objects == 0 || cfg.min_objects > cfg.max_objects || cfg.max_objects > MAX_OBJECTS {
            return Err(SimError::InvalidConfig(format!(
                "object count range {}..={} must be within 1..={MAX_OBJECTS}",
                cfg.min_objects, cfg.max_objects
            )));
        }
        let mut world = World::empty(seed, cfg.robot_base);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let classes = cfg.classes.classes();
        let n = rng.gen_range(cfg.min_objects..=cfg.max_objects);
        for _ in 0..n {
            let c = classes[rng.gen_range(0..classes.len())];
            world.place_random(c.id, &mut rng)?;
        }
        Ok(world)
    }

    /// Places an instance of `class_id` at a random free spot of the workspace; returns its
    /// instance id, or None when no free spot was found.
    pub fn place_random(&mut self, class_id: u32, rng: &mut ChaCha8Rng) -> Result<Option<u32>, SimError> {
        let model = catalog::build_instance(class_id, rng).ok_or(SimError::UnknownClass(class_id))?;
        self.place_model_random(model, rng)
    }

    /// Places `model` (a given instance, e.g. one the robot was taught) at a random free spot
    /// of the workspace with a random yaw; returns its instance id, or None when none was free.
    pub fn place_model_random(&mut self, model: ObjectModel, rng: &mut ChaCha8Rng) -> Result<Option<u32>, SimError> {
        let r_self = footprint(&model);
        for _ in 0..200 {
            let r = rng.gen_range(PLACE_RADIUS.0..PLACE_RADIUS.1);
            let b = rng.gen_range(-PLACE_BEARING..PLACE_BEARING);
            let (x, y) = (r * b.cos(), r * b.sin());
            let free = self.objects.iter().all(|o| {
                let d = ((o.pose.translation.x - x).powi(2) + (o.pose.translation.y - y).powi(2)).sqrt();
                d > 0.92 * (r_self + footprint(&o.model))
            });
            if free {
                let yaw = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
                return self.add_object(model, x, y, yaw).map(Some);
            }
        }
        Ok(None)
    }

    /// Adds `model` resting on the table at (x, y) rotated by `yaw`; returns its instance id.
    pub fn add_object(&mut self, model: ObjectModel, x: f64, y: f64, yaw: f64) -> Result<u32, SimError> {
        let info = catalog::class_by_id(model.class_id).ok_or(SimError::UnknownClass(model.class_id))?;
        if !(x.is_finite() && y.is_finite() && yaw.is_finite()) {
            return Err(SimError::InvalidConfig("object position must be finite".into()));
        }
        if self.objects.len() >= MAX_OBJECTS {
            return Err(SimError::InvalidConfig(format!("at most {MAX_OBJECTS} objects")));
        }
        let id = self.objects.len() as u32 + 1;
        let z = model.half_extents.z as f64;
        self.objects.push(WorldObject {
            instance_id: id,
            class_id: info.id,
            class_name: info.name.to_string(),
            pose: iso(x, y, z, yaw),
            model,
        });
        Ok(id)
    }

    /// A world holding one instance of `class_id` at (x, y), for tests and teaching.
    pub fn single(seed: u64, class_id: u32, x: f64, y: f64, yaw: f64) -> Result<Self, SimError> {
        let mut w = World::empty(seed, false);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let model = catalog::build_instance(class_id, &mut rng).ok_or(SimError::UnknownClass(class_id))?;
        w.add_object(model, x, y, yaw)?;
        Ok(w)
    }
}

fn footprint(m: &ObjectModel) -> f64 {
    (m.half_extents.x as f64).hypot(m.half_extents.y as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_world_is_seeded_and_within_the_workspace() {
        let cfg = WorldConfig { min_objects: 12, max_objects: 12, ..Default::default() };
        let a = World::random(7, &cfg).expect("valid config");
        let b = World::random(7, &cfg).expect("valid config");
        assert_eq!(a, b);
        assert_ne!(a, World::random(8, &cfg).expect("valid config"));
        assert!(a.objects.len() >= 8);
        for o in &a.objects {
            let r = o.pose.translation.x.hypot(o.pose.translation.y);
            assert!((0.4..=0.9).contains(&r));
            // resting on the table: box bottom at z = 0
            assert!((o.pose.translation.z - o.half_extents().z).abs() < 1e-9);
            assert!(!catalog::class_by_id(o.class_id).expect("class").novel);
        }
    }

    #[test]
    fn a_given_instance_is_placed_whole_at_a_free_spot() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let novel = catalog::novel_classes();
        let model = catalog::build_instance(novel[0].id, &mut rng).expect("novel class");
        let mut w = World::random(4, &WorldConfig { max_objects: 6, ..Default::default() }).expect("world");
        let before = w.objects.len();
        let id = w.place_model_random(model.clone(), &mut rng).expect("valid").expect("a free spot");
        assert_eq!(w.objects.len(), before + 1);
        let placed = w.objects.iter().find(|o| o.instance_id == id).expect("placed");
        assert_eq!((placed.model.clone(), placed.class_id), (model.clone(), novel[0].id));
        for o in w.objects.iter().filter(|o| o.instance_id != id) {
            let d = (o.pose.translation.vector.xy() - placed.pose.translation.vector.xy()).norm();
            assert!(d > 0.9 * (footprint(&o.model) + footprint(&model)), "overlaps instance {}", o.instance_id);
        }
    }

    #[test]
    fn bad_config_is_an_error() {
        let cfg = WorldConfig { min_objects: 0, ..Default::default() };
        assert!(World::random(1, &cfg).is_err());
        let cfg = WorldConfig { min_objects: 5, max_objects: 2, ..Default::default() };
        assert!(World::random(1, &cfg).is_err());
        assert!(World::single(1, 999, 0.5, 0.0, 0.0).is_err());
    }
}
