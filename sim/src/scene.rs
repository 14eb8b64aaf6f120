//! Scene specs: which objects stand where on the table, as written in a scenario file's
//! `[scene]` section, built into a seeded [`World`] with a unique name per instance.

use crate::catalog::{self, ObjectModel};
use crate::world::{World, PLACE_BEARING, PLACE_RADIUS};
use crate::SimError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Seed of a scene that does not give one.
pub const DEFAULT_SCENE_SEED: u64 = 7;

/// One object of a scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneObject {
    /// Catalog class label, e.g. `"cell phone"` or `"multimeter"`.
    pub class: String,
    /// Name the script uses for this instance; defaults to the class label.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Position of the object's centre on the table top (x, y), metres, world frame; a free
    /// random spot in the workspace when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at: Option<[f64; 2]>,
    /// Rotation about the vertical, degrees; seeded random when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_deg: Option<f64>,
}

/// The objects on the table and the seed of everything else (table, room, light, textures).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    /// Seeds the world; `hri demo --seed` overrides it.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Draw the arm's base at the origin.
    #[serde(default = "yes")]
    pub robot_base: bool,
    /// Objects, in instance-id order (the first is instance 1).
    pub objects: Vec<SceneObject>,
}

fn default_seed() -> u64 {
    DEFAULT_SCENE_SEED
}

fn yes() -> bool {
    true
}

impl Default for SceneSpec {
    /// The demo table of Fig. 1: a cell phone, a cup and a book (base classes) and a
    /// multimeter (novel, built to look like a cell phone).
    fn default() -> Self {
        let o = |class: &str, x: f64, y: f64, yaw: f64| SceneObject {
            class: class.into(),
            name: None,
            at: Some([x, y]),
            yaw_deg: Some(yaw),
        };
        SceneSpec {
            seed: DEFAULT_SCENE_SEED,
            robot_base: true,
            objects: vec![
                o("cell phone", 0.55, -0.28, 20.0),
                o("cup", 0.72, -0.05, 0.0),
                o("book", 0.50, 0.30, -15.0),
                o("multimeter", 0.62, 0.10, 10.0),
            ],
        }
    }
}

/// A built scene: the world and the name of each object (index = position in
/// `world.objects`).
#[derive(Clone, Debug, PartialEq)]
pub struct BuiltScene {
    /// The world.
    pub world: World,
    /// Unique instance names, one per object.
    pub names: Vec<String>,
}

/// Footprint radius of a model on the table (half the diagonal of its box).
pub(crate) fn footprint(m: &ObjectModel) -> f64 {
    (m.half_extents.x as f64).hypot(m.half_extents.y as f64)
}

impl SceneSpec {
    /// Instance names: the explicit `name`, else the class label, else (when a class repeats)
    /// `"<class> <k>"` for the k-th instance; an explicit duplicate is an error.
    pub fn names(&self) -> Result<Vec<String>, SimError> {
        let mut names: Vec<String> = Vec::with_capacity(self.objects.len());
        for (i, o) in self.objects.iter().enumerate() {
            let name = match &o.name {
                Some(n) => n.trim().to_lowercase(),
                None => {
                    let same = self.objects.iter().filter(|p| p.name.is_none() && p.class == o.class).count();
                    if same > 1 {
                        let k = self.objects[..=i].iter().filter(|p| p.name.is_none() && p.class == o.class).count();
                        format!("{} {k}", o.class)
                    } else {
                        o.class.clone()
                    }
                }
            };
            if name.is_empty() {
                return Err(SimError::InvalidConfig(format!("scene object {}: empty name", i + 1)));
            }
            if names.contains(&name) {
                return Err(SimError::InvalidConfig(format!("scene object {}: name {name:?} is used twice", i + 1)));
            }
            names.push(name);
        }
        Ok(names)
    }

    /// Checks classes, positions and names without building anything.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.objects.is_empty() {
            return Err(SimError::InvalidConfig("the scene has no objects".into()));
        }
        if self.objects.len() > crate::world::MAX_OBJECTS {
            return Err(SimError::InvalidConfig(format!("at most {} objects", crate::world::MAX_OBJECTS)));
        }
        for (i, o) in self.objects.iter().enumerate() {
            if catalog::class_by_name(&o.class).is_none() {
                return Err(SimError::InvalidConfig(format!(
                    "scene object {}: unknown class {:?} (see hri-sim's catalog)",
                    i + 1,
                    o.class
                )));
            }
            if let Some([x, y]) = o.at {
                if !(x.is_finite() && y.is_finite()) {
                    return Err(SimError::InvalidConfig(format!("scene object {}: position must be finite", i + 1)));
                }
                if !(-0.3..=1.4).contains(&x) || !(-0.75..=0.75).contains(&y) {
                    return Err(SimError::InvalidConfig(format!(
                        "scene object {}: ({x}, {y}) is off the table (x in -0.3..1.4, y in -0.75..0.75)",
                        i + 1
                    )));
                }
            }
            if let Some(yaw) = o.yaw_deg {
                if !yaw.is_finite() {
                    return Err(SimError::InvalidConfig(format!("scene object {}: yaw must be finite", i + 1)));
                }
            }
        }
        self.names().map(|_| ())
    }

    /// Builds the world from `seed` (the spec's own seed when `None`): objects with a
    /// position go there, the others to free random spots; overlapping explicit positions
    /// are an error.
    pub fn build(&self, seed: Option<u64>) -> Result<BuiltScene, SimError> {
        self.validate()?;
        let names = self.names()?;
        let seed = seed.unwrap_or(self.seed);
        let mut world = World::empty(seed, self.robot_base);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for (i, o) in self.objects.iter().enumerate() {
            let class = catalog::class_by_name(&o.class)
                .ok_or_else(|| SimError::InvalidConfig(format!("unknown class {:?}", o.class)))?;
            let model = catalog::build_instance(class.id, &mut rng).ok_or(SimError::UnknownClass(class.id))?;
            let yaw = match o.yaw_deg {
                Some(d) => d.to_radians(),
                None => rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI),
            };
            let r_self = footprint(&model);
            let (x, y) = match o.at {
                Some([x, y]) => {
                    if let Some((j, _)) = world.objects.iter().enumerate().find(|(_, p)| {
                        let d = (p.pose.translation.x - x).hypot(p.pose.translation.y - y);
                        d < 0.9 * (r_self + footprint(&p.model))
                    }) {
                        return Err(SimError::InvalidConfig(format!(
                            "scene object {} ({}) overlaps object {} ({})",
                            i + 1,
                            names[i],
                            j + 1,
                            names[j]
                        )));
                    }
                    (x, y)
                }
                None => free_spot(&world, r_self, &mut rng).ok_or_else(|| {
                    SimError::InvalidConfig(format!("scene object {} ({}): no free spot on the table", i + 1, names[i]))
                })?,
            };
            world.add_object(model, x, y, yaw)?;
        }
        Ok(BuiltScene { world, names })
    }
}

fn free_spot(world: &World, r_self: f64, rng: &mut ChaCha8Rng) -> Option<(f64, f64)> {
    for _ in 0..400 {
        let r = rng.gen_range(PLACE_RADIUS.0..PLACE_RADIUS.1);
        let b = rng.gen_range(-PLACE_BEARING..PLACE_BEARING);
        let (x, y) = (r * b.cos(), r * b.sin());
        let free = world.objects.iter().all(|o| {
            let d = (o.pose.translation.x - x).hypot(o.pose.translation.y - y);
            d > 0.95 * (r_self + footprint(&o.model))
        });
        if free {
            return Some((x, y));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_scene_builds_and_is_seeded() {
        let s = SceneSpec::default();
        let a = s.build(None).expect("builds");
        assert_eq!(a.names, ["cell phone", "cup", "book", "multimeter"]);
        assert_eq!(a.world.objects.len(), 4);
        assert_eq!(a.world.objects[3].class_name, "multimeter");
        assert_eq!(a, s.build(None).expect("builds"));
        assert_ne!(a.world, s.build(Some(8)).expect("builds").world);
        let c = a.world.objects[1].center();
        assert!((c.x - 0.72).abs() < 1e-12 && (c.y + 0.05).abs() < 1e-12);
    }

    #[test]
    fn repeated_classes_get_numbered_names_and_random_spots() {
        let o = |class: &str| SceneObject { class: class.into(), name: None, at: None, yaw_deg: None };
        let s = SceneSpec { seed: 3, robot_base: false, objects: vec![o("cup"), o("cup"), o("book")] };
        let b = s.build(None).expect("builds");
        assert_eq!(b.names, ["cup 1", "cup 2", "book"]);
        for p in &b.world.objects {
            let r = p.center().x.hypot(p.center().y);
            assert!((0.4..=0.9).contains(&r), "{r}");
        }
    }

    #[test]
    fn bad_scenes_are_errors() {
        let mut s = SceneSpec::default();
        s.objects[0].class = "unicorn".into();
        assert!(s.validate().expect_err("unknown").to_string().contains("unicorn"));
        let mut s = SceneSpec::default();
        s.objects[1].at = Some([0.551, -0.281]);
        assert!(s.build(None).expect_err("overlap").to_string().contains("overlaps"));
        let mut s = SceneSpec::default();
        s.objects[1].at = Some([3.0, 0.0]);
        assert!(s.validate().expect_err("off").to_string().contains("off the table"));
        let mut s = SceneSpec::default();
        s.objects[0].name = Some("cup".into());
        assert!(s.validate().expect_err("dup").to_string().contains("twice"));
        let s = SceneSpec { objects: vec![], ..SceneSpec::default() };
        assert!(s.validate().is_err());
    }
}
