//! Key expressions `hri/<robot>/<actor>/<topic>`, each built by one function, typed by the
//! message that travels on it.

use std::marker::PhantomData;

use crate::messages::*;
use crate::Message;

/// First segment of every key.
pub const PREFIX: &str = "hri";

/// Why a robot or actor name cannot be used in a key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid {what} {name:?}: use 1-32 characters of a-z, 0-9, '_' or '-'")]
pub struct KeyError {
    pub what: &'static str,
    pub name: String,
}

fn check_segment(what: &'static str, name: &str) -> Result<(), KeyError> {
    let ok = !name.is_empty()
        && name.len() <= 32
        && name.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-');
    if ok {
        Ok(())
    } else {
        Err(KeyError { what, name: name.to_owned() })
    }
}

/// The `<robot>` segment, so several robots can share one Zenoh network.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct RobotId(String);

impl RobotId {
    /// Checks the name can stand in a key (no `/`, `*`, `$`, upper case or spaces).
    pub fn new(name: &str) -> Result<Self, KeyError> {
        check_segment("robot id", name)?;
        Ok(Self(name.to_owned()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for RobotId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The `<actor>` segment: which actor owns a key.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ActorName(String);

impl ActorName {
    pub fn new(name: &str) -> Result<Self, KeyError> {
        check_segment("actor name", name)?;
        Ok(Self(name.to_owned()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for ActorName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// A key on which messages of type `M` are published.
#[derive(Debug)]
pub struct Topic<M> {
    key: String,
    _m: PhantomData<fn() -> M>,
}

impl<M> Clone for Topic<M> {
    fn clone(&self) -> Self {
        Self { key: self.key.clone(), _m: PhantomData }
    }
}

impl<M: Message> Topic<M> {
    fn new(robot: &RobotId, actor: &str, topic: &str) -> Self {
        Self { key: format!("{PREFIX}/{robot}/{actor}/{topic}"), _m: PhantomData }
    }

    /// The full key expression.
    pub fn key(&self) -> &str {
        &self.key
    }
}

/// A key answering queries of type `Q` with replies of type `R`.
#[derive(Debug)]
pub struct Service<Q, R> {
    key: String,
    _m: PhantomData<fn(Q) -> R>,
}

impl<Q, R> Clone for Service<Q, R> {
    fn clone(&self) -> Self {
        Self { key: self.key.clone(), _m: PhantomData }
    }
}

impl<Q: Message, R: Message> Service<Q, R> {
    fn new(robot: &RobotId, actor: &str, topic: &str) -> Self {
        Self { key: format!("{PREFIX}/{robot}/{actor}/{topic}"), _m: PhantomData }
    }

    pub fn key(&self) -> &str {
        &self.key
    }
}

/// RGB-D frames of one camera: `hri/<robot>/<kinect|eye_in_hand>/frame`.
pub fn camera_frame(robot: &RobotId, camera: CameraId) -> Topic<CameraFrame> {
    Topic::new(robot, camera.as_str(), "frame")
}

/// Detections with centroids: `hri/<robot>/detector/detections`.
pub fn detections(robot: &RobotId) -> Topic<Detections> {
    Topic::new(robot, "detector", "detections")
}

/// Microphone PCM for the speech actor: `hri/<robot>/mic/audio`.
pub fn audio(robot: &RobotId) -> Topic<AudioChunk> {
    Topic::new(robot, "mic", "audio")
}

/// Typed or simulated text for the speech actor to parse: `hri/<robot>/speech/inject`.
pub fn utterance_inject(robot: &RobotId) -> Topic<Utterance> {
    Topic::new(robot, "speech", "inject")
}

/// Every utterance the speech actor heard or was given: `hri/<robot>/speech/utterance`.
pub fn utterance(robot: &RobotId) -> Topic<Utterance> {
    Topic::new(robot, "speech", "utterance")
}

/// Parsed intents: `hri/<robot>/speech/intent`.
pub fn intent(robot: &RobotId) -> Topic<IntentMsg> {
    Topic::new(robot, "speech", "intent")
}

/// Sentences for the robot to say: `hri/<robot>/tts/say`.
pub fn say(robot: &RobotId) -> Topic<Say> {
    Topic::new(robot, "tts", "say")
}

/// Finished (or failed) sentences: `hri/<robot>/tts/spoken`.
pub fn spoken(robot: &RobotId) -> Topic<Spoken> {
    Topic::new(robot, "tts", "spoken")
}

/// Skeletons from any skeleton tracker: `hri/<robot>/skeleton/body`.
pub fn skeleton(robot: &RobotId) -> Topic<Skeleton> {
    Topic::new(robot, "skeleton", "body")
}

/// Ask what the person points at: `hri/<robot>/gesture/point`.
pub fn pointing(robot: &RobotId) -> Service<PointingRequest, PointingTarget> {
    Service::new(robot, "gesture", "point")
}

/// Pointing targets, answered or from a steady pose: `hri/<robot>/gesture/target`.
pub fn pointing_target(robot: &RobotId) -> Topic<PointingTarget> {
    Topic::new(robot, "gesture", "target")
}

/// Arm motions: `hri/<robot>/wam/command`.
pub fn arm_command(robot: &RobotId) -> Service<ArmRequest, ArmReply> {
    Service::new(robot, "wam", "command")
}

/// Arm state at the control rate: `hri/<robot>/wam/state`.
pub fn arm_state(robot: &RobotId) -> Topic<ArmState> {
    Topic::new(robot, "wam", "state")
}

/// Motion events: `hri/<robot>/wam/event`.
pub fn arm_event(robot: &RobotId) -> Topic<ArmEvent> {
    Topic::new(robot, "wam", "event")
}

/// Start a collection of teaching crops: `hri/<robot>/detector/collect`.
pub fn collect(robot: &RobotId) -> Topic<CollectRequest> {
    Topic::new(robot, "detector", "collect")
}

/// Collection progress: `hri/<robot>/detector/collection`.
pub fn collection_status(robot: &RobotId) -> Topic<CollectionStatus> {
    Topic::new(robot, "detector", "collection")
}

/// Teach requests: `hri/<robot>/learner/teach`.
pub fn teach(robot: &RobotId) -> Service<TeachRequest, TeachReply> {
    Service::new(robot, "learner", "teach")
}

/// Learning progress: `hri/<robot>/learner/progress`.
pub fn learner_status(robot: &RobotId) -> Topic<LearnerStatus> {
    Topic::new(robot, "learner", "progress")
}

/// New classification heads: `hri/<robot>/learner/model`.
pub fn model_update(robot: &RobotId) -> Topic<ModelUpdate> {
    Topic::new(robot, "learner", "model")
}

/// Dialogue state: `hri/<robot>/interaction/state`.
pub fn interaction_state(robot: &RobotId) -> Topic<InteractionState> {
    Topic::new(robot, "interaction", "state")
}

/// Bus health of one actor: `hri/<robot>/<actor>/status`.
pub fn actor_status(robot: &RobotId, actor: &ActorName) -> Topic<ActorStatus> {
    Topic::new(robot, actor.as_str(), "status")
}

/// Liveliness token of one actor: `hri/<robot>/<actor>/alive`.
pub fn liveliness(robot: &RobotId, actor: &ActorName) -> String {
    format!("{PREFIX}/{robot}/{actor}/alive")
}

/// Every liveliness token of a robot, for `hri topics`.
pub fn liveliness_all(robot: &RobotId) -> String {
    format!("{PREFIX}/{robot}/*/alive")
}

/// Everything a robot publishes.
pub fn all(robot: &RobotId) -> String {
    format!("{PREFIX}/{robot}/**")
}

/// Splits `hri/<robot>/<actor>/<topic>` into its three named segments.
pub fn split(key: &str) -> Option<(&str, &str, &str)> {
    let mut it = key.split('/');
    let (p, robot, actor, topic) = (it.next()?, it.next()?, it.next()?, it.next()?);
    if p != PREFIX || it.next().is_some() {
        return None;
    }
    Some((robot, actor, topic))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_have_four_segments() {
        let r = RobotId::new("wam1").expect("robot");
        assert_eq!(camera_frame(&r, CameraId::EyeInHand).key(), "hri/wam1/eye_in_hand/frame");
        assert_eq!(arm_command(&r).key(), "hri/wam1/wam/command");
        assert_eq!(split("hri/wam1/wam/state"), Some(("wam1", "wam", "state")));
        assert_eq!(split("hri/wam1/wam"), None);
        assert_eq!(split("ros/wam1/wam/state"), None);
        let a = ActorName::new("tts").expect("actor");
        assert_eq!(liveliness(&r, &a), "hri/wam1/tts/alive");
    }

    #[test]
    fn names_that_break_keys_are_refused() {
        for bad in ["", "a/b", "*", "Robot", "a b", "$x", &"r".repeat(33)] {
            assert!(RobotId::new(bad).is_err(), "{bad:?}");
        }
    }
}
