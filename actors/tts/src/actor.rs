//! The Tts actor: `Say` on `keys::say` is queued, synthesised and played; `Spoken` on
//! `keys::spoken` reports each sentence once it has finished, been interrupted or failed.
//!
//! Queueing: sentences play one at a time in arrival order; at most `max_queue` wait, a
//! further one fails at once ("queue full"). Interrupt: a `Say` with `interrupt` set cuts the
//! sentence playing now (its `Spoken` is `Interrupted` with the seconds played), drops every
//! waiting sentence (each `Interrupted`, 0 s) and is spoken next. With `stop_on_intent`, an
//! `Intent::Stop` on `keys::intent` does the same without a new sentence.

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Duration;

use hri_bus::supervisor::ChildSpec;
use hri_bus::{Bus, Node, Publisher, StatusTask, Subscription};
use hri_protocol::validate::fit_text;
use hri_protocol::{keys, Intent, IntentMsg, Say, Spoken, SpokenOutcome};
use ractor::{Actor, ActorProcessingErr, ActorRef, RpcReplyPort};
use serde::{Deserialize, Serialize};
use tokio::sync::oneshot;
use tracing::{info, info_span, warn, Instrument};

use crate::sink::{Sink, SinkConfig};
use crate::synth::{synthesize, VoiceConfig};

/// Configuration of the Tts actor (the `[tts]` table of a role file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TtsConfig {
    pub voice: VoiceConfig,
    pub sink: SinkConfig,
    /// Sentences allowed to wait behind the one playing.
    pub max_queue: usize,
    /// Fall silent on `Intent::Stop` from the speech actor.
    pub stop_on_intent: bool,
    /// Period of the status publication, ms.
    pub status_period_ms: u64,
}

impl Default for TtsConfig {
    fn default() -> Self {
        Self { voice: VoiceConfig::default(), sink: SinkConfig::default(), max_queue: 16, stop_on_intent: true, status_period_ms: 1000 }
    }
}

/// Counters of the actor since it started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TtsStats {
    pub spoken: u64,
    pub interrupted: u64,
    pub failed: u64,
    /// Sentences Festival failed on and espeak-ng spoke.
    pub fallbacks: u64,
}

/// Messages of the Tts actor.
pub enum TtsMsg {
    Say(Say),
    Intent(IntentMsg),
    /// A playback task ended.
    Finished { generation: u64, say: Say, outcome: SpokenOutcome, duration_s: f32, fell_back: bool },
    Stats(RpcReplyPort<TtsStats>),
}

/// Arguments: everything a (re)start needs.
pub struct TtsArgs {
    pub bus: Bus,
    pub cfg: TtsConfig,
}

pub struct TtsState {
    cfg: TtsConfig,
    sink: Arc<Sink>,
    spoken: Publisher<Spoken>,
    queue: VecDeque<Say>,
    /// The sentence playing now and the sender that cuts it off (taken once used; the slot
    /// stays occupied until its task reports `Finished`).
    playing: Option<(u64, Option<oneshot::Sender<()>>)>,
    /// Numbers playbacks, so a late `Finished` is matched to its own.
    generation: u64,
    stats: TtsStats,
    _node: Node,
    _subs: Vec<Subscription>,
    _alive: zenoh::liveliness::LivelinessToken,
    _status: StatusTask,
}

/// The Tts actor.
pub struct TtsActor;

/// The actor's name: its key segment, status key and liveliness token.
pub const ACTOR_NAME: &str = "tts";

/// Supervisor entry for the Tts actor.
pub fn child_spec(bus: Bus, cfg: TtsConfig) -> ChildSpec {
    ChildSpec::new(ACTOR_NAME, move || (TtsActor, TtsArgs { bus: bus.clone(), cfg: cfg.clone() }))
}

impl TtsState {
    async fn publish(&mut self, say: &Say, outcome: SpokenOutcome, duration_s: f32) {
        match &outcome {
            SpokenOutcome::Done => self.stats.spoken += 1,
            SpokenOutcome::Interrupted => self.stats.interrupted += 1,
            SpokenOutcome::Failed { .. } => self.stats.failed += 1,
        }
        let msg = Spoken { id: say.id, text: say.text.clone(), outcome, duration_s: duration_s.clamp(0.0, 3600.0) };
        if let Err(e) = self.spoken.publish(&msg).await {
            warn!(id = say.id, error = %e, "Spoken not published");
        }
    }

    async fn drop_queue(&mut self) {
        while let Some(s) = self.queue.pop_front() {
            self.publish(&s, SpokenOutcome::Interrupted, 0.0).await;
        }
    }

    fn cancel_current(&mut self) {
        if let Some(cancel) = self.playing.as_mut().and_then(|(_, c)| c.take()) {
            let _ = cancel.send(());
        }
    }

    fn start_next(&mut self, myself: &ActorRef<TtsMsg>) {
        if self.playing.is_some() {
            return;
        }
        let Some(say) = self.queue.pop_front() else { return };
        let (tx, rx) = oneshot::channel();
        self.generation += 1;
        let generation = self.generation;
        self.playing = Some((generation, Some(tx)));
        let voice = self.cfg.voice.clone();
        let sink = self.sink.clone();
        let me = myself.clone();
        let span = info_span!("say", id = say.id);
        tokio::spawn(
            async move {
                let text = say.text.clone();
                let v = voice.clone();
                let synth = tokio::task::spawn_blocking(move || synthesize(&v, &text)).await;
                let preferred = voice.engine;
                let (outcome, duration_s, fell_back) = match synth {
                    Ok(Ok(speech)) => {
                        info!(engine = speech.engine.name(), synth_s = speech.synth_s, audio_s = speech.audio.duration_s(), "synthesised");
                        let fell_back = speech.engine != preferred;
                        match sink.play(say.id, &speech.audio, rx).await {
                            Ok(p) if p.interrupted => (SpokenOutcome::Interrupted, p.secs as f32, fell_back),
                            Ok(p) => (SpokenOutcome::Done, p.secs as f32, fell_back),
                            Err(e) => (SpokenOutcome::Failed { reason: fit_text(&e.to_string()) }, 0.0, fell_back),
                        }
                    }
                    Ok(Err(e)) => (SpokenOutcome::Failed { reason: fit_text(&e.to_string()) }, 0.0, false),
                    Err(e) => (SpokenOutcome::Failed { reason: fit_text(&format!("synthesis task: {e}")) }, 0.0, false),
                };
                let _ = me.cast(TtsMsg::Finished { generation, say, outcome, duration_s, fell_back });
            }
            .instrument(span),
        );
    }
}

impl Actor for TtsActor {
    type Msg = TtsMsg;
    type State = TtsState;
    type Arguments = TtsArgs;

    async fn pre_start(&self, myself: ActorRef<TtsMsg>, args: TtsArgs) -> Result<TtsState, ActorProcessingErr> {
        let sink = Sink::from_config(&args.cfg.sink)?;
        info!(sink = sink.name(), engine = args.cfg.voice.engine.name(), "tts starting");
        let node = args.bus.node(ACTOR_NAME)?;
        let robot = node.robot().clone();
        let spoken = node.publisher(&keys::spoken(&robot)).await?;
        let mut subs = vec![node.subscribe(&keys::say(&robot), myself.clone(), |env| TtsMsg::Say(env.body)).await?];
        if args.cfg.stop_on_intent {
            subs.push(node.subscribe(&keys::intent(&robot), myself.clone(), |env| TtsMsg::Intent(env.body)).await?);
        }
        let alive = node.alive().await?;
        let status = node.spawn_status(Duration::from_millis(args.cfg.status_period_ms.max(50))).await?;
        Ok(TtsState {
            cfg: args.cfg,
            sink: Arc::new(sink),
            spoken,
            queue: VecDeque::new(),
            playing: None,
            generation: 0,
            stats: TtsStats::default(),
            _node: node,
            _subs: subs,
            _alive: alive,
            _status: status,
        })
    }

    async fn handle(&self, myself: ActorRef<TtsMsg>, msg: TtsMsg, state: &mut TtsState) -> Result<(), ActorProcessingErr> {
        match msg {
            TtsMsg::Say(say) => {
                tracing::debug!(id = say.id, interrupt = say.interrupt, queued = state.queue.len(), "say request");
                if say.interrupt {
                    state.drop_queue().await;
                    state.queue.push_back(say);
                    // When a sentence is playing, its Finished starts the new one.
                    state.cancel_current();
                    state.start_next(&myself);
                } else if state.queue.len() >= state.cfg.max_queue {
                    let reason = format!("queue full ({} waiting)", state.queue.len());
                    state.publish(&say, SpokenOutcome::Failed { reason }, 0.0).await;
                } else {
                    state.queue.push_back(say);
                    state.start_next(&myself);
                }
            }
            TtsMsg::Intent(IntentMsg { intent: Intent::Stop, .. }) => {
                state.drop_queue().await;
                state.cancel_current();
            }
            TtsMsg::Intent(_) => {}
            TtsMsg::Finished { generation, say, outcome, duration_s, fell_back } => {
                if fell_back {
                    state.stats.fallbacks += 1;
                }
                if state.playing.as_ref().is_some_and(|(g, _)| *g == generation) {
                    state.playing = None;
                }
                state.publish(&say, outcome, duration_s).await;
                state.start_next(&myself);
            }
            TtsMsg::Stats(reply) => {
                let _ = reply.send(state.stats);
            }
        }
        Ok(())
    }
}
