//! Prints the command path, its gap to the garbage loop, word coverage and confidence of WAV
//! files (used to calibrate the rejection thresholds): `cargo run -p hri-speech --example probe -- FILE...`.

use std::time::Instant;

use hri_speech::{read_wav, Recognizer, RecognizerConfig};

fn main() {
    let labels: Vec<String> = ["cup", "cell phone", "rubik's cube", "screwdriver", "book", "apple", "multimeter"].iter().map(|s| (*s).to_owned()).collect();
    let t0 = Instant::now();
    let cfg = RecognizerConfig { min_confidence: 0.0, ..RecognizerConfig::default() };
    let mut rec = match Recognizer::new(&cfg, &labels) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("{e}");
            return;
        }
    };
    println!("load {:.2} s", t0.elapsed().as_secs_f64());
    for f in std::env::args().skip(1) {
        let Ok(pcm) = read_wav(f.as_ref()) else { continue };
        let t = Instant::now();
        let h = rec.hypothesis(&pcm).map(|h| h.map(|h| {
            let cov = hri_speech::recognizer::word_coverage(&hri_speech::recognizer::voiced_frames(&pcm.samples, 16_000, hri_speech::RecognizerConfig::default().voiced_above_floor_db), &h);
            let gap = (h.phone_loop_score.unwrap_or(h.score) - h.score) as f64 / f64::from(h.frames.max(1));
            format!("{:40} gap {gap:6.1} cov {cov:.2} conf {:.2}", h.text, h.confidence)
        }));
        println!("{:.3} s for {:.2} s audio  {}: {h:?}", t.elapsed().as_secs_f64(), pcm.duration_s(), f.rsplit('/').next().unwrap_or(""));
    }
}
