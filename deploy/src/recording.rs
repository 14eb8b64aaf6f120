//! `hri record` and `hri replay`: open the tools' session and run hri-record's commands.

use anyhow::{Context, Result};
use hri_protocol::RobotId;
use hri_record::cli::{RecordAction, RecordArgs, ReplayArgs};
use hri_record::SinkOptions;

/// Records the robot's keys (or `--keys`) to an MCAP file until SIGINT, SIGTERM or
/// `--duration-s`; or, with `recover`, rebuilds a recording cut short.
pub async fn record(cfg: zenoh::Config, robot: RobotId, args: RecordArgs) -> Result<()> {
    if let Some(RecordAction::Recover { input, output }) = &args.action {
        let r = hri_record::recover(input, output, SinkOptions::default()).with_context(|| format!("recovering {} into {}", input.display(), output.display()))?;
        match &r.truncated {
            Some(why) => println!("recovered {} messages from {} into {}; the input ended early: {why}", r.messages, input.display(), output.display()),
            None => println!("{} was whole: copied its {} messages into {}", input.display(), r.messages, output.display()),
        }
        return Ok(());
    }
    let out = args.out.clone().context("--out is required")?;
    let session = zenoh::open(cfg).await.map_err(|e| anyhow::anyhow!("cannot open a Zenoh session: {e}"))?;
    let stats = hri_record::cli::record(&session, &robot, &args).await.with_context(|| format!("recording to {}", out.display()))?;
    let size = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0);
    println!(
        "recorded {} messages ({:.1} MiB of envelopes, {:.1} MiB on disk, {} chunks) to {}; {} dropped, {} without a readable header",
        stats.sink.messages,
        stats.sink.bytes as f64 / 1048576.0,
        size as f64 / 1048576.0,
        stats.sink.chunks,
        out.display(),
        stats.dropped,
        stats.sink.unstamped
    );
    let _ = session.close().await;
    Ok(())
}

/// Republishes a recording with its original timing (or `--rate`, `--fast`).
pub async fn replay(cfg: zenoh::Config, args: ReplayArgs) -> Result<()> {
    let session = zenoh::open(cfg).await.map_err(|e| anyhow::anyhow!("cannot open a Zenoh session: {e}"))?;
    let stats = hri_record::cli::replay_file(&session, &args).await.with_context(|| format!("replaying {}", args.file.display()))?;
    println!(
        "replayed {} messages ({:.1} s of recording, {} left out by --keys) from {}",
        stats.published,
        stats.recorded_s,
        stats.skipped,
        args.file.display()
    );
    if let Some(why) = &stats.truncated {
        println!("the recording ends early (a crashed recorder?): {why}");
    }
    let _ = session.close().await;
    Ok(())
}
