//! Object catalog: base classes (named after COCO categories found on a desk, known to the
//! shipped detector) and novel classes for teaching, each a seeded family of primitive shapes.
//!
//! Ids are stable: base classes are 1..=23 and novel classes 24..=33 in the order of
//! [`CLASSES`]; new classes are only ever appended.
//!
//! Deliberately confusable pairs (novel vs base), see [`CONFUSABLE_PAIRS`]:
//! multimeter / cell phone (dark slab with a screen), rubik's cube / book (small box),
//! screwdriver / toothbrush (long thin handle with a head), pliers / scissors (two crossed
//! handles), tape measure / clock (round case on its edge), glue gun / hair drier (pistol),
//! breadboard / keyboard (flat slab with a grid), wire spool / cup (upright cylinder),
//! soldering iron / knife (handle and a metal blade or shaft), oscilloscope probe / toothbrush.

use crate::geometry::{Placed, Shape, V3};
use crate::material::{hsv, Material, Pattern, Rgb};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f32::consts::{FRAC_PI_2, PI};

/// One class of the catalog.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ClassInfo {
    /// Stable category id (COCO `category_id`).
    pub id: u32,
    /// Class label, as spoken and as written in COCO `categories[].name`.
    pub name: &'static str,
    /// True for classes the shipped detector does not know (taught by the person).
    pub novel: bool,
    /// COCO supercategory.
    pub supercategory: &'static str,
    /// Classes this one is deliberately made to resemble.
    pub confusable_with: &'static [&'static str],
}

const fn c(
    id: u32,
    name: &'static str,
    novel: bool,
    supercategory: &'static str,
    confusable_with: &'static [&'static str],
) -> ClassInfo {
    ClassInfo { id, name, novel, supercategory, confusable_with }
}

/// Every class, base first; the index is `id - 1`.
pub const CLASSES: &[ClassInfo] = &[
    c(1, "cup", false, "kitchen", &["wire spool"]),
    c(2, "bottle", false, "kitchen", &[]),
    c(3, "cell phone", false, "electronic", &["multimeter"]),
    c(4, "laptop", false, "electronic", &[]),
    c(5, "keyboard", false, "electronic", &["breadboard"]),
    c(6, "mouse", false, "electronic", &[]),
    c(7, "book", false, "indoor", &["rubik's cube"]),
    c(8, "scissors", false, "indoor", &["pliers"]),
    c(9, "remote", false, "electronic", &[]),
    c(10, "bowl", false, "kitchen", &[]),
    c(11, "banana", false, "food", &[]),
    c(12, "apple", false, "food", &[]),
    c(13, "orange", false, "food", &[]),
    c(14, "clock", false, "indoor", &["tape measure"]),
    c(15, "vase", false, "indoor", &[]),
    c(16, "teddy bear", false, "indoor", &[]),
    c(17, "toothbrush", false, "indoor", &["screwdriver", "oscilloscope probe"]),
    c(18, "spoon", false, "kitchen", &[]),
    c(19, "knife", false, "kitchen", &["soldering iron"]),
    c(20, "potted plant", false, "furniture", &[]),
    c(21, "hair drier", false, "indoor", &["glue gun"]),
    c(22, "donut", false, "food", &[]),
    c(23, "fork", false, "kitchen", &[]),
    c(24, "multimeter", true, "tool", &["cell phone"]),
    c(25, "soldering iron", true, "tool", &["knife"]),
    c(26, "rubik's cube", true, "toy", &["book"]),
    c(27, "screwdriver", true, "tool", &["toothbrush"]),
    c(28, "pliers", true, "tool", &["scissors"]),
    c(29, "oscilloscope probe", true, "tool", &["toothbrush"]),
    c(30, "tape measure", true, "tool", &["clock"]),
    c(31, "glue gun", true, "tool", &["hair drier"]),
    c(32, "breadboard", true, "electronic", &["keyboard"]),
    c(33, "wire spool", true, "electronic", &["cup"]),
];

/// Novel/base pairs built to look alike.
pub const CONFUSABLE_PAIRS: &[(&str, &str)] = &[
    ("multimeter", "cell phone"),
    ("rubik's cube", "book"),
    ("screwdriver", "toothbrush"),
    ("pliers", "scissors"),
    ("tape measure", "clock"),
    ("glue gun", "hair drier"),
    ("breadboard", "keyboard"),
    ("wire spool", "cup"),
    ("soldering iron", "knife"),
    ("oscilloscope probe", "toothbrush"),
];

/// Base classes (known to the shipped detector), in id order.
pub fn base_classes() -> Vec<ClassInfo> {
    CLASSES.iter().filter(|c| !c.novel).copied().collect()
}

/// Novel classes (for teaching), in id order.
pub fn novel_classes() -> Vec<ClassInfo> {
    CLASSES.iter().filter(|c| c.novel).copied().collect()
}

/// Class by stable id.
pub fn class_by_id(id: u32) -> Option<ClassInfo> {
    CLASSES.get((id as usize).checked_sub(1)?).copied()
}

/// Class by label (exact match).
pub fn class_by_name(name: &str) -> Option<ClassInfo> {
    CLASSES.iter().find(|c| c.name == name).copied()
}

/// A primitive with its appearance, posed in the object frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Part {
    /// Shape and pose in the object frame.
    pub placed: Placed,
    /// Appearance.
    pub material: Material,
}

/// One instance's geometry: parts in an object frame centred on its 3D box.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectModel {
    /// Category id.
    pub class_id: u32,
    /// Parts, object frame (origin at the centre of the axis-aligned 3D box).
    pub parts: Vec<Part>,
    /// Half extents of the 3D box.
    pub half_extents: V3,
}

struct B<'a> {
    rng: &'a mut ChaCha8Rng,
    parts: Vec<Part>,
}

fn pose(p: [f32; 3], rpy: [f32; 3]) -> Isometry3<f32> {
    Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]))
}

impl B<'_> {
    fn u(&mut self, a: f32, b: f32) -> f32 {
        self.rng.gen_range(a..=b)
    }
    fn pick<T: Copy>(&mut self, xs: &[T]) -> T {
        xs[self.rng.gen_range(0..xs.len())]
    }
    /// Colour near hue `h` (turns) with jitter.
    fn hue(&mut self, h: f32, s: f32, v: f32, dh: f32) -> Rgb {
        let h = h + self.u(-dh, dh);
        let s = (s + self.u(-0.08, 0.08)).clamp(0.0, 1.0);
        let v = (v + self.u(-0.08, 0.08)).clamp(0.02, 1.0);
        hsv(h, s, v)
    }
    fn grey(&mut self, v: f32) -> Rgb {
        let v = (v + self.u(-0.05, 0.05)).clamp(0.02, 1.0);
        [v, v, v * 1.02]
    }
    fn add(&mut self, shape: Shape, p: [f32; 3], rpy: [f32; 3], m: Material) {
        self.parts.push(Part { placed: Placed { shape, pose: pose(p, rpy) }, material: m });
    }
    fn cuboid(&mut self, half: [f32; 3], p: [f32; 3], rpy: [f32; 3], m: Material) {
        self.add(Shape::Cuboid { half }, p, rpy, m);
    }
    fn cyl(&mut self, r: f32, hh: f32, p: [f32; 3], rpy: [f32; 3], m: Material) {
        self.add(Shape::Cylinder { radius: r, half_height: hh }, p, rpy, m);
    }
    fn ell(&mut self, radii: [f32; 3], p: [f32; 3], rpy: [f32; 3], m: Material) {
        self.add(Shape::Ellipsoid { radii, clip_top: None }, p, rpy, m);
    }
    fn cap(&mut self, r: f32, hl: f32, p: [f32; 3], rpy: [f32; 3], m: Material) {
        self.add(Shape::Capsule { radius: r, half_length: hl }, p, rpy, m);
    }
    fn torus(&mut self, major: f32, minor: f32, p: [f32; 3], rpy: [f32; 3], m: Material) {
        self.add(Shape::Torus { major, minor }, p, rpy, m);
    }
    /// Half-dome (flat face down, resting on z = `z0`).
    fn dome(&mut self, radii: [f32; 3], p: [f32; 3], yaw: f32, m: Material) {
        self.add(Shape::Ellipsoid { radii, clip_top: Some(0.0) }, p, [PI, 0.0, yaw], m);
    }
}

fn metal(b: &mut B, v: f32) -> Material {
    let g = b.grey(v);
    Material::plain(g).with(Pattern::Noise { scale: 300.0, amp: 0.06 }).shiny(0.6)
}

fn plastic(c: Rgb) -> Material {
    Material::plain(c).shiny(0.25)
}

const Y: [f32; 3] = [0.0, 0.0, 0.0];
/// Roll that lays a z-axis primitive along x / y.
const ALONG_X: [f32; 3] = [0.0, FRAC_PI_2, 0.0];
const ALONG_Y: [f32; 3] = [FRAC_PI_2, 0.0, 0.0];

fn build_parts(id: u32, b: &mut B) {
    match id {
        // cup: cylinder, dark interior disc, side handle
        1 => {
            let r = b.u(0.034, 0.045);
            let h = b.u(0.08, 0.11);
            let col = rhue(b, 0.6, 0.85, 0.0);
            let mut m = Material::plain(col).shiny(0.4);
            if b.rng.gen_bool(0.5) {
                let c2 = b.grey(0.95);
                m = m.with(Pattern::Stripes { axis: 2, period: b.u(0.015, 0.03), duty: 0.35, color: c2 });
            }
            b.cyl(r, h / 2.0, [0.0, 0.0, h / 2.0], Y, m.clone());
            let inner = b.hue(0.07, 0.7, 0.18, 0.03);
            b.cyl(r * 0.86, 0.001, [0.0, 0.0, h - 0.0005], Y, Material::plain(inner));
            b.torus(h * 0.28, 0.0065, [r + h * 0.16, 0.0, h * 0.55], ALONG_Y, m);
        }
        // bottle: body, shoulder, neck, cap, label band
        2 => {
            let r = b.u(0.028, 0.04);
            let h = b.u(0.13, 0.2);
            let col = b.pick(&[[0.1, 0.45, 0.2], [0.15, 0.35, 0.75], [0.45, 0.25, 0.1], [0.8, 0.85, 0.9]]);
            let m = Material::plain(col).with(Pattern::Noise { scale: 40.0, amp: 0.08 }).shiny(0.7);
            b.cyl(r, h / 2.0, [0.0, 0.0, h / 2.0], Y, m.clone());
            b.ell([r, r, r * 0.8], [0.0, 0.0, h], Y, m.clone());
            b.cyl(r * 0.38, 0.025, [0.0, 0.0, h + r * 0.6 + 0.02], Y, m);
            let cap = rhue(b, 0.8, 0.8, 0.0);
            b.cyl(r * 0.42, 0.009, [0.0, 0.0, h + r * 0.6 + 0.048], Y, plastic(cap));
            let lab = rhue(b, 0.5, 0.9, 0.0);
            let ink = rhue(b, 0.9, 0.4, 0.0);
            b.cyl(
                r + 0.0008,
                h * 0.2,
                [0.0, 0.0, h * 0.5],
                Y,
                Material::plain(lab).with(Pattern::Stripes { axis: 2, period: 0.012, duty: 0.3, color: ink }),
            );
        }
        // cell phone: thin dark slab, glass screen, camera dot
        3 => {
            let (w, l, t) = (b.u(0.034, 0.04), b.u(0.068, 0.08), b.u(0.0035, 0.0055));
            let body = b.pick(&[[0.05, 0.05, 0.06], [0.85, 0.85, 0.87], [0.2, 0.22, 0.3], [0.6, 0.5, 0.45]]);
            let screen = b.hue(0.6, 0.6, 0.25, 0.05);
            let m = Material::plain(body)
                .with(Pattern::Screen { axis: 2, center: [0.0, 0.0], half: [w - 0.003, l - 0.007], color: screen })
                .with(Pattern::Grid { axis: 2, period: 0.012, gap: 0.004, half: [w - 0.006, l * 0.5], color: rhue(b, 0.5, 0.6, 0.0) })
                .shiny(0.8);
            b.cuboid([w, l, t], [0.0, 0.0, t], Y, m);
        }
        // laptop: base with keyboard, lid tilted back with screen
        4 => {
            let (w, d) = (b.u(0.14, 0.17), b.u(0.1, 0.12));
            let body = b.pick(&[[0.7, 0.71, 0.73], [0.12, 0.12, 0.13], [0.35, 0.36, 0.4]]);
            let key = if body[0] > 0.5 { [0.15, 0.15, 0.16] } else { [0.45, 0.45, 0.47] };
            let base = Material::plain(body)
                .with(Pattern::Grid { axis: 2, period: 0.018, gap: 0.003, half: [w - 0.015, d * 0.45], color: key })
                .shiny(0.3);
            b.cuboid([w, d, 0.009], [0.0, 0.0, 0.009], Y, base);
            let ang = b.u(0.25, 0.45);
            let screen = b.hue(0.58, 0.5, 0.35, 0.1);
            let lid = Material::plain(body).with(Pattern::Screen { axis: 2, center: [0.0, 0.0], half: [w - 0.012, d - 0.012], color: screen });
            let (s, c) = ang.sin_cos();
            // lid hinged at the back edge (y = +d), leaning back by `ang` from vertical
            b.cuboid([w, d, 0.004], [0.0, d + d * s, 0.018 + d * c], [-(FRAC_PI_2 - ang), 0.0, 0.0], lid);
        }
        // keyboard: long low slab with a grid of keys
        5 => {
            let (w, d) = (b.u(0.2, 0.23), b.u(0.065, 0.08));
            let body = b.pick(&[[0.06, 0.06, 0.07], [0.88, 0.88, 0.86], [0.4, 0.4, 0.43]]);
            let key = if body[0] > 0.5 { [0.7, 0.7, 0.7] } else { [0.22, 0.22, 0.24] };
            let m = Material::plain(body).with(Pattern::Grid { axis: 2, period: 0.019, gap: 0.004, half: [w - 0.008, d - 0.006], color: key });
            b.cuboid([w, d, 0.012], [0.0, 0.0, 0.012], Y, m);
        }
        // mouse: half-ellipsoid dome with a button split and wheel
        6 => {
            let (rx, ry, rz) = (b.u(0.027, 0.033), b.u(0.05, 0.06), b.u(0.016, 0.022));
            let col = b.pick(&[[0.08, 0.08, 0.09], [0.9, 0.9, 0.9], [0.6, 0.6, 0.62], [0.2, 0.3, 0.6]]);
            let line = if col[0] > 0.5 { [0.3, 0.3, 0.3] } else { [0.5, 0.5, 0.5] };
            let m = Material::plain(col).with(Pattern::Stripes { axis: 0, period: 1.0, duty: 0.0015, color: line }).shiny(0.5);
            b.dome([rx, ry, rz], [0.0, 0.0, 0.0], 0.0, m);
            b.cyl(0.005, 0.003, [0.0, ry * 0.45, rz * 0.85], ALONG_X, Material::plain([0.2, 0.2, 0.2]));
        }
        // book: white page block, two covers, spine, printed title
        7 => {
            let (w, l, t) = (b.u(0.06, 0.11), b.u(0.08, 0.13), b.u(0.008, 0.025));
            let cov = rhue(b, 0.65, 0.6, 0.0);
            let ink = if b.rng.gen_bool(0.5) { [0.95, 0.92, 0.85] } else { [0.05, 0.05, 0.05] };
            let pages = Material::plain([0.93, 0.91, 0.85]).with(Pattern::Stripes { axis: 2, period: 0.0016, duty: 0.3, color: [0.8, 0.78, 0.72] });
            b.cuboid([w - 0.002, l - 0.003, t - 0.0015], [0.002, 0.0, t], Y, pages);
            let top = Material::plain(cov)
                .with(Pattern::Marks { axis: 2, half: [w * 0.6, l * 0.3], line: 0.012, seed: b.rng.gen(), color: ink })
                .with(Pattern::Noise { scale: 80.0, amp: 0.08 });
            b.cuboid([w, l, 0.0015], [0.0, 0.0, 2.0 * t - 0.0015], Y, top);
            b.cuboid([w, l, 0.0015], [0.0, 0.0, 0.0015], Y, Material::plain(cov));
            b.cuboid([0.0015, l, t], [-w + 0.0015, 0.0, t], Y, Material::plain(cov));
        }
        // scissors: two crossed blades and two ring handles
        8 => {
            let bl = b.u(0.055, 0.075);
            let a = b.u(0.08, 0.25);
            let steel = metal(b, 0.75);
            let hc = rhue(b, 0.8, 0.75, 0.0);
            for s in [-1.0f32, 1.0] {
                let yaw = s * a;
                let (sn, cs) = yaw.sin_cos();
                b.cuboid([bl / 2.0, 0.005, 0.0015], [cs * bl / 2.0, sn * bl / 2.0, 0.006 + s * 0.0016], [0.0, 0.0, yaw], steel.clone());
                let hy = -s * 0.02;
                b.torus(0.014, 0.004, [-0.022, hy, 0.005], Y, plastic(hc));
            }
            b.cyl(0.003, 0.004, [0.0, 0.0, 0.006], Y, Material::plain([0.3, 0.3, 0.3]));
        }
        // remote: long slab with button grid and a red power button
        9 => {
            let (w, l, t) = (b.u(0.02, 0.026), b.u(0.075, 0.095), b.u(0.008, 0.012));
            let col = b.pick(&[[0.06, 0.06, 0.07], [0.3, 0.3, 0.32], [0.75, 0.75, 0.77]]);
            let btn = if col[0] > 0.5 { [0.2, 0.2, 0.25] } else { [0.55, 0.55, 0.6] };
            let m = Material::plain(col)
                .with(Pattern::Grid { axis: 2, period: 0.011, gap: 0.004, half: [w - 0.004, l * 0.55], color: btn })
                .with(Pattern::Screen { axis: 2, center: [0.0, l * 0.78], half: [0.004, 0.004], color: [0.85, 0.1, 0.1] })
                .shiny(0.3);
            b.cuboid([w, l, t], [0.0, 0.0, t], Y, m);
        }
        // bowl: lower half-ellipsoid, inner disc and rim
        10 => {
            let r = b.u(0.06, 0.085);
            let h = r * b.u(0.5, 0.7);
            let col = rhue(b, 0.45, 0.85, 0.0);
            let m = Material::plain(col).shiny(0.45);
            b.add(Shape::Ellipsoid { radii: [r, r, h], clip_top: Some(0.0) }, [0.0, 0.0, h], Y, m.clone());
            let inner = [col[0] * 0.8, col[1] * 0.8, col[2] * 0.8];
            b.cyl(r * 0.95, 0.0008, [0.0, 0.0, h], Y, Material::plain(inner).with(Pattern::Noise { scale: 30.0, amp: 0.1 }));
            b.torus(r * 0.97, 0.0035, [0.0, 0.0, h], Y, m);
        }
        // banana: chain of capsules along an arc, brown tips
        11 => {
            let rad = b.u(0.08, 0.11);
            let arc = b.u(1.1, 1.5);
            let n = 7;
            let yel = b.hue(0.14, 0.85, 0.9, 0.02);
            let m = Material::plain(yel).with(Pattern::Spots { scale: 250.0, density: 0.15, color: [0.35, 0.25, 0.08] });
            for i in 0..n {
                let f = (i as f32 + 0.5) / n as f32;
                let th = -arc / 2.0 + arc * f;
                let rr = 0.017 * (1.0 - (2.0 * f - 1.0).powi(2) * 0.55);
                let seg = rad * arc / n as f32;
                b.cap(rr, seg * 0.55, [rad * th.sin(), rad * (1.0 - th.cos()), 0.018], [0.0, FRAC_PI_2, th], m.clone());
            }
            let tip = Material::plain([0.25, 0.18, 0.06]);
            let th = arc / 2.0 + 0.05;
            b.cap(0.005, 0.008, [rad * th.sin(), rad * (1.0 - th.cos()), 0.018], [0.0, FRAC_PI_2, th], tip);
        }
        // apple: slightly squashed sphere with streaks and a stem
        12 => {
            let r = b.u(0.035, 0.045);
            let h = b.pick(&[0.0, 0.02, 0.25, 0.13]);
            let col = b.hue(h, 0.85, 0.75, 0.02);
            let streak = [col[0] * 0.7 + 0.2, col[1] * 0.8 + 0.1, col[2] * 0.6];
            let m = Material::plain(col)
                .with(Pattern::Stripes { axis: 0, period: 0.006, duty: 0.25, color: streak })
                .with(Pattern::Noise { scale: 60.0, amp: 0.12 })
                .shiny(0.5);
            b.ell([r, r, r * 0.88], [0.0, 0.0, r * 0.88], Y, m);
            b.cap(0.0025, 0.009, [0.0, 0.0, r * 1.76 + 0.006], [0.2, 0.0, 0.0], Material::plain([0.3, 0.2, 0.08]));
        }
        // orange: dimpled orange sphere
        13 => {
            let r = b.u(0.035, 0.045);
            let col = b.hue(0.075, 0.95, 0.95, 0.015);
            let m = Material::plain(col)
                .with(Pattern::Noise { scale: 700.0, amp: 0.15 })
                .with(Pattern::Spots { scale: 500.0, density: 0.5, color: [col[0] * 0.85, col[1] * 0.8, col[2]] })
                .shiny(0.3);
            b.ell([r, r, r * 0.96], [0.0, 0.0, r * 0.96], Y, m);
            b.cyl(0.004, 0.001, [0.0, 0.0, r * 1.92], Y, Material::plain([0.25, 0.35, 0.1]));
        }
        // clock: disc standing on its edge with a dial, two feet
        14 => {
            let r = b.u(0.055, 0.08);
            let t = b.u(0.018, 0.03);
            let body = rhue(b, 0.6, 0.7, 0.0);
            let face = b.grey(0.93);
            let m = Material::plain(body)
                .with(Pattern::Dial { axis: 2, center: [0.0, 0.0], radius: r * 0.85, ticks: 12, face, ink: [0.05, 0.05, 0.05] })
                .shiny(0.5);
            b.cyl(r, t, [0.0, 0.0, r + 0.008], [-FRAC_PI_2, 0.0, 0.0], m);
            let foot = Material::plain([0.15, 0.15, 0.15]);
            b.cuboid([0.008, t * 0.8, 0.004], [-r * 0.55, 0.0, 0.004], Y, foot.clone());
            b.cuboid([0.008, t * 0.8, 0.004], [r * 0.55, 0.0, 0.004], Y, foot);
        }
        // vase: round body, neck, lip; glazed with a pattern
        15 => {
            let r = b.u(0.04, 0.06);
            let h = b.u(0.12, 0.2);
            let col = rhue(b, 0.55, 0.7, 0.0);
            let c2 = rhue(b, 0.5, 0.9, 0.0);
            let pat = if b.rng.gen_bool(0.5) {
                Pattern::Stripes { axis: 2, period: b.u(0.02, 0.04), duty: 0.3, color: c2 }
            } else {
                Pattern::Checker { period: b.u(0.015, 0.03), color: c2 }
            };
            let m = Material::plain(col).with(pat).shiny(0.7);
            b.ell([r, r, h * 0.35], [0.0, 0.0, h * 0.35], Y, m.clone());
            b.cyl(r * 0.45, h * 0.25, [0.0, 0.0, h * 0.7], Y, m.clone());
            b.torus(r * 0.5, 0.006, [0.0, 0.0, h * 0.95], Y, m);
        }
        // teddy bear: body, head, ears, muzzle, arms and legs, fur noise
        16 => {
            let s = b.u(0.8, 1.2);
            let fur = b.hue(0.08, 0.6, 0.5, 0.03);
            let m = Material::plain(fur).with(Pattern::Noise { scale: 400.0, amp: 0.25 });
            let light = Material::plain([fur[0] * 1.5 + 0.1, fur[1] * 1.5 + 0.1, fur[2] * 1.4 + 0.1]).with(Pattern::Noise { scale: 400.0, amp: 0.2 });
            b.ell([0.045 * s, 0.038 * s, 0.055 * s], [0.0, 0.0, 0.055 * s], Y, m.clone());
            b.ell([0.035 * s, 0.033 * s, 0.033 * s], [0.0, -0.005 * s, 0.135 * s], Y, m.clone());
            b.ell([0.012 * s, 0.008 * s, 0.012 * s], [-0.026 * s, 0.0, 0.163 * s], Y, m.clone());
            b.ell([0.012 * s, 0.008 * s, 0.012 * s], [0.026 * s, 0.0, 0.163 * s], Y, m.clone());
            b.ell([0.015 * s, 0.012 * s, 0.011 * s], [0.0, -0.034 * s, 0.128 * s], Y, light);
            for x in [-1.0f32, 1.0] {
                b.cap(0.013 * s, 0.02 * s, [x * 0.05 * s, -0.01 * s, 0.07 * s], [0.0, x * 0.6, 0.0], m.clone());
                b.cap(0.015 * s, 0.018 * s, [x * 0.025 * s, -0.03 * s, 0.015 * s], [FRAC_PI_2, 0.0, 0.0], m.clone());
                b.ell([0.005 * s, 0.004 * s, 0.005 * s], [x * 0.012 * s, -0.03 * s, 0.145 * s], Y, Material::plain([0.02, 0.02, 0.02]).shiny(0.8));
            }
        }
        // toothbrush: slim handle along x, bristle head at one end
        17 => {
            let l = b.u(0.08, 0.095);
            let col = rhue(b, 0.7, 0.8, 0.0);
            let c2 = b.grey(0.95);
            b.cap(0.0055, l, [0.0, 0.0, 0.0055], ALONG_X, plastic(col).with(Pattern::Stripes { axis: 2, period: 0.03, duty: 0.25, color: c2 }));
            let br = b.pick(&[[0.95, 0.95, 0.95], [0.3, 0.6, 0.95], [0.95, 0.4, 0.5]]);
            b.cuboid([0.012, 0.005, 0.005], [l - 0.008, 0.0, 0.014], Y, Material::plain(br).with(Pattern::Noise { scale: 900.0, amp: 0.3 }));
        }
        // spoon: flat handle and shallow bowl, polished steel
        18 => {
            let l = b.u(0.06, 0.08);
            let m = metal(b, 0.8);
            b.cuboid([l, 0.006, 0.0015], [-l * 0.5, 0.0, 0.004], [0.0, -0.05, 0.0], m.clone());
            b.add(Shape::Ellipsoid { radii: [0.025, 0.017, 0.008], clip_top: Some(0.0) }, [l * 0.65, 0.0, 0.008], Y, m.clone());
            b.cyl(0.0155, 0.0006, [l * 0.65, 0.0, 0.008], Y, m);
        }
        // knife: handle and a long thin blade
        19 => {
            let bl = b.u(0.05, 0.08);
            let handle = b.pick(&[[0.05, 0.05, 0.05], [0.35, 0.2, 0.1], [0.8, 0.8, 0.8]]);
            b.cuboid([0.045, 0.008, 0.007], [-0.045, 0.0, 0.007], Y, Material::plain(handle).with(Pattern::Wood { scale: 150.0, color: [handle[0] * 0.7, handle[1] * 0.7, handle[2] * 0.7] }));
            let m = metal(b, 0.82);
            b.cuboid([bl, 0.011, 0.0012], [bl, 0.003, 0.004], Y, m);
        }
        // potted plant: terracotta pot, soil, cluster of leaves
        20 => {
            let r = b.u(0.04, 0.055);
            let h = b.u(0.06, 0.09);
            let pot = b.pick(&[[0.7, 0.35, 0.2], [0.9, 0.9, 0.88], [0.2, 0.25, 0.35]]);
            b.cyl(r, h / 2.0, [0.0, 0.0, h / 2.0], Y, Material::plain(pot).with(Pattern::Noise { scale: 90.0, amp: 0.1 }));
            b.cyl(r * 0.92, 0.001, [0.0, 0.0, h], Y, Material::plain([0.2, 0.13, 0.07]).with(Pattern::Noise { scale: 500.0, amp: 0.3 }));
            let n = b.rng.gen_range(5..9);
            for i in 0..n {
                let a = i as f32 / n as f32 * 2.0 * PI + b.u(-0.3, 0.3);
                let tilt = b.u(0.4, 0.9);
                let len = b.u(0.035, 0.055);
                let g = b.hue(0.3, 0.7, 0.45, 0.04);
                let lm = Material::plain(g).with(Pattern::Stripes { axis: 0, period: 1.0, duty: 0.003, color: [g[0] * 1.4, g[1] * 1.3, g[2] * 1.2] });
                let (sn, cs) = a.sin_cos();
                let off = len * tilt.sin();
                b.ell([0.005, 0.016, len], [cs * off, sn * off, h + len * tilt.cos() * 0.9], [tilt * -sn, tilt * cs, 0.0], lm);
            }
        }
        // hair drier: pistol standing on its handle, round nozzle, rear grille
        21 => {
            let col = rhue(b, 0.5, 0.75, 0.0);
            let m = plastic(col);
            let hl = b.u(0.05, 0.06);
            b.cap(0.017, hl, [0.0, 0.0, hl + 0.017], Y, m.clone());
            let br = b.u(0.033, 0.04);
            let bz = 2.0 * hl + 0.03;
            b.cyl(br, 0.055, [0.02, 0.0, bz], ALONG_X, m.clone().with(Pattern::Grid { axis: 0, period: 0.008, gap: 0.004, half: [br * 0.7, br * 0.7], color: [0.1, 0.1, 0.1] }));
            b.cyl(br * 0.7, 0.02, [0.09, 0.0, bz], ALONG_X, Material::plain([col[0] * 0.6, col[1] * 0.6, col[2] * 0.6]));
            b.cyl(0.008, 0.004, [-0.012, -0.017, hl + 0.03], ALONG_Y, Material::plain([0.9, 0.9, 0.9]));
        }
        // donut: torus with icing on the top half and sprinkles
        22 => {
            let r = b.u(0.03, 0.04);
            let rr = r * b.u(0.4, 0.55);
            let dough = b.hue(0.08, 0.6, 0.75, 0.02);
            let icing = b.pick(&[[0.95, 0.6, 0.7], [0.35, 0.2, 0.1], [0.95, 0.95, 0.9], [0.6, 0.3, 0.7]]);
            let m = Material::plain(dough)
                .with(Pattern::Stripes { axis: 2, period: 1.0, duty: 0.5, color: icing })
                .with(Pattern::Spots { scale: 300.0, density: 0.25, color: [0.2, 0.7, 0.9] })
                .shiny(0.3);
            b.torus(r, rr, [0.0, 0.0, rr], Y, m);
        }
        // fork: handle, neck and four tines, steel
        23 => {
            let l = b.u(0.06, 0.075);
            let m = metal(b, 0.78);
            b.cuboid([l, 0.006, 0.0015], [-l * 0.5, 0.0, 0.003], Y, m.clone());
            b.cuboid([0.008, 0.011, 0.0015], [l * 0.55, 0.0, 0.003], Y, m.clone());
            for i in 0..4 {
                let y = -0.0085 + i as f32 * 0.0057;
                b.cuboid([0.02, 0.0012, 0.0015], [l * 0.55 + 0.027, y, 0.003], Y, m.clone());
            }
        }
        // multimeter: thick slab in a coloured holster, LCD, rotary dial, jacks
        24 => {
            let (w, l, t) = (b.u(0.036, 0.045), b.u(0.075, 0.09), b.u(0.014, 0.02));
            let holster = b.pick(&[[0.95, 0.75, 0.05], [0.9, 0.4, 0.05], [0.8, 0.1, 0.1], [0.1, 0.35, 0.2]]);
            let face = b.grey(0.18);
            let lcd = b.hue(0.25, 0.15, 0.62, 0.03);
            let m = Material::plain(face)
                .with(Pattern::Screen { axis: 2, center: [0.0, l * 0.5], half: [w * 0.7, l * 0.22], color: lcd })
                .with(Pattern::Marks { axis: 2, half: [w * 0.5, l * 0.1], line: 0.009, seed: b.rng.gen(), color: [0.1, 0.1, 0.1] })
                .with(Pattern::Dial { axis: 2, center: [0.0, -l * 0.15], radius: w * 0.5, ticks: 10, face: [0.1, 0.1, 0.1], ink: [0.9, 0.9, 0.9] })
                .with(Pattern::Screen { axis: 2, center: [-w * 0.45, -l * 0.8], half: [0.004, 0.004], color: [0.8, 0.1, 0.1] })
                .with(Pattern::Screen { axis: 2, center: [w * 0.45, -l * 0.8], half: [0.004, 0.004], color: [0.05, 0.05, 0.05] });
            b.cuboid([w - 0.003, l - 0.003, 0.001], [0.0, 0.0, 2.0 * t + 0.001], Y, m);
            b.cuboid([w, l, t], [0.0, 0.0, t], Y, Material::plain(holster).with(Pattern::Noise { scale: 120.0, amp: 0.1 }));
        }
        // soldering iron: thick grip, metal shaft, pointed tip, cable stub
        25 => {
            let grip = b.pick(&[[0.1, 0.1, 0.12], [0.1, 0.25, 0.7], [0.7, 0.1, 0.1]]);
            let gl = b.u(0.045, 0.06);
            b.cap(0.011, gl, [0.0, 0.0, 0.011], ALONG_X, Material::plain(grip).with(Pattern::Stripes { axis: 2, period: 0.008, duty: 0.3, color: [0.05, 0.05, 0.05] }));
            let m = metal(b, 0.7);
            b.cyl(0.0035, 0.035, [gl + 0.045, 0.0, 0.011], ALONG_X, m);
            b.cap(0.0018, 0.012, [gl + 0.09, 0.0, 0.011], ALONG_X, Material::plain([0.35, 0.3, 0.25]).shiny(0.6));
            b.cap(0.004, 0.04, [-gl - 0.045, 0.0, 0.004], ALONG_X, Material::plain([0.15, 0.15, 0.15]));
        }
        // rubik's cube: stickered cube
        26 => {
            let s = b.u(0.026, 0.03);
            let m = Material::plain([0.03, 0.03, 0.03]).with(Pattern::Rubik { cell: s * 2.0 / 3.0, seed: b.rng.gen() }).shiny(0.4);
            b.cuboid([s, s, s], [0.0, 0.0, s], Y, m);
        }
        // screwdriver: ridged translucent handle, steel shaft, flat tip
        27 => {
            let col = rhue(b, 0.8, 0.75, 0.0);
            let hl = b.u(0.035, 0.045);
            let c2 = [col[0] * 0.6, col[1] * 0.6, col[2] * 0.6];
            b.cap(0.012, hl, [0.0, 0.0, 0.012], ALONG_X, plastic(col).with(Pattern::Checker { period: 0.005, color: c2 }));
            let sl = b.u(0.04, 0.06);
            let m = metal(b, 0.72);
            b.cyl(0.003, sl, [hl + 0.01 + sl, 0.0, 0.012], ALONG_X, m.clone());
            b.cuboid([0.005, 0.0035, 0.001], [hl + 0.01 + 2.0 * sl + 0.004, 0.0, 0.012], Y, m);
        }
        // pliers: two rubber-grip handles diverging from a steel jaw
        28 => {
            let col = b.pick(&[[0.8, 0.1, 0.1], [0.1, 0.3, 0.8], [0.95, 0.6, 0.05]]);
            let a = b.u(0.12, 0.22);
            let hl = b.u(0.04, 0.05);
            for s in [-1.0f32, 1.0] {
                let yaw = PI + s * a;
                let (sn, cs) = yaw.sin_cos();
                b.cap(0.0065, hl, [cs * (hl + 0.01), sn * (hl + 0.01), 0.0065], [0.0, FRAC_PI_2, yaw], plastic(col));
            }
            let m = metal(b, 0.55);
            b.cuboid([0.022, 0.008, 0.004], [0.022, 0.0, 0.005], Y, m.clone());
            b.cyl(0.009, 0.0045, [0.0, 0.0, 0.0055], Y, m);
        }
        // oscilloscope probe: slim body with a coloured ring, hook tip, cable
        29 => {
            let ring = b.pick(&[[0.9, 0.85, 0.1], [0.1, 0.7, 0.9], [0.8, 0.2, 0.6], [0.2, 0.75, 0.25]]);
            let bl = b.u(0.04, 0.05);
            let body = b.grey(0.2);
            b.cap(0.0065, bl, [0.0, 0.0, 0.0065], ALONG_X, plastic(body).with(Pattern::Stripes { axis: 2, period: 1.0, duty: 0.012, color: ring }));
            let m = metal(b, 0.75);
            b.cap(0.0012, 0.012, [bl + 0.018, 0.0, 0.0065], ALONG_X, m.clone());
            b.torus(0.004, 0.0009, [bl + 0.033, 0.0, 0.0065], ALONG_Y, m);
            b.cap(0.0025, 0.05, [-bl - 0.055, 0.0, 0.0025], ALONG_X, Material::plain([0.05, 0.05, 0.05]));
        }
        // tape measure: round case on its edge, rubber band, logo, blade tongue
        30 => {
            let r = b.u(0.03, 0.04);
            let t = b.u(0.014, 0.02);
            let case = b.pick(&[[0.95, 0.78, 0.05], [0.95, 0.5, 0.05], [0.75, 0.75, 0.75], [0.1, 0.1, 0.1]]);
            let band = if case[2] > 0.5 || case[0] < 0.2 { [0.95, 0.75, 0.05] } else { [0.08, 0.08, 0.08] };
            let m = Material::plain(case)
                .with(Pattern::Screen { axis: 2, center: [0.0, 0.0], half: [r * 0.55, r * 0.3], color: band })
                .with(Pattern::Marks { axis: 2, half: [r * 0.45, r * 0.15], line: 0.008, seed: b.rng.gen(), color: case })
                .shiny(0.4);
            b.cyl(r, t, [0.0, 0.0, r], [-FRAC_PI_2, 0.0, 0.0], m);
            b.cyl(r * 1.01, t * 0.45, [0.0, 0.0, r], [-FRAC_PI_2, 0.0, 0.0], Material::plain(band));
            b.cuboid([0.004, t * 0.6, 0.006], [r + 0.002, 0.0, 0.006], Y, Material::plain([0.9, 0.8, 0.2]).shiny(0.6));
        }
        // glue gun: small pistol on its handle with trigger, metal nozzle, glue stick
        31 => {
            let col = b.pick(&[[0.1, 0.3, 0.8], [0.1, 0.1, 0.1], [0.95, 0.8, 0.1], [0.2, 0.6, 0.3]]);
            let m = plastic(col);
            let hl = b.u(0.035, 0.045);
            b.cuboid([0.012, 0.012, hl], [0.0, 0.0, hl], [0.0, -0.2, 0.0], m.clone());
            let bz = 2.0 * hl + 0.015;
            b.cuboid([0.05, 0.016, 0.02], [0.025, 0.0, bz], Y, m.clone());
            b.cuboid([0.004, 0.006, 0.012], [0.022, 0.0, bz - 0.03], Y, Material::plain([0.15, 0.15, 0.15]));
            b.cap(0.0035, 0.012, [0.085, 0.0, bz - 0.004], [0.0, FRAC_PI_2 + 0.3, 0.0], Material::plain([0.8, 0.65, 0.3]).shiny(0.7));
            b.cyl(0.0055, 0.03, [-0.05, 0.0, bz], ALONG_X, Material::plain([0.92, 0.92, 0.85]).shiny(0.5));
        }
        // breadboard: cream slab with a grid of holes and red/blue rails
        32 => {
            let (w, l) = (b.u(0.04, 0.085), b.u(0.027, 0.03));
            let base = b.hue(0.12, 0.08, 0.93, 0.01);
            let m = Material::plain(base)
                .with(Pattern::Grid { axis: 2, period: 0.00254, gap: 0.0013, half: [w - 0.004, l - 0.007], color: [0.25, 0.25, 0.25] })
                .with(Pattern::Screen { axis: 2, center: [0.0, l - 0.0035], half: [w - 0.004, 0.0005], color: [0.85, 0.1, 0.1] })
                .with(Pattern::Screen { axis: 2, center: [0.0, -l + 0.0035], half: [w - 0.004, 0.0005], color: [0.1, 0.2, 0.85] })
                .with(Pattern::Screen { axis: 2, center: [0.0, 0.0], half: [w - 0.004, 0.0012], color: [base[0] * 0.8, base[1] * 0.8, base[2] * 0.8] });
            b.cuboid([w, l, 0.0045], [0.0, 0.0, 0.0045], Y, m);
        }
        // wire spool: wound core between two wider flanges, standing upright
        _ => {
            let r = b.u(0.025, 0.035);
            let h = b.u(0.035, 0.06);
            let wire = b.pick(&[[0.85, 0.1, 0.1], [0.05, 0.05, 0.05], [0.1, 0.55, 0.2], [0.85, 0.55, 0.2], [0.15, 0.3, 0.85]]);
            let m = Material::plain(wire).with(Pattern::Stripes { axis: 2, period: 0.0012, duty: 0.5, color: [wire[0] * 0.6, wire[1] * 0.6, wire[2] * 0.6] }).shiny(0.7);
            b.cyl(r, h / 2.0, [0.0, 0.0, h / 2.0 + 0.003], Y, m);
            let fl = b.pick(&[[0.95, 0.95, 0.95], [0.1, 0.1, 0.1], [0.3, 0.3, 0.32]]);
            let fr = r * b.u(1.2, 1.4);
            let hole = Material::plain(fl).with(Pattern::Dial { axis: 2, center: [0.0, 0.0], radius: r * 0.35, ticks: 1, face: [0.02, 0.02, 0.02], ink: [0.02, 0.02, 0.02] });
            b.cyl(fr, 0.0015, [0.0, 0.0, 0.0015], Y, Material::plain(fl));
            b.cyl(fr, 0.0015, [0.0, 0.0, h + 0.0045], Y, hole);
        }
    }
}

/// Colour of a uniformly random hue.
fn rhue(b: &mut B, s: f32, v: f32, dh: f32) -> Rgb {
    let h = b.u(0.0, 1.0);
    b.hue(h, s, v, dh)
}

/// Builds a random instance of class `class_id` (intra-class variation from `rng`).
/// The object frame has its origin at the centre of the instance's 3D box, z up, resting
/// pose on the table when the box bottom is at z = 0.
pub fn build_instance(class_id: u32, rng: &mut ChaCha8Rng) -> Option<ObjectModel> {
    class_by_id(class_id)?;
    let mut b = B { rng, parts: Vec::new() };
    build_parts(class_id, &mut b);
    let mut lo = V3::repeat(f32::INFINITY);
    let mut hi = V3::repeat(f32::NEG_INFINITY);
    for p in &b.parts {
        let h = p.placed.shape.half_extents();
        let r = p.placed.pose.rotation.to_rotation_matrix();
        let m = r.matrix().abs();
        let e = m * h;
        let c = p.placed.pose.translation.vector;
        lo = lo.inf(&(c - e));
        hi = hi.sup(&(c + e));
    }
    let center = (lo + hi) * 0.5;
    // keep the resting bottom at the box bottom so that pose z = half.z stands it on the table
    let mut parts = b.parts;
    for p in &mut parts {
        p.placed.pose.translation.vector -= center;
    }
    Some(ObjectModel { class_id, parts, half_extents: (hi - lo) * 0.5 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn catalog_has_enough_classes_with_stable_ids() {
        assert!(base_classes().len() >= 20);
        assert!(novel_classes().len() >= 10);
        for (i, c) in CLASSES.iter().enumerate() {
            assert_eq!(c.id as usize, i + 1);
            assert_eq!(class_by_name(c.name), Some(*c));
        }
        assert!(base_classes().iter().all(|c| c.id <= 23));
    }

    #[test]
    fn confusable_pairs_name_real_classes_and_match_catalog_data() {
        for (a, b) in CONFUSABLE_PAIRS {
            let ca = class_by_name(a).expect("class a");
            let cb = class_by_name(b).expect("class b");
            assert!(ca.novel && !cb.novel);
            assert!(ca.confusable_with.contains(b) && cb.confusable_with.contains(a));
        }
    }

    #[test]
    fn every_class_builds_a_plausible_instance() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for c in CLASSES {
            for _ in 0..5 {
                let m = build_instance(c.id, &mut rng).expect("known class");
                let h = m.half_extents;
                assert!(!m.parts.is_empty());
                assert!(h.min() > 0.0005 && h.max() < 0.3, "{} {h:?}", c.name);
            }
        }
        assert!(build_instance(0, &mut rng).is_none());
        assert!(build_instance(999, &mut rng).is_none());
    }
}
