//! One transcript line per published message: who said or did what. Anyone who sees the bus
//! (`hri demo`, `hri echo`) can print the dialogue of Fig. 1 from it; arm queries are not
//! published, so what the robot points at comes from the `InteractionState` detail.

use hri_protocol::any::MessageKind;
use hri_protocol::keys::kind_of_key;
use hri_protocol::{
    decode, ArmEvent, ArmEventKind, CodecError, CollectPhase, CollectRequest, CollectionStatus, Intent, IntentMsg,
    InteractionState, LearnPhase, LearnerStatus, ModelUpdate, PointingOutcome, PointingTarget, Say, Spoken,
    SpokenOutcome,
};

use crate::fsm::fmt_point;

/// Who a line is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Who {
    Person,
    /// What the robot says.
    Robot,
    /// What the interaction controller is doing (pointing, collecting, learning).
    Interaction,
    Arm,
    Gesture,
    Detector,
    Learner,
    Tts,
}

impl Who {
    pub fn as_str(self) -> &'static str {
        match self {
            Who::Person => "person",
            Who::Robot => "robot",
            Who::Interaction => "interaction",
            Who::Arm => "arm",
            Who::Gesture => "gesture",
            Who::Detector => "detector",
            Who::Learner => "learner",
            Who::Tts => "tts",
        }
    }
}

/// One line of the transcript.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Line {
    pub who: Who,
    pub text: String,
}

impl std::fmt::Display for Line {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:>11}: {}", self.who.as_str(), self.text)
    }
}

fn line(who: Who, text: String) -> Line {
    Line { who, text }
}

/// `person: "bring me the multimeter"  [bring multimeter]`.
pub fn intent_line(m: &IntentMsg) -> Line {
    let parsed = match &m.intent {
        Intent::Bring { label } => format!("bring {label}"),
        Intent::WhatDoYouSee => "what do you see".into(),
        Intent::ThisIs { label } => format!("this is {label}"),
        Intent::Wrong => "wrong".into(),
        Intent::Yes => "yes".into(),
        Intent::No => "no".into(),
        Intent::Stop => "stop".into(),
        Intent::Help => "help".into(),
        Intent::Forget { label } => format!("forget {label}"),
        Intent::Undo => "undo".into(),
        Intent::Instead { label } => format!("instead {label}"),
        Intent::Name { label } => format!("name {label}"),
        Intent::DontKnow => "don't know".into(),
        Intent::NotUnderstood { .. } => "not understood".into(),
    };
    line(Who::Person, format!("\"{}\"  [{parsed}]", m.text))
}

/// `robot: "I don't know what a multimeter is."`.
pub fn say_line(s: &Say) -> Line {
    line(Who::Robot, format!("\"{}\"", s.text))
}

/// Only sentences that did not play; a finished one is already on its `Say` line.
pub fn spoken_line(s: &Spoken) -> Option<Line> {
    match &s.outcome {
        SpokenOutcome::Done => None,
        SpokenOutcome::Interrupted => Some(line(Who::Tts, format!("interrupted \"{}\"", s.text))),
        SpokenOutcome::Failed { reason } => Some(line(Who::Tts, format!("could not say \"{}\": {reason}", s.text))),
    }
}

/// `interaction: [Showing] pointing at a cell phone at (0.60, 0.10, 0.05) (1 of 3)`; `None`
/// for `Speaking`, whose sentence has its own line.
pub fn state_line(s: &InteractionState) -> Option<Line> {
    (s.state != "Speaking").then(|| line(Who::Interaction, format!("[{}] {}", s.state, s.detail)))
}

pub fn pointing_line(p: &PointingTarget) -> Line {
    let text = match &p.outcome {
        PointingOutcome::Target(t) => format!("points at the {} ({:.1} deg off)", t.detection.label, t.angle_deg),
        PointingOutcome::Ambiguous { first, second } => {
            format!("points between the {} and the {}", first.detection.label, second.detection.label)
        }
        PointingOutcome::NothingThere => "points at nothing".into(),
        PointingOutcome::NoPerson => "sees no person".into(),
    };
    line(Who::Gesture, text)
}

/// Motion events except the helix views (the collection status counts those).
pub fn arm_event_line(e: &ArmEvent) -> Option<Line> {
    let what = match &e.kind {
        ArmEventKind::Started => "started".to_owned(),
        ArmEventKind::ViewReached { .. } => return None,
        ArmEventKind::Grasped => "grasped".into(),
        ArmEventKind::Released => "released".into(),
        ArmEventKind::Finished => "finished".into(),
        ArmEventKind::Preempted => "preempted".into(),
        ArmEventKind::Failed { reason } => format!("failed: {reason}"),
    };
    Some(line(Who::Arm, format!("motion {} (request {}) {what}", e.motion_id, e.request_id)))
}

pub fn collect_line(c: &CollectRequest) -> Line {
    let of = c.correction_of.as_ref().map(|o| format!(" (correcting {o})")).unwrap_or_default();
    line(Who::Interaction, format!("collect the {}{of} at {} with arm request {}", c.label, fmt_point(&c.target), c.arm_request_id))
}

pub fn collection_line(c: &CollectionStatus) -> Line {
    let phase = match &c.phase {
        CollectPhase::Collecting => "collecting".to_owned(),
        CollectPhase::Sent { request_id } => format!("sent to the learner as request {request_id}"),
        CollectPhase::Failed { reason } => format!("failed: {reason}"),
    };
    line(Who::Detector, format!("{}: view {} of {}, {} crops, {phase}", c.label, c.views, c.of, c.crops))
}

pub fn learner_line(l: &LearnerStatus) -> Line {
    let phase = match &l.phase {
        LearnPhase::Queued { position } => format!("queued at {position}"),
        LearnPhase::Extracting => "extracting features".into(),
        LearnPhase::Training { progress, loss } => {
            format!("training {:.0}%, loss {loss:.3}", f64::from(*progress) * 100.0)
        }
        LearnPhase::Done { model_version } => format!("done, model {model_version}"),
        LearnPhase::Failed { reason } => format!("failed: {reason}"),
        LearnPhase::Resumed { attempt } => format!("resumed after a restart (attempt {attempt})"),
    };
    line(Who::Learner, format!("{}: {phase}", l.label))
}

pub fn model_line(m: &ModelUpdate) -> Line {
    let names: Vec<&str> = m.classes.iter().filter(|c| c.id != 0).map(|c| c.name.as_str()).collect();
    line(Who::Learner, format!("model {} with {} classes: {}", m.version, names.len(), names.join(", ")))
}

/// The transcript line of a raw message seen on `key`, or `None` for keys that are not part
/// of the dialogue (frames, detections, arm state, status); decodes only those that are.
pub fn line_from_key(key: &str, payload: &[u8]) -> Result<Option<Line>, CodecError> {
    let Some(kind) = kind_of_key(key) else { return Ok(None) };
    Ok(match kind {
        MessageKind::IntentMsg => Some(intent_line(&decode::<IntentMsg>(payload)?.body)),
        MessageKind::Say => Some(say_line(&decode::<Say>(payload)?.body)),
        MessageKind::Spoken => spoken_line(&decode::<Spoken>(payload)?.body),
        MessageKind::InteractionState => state_line(&decode::<InteractionState>(payload)?.body),
        MessageKind::PointingTarget => Some(pointing_line(&decode::<PointingTarget>(payload)?.body)),
        MessageKind::ArmEvent => arm_event_line(&decode::<ArmEvent>(payload)?.body),
        MessageKind::CollectRequest => Some(collect_line(&decode::<CollectRequest>(payload)?.body)),
        MessageKind::CollectionStatus => Some(collection_line(&decode::<CollectionStatus>(payload)?.body)),
        MessageKind::LearnerStatus => Some(learner_line(&decode::<LearnerStatus>(payload)?.body)),
        MessageKind::ModelUpdate => Some(model_line(&decode::<ModelUpdate>(payload)?.body)),
        _ => None,
    })
}

#[cfg(test)]
mod tests {
    use hri_protocol::{encode_parts, keys, RobotId, UtteranceSource};

    use super::*;

    #[test]
    fn lines_come_from_raw_messages_by_key() {
        let r = RobotId::new("t").expect("robot");
        let say = Say { id: 1, text: "I don't know what a multimeter is.".into(), interrupt: false };
        let bytes = encode_parts("interaction", 0, 1, &say).expect("encode");
        let got = line_from_key(keys::say(&r).key(), &bytes).expect("decodes").expect("a line");
        assert_eq!(got.to_string(), "      robot: \"I don't know what a multimeter is.\"");

        let intent = IntentMsg {
            utterance_id: 3,
            text: "bring me the multimeter".into(),
            intent: Intent::Bring { label: "multimeter".into() },
            source: UtteranceSource::Simulated,
        };
        let bytes = encode_parts("speech", 0, 1, &intent).expect("encode");
        let got = line_from_key(keys::intent(&r).key(), &bytes).expect("decodes").expect("a line");
        assert_eq!(got.who, Who::Person);
        assert_eq!(got.text, "\"bring me the multimeter\"  [bring multimeter]");

        let state = InteractionState { state: "Showing".into(), detail: "pointing at a cell phone".into(), since_ns: 0 };
        let bytes = encode_parts("interaction", 0, 1, &state).expect("encode");
        let got = line_from_key(keys::interaction_state(&r).key(), &bytes).expect("decodes").expect("a line");
        assert_eq!(got.text, "[Showing] pointing at a cell phone");

        assert!(line_from_key(keys::arm_state(&r).key(), b"not decoded").expect("skipped").is_none());
        assert!(line_from_key(keys::say(&r).key(), b"garbage").is_err(), "bad bytes are an error, not a panic");
        let speaking = InteractionState { state: "Speaking".into(), detail: "saying".into(), since_ns: 0 };
        assert!(state_line(&speaking).is_none());
    }
}
