//! `hri bench fleet`: one learner serving N robots with shared classes over loopback Zenoh
//! (the learner in this process, a second session reading every robot's keys); how long a
//! lesson and a forget take to reach every robot's model key, and the bytes that costs.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use hri_bus::{config as buscfg, Bus};
use hri_learner::actor::{LearnerActor, LearnerArgs};
use hri_protocol::{keys, ClassesCommand, ClassesReply, ClassesRequest, ImageCrop, LearnPhase, RobotId, TeachReply, TeachRequest};
use ractor::Actor;
use serde::Serialize;

use crate::output::write_atomic;

#[derive(Debug, clap::Args)]
pub struct FleetArgs {
    /// Fleet sizes to measure (robot ids served by the one learner), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "2,10,50")]
    pub robots: Vec<usize>,
    /// Lessons per fleet size, each taught to a different robot and then forgotten on another.
    #[arg(long, default_value_t = 3)]
    pub lessons: usize,
    #[arg(long, default_value = "results/bench-fleet")]
    pub out: PathBuf,
}

/// One lesson or forget, as every robot received it.
#[derive(Debug, Clone, Serialize)]
struct Row {
    robots: usize,
    event: String,
    version: u64,
    /// Encoded size of the model update (one robot's copy).
    update_bytes: usize,
    /// What the times count from: a lesson's first robot copy (the update goes out before the
    /// learner says "done"), or the moment a forget was asked.
    from: &'static str,
    /// To the first, median and last robot's copy of the new version.
    first_ms: f64,
    median_ms: f64,
    last_ms: f64,
}

/// Received model updates: (robot index, version, when).
type Seen = Arc<Mutex<Vec<(usize, u64, Instant)>>>;

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Waits until every robot has a copy of `version` or later, received after `t0`; when each
/// first arrived, earliest first.
async fn arrivals(s: &Seen, n: usize, version: u64, t0: Instant, timeout: Duration) -> Result<Vec<Instant>> {
    let deadline = Instant::now() + timeout;
    loop {
        let mut first: Vec<Option<Instant>> = vec![None; n];
        for &(i, v, t) in lock(s).iter() {
            if v >= version && t >= t0 && first[i].is_none_or(|f| t < f) {
                first[i] = Some(t);
            }
        }
        if first.iter().all(Option::is_some) {
            let mut at: Vec<Instant> = first.into_iter().flatten().collect();
            at.sort();
            return Ok(at);
        }
        if Instant::now() > deadline {
            let missing = first.iter().filter(|f| f.is_none()).count();
            bail!("{missing} of {n} robots never received version {version} within {timeout:?}");
        }
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
}

/// Eight crops of a square of a colour of its own for lesson `k`.
fn crops(k: usize) -> Vec<ImageCrop> {
    hri_learner::crops::square_lesson([(40 + 70 * k % 200) as u8, (200 - 50 * k % 180) as u8, (90 + 30 * k % 160) as u8], 8)
}

fn row(robots: usize, event: String, version: u64, update_bytes: usize, from: &'static str, t0: Instant, at: &[Instant]) -> Row {
    let ms = |t: Instant| t.duration_since(t0).as_secs_f64() * 1e3;
    Row { robots, event, version, update_bytes, from, first_ms: ms(at[0]), median_ms: ms(at[at.len() / 2]), last_ms: ms(at[at.len() - 1]) }
}

async fn one_fleet(n: usize, lessons: usize, data: &Path) -> Result<Vec<Row>> {
    let _ = std::fs::remove_dir_all(data);
    // The demo's negative bank (rendered once into data/, then reused).
    let bank = crate::roles::negative_bank_dataset(Path::new("data"), 0)?;
    let mut cfg = hri_learner::config::LearnerConfig { data_dir: data.to_path_buf(), base_dataset: Some(bank), threads: 1, ..Default::default() };
    cfg.checkpoint = crate::home::find(&cfg.checkpoint, "the learner's checkpoint").map_err(anyhow::Error::msg)?;
    let ids: Vec<RobotId> = (0..n).map(|i| RobotId::new(&format!("f{i}"))).collect::<Result<_, _>>()?;
    let port = buscfg::free_tcp_port()?;
    let bus = Bus::open(buscfg::loopback_peer(Some(port), &[])?, ids[0].clone()).await?;
    let fleet: Vec<Bus> = ids[1..].iter().map(|r| bus.for_robot(r.clone())).collect();
    let obs = Bus::open(buscfg::loopback_peer(None, &[port])?, ids[0].clone()).await?;
    let views: Vec<Bus> = ids.iter().map(|r| obs.for_robot(r.clone())).collect();
    let nodes: Vec<hri_bus::Node> = views.iter().map(|b| b.node("bench")).collect::<Result<_, _>>()?;
    let s: Seen = Arc::default();
    let bytes = Arc::new(Mutex::new(0usize));
    let mut subs = Vec::new();
    for (i, node) in nodes.iter().enumerate() {
        let (s2, b2) = (s.clone(), bytes.clone());
        subs.push(
            node.subscribe_with(&keys::model_update(&ids[i]), move |e| {
                if i == 0 {
                    let size = hri_protocol::encode_parts("learner", 0, 0, &e.body).map_or(0, |b| b.len());
                    *lock(&b2) = size;
                }
                lock(&s2).push((i, e.body.version, Instant::now()));
                true
            })
            .await?,
        );
    }
    // Each lesson's end: its label and version, or why it failed.
    let done: Arc<Mutex<Vec<(String, Result<u64, String>)>>> = Arc::default();
    for (i, node) in nodes.iter().enumerate() {
        let d2 = done.clone();
        subs.push(
            node.subscribe_with(&keys::learner_status(&ids[i]), move |e| {
                let end = match e.body.phase {
                    LearnPhase::Done { model_version } => Ok(model_version),
                    LearnPhase::Failed { reason } => Err(reason),
                    _ => return true,
                };
                lock(&d2).push((e.body.label, end));
                true
            })
            .await?,
        );
    }
    let t_start = Instant::now();
    let (actor, handle) = Actor::spawn(None, LearnerActor, LearnerArgs { bus: bus.clone(), fleet, cfg }).await.context("starting the learner")?;
    arrivals(&s, n, 1, t_start, Duration::from_secs(300)).await.context("the first model on every robot")?;
    let mut rows = Vec::new();
    for k in 0..lessons {
        let (teacher, forgetter) = (k % n, (k + 1) % n);
        let label = format!("widget {k}");
        let req = TeachRequest { request_id: k as u64 + 1, label: label.clone(), correction_of: None, crops: crops(k), scene: None, scene_proposals: Vec::new(), words: String::new() };
        nodes[teacher].wait_for_service(&keys::teach(&ids[teacher]), Duration::from_secs(60)).await?;
        match nodes[teacher].query(&keys::teach(&ids[teacher]), &req, Duration::from_secs(30)).await?.body {
            TeachReply::Accepted { .. } => {}
            other => bail!("teach refused: {other:?}"),
        }
        let t_asked = Instant::now();
        let deadline = t_asked + Duration::from_secs(300);
        let version = loop {
            match lock(&done).iter().find(|d| d.0 == label) {
                Some((_, Ok(v))) => break *v,
                Some((_, Err(reason))) => bail!("{label} failed: {reason}"),
                None => {}
            }
            if Instant::now() > deadline {
                bail!("{label} was not learned within 300 s");
            }
            tokio::time::sleep(Duration::from_millis(2)).await;
        };
        let at = arrivals(&s, n, version, t_asked, Duration::from_secs(60)).await?;
        let size = *lock(&bytes);
        rows.push(row(n, format!("taught on f{teacher}"), version, size, "first copy", at[0], &at));
        let forget = ClassesRequest { request_id: 100 + k as u64, command: ClassesCommand::Forget { label: label.clone() } };
        let t0 = Instant::now();
        let version = match nodes[forgetter].query(&keys::classes(&ids[forgetter]), &forget, Duration::from_secs(30)).await?.body {
            ClassesReply::Changed { version, .. } => version,
            other => bail!("forget refused: {other:?}"),
        };
        let at = arrivals(&s, n, version, t0, Duration::from_secs(60)).await?;
        let size = *lock(&bytes);
        rows.push(row(n, format!("forgotten on f{forgetter}"), version, size, "forget asked", t0, &at));
        eprintln!("fleet of {n}: lesson {} of {lessons} reached every robot", k + 1);
    }
    actor.stop(None);
    let _ = handle.await;
    drop(subs);
    let _ = obs.close().await;
    let _ = bus.close().await;
    Ok(rows)
}

pub fn run(args: &FleetArgs) -> Result<()> {
    if args.robots.iter().any(|&n| n == 0) || args.lessons == 0 {
        bail!("--robots needs fleet sizes of at least 1 and --lessons at least 1");
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().context("tokio runtime")?;
    let mut rows = Vec::new();
    for &n in &args.robots {
        let data = args.out.join(format!("learner-{n}"));
        rows.extend(rt.block_on(one_fleet(n, args.lessons, &data)).with_context(|| format!("fleet of {n} robots"))?);
        let _ = std::fs::remove_dir_all(&data);
    }
    let mut csv = String::from("robots,event,version,update_bytes,from,first_ms,median_ms,last_ms\n");
    let mut md = String::from(
        "| robots | event | update (bytes) | from | first robot (ms) | median (ms) | last robot (ms) | bytes out per change | republication (bytes/s) |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in &rows {
        csv += &format!("{},{},{},{},{},{:.1},{:.1},{:.1}\n", r.robots, r.event, r.version, r.update_bytes, r.from, r.first_ms, r.median_ms, r.last_ms);
        let out = r.robots * r.update_bytes;
        let republish = out as f64 / hri_learner::config::LearnerConfig::default().republish_s as f64;
        md += &format!(
            "| {} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {out} | {republish:.0} |\n",
            r.robots, r.event, r.update_bytes, r.from, r.first_ms, r.median_ms, r.last_ms
        );
    }
    let machine = format!("{} cores", std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    md += &format!("\nOne learner and one reading session in this process, loopback TCP, {machine}.\n");
    write_atomic(&args.out.join("fleet.csv"), csv.as_bytes())?;
    write_atomic(&args.out.join("summary.md"), md.as_bytes())?;
    write_atomic(&args.out.join("summary.json"), serde_json::to_string_pretty(&rows)?.as_bytes())?;
    print!("{md}");
    println!("wrote {}", args.out.display());
    Ok(())
}
