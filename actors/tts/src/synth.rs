//! Text to audio with Festival's `text2wave` (the paper's synthesiser) or espeak-ng, each run
//! as a child process that reads the text on stdin, so no text is ever parsed as a command.

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::wav::Audio;
use crate::TtsError;

/// A synthesiser.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Engine {
    Festival,
    EspeakNg,
}

impl Engine {
    pub fn name(self) -> &'static str {
        match self {
            Engine::Festival => "festival",
            Engine::EspeakNg => "espeak-ng",
        }
    }
}

/// How to synthesise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VoiceConfig {
    /// The preferred engine.
    pub engine: Engine,
    /// Try the other engine when the preferred one fails.
    pub fallback: bool,
    /// Festival's `text2wave` script.
    pub text2wave: PathBuf,
    /// Festival voice, e.g. `kal_diphone` (Debian `festvox-kallpc16k`); `None` is Festival's default.
    pub festival_voice: Option<String>,
    /// The `espeak-ng` binary.
    pub espeak: PathBuf,
    /// espeak-ng voice, e.g. `en-us` or `en-us+f3`.
    pub espeak_voice: String,
    /// Speaking rate relative to the engine's normal rate (1.0); in 0.25..=4.
    pub rate: f32,
    /// Output rate; Festival resamples itself, espeak-ng output is resampled here.
    pub sample_rate: u32,
}

impl Default for VoiceConfig {
    fn default() -> Self {
        Self {
            engine: Engine::Festival,
            fallback: true,
            text2wave: "text2wave".into(),
            festival_voice: None,
            espeak: "espeak-ng".into(),
            espeak_voice: "en-us".into(),
            rate: 1.0,
            sample_rate: 16_000,
        }
    }
}

/// espeak-ng's normal rate, words per minute.
pub const ESPEAK_WPM: f32 = 175.0;

/// Synthesised speech and how it was made.
#[derive(Debug, Clone, PartialEq)]
pub struct Speech {
    pub audio: Audio,
    pub engine: Engine,
    /// Wall time from the request to the finished waveform, seconds.
    pub synth_s: f64,
}

fn voice_name_ok(v: &str) -> bool {
    !v.is_empty() && v.len() <= 64 && v.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '+'))
}

fn run(mut cmd: Command, text: &str, engine: Engine) -> Result<Vec<u8>, TtsError> {
    let fail = |reason: String| TtsError::Synth { engine: engine.name(), reason };
    cmd.stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped());
    let mut child = cmd.spawn().map_err(|e| fail(format!("cannot start {:?}: {e}", cmd.get_program())))?;
    if let Some(mut stdin) = child.stdin.take() {
        stdin.write_all(text.as_bytes()).map_err(|e| fail(e.to_string()))?;
        stdin.write_all(b"\n").map_err(|e| fail(e.to_string()))?;
    }
    let out = child.wait_with_output().map_err(|e| fail(e.to_string()))?;
    if !out.status.success() {
        return Err(fail(format!("exited with {}: {}", out.status, String::from_utf8_lossy(&out.stderr).trim())));
    }
    Ok(out.stdout)
}

/// One engine, no fallback.
pub fn synthesize_with(cfg: &VoiceConfig, engine: Engine, text: &str) -> Result<Speech, TtsError> {
    let t0 = Instant::now();
    let text = text.trim();
    if text.is_empty() {
        return Err(TtsError::Synth { engine: engine.name(), reason: "nothing to say".into() });
    }
    if !(0.25..=4.0).contains(&cfg.rate) || !cfg.rate.is_finite() {
        return Err(TtsError::Config(format!("rate {} is not in 0.25..=4", cfg.rate)));
    }
    if !(8_000..=48_000).contains(&cfg.sample_rate) {
        return Err(TtsError::Config(format!("sample rate {} Hz is not in 8000..=48000", cfg.sample_rate)));
    }
    let bytes = match engine {
        Engine::Festival => {
            let mut cmd = Command::new(&cfg.text2wave);
            cmd.args(["-F", &cfg.sample_rate.to_string(), "-o", "-"]);
            if let Some(v) = &cfg.festival_voice {
                if !voice_name_ok(v) {
                    return Err(TtsError::Config(format!("festival voice {v:?}")));
                }
                cmd.args(["-eval", &format!("(voice_{v})")]);
            }
            if (cfg.rate - 1.0).abs() > 1e-3 {
                cmd.args(["-eval", &format!("(Parameter.set 'Duration_Stretch {:.3})", 1.0 / cfg.rate)]);
            }
            run(cmd, text, engine)?
        }
        Engine::EspeakNg => {
            if !voice_name_ok(&cfg.espeak_voice) {
                return Err(TtsError::Config(format!("espeak voice {:?}", cfg.espeak_voice)));
            }
            let wpm = (ESPEAK_WPM * cfg.rate).round() as u32;
            let mut cmd = Command::new(&cfg.espeak);
            cmd.args(["--stdout", "-v", &cfg.espeak_voice, "-s", &wpm.to_string()]);
            run(cmd, text, engine)?
        }
    };
    let audio = Audio::from_wav(&bytes).map_err(|e| TtsError::Synth { engine: engine.name(), reason: e.to_string() })?;
    if audio.samples.is_empty() {
        return Err(TtsError::Synth { engine: engine.name(), reason: "no audio produced".into() });
    }
    let audio = resample(&audio, cfg.sample_rate);
    Ok(Speech { audio, engine, synth_s: t0.elapsed().as_secs_f64() })
}

/// The configured engine, then the other one if `fallback` is set.
pub fn synthesize(cfg: &VoiceConfig, text: &str) -> Result<Speech, TtsError> {
    match synthesize_with(cfg, cfg.engine, text) {
        Ok(s) => Ok(s),
        Err(e @ TtsError::Config(_)) => Err(e),
        Err(first) if cfg.fallback => {
            let other = match cfg.engine {
                Engine::Festival => Engine::EspeakNg,
                Engine::EspeakNg => Engine::Festival,
            };
            tracing::warn!(error = %first, fallback = other.name(), "synthesiser failed; trying the other");
            synthesize_with(cfg, other, text).map_err(|second| TtsError::Synth { engine: "both", reason: format!("{first}; {second}") })
        }
        Err(e) => Err(e),
    }
}

/// Linear-interpolation resampling (speech from 22.05 kHz to 16 kHz: the band above 8 kHz
/// that aliases is weak in synthetic speech).
pub fn resample(a: &Audio, rate: u32) -> Audio {
    if a.sample_rate == rate || a.samples.is_empty() || a.sample_rate == 0 {
        return Audio { sample_rate: rate, samples: a.samples.clone() };
    }
    let ratio = f64::from(a.sample_rate) / f64::from(rate);
    let n = ((a.samples.len() as f64) / ratio).floor() as usize;
    let last = a.samples.len() - 1;
    let samples = (0..n)
        .map(|i| {
            let t = i as f64 * ratio;
            let k = (t.floor() as usize).min(last);
            let frac = t - k as f64;
            let x0 = f64::from(a.samples[k]);
            let x1 = f64::from(a.samples[(k + 1).min(last)]);
            (x0 + (x1 - x0) * frac).round() as i16
        })
        .collect();
    Audio { sample_rate: rate, samples }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn festival_speaks_at_16k_and_slower_when_asked() {
        let cfg = VoiceConfig::default();
        let s = synthesize(&cfg, "what do you see").expect("festival");
        assert_eq!(s.engine, Engine::Festival);
        assert_eq!(s.audio.sample_rate, 16_000);
        let d = s.audio.duration_s();
        assert!(d > 0.5 && d < 3.0, "{d} s");
        let slow = synthesize(&VoiceConfig { rate: 0.7, ..cfg }, "what do you see").expect("slow");
        assert!(slow.audio.duration_s() > d * 1.2, "{} vs {d}", slow.audio.duration_s());
    }

    #[test]
    fn espeak_speaks_and_is_resampled() {
        let cfg = VoiceConfig { engine: Engine::EspeakNg, fallback: false, ..VoiceConfig::default() };
        let s = synthesize(&cfg, "this is a multimeter").expect("espeak");
        assert_eq!(s.audio.sample_rate, 16_000);
        let d = s.audio.duration_s();
        assert!(d > 0.6 && d < 4.0, "{d} s");
        let fast = synthesize(&VoiceConfig { rate: 1.6, ..cfg }, "this is a multimeter").expect("fast");
        assert!(fast.audio.duration_s() < d * 0.85);
    }

    #[test]
    fn falls_back_to_espeak_and_reports_both_failures() {
        let cfg = VoiceConfig { text2wave: "/nonexistent/text2wave".into(), ..VoiceConfig::default() };
        assert_eq!(synthesize(&cfg, "hello").expect("fallback").engine, Engine::EspeakNg);
        let none = VoiceConfig { espeak: "/nonexistent/espeak".into(), ..cfg.clone() };
        let err = synthesize(&none, "hello").expect_err("both missing");
        assert!(err.to_string().contains("festival") && err.to_string().contains("espeak"), "{err}");
        assert!(synthesize(&VoiceConfig { fallback: false, ..cfg }, "hello").is_err());
    }

    #[test]
    fn bad_config_and_text_are_errors() {
        let cfg = VoiceConfig::default();
        assert!(synthesize(&cfg, "   ").is_err());
        assert!(matches!(synthesize(&VoiceConfig { rate: 0.0, ..cfg.clone() }, "hi"), Err(TtsError::Config(_))));
        assert!(matches!(
            synthesize(&VoiceConfig { festival_voice: Some("x) (system \"ls\"".into()), ..cfg }, "hi"),
            Err(TtsError::Config(_))
        ));
    }

    #[test]
    fn resample_keeps_duration() {
        let a = Audio { sample_rate: 22_050, samples: (0..22_050).map(|i| (i % 100) as i16).collect() };
        let b = resample(&a, 16_000);
        assert_eq!(b.samples.len(), 16_000);
        assert!((b.duration_s() - 1.0).abs() < 1e-3);
    }
}
