//! The Speech actor: audio chunks on `keys::audio` (cut into utterances by the endpointer
//! unless the source marks the end), local audio (WAV, microphone) and typed text on
//! `keys::utterance_inject` become an `Utterance` on `keys::utterance` and an `IntentMsg` on
//! `keys::intent`. A `ModelUpdate` on `keys::model_update` rebuilds the grammar with its labels.
//! With `self_adapt`, utterances the dialogue acted on as heard (`HeardRight` on
//! `keys::heard_right`) are kept and the acoustic model is adapted to them in the background.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use hri_bus::supervisor::ChildSpec;
use hri_bus::{Bus, Node, Publisher, StatusTask, Subscription};
use hri_protocol::envelope::now_ns;
use hri_protocol::{keys, AudioChunk, Intent, IntentMsg, ModelUpdate, Utterance, UtteranceSource};
use ractor::{Actor, ActorProcessingErr, ActorRef, RpcReplyPort};
use serde::{Deserialize, Serialize};
use tracing::{info, info_span, warn, Instrument};

use crate::audio::{Endpointer, Pcm, VadConfig};
use crate::intent::{clean_text, parse};
use crate::mic::MicConfig;
use crate::adapt::AdaptReport;
use crate::recognizer::{snr_db, Recognition, Recognizer, RecognizerConfig};
use crate::self_adapt::{adapt_in, HeardStore, SelfAdaptConfig};
use crate::SpeechError;

/// Configuration of the Speech actor (the `[speech]` table of a role file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpeechConfig {
    pub recognizer: RecognizerConfig,
    pub vad: VadConfig,
    /// Labels in the grammar until the first `ModelUpdate`.
    pub labels: Vec<String>,
    /// Labels the person may teach, kept in the grammar beside the model's classes: a
    /// closed-vocabulary recogniser cannot hear "this is a multimeter" before it knows the word.
    pub teachable: Vec<String>,
    /// Decode `AudioChunk`s from the bus (a microphone on another machine).
    pub bus_audio: bool,
    /// A local ALSA microphone (needs the `alsa` cargo feature and `arecord`).
    pub mic: Option<MicConfig>,
    /// Period of the status publication, ms.
    pub status_period_ms: u64,
    /// Adapting the acoustic model to what the dialogue heard right.
    pub self_adapt: SelfAdaptConfig,
}

impl Default for SpeechConfig {
    fn default() -> Self {
        Self {
            recognizer: RecognizerConfig::default(),
            vad: VadConfig::default(),
            labels: Vec::new(),
            teachable: Vec::new(),
            bus_audio: true,
            mic: None,
            status_period_ms: 1000,
            self_adapt: SelfAdaptConfig::default(),
        }
    }
}

/// Counters of the actor since it started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SpeechStats {
    /// Utterances decoded from audio.
    pub decoded: u64,
    /// Typed or simulated utterances.
    pub injected: u64,
    /// Intents published as `NotUnderstood` (audio and text).
    pub not_understood: u64,
    /// Audio whose grammar match was rejected for low confidence.
    pub rejected: u64,
    /// Audio with no path through the grammar.
    pub no_match: u64,
    pub decode_errors: u64,
    /// Grammar rebuilds from `ModelUpdate`s.
    pub grammar_updates: u64,
    /// Chunks dropped because their stream changed sample rate or skipped.
    pub audio_resets: u64,
    /// `HeardRight`s received; of them, for an utterance no longer (or never) held; utterances
    /// kept for adaptation; writes to the store that failed.
    pub heard_right: u64,
    pub heard_right_unknown: u64,
    /// `HeardWrong`s received; of them, utterances dropped from the store or from those awaiting
    /// a `HeardRight` (a misheard command the person took back is not adapted to).
    pub heard_wrong: u64,
    pub dropped_wrong: u64,
    pub kept: u64,
    pub store_errors: u64,
    /// Lines of the store left out when it was opened (malformed, or their WAV missing).
    pub store_skipped: u64,
    /// Adaptations done and failed; adapted models loaded (at start or swapped in) and those
    /// that would not load (the shipped model kept).
    pub adaptations: u64,
    pub adapt_failures: u64,
    pub adapted_loaded: u64,
    pub adapted_refused: u64,
}

/// Messages of the Speech actor.
pub enum SpeechMsg {
    Inject(Utterance),
    Chunk(AudioChunk),
    /// A whole utterance from a local source (WAV file, simulator), decoded as is.
    Audio(Pcm),
    /// Samples from the local microphone, endpointed like a bus stream.
    Mic(Pcm),
    Model(ModelUpdate),
    Stats(RpcReplyPort<SpeechStats>),
    /// The labels now in the grammar.
    Labels(RpcReplyPort<Vec<String>>),
    /// The dialogue acted on this utterance as heard.
    HeardRight(u64),
    /// The person took back what the dialogue did on this utterance.
    HeardWrong(u64),
    /// A background adaptation ended.
    Adapted(Box<Result<(Recognizer, AdaptReport), SpeechError>>),
}

/// Arguments: everything a (re)start needs.
pub struct SpeechArgs {
    pub bus: Bus,
    pub cfg: SpeechConfig,
}

struct Stream {
    rate: u32,
    next_seq: u64,
    ep: Endpointer,
}

pub struct SpeechState {
    cfg: SpeechConfig,
    recognizer: Arc<Mutex<Recognizer>>,
    utterances: Publisher<Utterance>,
    intents: Publisher<IntentMsg>,
    streams: HashMap<u32, Stream>,
    mic_ep: Option<Endpointer>,
    next_id: u64,
    model_version: Option<u64>,
    stats: SpeechStats,
    /// With `self_adapt`: the kept utterances, the recent ones awaiting a `HeardRight` (id,
    /// audio, words heard), whether an adaptation runs, and its generation.
    store: Option<HeardStore>,
    recent: VecDeque<(u64, Pcm, String)>,
    adapting: bool,
    generation: u64,
    _mic: Option<crate::mic::Mic>,
    _node: Node,
    _subs: Vec<Subscription>,
    _alive: zenoh::liveliness::LivelinessToken,
    _status: StatusTask,
}

/// The Speech actor.
pub struct SpeechActor;

/// The actor's name: its key segment, status key and liveliness token.
pub const ACTOR_NAME: &str = "speech";

/// Supervisor entry for the Speech actor.
pub fn child_spec(bus: Bus, cfg: SpeechConfig) -> ChildSpec {
    ChildSpec::new(ACTOR_NAME, move || (SpeechActor, SpeechArgs { bus: bus.clone(), cfg: cfg.clone() }))
}

/// Stream id of the local microphone in logs.
const MIC_STREAM: u32 = u32::MAX;

impl SpeechState {
    async fn publish(&mut self, id: u64, text: String, source: UtteranceSource, intent: Intent) {
        if matches!(intent, Intent::NotUnderstood { .. }) {
            self.stats.not_understood += 1;
        }
        info!(id, text = %text, intent = ?intent, "intent");
        let utt = Utterance { id, text: text.clone(), source };
        if let Err(e) = self.utterances.publish(&utt).await {
            warn!(id, error = %e, "Utterance not published");
        }
        if let Err(e) = self.intents.publish(&IntentMsg { utterance_id: id, text, intent, source }).await {
            warn!(id, error = %e, "IntentMsg not published");
        }
    }

    fn fresh_id(&mut self) -> u64 {
        self.next_id += 1;
        self.next_id
    }

    async fn decode(&mut self, pcm: Pcm, stream: u32) {
        let id = self.fresh_id();
        let span = info_span!("decode", id, stream, audio_s = pcm.duration_s());
        let rec = self.recognizer.clone();
        let snr_db = snr_db(&pcm.samples, pcm.sample_rate);
        let result = tokio::task::spawn_blocking(move || {
            let r = rec.lock().unwrap_or_else(|p| p.into_inner()).recognize(&pcm);
            r.map(|r| (r, pcm))
        })
        .instrument(span)
        .await;
        self.stats.decoded += 1;
        let recognition = match result {
            Ok(Ok((r, pcm))) => {
                if let (Some(_), Recognition::Heard { text, .. }) = (&self.store, &r) {
                    if self.recent.len() >= self.cfg.self_adapt.recent.max(1) {
                        self.recent.pop_front();
                    }
                    self.recent.push_back((id, pcm, text.clone()));
                }
                r
            }
            Ok(Err(e)) => {
                self.stats.decode_errors += 1;
                warn!(id, error = %e, "decoding failed");
                return;
            }
            Err(e) => {
                self.stats.decode_errors += 1;
                warn!(id, error = %e, "decoding task failed");
                return;
            }
        };
        let (text, confidence, margin) = match &recognition {
            Recognition::Heard { text, confidence, margin, .. } => (text.clone(), *confidence, *margin),
            Recognition::Rejected { text, confidence } => {
                self.stats.rejected += 1;
                (text.clone(), *confidence, None)
            }
            Recognition::NoMatch => {
                self.stats.no_match += 1;
                (String::new(), 0.0, None)
            }
        };
        let intent = recognition.intent();
        let margin = margin.filter(|m| m.is_finite()).map(|m| m.clamp(-1e4, 1e4));
        self.publish(id, text, UtteranceSource::Speech { confidence: confidence.clamp(0.0, 1.0), margin, snr_db }, intent).await;
    }

    /// Keeps utterance `id`, heard right, and adapts again when `self_adapt.every` are new.
    fn heard_right(&mut self, myself: &ActorRef<SpeechMsg>, id: u64) {
        let Some(store) = self.store.as_mut() else { return };
        self.stats.heard_right += 1;
        let Some((_, pcm, words)) = self.recent.iter().position(|(i, ..)| *i == id).and_then(|k| self.recent.remove(k)) else {
            self.stats.heard_right_unknown += 1;
            return;
        };
        if let Err(e) = store.add(id, &pcm, &words) {
            self.stats.store_errors += 1;
            warn!(id, error = %e, "utterance not kept for adaptation");
            return;
        }
        self.stats.kept += 1;
        let sa = &self.cfg.self_adapt;
        if store.since_adapt < sa.every || self.adapting {
            return;
        }
        store.since_adapt = 0;
        self.adapting = true;
        self.generation += 1;
        let (dir, utterances, generation) = (store.dir().to_owned(), store.snapshot(), self.generation);
        let mut acfg = sa.adapt.clone();
        acfg.map = utterances.len() >= sa.map_after;
        let base = self.cfg.recognizer.clone();
        let labels = self.recognizer.lock().unwrap_or_else(|p| p.into_inner()).labels().to_vec();
        let (me, span) = (myself.clone(), info_span!("self_adapt", generation, utterances = utterances.len(), map = acfg.map));
        info!(parent: &span, "adapting the acoustic model to what the dialogue heard right");
        tokio::task::spawn_blocking(move || {
            let _g = span.enter();
            let started = std::time::Instant::now();
            let result = adapt_in(&dir, generation, &base, &labels, &utterances, &acfg);
            info!(elapsed_s = started.elapsed().as_secs_f64(), ok = result.is_ok(), "adaptation ended");
            let _ = me.cast(SpeechMsg::Adapted(Box::new(result)));
        });
    }

    /// Drops utterance `id` from the store (or from those awaiting a `HeardRight`, should it come
    /// late): the next adaptation leaves it out.
    fn heard_wrong(&mut self, id: u64) {
        let Some(store) = self.store.as_mut() else { return };
        self.stats.heard_wrong += 1;
        if let Some(k) = self.recent.iter().position(|(i, ..)| *i == id) {
            self.recent.remove(k);
            self.stats.dropped_wrong += 1;
        }
        match store.remove(id) {
            Ok(true) => {
                self.stats.dropped_wrong += 1;
                info!(id, "utterance taken back by the person: no longer adapted to");
            }
            Ok(false) => {}
            Err(e) => {
                self.stats.store_errors += 1;
                warn!(id, error = %e, "taken-back utterance not dropped from the store");
            }
        }
    }

    /// Swaps in an adapted recogniser, with the grammar's labels as they are now.
    async fn adapted(&mut self, result: Result<(Recognizer, AdaptReport), SpeechError>) {
        self.adapting = false;
        let (mut rec, report) = match result {
            Ok(r) => r,
            Err(e) => {
                self.stats.adapt_failures += 1;
                warn!(error = %e, "adaptation failed; the model in use is kept");
                return;
            }
        };
        let labels = self.recognizer.lock().unwrap_or_else(|p| p.into_inner()).labels().to_vec();
        let relabelled = tokio::task::spawn_blocking(move || {
            if rec.labels() != labels.as_slice() {
                rec.set_labels(&labels)?;
            }
            Ok::<_, SpeechError>(rec)
        })
        .await;
        match relabelled {
            Ok(Ok(rec)) => {
                let margin_scale = rec.margin_scale();
                *self.recognizer.lock().unwrap_or_else(|p| p.into_inner()) = rec;
                self.stats.adaptations += 1;
                self.stats.adapted_loaded += 1;
                info!(utterances = report.utterances, aligned = report.aligned, audio_s = report.audio_s, map = report.model.is_some(), margin_scale, "adapted acoustic model in use");
            }
            Ok(Err(e)) => {
                self.stats.adapt_failures += 1;
                warn!(error = %e, "adapted model's grammar not rebuilt; the model in use is kept");
            }
            Err(e) => {
                self.stats.adapt_failures += 1;
                warn!(error = %e, "adaptation task failed");
            }
        }
    }

    async fn chunk(&mut self, c: AudioChunk) {
        let vad = self.cfg.vad.clone();
        let stream = self.streams.entry(c.stream_id).or_insert_with(|| Stream { rate: c.sample_rate, next_seq: c.seq, ep: Endpointer::new(vad.clone(), c.sample_rate) });
        if stream.rate != c.sample_rate || c.seq < stream.next_seq {
            // A new or restarted source: what was buffered belongs to another stream.
            *stream = Stream { rate: c.sample_rate, next_seq: c.seq, ep: Endpointer::new(vad, c.sample_rate) };
            self.stats.audio_resets += 1;
        }
        stream.next_seq = c.seq.saturating_add(1);
        let rate = stream.rate;
        let mut done = stream.ep.push(&c.samples);
        if c.end_of_utterance {
            done.extend(stream.ep.flush());
        }
        for samples in done {
            self.decode(Pcm { sample_rate: rate, samples }, c.stream_id).await;
        }
    }
}

/// The store of `cfg.self_adapt` and the adapted model it names, when enabled; a store that
/// cannot be opened or a `current` that cannot be read is warned about and left out.
fn open_store(cfg: &SpeechConfig, stats: &mut SpeechStats) -> (Option<HeardStore>, Option<RecognizerConfig>) {
    let sa = &cfg.self_adapt;
    if !sa.enabled {
        return (None, None);
    }
    let store = match HeardStore::open(&sa.dir, sa.keep, sa.per_sentence) {
        Ok((s, skipped)) => {
            stats.store_skipped = skipped as u64;
            if skipped > 0 {
                warn!(dir = %sa.dir.display(), skipped, "lines of the adaptation store left out (malformed or their WAV missing)");
            }
            s
        }
        Err(e) => {
            stats.store_errors += 1;
            warn!(dir = %sa.dir.display(), error = %e, "adaptation store not opened; not adapting");
            return (None, None);
        }
    };
    let adapted = match store.current(&cfg.recognizer) {
        Ok(a) => a,
        Err(e) => {
            stats.adapted_refused += 1;
            warn!(error = %e, "the adapted model is not named right; the shipped one is used");
            None
        }
    };
    info!(dir = %sa.dir.display(), kept = store.len(), adapted = adapted.is_some(), "adapting to what the dialogue hears right");
    (Some(store), adapted)
}

/// `labels` and then the teachable ones it does not have yet.
fn with_teachable(mut labels: Vec<String>, teachable: &[String]) -> Vec<String> {
    for t in teachable {
        if !labels.contains(t) {
            labels.push(t.clone());
        }
    }
    labels
}

impl Actor for SpeechActor {
    type Msg = SpeechMsg;
    type State = SpeechState;
    type Arguments = SpeechArgs;

    async fn pre_start(&self, myself: ActorRef<SpeechMsg>, args: SpeechArgs) -> Result<SpeechState, ActorProcessingErr> {
        let cfg = args.cfg;
        cfg.self_adapt.validate()?;
        let mut stats = SpeechStats::default();
        let (store, adapted) = open_store(&cfg, &mut stats);
        let (rc, labels) = (cfg.recognizer.clone(), with_teachable(cfg.labels.clone(), &cfg.teachable));
        let (recognizer, loaded) = tokio::task::spawn_blocking(move || {
            // The last adapted model, or the shipped one when there is none or it will not load.
            if let Some(a) = adapted {
                match Recognizer::new(&a, &labels) {
                    Ok(r) => return Ok((r, Some(true))),
                    Err(e) => warn!(error = %e, hmm = %a.decoder.hmm.display(), "the adapted model will not load; the shipped one is used"),
                }
                return Recognizer::new(&rc, &labels).map(|r| (r, Some(false)));
            }
            Recognizer::new(&rc, &labels).map(|r| (r, None))
        })
        .await??;
        match loaded {
            Some(true) => stats.adapted_loaded += 1,
            Some(false) => stats.adapted_refused += 1,
            None => {}
        }
        info!(labels = recognizer.labels().len(), "speech starting");
        let node = args.bus.node(ACTOR_NAME)?;
        let robot = node.robot().clone();
        let utterances = node.publisher(&keys::utterance(&robot)).await?;
        let intents = node.publisher(&keys::intent(&robot)).await?;
        let mut subs = vec![
            node.subscribe(&keys::utterance_inject(&robot), myself.clone(), |env| SpeechMsg::Inject(env.body)).await?,
            node.subscribe(&keys::model_update(&robot), myself.clone(), |env| SpeechMsg::Model(env.body)).await?,
        ];
        if store.is_some() {
            subs.push(node.subscribe(&keys::heard_right(&robot), myself.clone(), |env| SpeechMsg::HeardRight(env.body.utterance_id)).await?);
            subs.push(node.subscribe(&keys::heard_wrong(&robot), myself.clone(), |env| SpeechMsg::HeardWrong(env.body.utterance_id)).await?);
        }
        if cfg.bus_audio {
            subs.push(node.subscribe(&keys::audio(&robot), myself.clone(), |env| SpeechMsg::Chunk(env.body)).await?);
        }
        let mic = match &cfg.mic {
            Some(m) => {
                let me = myself.clone();
                Some(crate::mic::Mic::start(m, move |pcm| me.cast(SpeechMsg::Mic(pcm)).is_ok())?)
            }
            None => None,
        };
        let mic_ep = cfg.mic.as_ref().map(|m| Endpointer::new(cfg.vad.clone(), m.sample_rate));
        let alive = node.alive().await?;
        let status = node.spawn_status(Duration::from_millis(cfg.status_period_ms.max(50))).await?;
        Ok(SpeechState {
            cfg,
            recognizer: Arc::new(Mutex::new(recognizer)),
            utterances,
            intents,
            streams: HashMap::new(),
            mic_ep,
            // Ids from the clock, so a restarted actor does not reuse its predecessor's.
            next_id: now_ns() / 1_000,
            model_version: None,
            stats,
            store,
            recent: VecDeque::new(),
            adapting: false,
            generation: now_ns() / 1_000,
            _mic: mic,
            _node: node,
            _subs: subs,
            _alive: alive,
            _status: status,
        })
    }

    async fn handle(&self, myself: ActorRef<SpeechMsg>, msg: SpeechMsg, state: &mut SpeechState) -> Result<(), ActorProcessingErr> {
        match msg {
            SpeechMsg::Inject(u) => {
                state.stats.injected += 1;
                let text = clean_text(&u.text);
                let intent = parse(&text);
                state.publish(u.id, text, u.source, intent).await;
            }
            SpeechMsg::Chunk(c) => state.chunk(c).await,
            SpeechMsg::Audio(pcm) => state.decode(pcm, 0).await,
            SpeechMsg::Mic(pcm) => {
                let done = state.mic_ep.as_mut().map(|ep| ep.push(&pcm.samples)).unwrap_or_default();
                for samples in done {
                    state.decode(Pcm { sample_rate: pcm.sample_rate, samples }, MIC_STREAM).await;
                }
            }
            SpeechMsg::Model(update) => {
                if state.model_version.is_some_and(|v| v >= update.version) {
                    return Ok(());
                }
                let labels = with_teachable(update.classes.iter().filter(|c| c.id != 0).map(|c| c.name.clone()).collect(), &state.cfg.teachable);
                let rec = state.recognizer.clone();
                let span = info_span!("grammar_update", version = update.version, labels = labels.len());
                let report = tokio::task::spawn_blocking(move || rec.lock().unwrap_or_else(|p| p.into_inner()).set_labels(&labels))
                    .instrument(span)
                    .await;
                match report {
                    Ok(Ok(r)) => {
                        state.stats.grammar_updates += 1;
                        state.model_version = Some(update.version);
                        info!(version = update.version, labels = ?r.labels, added = r.added_words.len(), dropped = ?r.dropped, "grammar rebuilt");
                    }
                    Ok(Err(e)) => warn!(version = update.version, error = %e, "grammar not rebuilt; keeping the previous one"),
                    Err(e) => warn!(version = update.version, error = %e, "grammar task failed"),
                }
            }
            SpeechMsg::HeardRight(id) => state.heard_right(&myself, id),
            SpeechMsg::HeardWrong(id) => state.heard_wrong(id),
            SpeechMsg::Adapted(result) => state.adapted(*result).await,
            SpeechMsg::Stats(reply) => {
                let _ = reply.send(state.stats);
            }
            SpeechMsg::Labels(reply) => {
                let labels = state.recognizer.lock().unwrap_or_else(|p| p.into_inner()).labels().to_vec();
                let _ = reply.send(labels);
            }
        }
        Ok(())
    }
}
