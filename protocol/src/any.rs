//! Decoding by message type, for tools that see every message (`hri echo`, recording): turns
//! the bytes of a key's type (`keys::kind_of_key`) into JSON.

use crate::codec::{decode, CodecError};
use crate::messages::*;
use crate::Message;

macro_rules! kinds {
    ($( $kind:ident => $ty:ty ),* $(,)?) => {
        /// Every message type that travels on a published key.
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum MessageKind { $( $kind ),* }

        impl MessageKind {
            /// Every kind, for tests and tools.
            pub const ALL: &'static [MessageKind] = &[$( MessageKind::$kind ),*];

            /// The type name, as written in recordings.
            pub fn name(self) -> &'static str {
                match self { $( MessageKind::$kind => <$ty as Message>::NAME ),* }
            }

            /// Decodes, validates and converts to JSON.
            pub fn decode_json(self, bytes: &[u8]) -> Result<serde_json::Value, CodecError> {
                match self {
                    $( MessageKind::$kind => {
                        let env = decode::<$ty>(bytes)?;
                        serde_json::to_value(&env).map_err(|e| CodecError::Encode { ty: <$ty as Message>::NAME, reason: e.to_string() })
                    } ),*
                }
            }
        }
    };
}

kinds! {
    CameraFrame => CameraFrame,
    Detections => Detections,
    AudioChunk => AudioChunk,
    Utterance => Utterance,
    IntentMsg => IntentMsg,
    Say => Say,
    Spoken => Spoken,
    Skeleton => Skeleton,
    PointingRequest => PointingRequest,
    PointingTarget => PointingTarget,
    ArmRequest => ArmRequest,
    ArmReply => ArmReply,
    ArmState => ArmState,
    ArmEvent => ArmEvent,
    CollectRequest => CollectRequest,
    CollectionStatus => CollectionStatus,
    TeachRequest => TeachRequest,
    TeachReply => TeachReply,
    ClassesRequest => ClassesRequest,
    ClassesReply => ClassesReply,
    LearnerStatus => LearnerStatus,
    ModelUpdate => ModelUpdate,
    InteractionState => InteractionState,
    HeardRight => HeardRight,
    HeardWrong => HeardWrong,
    ActorStatus => ActorStatus,
}

/// Replaces arrays longer than `max` (pixel buffers, weights) by a short description, so a
/// frame prints as one readable line.
pub fn abbreviate(value: &mut serde_json::Value, max: usize) {
    match value {
        serde_json::Value::Array(items) if items.len() > max => {
            *value = serde_json::Value::String(format!("<{} values>", items.len()));
        }
        serde_json::Value::Array(items) => items.iter_mut().for_each(|v| abbreviate(v, max)),
        serde_json::Value::Object(map) => map.values_mut().for_each(|v| abbreviate(v, max)),
        _ => {}
    }
}
