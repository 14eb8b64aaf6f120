//! Time to first audio (synthesis of the whole sentence, since `text2wave` and espeak-ng
//! return the waveform at once) for Festival and espeak-ng, and the real-time factor.
//! Figures are also written to `actors/tts/benches/RESULTS.md`.

use std::fmt::Write as _;

use criterion::{criterion_group, Criterion};
use hri_tts::{synthesize_with, Engine, VoiceConfig};

const SENTENCES: &[&str] = &["I don't know what a multimeter is", "I learned multimeter", "I see a cup, a cell phone and a rubik's cube", "yes"];

fn bench(c: &mut Criterion) {
    let cfg = VoiceConfig::default();
    for engine in [Engine::Festival, Engine::EspeakNg] {
        c.bench_function(&format!("synthesize_{}", engine.name()), |b| b.iter(|| synthesize_with(&cfg, engine, SENTENCES[0]).expect("synth")));
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    let cfg = VoiceConfig::default();
    let mut report = String::from("# TTS figures\n\n");
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let _ = writeln!(report, "Load average at the start (other agents share the 2 cores): {}\n", load.trim());
    let _ = writeln!(report, "Profile: {} (`cargo bench --profile dev` to reuse the dev build).\n", if cfg!(debug_assertions) { "dev" } else { "bench/release" });
    let _ = writeln!(report, "| engine | sentence | time to first audio (median of 5) | audio length |\n|---|---|---|---|");
    for engine in [Engine::Festival, Engine::EspeakNg] {
        for s in SENTENCES {
            let mut times: Vec<f64> = Vec::new();
            let mut audio_s = 0.0;
            for _ in 0..5 {
                let sp = synthesize_with(&cfg, engine, s).expect("synth");
                times.push(sp.synth_s);
                audio_s = sp.audio.duration_s();
            }
            times.sort_by(f64::total_cmp);
            let _ = writeln!(report, "| {} | {s:?} | {:.0} ms | {audio_s:.2} s |", engine.name(), times[2] * 1e3);
        }
    }
    print!("{report}");
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/RESULTS.md");
    if let Err(e) = std::fs::write(path, report) {
        eprintln!("could not write {path}: {e}");
    }
}
