//! Seeded dataset generation in COCO format: `DIR/images/NNNNNN.png` (RGB),
//! `DIR/depth/NNNNNN.png` (16-bit millimetres, same name), `DIR/annotations.json` (COCO), and
//! `DIR/cameras.json` (intrinsics and camera pose of every image, for 3D centroids).

use crate::camera::{helix_views, look_at, Camera, Intrinsics};
use crate::catalog::{self, ClassInfo};
use hri_coco::{self as coco, CocoDataset, Rle, Segmentation};
use crate::image_io;
use crate::render::{Frame, Renderer};
use crate::world::{ClassSet, World, WorldConfig};
use crate::SimError;
use indicatif::ProgressBar;
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// How the camera views are chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum Views {
    /// One random world per image, seen from the fixed Kinect or a random viewpoint on the
    /// person's side of the table.
    Scene,
    /// Eye-in-hand views of one object along a helix around it (teaching data).
    Helix,
}

/// Dataset parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetConfig {
    /// Output directory.
    pub out: PathBuf,
    /// Number of images.
    pub images: usize,
    /// Seed of everything.
    pub seed: u64,
    /// Classes objects are drawn from (for helix: the class of the viewed object).
    pub classes: ClassSet,
    /// Square image side, pixels.
    pub size: u32,
    /// View mode.
    pub views: Views,
}

/// Helix used for `--views helix`: radius, pitch per turn and number of turns, metres.
pub const HELIX: (f64, f64, f64) = (0.3, 0.1, 2.0);

/// Camera of one image in `cameras.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraRecord {
    /// COCO image id.
    pub image_id: u64,
    /// Intrinsics.
    pub intrinsics: Intrinsics,
    /// Camera -> world.
    pub pose: Isometry3<f64>,
}

/// What was written.
#[derive(Clone, Debug, PartialEq)]
pub struct DatasetSummary {
    /// Images written.
    pub images: usize,
    /// Annotations written.
    pub annotations: usize,
}

fn mix_seed(seed: u64, i: u64) -> u64 {
    let mut z = seed ^ i.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A random viewpoint on the person's side of the table, looking at the workspace.
fn random_view(k: Intrinsics, rng: &mut ChaCha8Rng) -> Camera {
    if rng.gen_bool(0.25) {
        return Camera::fixed(k);
    }
    let target = Point3::new(rng.gen_range(0.5..0.8), rng.gen_range(-0.25..0.25), 0.0);
    let az: f64 = rng.gen_range(-0.9..0.9);
    let el: f64 = rng.gen_range(0.35..1.0);
    let dist = rng.gen_range(0.55..1.2);
    let eye = target + Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()) * dist;
    Camera { intrinsics: k, pose: look_at(&eye, &target) }
}

/// World and camera of image `i` (deterministic in the seed and `i`).
pub fn view(cfg: &DatasetConfig, i: usize) -> Result<(World, Camera), SimError> {
    let k = Intrinsics::square(cfg.size);
    crate::camera::check_intrinsics(&k)?;
    match cfg.views {
        Views::Scene => {
            let s = mix_seed(cfg.seed, i as u64);
            let world = World::random(s, &WorldConfig { classes: cfg.classes, ..Default::default() })?;
            let mut rng = ChaCha8Rng::seed_from_u64(s ^ 0x00CA_3E1A);
            Ok((world, random_view(k, &mut rng)))
        }
        Views::Helix => {
            let world = helix_world(cfg.seed, cfg.classes)?;
            let (r, pitch, turns) = HELIX;
            let center = world.objects[0].center();
            let poses = helix_views(&center, r, pitch, turns, cfg.images.max(1));
            let pose = poses.get(i).copied().ok_or_else(|| SimError::InvalidConfig(format!("view {i} beyond {}", cfg.images)))?;
            Ok((world, Camera { intrinsics: k, pose }))
        }
    }
}

/// The world of a helix collection: the taught object (instance 1) of a class drawn from
/// `classes`, plus a few base-class distractors around it.
pub fn helix_world(seed: u64, classes: ClassSet) -> Result<World, SimError> {
    let mut world = World::empty(seed, true);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let pool = classes.classes();
    let target = pool[rng.gen_range(0..pool.len())];
    let model = catalog::build_instance(target.id, &mut rng).ok_or(SimError::UnknownClass(target.id))?;
    let yaw = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
    world.add_object(model, rng.gen_range(0.55..0.7), rng.gen_range(-0.15..0.15), yaw)?;
    let base = catalog::base_classes();
    for _ in 0..rng.gen_range(0..5) {
        let c = base[rng.gen_range(0..base.len())];
        world.place_random(c.id, &mut rng)?;
    }
    Ok(world)
}

fn categories() -> Vec<coco::Category> {
    catalog::CLASSES
        .iter()
        .map(|c: &ClassInfo| coco::Category::new(c.id as u64, c.name.to_string(), c.supercategory.to_string()))
        .collect()
}

/// COCO annotations of one frame; ids start at `first_id`.
pub fn frame_annotations(frame: &Frame, image_id: u64, first_id: u64) -> Vec<coco::Annotation> {
    let (w, h) = (frame.image.width, frame.image.height);
    frame
        .objects
        .iter()
        .enumerate()
        .map(|(k, o)| {
            let mask: Vec<bool> = frame.instance_mask.iter().map(|&m| u32::from(m) == o.instance_id).collect();
            coco::Annotation {
                segmentation: Some(Segmentation::Rle(Rle::encode(&mask, w, h))),
                ..coco::Annotation::new(first_id + k as u64, image_id, o.class_id as u64, o.bbox.to_xywh(), o.visible_pixels as f64)
            }
        })
        .collect()
}

fn mkdir(p: &Path) -> Result<(), SimError> {
    std::fs::create_dir_all(p).map_err(|source| SimError::Io { path: p.to_path_buf(), source })
}

/// Writes the dataset; images are rendered and encoded in parallel, files and ids are
/// independent of the thread count.
pub fn generate(cfg: &DatasetConfig, progress: Option<&ProgressBar>) -> Result<DatasetSummary, SimError> {
    if cfg.images == 0 {
        return Err(SimError::InvalidConfig("--images must be at least 1".into()));
    }
    if !(16..=4096).contains(&cfg.size) {
        return Err(SimError::InvalidConfig(format!("--size {} must be within 16..=4096", cfg.size)));
    }
    let img_dir = cfg.out.join("images");
    let depth_dir = cfg.out.join("depth");
    mkdir(&img_dir)?;
    mkdir(&depth_dir)?;
    let renderer = Renderer::default();
    let per_image: Vec<(coco::Image, Vec<coco::Annotation>, CameraRecord)> = (0..cfg.images)
        .into_par_iter()
        .map(|i| {
            let (world, cam) = view(cfg, i)?;
            let frame = renderer.render(&world, &cam);
            let id = i as u64 + 1;
            let name = format!("{id:06}.png");
            image_io::write_rgb_png(&img_dir.join(&name), frame.image.width, frame.image.height, &frame.image.rgb)?;
            image_io::write_depth_png(&depth_dir.join(&name), &frame.image)?;
            let anns = frame_annotations(&frame, id, 0);
            if let Some(p) = progress {
                p.inc(1);
            }
            let image = coco::Image::new(id, name, frame.image.width, frame.image.height);
            Ok((image, anns, CameraRecord { image_id: id, intrinsics: cam.intrinsics, pose: cam.pose }))
        })
        .collect::<Result<_, SimError>>()?;
    let mut ds = CocoDataset {
        info: Some(coco::Info {
            description: Some(format!("hri-sim {:?} views, classes {:?}, seed {}", cfg.views, cfg.classes, cfg.seed)),
            version: Some(env!("CARGO_PKG_VERSION").to_string()),
            contributor: Some("hri-sim".into()),
            ..Default::default()
        }),
        licenses: Vec::new(),
        images: Vec::with_capacity(cfg.images),
        annotations: Vec::new(),
        categories: categories(),
    };
    let mut cams = Vec::with_capacity(cfg.images);
    let mut next = 1u64;
    for (im, anns, cam) in per_image {
        ds.images.push(im);
        for mut a in anns {
            a.id = next;
            next += 1;
            ds.annotations.push(a);
        }
        cams.push(cam);
    }
    ds.write(&cfg.out.join("annotations.json"))?;
    let cam_path = cfg.out.join("cameras.json");
    let json = serde_json::to_vec(&cams).map_err(|e| SimError::InvalidConfig(e.to_string()))?;
    std::fs::write(&cam_path, json).map_err(|source| SimError::Io { path: cam_path, source })?;
    Ok(DatasetSummary { images: ds.images.len(), annotations: ds.annotations.len() })
}
