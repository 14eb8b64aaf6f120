//! `hri record` and `hri replay`: options, and the loops that run them on an open session
//! with a progress line.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use hri_protocol::{keys, RobotId};
use indicatif::{ProgressBar, ProgressStyle};

use crate::file::SinkOptions;
use crate::record::{RecordStats, Recorder, RecorderOptions};
use crate::replay::{replay, KeyFilter, Pace, ReplayOptions, ReplayStats};
use crate::RecordError;

/// Options of `hri record`.
#[derive(Debug, Clone, clap::Args)]
pub struct RecordArgs {
    /// The MCAP file to write (replaced if it exists).
    #[arg(long)]
    pub out: PathBuf,
    /// Key expression to record; default every key of the robot (`hri/<robot>/**`).
    #[arg(long)]
    pub keys: Option<String>,
    /// Stop after this many seconds (default: at Ctrl-C).
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Close a chunk once it holds this many MiB of messages.
    #[arg(long, default_value_t = 4)]
    pub chunk_mib: u64,
    /// ... or once it is this old: a crash loses at most this much, ms.
    #[arg(long, default_value_t = 1000)]
    pub flush_ms: u64,
    /// Most MiB queued for the writer; beyond it messages are dropped and counted.
    #[arg(long, default_value_t = 256)]
    pub queue_mib: u64,
    /// Write chunks uncompressed (default zstd level 1).
    #[arg(long)]
    pub no_compress: bool,
}

/// Options of `hri replay`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// The MCAP file written by `hri record`.
    pub file: PathBuf,
    /// Replay only the keys this key expression includes, e.g. `hri/wam1/*/frame`; repeat
    /// for several.
    #[arg(long)]
    pub keys: Vec<String>,
    /// Speed relative to the recording (2: twice as fast).
    #[arg(long, default_value_t = 1.0, conflicts_with = "fast")]
    pub rate: f64,
    /// As fast as possible (publishers block instead of dropping).
    #[arg(long)]
    pub fast: bool,
    /// Wait this long after connecting before the first message, so peers see the publishers, ms.
    #[arg(long, default_value_t = 500)]
    pub start_delay_ms: u64,
}

fn progress(template: &str) -> ProgressBar {
    let bar = ProgressBar::new_spinner();
    if let Ok(style) = ProgressStyle::with_template(template) {
        bar.set_style(style);
    }
    bar.enable_steady_tick(Duration::from_millis(250));
    bar
}

/// Records until Ctrl-C or `--duration-s`; returns the final counters.
pub async fn record(session: &zenoh::Session, robot: &RobotId, args: &RecordArgs) -> Result<RecordStats, RecordError> {
    if args.chunk_mib == 0 || args.queue_mib == 0 || args.flush_ms == 0 {
        return Err(RecordError::Options("--chunk-mib, --queue-mib and --flush-ms must be positive".into()));
    }
    let duration = match args.duration_s {
        Some(s) if s.is_finite() && s > 0.0 => Some(Duration::from_secs_f64(s)),
        Some(s) => return Err(RecordError::Options(format!("--duration-s {s} must be positive"))),
        None => None,
    };
    let key_expr = args.keys.clone().unwrap_or_else(|| keys::all(robot));
    let opts = RecorderOptions {
        key_expr: key_expr.clone(),
        queue_bytes: args.queue_mib << 20,
        sink: SinkOptions { chunk_bytes: args.chunk_mib << 20, flush_interval: Duration::from_millis(args.flush_ms), compress: !args.no_compress },
    };
    let recorder = Recorder::start(session, &args.out, opts).await?;
    let bar = progress("{spinner} {elapsed} {msg}");
    let started = Instant::now();
    let mut tick = tokio::time::interval(Duration::from_millis(250));
    loop {
        tokio::select! {
            _ = tick.tick() => {
                let s = recorder.stats();
                bar.set_message(format!("{key_expr} -> {}: {} messages, {:.1} MiB, {} chunks, {} dropped",
                    args.out.display(), s.sink.messages, s.sink.bytes as f64 / 1048576.0, s.sink.chunks, s.dropped));
                if duration.is_some_and(|d| started.elapsed() >= d) { break; }
            }
            _ = tokio::signal::ctrl_c() => break,
        }
    }
    bar.finish_and_clear();
    recorder.stop().await
}

/// Replays a recording; returns what was published.
pub async fn replay_file(session: &zenoh::Session, args: &ReplayArgs) -> Result<ReplayStats, RecordError> {
    let pace = if args.fast { Pace::Fast } else { Pace::original(args.rate)? };
    let opts = ReplayOptions { keys: KeyFilter::new(&args.keys)?, pace };
    tokio::time::sleep(Duration::from_millis(args.start_delay_ms)).await;
    let bar = progress("{spinner} {elapsed} {msg}");
    let file = args.file.display().to_string();
    let run = replay(session, &args.file, &opts, |m, s| {
        if s.published % 16 == 1 {
            bar.set_message(format!("{file}: {} messages, {:.1} s of the recording, last {}", s.published, s.recorded_s, m.key));
        }
    });
    let stats = tokio::select! {
        r = run => r?,
        _ = tokio::signal::ctrl_c() => return Err(RecordError::Options("interrupted".into())),
    };
    bar.finish_and_clear();
    Ok(stats)
}
