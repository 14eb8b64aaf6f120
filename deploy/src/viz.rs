//! `hri demo --rrd FILE | --spawn` (cargo feature `viz`): the demo logged to Rerun. Camera
//! images with the detections' boxes and labels, depth, the arm's links and both camera
//! frustums in 3D, the pointing ray and the centroids, the dialogue as text and learning
//! progress as time series, all on one `dialogue` timeline (seconds of the person's clock).

use std::path::Path;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use hri_protocol::{ArmState, CameraFrame, CameraId, Detections, LearnPhase, LearnerStatus, Skeleton};
use hri_wam::{Joints, WamModel};
use nalgebra::Isometry3;

/// Timeline every entity is logged on.
pub const TIMELINE: &str = "dialogue";
/// Camera images are logged at most this often per camera (a 400x400 RGB-D frame is 0.5 MB).
const IMAGE_PERIOD: Duration = Duration::from_millis(500);
/// Arm states are logged at most this often (the arm streams at 125 Hz or more).
const ARM_PERIOD: Duration = Duration::from_millis(100);
/// Length of the drawn pointing ray beyond the hand, metres.
const RAY_LENGTH_M: f32 = 1.5;

/// A Rerun recording of one demo run; every method logs and never fails the demo (errors are
/// logged as warnings and counted).
pub struct Viz {
    rec: rerun::RecordingStream,
    wam: WamModel,
    last: Mutex<Last>,
}

#[derive(Default)]
struct Last {
    kinect: Option<Instant>,
    eye: Option<Instant>,
    arm: Option<Instant>,
    errors: u64,
}

fn due(slot: &mut Option<Instant>, period: Duration) -> bool {
    if slot.is_some_and(|t| t.elapsed() < period) {
        return false;
    }
    *slot = Some(Instant::now());
    true
}

fn v3(v: &nalgebra::Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

fn p3(p: &nalgebra::Point3<f64>) -> [f32; 3] {
    v3(&p.coords)
}

fn transform(pose: &Isometry3<f64>) -> rerun::Transform3D {
    let q = pose.rotation.quaternion();
    rerun::Transform3D::from_translation_rotation(
        v3(&pose.translation.vector),
        rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32]),
    )
}

impl Viz {
    /// Records into `path` (a `.rrd` file the Rerun viewer opens).
    pub fn save(path: &Path) -> anyhow::Result<Self> {
        let rec = rerun::RecordingStreamBuilder::new("hri_demo").save(path)?;
        Ok(Self::new(rec))
    }

    /// Streams to a Rerun viewer, starting one (`rerun` on the PATH) when none is listening.
    pub fn spawn() -> anyhow::Result<Self> {
        let rec = rerun::RecordingStreamBuilder::new("hri_demo").spawn()?;
        Ok(Self::new(rec))
    }

    fn new(rec: rerun::RecordingStream) -> Self {
        let wam = WamModel::default();
        let v = Self { rec, wam, last: Mutex::new(Last::default()) };
        v.check(v.rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP()));
        v
    }

    fn last(&self) -> std::sync::MutexGuard<'_, Last> {
        self.last.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn check(&self, r: rerun::RecordingStreamResult<()>) {
        if let Err(e) = r {
            let mut l = self.last();
            l.errors += 1;
            if l.errors <= 3 {
                tracing::warn!(error = %e, "rerun log failed");
            }
        }
    }

    fn at(&self, t_s: f64) {
        self.rec.set_duration_secs(TIMELINE, t_s);
    }

    /// A camera frame: its pose and pinhole in the world, the RGB image and the depth (mm).
    pub fn frame(&self, t_s: f64, f: &CameraFrame) {
        let (slot, path) = match f.camera {
            CameraId::Kinect => (0, "world/kinect"),
            CameraId::EyeInHand => (1, "world/eye_in_hand"),
        };
        {
            let mut l = self.last();
            let s = if slot == 0 { &mut l.kinect } else { &mut l.eye };
            if !due(s, IMAGE_PERIOD) {
                return;
            }
        }
        self.at(t_s);
        let k = &f.intrinsics;
        self.check(self.rec.log(path, &transform(&f.pose)));
        // Column-major intrinsic matrix: focal lengths on the diagonal, the principal point last.
        let (fx, fy, cx, cy) = (k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32);
        let pinhole = rerun::Pinhole::new([[fx, 0.0, 0.0], [0.0, fy, 0.0], [cx, cy, 1.0]])
            .with_resolution([k.width as f32, k.height as f32])
            .with_image_plane_distance(0.15);
        self.check(self.rec.log(path, &pinhole));
        if f.rgb.len() == (k.width * k.height * 3) as usize {
            self.check(self.rec.log(format!("{path}/rgb"), &rerun::Image::from_rgb24(f.rgb.clone(), [k.width, k.height])));
        }
        if f.depth_mm.len() == (k.width * k.height) as usize {
            let bytes: Vec<u8> = f.depth_mm.iter().flat_map(|d| d.to_le_bytes()).collect();
            self.check(self.rec.log(format!("{path}/depth"), &rerun::DepthImage::from_gray16(bytes, [k.width, k.height]).with_meter(1000.0)));
        }
    }

    /// The fixed camera's detections: boxes with labels and scores on its image, centroids in 3D.
    pub fn detections(&self, t_s: f64, d: &Detections) {
        if d.camera != CameraId::Kinect {
            return;
        }
        self.at(t_s);
        let labels: Vec<String> = d.detections.iter().map(|x| format!("{} {:.2}", x.label, x.score)).collect();
        let mins: Vec<[f32; 2]> = d.detections.iter().map(|x| [x.bbox.x, x.bbox.y]).collect();
        let sizes: Vec<[f32; 2]> = d.detections.iter().map(|x| [x.bbox.w, x.bbox.h]).collect();
        let class_ids: Vec<u16> = d.detections.iter().map(|x| x.label_id.min(u32::from(u16::MAX)) as u16).collect();
        self.check(self.rec.log(
            "world/kinect/detections",
            &rerun::Boxes2D::from_mins_and_sizes(mins, sizes).with_labels(labels.clone()).with_class_ids(class_ids),
        ));
        let (points, names): (Vec<[f32; 3]>, Vec<String>) =
            d.detections.iter().filter_map(|x| x.centroid.as_ref().map(|c| (p3(c), x.label.clone()))).unzip();
        self.check(self.rec.log("world/centroids", &rerun::Points3D::new(points).with_labels(names).with_radii([0.012])));
    }

    /// The arm: a line through the link frames' origins (base to flange) and the tool point.
    pub fn arm(&self, t_s: f64, s: &ArmState) {
        {
            let mut l = self.last();
            if !due(&mut l.arm, ARM_PERIOD) {
                return;
            }
        }
        if !s.joints.iter().all(|v| v.is_finite()) {
            return;
        }
        self.at(t_s);
        let q = Joints::from_column_slice(&s.joints);
        let frames = self.wam.link_frames(&q);
        let base = self.wam.world_from_base;
        let mut strip: Vec<[f32; 3]> = vec![[base.pos.x as f32, base.pos.y as f32, 0.0]];
        strip.extend(frames.frames.iter().map(|f| v3(&base.compose(f).pos)));
        strip.push(v3(&s.tool_pose.translation.vector));
        self.check(self.rec.log("world/arm/links", &rerun::LineStrips3D::new([strip]).with_radii([0.02])));
        self.check(self.rec.log("world/arm/tool", &transform(&s.tool_pose)));
    }

    /// The person's pointing ray: from the head through the hand, drawn on past the hand.
    pub fn skeleton(&self, t_s: f64, s: &Skeleton) {
        let v = s.hand - s.head;
        let n = v.norm();
        if !(n.is_finite() && n > 1e-6) {
            return;
        }
        self.at(t_s);
        let end = s.hand + v / n * f64::from(RAY_LENGTH_M);
        self.check(self.rec.log("world/person/ray", &rerun::LineStrips3D::new([[p3(&s.head), p3(&s.hand), p3(&end)]]).with_radii([0.005])));
        self.check(self.rec.log(
            "world/person/joints",
            &rerun::Points3D::new([p3(&s.head), p3(&s.hand)]).with_labels(["head", "hand"]).with_radii([0.03, 0.02]),
        ));
    }

    /// One line of the dialogue (who says or does what).
    pub fn line(&self, t_s: f64, who: &str, text: &str) {
        self.at(t_s);
        self.check(self.rec.log("dialogue", &rerun::TextLog::new(format!("{who}: {text}"))));
    }

    /// Learning progress: training progress and loss as time series, phases as text.
    pub fn learner(&self, t_s: f64, s: &LearnerStatus) {
        self.at(t_s);
        match &s.phase {
            LearnPhase::Training { progress, loss } => {
                self.check(self.rec.log(format!("learner/{}/progress", s.label), &rerun::Scalars::single(f64::from(*progress))));
                self.check(self.rec.log(format!("learner/{}/loss", s.label), &rerun::Scalars::single(f64::from(*loss))));
            }
            other => self.line(t_s, "learner", &format!("{}: {other:?}", s.label)),
        }
    }

    /// Rerun log calls that failed so far.
    pub fn errors(&self) -> u64 {
        self.last().errors
    }

    /// Flushes everything to the sink (the file is complete after this).
    pub fn finish(&self) {
        self.rec.flush_blocking();
    }
}
