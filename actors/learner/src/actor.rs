//! The Learner actor: serves `keys::teach`, queues accepted requests on disk, runs one at a
//! time off the actor's thread, reports progress on `keys::learner_status` and publishes
//! every new model on `keys::model_update` (and again at start and periodically, so a
//! detector that starts later catches up). Serving a fleet, it does all of that on every
//! robot's keys with one registry: a class taught to one robot is published to all.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::Duration;

use hri_bus::supervisor::ChildSpec;
use hri_bus::{Bus, Publisher, StatusTask, Subscription};
use hri_protocol::signing::ModelKey;
use hri_protocol::{keys, ClassesReply, ClassesRequest, LearnPhase, LearnerStatus, ModelUpdate, RobotId, TeachReply, TeachRequest};
use ractor::{Actor, ActorProcessingErr, ActorRef, RpcReplyPort};
use tracing::{info, info_span, warn, Instrument};

use crate::config::LearnerConfig;
use crate::error::LearnerError;
use crate::learner::{check_request, Learner, ModelState, TeachOutcome};
use crate::store::{Store, StoredRequest};

/// Name of the actor on the bus and in the supervisor.
pub const ACTOR_NAME: &str = "learner";
/// How long the bus waits for the actor to answer a teach query.
pub const REPLY_TIMEOUT: Duration = Duration::from_secs(5);

/// The supervisor's recipe for the learner; `fleet`: the other robots it serves with the same
/// registry (empty for one robot).
pub fn child_spec(bus: Bus, fleet: Vec<Bus>, cfg: LearnerConfig) -> ChildSpec {
    ChildSpec::new(ACTOR_NAME, move || (LearnerActor, LearnerArgs { bus: bus.clone(), fleet: fleet.clone(), cfg: cfg.clone() }))
}

#[derive(Debug)]
pub struct LearnerActor;

#[derive(Debug, Clone)]
pub struct LearnerArgs {
    pub bus: Bus,
    /// Other robots served with the same registry: their lessons go into it and every new
    /// model is published on their keys too.
    pub fleet: Vec<Bus>,
    pub cfg: LearnerConfig,
}

impl LearnerArgs {
    /// A learner for the one robot of `bus`.
    pub fn new(bus: Bus, cfg: LearnerConfig) -> Self {
        Self { bus, fleet: Vec::new(), cfg }
    }
}

/// Messages of the learner actor.
pub enum LearnerMsg {
    /// A teach request from robot `.0`.
    Teach(RobotId, TeachRequest, RpcReplyPort<TeachReply>),
    /// `hri classes`: answered between lessons (a lesson in progress holds the learner).
    Classes(RobotId, ClassesRequest, RpcReplyPort<ClassesReply>),
    Progress(RobotId, u64, String, LearnPhase),
    Finished(Box<Learner>, Box<StoredRequest>, Result<Box<TeachOutcome>, String>),
    /// The training thread died; the actor restarts and reloads from disk.
    Crashed(String),
    Republish,
}

/// One robot the learner serves: its keys.
struct RobotLink {
    robot: RobotId,
    status_pub: Publisher<LearnerStatus>,
    model_pub: Publisher<ModelUpdate>,
    _subs: Vec<Subscription>,
    _alive: zenoh::liveliness::LivelinessToken,
    _status: StatusTask,
}

/// A queued or running request: which robot asked, and its id.
type Job = (String, u64);

pub struct LearnerState {
    core: Option<Box<Learner>>,
    cfg: LearnerConfig,
    snapshot: ModelState,
    requests: Store,
    queue: VecDeque<StoredRequest>,
    running: Option<Job>,
    seq: u64,
    last_update: ModelUpdate,
    /// Signs every update; `epoch` (this instance's start) orders them after a restart.
    key: ModelKey,
    epoch: u64,
    /// The first is the robot of the actor's own bus.
    robots: Vec<RobotLink>,
    _republish: tokio::task::JoinHandle<()>,
}

impl Drop for LearnerState {
    fn drop(&mut self) {
        self._republish.abort();
    }
}

/// Publishes a request's phase; a failure's reason is fitted to the wire's text rules first (a
/// reason with a control character or over the length limit would fail validation and be dropped).
async fn status(p: &Publisher<LearnerStatus>, request_id: u64, label: &str, phase: LearnPhase) {
    let phase = match phase {
        LearnPhase::Failed { reason } => LearnPhase::Failed { reason: hri_protocol::validate::fit_text(&reason) },
        other => other,
    };
    if let Err(e) = p.publish(&LearnerStatus { request_id, label: label.to_owned(), phase }).await {
        warn!(error = %e, "cannot publish learner status");
    }
}

/// `update` of learner instance `epoch`, signed with `key`.
fn signed(key: &ModelKey, epoch: u64, mut update: ModelUpdate) -> ModelUpdate {
    update.epoch = epoch;
    key.sign(&mut update);
    update
}

/// The link of `robot`; a request stored by a robot no longer served reports to the first.
fn link_of<'a>(robots: &'a [RobotLink], robot: &str) -> &'a RobotLink {
    robots.iter().find(|l| l.robot.as_str() == robot).unwrap_or(&robots[0])
}

/// Publishes a request's phase to the robot that sent it.
async fn status_to(robots: &[RobotLink], robot: &str, request_id: u64, label: &str, phase: LearnPhase) {
    status(&link_of(robots, robot).status_pub, request_id, label, phase).await;
}

/// Publishes `update` on every robot's key.
async fn publish_model(robots: &[RobotLink], update: &ModelUpdate) {
    for l in robots {
        if let Err(e) = l.model_pub.publish(update).await {
            warn!(robot = %l.robot, error = %e, "cannot publish model update");
        }
    }
}

impl LearnerState {
    /// The robot a stored request came from (a file from before robots were named: the first).
    fn robot_of(&self, job: &StoredRequest) -> String {
        job.robot_or(self.robots[0].robot.as_str()).to_owned()
    }

    fn start_next(&mut self, myself: &ActorRef<LearnerMsg>) -> Result<(), ActorProcessingErr> {
        if self.running.is_some() || self.core.is_none() {
            return Ok(());
        }
        let Some(mut job) = self.queue.pop_front() else { return Ok(()) };
        let Some(mut core) = self.core.take() else { return Ok(()) };
        if let Err(e) = self.requests.bump_attempts(&mut job) {
            warn!(error = %e, request_id = job.request.request_id, "cannot record the attempt; running anyway");
        }
        let robot = self.robot_of(&job);
        let from = link_of(&self.robots, &robot).robot.clone();
        if job.attempts > 1 {
            // Started before a restart: the interaction tells the person it goes on.
            let resumed = LearnPhase::Resumed { attempt: job.attempts };
            let _ = myself.cast(LearnerMsg::Progress(from.clone(), job.request.request_id, job.request.label.clone(), resumed));
        }
        self.running = Some((robot.clone(), job.request.request_id));
        let me = myself.clone();
        tokio::task::spawn_blocking(move || {
            let id = job.request.request_id;
            let label = job.request.label.clone();
            let span = info_span!("teach", robot = %robot, request_id = id, label = %label);
            let _g = span.enter();
            let p = me.clone();
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                core.teach(&robot, &job.request, &mut |phase| {
                    let _ = p.cast(LearnerMsg::Progress(from.clone(), id, label.clone(), phase));
                })
            }));
            let msg = match result {
                Ok(r) => LearnerMsg::Finished(core, Box::new(job), r.map(Box::new).map_err(|e| e.to_string())),
                Err(_) => LearnerMsg::Crashed(format!("training of request {id} panicked")),
            };
            let _ = me.cast(msg);
        });
        Ok(())
    }
}

/// A request given up at start: its robot, id, label and why.
type GivenUp = (String, u64, String, String);

/// The stored requests to run again, and those given up; `first`: the robot of requests stored
/// before requests named their robot.
fn recover(core: &Learner, requests: &Store, first: &str) -> Result<(Vec<StoredRequest>, Vec<GivenUp>), LearnerError> {
    let mut queue = Vec::new();
    let mut failed = Vec::new();
    for r in requests.load_requests()? {
        match r {
            Ok(r) if core.is_completed(r.robot_or(first), r.request.request_id) => requests.remove_request(&r.path)?,
            Ok(r) if r.attempts >= core.config().max_attempts => {
                failed.push((r.robot_or(first).to_owned(), r.request.request_id, r.request.label.clone(), format!("interrupted {} times; giving up", r.attempts)));
                requests.remove_request(&r.path)?;
            }
            Ok(r) => queue.push(r),
            Err((path, e)) => {
                warn!(file = %path.display(), error = %e, "dropping unreadable stored request");
                requests.remove_request(&path)?;
            }
        }
    }
    Ok((queue, failed))
}

impl Actor for LearnerActor {
    type Msg = LearnerMsg;
    type State = LearnerState;
    type Arguments = LearnerArgs;

    async fn pre_start(&self, myself: ActorRef<LearnerMsg>, args: LearnerArgs) -> Result<LearnerState, ActorProcessingErr> {
        start(myself, args).instrument(info_span!("learner")).await
    }

    async fn handle(&self, myself: ActorRef<LearnerMsg>, msg: LearnerMsg, st: &mut LearnerState) -> Result<(), ActorProcessingErr> {
        handle(myself, msg, st).instrument(info_span!("learner")).await
    }
}

/// Serves teach and classes queries on `bus`'s robot and declares the learner alive there.
async fn link(myself: &ActorRef<LearnerMsg>, bus: &Bus) -> Result<RobotLink, ActorProcessingErr> {
    let node = bus.node(ACTOR_NAME)?;
    let robot = node.robot().clone();
    let status_pub = node.publisher(&keys::learner_status(&robot)).await?;
    let model_pub = node.publisher(&keys::model_update(&robot)).await?;
    let r = robot.clone();
    let teach = node.serve(&keys::teach(&robot), myself.clone(), move |env, reply| LearnerMsg::Teach(r.clone(), env.body, reply), REPLY_TIMEOUT).await?;
    let r = robot.clone();
    let classes =
        node.serve(&keys::classes(&robot), myself.clone(), move |env, reply| LearnerMsg::Classes(r.clone(), env.body, reply), REPLY_TIMEOUT).await?;
    let alive = node.alive().await?;
    let status = node.spawn_status(Duration::from_secs(1)).await?;
    Ok(RobotLink { robot, status_pub, model_pub, _subs: vec![teach, classes], _alive: alive, _status: status })
}

async fn start(myself: ActorRef<LearnerMsg>, args: LearnerArgs) -> Result<LearnerState, ActorProcessingErr> {
        let cfg = args.cfg.clone();
        let (core, report) = tokio::task::spawn_blocking(move || Learner::open(cfg)).await??;
        let first = args.bus.robot().to_string();
        for (path, why) in &report.skipped {
            warn!(registry = %path.display(), reason = %why, "fell back to an older registry");
        }
        let requests = Store::open(&args.cfg.data_dir)?;
        let (queue, failed) = recover(&core, &requests, &first)?;
        let mut robots = vec![link(&myself, &args.bus).await?];
        for b in &args.fleet {
            if robots.iter().any(|l| &l.robot == b.robot()) {
                continue;
            }
            robots.push(link(&myself, b).await?);
        }
        let every = Duration::from_secs(args.cfg.republish_s);
        let me = myself.clone();
        let republish = tokio::spawn(async move {
            let mut t = tokio::time::interval(every);
            t.tick().await;
            loop {
                t.tick().await;
                if me.cast(LearnerMsg::Republish).is_err() {
                    break;
                }
            }
        });
        let key_path = args.cfg.model_key_path();
        let key = tokio::task::spawn_blocking(move || ModelKey::load_or_create(&key_path)).await??;
        let epoch = hri_protocol::envelope::now_ns();
        let last_update = signed(&key, epoch, core.model_update());
        let served: Vec<String> = robots.iter().map(|l| l.robot.to_string()).collect();
        info!(version = last_update.version, classes = last_update.classes.len() - 1, pending = queue.len(), robots = ?served, "learner ready");
        let state = LearnerState {
            snapshot: core.model().clone(),
            core: Some(Box::new(core)),
            cfg: args.cfg.clone(),
            seq: requests.max_request_seq(),
            requests,
            queue: queue.into(),
            running: None,
            last_update,
            key,
            epoch,
            robots,
            _republish: republish,
        };
        publish_model(&state.robots, &state.last_update).await;
        for (robot, id, label, reason) in failed {
            status_to(&state.robots, &robot, id, &label, LearnPhase::Failed { reason }).await;
        }
        myself.cast(LearnerMsg::Republish)?;
        Ok(state)
}

async fn handle(myself: ActorRef<LearnerMsg>, msg: LearnerMsg, st: &mut LearnerState) -> Result<(), ActorProcessingErr> {
        match msg {
            LearnerMsg::Teach(robot, req, reply) => {
                let id = req.request_id;
                let pending = st.queue.len() + usize::from(st.running.is_some());
                let first = st.robots[0].robot.as_str();
                let same = |j: &StoredRequest| j.request.request_id == id && j.robot_or(first) == robot.as_str();
                let running = st.running.as_ref().is_some_and(|(r, i)| *i == id && r == robot.as_str());
                let verdict = if st.queue.iter().any(same) || running {
                    Err(format!("request {id} is already queued"))
                } else if pending >= st.cfg.queue_capacity {
                    Err(format!("{pending} requests waiting, queue holds {}", st.cfg.queue_capacity))
                } else {
                    check_request(&st.cfg, &st.snapshot, &req).map_err(|e| e.to_string())
                };
                if let Err(reason) = verdict {
                    info!(%reason, "teach request rejected");
                    let _ = reply.send(TeachReply::Rejected { request_id: id, reason: hri_protocol::validate::fit_text(&reason) });
                    return Ok(());
                }
                st.seq += 1;
                match st.requests.save_request(st.seq, robot.as_str(), &req, 0) {
                    Ok(path) => {
                        let label = req.label.clone();
                        st.queue.push_back(StoredRequest { path, attempts: 0, robot: Some(robot.to_string()), request: req });
                        let position = pending as u32;
                        let _ = reply.send(TeachReply::Accepted { request_id: id, position });
                        status_to(&st.robots, robot.as_str(), id, &label, LearnPhase::Queued { position }).await;
                        st.start_next(&myself)?;
                    }
                    Err(e) => {
                        let _ = reply.send(TeachReply::Rejected { request_id: id, reason: hri_protocol::validate::fit_text(&format!("cannot store the request: {e}")) });
                    }
                }
            }
            LearnerMsg::Classes(robot, req, reply) => {
                let span = info_span!("classes", robot = %robot, request_id = req.request_id, command = ?req.command);
                let answer = match st.core.as_mut() {
                    Some(core) => {
                        let _g = span.enter();
                        crate::classes::answer(core, robot.as_str(), &req.command)
                    }
                    None => {
                        let (r, i) = st.running.clone().unwrap_or_default();
                        let reason = format!("the learner is in a lesson (request {i} of {r}); ask again when it is done");
                        (ClassesReply::Refused { reason }, None)
                    }
                };
                if let Some(update) = answer.1 {
                    span.in_scope(|| info!(version = update.version, "class registry changed"));
                    if let Some(core) = st.core.as_ref() {
                        st.snapshot = core.model().clone();
                    }
                    st.last_update = signed(&st.key, st.epoch, update);
                    publish_model(&st.robots, &st.last_update).await;
                }
                let _ = reply.send(answer.0);
            }
            LearnerMsg::Progress(robot, id, label, phase) => status_to(&st.robots, robot.as_str(), id, &label, phase).await,
            LearnerMsg::Finished(core, job, result) => {
                let id = job.request.request_id;
                let robot = st.robot_of(&job);
                st.running = None;
                match result {
                    Ok(out) => {
                        info!(robot = %robot, request_id = id, version = out.update.version, row = out.row, loss = out.report.final_loss, "learned");
                        st.last_update = signed(&st.key, st.epoch, out.update);
                        st.snapshot = core.model().clone();
                        publish_model(&st.robots, &st.last_update).await;
                        status_to(&st.robots, &robot, id, &job.request.label, LearnPhase::Done { model_version: st.last_update.version }).await;
                    }
                    Err(reason) => {
                        warn!(robot = %robot, request_id = id, %reason, "teach request failed; the current model keeps serving");
                        status_to(&st.robots, &robot, id, &job.request.label, LearnPhase::Failed { reason }).await;
                    }
                }
                if let Err(e) = st.requests.remove_request(&job.path) {
                    warn!(error = %e, "cannot remove a finished request");
                }
                st.core = Some(core);
                st.start_next(&myself)?;
            }
            LearnerMsg::Crashed(why) => return Err(why.into()),
            LearnerMsg::Republish => {
                publish_model(&st.robots, &st.last_update).await;
                st.start_next(&myself)?;
            }
        }
        Ok(())
}

/// Where the learner keeps its files (for tools and tests).
pub fn data_dir(cfg: &LearnerConfig) -> PathBuf {
    cfg.data_dir.clone()
}
