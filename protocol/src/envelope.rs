//! The versioned envelope around every message body.

use serde::{Deserialize, Serialize};

use crate::validate::{check_name, Validate, ValidationError};

/// Wire version; bumped on any incompatible change of a message type. Decoders reject others.
pub const PROTOCOL_VERSION: u16 = 6;

/// Header and body of one message on the bus.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Envelope<T> {
    /// Always [`PROTOCOL_VERSION`] when produced by this build.
    pub version: u16,
    /// Actor instance that sent the message, e.g. `wam` or `sim-person`.
    pub sender: String,
    /// Per-sender, per-key sequence number starting at 0; gaps show lost messages.
    pub seq: u64,
    /// Sender's wall clock, nanoseconds since the Unix epoch.
    pub stamp_ns: u64,
    /// The message itself.
    pub body: T,
}

impl<T> Envelope<T> {
    /// Wraps `body` with the current protocol version and the given header fields.
    pub fn new(sender: impl Into<String>, seq: u64, stamp_ns: u64, body: T) -> Self {
        Self { version: PROTOCOL_VERSION, sender: sender.into(), seq, stamp_ns, body }
    }
}

impl<T: Validate> Validate for Envelope<T> {
    fn validate(&self) -> Result<(), ValidationError> {
        check_name("sender", &self.sender)?;
        self.body.validate()
    }
}

/// Nanoseconds since the Unix epoch from the system clock (0 if the clock is before 1970).
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}
