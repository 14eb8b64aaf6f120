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
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct RecordArgs {
    #[command(subcommand)]
    pub action: Option<RecordAction>,
    /// The MCAP file to write (replaced if it exists).
    #[arg(long, required = true)]
    pub out: Option<PathBuf>,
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

/// `hri record <action>`.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum RecordAction {
    /// Rebuild a valid MCAP file from every complete chunk of a recording cut short (kill -9,
    /// power loss); SIGINT and SIGTERM already close a recording properly.
    Recover {
        /// The recording cut short.
        input: PathBuf,
        /// The file to write (replaced if it exists; not the input).
        output: PathBuf,
    },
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

/// Records to `--out` until SIGINT (Ctrl-C), SIGTERM (`timeout`, systemd, supervisors) or
/// `--duration-s`, then closes the file (last chunk, summary, footer); returns the final counters.
pub async fn record(session: &zenoh::Session, robot: &RobotId, args: &RecordArgs) -> Result<RecordStats, RecordError> {
    let out = args.out.as_ref().ok_or_else(|| RecordError::Options("--out is required".into()))?;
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
    let recorder = Recorder::start(session, out, opts).await?;
    let mut stop = stop_signals()?;
    let bar = progress("{spinner} {elapsed} {msg}");
    let started = Instant::now();
    let mut tick = tokio::time::interval(Duration::from_millis(250));
    loop {
        tokio::select! {
            _ = tick.tick() => {
                let s = recorder.stats();
                bar.set_message(format!("{key_expr} -> {}: {} messages, {:.1} MiB, {} chunks, {} dropped",
                    out.display(), s.sink.messages, s.sink.bytes as f64 / 1048576.0, s.sink.chunks, s.dropped));
                if duration.is_some_and(|d| started.elapsed() >= d) { break; }
            }
            _ = stop.recv() => break,
        }
    }
    bar.finish_and_clear();
    recorder.stop().await
}

/// A receiver that yields once SIGINT, SIGTERM or SIGHUP arrives (Ctrl-C alone off Unix).
fn stop_signals() -> Result<tokio::sync::mpsc::Receiver<()>, RecordError> {
    let (tx, rx) = tokio::sync::mpsc::channel(1);
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        for kind in [SignalKind::interrupt(), SignalKind::terminate(), SignalKind::hangup()] {
            let mut s = signal(kind).map_err(|e| RecordError::Options(format!("cannot listen for signal {kind:?}: {e}")))?;
            let tx = tx.clone();
            tokio::spawn(async move {
                if s.recv().await.is_some() {
                    let _ = tx.send(()).await;
                }
            });
        }
    }
    #[cfg(not(unix))]
    tokio::spawn(async move {
        if tokio::signal::ctrl_c().await.is_ok() {
            let _ = tx.send(()).await;
        }
    });
    Ok(rx)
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
