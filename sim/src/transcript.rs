//! What a scripted dialogue produced: the transcript lines and how the script ended. Written by
//! the person actor, read by the demo's report and the random-table benchmark.

use serde::{Deserialize, Serialize};

/// Who a transcript line is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Who {
    Person,
    Robot,
    /// A gesture of the person.
    Gesture,
    /// The script: steps passed, failed, notes.
    Script,
}

/// One line of the transcript.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// Seconds since the person actor first started.
    pub t_s: f64,
    pub who: Who,
    pub text: String,
}

/// How the script is going.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Outcome {
    NotStarted,
    /// Running step `step` (0-based).
    Running { step: usize },
    /// Every step done.
    Passed { elapsed_s: f64 },
    /// Step `step` (0-based) failed.
    Failed { step: usize, what: String, reason: String, elapsed_s: f64 },
}

impl Outcome {
    pub fn is_final(&self) -> bool {
        matches!(self, Outcome::Passed { .. } | Outcome::Failed { .. })
    }
}
