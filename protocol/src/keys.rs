//! Key expressions `hri/<robot>/<actor>/<topic>`, each built by one function, typed by the
//! message that travels on it.

use std::marker::PhantomData;

use crate::any::MessageKind;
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
    fn of(robot: &RobotId, spec: &KeySpec) -> Self {
        debug_assert!(spec.kind.name() == M::NAME && spec.pattern == Pattern::PubSub, "{} is not a topic of {}", spec.path(), M::NAME);
        Self { key: spec.key(robot), _m: PhantomData }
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
    fn of(robot: &RobotId, spec: &KeySpec) -> Self {
        debug_assert!(spec.kind.name() == Q::NAME && spec.pattern == Pattern::Query, "{} is not a service of {}", spec.path(), Q::NAME);
        Self { key: spec.key(robot), _m: PhantomData }
    }

    pub fn key(&self) -> &str {
        &self.key
    }
}

/// The host whose processes write a key (publish on it, serve it, hold its liveliness token),
/// as named by its certificate's common name in a mutual-TLS deployment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Host {
    /// The arm, the cameras, the microphone and everything that talks to the person.
    RobotPc,
    /// The detector and the learner.
    GpuHost,
}

impl Host {
    pub const ALL: [Host; 2] = [Host::RobotPc, Host::GpuHost];

    /// The identity (certificate common name, role name) of the host.
    pub fn identity(self) -> &'static str {
        match self {
            Host::RobotPc => "robot-pc",
            Host::GpuHost => "gpu-host",
        }
    }
}

/// How a key is used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pattern {
    /// Published by the writer, read by anyone.
    PubSub,
    /// Served by the writer, queried by the caller.
    Query,
}

/// One row of the key table `hri/<robot>/<actor>/<topic>`: the message on it and who may
/// write it. Key builders, decoding by key and the router's access control all read it.
#[derive(Debug, Clone, Copy)]
pub struct KeySpec {
    pub actor: &'static str,
    pub topic: &'static str,
    /// The message published, or the query of a service.
    pub kind: MessageKind,
    pub pattern: Pattern,
    /// Publishes it, or serves it.
    pub writer: Host,
    /// For a service: the host whose actors query it.
    pub caller: Option<Host>,
    pub about: &'static str,
}

impl KeySpec {
    /// `<actor>/<topic>`, the key without `hri/<robot>/`.
    pub fn path(&self) -> String {
        format!("{}/{}", self.actor, self.topic)
    }

    /// The key for one robot.
    pub fn key(&self, robot: &RobotId) -> String {
        format!("{PREFIX}/{robot}/{}/{}", self.actor, self.topic)
    }
}

const fn row(actor: &'static str, topic: &'static str, kind: MessageKind, writer: Host, about: &'static str) -> KeySpec {
    KeySpec { actor, topic, kind, pattern: Pattern::PubSub, writer, caller: None, about }
}

const fn service(actor: &'static str, topic: &'static str, kind: MessageKind, writer: Host, caller: Host, about: &'static str) -> KeySpec {
    KeySpec { actor, topic, kind, pattern: Pattern::Query, writer, caller: Some(caller), about }
}

use Host::{GpuHost, RobotPc};

/// Every key of one robot but the per-actor status and liveliness keys ([`ACTORS`]).
pub const KEYS: &[KeySpec] = &[
    row("kinect", "frame", MessageKind::CameraFrame, RobotPc, "RGB-D frames of the workbench camera"),
    row("eye_in_hand", "frame", MessageKind::CameraFrame, RobotPc, "RGB-D frames of the wrist camera"),
    row("detector", "detections", MessageKind::Detections, GpuHost, "detections with 3D centroids"),
    row("mic", "audio", MessageKind::AudioChunk, RobotPc, "microphone PCM for the speech actor"),
    row("speech", "inject", MessageKind::Utterance, RobotPc, "typed or simulated text for the speech actor to parse"),
    row("speech", "utterance", MessageKind::Utterance, RobotPc, "every utterance heard or given"),
    row("speech", "intent", MessageKind::IntentMsg, RobotPc, "parsed intents"),
    row("tts", "say", MessageKind::Say, RobotPc, "sentences for the robot to say"),
    row("tts", "spoken", MessageKind::Spoken, RobotPc, "finished or failed sentences"),
    row("skeleton", "body", MessageKind::Skeleton, RobotPc, "skeletons from the skeleton tracker"),
    service("gesture", "point", MessageKind::PointingRequest, RobotPc, RobotPc, "what the person points at"),
    row("gesture", "target", MessageKind::PointingTarget, RobotPc, "pointing targets, answered or from a steady pose"),
    service("wam", "command", MessageKind::ArmRequest, RobotPc, RobotPc, "arm motions"),
    row("wam", "state", MessageKind::ArmState, RobotPc, "arm state at the control rate"),
    row("wam", "event", MessageKind::ArmEvent, RobotPc, "motion events"),
    row("detector", "collect", MessageKind::CollectRequest, RobotPc, "start a collection of teaching crops"),
    row("detector", "collection", MessageKind::CollectionStatus, GpuHost, "collection progress"),
    service("learner", "teach", MessageKind::TeachRequest, GpuHost, GpuHost, "teach requests"),
    service("learner", "classes", MessageKind::ClassesRequest, GpuHost, RobotPc, "the class registry: list, show, forget, roll back"),
    row("learner", "progress", MessageKind::LearnerStatus, GpuHost, "learning progress"),
    row("learner", "model", MessageKind::ModelUpdate, GpuHost, "new classification heads"),
    row("interaction", "state", MessageKind::InteractionState, RobotPc, "dialogue state"),
    row("interaction", "heard_right", MessageKind::HeardRight, RobotPc, "utterances the dialogue acted on as heard, for the speech actor to adapt to"),
    row("interaction", "heard_wrong", MessageKind::HeardWrong, RobotPc, "utterances acted on as heard that the person took back, for the speech actor to drop"),
];

/// The topic of every actor's bus health, `hri/<robot>/<actor>/status`.
pub const STATUS_TOPIC: &str = "status";
/// The liveliness token of every running actor, `hri/<robot>/<actor>/alive`.
pub const ALIVE_TOPIC: &str = "alive";

/// Every actor that `hri run` starts (in start order within a host), with the host it runs
/// on in a two-host deployment; each writes its own status and liveliness keys.
pub const ACTORS: &[(&str, Host)] = &[
    ("wam", RobotPc),
    ("gesture", RobotPc),
    ("speech", RobotPc),
    ("tts", RobotPc),
    ("interaction", RobotPc),
    ("sim-world", RobotPc),
    ("sim-person", RobotPc),
    ("supervisor-robot-pc", RobotPc),
    ("detector", GpuHost),
    ("learner", GpuHost),
    ("supervisor-gpu-host", GpuHost),
];

fn spec(actor: &str, topic: &str) -> &'static KeySpec {
    match KEYS.iter().find(|k| k.actor == actor && k.topic == topic) {
        Some(k) => k,
        None => unreachable!("{actor}/{topic} is not in KEYS"),
    }
}

/// The table row of a key built for any robot, if it is one.
pub fn spec_of_key(key: &str) -> Option<&'static KeySpec> {
    let (_, actor, topic) = split(key)?;
    KEYS.iter().find(|k| k.actor == actor && k.topic == topic)
}

/// RGB-D frames of one camera: `hri/<robot>/<kinect|eye_in_hand>/frame`.
pub fn camera_frame(robot: &RobotId, camera: CameraId) -> Topic<CameraFrame> {
    Topic::of(robot, spec(camera.as_str(), "frame"))
}

/// Detections with centroids: `hri/<robot>/detector/detections`.
pub fn detections(robot: &RobotId) -> Topic<Detections> {
    Topic::of(robot, spec("detector", "detections"))
}

/// Microphone PCM for the speech actor: `hri/<robot>/mic/audio`.
pub fn audio(robot: &RobotId) -> Topic<AudioChunk> {
    Topic::of(robot, spec("mic", "audio"))
}

/// Typed or simulated text for the speech actor to parse: `hri/<robot>/speech/inject`.
pub fn utterance_inject(robot: &RobotId) -> Topic<Utterance> {
    Topic::of(robot, spec("speech", "inject"))
}

/// Every utterance the speech actor heard or was given: `hri/<robot>/speech/utterance`.
pub fn utterance(robot: &RobotId) -> Topic<Utterance> {
    Topic::of(robot, spec("speech", "utterance"))
}

/// Parsed intents: `hri/<robot>/speech/intent`.
pub fn intent(robot: &RobotId) -> Topic<IntentMsg> {
    Topic::of(robot, spec("speech", "intent"))
}

/// Sentences for the robot to say: `hri/<robot>/tts/say`.
pub fn say(robot: &RobotId) -> Topic<Say> {
    Topic::of(robot, spec("tts", "say"))
}

/// Finished (or failed) sentences: `hri/<robot>/tts/spoken`.
pub fn spoken(robot: &RobotId) -> Topic<Spoken> {
    Topic::of(robot, spec("tts", "spoken"))
}

/// Skeletons from any skeleton tracker: `hri/<robot>/skeleton/body`.
pub fn skeleton(robot: &RobotId) -> Topic<Skeleton> {
    Topic::of(robot, spec("skeleton", "body"))
}

/// Ask what the person points at: `hri/<robot>/gesture/point`.
pub fn pointing(robot: &RobotId) -> Service<PointingRequest, PointingTarget> {
    Service::of(robot, spec("gesture", "point"))
}

/// Pointing targets, answered or from a steady pose: `hri/<robot>/gesture/target`.
pub fn pointing_target(robot: &RobotId) -> Topic<PointingTarget> {
    Topic::of(robot, spec("gesture", "target"))
}

/// Arm motions: `hri/<robot>/wam/command`.
pub fn arm_command(robot: &RobotId) -> Service<ArmRequest, ArmReply> {
    Service::of(robot, spec("wam", "command"))
}

/// Arm state at the control rate: `hri/<robot>/wam/state`.
pub fn arm_state(robot: &RobotId) -> Topic<ArmState> {
    Topic::of(robot, spec("wam", "state"))
}

/// Motion events: `hri/<robot>/wam/event`.
pub fn arm_event(robot: &RobotId) -> Topic<ArmEvent> {
    Topic::of(robot, spec("wam", "event"))
}

/// Start a collection of teaching crops: `hri/<robot>/detector/collect`.
pub fn collect(robot: &RobotId) -> Topic<CollectRequest> {
    Topic::of(robot, spec("detector", "collect"))
}

/// Collection progress: `hri/<robot>/detector/collection`.
pub fn collection_status(robot: &RobotId) -> Topic<CollectionStatus> {
    Topic::of(robot, spec("detector", "collection"))
}

/// Teach requests: `hri/<robot>/learner/teach`.
pub fn teach(robot: &RobotId) -> Service<TeachRequest, TeachReply> {
    Service::of(robot, spec("learner", "teach"))
}

/// The class registry (`hri classes`, "forget the X"): `hri/<robot>/learner/classes`.
pub fn classes(robot: &RobotId) -> Service<ClassesRequest, ClassesReply> {
    Service::of(robot, spec("learner", "classes"))
}

/// Learning progress: `hri/<robot>/learner/progress`.
pub fn learner_status(robot: &RobotId) -> Topic<LearnerStatus> {
    Topic::of(robot, spec("learner", "progress"))
}

/// New classification heads: `hri/<robot>/learner/model`.
pub fn model_update(robot: &RobotId) -> Topic<ModelUpdate> {
    Topic::of(robot, spec("learner", "model"))
}

/// Dialogue state: `hri/<robot>/interaction/state`.
pub fn interaction_state(robot: &RobotId) -> Topic<InteractionState> {
    Topic::of(robot, spec("interaction", "state"))
}

/// Utterances the dialogue acted on as heard: `hri/<robot>/interaction/heard_right`.
pub fn heard_right(robot: &RobotId) -> Topic<HeardRight> {
    Topic::of(robot, spec("interaction", "heard_right"))
}

/// Utterances acted on as heard that the person took back: `hri/<robot>/interaction/heard_wrong`.
pub fn heard_wrong(robot: &RobotId) -> Topic<HeardWrong> {
    Topic::of(robot, spec("interaction", "heard_wrong"))
}

/// Bus health of one actor: `hri/<robot>/<actor>/status`.
pub fn actor_status(robot: &RobotId, actor: &ActorName) -> Topic<ActorStatus> {
    Topic { key: format!("{PREFIX}/{robot}/{actor}/{STATUS_TOPIC}"), _m: PhantomData }
}

/// Liveliness token of one actor: `hri/<robot>/<actor>/alive`.
pub fn liveliness(robot: &RobotId, actor: &ActorName) -> String {
    format!("{PREFIX}/{robot}/{actor}/{ALIVE_TOPIC}")
}

/// Every liveliness token of a robot, for `hri topics`.
pub fn liveliness_all(robot: &RobotId) -> String {
    format!("{PREFIX}/{robot}/*/{ALIVE_TOPIC}")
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

/// The message type published on `key` (one built here), if any.
pub fn kind_of_key(key: &str) -> Option<MessageKind> {
    if let Some(spec) = spec_of_key(key) {
        return Some(spec.kind);
    }
    let (_, _, topic) = split(key)?;
    (topic == STATUS_TOPIC).then_some(MessageKind::ActorStatus)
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
    fn every_table_key_is_unique_and_decodes_to_its_row() {
        let r = RobotId::new("wam1").expect("robot");
        for (i, k) in KEYS.iter().enumerate() {
            assert!(KEYS[..i].iter().all(|o| o.path() != k.path()), "{} twice", k.path());
            assert!(check_segment("actor", k.actor).is_ok() && check_segment("topic", k.topic).is_ok(), "{}", k.path());
            assert_eq!(spec_of_key(&k.key(&r)).map(KeySpec::path), Some(k.path()));
            assert_eq!(k.caller.is_some(), k.pattern == Pattern::Query, "{}", k.path());
            assert!(k.topic != STATUS_TOPIC && k.topic != ALIVE_TOPIC, "{} is an actor's own key", k.path());
        }
        for (i, (a, _)) in ACTORS.iter().enumerate() {
            assert!(ActorName::new(a).is_ok() && ACTORS[..i].iter().all(|(o, _)| o != a), "{a}");
        }
    }

    #[test]
    fn names_that_break_keys_are_refused() {
        for bad in ["", "a/b", "*", "Robot", "a b", "$x", &"r".repeat(33)] {
            assert!(RobotId::new(bad).is_err(), "{bad:?}");
        }
    }
}
