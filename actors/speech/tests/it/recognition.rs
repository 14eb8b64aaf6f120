//! Real PocketSphinx on real TTS audio: the command set from two voices at two rates each,
//! a label missing from cmudict added at run time, gibberish and silence rejected.

use crate::common;

use std::sync::{Mutex, OnceLock};

use common::*;
use hri_protocol::Intent;
use hri_speech::{Pcm, Recognition, Recognizer, RecognizerConfig};
use rand::{Rng, SeedableRng};

/// One recogniser for the file (loading the model takes a moment), with the base labels and
/// then `multimeter` added as a ModelUpdate would.
fn recognizer() -> &'static Mutex<Recognizer> {
    static R: OnceLock<Mutex<Recognizer>> = OnceLock::new();
    R.get_or_init(|| {
        let base: Vec<String> = BASE_LABELS.iter().map(|s| (*s).to_owned()).collect();
        let mut r = Recognizer::new(&RecognizerConfig::default(), &base).expect("recogniser");
        let mut all = base;
        all.push("multimeter".into());
        let report = r.set_labels(&all).expect("labels");
        assert!(report.added_words.iter().any(|(w, _, _)| w == "multimeter"), "{report:?}");
        Mutex::new(r)
    })
}

fn recognise(pcm: &Pcm) -> Recognition {
    recognizer().lock().unwrap_or_else(|p| p.into_inner()).recognize(pcm).expect("decode")
}

#[test]
fn multimeter_is_unknown_until_added() {
    let base: Vec<String> = BASE_LABELS.iter().map(|s| (*s).to_owned()).collect();
    let mut r = Recognizer::new(&RecognizerConfig::default(), &base).expect("recogniser");
    let voice = &voices()[0];
    let audio = render(voice, "bring me the multimeter");
    let before = r.recognize(&audio).expect("decode");
    assert_ne!(before.intent(), bring("multimeter"), "not in the grammar yet: {before:?}");
    let mut all = base;
    all.push("multimeter".into());
    let report = r.set_labels(&all).expect("labels");
    let (_, phones, _) = report.added_words.iter().find(|(w, _, _)| w == "multimeter").expect("multimeter added");
    assert_eq!(phones.join(" "), "M AH L T AH M IY T ER");
    assert!(r.grammar().contains("multimeter"));
    assert_eq!(r.recognize(&audio).expect("decode").intent(), bring("multimeter"));
}

#[test]
fn command_intent_accuracy_over_two_voices_and_two_rates() {
    let corpus = corpus();
    assert!(corpus.len() >= 50, "{} utterances", corpus.len());
    let mut right = 0;
    let mut wrong = Vec::new();
    let mut confident_wrong = 0;
    for (voice, text, want, pcm) in &corpus {
        let r = recognise(pcm);
        let got = r.intent();
        if &got == want {
            right += 1;
        } else {
            if matches!(r, Recognition::Heard { confidence, .. } if confidence > 0.5) && !matches!(got, Intent::NotUnderstood { .. }) {
                confident_wrong += 1;
            }
            wrong.push(format!("{voice}: {text:?} -> {r:?}"));
        }
    }
    let acc = right as f64 / corpus.len() as f64;
    eprintln!("intent accuracy {right}/{} = {acc:.3}; misses: {wrong:#?}", corpus.len());
    assert!(acc >= 0.95, "accuracy {acc:.3}: {wrong:#?}");
    assert!(confident_wrong <= 1, "{confident_wrong} wrong commands with confidence > 0.5: {wrong:#?}");
}

#[test]
fn gibberish_noise_and_silence_are_not_commands() {
    let voice = &voices()[0];
    let espeak = &voices()[2];
    let mut cases: Vec<(String, Pcm)> = vec![
        ("festival nonsense".into(), render(voice, "blorp fnargle zibbit wuzzle")),
        ("festival other speech".into(), render(voice, "the weather in paris is lovely in spring")),
        ("espeak nonsense".into(), render(espeak, "gronk vashti plimber oodle")),
        ("silence".into(), Pcm { sample_rate: 16_000, samples: vec![0; 16_000] }),
    ];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    cases.push(("white noise".into(), Pcm { sample_rate: 16_000, samples: (0..24_000).map(|_| rng.gen_range(-3000..3000)).collect() }));
    let mut accepted = Vec::new();
    for (name, pcm) in &cases {
        let r = recognise(pcm);
        eprintln!("{name}: {r:?}");
        if let Recognition::Heard { intent, confidence, .. } = &r {
            if !matches!(intent, Intent::NotUnderstood { .. }) {
                accepted.push(format!("{name}: {intent:?} at {confidence:.2}"));
            }
        }
    }
    assert!(accepted.is_empty(), "non-speech taken as commands: {accepted:?}");
}

#[test]
fn a_voiced_floor_that_is_not_a_number_is_refused_at_start() {
    let cfg = RecognizerConfig { voiced_above_floor_db: f32::NAN, ..RecognizerConfig::default() };
    let err = Recognizer::new(&cfg, &["cup".to_owned()]).expect_err("NaN refused");
    assert!(err.to_string().contains("voiced_above_floor_db"), "{err}");
}

#[test]
fn decoder_options_reach_pocketsphinx_and_unknown_ones_are_refused() {
    let with = |k: &str, v: &str| {
        let mut cfg = RecognizerConfig::default();
        cfg.decoder.options.insert(k.to_owned(), v.to_owned());
        Recognizer::new(&cfg, &["cup".to_owned()])
    };
    assert!(with("-beam", "1e-60").is_ok(), "a known flag is taken");
    let err = with("-no_such_flag", "1").expect_err("unknown flag refused");
    assert!(err.to_string().contains("-no_such_flag"), "{err}");
    let err = with("beam", "1e-60").expect_err("a flag needs its dash");
    assert!(err.to_string().contains("\"beam\""), "{err}");
}
