//! `hri topics` and `hri echo`.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::time::Duration;

use anyhow::{Context, Result};
use hri_bus::{config, Bus};
use hri_protocol::any::abbreviate;
use hri_protocol::keys::kind_of_key;
use hri_protocol::{codec, ActorStatus, RobotId};
use tokio::sync::mpsc;

/// `deploy/zenoh/tool.json5`, the default for tools.
const TOOL_CONFIG: &str = include_str!("../zenoh/tool.json5");

/// The tools' Zenoh config: `path` if given, else a client of the local `hri run`.
pub fn tool_config(path: Option<&Path>) -> Result<zenoh::Config> {
    match path {
        Some(p) => Ok(config::from_file(p)?),
        None => zenoh::Config::from_json5(TOOL_CONFIG).map_err(|e| anyhow::anyhow!("built-in tool config: {e}")),
    }
}

async fn open(cfg: zenoh::Config, robot: RobotId) -> Result<Bus> {
    Bus::open(cfg, robot).await.context("cannot open a Zenoh session (is `hri run` or `hri demo` running?)")
}

/// Prints live actors and the counters from their status keys.
pub async fn topics(cfg: zenoh::Config, robot: RobotId, wait_ms: u64) -> Result<()> {
    let bus = open(cfg, robot.clone()).await?;
    let (tx, mut rx) = mpsc::unbounded_channel::<ActorStatus>();
    let key = format!("hri/{robot}/*/status");
    let _sub = bus
        .session()
        .declare_subscriber(key)
        .callback(move |s: zenoh::sample::Sample| {
            if let Ok(env) = codec::decode::<ActorStatus>(&s.payload().to_bytes()) {
                let _ = tx.send(env.body);
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("subscribe: {e}"))?;
    let live = bus.live_actors().await?;
    let mut latest: BTreeMap<String, ActorStatus> = BTreeMap::new();
    let deadline = tokio::time::sleep(Duration::from_millis(wait_ms));
    tokio::pin!(deadline);
    loop {
        tokio::select! {
            _ = &mut deadline => break,
            Some(s) = rx.recv() => { latest.insert(s.actor.clone(), s); }
        }
    }
    let mut out = std::io::stdout().lock();
    if live.is_empty() && latest.is_empty() {
        writeln!(out, "no live actors for robot {robot} (is `hri run` running, and is --zenoh right?)")?;
        return Ok(());
    }
    writeln!(out, "{:<14} {:<6} {:>8} {:<40} {:>10} {:>7} {:>7} {:>8}", "actor", "alive", "restarts", "key", "delivered", "decode", "invalid", "oversize")?;
    let mut names: Vec<&String> = live.iter().chain(latest.keys()).collect();
    names.sort();
    names.dedup();
    for name in names {
        let alive = if live.contains(name) { "yes" } else { "no" };
        match latest.get(name) {
            Some(s) if !s.counters.is_empty() => {
                for c in &s.counters {
                    writeln!(out, "{:<14} {:<6} {:>8} {:<40} {:>10} {:>7} {:>7} {:>8}", name, alive, s.restarts, c.key, c.delivered, c.decode_errors, c.invalid, c.oversize)?;
                }
            }
            Some(s) => writeln!(out, "{:<14} {:<6} {:>8} {:<40}", name, alive, s.restarts, "-")?,
            None => writeln!(out, "{:<14} {:<6} {:>8} {:<40}", name, alive, "?", "(no status received)")?,
        }
    }
    Ok(())
}

/// Prints each message on `key_expr` as one JSON line; undecodable ones as an error line.
/// Samples `hri echo` holds while its output is slow (a pipe nobody reads, a stopped
/// terminal); later ones are dropped and counted instead of growing without bound.
pub const ECHO_QUEUE: usize = 1024;

/// Queues one sample for printing, or counts it dropped when `ECHO_QUEUE` are waiting.
fn enqueue<T>(tx: &mpsc::Sender<T>, item: T, dropped: &std::sync::atomic::AtomicU64) {
    if tx.try_send(item).is_err() {
        dropped.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    }
}

pub async fn echo(cfg: zenoh::Config, key_expr: &str, count: Option<u64>, full: bool) -> Result<()> {
    use std::sync::atomic::{AtomicU64, Ordering};
    let robot = hri_protocol::keys::split(key_expr).and_then(|(r, _, _)| RobotId::new(r).ok());
    let bus = open(cfg, robot.unwrap_or(RobotId::new("any")?)).await?;
    let (tx, mut rx) = mpsc::channel::<(String, Vec<u8>)>(ECHO_QUEUE);
    let dropped = std::sync::Arc::new(AtomicU64::new(0));
    let d2 = dropped.clone();
    let _sub = bus
        .session()
        .declare_subscriber(key_expr.to_owned())
        .callback(move |s: zenoh::sample::Sample| {
            enqueue(&tx, (s.key_expr().as_str().to_owned(), s.payload().to_bytes().into_owned()), &d2);
        })
        .await
        .map_err(|e| anyhow::anyhow!("subscribe to {key_expr}: {e}"))?;
    let mut seen = 0u64;
    let mut reported = 0u64;
    loop {
        let (key, bytes) = tokio::select! {
            m = rx.recv() => match m { Some(m) => m, None => break },
            _ = tokio::signal::ctrl_c() => break,
        };
        let now = dropped.load(Ordering::Relaxed);
        if now > reported {
            eprintln!("{}", serde_json::json!({ "dropped": now - reported, "dropped_total": now, "why": "output slower than the messages" }));
            reported = now;
        }
        println!("{}", echo_line(&key, &bytes, full));
        seen += 1;
        if count.is_some_and(|n| seen >= n) {
            break;
        }
    }
    let total = dropped.load(Ordering::Relaxed);
    if total > 0 {
        eprintln!("{}", serde_json::json!({ "dropped_total": total }));
    }
    Ok(())
}

/// The JSON line `hri echo` prints for one sample.
pub fn echo_line(key: &str, bytes: &[u8], full: bool) -> serde_json::Value {
    let Some(kind) = kind_of_key(key) else {
        return serde_json::json!({ "key": key, "type": null, "bytes": bytes.len() });
    };
    match kind.decode_json(bytes) {
        Ok(mut env) => {
            if !full {
                abbreviate(&mut env, 32);
            }
            serde_json::json!({ "key": key, "type": kind.name(), "envelope": env })
        }
        Err(e) => serde_json::json!({ "key": key, "type": kind.name(), "error": e.to_string(), "bytes": bytes.len() }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hri_protocol::{encode, Envelope, Message, Say};

    #[test]
    fn a_full_echo_queue_drops_and_counts_instead_of_growing() {
        let (tx, mut rx) = mpsc::channel::<u32>(2);
        let dropped = std::sync::atomic::AtomicU64::new(0);
        for i in 0..5 {
            enqueue(&tx, i, &dropped);
        }
        assert_eq!(dropped.load(std::sync::atomic::Ordering::Relaxed), 3);
        assert_eq!((rx.try_recv().ok(), rx.try_recv().ok(), rx.try_recv().ok()), (Some(0), Some(1), None));
    }

    #[test]
    fn echo_decodes_known_keys_and_reports_garbage() {
        let bytes = encode(&Envelope::new("tts", 1, 2, Say { id: 3, text: "hello".into(), interrupt: false })).expect("encode");
        let line = echo_line("hri/wam1/tts/say", &bytes, false);
        assert_eq!(line["type"], Say::NAME);
        assert_eq!(line["envelope"]["body"]["text"], "hello");
        let bad = echo_line("hri/wam1/tts/say", b"junk", false);
        assert!(bad["error"].as_str().is_some_and(|e| e.contains("version 106")), "{bad}");
        let truncated = echo_line("hri/wam1/tts/say", &bytes[..bytes.len() - 1], false);
        assert!(truncated["error"].as_str().is_some_and(|e| e.contains("malformed")), "{truncated}");
        let unknown = echo_line("hri/wam1/x/y", b"abc", false);
        assert_eq!(unknown["bytes"], 3);
    }
}
