//! The process root supervisor: spawns the actors of a role linked to itself and restarts a
//! failed one with exponential backoff, until it fails more than `max_restarts` times within
//! `within`. A critical child (the arm) then stops the supervisor and
//! [`SupervisorHandle::wait`] returns the reason, so the process can exit non-zero; any other
//! child is parked: no more restarts, its reason on its status key, the rest running on.

use std::collections::VecDeque;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::time::{Duration, Instant};

use ractor::{Actor, ActorCell, ActorProcessingErr, ActorRef, RpcReplyPort, SpawnErr, SupervisionEvent};
use tokio::sync::watch;
use tracing::{error, info, warn};

use crate::Bus;

/// Restart intensity and backoff.
#[derive(Debug, Clone)]
pub struct RestartPolicy {
    /// Restarts allowed within `within` before the supervisor gives up.
    pub max_restarts: u32,
    pub within: Duration,
    /// Delay before the first restart; doubles with each restart inside the window.
    pub backoff_initial: Duration,
    pub backoff_max: Duration,
}

impl Default for RestartPolicy {
    fn default() -> Self {
        Self {
            max_restarts: 5,
            within: Duration::from_secs(30),
            backoff_initial: Duration::from_millis(100),
            backoff_max: Duration::from_secs(5),
        }
    }
}

impl RestartPolicy {
    /// Backoff before restart number `n` (1-based) inside the window.
    pub fn backoff(&self, n: u32) -> Duration {
        let factor = 2u32.saturating_pow(n.saturating_sub(1));
        self.backoff_initial.saturating_mul(factor).min(self.backoff_max)
    }
}

type StartFuture = Pin<Box<dyn Future<Output = Result<ActorCell, SpawnErr>> + Send>>;
type StartFn = Arc<dyn Fn(ActorCell) -> StartFuture + Send + Sync>;

/// How to (re)start one child: `make` builds a fresh actor and its arguments each time, so
/// state that must survive a restart is rebuilt in the actor's `pre_start`.
#[derive(Clone)]
pub struct ChildSpec {
    name: String,
    start: StartFn,
    critical: bool,
    /// The bus its restarts and parking are reported on, when not the supervisor's (an actor
    /// serving another robot of a fleet).
    bus: Option<Bus>,
}

impl std::fmt::Debug for ChildSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ChildSpec").field("name", &self.name).finish_non_exhaustive()
    }
}

impl ChildSpec {
    pub fn new<A, F>(name: &str, make: F) -> Self
    where
        A: Actor,
        F: Fn() -> (A, A::Arguments) + Send + Sync + 'static,
    {
        let start: StartFn = Arc::new(move |sup: ActorCell| {
            let (actor, args) = make();
            Box::pin(async move {
                let (r, _) = Actor::spawn_linked(None, actor, args, sup).await?;
                Ok(r.get_cell())
            })
        });
        Self { name: name.to_owned(), start, critical: true, bus: None }
    }

    /// Reports its restarts and parking on `bus` (its robot's keys) instead of the supervisor's.
    pub fn on_bus(mut self, bus: Bus) -> Self {
        self.bus = Some(bus);
        self
    }

    /// A child the process can run without (speech, tts, gesture, ...): after too many
    /// failures it is parked instead of stopping the process.
    pub fn non_critical(mut self) -> Self {
        self.critical = false;
        self
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Whether its giving up stops the process.
    pub fn is_critical(&self) -> bool {
        self.critical
    }
}

/// Why the supervisor stopped.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SupervisorError {
    #[error("actor {child} failed {restarts} times within {within_s} s (last: {last_error}); giving up")]
    IntensityExceeded { child: String, restarts: u32, within_s: u64, last_error: String },
    #[error("supervisor could not start: {0}")]
    Start(String),
    #[error("supervisor stopped unexpectedly")]
    Vanished,
}

/// Messages of the supervisor actor.
pub enum SupervisorMsg {
    /// Restart child `index` (sent to itself after the backoff).
    Restart(usize),
    /// The current actor of each child, by name (`None` while it waits for a restart).
    Children(RpcReplyPort<Vec<(String, Option<ActorCell>)>>),
    /// The parked children and why each was parked.
    Parked(RpcReplyPort<Vec<(String, String)>>),
}

struct Child {
    spec: ChildSpec,
    cell: Option<ActorCell>,
    failures: VecDeque<Instant>,
    parked: Option<String>,
    /// A parked child's status, published in its place (with the reason) until shutdown.
    parked_status: Option<crate::StatusTask>,
}

/// Arguments of the supervisor actor.
pub struct SupervisorArgs {
    pub children: Vec<ChildSpec>,
    pub policy: RestartPolicy,
    /// Where restarts are counted for the actors' status keys.
    pub bus: Option<Bus>,
    exit: watch::Sender<Option<SupervisorError>>,
}

pub struct SupervisorState {
    children: Vec<Child>,
    policy: RestartPolicy,
    bus: Option<Bus>,
    exit: watch::Sender<Option<SupervisorError>>,
}

/// The root supervisor actor.
pub struct Supervisor;

impl Supervisor {
    async fn spawn_child(myself: &ActorRef<SupervisorMsg>, state: &mut SupervisorState, idx: usize) {
        let Some(child) = state.children.get_mut(idx) else { return };
        match (child.spec.start)(myself.get_cell()).await {
            Ok(cell) => {
                info!(child = %child.spec.name, "started");
                child.cell = Some(cell);
            }
            Err(e) => {
                let reason = format!("start failed: {e}");
                Self::child_down(myself, state, idx, reason).await;
            }
        }
    }

    async fn child_down(myself: &ActorRef<SupervisorMsg>, state: &mut SupervisorState, idx: usize, reason: String) {
        let policy = state.policy.clone();
        let Some(child) = state.children.get_mut(idx) else { return };
        child.cell = None;
        let now = Instant::now();
        child.failures.push_back(now);
        while child.failures.front().is_some_and(|t| now.duration_since(*t) > policy.within) {
            child.failures.pop_front();
        }
        let n = u32::try_from(child.failures.len()).unwrap_or(u32::MAX);
        if n > policy.max_restarts {
            let err = SupervisorError::IntensityExceeded {
                child: child.spec.name.clone(),
                restarts: n - 1,
                within_s: policy.within.as_secs(),
                last_error: reason,
            };
            if !child.spec.critical {
                error!(child = %child.spec.name, error = %err, "parking a non-critical actor; the rest runs on without it");
                if let Some(bus) = child.spec.bus.as_ref().or(state.bus.as_ref()) {
                    bus.note_parked(&child.spec.name, &err.to_string());
                    let task = match bus.node(&child.spec.name) {
                        Ok(node) => node.spawn_status(Duration::from_secs(1)).await,
                        Err(e) => Err(e),
                    };
                    match task {
                        Ok(task) => child.parked_status = Some(task),
                        Err(e) => warn!(child = %child.spec.name, error = %e, "parked status not published"),
                    }
                }
                child.parked = Some(err.to_string());
                return;
            }
            error!(error = %err, "supervisor giving up");
            let _ = state.exit.send(Some(err.clone()));
            myself.stop(Some(err.to_string()));
            return;
        }
        let delay = policy.backoff(n);
        warn!(child = %child.spec.name, reason = %reason, restart_in_ms = delay.as_millis() as u64, "actor down; restarting");
        if let Some(bus) = child.spec.bus.as_ref().or(state.bus.as_ref()) {
            bus.note_restart(&child.spec.name);
        }
        myself.send_after(delay, move || SupervisorMsg::Restart(idx));
    }
}

impl Actor for Supervisor {
    type Msg = SupervisorMsg;
    type State = SupervisorState;
    type Arguments = SupervisorArgs;

    async fn pre_start(&self, myself: ActorRef<Self::Msg>, args: SupervisorArgs) -> Result<Self::State, ActorProcessingErr> {
        let children =
            args.children.into_iter().map(|spec| Child { spec, cell: None, failures: VecDeque::new(), parked: None, parked_status: None }).collect();
        let mut state = SupervisorState { children, policy: args.policy, bus: args.bus, exit: args.exit };
        for idx in 0..state.children.len() {
            Self::spawn_child(&myself, &mut state, idx).await;
        }
        Ok(state)
    }

    async fn handle(&self, myself: ActorRef<Self::Msg>, msg: Self::Msg, state: &mut Self::State) -> Result<(), ActorProcessingErr> {
        match msg {
            SupervisorMsg::Restart(idx) => Self::spawn_child(&myself, state, idx).await,
            SupervisorMsg::Children(reply) => {
                let list = state.children.iter().map(|c| (c.spec.name.clone(), c.cell.clone())).collect();
                let _ = reply.send(list);
            }
            SupervisorMsg::Parked(reply) => {
                let list =
                    state.children.iter().filter_map(|c| Some((c.spec.name.clone(), c.parked.clone()?))).collect();
                let _ = reply.send(list);
            }
        }
        Ok(())
    }

    async fn handle_supervisor_evt(
        &self,
        myself: ActorRef<Self::Msg>,
        evt: SupervisionEvent,
        state: &mut Self::State,
    ) -> Result<(), ActorProcessingErr> {
        let (cell, reason) = match evt {
            SupervisionEvent::ActorFailed(cell, err) => (cell, format!("failed: {err}")),
            SupervisionEvent::ActorTerminated(cell, _, reason) => {
                (cell, format!("stopped: {}", reason.unwrap_or_else(|| "no reason given".into())))
            }
            _ => return Ok(()),
        };
        let id = cell.get_id();
        if let Some(idx) = state.children.iter().position(|c| c.cell.as_ref().is_some_and(|c| c.get_id() == id)) {
            Self::child_down(&myself, state, idx, reason).await;
        }
        Ok(())
    }

    async fn post_stop(&self, _myself: ActorRef<Self::Msg>, state: &mut Self::State) -> Result<(), ActorProcessingErr> {
        for child in &state.children {
            if let Some(cell) = &child.cell {
                cell.stop(Some("supervisor stopping".into()));
            }
        }
        Ok(())
    }
}

/// A running root supervisor.
pub struct SupervisorHandle {
    actor: ActorRef<SupervisorMsg>,
    join: tokio::task::JoinHandle<()>,
    exit: watch::Receiver<Option<SupervisorError>>,
}

impl std::fmt::Debug for SupervisorHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SupervisorHandle").finish_non_exhaustive()
    }
}

impl SupervisorHandle {
    /// Spawns the supervisor and, from its `pre_start`, every child.
    pub async fn start(children: Vec<ChildSpec>, policy: RestartPolicy, bus: Option<Bus>) -> Result<Self, SupervisorError> {
        let (tx, rx) = watch::channel(None);
        let args = SupervisorArgs { children, policy, bus, exit: tx };
        let (actor, join) = Actor::spawn(None, Supervisor, args).await.map_err(|e| SupervisorError::Start(e.to_string()))?;
        Ok(Self { actor, join, exit: rx })
    }

    /// The current actor of each child, by name.
    pub async fn children(&self) -> Vec<(String, Option<ActorCell>)> {
        ractor::call!(self.actor, SupervisorMsg::Children).unwrap_or_default()
    }

    /// The parked children and why each was parked.
    pub async fn parked(&self) -> Vec<(String, String)> {
        ractor::call!(self.actor, SupervisorMsg::Parked).unwrap_or_default()
    }

    /// The current actor of child `name`, typed.
    pub async fn child<M: ractor::Message>(&self, name: &str) -> Option<ActorRef<M>> {
        self.children().await.into_iter().find(|(n, _)| n == name).and_then(|(_, c)| c).map(ActorRef::from)
    }

    /// Stops every child and the supervisor.
    pub async fn shutdown(self) {
        self.actor.stop(Some("shutdown".into()));
        let _ = self.join.await;
    }

    /// Waits until the supervisor stops: `Ok` after a shutdown, the reason when it gave up.
    pub async fn wait(mut self) -> Result<(), SupervisorError> {
        let _ = (&mut self.join).await;
        let reason = self.exit.borrow_and_update().clone();
        match reason {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// Waits for either the supervisor to give up or `signal` to complete (then shuts down).
    pub async fn run_until<F: Future<Output = ()>>(mut self, signal: F) -> Result<(), SupervisorError> {
        tokio::select! {
            _ = &mut self.join => {
                let reason = self.exit.borrow_and_update().clone();
                match reason { Some(e) => Err(e), None => Err(SupervisorError::Vanished) }
            }
            _ = signal => {
                self.shutdown().await;
                Ok(())
            }
        }
    }
}
