//! The Tts actor alone, with a MockPeer over real Zenoh: Say in, Spoken out; queueing,
//! interrupts, Stop, failures and garbage.

use std::time::{Duration, Instant};

use hri_bus::{config, Bus, MockPeer};
use hri_protocol::{keys, Intent, IntentMsg, RobotId, Say, SpokenOutcome, UtteranceSource};
use hri_tts::{Engine, SinkConfig, TtsActor, TtsArgs, TtsConfig, TtsMsg, VoiceConfig};
use ractor::{Actor, ActorRef};

const WAIT: Duration = Duration::from_secs(20);

async fn setup(robot: &str, cfg: TtsConfig) -> (MockPeer, ActorRef<TtsMsg>) {
    let robot = RobotId::new(robot).expect("robot");
    let port = config::free_tcp_port().expect("port");
    let bus = Bus::open(config::loopback_peer(Some(port), &[]).expect("config"), robot.clone()).await.expect("bus");
    let mock = MockPeer::connect_loopback(port, robot).await.expect("mock");
    let (actor, _) = Actor::spawn(None, TtsActor, TtsArgs { bus, cfg }).await.expect("spawn tts");
    (mock, actor)
}

fn say(id: u64, text: &str, interrupt: bool) -> Say {
    Say { id, text: text.into(), interrupt }
}

fn espeak() -> TtsConfig {
    TtsConfig { voice: VoiceConfig { engine: Engine::EspeakNg, ..VoiceConfig::default() }, sink: SinkConfig::Null, ..TtsConfig::default() }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn festival_say_gives_spoken_after_the_audio_time() {
    let dir = tempfile::tempdir().expect("tmp");
    let cfg = TtsConfig { sink: SinkConfig::File { dir: dir.path().to_owned() }, ..TtsConfig::default() };
    let (mock, _actor) = setup("tts-say", cfg).await;
    let r = mock.robot().clone();
    let mut spoken = mock.expect(&keys::spoken(&r)).await.expect("expect");
    let t0 = Instant::now();
    mock.publish(&keys::say(&r), &say(1, "I learned multimeter", false)).await.expect("say");
    let s = spoken.next(WAIT).await.expect("spoken").body;
    assert_eq!((s.id, s.text.as_str(), &s.outcome), (1, "I learned multimeter", &SpokenOutcome::Done));
    assert!(s.duration_s > 0.6 && s.duration_s < 4.0, "{} s for four words", s.duration_s);
    assert!(t0.elapsed().as_secs_f32() >= s.duration_s * 0.95, "the sink takes the audio's real time");
    let wav = std::fs::read(dir.path().join("say-1.wav")).expect("wav written");
    let audio = hri_tts::Audio::from_wav(&wav).expect("wav");
    assert!((audio.duration_s() as f32 - s.duration_s).abs() < 0.01);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn queued_in_order_and_interrupt_cuts_and_flushes() {
    let (mock, _actor) = setup("tts-queue", espeak()).await;
    let r = mock.robot().clone();
    let mut spoken = mock.expect(&keys::spoken(&r)).await.expect("expect");
    mock.publish(&keys::say(&r), &say(1, "one", false)).await.expect("say");
    mock.publish(&keys::say(&r), &say(2, "two", false)).await.expect("say");
    let a = spoken.next(WAIT).await.expect("first").body;
    let b = spoken.next(WAIT).await.expect("second").body;
    assert_eq!((a.id, &a.outcome, b.id, &b.outcome), (1, &SpokenOutcome::Done, 2, &SpokenOutcome::Done));

    let long = "I see a cup, a cell phone, a rubik's cube, a screwdriver, a book and an apple on the table";
    mock.publish(&keys::say(&r), &say(10, long, false)).await.expect("say");
    mock.publish(&keys::say(&r), &say(11, "queued behind", false)).await.expect("say");
    tokio::time::sleep(Duration::from_millis(800)).await;
    mock.publish(&keys::say(&r), &say(12, "stopping", true)).await.expect("say");
    let mut got = Vec::new();
    for _ in 0..3 {
        let s = spoken.next(WAIT).await.expect("spoken").body;
        got.push((s.id, s.outcome, s.duration_s));
    }
    assert_eq!(got[0].0, 11, "{got:?}");
    assert_eq!((got[0].1.clone(), got[0].2), (SpokenOutcome::Interrupted, 0.0));
    assert_eq!((got[1].0, &got[1].1), (10, &SpokenOutcome::Interrupted), "{got:?}");
    assert!(got[1].2 < 4.0, "cut off early: {got:?}");
    assert_eq!((got[2].0, &got[2].1), (12, &SpokenOutcome::Done), "{got:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stop_intent_silences_and_failures_are_reported() {
    let (mock, actor) = setup("tts-stop", espeak()).await;
    let r = mock.robot().clone();
    let mut spoken = mock.expect(&keys::spoken(&r)).await.expect("expect");
    mock.publish(&keys::say(&r), &say(5, "this sentence is long enough to be stopped in the middle of it", false)).await.expect("say");
    tokio::time::sleep(Duration::from_millis(500)).await;
    mock.publish(&keys::intent(&r), &IntentMsg { utterance_id: 1, text: "stop".into(), intent: Intent::Stop, source: UtteranceSource::Typed }).await.expect("stop");
    let s = spoken.next(WAIT).await.expect("spoken").body;
    assert_eq!((s.id, &s.outcome), (5, &SpokenOutcome::Interrupted));

    mock.publish_raw(keys::say(&r).key(), b"\x00garbage".to_vec()).await.expect("raw");
    mock.publish(&keys::say(&r), &say(6, "still here", false)).await.expect("say");
    let s = spoken.next(WAIT).await.expect("spoken").body;
    assert_eq!((s.id, &s.outcome), (6, &SpokenOutcome::Done));
    let stats = ractor::call!(actor, TtsMsg::Stats).expect("stats");
    assert_eq!((stats.spoken, stats.interrupted), (1, 1));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn missing_synthesisers_give_failed() {
    let voice = VoiceConfig { text2wave: "/nonexistent/text2wave".into(), espeak: "/nonexistent/espeak-ng".into(), ..VoiceConfig::default() };
    let (mock, _actor) = setup("tts-fail", TtsConfig { voice, sink: SinkConfig::Null, ..TtsConfig::default() }).await;
    let r = mock.robot().clone();
    let mut spoken = mock.expect(&keys::spoken(&r)).await.expect("expect");
    mock.publish(&keys::say(&r), &say(9, "hello", false)).await.expect("say");
    let s = spoken.next(WAIT).await.expect("spoken").body;
    assert!(matches!(&s.outcome, SpokenOutcome::Failed { reason } if reason.contains("festival")), "{s:?}");
    assert_eq!(s.duration_s, 0.0);
}
