//! Speaker adaptation with Debian's sphinxtrain on real TTS audio: a transform estimated from
//! one voice's commands is loaded by the decoder, which still hears those commands, and so is
//! the model with its means MAP re-estimated on top; sentences
//! with words the recogniser cannot spell are refused with the word named.

use crate::common;

use common::*;
use hri_speech::adapt::AdaptConfig;
use hri_speech::{Recognizer, RecognizerConfig, SpeechError};

fn labels() -> Vec<String> {
    let mut l: Vec<String> = BASE_LABELS.iter().map(|s| (*s).to_owned()).collect();
    l.push("multimeter".into());
    l
}

#[test]
fn a_transform_from_one_voice_loads_and_its_commands_are_still_heard() {
    let voice = &voices()[2];
    let said: Vec<(hri_speech::Pcm, String, hri_protocol::Intent)> =
        commands().into_iter().map(|(t, i)| (render(voice, t), t.to_owned(), i)).collect();
    let utterances: Vec<(hri_speech::Pcm, String)> = said.iter().map(|(p, t, _)| (p.clone(), t.clone())).collect();
    let mut rec = Recognizer::new(&RecognizerConfig::default(), &labels()).expect("recogniser");
    let work = tempfile::tempdir().expect("tempdir");
    let report = rec.adapt(&utterances, work.path(), &AdaptConfig::default()).expect("adapts");
    assert_eq!(report.utterances, said.len());
    assert!(report.aligned * 4 >= said.len() * 3, "{report:?}");
    assert!(report.audio_s > 5.0, "{report:?}");
    let mut cfg = RecognizerConfig::default();
    cfg.decoder.options.insert("-mllr".into(), report.transform.display().to_string());
    let mut adapted = Recognizer::new(&cfg, &labels()).expect("the decoder loads the transform");
    let right = said.iter().filter(|(p, _, want)| adapted.recognize(p).expect("decode").intent() == *want).count();
    assert!(right + 1 >= said.len(), "{right} of {} heard right with the transform", said.len());
    // By default the means are MAP re-estimated on top, into a copy of the model that the
    // decoder loads as its model and that hears the commands too.
    let model = report.model.clone().expect("a MAP-adapted model by default");
    let shipped = RecognizerConfig::default().decoder.hmm;
    let means = |dir: &std::path::Path| std::fs::read(dir.join("means")).expect("means");
    assert_ne!(means(&model), means(&shipped), "MAP moved the means");
    assert_eq!(std::fs::read(model.join("mdef")).ok(), std::fs::read(shipped.join("mdef")).ok(), "the rest is the shipped model's");
    let mut map_cfg = RecognizerConfig::default();
    map_cfg.decoder.hmm = model;
    let mut map = Recognizer::new(&map_cfg, &labels()).expect("the decoder loads the adapted model");
    let right = said.iter().filter(|(p, _, want)| map.recognize(p).expect("decode").intent() == *want).count();
    assert!(right + 1 >= said.len(), "{right} of {} heard right with the adapted model", said.len());
    // The margin scale brings the adapted model's median margin on these utterances back to the
    // shipped model's (the transform's: MAP on the very utterances it is measured on runs into the
    // bound, 1/4); a model already scaled gets the factor that undoes its own.
    let medians = |r: &mut Recognizer| {
        let mut m: Vec<f32> = utterances.iter().filter_map(|(p, _)| r.recognize(p).expect("decode").scores().2).collect();
        m.sort_by(f32::total_cmp);
        m[m.len() / 2]
    };
    let scale = hri_speech::recognizer::margin_scale(&mut rec, &mut adapted, &utterances).expect("decodes").expect("enough margins");
    assert!(scale > 0.25 && scale < 1.0, "the adapted model's margins run larger: {scale}");
    adapted.set_margin_scale(scale);
    let (b, a) = (medians(&mut rec), medians(&mut adapted));
    assert!((a - b).abs() <= 0.05 * b, "scaled median {a} against the shipped model's {b} (scale {scale})");
    adapted.set_margin_scale(2.0 * scale);
    let again = hri_speech::recognizer::margin_scale(&mut rec, &mut adapted, &utterances).expect("decodes").expect("enough margins");
    assert!((again - scale).abs() <= 1e-3 * scale, "{again} against {scale}");
    let map_scale = hri_speech::recognizer::margin_scale(&mut rec, &mut map, &utterances).expect("decodes").expect("enough margins");
    assert!((0.25..1.0).contains(&map_scale), "{map_scale}");
    assert_eq!(hri_speech::recognizer::margin_scale(&mut rec, &mut adapted, &utterances[..3]).expect("decodes"), None, "too few to tell");
    // A file that is not a transform is refused when the decoder starts.
    let junk = work.path().join("junk_matrix");
    std::fs::write(&junk, "not a transform").expect("write");
    cfg.decoder.options.insert("-mllr".into(), junk.display().to_string());
    assert!(Recognizer::new(&cfg, &labels()).is_err(), "a junk -mllr file is refused");
}

#[test]
fn nothing_to_adapt_to_or_an_unknown_word_is_a_clear_error() {
    let mut rec = Recognizer::new(&RecognizerConfig::default(), &labels()).expect("recogniser");
    let work = tempfile::tempdir().expect("tempdir");
    let cfg = AdaptConfig::default();
    assert!(matches!(rec.adapt(&[], work.path(), &cfg), Err(SpeechError::Adapt(_))));
    let pcm = render(&voices()[2], "yes");
    match rec.adapt(&[(pcm, "yes zorblatt".into())], work.path(), &cfg) {
        Err(SpeechError::Adapt(m)) => assert!(m.contains("zorblatt"), "{m}"),
        other => panic!("want an adaptation error naming the word, got {other:?}"),
    }
}

#[test]
fn a_transcripts_file_names_its_wavs_and_bad_lines_are_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let pcm = render(&voices()[2], "yes");
    let wav = hri_tts::Audio { sample_rate: pcm.sample_rate, samples: pcm.samples.clone() }.to_wav();
    std::fs::write(dir.path().join("00001.wav"), &wav).expect("write");
    let tsv = dir.path().join("transcripts.tsv");
    std::fs::write(&tsv, "00001\tfestival:x\t0.85\t15\tyes\n\n00001\tyes please\n").expect("write");
    let read = hri_speech::cli::read_transcripts(&tsv).expect("reads");
    assert_eq!(read.iter().map(|(_, t)| t.as_str()).collect::<Vec<_>>(), ["yes", "yes please"]);
    assert_eq!(read[0].0, pcm);
    std::fs::write(&tsv, "00001 yes\n").expect("write");
    assert!(matches!(hri_speech::cli::read_transcripts(&tsv), Err(SpeechError::Adapt(m)) if m.contains("line 1")));
    std::fs::write(&tsv, "00002\tyes\n").expect("write");
    assert!(hri_speech::cli::read_transcripts(&tsv).is_err(), "a missing WAV");
}

#[test]
fn a_script_to_record_is_written_in_the_transcripts_form() {
    let work = tempfile::tempdir().expect("tempdir");
    let args = hri_speech::cli::AdaptArgs { transcripts: None, script: Some(40), labels: labels(), work: work.path().to_owned(), map: true, margin_calibration: true };
    hri_speech::cli::run(hri_speech::cli::SpeechCommand::Adapt(args)).expect("writes the script");
    let tsv = work.path().join("enroll").join("transcripts.tsv");
    let text = std::fs::read_to_string(&tsv).expect("the script");
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 40);
    assert!(lines[0].starts_with("01\t") && lines[39].starts_with("40\t"), "{lines:?}");
    assert!(text.contains("multimeter"), "the labels are in it");
    // Until the WAVs are recorded, adapting from it names the missing file.
    assert!(hri_speech::cli::read_transcripts(&tsv).is_err());
}
