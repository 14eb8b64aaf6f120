//! The message bodies of the main scenario. World frame: z up, table top at z = 0, metres.
//! Camera frame: +z along the optical axis, +x right, +y down (pixels grow the same way).

use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

use crate::bbox::BBox;
use crate::codec::SizeClass;
use crate::validate::{
    check_each, check_finite, check_label, check_name, check_point, check_pose, check_range, check_text,
    Validate, ValidationError,
};
use crate::Message;

macro_rules! message {
    ($ty:ty, $name:literal, $size:expr) => {
        impl Message for $ty {
            const NAME: &'static str = $name;
            const SIZE: SizeClass = $size;
        }
    };
    ($ty:ty, $name:literal, $size:expr, $delivery:expr) => {
        impl Message for $ty {
            const NAME: &'static str = $name;
            const SIZE: SizeClass = $size;
            const DELIVERY: crate::Delivery = $delivery;
        }
    };
}

/// A rigid transform (rotation and translation) in metres.
pub type Pose = Isometry3<f64>;

/// Which camera produced a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum CameraId {
    /// The fixed RGB-D sensor facing the table and the person (Kinect v1 in the paper).
    Kinect,
    /// The camera on the arm's last link, used for the helix collection.
    EyeInHand,
}

impl CameraId {
    /// Key segment for this camera.
    pub fn as_str(self) -> &'static str {
        match self {
            CameraId::Kinect => "kinect",
            CameraId::EyeInHand => "eye_in_hand",
        }
    }
}

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

/// Largest image side accepted on the bus.
pub const MAX_IMAGE_SIDE: u32 = 2048;

impl Intrinsics {
    /// Kinect v1 colour camera: 640x480, f = 525 px.
    pub const KINECT_V1: Intrinsics = Intrinsics { width: 640, height: 480, fx: 525.0, fy: 525.0, cx: 319.5, cy: 239.5 };

    /// A `width` x `height` image with the Kinect's horizontal field of view (about 62
    /// degrees: 525 px focal length at 640 wide), principal point in the middle.
    pub fn with_kinect_fov(width: u32, height: u32) -> Self {
        let f = 525.0 * width as f64 / 640.0;
        Intrinsics { width, height, fx: f, fy: f, cx: width as f64 / 2.0, cy: height as f64 / 2.0 }
    }

    /// A `size` x `size` image with the Kinect's horizontal field of view.
    pub fn square(size: u32) -> Self {
        Self::with_kinect_fov(size, size)
    }

    /// Pixel count.
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Projects a camera-frame point (optical convention: +z forward, +x right, +y down) to
    /// continuous pixel coordinates, pixel centres at `i + 0.5`; `None` behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64)> {
        (p.z > 1e-6).then(|| (self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// Back-projects pixel coordinates `(u, v)` with z-depth `z` to the camera frame.
    pub fn back_project(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        Point3::new((u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z)
    }

    /// Projects a world point through a camera-to-world `pose`: pixel coordinates and depth.
    pub fn project_world(&self, pose: &Isometry3<f64>, p: &Point3<f64>) -> Option<(f64, f64, f64)> {
        let pc = pose.inverse_transform_point(p);
        self.project(&pc).map(|(u, v)| (u, v, pc.z))
    }
}

impl Validate for Intrinsics {
    fn validate(&self) -> Result<(), ValidationError> {
        for (f, v) in [("width", self.width), ("height", self.height)] {
            if v == 0 || v > MAX_IMAGE_SIDE {
                return Err(ValidationError::new(f, format!("{v} is not in 1..={MAX_IMAGE_SIDE}")));
            }
        }
        check_range("fx", self.fx, 1.0, 1e5)?;
        check_range("fy", self.fy, 1.0, 1e5)?;
        check_range("cx", self.cx, -1e4, 1e4)?;
        check_range("cy", self.cy, -1e4, 1e4)
    }
}

/// One RGB-D frame with the camera's intrinsics and pose in the world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraFrame {
    pub camera: CameraId,
    /// Per-camera frame counter.
    pub frame_id: u64,
    /// Capture time, ns since the Unix epoch.
    pub stamp_ns: u64,
    pub intrinsics: Intrinsics,
    /// Camera pose in the world frame (camera-to-world).
    pub pose: Isometry3<f64>,
    /// Row-major RGB, 3 bytes a pixel.
    #[serde(with = "serde_bytes_compat")]
    pub rgb: Vec<u8>,
    /// Row-major depth in millimetres, 0 where there is no reading; empty when the camera has
    /// no depth.
    #[serde(with = "serde_u16_le")]
    pub depth_mm: Vec<u16>,
}
message!(CameraFrame, "CameraFrame", SizeClass::Frame);

impl Validate for CameraFrame {
    fn validate(&self) -> Result<(), ValidationError> {
        self.intrinsics.validate().map_err(|e| e.within("intrinsics"))?;
        check_pose("pose", &self.pose)?;
        let n = self.intrinsics.pixels();
        if self.rgb.len() != n * 3 {
            return Err(ValidationError::new("rgb", format!("{} bytes for {n} pixels", self.rgb.len())));
        }
        if !self.depth_mm.is_empty() && self.depth_mm.len() != n {
            return Err(ValidationError::new("depth_mm", format!("{} values for {n} pixels", self.depth_mm.len())));
        }
        Ok(())
    }
}

/// One detected object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    pub bbox: BBox,
    /// Index into the model's class list (see [`ModelUpdate::classes`]).
    pub label_id: u32,
    pub label: String,
    /// Probability of `label`.
    pub score: f32,
    /// Probability that the box holds an object at all.
    pub objectness: f32,
    /// 3D centroid in the world frame from the depth inside the box, when depth was valid.
    pub centroid: Option<Point3<f64>>,
}

impl Validate for Detection {
    fn validate(&self) -> Result<(), ValidationError> {
        self.bbox.validate().map_err(|e| e.within("bbox"))?;
        check_label("label", &self.label)?;
        check_range("score", f64::from(self.score), 0.0, 1.0)?;
        check_range("objectness", f64::from(self.objectness), 0.0, 1.0)?;
        if let Some(c) = &self.centroid {
            check_point("centroid", c)?;
        }
        Ok(())
    }
}

/// Everything the detector found in one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detections {
    pub camera: CameraId,
    pub frame_id: u64,
    /// Capture time of the frame, ns since the Unix epoch.
    pub stamp_ns: u64,
    /// Version of the model (head) that produced them.
    pub model_version: u64,
    pub detections: Vec<Detection>,
}
message!(Detections, "Detections", SizeClass::Control, crate::Delivery::Stream);

/// Most detections accepted in one message.
pub const MAX_DETECTIONS: usize = 256;

impl Validate for Detections {
    fn validate(&self) -> Result<(), ValidationError> {
        if self.detections.len() > MAX_DETECTIONS {
            return Err(ValidationError::new("detections", format!("{} exceeds {MAX_DETECTIONS}", self.detections.len())));
        }
        check_each("detections", &self.detections)
    }
}

/// Where an utterance came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum UtteranceSource {
    /// Recognised from audio, with the recogniser's confidence in [0, 1] and the margin of the
    /// best sentence over the best one with another intent (score per 10 ms frame; `None` when
    /// no other sentence could be said). Low values of either are confirmed before acting.
    /// `snr_db`: the utterance's speech over its steady background, so that words not
    /// understood in a loud room are answered with why (`None`: no speech frames).
    Speech { confidence: f32, margin: Option<f32>, snr_db: Option<f32> },
    /// Typed on a console.
    Typed,
    /// Sent by the simulated person.
    Simulated,
}

/// Words a person said (or typed), before parsing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Utterance {
    pub id: u64,
    pub text: String,
    pub source: UtteranceSource,
}
message!(Utterance, "Utterance", SizeClass::Control);

impl Validate for Utterance {
    fn validate(&self) -> Result<(), ValidationError> {
        check_text("text", &self.text)?;
        self.source.validate().map_err(|e| e.within("source"))
    }
}

impl Validate for UtteranceSource {
    fn validate(&self) -> Result<(), ValidationError> {
        if let UtteranceSource::Speech { confidence, margin, snr_db } = *self {
            check_range("confidence", f64::from(confidence), 0.0, 1.0)?;
            if let Some(m) = margin {
                check_range("margin", f64::from(m), -1e4, 1e4)?;
            }
            if let Some(s) = snr_db {
                check_range("snr_db", f64::from(s), -100.0, 200.0)?;
            }
        }
        Ok(())
    }
}

/// What the person wants, as parsed from an utterance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Intent {
    /// "bring me the X".
    Bring { label: String },
    /// "what do you see".
    WhatDoYouSee,
    /// "this is a X" (while pointing).
    ThisIs { label: String },
    /// "wrong", "that's not right".
    Wrong,
    Yes,
    No,
    Stop,
    Help,
    /// "forget the X": drop a taught class from the registry (the robot asks first).
    Forget { label: String },
    /// "undo", "undo that": take back the lesson just learned.
    Undo,
    /// "no, the X", "I said the X": the object meant instead of the one the robot named.
    Instead { label: String },
    /// A bare object name ("a multimeter", "the cup"): the answer to "What is this?".
    Name { label: String },
    /// "I don't know", "no idea": the person cannot name what the robot asked about.
    DontKnow,
    /// Anything else, kept so the robot can say it did not understand.
    NotUnderstood { text: String },
}

impl Validate for Intent {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            Intent::Bring { label } | Intent::ThisIs { label } | Intent::Forget { label } | Intent::Instead { label }
            | Intent::Name { label } => {
                check_label("label", label)
            }
            Intent::NotUnderstood { text } => check_text("text", text),
            _ => Ok(()),
        }
    }
}

/// An utterance with its parsed intent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IntentMsg {
    pub utterance_id: u64,
    pub text: String,
    pub intent: Intent,
    /// How the words were heard: a recognition's confidence and margin decide whether the
    /// robot confirms before acting.
    pub source: UtteranceSource,
}
message!(IntentMsg, "IntentMsg", SizeClass::Control);

impl Validate for IntentMsg {
    fn validate(&self) -> Result<(), ValidationError> {
        check_text("text", &self.text)?;
        self.source.validate().map_err(|e| e.within("source"))?;
        self.intent.validate().map_err(|e| e.within("intent"))
    }
}

/// A chunk of 16-bit mono PCM from a microphone, possibly on another machine.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AudioChunk {
    /// Identifies one microphone stream.
    pub stream_id: u32,
    pub seq: u64,
    pub sample_rate: u32,
    pub samples: Vec<i16>,
    /// Set on the last chunk of an utterance when the source does its own endpointing.
    pub end_of_utterance: bool,
}
message!(AudioChunk, "AudioChunk", SizeClass::Control, crate::Delivery::Stream);

impl Validate for AudioChunk {
    fn validate(&self) -> Result<(), ValidationError> {
        if !(8_000..=48_000).contains(&self.sample_rate) {
            return Err(ValidationError::new("sample_rate", format!("{} Hz is not in 8000..=48000", self.sample_rate)));
        }
        Ok(())
    }
}

/// Ask the Tts actor to speak.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Say {
    pub id: u64,
    pub text: String,
    /// Cut off whatever is being said now instead of queueing.
    pub interrupt: bool,
}
message!(Say, "Say", SizeClass::Control);

impl Validate for Say {
    fn validate(&self) -> Result<(), ValidationError> {
        check_text("text", &self.text)?;
        if self.text.trim().is_empty() {
            return Err(ValidationError::new("text", "nothing to say"));
        }
        Ok(())
    }
}

/// How a `Say` ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum SpokenOutcome {
    Done,
    Interrupted,
    Failed { reason: String },
}

/// Published by the Tts actor when a `Say` has finished playing (or failed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Spoken {
    pub id: u64,
    pub text: String,
    pub outcome: SpokenOutcome,
    /// Length of the audio, seconds.
    pub duration_s: f32,
}
message!(Spoken, "Spoken", SizeClass::Control);

impl Validate for Spoken {
    fn validate(&self) -> Result<(), ValidationError> {
        check_text("text", &self.text)?;
        check_range("duration_s", f64::from(self.duration_s), 0.0, 3600.0)?;
        if let SpokenOutcome::Failed { reason } = &self.outcome {
            check_text("outcome.reason", reason)?;
        }
        Ok(())
    }
}

/// A tracked person from a skeleton tracker: the joints needed for the pointing ray.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Skeleton {
    pub person_id: u32,
    /// Capture time, ns since the Unix epoch.
    pub stamp_ns: u64,
    /// Head centre in the world frame.
    pub head: Point3<f64>,
    /// Pointing hand (tip of the hand) in the world frame.
    pub hand: Point3<f64>,
    /// Tracker confidence in [0, 1].
    pub confidence: f32,
}
message!(Skeleton, "Skeleton", SizeClass::Control, crate::Delivery::Stream);

impl Validate for Skeleton {
    fn validate(&self) -> Result<(), ValidationError> {
        check_point("head", &self.head)?;
        check_point("hand", &self.hand)?;
        check_range("confidence", f64::from(self.confidence), 0.0, 1.0)?;
        if (self.hand - self.head).norm() < 1e-3 {
            return Err(ValidationError::new("hand", "hand and head coincide: no pointing ray"));
        }
        Ok(())
    }
}

/// Ask the GestureTracker which detection the person points at now.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointingRequest {
    pub id: u64,
}
message!(PointingRequest, "PointingRequest", SizeClass::Control);

impl Validate for PointingRequest {
    fn validate(&self) -> Result<(), ValidationError> {
        Ok(())
    }
}

/// A detection picked by the pointing ray.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointedObject {
    pub detection: Detection,
    /// Angle between the pointing ray and the ray to the centroid, degrees.
    pub angle_deg: f64,
}

impl Validate for PointedObject {
    fn validate(&self) -> Result<(), ValidationError> {
        self.detection.validate().map_err(|e| e.within("detection"))?;
        check_range("angle_deg", self.angle_deg, 0.0, 180.0)
    }
}

/// What the person points at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum PointingOutcome {
    Target(PointedObject),
    /// Two candidates within the margin of each other: the robot should ask.
    Ambiguous { first: PointedObject, second: PointedObject },
    /// The ray passes near no detection.
    NothingThere,
    /// No (recent) skeleton.
    NoPerson,
}

/// The GestureTracker's answer, to a request or on a steady pointing pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointingTarget {
    /// The request answered, or `None` when the person held a steady pointing pose.
    pub request_id: Option<u64>,
    pub outcome: PointingOutcome,
}
message!(PointingTarget, "PointingTarget", SizeClass::Control);

impl Validate for PointingTarget {
    fn validate(&self) -> Result<(), ValidationError> {
        match &self.outcome {
            PointingOutcome::Target(t) => t.validate().map_err(|e| e.within("outcome")),
            PointingOutcome::Ambiguous { first, second } => {
                first.validate().map_err(|e| e.within("outcome.first"))?;
                second.validate().map_err(|e| e.within("outcome.second"))
            }
            PointingOutcome::NothingThere | PointingOutcome::NoPerson => Ok(()),
        }
    }
}

/// A motion for the arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ArmCommand {
    Home,
    /// Aim the tool axis at `target` from `standoff` metres away.
    PointAt { target: Point3<f64>, standoff: f64 },
    /// Move the eye-in-hand camera along a helix around `center`, optical axis on the centre,
    /// stopping at `views` evenly spaced views.
    CollectHelix { center: Point3<f64>, radius: f64, pitch: f64, turns: f64, views: u32 },
    /// Approach, grasp and lift the object at `target`.
    Pick { target: Point3<f64> },
    /// Bring the held object to `to` (the person's hand).
    HandOver { to: Point3<f64> },
    /// Stop now; always wins over any other motion.
    Stop,
}

impl Validate for ArmCommand {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            ArmCommand::Home | ArmCommand::Stop => Ok(()),
            ArmCommand::PointAt { target, standoff } => {
                check_point("target", target)?;
                check_range("standoff", *standoff, 0.0, 2.0)
            }
            ArmCommand::CollectHelix { center, radius, pitch, turns, views } => {
                check_point("center", center)?;
                check_range("radius", *radius, 0.01, 2.0)?;
                check_range("pitch", *pitch, -1.0, 1.0)?;
                check_range("turns", *turns, 0.0, 10.0)?;
                if *views == 0 || *views > 1000 {
                    return Err(ValidationError::new("views", format!("{views} is not in 1..=1000")));
                }
                Ok(())
            }
            ArmCommand::Pick { target } => check_point("target", target),
            ArmCommand::HandOver { to } => check_point("to", to),
        }
    }
}

/// A query to the arm: the command and the id the caller uses to match events.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmRequest {
    pub request_id: u64,
    pub command: ArmCommand,
}
message!(ArmRequest, "ArmRequest", SizeClass::Control);

impl Validate for ArmRequest {
    fn validate(&self) -> Result<(), ValidationError> {
        self.command.validate().map_err(|e| e.within("command"))
    }
}

/// The arm's answer to an [`ArmRequest`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ArmReply {
    /// The motion will run (or runs now) under `motion_id`; events carry that id. For a helix
    /// collection `views` is the number of views planned (it can be fewer than asked for when
    /// only an arc around the object is reachable) and `arc_deg` the angle they span about the
    /// object; both 0 for other motions.
    Accepted { motion_id: u64, views: u32, arc_deg: f32 },
    /// Nothing moved.
    Rejected { reason: String },
}
message!(ArmReply, "ArmReply", SizeClass::Control);

impl ArmReply {
    /// Accepted, for a motion that takes no views.
    pub fn accepted(motion_id: u64) -> Self {
        ArmReply::Accepted { motion_id, views: 0, arc_deg: 0.0 }
    }
}

impl Validate for ArmReply {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            ArmReply::Accepted { arc_deg, .. } => {
                if !(arc_deg.is_finite() && (0.0..=1080.0).contains(arc_deg)) {
                    return Err(ValidationError::new("arc_deg", format!("{arc_deg} not in [0, 1080]")));
                }
                Ok(())
            }
            ArmReply::Rejected { reason } => check_text("reason", reason),
        }
    }
}

/// What the arm is doing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ArmStatus {
    /// At rest, hand open.
    Idle,
    /// Executing a motion.
    Moving,
    /// At rest with the hand closed (holding a picked object).
    Holding,
    /// Decelerating to rest after a `Stop` or a preemption.
    Stopping,
    Fault { reason: String },
}

/// Joint-space and Cartesian state, published by the control loop at 100 Hz or more.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmState {
    /// Sample time, ns since the Unix epoch.
    pub stamp_ns: u64,
    /// Joint positions, rad.
    pub joints: [f64; 7],
    /// Joint velocities, rad/s.
    pub velocities: [f64; 7],
    /// Tool pose in the world frame.
    pub tool_pose: Isometry3<f64>,
    /// Eye-in-hand camera pose in the world frame.
    pub camera_pose: Isometry3<f64>,
    /// Motion being executed, if any.
    pub motion_id: Option<u64>,
    pub status: ArmStatus,
    /// Control-loop ticks that overran their period since start.
    pub overruns: u64,
}
message!(ArmState, "ArmState", SizeClass::Control, crate::Delivery::RealTime);

impl Validate for ArmState {
    fn validate(&self) -> Result<(), ValidationError> {
        for (i, v) in self.joints.iter().chain(self.velocities.iter()).enumerate() {
            check_finite(&format!("joints_or_velocities[{i}]"), *v)?;
        }
        check_pose("tool_pose", &self.tool_pose)?;
        check_pose("camera_pose", &self.camera_pose)?;
        if let ArmStatus::Fault { reason } = &self.status {
            check_text("status.reason", reason)?;
        }
        Ok(())
    }
}

/// What happened to a motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ArmEventKind {
    Started,
    /// The camera is at view `index` of `of` of a helix collection; take the frame now.
    ViewReached { index: u32, of: u32, camera_pose: Isometry3<f64> },
    /// The gripper closed on the object.
    Grasped,
    /// The gripper opened (the object was handed over).
    Released,
    Finished,
    /// Replaced by a newer motion or a `Stop`.
    Preempted,
    Failed { reason: String },
}

/// An event of one motion, named by the caller's request that started it (known before the
/// reply, so no caller buffers events that overtake it) and by the arm's motion id.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmEvent {
    /// The [`ArmRequest::request_id`] that started the motion (0 for one the arm started itself).
    pub request_id: u64,
    pub motion_id: u64,
    pub kind: ArmEventKind,
}
message!(ArmEvent, "ArmEvent", SizeClass::Control, crate::Delivery::RealTime);

impl Validate for ArmEvent {
    fn validate(&self) -> Result<(), ValidationError> {
        match &self.kind {
            ArmEventKind::ViewReached { index, of, camera_pose } => {
                if index >= of {
                    return Err(ValidationError::new("kind.index", format!("view {index} of {of}")));
                }
                check_pose("kind.camera_pose", camera_pose)
            }
            ArmEventKind::Failed { reason } => check_text("kind.reason", reason),
            _ => Ok(()),
        }
    }
}

/// An RGB image patch cut out of a frame around the object being taught.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageCrop {
    pub width: u32,
    pub height: u32,
    /// Row-major RGB, 3 bytes a pixel.
    #[serde(with = "serde_bytes_compat")]
    pub rgb: Vec<u8>,
    /// Frame the crop was cut from and its box there, for traceability.
    pub frame_id: u64,
    pub bbox: BBox,
    /// The object's box inside the crop, in crop pixels (the rest is context around it);
    /// `None`: the object fills the crop.
    pub object: Option<BBox>,
}

/// Largest crop side accepted.
pub const MAX_CROP_SIDE: u32 = 512;
/// Most crops in one teach request.
pub const MAX_CROPS: usize = 256;

impl Validate for ImageCrop {
    fn validate(&self) -> Result<(), ValidationError> {
        for (f, v) in [("width", self.width), ("height", self.height)] {
            if v == 0 || v > MAX_CROP_SIDE {
                return Err(ValidationError::new(f, format!("{v} is not in 1..={MAX_CROP_SIDE}")));
            }
        }
        let n = self.width as usize * self.height as usize * 3;
        if self.rgb.len() != n {
            return Err(ValidationError::new("rgb", format!("{} bytes, expected {n}", self.rgb.len())));
        }
        self.bbox.validate().map_err(|e| e.within("bbox"))?;
        if let Some(o) = &self.object {
            o.validate().map_err(|e| e.within("object"))?;
            let inside = o.x1 >= -0.5 && o.y1 >= -0.5 && o.x2 <= self.width as f32 + 0.5 && o.y2 <= self.height as f32 + 0.5;
            if !inside || o.width() < 1.0 || o.height() < 1.0 {
                return Err(ValidationError::new("object", format!("{o:?} is not a box of at least 1 px inside the {}x{} crop", self.width, self.height)));
            }
        }
        Ok(())
    }
}

/// Teach the learner a class from crops of one object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TeachRequest {
    pub request_id: u64,
    pub label: String,
    /// Set for a correction: the label the model wrongly gave this object.
    pub correction_of: Option<String>,
    pub crops: Vec<ImageCrop>,
    /// The fixed camera's frame (scaled down uniformly to fit a crop, `object` the taught
    /// object's box): the learner takes the object's box in it as a positive and the detector's
    /// proposals elsewhere in it (other objects, their parts, the table) as negatives.
    pub scene: Option<ImageCrop>,
    /// Boxes (scene pixels) the detector proposes in that frame beside the localization
    /// layer's (depth segments standing out of the table): the learner takes them as scene
    /// samples too, so the new class is kept off every box the detector will score there.
    pub scene_proposals: Vec<BBox>,
    /// What the person said in the exchange that started the lesson, for its provenance
    /// (empty when no person spoke: a tool or a test).
    pub words: String,
}
message!(TeachRequest, "TeachRequest", SizeClass::Bulk);

/// Utterances as one `words` field of a lesson: oldest first, empty ones left out, " / "
/// between them, fitted to the wire's text rules.
pub fn lesson_words<'a>(said: impl IntoIterator<Item = &'a str>) -> String {
    let said: Vec<&str> = said.into_iter().filter(|w| !w.is_empty()).collect();
    crate::validate::fit_text(&said.join(" / "))
}

/// Most extra scene proposals in one teach request.
pub const MAX_SCENE_PROPOSALS: usize = 64;

impl Validate for TeachRequest {
    fn validate(&self) -> Result<(), ValidationError> {
        check_label("label", &self.label)?;
        check_text("words", &self.words)?;
        if let Some(c) = &self.correction_of {
            check_label("correction_of", c)?;
        }
        if self.crops.is_empty() || self.crops.len() > MAX_CROPS {
            return Err(ValidationError::new("crops", format!("{} crops is not in 1..={MAX_CROPS}", self.crops.len())));
        }
        if let Some(s) = &self.scene {
            if s.object.is_none() {
                return Err(ValidationError::new("scene", "the scene window has no object box"));
            }
            check_each("scene", std::slice::from_ref(s))?;
        }
        if self.scene_proposals.len() > MAX_SCENE_PROPOSALS {
            return Err(ValidationError::new("scene_proposals", format!("{} exceeds {MAX_SCENE_PROPOSALS}", self.scene_proposals.len())));
        }
        if !self.scene_proposals.is_empty() && self.scene.is_none() {
            return Err(ValidationError::new("scene_proposals", "scene proposals without a scene"));
        }
        check_each("scene_proposals", &self.scene_proposals)?;
        check_each("crops", &self.crops)
    }
}

/// The learner's answer to a [`TeachRequest`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum TeachReply {
    /// Queued at `position` (0: running now).
    Accepted { request_id: u64, position: u32 },
    Rejected { request_id: u64, reason: String },
}
message!(TeachReply, "TeachReply", SizeClass::Control);

impl Validate for TeachReply {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            TeachReply::Accepted { .. } => Ok(()),
            TeachReply::Rejected { reason, .. } => check_text("reason", reason),
        }
    }
}

/// A question to, or a change of, the learner's versioned class registry (`hri classes`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassesRequest {
    pub request_id: u64,
    pub command: ClassesCommand,
}
message!(ClassesRequest, "ClassesRequest", SizeClass::Bulk);

/// Largest class export file (`hri classes export` / `import`).
pub const MAX_EXPORT_BYTES: usize = 16 * 1024 * 1024;

/// What `hri classes` asks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ClassesCommand {
    /// The current version's classes and every version kept.
    List,
    /// One class with its lessons and their thumbnails.
    Show { label: String },
    /// A new version without the taught class `label`.
    Forget { label: String },
    /// A new version with the classes of `version`.
    Rollback { version: u64 },
    /// The versions that changed whether or how `label` is known, newest first.
    History { label: String },
    /// A self-contained file of the taught class `label` (its positives and lessons) that
    /// another installation with the same trunk imports.
    Export { label: String },
    /// A new version with the class of an export file, trained here against this
    /// installation's negatives.
    Import { file: Vec<u8> },
}

impl Validate for ClassesRequest {
    fn validate(&self) -> Result<(), ValidationError> {
        match &self.command {
            ClassesCommand::Show { label }
            | ClassesCommand::Forget { label }
            | ClassesCommand::History { label }
            | ClassesCommand::Export { label } => check_label("command.label", label),
            ClassesCommand::Import { file } if file.is_empty() || file.len() > MAX_EXPORT_BYTES => {
                Err(ValidationError::new("command.file", format!("{} bytes, 1 to {MAX_EXPORT_BYTES}", file.len())))
            }
            ClassesCommand::List | ClassesCommand::Rollback { .. } | ClassesCommand::Import { .. } => Ok(()),
        }
    }
}

/// One class of the current version.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassSummary {
    pub label: String,
    /// Part of the shipped checkpoint (else taught).
    pub base: bool,
    pub lessons: u32,
}

/// One version kept by the learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VersionSummary {
    pub version: u64,
    pub parent: Option<u64>,
    /// What made it ("taught pliers (request 2)", "forgot multimeter", ...).
    pub change: String,
}

/// One lesson of a class: who taught it, when, from what.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LessonSummary {
    /// The version it produced.
    pub version: u64,
    pub request_id: u64,
    pub robot: String,
    pub stamp_ns: u64,
    pub correction_of: Option<String>,
    pub crops: u32,
    /// PNG files: the first crops, then the fixed camera's scene when the request had one.
    pub thumbnails: Vec<Vec<u8>>,
    /// What the person said (empty for a lesson from a tool or an import).
    pub words: String,
}

/// Most entries of each list in a [`ClassesReply`].
pub const MAX_REGISTRY_ENTRIES: usize = 1024;
/// Most thumbnails of one lesson, and the largest one.
pub const MAX_THUMBNAILS: usize = 8;
pub const MAX_THUMBNAIL_BYTES: usize = 1 << 20;

/// The learner's answer to a [`ClassesRequest`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ClassesReply {
    Registry { version: u64, classes: Vec<ClassSummary>, versions: Vec<VersionSummary> },
    Class { label: String, base: bool, lessons: Vec<LessonSummary> },
    /// A new version was made and published as a `ModelUpdate`.
    Changed { version: u64, change: String },
    /// Nothing changed, and why.
    Refused { reason: String },
    /// The versions of [`ClassesCommand::History`].
    History { label: String, versions: Vec<VersionSummary> },
    /// The file of [`ClassesCommand::Export`].
    Exported { label: String, file: Vec<u8> },
}
message!(ClassesReply, "ClassesReply", SizeClass::Bulk);

impl Validate for ClassesReply {
    fn validate(&self) -> Result<(), ValidationError> {
        let long = |field: &str, n: usize| {
            if n > MAX_REGISTRY_ENTRIES {
                Err(ValidationError::new(field, format!("{n} entries, at most {MAX_REGISTRY_ENTRIES}")))
            } else {
                Ok(())
            }
        };
        match self {
            ClassesReply::Registry { classes, versions, .. } => {
                long("classes", classes.len())?;
                long("versions", versions.len())?;
                for c in classes {
                    check_label("classes.label", &c.label)?;
                }
                versions.iter().try_for_each(|v| check_text("versions.change", &v.change))
            }
            ClassesReply::Class { label, lessons, .. } => {
                check_label("label", label)?;
                long("lessons", lessons.len())?;
                for l in lessons {
                    check_text("lessons.robot", &l.robot)?;
                    check_text("lessons.words", &l.words)?;
                    if let Some(c) = &l.correction_of {
                        check_label("lessons.correction_of", c)?;
                    }
                    if l.thumbnails.len() > MAX_THUMBNAILS || l.thumbnails.iter().any(|t| t.len() > MAX_THUMBNAIL_BYTES) {
                        return Err(ValidationError::new("lessons.thumbnails", format!("{} thumbnails, at most {MAX_THUMBNAILS} of {MAX_THUMBNAIL_BYTES} bytes", l.thumbnails.len())));
                    }
                }
                Ok(())
            }
            ClassesReply::Changed { change, .. } => check_text("change", change),
            ClassesReply::Refused { reason } => check_text("reason", reason),
            ClassesReply::History { label, versions } => {
                check_label("label", label)?;
                long("versions", versions.len())?;
                versions.iter().try_for_each(|v| check_text("versions.change", &v.change))
            }
            ClassesReply::Exported { label, file } => {
                check_label("label", label)?;
                if file.is_empty() || file.len() > MAX_EXPORT_BYTES {
                    return Err(ValidationError::new("file", format!("{} bytes, 1 to {MAX_EXPORT_BYTES}", file.len())));
                }
                Ok(())
            }
        }
    }
}

/// Where a teach request is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum LearnPhase {
    Queued { position: u32 },
    /// Computing fc7 features of the crops.
    Extracting,
    /// SGD on the class column; `progress` in [0, 1].
    Training { progress: f32, loss: f32 },
    Done { model_version: u64 },
    Failed { reason: String },
    /// A request interrupted by the learner's restart is run again (`attempt`: its starts).
    Resumed { attempt: u32 },
}

/// Progress of the learner, published on its status key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnerStatus {
    pub request_id: u64,
    pub label: String,
    pub phase: LearnPhase,
}
message!(LearnerStatus, "LearnerStatus", SizeClass::Control);

impl Validate for LearnerStatus {
    fn validate(&self) -> Result<(), ValidationError> {
        check_label("label", &self.label)?;
        match &self.phase {
            LearnPhase::Training { progress, loss } => {
                check_range("phase.progress", f64::from(*progress), 0.0, 1.0)?;
                check_finite("phase.loss", f64::from(*loss))
            }
            LearnPhase::Failed { reason } => check_text("phase.reason", reason),
            _ => Ok(()),
        }
    }
}

/// Ask the detector to collect teaching crops of the object at `target` while the arm runs the
/// helix asked for by arm request `arm_request_id`. The dialogue sends that request only after the
/// detector's first `CollectionStatus` for the collection, so no event of the helix precedes the
/// collection at the detector (nothing is buffered there). The detector tracks the object in the
/// eye-in-hand frames taken at each `ViewReached` of that request's motion and sends the crops
/// to the learner when the motion finishes; a collection whose motion never starts times out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CollectRequest {
    pub collection_id: u64,
    /// The arm request (a `CollectHelix`) whose motion's views to use.
    pub arm_request_id: u64,
    pub label: String,
    /// Set for a correction: the label the model wrongly gave this object.
    pub correction_of: Option<String>,
    /// The object's 3D centroid in the world frame, for (re-)acquisition.
    pub target: Point3<f64>,
    /// What the person said in the exchange that started the lesson (into the teach request).
    pub words: String,
}
message!(CollectRequest, "CollectRequest", SizeClass::Control);

impl Validate for CollectRequest {
    fn validate(&self) -> Result<(), ValidationError> {
        check_label("label", &self.label)?;
        check_text("words", &self.words)?;
        if let Some(c) = &self.correction_of {
            check_label("correction_of", c)?;
        }
        check_point("target", &self.target)
    }
}

/// Where a collection is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum CollectPhase {
    Collecting,
    /// Crops sent to the learner as teach request `request_id`.
    Sent { request_id: u64 },
    Failed { reason: String },
}

/// Progress of a collection, published by the detector on every view.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CollectionStatus {
    pub collection_id: u64,
    pub label: String,
    /// Views seen so far, of the helix's total.
    pub views: u32,
    pub of: u32,
    /// Crops kept (views where the tracker held the object).
    pub crops: u32,
    pub phase: CollectPhase,
}
message!(CollectionStatus, "CollectionStatus", SizeClass::Control);

impl Validate for CollectionStatus {
    fn validate(&self) -> Result<(), ValidationError> {
        check_label("label", &self.label)?;
        if self.views > self.of || self.crops > self.views {
            return Err(ValidationError::new("views", format!("{} crops, {} views of {}", self.crops, self.views, self.of)));
        }
        if let CollectPhase::Failed { reason } = &self.phase {
            check_text("phase.reason", reason)?;
        }
        Ok(())
    }
}

/// One class the model knows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassInfo {
    /// Row of the class in [`HeadWeights`]; row 0 is background.
    pub id: u32,
    pub name: String,
}

/// The classification layer: `rows` classes (background first) by `cols` features.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeadWeights {
    pub rows: u32,
    pub cols: u32,
    /// Row-major, `rows * cols`.
    pub weight: Vec<f32>,
    /// One per row.
    pub bias: Vec<f32>,
}

impl Validate for HeadWeights {
    fn validate(&self) -> Result<(), ValidationError> {
        let n = self.rows as usize * self.cols as usize;
        if self.weight.len() != n {
            return Err(ValidationError::new("weight", format!("{} values for {}x{}", self.weight.len(), self.rows, self.cols)));
        }
        if self.bias.len() != self.rows as usize {
            return Err(ValidationError::new("bias", format!("{} values for {} rows", self.bias.len(), self.rows)));
        }
        if let Some(i) = self.weight.iter().chain(self.bias.iter()).position(|v| !v.is_finite()) {
            return Err(ValidationError::new("weight", format!("value {i} is not finite")));
        }
        Ok(())
    }
}

/// A new classification head from the learner; the detector swaps it in atomically.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelUpdate {
    /// Increases with every update; detections carry it.
    pub version: u64,
    /// Every class, background (id 0) included, in row order.
    pub classes: Vec<ClassInfo>,
    pub head: HeadWeights,
    /// Fingerprint of the trunk checkpoint the head was trained on (FNV-1a 64 hex of the
    /// weights file, as in its sidecar); a detector with another trunk rejects the update.
    pub trunk: String,
    /// The learner instance (its start time, ns since the Unix epoch): updates are ordered by
    /// (epoch, version), so a restarted learner that restored an older registry is followed.
    pub epoch: u64,
    /// HMAC-SHA256 of the rest under the installation's model key ([`crate::signing`]); empty
    /// when the learner has no key.
    pub signature: Vec<u8>,
}
message!(ModelUpdate, "ModelUpdate", SizeClass::Bulk);

/// Longest trunk fingerprint accepted in a [`ModelUpdate`].
pub const MAX_TRUNK_LEN: usize = 64;

impl Validate for ModelUpdate {
    fn validate(&self) -> Result<(), ValidationError> {
        self.head.validate().map_err(|e| e.within("head"))?;
        if self.trunk.len() > MAX_TRUNK_LEN || !self.trunk.chars().all(|c| c.is_ascii_alphanumeric()) {
            return Err(ValidationError::new("trunk", format!("{:?} is not 0..={MAX_TRUNK_LEN} ASCII letters and digits", self.trunk)));
        }
        if !self.signature.is_empty() && self.signature.len() != crate::signing::SIGNATURE_LEN {
            return Err(ValidationError::new("signature", format!("{} bytes, not 0 or {}", self.signature.len(), crate::signing::SIGNATURE_LEN)));
        }
        if self.classes.len() != self.head.rows as usize {
            return Err(ValidationError::new("classes", format!("{} classes for {} head rows", self.classes.len(), self.head.rows)));
        }
        for (i, c) in self.classes.iter().enumerate() {
            if c.id as usize != i {
                return Err(ValidationError::new(format!("classes[{i}].id"), format!("id {} out of order", c.id)));
            }
            check_label(&format!("classes[{i}].name"), &c.name)?;
        }
        Ok(())
    }
}

/// The interaction controller's state, published on every transition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InteractionState {
    /// Name of the FSM state, e.g. `Idle`, `Collecting`.
    pub state: String,
    /// Human-readable detail (the label being learned, what it waits for).
    pub detail: String,
    /// Entered at, ns since the Unix epoch.
    pub since_ns: u64,
}
message!(InteractionState, "InteractionState", SizeClass::Control, crate::Delivery::Stream);

impl Validate for InteractionState {
    fn validate(&self) -> Result<(), ValidationError> {
        check_name("state", &self.state)?;
        check_text("detail", &self.detail)
    }
}

/// An utterance the dialogue acted on as it was heard (at once, or after the person's yes):
/// its words are right, so the speech actor may adapt its acoustic model to the audio.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct HeardRight {
    /// `IntentMsg::utterance_id` of the utterance.
    pub utterance_id: u64,
}
message!(HeardRight, "HeardRight", SizeClass::Control);

impl Validate for HeardRight {
    fn validate(&self) -> Result<(), ValidationError> {
        Ok(())
    }
}

/// An utterance acted on as heard that the person then took back ("that's wrong", "undo",
/// "stop" while it was carried out): the speech actor drops it from what it adapts to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct HeardWrong {
    /// `IntentMsg::utterance_id` of the utterance.
    pub utterance_id: u64,
}
message!(HeardWrong, "HeardWrong", SizeClass::Control);

impl Validate for HeardWrong {
    fn validate(&self) -> Result<(), ValidationError> {
        Ok(())
    }
}

/// Counters of one key as seen by one subscriber.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct KeyCounters {
    pub key: String,
    pub delivered: u64,
    pub decode_errors: u64,
    pub invalid: u64,
    pub oversize: u64,
}

/// An actor's bus health, published periodically on its status key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActorStatus {
    pub actor: String,
    pub counters: Vec<KeyCounters>,
    /// Restarts of this actor by its supervisor.
    pub restarts: u32,
    /// Why its supervisor stopped restarting it (a non-critical actor that kept failing): the
    /// rest of the process runs on without it.
    pub parked: Option<String>,
}
message!(ActorStatus, "ActorStatus", SizeClass::Control, crate::Delivery::Stream);

impl Validate for ActorStatus {
    fn validate(&self) -> Result<(), ValidationError> {
        check_name("actor", &self.actor)?;
        for (i, c) in self.counters.iter().enumerate() {
            check_text(&format!("counters[{i}].key"), &c.key)?;
        }
        if let Some(p) = &self.parked {
            check_text("parked", p)?;
        }
        Ok(())
    }
}

/// `u16` buffers as little-endian serde bytes: one copy instead of a varint per sample.
mod serde_u16_le {
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &[u16], s: S) -> Result<S::Ok, S::Error> {
        if cfg!(target_endian = "little") {
            s.serialize_bytes(bytemuck::cast_slice(v))
        } else {
            let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
            s.serialize_bytes(&bytes)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u16>, D::Error> {
        let bytes = super::serde_bytes_compat::deserialize(d)?;
        if bytes.len() % 2 != 0 {
            return Err(serde::de::Error::invalid_length(bytes.len(), &"an even number of bytes"));
        }
        Ok(bytes.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect())
    }
}

/// Byte buffers as serde bytes, so bincode writes them as one length-prefixed slice and
/// reads them without a per-element loop.
mod serde_bytes_compat {
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(v)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Vec<u8>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("bytes")
            }
            fn visit_bytes<E: serde::de::Error>(self, v: &[u8]) -> Result<Vec<u8>, E> {
                Ok(v.to_vec())
            }
            fn visit_byte_buf<E: serde::de::Error>(self, v: Vec<u8>) -> Result<Vec<u8>, E> {
                Ok(v)
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<u8>, A::Error> {
                let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 16));
                while let Some(b) = seq.next_element()? {
                    out.push(b);
                }
                Ok(out)
            }
        }
        d.deserialize_byte_buf(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_inverts_back_projection_and_sees_nothing_behind() {
        for k in [Intrinsics::KINECT_V1, Intrinsics::square(48), Intrinsics::with_kinect_fov(320, 240)] {
            let p = k.back_project(3.25, 27.5, 1.7);
            let (u, v) = k.project(&p).expect("in front");
            assert!((u - 3.25).abs() < 1e-9 && (v - 27.5).abs() < 1e-9, "{k:?}");
            assert_eq!(k.project(&Point3::new(0.0, 0.0, -1.0)), None);
        }
        let pose = Isometry3::translation(0.0, 0.0, -2.0);
        let (u, v, z) = Intrinsics::square(100).project_world(&pose, &Point3::origin()).expect("in front");
        assert_eq!((u, v, z), (50.0, 50.0, 2.0));
    }
}
