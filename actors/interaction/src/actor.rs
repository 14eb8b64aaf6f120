//! The Interaction actor: a thin shell around [`Dialogue`]. Bus messages become [`Event`]s,
//! [`Action`]s become bus messages; arm and pointing queries run in tasks whose answers come
//! back through the mailbox, so the actor never blocks on another actor.

use std::time::{Duration, Instant};

use hri_bus::supervisor::ChildSpec;
use hri_bus::{Bus, Node, Publisher, StatusTask, Subscription};
use hri_protocol::envelope::now_ns;
use hri_protocol::{keys, CollectRequest, HeardRight, HeardWrong, IntentMsg, InteractionState, Message, Say};
use ractor::{Actor, ActorProcessingErr, ActorRef};
use tracing::{debug, info, info_span, warn, Instrument, Span};

use crate::config::InteractionConfig;
use crate::fsm::{Action, Dialogue, Event, ModelInfo};
use crate::transcript;
use crate::words::ExchangeWords;
use crate::InteractionError;

/// The actor's name: its key segment, status key and liveliness token.
pub const ACTOR_NAME: &str = "interaction";

/// Messages of the interaction actor.
#[derive(Debug)]
pub enum InteractionMsg {
    /// Something for the dialogue: a bus message, a query's answer, or the clock's tick.
    Event(Event),
    /// A parsed utterance: its words are kept for the lesson's provenance, its intent handled.
    Heard(IntentMsg),
}

/// Arguments: everything a (re)started actor needs.
#[derive(Debug, Clone)]
pub struct InteractionArgs {
    pub bus: Bus,
    pub cfg: InteractionConfig,
}

/// Runs the dialogue of Fig. 1 on the bus.
#[derive(Debug, Default)]
pub struct InteractionActor;

/// What one incarnation of the actor holds.
pub struct InteractionActorState {
    node: Node,
    cfg: InteractionConfig,
    dialogue: Dialogue,
    started: Instant,
    say: Publisher<Say>,
    collect: Publisher<CollectRequest>,
    state: Publisher<InteractionState>,
    heard_right: Publisher<HeardRight>,
    heard_wrong: Publisher<HeardWrong>,
    span: (u64, Span),
    /// What the person said in the current exchange.
    words: ExchangeWords,
    _subs: Vec<Subscription>,
    _alive: zenoh::liveliness::LivelinessToken,
    _status: StatusTask,
    ticker: tokio::task::JoinHandle<()>,
}

/// How the supervisor (re)starts the interaction actor.
pub fn child_spec(bus: Bus, cfg: InteractionConfig) -> ChildSpec {
    ChildSpec::new(ACTOR_NAME, move || (InteractionActor, InteractionArgs { bus: bus.clone(), cfg: cfg.clone() }))
}

fn ev(e: Event) -> InteractionMsg {
    InteractionMsg::Event(e)
}

impl Actor for InteractionActor {
    type Msg = InteractionMsg;
    type State = InteractionActorState;
    type Arguments = InteractionArgs;

    async fn pre_start(&self, myself: ActorRef<Self::Msg>, args: InteractionArgs) -> Result<Self::State, ActorProcessingErr> {
        let InteractionArgs { bus, cfg } = args;
        cfg.validate()?;
        let node = bus.node(ACTOR_NAME).map_err(InteractionError::from)?;
        let r = bus.robot().clone();
        let me = myself.clone();
        let subs = vec![
            node.subscribe(&keys::intent(&r), me.clone(), |e| InteractionMsg::Heard(e.body)).await?,
            node.subscribe(&keys::detections(&r), me.clone(), |e| ev(Event::Detections(e.body))).await?,
            node.subscribe(&keys::model_update(&r), me.clone(), |e| ev(Event::Model(ModelInfo::from(&e.body)))).await?,
            node.subscribe(&keys::skeleton(&r), me.clone(), |e| ev(Event::Hand(e.body.hand))).await?,
            node.subscribe(&keys::spoken(&r), me.clone(), |e| ev(Event::Spoken(e.body))).await?,
            node.subscribe(&keys::arm_event(&r), me.clone(), |e| ev(Event::Arm(e.body))).await?,
            node.subscribe(&keys::collection_status(&r), me.clone(), |e| ev(Event::Collection(e.body))).await?,
            node.subscribe(&keys::learner_status(&r), me.clone(), |e| ev(Event::Learner(e.body))).await?,
        ];
        let say = node.publisher(&keys::say(&r)).await?;
        let collect = node.publisher(&keys::collect(&r)).await?;
        let state_pub = node.publisher(&keys::interaction_state(&r)).await?;
        let heard_right = node.publisher(&keys::heard_right(&r)).await?;
        let heard_wrong = node.publisher(&keys::heard_wrong(&r)).await?;
        let alive = node.alive().await?;
        let status = node.spawn_status(Duration::from_millis(cfg.status_period_ms)).await?;
        let ticker = myself.send_interval(Duration::from_millis(cfg.tick_ms), || ev(Event::Tick));
        // Ids unique across restarts, so a Spoken or reply meant for the last incarnation
        // never matches this one's waits.
        let mut dialogue = Dialogue::new(cfg.clone(), now_ns() / 1000);
        let actions = dialogue.start();
        let mut state = InteractionActorState {
            node,
            cfg,
            started: Instant::now(),
            say,
            collect,
            state: state_pub,
            heard_right,
            heard_wrong,
            span: (0, info_span!("interaction", request = 0u64)),
            words: ExchangeWords::default(),
            _subs: subs,
            _alive: alive,
            _status: status,
            ticker,
            dialogue,
        };
        execute(&myself, &mut state, actions).await;
        info!(robot = %r, "interaction ready");
        Ok(state)
    }

    async fn handle(&self, myself: ActorRef<Self::Msg>, msg: Self::Msg, st: &mut Self::State) -> Result<(), ActorProcessingErr> {
        let now = u64::try_from(st.started.elapsed().as_millis()).unwrap_or(u64::MAX);
        let event = match msg {
            InteractionMsg::Event(e) => e,
            InteractionMsg::Heard(m) => {
                st.words.heard(&m.text);
                Event::Heard { intent: m.intent, source: m.source, utterance: Some(m.utterance_id) }
            }
        };
        match &event {
            Event::Intent(i) => info!(intent = ?i, state = st.dialogue.state().name(), "heard"),
            Event::Heard { intent, source, .. } => info!(intent = ?intent, source = ?source, state = st.dialogue.state().name(), "heard"),
            _ => {}
        }
        let before = st.dialogue.request();
        let actions = st.dialogue.handle(now, event);
        st.words.dialogue_idle(st.dialogue.state().idle_like());
        let request = st.dialogue.request();
        if request != before {
            st.span = (request, info_span!("interaction", request));
        }
        let span = st.span.1.clone();
        execute(&myself, st, actions).instrument(span).await;
        Ok(())
    }

    async fn post_stop(&self, _myself: ActorRef<Self::Msg>, st: &mut Self::State) -> Result<(), ActorProcessingErr> {
        st.ticker.abort();
        info!(counters = ?st.dialogue.counters(), "interaction stopped");
        Ok(())
    }
}

/// Publishes `body`; a bus failure is logged, not fatal: the dialogue goes on.
async fn publish_or_warn<M: Message>(publisher: &Publisher<M>, body: &M) {
    if let Err(e) = publisher.publish(body).await {
        warn!(error = %e, message = M::NAME, "not published");
    }
}

/// Carries out the machine's actions: publishes, or starts a query task.
async fn execute(myself: &ActorRef<InteractionMsg>, st: &mut InteractionActorState, actions: Vec<Action>) {
    let r = st.node.robot().clone();
    for action in actions {
        match action {
            Action::Say(say) => {
                info!(id = say.id, text = %say.text, "say");
                publish_or_warn(&st.say, &say).await;
            }
            Action::Collect(mut c) => {
                c.words = st.words.text();
                info!(line = %transcript::collect_line(&c), words = %c.words, "collect");
                publish_or_warn(&st.collect, &c).await;
            }
            Action::State { name, detail } => {
                info!(state = name, detail = %detail, "state");
                let body = InteractionState { state: name.to_owned(), detail, since_ns: now_ns() };
                publish_or_warn(&st.state, &body).await;
            }
            Action::Arm(req) => {
                info!(request_id = req.request_id, command = ?req.command, "arm");
                let (id, timeout) = (req.request_id, st.cfg.timeouts.arm_reply_ms);
                query(st, myself, keys::arm_command(&r), req, timeout, "arm", move |result| Event::ArmReply { request_id: id, result });
            }
            Action::Classes(req) => {
                info!(request_id = req.request_id, command = ?req.command, "class registry");
                let (id, timeout) = (req.request_id, st.cfg.timeouts.classes_ms);
                query(st, myself, keys::classes(&r), req, timeout, "class registry", move |result| Event::Classes { request_id: id, result });
            }
            Action::HeardRight(utterance_id) => {
                debug!(utterance_id, "heard right");
                publish_or_warn(&st.heard_right, &HeardRight { utterance_id }).await;
            }
            Action::HeardWrong(utterance_id) => {
                debug!(utterance_id, "heard wrong");
                publish_or_warn(&st.heard_wrong, &HeardWrong { utterance_id }).await;
            }
            Action::Point(req) => {
                debug!(id = req.id, "pointing query");
                let (id, timeout) = (req.id, st.cfg.timeouts.pointing_ms);
                query(st, myself, keys::pointing(&r), req, timeout, "pointing", move |result| Event::Pointing { request_id: id, result });
            }
        }
    }
}

/// Queries `svc` in a task; the answer (or why there is none) comes back as the event `to` makes.
fn query<Q: hri_protocol::Message, R: hri_protocol::Message>(
    st: &InteractionActorState,
    myself: &ActorRef<InteractionMsg>,
    svc: hri_protocol::keys::Service<Q, R>,
    req: Q,
    timeout_ms: u64,
    what: &'static str,
    to: impl FnOnce(Result<R, String>) -> Event + Send + 'static,
) {
    let (node, me, timeout) = (st.node.clone(), myself.clone(), Duration::from_millis(timeout_ms));
    tokio::spawn(
        async move {
            let result = node.query(&svc, &req, timeout).await.map(|e| e.body).map_err(|e| e.to_string());
            if let Err(e) = &result {
                warn!(error = %e, "{what} query failed");
            }
            let _ = me.cast(ev(to(result)));
        }
        .in_current_span(),
    );
}
