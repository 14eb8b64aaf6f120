//! The Detector actor: Kinect frames in, `Detections` out (inference on its own thread, latest
//! frame only), head hot swap on `ModelUpdate`, and helix collections that end in a
//! `TeachRequest` to the learner.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use hri_bus::supervisor::ChildSpec;
use hri_bus::{Bus, Node, Publisher, StatusTask, Subscription};
use hri_protocol::validate::fit_text;
use hri_protocol::{
    keys, ArmEvent, BBox, CameraFrame, CameraId, CollectPhase, CollectRequest, CollectionStatus, Detections, ImageCrop, ModelUpdate,
    TeachReply, TeachRequest,
};
use ractor::{Actor, ActorProcessingErr, ActorRef, RpcReplyPort};
use tracing::{debug, info, info_span, warn, Instrument};

use crate::collect::{proposals_in_window, scene_crop, scene_window, CollectParams, Collection, Output};
use crate::config::DetectorConfig;
use crate::engine::{Engine, UpdateOutcome};
use crate::held::Gripper;
use crate::worker::{Stats, StatsSnapshot, Worker, WorkerEvent};

/// Name of the actor on the bus and in the supervisor.
pub const ACTOR_NAME: &str = "detector";

/// Kinect frames kept to find the one the latest detections came from.
const RECENT_KINECT: usize = 4;
/// Farthest a detection's centroid may lie from a collection's target to be its scene crop.
const SCENE_CROP_RADIUS_M: f64 = 0.06;
/// Context around the scene crop's box (share of its side): the learner sees the object
/// among its real surroundings, as the detector will.
const SCENE_CROP_CONTEXT: f64 = 1.5;

/// Messages of the detector actor.
pub enum DetectorMsg {
    Kinect(CameraFrame),
    EyeInHand(CameraFrame),
    Update(ModelUpdate),
    Collect(CollectRequest),
    /// An arm event with the time the arm sent it.
    Arm(ArmEvent, u64),
    Worker(WorkerEvent),
    /// No arm event since generation `generation` of collection `collection_id`.
    CollectionTimeout { collection_id: u64, generation: u64 },
    /// The wait for the last views' frames after `Finished` ran out.
    FramesOverdue { collection_id: u64 },
    /// Counters and the head version in use (tests, tools).
    Stats(RpcReplyPort<StatsSnapshot>),
}

/// What the actor is (re)built from.
#[derive(Clone)]
pub struct DetectorArgs {
    pub bus: Bus,
    pub cfg: DetectorConfig,
}

pub struct DetectorActor;

pub struct DetectorState {
    cfg: DetectorConfig,
    node: Node,
    worker: Worker,
    stats: Arc<Stats>,
    version: u64,
    detections: Publisher<Detections>,
    collection_status: Arc<Publisher<CollectionStatus>>,
    collection: Option<Collection>,
    generation: u64,
    /// Latest Kinect frames and detections: a collection adds the pointed object's crop
    /// from the fixed camera's view.
    recent_kinect: VecDeque<CameraFrame>,
    last_detections: Option<Detections>,
    /// Hand open or closed and the tool pose, from the arm's state (its own subscription, at
    /// the control rate) and events.
    gripper: Arc<Mutex<Gripper>>,
    _subs: Vec<Subscription>,
    _alive: zenoh::liveliness::LivelinessToken,
    _status: StatusTask,
}

/// The supervisor's recipe for this actor.
pub fn child_spec(bus: Bus, cfg: DetectorConfig) -> ChildSpec {
    ChildSpec::new(ACTOR_NAME, move || (DetectorActor, DetectorArgs { bus: bus.clone(), cfg: cfg.clone() }))
}

impl Actor for DetectorActor {
    type Msg = DetectorMsg;
    type State = DetectorState;
    type Arguments = DetectorArgs;

    async fn pre_start(&self, myself: ActorRef<Self::Msg>, args: DetectorArgs) -> Result<Self::State, ActorProcessingErr> {
        let DetectorArgs { bus, cfg } = args;
        cfg.validate()?;
        let load_cfg = cfg.clone();
        let (engine, restored) = tokio::task::spawn_blocking(move || {
            let mut e = Engine::load(&load_cfg)?;
            let restored = e.restore_head();
            Ok::<_, crate::DetectorError>((e, restored))
        })
        .await??;
        match &restored {
            Some(UpdateOutcome::Applied { to, classes, .. }) => info!(version = to, classes, "head restored from the head cache"),
            Some(other) => warn!(outcome = ?other, "head cache not used; the checkpoint's head serves until the learner's update"),
            None => {}
        }
        let start_version = engine.version();
        if !engine.authenticates() {
            warn!("no model key configured: model updates from any peer are applied (set actors.detector.model_key)");
        }
        info!(
            checkpoint = %cfg.checkpoint.display(),
            classes = engine.detector().num_classes(),
            feature_dim = engine.detector().feature_dim(),
            "detector model loaded"
        );
        let sink = myself.clone();
        let worker = Worker::spawn(engine, cfg.threads, move |ev| {
            let _ = sink.cast(DetectorMsg::Worker(ev));
        })?;
        let node = bus.node(ACTOR_NAME)?;
        let robot = node.robot().clone();
        let detections = node.publisher(&keys::detections(&robot)).await?;
        let collection_status = Arc::new(node.publisher(&keys::collection_status(&robot)).await?);
        let gripper = Arc::new(Mutex::new(Gripper::default()));
        let g = gripper.clone();
        let subs = vec![
            node.subscribe_with(&keys::arm_state(&robot), move |e| g.lock().map(|mut g| g.on_state(&e.body)).is_ok()).await?,
            node.subscribe(&keys::camera_frame(&robot, CameraId::Kinect), myself.clone(), |e| DetectorMsg::Kinect(e.body)).await?,
            node.subscribe(&keys::camera_frame(&robot, CameraId::EyeInHand), myself.clone(), |e| DetectorMsg::EyeInHand(e.body))
                .await?,
            node.subscribe(&keys::model_update(&robot), myself.clone(), |e| DetectorMsg::Update(e.body)).await?,
            node.subscribe(&keys::collect(&robot), myself.clone(), |e| DetectorMsg::Collect(e.body)).await?,
            node.subscribe(&keys::arm_event(&robot), myself.clone(), |e| DetectorMsg::Arm(e.body, e.stamp_ns)).await?,
        ];
        let alive = node.alive().await?;
        let status = node.spawn_status(Duration::from_millis(cfg.status_period_ms)).await?;
        Ok(DetectorState {
            cfg,
            node,
            worker,
            stats: Arc::new(Stats::default()),
            version: start_version,
            detections,
            collection_status,
            collection: None,
            generation: 0,
            recent_kinect: VecDeque::new(),
            last_detections: None,
            gripper,
            _subs: subs,
            _alive: alive,
            _status: status,
        })
    }

    async fn handle(&self, myself: ActorRef<Self::Msg>, msg: Self::Msg, st: &mut Self::State) -> Result<(), ActorProcessingErr> {
        match msg {
            DetectorMsg::Kinect(frame) => {
                Stats::bump(&st.stats.frames_received);
                if st.recent_kinect.len() == RECENT_KINECT {
                    st.recent_kinect.pop_front();
                }
                st.recent_kinect.push_back(frame.clone());
                if st.worker.submit_frame(frame) {
                    Stats::bump(&st.stats.frames_dropped);
                }
            }
            DetectorMsg::Update(u) => st.worker.submit_update(u),
            DetectorMsg::Worker(ev) => on_worker(st, ev).await?,
            DetectorMsg::Collect(req) => {
                let span = info_span!("collection", id = req.collection_id, arm_request = req.arm_request_id, label = %req.label);
                on_collect(&myself, st, req).instrument(span).await
            }
            DetectorMsg::Arm(ev, sent_ns) => {
                if let Ok(mut g) = st.gripper.lock() {
                    g.on_event(&ev.kind, sent_ns);
                }
                let span = info_span!("arm_event", request = ev.request_id, motion = ev.motion_id);
                on_arm(&myself, st, ev).instrument(span).await
            }
            DetectorMsg::EyeInHand(frame) => match st.collection.as_mut() {
                Some(c) => {
                    let span = info_span!("collection", id = c.request().collection_id, frame_id = frame.frame_id);
                    let out = span.in_scope(|| c.on_frame(frame));
                    apply(&myself, st, out).instrument(span).await;
                }
                // No collection: the dialogue asks for a helix only after the collection's first status.
                None => debug!(frame_id = frame.frame_id, "eye-in-hand frame outside a collection"),
            },
            DetectorMsg::CollectionTimeout { collection_id, generation } => {
                if let Some(c) = st.collection.as_mut().filter(|c| c.request().collection_id == collection_id) {
                    if generation == st.generation {
                        let out = c.timed_out();
                        apply(&myself, st, out).await;
                    }
                }
            }
            DetectorMsg::FramesOverdue { collection_id } => {
                if let Some(c) = st.collection.as_mut().filter(|c| c.request().collection_id == collection_id) {
                    let out = c.frames_overdue();
                    apply(&myself, st, out).await;
                }
            }
            DetectorMsg::Stats(reply) => {
                let _ = reply.send(st.stats.snapshot(st.version));
            }
        }
        Ok(())
    }

    async fn post_stop(&self, _: ActorRef<Self::Msg>, st: &mut Self::State) -> Result<(), ActorProcessingErr> {
        st.worker.stop();
        info!(stats = ?st.stats.snapshot(st.version), "detector stopped");
        Ok(())
    }
}

async fn on_worker(st: &mut DetectorState, ev: WorkerEvent) -> Result<(), ActorProcessingErr> {
    match ev {
        WorkerEvent::Detections { mut detections, waited, inference } => {
            Stats::bump(&st.stats.frames_processed);
            let us = u64::try_from(inference.as_micros()).unwrap_or(u64::MAX);
            st.stats.inference_us.fetch_add(us, std::sync::atomic::Ordering::Relaxed);
            debug!(
                frame_id = detections.frame_id,
                n = detections.detections.len(),
                waited_ms = waited.as_secs_f64() * 1e3,
                inference_ms = inference.as_secs_f64() * 1e3,
                "detections"
            );
            let held = match st.gripper.lock() {
                Ok(g) => Some(g.filter(&st.cfg.held, detections.stamp_ns, std::mem::take(&mut detections.detections))),
                Err(_) => None,
            };
            if let Some((kept, dropped)) = held {
                detections.detections = kept;
                if dropped > 0 {
                    st.stats.held_dropped.fetch_add(dropped as u64, std::sync::atomic::Ordering::Relaxed);
                    debug!(dropped, "detections at the grasp centre dropped: the object in hand");
                }
            }
            if let Err(e) = st.detections.publish(&detections).await {
                warn!(error = %e, frame_id = detections.frame_id, "detections not published");
            }
            st.last_detections = Some(detections);
        }
        WorkerEvent::Update(UpdateOutcome::Applied { from, to, classes }) => {
            Stats::bump(&st.stats.updates_applied);
            st.version = to;
            info!(from, to, classes, "classification head swapped");
        }
        WorkerEvent::Update(UpdateOutcome::Stale { current, got }) => {
            Stats::bump(&st.stats.updates_stale);
            info!(current, got, "model update ignored: not newer than the head in use");
        }
        WorkerEvent::Update(UpdateOutcome::Refused { version, reason }) => {
            Stats::bump(&st.stats.updates_refused);
            warn!(version, reason = %reason, "model update refused; the current head keeps serving");
        }
        WorkerEvent::Update(UpdateOutcome::Rejected { version, reason }) => {
            Stats::bump(&st.stats.updates_rejected);
            warn!(version, reason = %reason, "model update rejected; the current head keeps serving");
        }
        WorkerEvent::FrameError { frame_id, error } => {
            Stats::bump(&st.stats.frame_errors);
            warn!(frame_id, error = %error, "frame not processed");
        }
        WorkerEvent::Died(why) => return Err(format!("inference thread died: {why}").into()),
    }
    Ok(())
}

async fn on_collect(myself: &ActorRef<DetectorMsg>, st: &mut DetectorState, req: CollectRequest) {
    if let Some(old) = st.collection.as_mut() {
        if old.request().collection_id == req.collection_id {
            debug!("duplicate collect request ignored");
            return;
        }
        let out = old.superseded(req.collection_id);
        apply(myself, st, out).await;
    }
    info!(collection = req.collection_id, arm_request = req.arm_request_id, label = %req.label, "collection started");
    let id = req.collection_id;
    let scene = st.last_detections.as_ref().and_then(|d| {
        scene_crop(&st.recent_kinect, d, &req.target, SCENE_CROP_RADIUS_M, SCENE_CROP_CONTEXT)
    });
    let window = st.last_detections.as_ref().and_then(|d| scene_window(&st.recent_kinect, d, &req.target, SCENE_CROP_RADIUS_M));
    debug!(found = scene.is_some(), window = window.is_some(), "scene crop and scene window of the pointed object");
    let mut c = Collection::new(req, CollectParams::from(&st.cfg));
    if let Some(crop) = scene {
        c.add_scene_crop(crop);
    }
    if let Some(w) = window {
        let proposals = scene_proposals(st, &w);
        debug!(n = proposals.len(), "depth-segment proposals in the scene window");
        c.set_scene(w, proposals);
    }
    st.collection = Some(c);
    arm_timeout(myself, st, id);
    // The dialogue waits for this first status before it asks the arm for the helix.
    if let Some(c) = st.collection.as_ref() {
        let status = c.status(CollectPhase::Collecting);
        publish_status(&st.collection_status, &status).await;
    }
}

async fn on_arm(myself: &ActorRef<DetectorMsg>, st: &mut DetectorState, ev: ArmEvent) {
    match st.collection.as_mut() {
        Some(c) if c.request().arm_request_id == ev.request_id => {
            let id = c.request().collection_id;
            let out = c.on_arm_event(&ev.kind);
            arm_timeout(myself, st, id);
            apply(myself, st, out).await;
        }
        // Another caller's motion (pointing, fetching), or a collection already over.
        _ => debug!("arm event outside a collection"),
    }
}

fn arm_timeout(myself: &ActorRef<DetectorMsg>, st: &mut DetectorState, collection_id: u64) {
    st.generation += 1;
    let generation = st.generation;
    myself.send_after(st.cfg.collection_timeout(), move || DetectorMsg::CollectionTimeout { collection_id, generation });
}

async fn publish_status(publisher: &Publisher<CollectionStatus>, status: &CollectionStatus) {
    if let Err(e) = publisher.publish(status).await {
        warn!(error = %e, collection = status.collection_id, "collection status not published");
    }
}

/// Carries out what the collection asked for; forgets it once it is over.
async fn apply(myself: &ActorRef<DetectorMsg>, st: &mut DetectorState, out: Vec<Output>) {
    for o in out {
        let Some(c) = st.collection.as_ref() else { return };
        if matches!(o, Output::Failed(_) | Output::Teach(_)) {
            st.stats.crops_rejected.fetch_add(u64::from(c.tally().rejected), std::sync::atomic::Ordering::Relaxed);
        }
        match o {
            Output::Status(s) => publish_status(&st.collection_status, &s).await,
            Output::AwaitFrames => {
                let collection_id = c.request().collection_id;
                myself.send_after(st.cfg.view_frame_wait(), move || DetectorMsg::FramesOverdue { collection_id });
            }
            Output::Failed(reason) => {
                let reason = fit_text(&reason);
                warn!(collection = c.request().collection_id, tally = ?c.tally(), reason = %reason, "collection failed");
                Stats::bump(&st.stats.collections_failed);
                let status = c.status(CollectPhase::Failed { reason });
                publish_status(&st.collection_status, &status).await;
            }
            Output::Teach(req) => {
                let status = c.status(CollectPhase::Collecting);
                info!(collection = c.request().collection_id, crops = req.crops.len(), tally = ?c.tally(), "sending teach request");
                send_teach(st, req, status);
            }
        }
    }
    if st.collection.as_ref().is_some_and(Collection::is_done) {
        st.collection = None;
    }
}

/// The depth-segment boxes the engine adds to the proposals of the scene window's frame, in
/// the window's pixels (none when depth proposals are off or the frame is gone).
fn scene_proposals(st: &DetectorState, window: &ImageCrop) -> Vec<BBox> {
    let dp = &st.cfg.depth_proposals;
    if !dp.propose {
        return Vec::new();
    }
    let Some(f) = st.recent_kinect.iter().find(|f| f.frame_id == window.frame_id) else { return Vec::new() };
    let rects: Vec<BBox<f64>> = hri_vision::table_blobs(&f.intrinsics, &f.pose, &f.depth_mm, &dp.blobs).into_iter().map(|b| b.rect).collect();
    proposals_in_window(&rects, window)
}

/// Queries the learner without holding up frames, then publishes `Sent` or `Failed`.
fn send_teach(st: &DetectorState, req: TeachRequest, status: CollectionStatus) {
    let node = st.node.clone();
    let publisher = st.collection_status.clone();
    let stats = st.stats.clone();
    let timeout = st.cfg.teach_timeout();
    let n = req.crops.len() as u64;
    let span = info_span!("teach", request_id = req.request_id, label = %req.label, crops = n);
    let task = async move {
        let svc = keys::teach(node.robot());
        let phase = match node.query(&svc, &req, timeout).await {
            Ok(env) => match env.body {
                TeachReply::Accepted { request_id, position } => {
                    info!(request_id, position, "learner accepted the teach request");
                    CollectPhase::Sent { request_id }
                }
                TeachReply::Rejected { reason, .. } => CollectPhase::Failed { reason: fit_text(&format!("the learner rejected it: {reason}")) },
            },
            Err(e) => CollectPhase::Failed { reason: fit_text(&format!("the learner did not take it: {e}")) },
        };
        match &phase {
            CollectPhase::Sent { .. } => {
                Stats::bump(&stats.collections_sent);
                stats.crops_kept.fetch_add(n, std::sync::atomic::Ordering::Relaxed);
            }
            CollectPhase::Failed { reason } => {
                Stats::bump(&stats.collections_failed);
                warn!(collection = status.collection_id, reason = %reason, "teach request failed");
            }
            CollectPhase::Collecting => {}
        }
        publish_status(&publisher, &CollectionStatus { phase, ..status }).await;
    };
    tokio::spawn(task.instrument(span));
}
