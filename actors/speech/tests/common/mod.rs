//! Shared fixture: command sentences rendered by Festival and espeak-ng at two rates each
//! (real TTS audio, 16 kHz), cached as WAVs in the temp directory so they are made once.

#![allow(dead_code)]

use std::path::PathBuf;

use hri_protocol::Intent;
use hri_speech::Pcm;
use hri_tts::{synthesize_with, Engine, VoiceConfig};

/// Labels the model knows from the start; `multimeter` (not in cmudict) comes later.
pub const BASE_LABELS: &[&str] = &["cup", "cell phone", "rubik's cube", "screwdriver", "book", "apple"];

pub fn bring(l: &str) -> Intent {
    Intent::Bring { label: l.into() }
}

pub fn this(l: &str) -> Intent {
    Intent::ThisIs { label: l.into() }
}

/// The commands of the scenario and what they mean.
pub fn commands() -> Vec<(&'static str, Intent)> {
    vec![
        ("robot, bring me the cup", bring("cup")),
        ("what do you see", Intent::WhatDoYouSee),
        ("this is a multimeter", this("multimeter")),
        ("that is wrong", Intent::Wrong),
        ("bring me the multimeter", bring("multimeter")),
        ("could you bring me the cell phone please", bring("cell phone")),
        ("this is a rubik's cube", this("rubik's cube")),
        ("yes", Intent::Yes),
        ("no", Intent::No),
        ("stop", Intent::Stop),
        ("help", Intent::Help),
        ("give me the screwdriver", bring("screwdriver")),
        ("that is a book", this("book")),
        ("what can you see", Intent::WhatDoYouSee),
    ]
}

/// A voice of the fixture.
#[derive(Debug, Clone)]
pub struct Voice {
    pub name: &'static str,
    pub cfg: VoiceConfig,
}

pub fn voices() -> Vec<Voice> {
    let base = VoiceConfig { fallback: false, ..VoiceConfig::default() };
    vec![
        Voice { name: "festival-1.0", cfg: VoiceConfig { engine: Engine::Festival, rate: 1.0, ..base.clone() } },
        Voice { name: "festival-0.8", cfg: VoiceConfig { engine: Engine::Festival, rate: 0.8, ..base.clone() } },
        Voice { name: "espeak-us-1.0", cfg: VoiceConfig { engine: Engine::EspeakNg, rate: 1.0, espeak_voice: "en-us".into(), ..base.clone() } },
        Voice { name: "espeak-us-f-1.25", cfg: VoiceConfig { engine: Engine::EspeakNg, rate: 1.25, espeak_voice: "en-us+f3".into(), ..base } },
    ]
}

fn cache_dir() -> PathBuf {
    std::env::temp_dir().join("hri-speech-fixture-v1")
}

/// `text` spoken by `voice`, from the cache or freshly synthesised.
pub fn render(voice: &Voice, text: &str) -> Pcm {
    let dir = cache_dir();
    std::fs::create_dir_all(&dir).expect("cache dir");
    let safe: String = text.chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '_' }).collect();
    let path = dir.join(format!("{}-{safe}.wav", voice.name));
    if let Ok(pcm) = hri_speech::read_wav(&path) {
        return pcm;
    }
    let speech = synthesize_with(&voice.cfg, voice.cfg.engine, text).expect("synthesise");
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, speech.audio.to_wav()).expect("write wav");
    std::fs::rename(&tmp, &path).expect("rename wav");
    Pcm { sample_rate: speech.audio.sample_rate, samples: speech.audio.samples }
}

/// Every (voice, sentence, intent, audio) of the fixture, rendered on a few threads.
pub fn corpus() -> Vec<(String, &'static str, Intent, Pcm)> {
    let jobs: Vec<(Voice, &'static str, Intent)> =
        voices().into_iter().flat_map(|v| commands().into_iter().map(move |(t, i)| (v.clone(), t, i))).collect();
    let chunks: Vec<Vec<(Voice, &'static str, Intent)>> = jobs.chunks(jobs.len().div_ceil(4)).map(<[_]>::to_vec).collect();
    std::thread::scope(|s| {
        let handles: Vec<_> = chunks
            .into_iter()
            .map(|chunk| s.spawn(move || chunk.into_iter().map(|(v, t, i)| (v.name.to_owned(), t, i, render(&v, t))).collect::<Vec<_>>()))
            .collect();
        handles.into_iter().flat_map(|h| h.join().expect("render thread")).collect()
    })
}
