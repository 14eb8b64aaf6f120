//! `hri bench tables`: the whole teach-and-fetch dialogue on N random tables in the simulator,
//! each as its own `hri demo` process (a crash or a hang costs one table, not the run), with a
//! CSV row per table and a summary of the success rate and every failure's cause.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use hri_sim::{Entry, Outcome};
use hri_sim::tables::{dialogue_metrics, failure_cause, random_table, table_seed, DialogueMetrics};
use serde::{Deserialize, Serialize};

use crate::output::{csv_field, write_atomic};
use crate::scoring::{ratio, Score};

/// Options of `hri bench tables`.
#[derive(Debug, clap::Args)]
pub struct TablesArgs {
    /// Number of random tables.
    #[arg(long, default_value_t = 30)]
    pub n: usize,
    /// Seed of the run: table i uses `hri_sim::tables::table_seed(seed, i)`.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// First table index (to resume or rerun part of a run).
    #[arg(long, default_value_t = 0)]
    pub from: usize,
    /// Output folder: tables.csv, summary.json, summary.md and one folder per table (its
    /// scenario.toml, the demo's report.json, frames and log).
    #[arg(long, default_value = "bench-tables")]
    pub out: PathBuf,
    /// Give up on one table after this many seconds.
    #[arg(long, default_value_t = 300)]
    pub timeout_s: u64,
}

/// `hri bench ...`.
#[derive(Debug, clap::Subcommand)]
pub enum BenchCmd {
    /// Teach-and-fetch on N random tables (3-6 base objects, one novel object of any novel
    /// class, random free spots and yaws, random appearance): success rate and failure causes.
    Tables(TablesArgs),
    /// The commands spoken by voices the tests do not use, at several rates and noise levels,
    /// recognised as the speech actor does: intent accuracy and confident wrong intents.
    Speech(crate::bench_speech::SpeechArgs),
    /// One learner serving N robots with shared classes: how long a lesson and a forget take
    /// to reach every robot, and the bytes each change and the republication cost.
    Fleet(crate::bench_fleet::FleetArgs),
}

/// The part of the demo's report.json the bench reads.
#[derive(Debug, Deserialize)]
struct DemoReport {
    passed: bool,
    outcome: Outcome,
    transcript: Vec<Entry>,
    /// Absent in reports of older builds.
    #[serde(default)]
    final_frame: Option<Result<FinalScore, String>>,
}

/// The part of the demo's final-frame judgement the bench reads.
#[derive(Debug, Deserialize)]
struct FinalScore {
    score: Score,
}

/// One CSV row.
#[derive(Debug, Clone, Serialize)]
struct Row {
    table: usize,
    seed: u64,
    novel: String,
    novel_x: f64,
    novel_y: f64,
    base_objects: String,
    passed: bool,
    cause: String,
    time_to_learn_s: Option<f64>,
    person_turns: usize,
    robot_lines: usize,
    moved: bool,
    partial_collection: bool,
    fetched_by_memory: bool,
    /// The demo's final frame (see `hri demo`'s report): objects in view, labelled boxes,
    /// correct ones, duplicates, wrong (a known object mislabelled, or a box on nothing).
    final_objects: Option<usize>,
    final_labelled: Option<usize>,
    final_correct: Option<usize>,
    final_duplicates: Option<usize>,
    final_wrong: Option<usize>,
    wall_s: f64,
}

/// What summary.json holds.
#[derive(Debug, Serialize)]
struct Summary {
    seed: u64,
    tables: usize,
    passed: usize,
    success_rate: f64,
    /// Passed tables whose fetch took the object where it was taught (the new class did not
    /// win on it from the fixed camera).
    passed_by_memory: usize,
    /// Failure cause (its first sentence) -> tables.
    causes: BTreeMap<String, usize>,
    time_to_learn_median_s: Option<f64>,
    time_to_learn_max_s: Option<f64>,
    person_turns_mean: f64,
    /// The final frames of all tables pooled: boxes judged as `hri eval table` does.
    final_frame: Score,
    final_precision: f64,
    final_recall: f64,
    final_duplicates_per_object: f64,
    /// Tables whose final frame has an object with two boxes.
    tables_with_duplicates: usize,
    /// Tables whose final frame could not be scored.
    final_unscored: usize,
    wall_s_total: f64,
    machine: String,
}

pub fn run(cmd: BenchCmd) -> Result<()> {
    match cmd {
        BenchCmd::Tables(args) => tables(&args),
        BenchCmd::Speech(args) => crate::bench_speech::run(&args),
        BenchCmd::Fleet(args) => crate::bench_fleet::run(&args),
    }
}

/// The median, the mean of the middle two for an even count; `None` for none.
pub(crate) fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) })
}

/// The first sentence of a cause, without numbers, so like failures count together.
fn cause_kind(cause: &str) -> String {
    let first = cause.split(['.', ':']).next().unwrap_or(cause);
    first.chars().filter(|c| !c.is_ascii_digit()).collect::<String>().trim().to_owned()
}

fn write_csv(path: &Path, rows: &[Row]) -> Result<()> {
    let mut t = String::from(
        "table,seed,novel,novel_x,novel_y,base_objects,passed,cause,time_to_learn_s,person_turns,robot_lines,moved,partial_collection,fetched_by_memory,final_objects,final_labelled,final_correct,final_duplicates,final_wrong,wall_s\n",
    );
    for r in rows {
        let ttl = r.time_to_learn_s.map(|v| format!("{v:.2}")).unwrap_or_default();
        let n = |v: Option<usize>| v.map(|v| v.to_string()).unwrap_or_default();
        let fin = [r.final_objects, r.final_labelled, r.final_correct, r.final_duplicates, r.final_wrong].map(n).join(",");
        t.push_str(&format!(
            "{},{},{},{:.3},{:.3},{},{},{},{ttl},{},{},{},{},{},{fin},{:.1}\n",
            r.table,
            r.seed,
            csv_field(&r.novel),
            r.novel_x,
            r.novel_y,
            csv_field(&r.base_objects),
            r.passed,
            csv_field(&r.cause),
            r.person_turns,
            r.robot_lines,
            r.moved,
            r.partial_collection,
            r.fetched_by_memory,
            r.wall_s
        ));
    }
    write_atomic(path, t.as_bytes())
}

/// Runs one table's dialogue as `hri demo` and reads its report.
fn run_table(exe: &Path, dir: &Path, bank: &Path, seed: u64, timeout_s: u64) -> Result<(Option<DemoReport>, f64)> {
    let started = Instant::now();
    let log = std::fs::File::create(dir.join("demo.log")).with_context(|| format!("creating {}/demo.log", dir.display()))?;
    let err = log.try_clone().context("log file")?;
    let mut child = Command::new(exe)
        .arg("demo")
        .arg("--scenario")
        .arg(dir.join("scenario.toml"))
        .args(["--seed", &seed.to_string(), "--timeout-s", &timeout_s.to_string()])
        .arg("--out")
        .arg(dir)
        .arg("--bank")
        .arg(bank)
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(err)
        .spawn()
        .context("starting hri demo")?;
    // The demo gives up by itself at its timeout; this is the guard for a hang after it.
    let hard = Duration::from_secs(timeout_s + 120);
    loop {
        if child.try_wait().context("waiting for hri demo")?.is_some() {
            break;
        }
        if started.elapsed() > hard {
            let _ = child.kill();
            let _ = child.wait();
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let wall = started.elapsed().as_secs_f64();
    let report = std::fs::read_to_string(dir.join("report.json")).ok().and_then(|t| serde_json::from_str::<DemoReport>(&t).ok());
    Ok((report, wall))
}

fn tables(args: &TablesArgs) -> Result<()> {
    if args.n == 0 {
        bail!("--n must be at least 1");
    }
    let exe = std::env::current_exe().context("locating the hri binary")?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let bank = args.out.join("bank");
    let bar = indicatif::ProgressBar::new(args.n as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} tables, {elapsed} (eta {eta}) {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut rows = Vec::new();
    let mut finals: Vec<Score> = Vec::new();
    let run_started = Instant::now();
    for i in args.from..args.from + args.n {
        let seed = table_seed(args.seed, i);
        let table = random_table(seed).with_context(|| format!("table {i} (seed {seed})"))?;
        table.scenario().with_context(|| format!("scenario of table {i}"))?;
        let dir = args.out.join(format!("table-{i:03}"));
        if dir.exists() {
            std::fs::remove_dir_all(&dir).with_context(|| format!("clearing {}", dir.display()))?;
        }
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        std::fs::write(dir.join("scenario.toml"), table.scenario_toml()).context("writing scenario.toml")?;
        bar.set_message(format!("table {i}: teaching the {}", table.novel));
        let (report, wall_s) = run_table(&exe, &dir, &bank, seed, args.timeout_s)?;
        let base: Vec<&str> = table.scene.objects.iter().map(|o| o.class.as_str()).filter(|c| *c != table.novel).collect();
        let fin: Option<Score> = report.as_ref().and_then(|r| r.final_frame.as_ref()).and_then(|f| f.as_ref().ok()).map(|f| f.score);
        let (passed, cause, m) = match &report {
            Some(r) => {
                let m = dialogue_metrics(&r.transcript, &table.novel);
                let cause = if r.passed { String::new() } else { failure_cause(&m, &r.outcome).unwrap_or_else(|| "did not pass".into()) };
                (r.passed, cause, m)
            }
            None => (false, "no report: the demo crashed or hung (see demo.log)".to_owned(), DialogueMetrics::default()),
        };
        let row = Row {
            table: i,
            seed,
            novel: table.novel.clone(),
            novel_x: table.novel_at[0],
            novel_y: table.novel_at[1],
            base_objects: base.join(";"),
            passed,
            cause: cause.clone(),
            time_to_learn_s: m.time_to_learn_s,
            person_turns: m.person_turns,
            robot_lines: m.robot_lines,
            moved: m.moved,
            partial_collection: m.partial_collection,
            fetched_by_memory: m.fetched_by_memory,
            final_objects: fin.map(|s| s.objects),
            final_labelled: fin.map(|s| s.labelled),
            final_correct: fin.map(|s| s.correct),
            final_duplicates: fin.map(|s| s.duplicates),
            final_wrong: fin.map(|s| s.mislabelled + s.on_nothing),
            wall_s,
        };
        bar.println(format!(
            "table {i:3} seed {seed}: {} {} at ({:.2}, {:.2}){}{}",
            if passed { "PASSED" } else { "FAILED" },
            table.novel,
            table.novel_at[0],
            table.novel_at[1],
            m.time_to_learn_s.map(|t| format!(", learned in {t:.1} s")).unwrap_or_default(),
            if passed { String::new() } else { format!(": {cause}") }
        ));
        rows.push(row);
        finals.extend(fin);
        write_csv(&args.out.join("tables.csv"), &rows)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let passed = rows.iter().filter(|r| r.passed).count();
    let mut causes = BTreeMap::new();
    for r in rows.iter().filter(|r| !r.passed) {
        *causes.entry(cause_kind(&r.cause)).or_insert(0) += 1;
    }
    let ttl: Vec<f64> = rows.iter().filter_map(|r| r.time_to_learn_s).collect();
    let mut pooled = Score::default();
    for s in &finals {
        pooled.add(s);
    }
    let summary = Summary {
        seed: args.seed,
        tables: rows.len(),
        passed,
        success_rate: passed as f64 / rows.len().max(1) as f64,
        passed_by_memory: rows.iter().filter(|r| r.passed && r.fetched_by_memory).count(),
        causes,
        time_to_learn_median_s: median(ttl.clone()),
        time_to_learn_max_s: ttl.iter().copied().reduce(f64::max),
        person_turns_mean: rows.iter().map(|r| r.person_turns as f64).sum::<f64>() / rows.len().max(1) as f64,
        final_frame: pooled,
        final_precision: pooled.precision(),
        final_recall: pooled.recall(),
        final_duplicates_per_object: ratio(pooled.duplicates, pooled.objects),
        tables_with_duplicates: finals.iter().filter(|s| s.duplicates > 0).count(),
        final_unscored: rows.len() - finals.len(),
        wall_s_total: run_started.elapsed().as_secs_f64(),
        machine: format!("{} cores", std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)),
    };
    write_atomic(&args.out.join("summary.json"), serde_json::to_string_pretty(&summary)?.as_bytes())?;
    let mut md = format!(
        "# hri bench tables --n {} --seed {} (from {})\n\n{} of {} tables passed ({:.0}%; {} of them fetched from where the object was taught). Time to learn: median {} s, max {} s. Person turns: {:.1} a table. Wall time {:.0} s.\n\n",
        args.n,
        args.seed,
        args.from,
        passed,
        rows.len(),
        100.0 * summary.success_rate,
        summary.passed_by_memory,
        summary.time_to_learn_median_s.map_or("-".into(), |v| format!("{v:.1}")),
        summary.time_to_learn_max_s.map_or("-".into(), |v| format!("{v:.1}")),
        summary.person_turns_mean,
        summary.wall_s_total
    );
    md.push_str(&format!(
        "Final frames (all tables pooled, IoU {}): precision {:.3}, recall {:.3}, duplicates {:.3} an object ({} tables with one), {} wrong labels, {} labelled boxes on nothing; {} tables unscored.\n\n",
        crate::scoring::MATCH_IOU,
        summary.final_precision,
        summary.final_recall,
        summary.final_duplicates_per_object,
        summary.tables_with_duplicates,
        pooled.mislabelled,
        pooled.on_nothing,
        summary.final_unscored
    ));
    if !summary.causes.is_empty() {
        md.push_str("| failure cause | tables |\n|---|---|\n");
        for (c, n) in &summary.causes {
            md.push_str(&format!("| {c} | {n} |\n"));
        }
    }
    write_atomic(&args.out.join("summary.md"), md.as_bytes())?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "{md}")?;
    writeln!(out, "CSV {}, summary {}", args.out.join("tables.csv").display(), args.out.join("summary.json").display())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn causes_group_without_numbers_and_medians_are_medians() {
        assert_eq!(cause_kind("My arm cannot do that: joint 6 = -1.74 rad. Ask me again"), "My arm cannot do that");
        assert_eq!(cause_kind("I cannot look around the cup from here: 3 views"), "I cannot look around the cup from here");
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(vec![]), None);
    }
}
