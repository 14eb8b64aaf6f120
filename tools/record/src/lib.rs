//! MCAP recording and replay of the hri bus: every message's envelope bytes, untouched, one
//! MCAP channel per key, stamped with the envelope's own timestamp; and their republication
//! with the original timing, so one actor can be re-run on a recorded session.
//!
//! [`file`] is the MCAP side (plain, synchronous, tested alone), [`record`] and [`replay`]
//! the Zenoh side, [`cli`] the `hri record` / `hri replay` commands.

pub mod cli;
pub mod error;
pub mod file;
pub mod record;
pub mod replay;

pub use error::RecordError;
pub use file::{read_all, recover, McapSink, ReadSummary, Recovered, RecordedMessage, RecordingReader, SinkOptions, SinkStats};
pub use record::{RecordStats, Recorder, RecorderOptions};
pub use replay::{replay, KeyFilter, Pace, ReplayOptions, ReplayStats};
