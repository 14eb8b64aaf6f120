//! Replay: republishes the messages of a recording, bytes untouched, in file order, each at
//! its original offset from the first (scaled by a rate) or as fast as the bus takes them.

use std::collections::HashMap;
use std::path::Path;
use std::time::Duration;

use tokio::sync::mpsc;
use zenoh::key_expr::{keyexpr, KeyExpr};
use zenoh::qos::{CongestionControl, Priority};

use crate::file::{RecordedMessage, RecordingReader};
use crate::RecordError;

/// How fast to replay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pace {
    /// The recorded timing, `rate` times faster (1.0: real time).
    Original { rate: f64 },
    /// No waiting; publishers block rather than drop.
    Fast,
}

impl Pace {
    /// Checks the rate is finite and positive.
    pub fn original(rate: f64) -> Result<Pace, RecordError> {
        if rate.is_finite() && rate > 0.0 {
            Ok(Pace::Original { rate })
        } else {
            Err(RecordError::Options(format!("rate {rate} must be a positive number")))
        }
    }

    /// When the message stamped `log_ns` is due, counted from the start of the replay whose
    /// first message was stamped `first_ns`. Messages stamped earlier than the first are due
    /// at once (their order in the file is kept).
    pub fn due(self, first_ns: u64, log_ns: u64) -> Duration {
        match self {
            Pace::Fast => Duration::ZERO,
            Pace::Original { rate } => Duration::from_secs_f64(log_ns.saturating_sub(first_ns) as f64 / 1e9 / rate),
        }
    }
}

/// Which keys of a recording to replay: those any of its key expressions includes (every key
/// when it has none).
#[derive(Debug, Clone, Default)]
pub struct KeyFilter(Vec<KeyExpr<'static>>);

impl KeyFilter {
    pub fn new<S: AsRef<str>>(exprs: &[S]) -> Result<KeyFilter, RecordError> {
        exprs
            .iter()
            .map(|e| {
                let e = e.as_ref();
                KeyExpr::try_from(e.to_owned()).map_err(|err| RecordError::KeyExpr { expr: e.to_owned(), reason: err.to_string() })
            })
            .collect::<Result<Vec<_>, _>>()
            .map(KeyFilter)
    }

    /// Whether `key` is replayed; a key that is no valid key expression never is.
    pub fn matches(&self, key: &str) -> bool {
        match keyexpr::new(key) {
            Ok(k) => self.0.is_empty() || self.0.iter().any(|f| f.includes(k)),
            Err(_) => false,
        }
    }
}

/// What to replay and how fast.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    pub keys: KeyFilter,
    pub pace: Pace,
}

/// What a replay did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayStats {
    pub published: u64,
    /// Messages the key filter left out.
    pub skipped: u64,
    /// Recorded time from the first to the last published message, seconds.
    pub recorded_s: f64,
    /// Why the file ended early (a crashed recording), if it did.
    pub truncated: Option<String>,
}

/// Replays `path` onto `session`; `on_message` sees each message after it is published.
pub async fn replay(
    session: &zenoh::Session,
    path: &Path,
    opts: &ReplayOptions,
    mut on_message: impl FnMut(&RecordedMessage, &ReplayStats),
) -> Result<ReplayStats, RecordError> {
    let reader = RecordingReader::open(path)?;
    // The file is read (and decompressed) on its own thread, a few messages ahead.
    let (tx, mut rx) = mpsc::channel::<RecordedMessage>(8);
    let keys = opts.keys.clone();
    let reading = tokio::task::spawn_blocking(move || {
        let mut reader = reader;
        let mut skipped = 0u64;
        for m in reader.by_ref() {
            if !keys.matches(&m.key) {
                skipped += 1;
                continue;
            }
            if tx.blocking_send(m).is_err() {
                break;
            }
        }
        (skipped, reader.truncated().map(str::to_owned))
    });

    let mut publishers: HashMap<String, zenoh::pubsub::Publisher<'static>> = HashMap::new();
    let mut stats = ReplayStats::default();
    let mut first: Option<(u64, tokio::time::Instant)> = None;
    while let Some(m) = rx.recv().await {
        let (first_ns, start) = *first.get_or_insert((m.log_time_ns, tokio::time::Instant::now()));
        tokio::time::sleep_until(start + opts.pace.due(first_ns, m.log_time_ns)).await;
        if !publishers.contains_key(&m.key) {
            let p = session
                .declare_publisher(m.key.clone())
                .congestion_control(CongestionControl::Block)
                .priority(Priority::Data)
                .await
                .map_err(RecordError::zenoh)?;
            publishers.insert(m.key.clone(), p);
        }
        if let Some(p) = publishers.get(&m.key) {
            p.put(m.data.clone()).await.map_err(RecordError::zenoh)?;
        }
        stats.published += 1;
        stats.recorded_s = m.log_time_ns.saturating_sub(first_ns) as f64 / 1e9;
        on_message(&m, &stats);
    }
    let (skipped, truncated) = reading.await.map_err(|e| RecordError::Writer(e.to_string()))?;
    stats.skipped = skipped;
    stats.truncated = truncated;
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn due_times_follow_the_recording_scaled_by_the_rate() {
        let p = Pace::original(2.0).expect("rate");
        assert_eq!(p.due(1_000, 1_000), Duration::ZERO);
        assert_eq!(p.due(1_000, 2_000_001_000), Duration::from_secs(1));
        assert_eq!(p.due(5_000, 1_000), Duration::ZERO, "earlier stamps are due at once");
        assert_eq!(Pace::Fast.due(0, u64::MAX), Duration::ZERO);
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(Pace::original(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_key_filter_includes_what_its_expression_covers() {
        let all = KeyFilter::new::<&str>(&[]).expect("none");
        assert!(all.matches("hri/wam1/tts/say"));
        let cams = KeyFilter::new(&["hri/wam1/*/frame", "hri/wam1/wam/event"]).expect("expr");
        assert!(cams.matches("hri/wam1/wam/event"));
        assert!(cams.matches("hri/wam1/kinect/frame"));
        assert!(!cams.matches("hri/wam1/tts/say"));
        assert!(!cams.matches("hri/wam2/kinect/frame"));
        assert!(!all.matches("bad//key"));
        assert!(matches!(KeyFilter::new(&["a//b"]), Err(RecordError::KeyExpr { .. })));
    }
}
