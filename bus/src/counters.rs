//! Per-key delivery and error counters, shared between subscription callbacks and the
//! status publisher.

use std::sync::atomic::{AtomicU64, Ordering};

use hri_protocol::{CodecError, KeyCounters};

/// Counters of one subscribed key.
#[derive(Debug, Default)]
pub struct KeyStats {
    delivered: AtomicU64,
    decode_errors: AtomicU64,
    invalid: AtomicU64,
    oversize: AtomicU64,
}

impl KeyStats {
    pub(crate) fn delivered(&self) {
        self.delivered.fetch_add(1, Ordering::Relaxed);
    }

    pub(crate) fn rejected(&self, e: &CodecError) {
        let c = match e {
            CodecError::TooLarge { .. } => &self.oversize,
            CodecError::Invalid { .. } => &self.invalid,
            _ => &self.decode_errors,
        };
        c.fetch_add(1, Ordering::Relaxed);
    }

    /// A snapshot under `key`.
    pub fn snapshot(&self, key: &str) -> KeyCounters {
        KeyCounters {
            key: key.to_owned(),
            delivered: self.delivered.load(Ordering::Relaxed),
            decode_errors: self.decode_errors.load(Ordering::Relaxed),
            invalid: self.invalid.load(Ordering::Relaxed),
            oversize: self.oversize.load(Ordering::Relaxed),
        }
    }
}
