//! The Speech actor alone, with a MockPeer over real Zenoh: typed text in, intent out; a
//! ModelUpdate that adds a label missing from cmudict, then real audio chunks naming it,
//! endpointed by the actor; gibberish gives NotUnderstood; garbage is counted, not fatal.

use crate::common;

use std::time::Duration;

use common::*;
use hri_bus::{config, Bus, MockPeer};
use hri_protocol::*;
use hri_speech::{SpeechActor, SpeechArgs, SpeechConfig, SpeechMsg};
use ractor::{Actor, ActorRef};

const WAIT: Duration = Duration::from_secs(20);

async fn setup(robot: &str) -> (MockPeer, ActorRef<SpeechMsg>) {
    setup_with(robot, &[]).await
}

async fn setup_with(robot: &str, teachable: &[&str]) -> (MockPeer, ActorRef<SpeechMsg>) {
    let robot = RobotId::new(robot).expect("robot");
    let port = config::free_tcp_port().expect("port");
    let bus = Bus::open(config::loopback_peer(Some(port), &[]).expect("config"), robot.clone()).await.expect("bus");
    let mock = MockPeer::connect_loopback(port, robot).await.expect("mock");
    let cfg = SpeechConfig {
        labels: vec!["cup".into(), "cell phone".into()],
        teachable: teachable.iter().map(|t| (*t).to_owned()).collect(),
        ..SpeechConfig::default()
    };
    let (actor, _) = Actor::spawn(None, SpeechActor, SpeechArgs { bus, cfg }).await.expect("spawn speech");
    (mock, actor)
}

/// A teachable label is in the grammar before the model has it (the person can say "this is
/// a multimeter" to teach it) and stays there when a model update without it arrives.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn teachable_labels_are_heard_before_they_are_learned() {
    let (mock, actor) = setup_with("speech-teachable", &["multimeter"]).await;
    let r = mock.robot().clone();
    let labels: Vec<String> = ractor::call!(actor, SpeechMsg::Labels).expect("labels");
    assert_eq!(labels, ["cell phone", "cup", "multimeter"]);
    let mut intents = mock.expect(&keys::intent(&r)).await.expect("expect");
    let voice = &voices()[2];
    for c in chunks(1, &render(voice, "this is a multimeter")) {
        mock.publish(&keys::audio(&r), &c).await.expect("chunk");
    }
    let i = intents.next(WAIT).await.expect("intent").body;
    assert_eq!(i.intent, Intent::ThisIs { label: "multimeter".into() }, "{i:?}");
    mock.publish(&keys::model_update(&r), &model_update(2, &["cup", "book"])).await.expect("update");
    assert_eq!(labels_once_with(&actor, "book").await, ["book", "cup", "multimeter"]);
}

/// The grammar's labels once they include `label` (or after 5 s, whatever they are then).
async fn labels_once_with(actor: &ActorRef<SpeechMsg>, label: &str) -> Vec<String> {
    let mut labels = Vec::new();
    for _ in 0..100 {
        labels = ractor::call!(actor, SpeechMsg::Labels).expect("labels");
        if labels.iter().any(|l| l == label) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    labels
}

fn model_update(version: u64, names: &[&str]) -> ModelUpdate {
    let classes: Vec<ClassInfo> =
        std::iter::once("background").chain(names.iter().copied()).enumerate().map(|(i, n)| ClassInfo { id: i as u32, name: n.into() }).collect();
    let rows = classes.len() as u32;
    ModelUpdate { version, classes, head: HeadWeights { rows, cols: 2, weight: vec![0.0; rows as usize * 2], bias: vec![0.0; rows as usize] }, trunk: "0123abcd".into(), epoch: 0, signature: Vec::new() }
}

/// Audio as a microphone would stream it: silence, the speech, silence, in 100 ms chunks.
fn chunks(stream_id: u32, pcm: &hri_speech::Pcm) -> Vec<AudioChunk> {
    let rate = pcm.sample_rate as usize;
    let mut all = vec![0i16; rate / 2];
    all.extend_from_slice(&pcm.samples);
    all.extend(vec![0i16; rate]);
    all.chunks(rate / 10)
        .enumerate()
        .map(|(i, c)| AudioChunk { stream_id, seq: i as u64, sample_rate: pcm.sample_rate, samples: c.to_vec(), end_of_utterance: false })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn typed_text_gives_the_same_intents_as_speech() {
    let (mock, _actor) = setup("speech-typed").await;
    let r = mock.robot().clone();
    let mut intents = mock.expect(&keys::intent(&r)).await.expect("expect");
    let mut utterances = mock.expect(&keys::utterance(&r)).await.expect("expect");
    let typed = Utterance { id: 42, text: "Could you bring me the cell phone, please?".into(), source: UtteranceSource::Typed };
    mock.publish(&keys::utterance_inject(&r), &typed).await.expect("inject");
    let i = intents.next(WAIT).await.expect("intent").body;
    assert_eq!((i.utterance_id, i.intent), (42, Intent::Bring { label: "cell phone".into() }));
    let u = utterances.next(WAIT).await.expect("utterance").body;
    assert_eq!((u.id, u.source), (42, UtteranceSource::Typed));

    let odd = Utterance { id: 43, text: "sing me a song".into(), source: UtteranceSource::Simulated };
    mock.publish(&keys::utterance_inject(&r), &odd).await.expect("inject");
    let i = intents.next(WAIT).await.expect("intent").body;
    assert_eq!(i.intent, Intent::NotUnderstood { text: "sing me a song".into() });
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn model_update_adds_multimeter_and_streamed_audio_is_recognised() {
    let (mock, actor) = setup("speech-audio").await;
    let r = mock.robot().clone();
    let mut intents = mock.expect(&keys::intent(&r)).await.expect("expect");
    mock.publish(&keys::model_update(&r), &model_update(3, &["cup", "cell phone", "multimeter"])).await.expect("update");
    assert_eq!(labels_once_with(&actor, "multimeter").await, ["cell phone", "cup", "multimeter"]);

    let voice = &voices()[0];
    for c in chunks(1, &render(voice, "bring me the multimeter")) {
        mock.publish(&keys::audio(&r), &c).await.expect("chunk");
    }
    let i = intents.next(WAIT).await.expect("intent").body;
    assert_eq!(i.intent, Intent::Bring { label: "multimeter".into() }, "{i:?}");

    let mut gibberish = chunks(2, &render(voice, "blorp fnargle zibbit wuzzle"));
    if let Some(last) = gibberish.last_mut() {
        last.end_of_utterance = true;
    }
    for c in gibberish {
        mock.publish(&keys::audio(&r), &c).await.expect("chunk");
    }
    let i = intents.next(WAIT).await.expect("intent").body;
    assert!(matches!(i.intent, Intent::NotUnderstood { .. }), "{i:?}");
    let stats = ractor::call!(actor, SpeechMsg::Stats).expect("stats");
    assert_eq!((stats.decoded, stats.not_understood, stats.grammar_updates), (2, 1, 1), "{stats:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_and_bad_messages_are_dropped_and_counted() {
    let (mock, actor) = setup("speech-garbage").await;
    let r = mock.robot().clone();
    let mut intents = mock.expect(&keys::intent(&r)).await.expect("expect");
    mock.publish_raw(keys::utterance_inject(&r).key(), vec![0xff; 64]).await.expect("raw");
    mock.publish_raw(keys::audio(&r).key(), vec![1, 2, 3]).await.expect("raw");
    let help = Utterance { id: 7, text: "help".into(), source: UtteranceSource::Typed };
    mock.publish(&keys::utterance_inject(&r), &help).await.expect("inject");
    assert_eq!(intents.next(WAIT).await.expect("intent").body.intent, Intent::Help);
    let stats = ractor::call!(actor, SpeechMsg::Stats).expect("stats");
    assert_eq!(stats.injected, 1);
}

/// Utterances the dialogue heard right are kept and, every `every`, the model is adapted to
/// them in the background and swapped in; the commands are still heard; a restarted actor loads
/// the adapted model; a `HeardRight` for an utterance not held is counted and changes nothing.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn utterances_heard_right_adapt_the_model_and_a_restart_loads_it() {
    let dir = tempfile::tempdir().expect("tempdir");
    let robot = RobotId::new("speech-self-adapt").expect("robot");
    let port = config::free_tcp_port().expect("port");
    let bus = Bus::open(config::loopback_peer(Some(port), &[]).expect("config"), robot.clone()).await.expect("bus");
    let mock = MockPeer::connect_loopback(port, robot.clone()).await.expect("mock");
    let store = dir.path().join("speech");
    let self_adapt = hri_speech::self_adapt::SelfAdaptConfig { enabled: true, dir: store.clone(), every: 3, map_after: 3, ..Default::default() };
    let cfg = SpeechConfig { labels: vec!["cup".into(), "cell phone".into()], self_adapt, ..SpeechConfig::default() };
    let (actor, handle) = Actor::spawn(None, SpeechActor, SpeechArgs { bus: bus.clone(), cfg: cfg.clone() }).await.expect("spawn speech");
    let mut intents = mock.expect(&keys::intent(&robot)).await.expect("expect");
    let voice = &voices()[0];
    let say = |text: &str| {
        let mut c = chunks(1, &render(voice, text));
        if let Some(last) = c.last_mut() {
            last.end_of_utterance = true;
        }
        c
    };
    mock.publish(&keys::heard_right(&robot), &HeardRight { utterance_id: 12345 }).await.expect("unknown");
    for (text, want) in [("bring me the cup", bring("cup")), ("yes", Intent::Yes), ("bring me the cell phone", bring("cell phone"))] {
        for c in say(text) {
            mock.publish(&keys::audio(&robot), &c).await.expect("chunk");
        }
        let i = intents.next(WAIT).await.expect("intent").body;
        assert_eq!(i.intent, want, "{i:?}");
        mock.publish(&keys::heard_right(&robot), &HeardRight { utterance_id: i.utterance_id }).await.expect("heard right");
    }
    let mut stats = ractor::call!(actor, SpeechMsg::Stats).expect("stats");
    for _ in 0..600 {
        if stats.adaptations + stats.adapt_failures > 0 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
        stats = ractor::call!(actor, SpeechMsg::Stats).expect("stats");
    }
    assert_eq!((stats.heard_right, stats.heard_right_unknown, stats.kept, stats.adaptations, stats.adapted_loaded), (4, 1, 3, 1, 1), "{stats:?}");
    let kept = std::fs::read_to_string(store.join("transcripts.tsv")).expect("transcripts");
    assert_eq!(kept.lines().map(|l| l.split('\t').nth(1).unwrap_or_default()).collect::<Vec<_>>(), ["bring me the cup", "yes", "bring me the cell phone"]);
    let current = std::fs::read_to_string(store.join("current")).expect("current");
    assert!(current.starts_with("hmm model-"), "{current:?}");
    // The adapted model hears the commands.
    for c in say("bring me the cup") {
        mock.publish(&keys::audio(&robot), &c).await.expect("chunk");
    }
    assert_eq!(intents.next(WAIT).await.expect("intent").body.intent, bring("cup"));
    // A restart loads it.
    actor.stop(None);
    handle.await.expect("stopped");
    let (again, _) = Actor::spawn(None, SpeechActor, SpeechArgs { bus, cfg }).await.expect("respawn speech");
    let stats = ractor::call!(again, SpeechMsg::Stats).expect("stats");
    assert_eq!((stats.adapted_loaded, stats.adapted_refused, stats.store_skipped), (1, 0, 0), "{stats:?}");
    for c in say("bring me the cell phone") {
        mock.publish(&keys::audio(&robot), &c).await.expect("chunk");
    }
    let i = intents.next(WAIT).await.expect("intent").body;
    assert_eq!(i.intent, bring("cell phone"));
    // Kept, then taken back by the person: dropped from the store; an unknown id changes nothing.
    let stats_when = |done: fn(&hri_speech::SpeechStats) -> bool| {
        let again = again.clone();
        async move {
            let mut stats = ractor::call!(again, SpeechMsg::Stats).expect("stats");
            for _ in 0..100 {
                if done(&stats) {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(50)).await;
                stats = ractor::call!(again, SpeechMsg::Stats).expect("stats");
            }
            stats
        }
    };
    mock.publish(&keys::heard_right(&robot), &HeardRight { utterance_id: i.utterance_id }).await.expect("heard right");
    assert_eq!(stats_when(|s| s.kept >= 1).await.kept, 1);
    mock.publish(&keys::heard_wrong(&robot), &HeardWrong { utterance_id: 999_999 }).await.expect("unknown");
    mock.publish(&keys::heard_wrong(&robot), &HeardWrong { utterance_id: i.utterance_id }).await.expect("heard wrong");
    let stats = stats_when(|s| s.heard_wrong >= 2).await;
    assert_eq!((stats.kept, stats.heard_wrong, stats.dropped_wrong), (1, 2, 1), "{stats:?}");
    let kept = std::fs::read_to_string(store.join("transcripts.tsv")).expect("transcripts");
    assert_eq!(kept.lines().count(), 3, "back to the three kept before: {kept}");
    assert!(!store.join(format!("u{}.wav", i.utterance_id)).exists());
}
