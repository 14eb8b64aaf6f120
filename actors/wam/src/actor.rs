//! The WamController actor: arm commands as queries on `keys::arm_command`, the arm's state
//! on `keys::arm_state` (125 Hz by default) and motion events on `keys::arm_event`.
//!
//! The control loop and its bookkeeping are in [`crate::runtime`]; this module is the bus
//! side that every restart rebuilds.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::RecvTimeoutError;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use hri_bus::supervisor::ChildSpec;
use hri_bus::{Bus, BusError, Publisher, StatusTask, Subscription};
use hri_protocol::{keys, ArmCommand, ArmReply, ArmRequest, Envelope};
use ractor::{Actor, ActorProcessingErr, ActorRef, RpcReplyPort};
use tracing::{debug, info, info_span, warn, Instrument};

use crate::config::WamActorConfig;
use crate::control::{ArmState, ControllerOutputs};
use crate::error::WamError;
use crate::runtime::{SharedController, WamRuntime};
use crate::wire::command_name;

/// The actor's name: its key segment, status key and liveliness token.
pub const ACTOR_NAME: &str = "wam";

/// Why the actor could not start.
#[derive(Debug, thiserror::Error)]
pub enum ActorError {
    #[error("wam: {0}")]
    Wam(#[from] WamError),
    #[error("wam bus: {0}")]
    Bus(#[from] BusError),
    #[error("wam: could not start the publishing thread: {0}")]
    Thread(String),
}

/// Messages of the WamController actor.
pub enum WamMsg {
    /// A motion request from the bus (never `Stop`, which the queryable answers itself).
    Command(ArmRequest, RpcReplyPort<ArmReply>),
}

/// Arguments: rebuilt into a fresh state on every (re)start.
pub struct WamArgs {
    pub bus: Bus,
    pub cfg: WamActorConfig,
    pub controller: SharedController,
}

/// Drains the loop's channels and publishes on the bus; stops when dropped.
struct PublishThread {
    quit: Arc<AtomicBool>,
    join: Option<JoinHandle<()>>,
}

impl Drop for PublishThread {
    fn drop(&mut self) {
        self.quit.store(true, Ordering::Release);
        // Not joined: the thread notices within one receive timeout, and a successor waits
        // for the channels it holds.
        drop(self.join.take());
    }
}

fn publish_loop(
    rt: Arc<WamRuntime>,
    states: Publisher<hri_protocol::ArmState>,
    events: Publisher<hri_protocol::ArmEvent>,
    quit: Arc<AtomicBool>,
) {
    let outputs = loop {
        if quit.load(Ordering::Acquire) {
            return;
        }
        match rt.outputs.try_lock() {
            Ok(g) => break g,
            Err(std::sync::TryLockError::Poisoned(p)) => break p.into_inner(),
            Err(std::sync::TryLockError::WouldBlock) => std::thread::sleep(Duration::from_millis(2)),
        }
    };
    rt.attached.fetch_add(1, Ordering::AcqRel);
    rt.publishing.fetch_add(1, Ordering::AcqRel);
    drain(&rt, &outputs, &states, &events, &quit);
    rt.publishing.fetch_sub(1, Ordering::AcqRel);
}

fn drain(
    rt: &WamRuntime,
    outputs: &ControllerOutputs,
    states: &Publisher<hri_protocol::ArmState>,
    events: &Publisher<hri_protocol::ArmEvent>,
    quit: &AtomicBool,
) {
    // Skip what piled up while no actor was attached: only the newest state matters.
    let mut stale: Option<ArmState> = None;
    while let Ok(s) = outputs.states.try_recv() {
        stale = Some(s);
    }
    if let Some(s) = stale {
        publish_state(rt, states, &s);
    }
    while !quit.load(Ordering::Acquire) {
        match outputs.states.recv_timeout(Duration::from_millis(20)) {
            Ok(mut s) => {
                while let Ok(newer) = outputs.states.try_recv() {
                    s = newer;
                }
                publish_state(rt, states, &s);
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => {
                warn!("control loop has exited; state publishing stops");
                return;
            }
        }
        while let Ok(e) = outputs.events.try_recv() {
            if let Some(ev) = rt.to_protocol_event(e) {
                if let Err(err) = events.publish_blocking(&ev) {
                    warn!(error = %err, "arm event not published");
                }
            }
        }
    }
}

fn publish_state(rt: &WamRuntime, publisher: &Publisher<hri_protocol::ArmState>, s: &ArmState) {
    if let Err(e) = publisher.publish_blocking(&rt.to_protocol_state(s)) {
        debug!(error = %e, "arm state not published");
    }
}

/// The actor's state: its bus side; the control loop lives in the shared runtime.
pub struct WamState {
    rt: Arc<WamRuntime>,
    cfg: WamActorConfig,
    _serve: Subscription,
    _alive: zenoh::liveliness::LivelinessToken,
    _status: StatusTask,
    _publish: PublishThread,
}

/// The WamController actor shell.
pub struct WamController;

impl Actor for WamController {
    type Msg = WamMsg;
    type State = WamState;
    type Arguments = WamArgs;

    async fn pre_start(&self, myself: ActorRef<WamMsg>, args: WamArgs) -> Result<WamState, ActorProcessingErr> {
        let span = info_span!("wam");
        async move {
            let WamArgs { bus, cfg, controller } = args;
            let (rt, fresh) = controller.get_or_start(&cfg).map_err(ActorError::from)?;
            info!(fresh, "control loop {}", if fresh { "started" } else { "re-attached" });
            let node = bus.node(ACTOR_NAME).map_err(ActorError::from)?;
            let robot = bus.robot().clone();
            let state_pub = node.publisher(&keys::arm_state(&robot)).await.map_err(ActorError::from)?;
            let event_pub = node.publisher(&keys::arm_event(&robot)).await.map_err(ActorError::from)?;
            let quit = Arc::new(AtomicBool::new(false));
            let join = {
                let (rt, quit) = (Arc::clone(&rt), Arc::clone(&quit));
                std::thread::Builder::new()
                    .name("wam-publish".into())
                    .spawn(move || publish_loop(rt, state_pub, event_pub, quit))
                    .map_err(|e| ActorError::Thread(e.to_string()))?
            };
            let publish = PublishThread { quit, join: Some(join) };
            let reply_timeout = Duration::from_millis(cfg.reply_timeout_ms);
            let serve = {
                let rt = Arc::clone(&rt);
                let me = myself.clone();
                node.serve_fn(&keys::arm_command(&robot), move |env: Envelope<ArmRequest>| {
                    let req = env.body;
                    // Stop is taken here, ahead of the mailbox and of any request being planned.
                    let stop = matches!(req.command, ArmCommand::Stop).then(|| {
                        info!(request_id = req.request_id, "stop");
                        rt.user_stop()
                    });
                    let me = me.clone();
                    async move {
                        if let Some(reply) = stop {
                            return Ok(reply);
                        }
                        let (tx, rx) = ractor::concurrency::oneshot();
                        me.cast(WamMsg::Command(req, tx.into())).map_err(|_| "wam actor is gone".to_owned())?;
                        match tokio::time::timeout(reply_timeout, rx).await {
                            Ok(Ok(r)) => Ok(r),
                            Ok(Err(_)) => Err("wam actor dropped the request".to_owned()),
                            Err(_) => Err(format!("wam actor did not answer within {} ms", reply_timeout.as_millis())),
                        }
                    }
                })
                .await
                .map_err(ActorError::from)?
            };
            let alive = node.alive().await.map_err(ActorError::from)?;
            let status = node
                .spawn_status(Duration::from_millis(cfg.status_period_ms))
                .await
                .map_err(ActorError::from)?;
            Ok::<_, ActorProcessingErr>(WamState { rt, cfg, _serve: serve, _alive: alive, _status: status, _publish: publish })
        }
        .instrument(span)
        .await
    }

    async fn handle(&self, _myself: ActorRef<WamMsg>, msg: WamMsg, state: &mut WamState) -> Result<(), ActorProcessingErr> {
        match msg {
            WamMsg::Command(req, reply) => {
                let span = info_span!("wam_request", request_id = req.request_id, command = command_name(&req.command));
                let answer = state.rt.request(&state.cfg, req.request_id, &req.command).instrument(span.clone()).await;
                span.in_scope(|| match &answer {
                    ArmReply::Accepted { motion_id, .. } => info!(motion_id, "accepted"),
                    ArmReply::Rejected { reason } => info!(%reason, "rejected"),
                });
                if reply.send(answer).is_err() {
                    debug!("caller gave up before the reply");
                }
            }
        }
        Ok(())
    }
}

/// The supervisor's child spec: every restart rebuilds the actor's bus side and re-attaches
/// to the one control loop this spec owns.
pub fn child_spec(bus: Bus, cfg: WamActorConfig) -> ChildSpec {
    child_spec_with(bus, cfg, SharedController::new())
}

/// [`child_spec`] over a given controller slot (tests and tools that inspect the loop).
pub fn child_spec_with(bus: Bus, cfg: WamActorConfig, controller: SharedController) -> ChildSpec {
    ChildSpec::new(ACTOR_NAME, move || {
        (
            WamController,
            WamArgs {
                bus: bus.clone(),
                cfg: cfg.clone(),
                controller: controller.clone(),
            },
        )
    })
}

