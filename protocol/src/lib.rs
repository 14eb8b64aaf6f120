//! Every message type of the hri bus, the key expressions they travel on, the bincode codec
//! with per-topic byte limits, and validation of what comes off the wire.
//!
//! Actors talk only through these types; nothing else is shared between actor crates.

pub mod any;
pub mod bbox;
pub mod codec;
pub mod envelope;
pub mod keys;
pub mod messages;
pub mod signing;
pub mod validate;

pub use bbox::BBox;
pub use codec::{decode, encode, encode_parts, CodecError, SizeClass};
pub use envelope::{Envelope, PROTOCOL_VERSION};
pub use keys::{ActorName, KeyError, RobotId, Service, Topic};
pub use messages::*;
pub use validate::{Validate, ValidationError};

/// Label of a detection the model has no class for (a depth blob on the table that no box covers).
pub const UNKNOWN_OBJECT: &str = "unknown object";

/// A type that travels on the bus: serialisable, validated on receipt, with a size class
/// that bounds its encoded length.
pub trait Message:
    serde::Serialize + serde::de::DeserializeOwned + Validate + Clone + Send + Sync + std::fmt::Debug + 'static
{
    /// Type name written into recordings and `hri echo` output.
    const NAME: &'static str;
    /// Bounds the encoded size of the whole envelope.
    const SIZE: SizeClass;
    /// What a congested link does with it.
    const DELIVERY: Delivery = Delivery::Reliable;
}

/// What a congested link (a stalled or slow subscriber) does with a message type, so that one
/// slow reader cannot hold up the publisher for everyone else.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    /// Each message counts (requests, replies, sentences, model updates): the publisher waits
    /// for room on the link.
    Reliable,
    /// A periodic stream (skeletons, detections, statuses, microphone audio): dropped at a
    /// congested link, never waited for.
    Stream,
    /// The arm's state and events: dropped at a congested link, never waited for, and sent
    /// ahead of everything else.
    RealTime,
}
