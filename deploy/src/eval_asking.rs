//! `hri eval asking`: which objects the idle robot would ask "What is this?" about. On N
//! random tables (3-6 base objects, K novel ones) the shipped detector labels the fixed
//! camera's view once; an object is asked about at threshold t when a box on it scores under
//! t (or only a depth segment covers it) and no box on it scores t or more. Reported per
//! threshold: novel objects asked about (the questions wanted), base objects asked about
//! (needless questions), weak boxes on nothing (questions about the table or the arm).

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use hri_detector::{DetectorConfig, Engine};
use hri_protocol::UNKNOWN_OBJECT;
use hri_sim::{catalog, Renderer};
use serde::Serialize;

use crate::eval_table::{kinect_view, random_table, truths};
use crate::scoring::{judge, ratio};

/// Options of `hri eval asking`.
#[derive(Debug, clap::Args)]
pub struct AskingEvalArgs {
    /// Number of random tables.
    #[arg(long, visible_alias = "tables", default_value_t = 50)]
    pub n: usize,
    /// Novel objects on each table.
    #[arg(long, visible_alias = "novel", default_value_t = 2)]
    pub k: usize,
    /// Seed of the run: table i uses `hri_sim::tables::table_seed(seed, i)`.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder: objects.csv (each object's best box), summary.json, summary.md.
    #[arg(long, default_value = "results/eval-asking")]
    pub out: PathBuf,
    /// The detector's score threshold (the demo's and the shipped roles').
    #[arg(long, default_value_t = crate::roles::SCORE_THRESHOLD)]
    pub score_threshold: f32,
}

/// Thresholds (`[actors.interaction.ask] max_score`) the summary compares.
const THRESHOLDS: &[f32] = &[0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99];

/// One object of one table: the best labelled box on it and whether a depth segment covers it.
#[derive(Debug, Clone)]
struct ObjectRow {
    table: usize,
    seed: u64,
    class: String,
    novel: bool,
    /// Label and score of the best labelled box on the object ("" and 0 when none).
    best_label: String,
    best_score: f32,
    unknown_segment: bool,
}

impl ObjectRow {
    /// Asked about at threshold `t`: something on it, nothing on it scored `t` or more.
    fn asked(&self, t: f32) -> bool {
        let weak_box = !self.best_label.is_empty() && self.best_score < t;
        (weak_box || (self.best_label.is_empty() && self.unknown_segment)) && !(self.best_score >= t)
    }
}

#[derive(Debug, Clone, Serialize)]
struct AtThreshold {
    max_score: f32,
    novel_asked: usize,
    novel_asked_rate: f64,
    base_asked: usize,
    base_asked_rate: f64,
    /// Labelled boxes under the threshold on no object.
    weak_on_nothing: usize,
}

#[derive(Debug, Clone, Serialize)]
struct Summary {
    tables: usize,
    novel_objects: usize,
    base_objects: usize,
    /// Novel objects with no box and no depth segment: the robot cannot ask about them.
    novel_unseen: usize,
    /// Novel objects whose best box names a base class at 0.9 or more.
    novel_confident_wrong: usize,
    by_threshold: Vec<AtThreshold>,
    wall_s: f64,
}

pub fn run(args: &AskingEvalArgs) -> Result<()> {
    if args.n == 0 || args.k == 0 || args.k > crate::eval_table::MAX_K {
        bail!("--n must be at least 1 and --k between 1 and {}", crate::eval_table::MAX_K);
    }
    let started = Instant::now();
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let mut dcfg = DetectorConfig { score_threshold: args.score_threshold, ..DetectorConfig::default() };
    dcfg.checkpoint = crate::home::resolve(&dcfg.checkpoint);
    dcfg.validate().context("detector options")?;
    let engine = Engine::load(&dcfg).context("loading the detector")?;
    let known: Vec<String> = engine.classes().iter().map(|c| c.name.clone()).collect();
    let renderer = Renderer::default();
    let bar = indicatif::ProgressBar::new(args.n as u64);
    let mut rows = Vec::new();
    let mut weak_on_nothing: Vec<f32> = Vec::new();
    for i in 0..args.n {
        let seed = hri_sim::tables::table_seed(args.seed, i);
        let table = random_table(seed, args.k)?;
        let (frame, objects) = kinect_view(&renderer, &table.world, 1);
        let dets = engine.detect(frame).context("detecting")?.detections;
        let truth = truths(&objects, &known, &[]);
        let (_, judged, _) = judge(&dets, &truth);
        for t in &truth {
            let on: Vec<_> = judged.iter().filter(|j| j.object.as_deref() == Some(t.class.as_str())).collect();
            let best = on.iter().filter(|j| j.label != UNKNOWN_OBJECT).max_by(|a, b| a.score.total_cmp(&b.score));
            rows.push(ObjectRow {
                table: i,
                seed,
                class: t.class.clone(),
                novel: catalog::class_by_name(&t.class).is_some_and(|c| c.novel),
                best_label: best.map(|j| j.label.clone()).unwrap_or_default(),
                best_score: best.map_or(0.0, |j| j.score),
                unknown_segment: on.iter().any(|j| j.label == UNKNOWN_OBJECT),
            });
        }
        weak_on_nothing.extend(judged.iter().filter(|j| j.object.is_none() && j.label != UNKNOWN_OBJECT).map(|j| j.score));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let (novel, base): (Vec<&ObjectRow>, Vec<&ObjectRow>) = rows.iter().partition(|r| r.novel);
    let by_threshold = THRESHOLDS
        .iter()
        .map(|&t| {
            let novel_asked = novel.iter().filter(|r| r.asked(t)).count();
            let base_asked = base.iter().filter(|r| r.asked(t)).count();
            AtThreshold {
                max_score: t,
                novel_asked,
                novel_asked_rate: ratio(novel_asked, novel.len()),
                base_asked,
                base_asked_rate: ratio(base_asked, base.len()),
                weak_on_nothing: weak_on_nothing.iter().filter(|s| **s < t).count(),
            }
        })
        .collect();
    let summary = Summary {
        tables: args.n,
        novel_objects: novel.len(),
        base_objects: base.len(),
        novel_unseen: novel.iter().filter(|r| r.best_label.is_empty() && !r.unknown_segment).count(),
        novel_confident_wrong: novel.iter().filter(|r| r.best_score >= 0.9).count(),
        by_threshold,
        wall_s: started.elapsed().as_secs_f64(),
    };
    let mut csv = String::from("table,seed,class,novel,best_label,best_score,unknown_segment\n");
    for r in &rows {
        csv.push_str(&format!("{},{},{},{},{},{:.3},{}\n", r.table, r.seed, r.class, r.novel, r.best_label, r.best_score, r.unknown_segment));
    }
    crate::output::write_atomic(&args.out.join("objects.csv"), csv.as_bytes())?;
    crate::output::write_atomic(&args.out.join("summary.json"), serde_json::to_string_pretty(&summary)?.as_bytes())?;
    let mut md = Vec::new();
    writeln!(md, "# hri eval asking: {} tables (seed {}), {} novel and {} base objects\n", args.n, args.seed, summary.novel_objects, summary.base_objects)?;
    writeln!(md, "novel objects the robot cannot see: {}; named as a base class at 0.9 or more: {}\n", summary.novel_unseen, summary.novel_confident_wrong)?;
    writeln!(md, "| max_score | novel asked about | base asked about | weak boxes on nothing |\n|---|---|---|---|")?;
    for t in &summary.by_threshold {
        writeln!(md, "| {} | {} ({:.0}%) | {} ({:.0}%) | {} |", t.max_score, t.novel_asked, t.novel_asked_rate * 100.0, t.base_asked, t.base_asked_rate * 100.0, t.weak_on_nothing)?;
    }
    crate::output::write_atomic(&args.out.join("summary.md"), &md)?;
    print!("{}", String::from_utf8_lossy(&md));
    println!("written to {} in {:.0} s", args.out.display(), summary.wall_s);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(label: &str, score: f32, segment: bool) -> ObjectRow {
        ObjectRow { table: 0, seed: 0, class: "x".into(), novel: true, best_label: label.into(), best_score: score, unknown_segment: segment }
    }

    #[test]
    fn an_object_is_asked_about_when_only_weak_boxes_or_a_segment_cover_it() {
        assert!(row("cell phone", 0.45, false).asked(0.5));
        assert!(!row("cell phone", 0.98, true).asked(0.5));
        assert!(row("", 0.0, true).asked(0.5));
        assert!(!row("", 0.0, false).asked(0.99), "nothing seen there: nothing to ask about");
        assert!(row("scissors", 0.78, false).asked(0.8));
    }
}
