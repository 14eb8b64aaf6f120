//! Recognition time per second of audio (target: under 0.3 s on one core), with and without
//! the garbage loop, and intent accuracy on the fixture's voices. Figures are
//! also written to `actors/speech/benches/RESULTS.md`.

#[path = "../tests/common/mod.rs"]
mod common;

use std::fmt::Write as _;
use std::time::Instant;

use criterion::{criterion_group, Criterion};
use hri_speech::{Recognizer, RecognizerConfig};

fn labels() -> Vec<String> {
    let mut l: Vec<String> = common::BASE_LABELS.iter().map(|s| (*s).to_owned()).collect();
    l.push("multimeter".into());
    l
}

fn bench_decode(c: &mut Criterion) {
    let mut rec = Recognizer::new(&RecognizerConfig::default(), &labels()).expect("recogniser");
    let pcm = common::render(&common::voices()[0], "could you bring me the cell phone please");
    c.bench_function("recognise_with_confidence", |b| b.iter(|| rec.recognize(&pcm).expect("decode")));
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench_decode
}

fn cpu_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    let f: Vec<&str> = s.rsplit(')').next()?.split_whitespace().collect();
    Some((f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?) / 100.0)
}

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();

    let corpus = common::corpus();
    let audio_s: f64 = corpus.iter().map(|(_, _, _, p)| p.duration_s()).sum();
    let mut report = String::from("# Speech recognition figures\n\n");
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let _ = writeln!(report, "Load average at the start (other agents share the 2 cores): {}\n", load.trim());
    let _ = writeln!(report, "Profile: {} (`cargo bench --profile dev` to reuse the dev build).\n", if cfg!(debug_assertions) { "dev" } else { "bench/release" });
    let _ = writeln!(report, "| figure | value |\n|---|---|");
    let _ = writeln!(report, "| fixture | {} utterances, {audio_s:.1} s of audio, {} voices |", corpus.len(), common::voices().len());
    for (name, garbage_loop) in [("grammar + garbage loop (default)", true), ("grammar only", false)] {
        let cfg = RecognizerConfig { garbage_loop, ..RecognizerConfig::default() };
        let mut rec = Recognizer::new(&cfg, &labels()).expect("recogniser");
        let (c0, t0) = (cpu_s(), Instant::now());
        let right = corpus.iter().filter(|(_, _, want, pcm)| &rec.recognize(pcm).expect("decode").intent() == want).count();
        let wall = t0.elapsed().as_secs_f64();
        let cpu = cpu_s().zip(c0).map(|(a, b)| a - b);
        let _ = writeln!(report, "| {name}: intent accuracy | {right}/{} = {:.1} % |", corpus.len(), 100.0 * right as f64 / corpus.len() as f64);
        let _ = writeln!(report, "| {name}: wall time per second of audio | {:.3} s |", wall / audio_s);
        if let Some(cpu) = cpu {
            let _ = writeln!(report, "| {name}: CPU time per second of audio | {:.3} s |", cpu / audio_s);
        }
    }
    for v in common::voices() {
        let mut rec = Recognizer::new(&RecognizerConfig::default(), &labels()).expect("recogniser");
        let mine: Vec<_> = corpus.iter().filter(|(n, _, _, _)| n == v.name).collect();
        let right = mine.iter().filter(|(_, _, want, pcm)| &rec.recognize(pcm).expect("decode").intent() == want).count();
        let _ = writeln!(report, "| accuracy, voice {} | {right}/{} |", v.name, mine.len());
    }
    print!("{report}");
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/RESULTS.md");
    if let Err(e) = std::fs::write(path, report) {
        eprintln!("could not write {path}: {e}");
    }
}
