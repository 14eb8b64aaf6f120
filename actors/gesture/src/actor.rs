//! The GestureTracker actor: a thin shell around [`crate::pointing`] on the bus.

use std::time::{Duration, Instant};

use hri_bus::supervisor::ChildSpec;
use hri_bus::{Bus, Publisher, StatusTask, Subscription};
use hri_protocol::{keys, Detections, PointingOutcome, PointingRequest, PointingTarget, Skeleton};
use ractor::{Actor, ActorProcessingErr, ActorRef, RpcReplyPort};
use serde::{Deserialize, Serialize};
use tracing::{debug, info_span, warn};

use crate::pointing::{resolve, PointingConfig, SkeletonWindow, SteadyPose};

/// Configuration of the GestureTracker.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GestureConfig {
    pub pointing: PointingConfig,
    /// Longest time a pointing request waits for the actor, ms.
    pub reply_timeout_ms: u64,
    /// Period of the status publication, ms.
    pub status_period_ms: u64,
}

impl Default for GestureConfig {
    fn default() -> Self {
        Self { pointing: PointingConfig::default(), reply_timeout_ms: 1000, status_period_ms: 1000 }
    }
}

/// Messages of the actor.
pub enum GestureMsg {
    Skeleton(Skeleton),
    Detections(Detections),
    Point(PointingRequest, RpcReplyPort<PointingTarget>),
}

/// Arguments: everything `pre_start` needs to rebuild the actor after a restart.
#[derive(Clone)]
pub struct GestureArgs {
    pub bus: Bus,
    pub cfg: GestureConfig,
}

/// The GestureTracker actor.
pub struct GestureTracker;

pub struct GestureState {
    cfg: GestureConfig,
    epoch: Instant,
    window: SkeletonWindow,
    steady: SteadyPose,
    detections: Option<(u64, Detections)>,
    publisher: Publisher<PointingTarget>,
    _subs: Vec<Subscription>,
    _alive: Box<dyn std::any::Any + Send + Sync>,
    _status: StatusTask,
}

/// Actor name on the bus and in the supervisor.
pub const ACTOR_NAME: &str = "gesture";

/// The supervisor's recipe for the GestureTracker.
pub fn child_spec(bus: Bus, cfg: GestureConfig) -> ChildSpec {
    ChildSpec::new(ACTOR_NAME, move || (GestureTracker, GestureArgs { bus: bus.clone(), cfg: cfg.clone() }))
}

impl GestureState {
    fn now_ns(&self) -> u64 {
        u64::try_from(self.epoch.elapsed().as_nanos()).unwrap_or(u64::MAX)
    }

    fn outcome(&self, now: u64) -> PointingOutcome {
        let p = &self.cfg.pointing;
        let Some(ray) = self.window.ray(now, p) else { return PointingOutcome::NoPerson };
        let max_age = p.max_detections_age_ms.saturating_mul(1_000_000);
        match &self.detections {
            Some((t, d)) if now.saturating_sub(*t) <= max_age => resolve(&ray, &d.detections, p),
            _ => PointingOutcome::NothingThere,
        }
    }
}

impl Actor for GestureTracker {
    type Msg = GestureMsg;
    type State = GestureState;
    type Arguments = GestureArgs;

    async fn pre_start(&self, myself: ActorRef<Self::Msg>, args: GestureArgs) -> Result<Self::State, ActorProcessingErr> {
        let node = args.bus.node(ACTOR_NAME)?;
        let robot = args.bus.robot().clone();
        let timeout = Duration::from_millis(args.cfg.reply_timeout_ms.max(1));
        let subs = vec![
            node.subscribe(&keys::skeleton(&robot), myself.clone(), |env| GestureMsg::Skeleton(env.body)).await?,
            node.subscribe(&keys::detections(&robot), myself.clone(), |env| GestureMsg::Detections(env.body)).await?,
            node.serve(&keys::pointing(&robot), myself.clone(), |env, reply| GestureMsg::Point(env.body, reply), timeout).await?,
        ];
        let publisher = node.publisher(&keys::pointing_target(&robot)).await?;
        let alive = node.alive().await?;
        let status = node.spawn_status(Duration::from_millis(args.cfg.status_period_ms.max(10))).await?;
        Ok(GestureState {
            cfg: args.cfg,
            epoch: Instant::now(),
            window: SkeletonWindow::default(),
            steady: SteadyPose::default(),
            detections: None,
            publisher,
            _subs: subs,
            _alive: Box::new(alive),
            _status: status,
        })
    }

    async fn handle(&self, _myself: ActorRef<Self::Msg>, msg: Self::Msg, state: &mut Self::State) -> Result<(), ActorProcessingErr> {
        let now = state.now_ns();
        match msg {
            GestureMsg::Skeleton(s) => {
                if let Err(e) = state.window.push(&s, now, &state.cfg.pointing) {
                    debug!(person = s.person_id, error = %e, "skeleton frame gives no ray");
                    return Ok(());
                }
                let ray = state.window.ray(now, &state.cfg.pointing);
                if state.steady.update(ray.as_ref(), now, &state.cfg.pointing) {
                    let target = {
                        let _span = info_span!("gesture.steady_pose", person = s.person_id).entered();
                        PointingTarget { request_id: None, outcome: state.outcome(now) }
                    };
                    if let Err(e) = state.publisher.publish(&target).await {
                        warn!(error = %e, "steady-pose target not published");
                    }
                }
            }
            GestureMsg::Detections(d) => {
                if d.camera == hri_protocol::CameraId::Kinect {
                    state.detections = Some((now, d));
                }
            }
            GestureMsg::Point(req, reply) => {
                let target = {
                    let _span = info_span!("gesture.point", request = req.id).entered();
                    let target = PointingTarget { request_id: Some(req.id), outcome: state.outcome(now) };
                    debug!(outcome = ?target.outcome, "answered");
                    if reply.send(target.clone()).is_err() {
                        debug!(request = req.id, "requester gone before the answer");
                    }
                    target
                };
                if let Err(e) = state.publisher.publish(&target).await {
                    warn!(error = %e, "pointing answer not published");
                }
            }
        }
        Ok(())
    }
}
