//! The simulated world on the bus: renders the fixed Kinect at a steady rate and the
//! eye-in-hand camera on every `ViewReached` (at the event's camera pose) and otherwise at a
//! low rate (at the latest `ArmState.camera_pose`); a `Grasped` event attaches the object
//! nearest the grasp centre to the tool, a `Released` hands it to the person.
//!
//! Subscribes: `keys::arm_state`, `keys::arm_event`. Publishes:
//! `keys::camera_frame(robot, Kinect)`, `keys::camera_frame(robot, EyeInHand)`.
//! Ground truth is read through the [`SimWorld`] handle given to [`world_child_spec`].

use std::sync::Arc;
use std::time::Duration;

use hri_bus::supervisor::ChildSpec;
use hri_bus::{Bus, StatusTask, Subscription};
use hri_protocol::envelope::now_ns;
use hri_protocol::{keys, ArmEvent, ArmEventKind, ArmState, CameraId};
use ractor::{Actor, ActorProcessingErr, ActorRef};
use serde::{Deserialize, Serialize};
use tracing::{info, info_span, warn};

use hri_sim::sim_world::GraspOutcome;
use hri_sim::{Camera, Intrinsics, RenderConfig, Renderer, SimError, SimWorld};

use crate::render_queue::{Job, RenderQueue};

/// Name of the world actor (its node, liveliness token and status key).
pub const WORLD_ACTOR: &str = "sim-world";

/// Size and rate of one simulated camera stream.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraStream {
    /// Image width, pixels (the Kinect's 62 degree horizontal field of view at any size).
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Periodic frames per second; 0 turns periodic frames off.
    pub rate_hz: f64,
}

impl CameraStream {
    /// Pinhole intrinsics: focal length scaled from the Kinect's 525 px at 640 wide.
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics::with_kinect_fov(self.width, self.height)
    }

    fn validate(&self, what: &str) -> Result<(), SimError> {
        let side = 8..=hri_protocol::MAX_IMAGE_SIDE;
        if !side.contains(&self.width) || !side.contains(&self.height) {
            return Err(SimError::InvalidConfig(format!("{what}: {}x{} is not within 8..=2048", self.width, self.height)));
        }
        if !(self.rate_hz.is_finite() && (0.0..=60.0).contains(&self.rate_hz)) {
            return Err(SimError::InvalidConfig(format!("{what}: rate {} Hz is not in 0..=60", self.rate_hz)));
        }
        Ok(())
    }

    fn period(&self) -> Option<Duration> {
        (self.rate_hz > 0.0).then(|| Duration::from_secs_f64(1.0 / self.rate_hz))
    }
}

/// Configuration of the world actor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WorldActorConfig {
    /// The fixed Kinect: the detector's 400x400 input size by default, 3 frames/s (a
    /// 400x400 frame costs about 25 ms of CPU on the 2-core reference machine).
    pub kinect: CameraStream,
    /// The eye-in-hand camera's periodic frames (views on `ViewReached` come in addition).
    pub eye_in_hand: CameraStream,
    /// Shading, shadows, sensor noise.
    pub render: RenderConfig,
    /// Grasp centre along the tool (flange) z axis, metres: the BarrettHand's 0.15 m.
    pub grasp_offset_m: f64,
    /// An object's box must be this close to the grasp centre to be picked up, metres.
    pub grasp_radius_m: f64,
}

impl Default for WorldActorConfig {
    fn default() -> Self {
        Self {
            kinect: CameraStream { width: 400, height: 400, rate_hz: 3.0 },
            eye_in_hand: CameraStream { width: 400, height: 400, rate_hz: 0.5 },
            render: RenderConfig::default(),
            grasp_offset_m: 0.15,
            grasp_radius_m: 0.05,
        }
    }
}

impl WorldActorConfig {
    /// Checks sizes, rates and grasp distances.
    pub fn validate(&self) -> Result<(), SimError> {
        self.kinect.validate("kinect")?;
        self.eye_in_hand.validate("eye_in_hand")?;
        for (what, v) in [("grasp_offset_m", self.grasp_offset_m), ("grasp_radius_m", self.grasp_radius_m)] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(SimError::InvalidConfig(format!("{what} = {v} is not in 0..=1 m")));
            }
        }
        Ok(())
    }
}

/// The world actor's messages.
#[derive(Debug)]
pub enum WorldMsg {
    KinectTick,
    EyeTick,
    Arm(ArmState),
    Event(ArmEvent),
}

/// Arguments (rebuilt state on every restart comes from these).
pub struct WorldArgs {
    pub bus: Bus,
    pub cfg: WorldActorConfig,
    pub world: SimWorld,
}

/// Live state of the world actor.
pub struct WorldActorState {
    world: SimWorld,
    cfg: WorldActorConfig,
    queue: RenderQueue,
    kinect: Camera,
    eye: Intrinsics,
    ticks: Vec<tokio::task::JoinHandle<()>>,
    _subs: Vec<Subscription>,
    _alive: zenoh::liveliness::LivelinessToken,
    _status: StatusTask,
}

/// The simulated world actor.
pub struct WorldActor;

impl WorldActor {
    fn periodic(state: &WorldActorState, camera: CameraId) {
        if state.queue.periodic_waiting(camera) {
            return;
        }
        let cam = match camera {
            CameraId::Kinect => state.kinect,
            CameraId::EyeInHand => match state.world.camera_pose() {
                Some(pose) => Camera { intrinsics: state.eye, pose },
                None => return,
            },
        };
        state.queue.submit(Job { camera, cam, world: state.world.render_world(), view: false });
    }

    fn on_event(state: &WorldActorState, ev: ArmEvent) {
        let _span = info_span!("sim_world_event", motion_id = ev.motion_id).entered();
        match ev.kind {
            ArmEventKind::ViewReached { index, of, camera_pose } => {
                let cam = Camera { intrinsics: state.eye, pose: camera_pose };
                state.queue.submit(Job { camera: CameraId::EyeInHand, cam, world: state.world.render_world(), view: true });
                tracing::debug!(index, of, "view frame queued");
            }
            ArmEventKind::Grasped => match state.world.on_grasped(state.cfg.grasp_offset_m, state.cfg.grasp_radius_m) {
                GraspOutcome::Attached { instance_id, name, distance } => {
                    info!(instance_id, object = %name, distance_m = distance, "grasped")
                }
                other => warn!(outcome = ?other, "gripper closed on nothing"),
            },
            ArmEventKind::Released => match state.world.on_released(ev.motion_id, now_ns()) {
                Some(h) => info!(instance_id = h.instance_id, object = %h.name, class = %h.class_name, "handed over"),
                None => info!("gripper opened with nothing in it"),
            },
            _ => {}
        }
    }
}

impl Actor for WorldActor {
    type Msg = WorldMsg;
    type State = WorldActorState;
    type Arguments = WorldArgs;

    async fn pre_start(&self, myself: ActorRef<WorldMsg>, args: WorldArgs) -> Result<WorldActorState, ActorProcessingErr> {
        let WorldArgs { bus, cfg, world } = args;
        cfg.validate()?;
        let node = bus.node(WORLD_ACTOR)?;
        let robot = bus.robot().clone();
        let kinect_pub = Arc::new(node.publisher(&keys::camera_frame(&robot, CameraId::Kinect)).await?);
        let eye_pub = Arc::new(node.publisher(&keys::camera_frame(&robot, CameraId::EyeInHand)).await?);
        let queue = RenderQueue::spawn(Renderer::new(cfg.render.clone()), kinect_pub, eye_pub, world.clone())?;
        let subs = vec![
            node.subscribe(&keys::arm_state(&robot), myself.clone(), |env| WorldMsg::Arm(env.body)).await?,
            node.subscribe(&keys::arm_event(&robot), myself.clone(), |env| WorldMsg::Event(env.body)).await?,
        ];
        let mut ticks = Vec::new();
        if let Some(p) = cfg.kinect.period() {
            ticks.push(myself.send_interval(p, || WorldMsg::KinectTick));
        }
        if let Some(p) = cfg.eye_in_hand.period() {
            ticks.push(myself.send_interval(p, || WorldMsg::EyeTick));
        }
        let alive = node.alive().await?;
        let status = node.spawn_status(Duration::from_secs(1)).await?;
        info!(actor = WORLD_ACTOR, objects = world.truth().objects.len(), "sim world up");
        Ok(WorldActorState {
            kinect: Camera::fixed(cfg.kinect.intrinsics()),
            eye: cfg.eye_in_hand.intrinsics(),
            world,
            cfg,
            queue,
            ticks,
            _subs: subs,
            _alive: alive,
            _status: status,
        })
    }

    async fn handle(&self, _: ActorRef<WorldMsg>, msg: WorldMsg, state: &mut WorldActorState) -> Result<(), ActorProcessingErr> {
        match msg {
            WorldMsg::KinectTick => Self::periodic(state, CameraId::Kinect),
            WorldMsg::EyeTick => Self::periodic(state, CameraId::EyeInHand),
            WorldMsg::Arm(s) => state.world.on_arm_state(s.tool_pose, s.camera_pose),
            WorldMsg::Event(ev) => Self::on_event(state, ev),
        }
        Ok(())
    }

    async fn post_stop(&self, _: ActorRef<WorldMsg>, state: &mut WorldActorState) -> Result<(), ActorProcessingErr> {
        for t in &state.ticks {
            t.abort();
        }
        Ok(())
    }
}

/// How the supervisor starts (and restarts) the world actor. The world's state lives in
/// `world`, so a restart keeps held and handed-over objects.
pub fn world_child_spec(bus: Bus, cfg: WorldActorConfig, world: SimWorld) -> Result<ChildSpec, SimError> {
    cfg.validate()?;
    Ok(ChildSpec::new(WORLD_ACTOR, move || (WorldActor, WorldArgs { bus: bus.clone(), cfg: cfg.clone(), world: world.clone() })))
}
