//! Roles (which actors a process runs), their config files, and `hri demo`.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use hri_bus::supervisor::{ChildSpec, RestartPolicy, SupervisorHandle};
use hri_bus::{config, Bus};
use hri_protocol::RobotId;
use hri_sim::scenario::Scenario;
use hri_sim::sim_world::SimWorld;
use hri_sim::Outcome;
use hri_sim_actors::{PersonConfig, PersonHandle, Voice};
use serde::{Deserialize, Serialize};
use tracing::{error, info, warn};

/// `deploy/zenoh/local.json5`, the default for `hri run`.
const LOCAL_CONFIG: &str = include_str!("../zenoh/local.json5");

/// Which actors a process runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Role {
    /// wam, gesture, speech, tts, interaction (and the sim world in simulation).
    RobotPc,
    /// detector, learner.
    GpuHost,
    /// Everything in one process.
    All,
}

impl Role {
    /// The actors of the role, in start order.
    pub fn actors(self) -> &'static [Actor] {
        use Actor::*;
        match self {
            Role::RobotPc => &[Wam, Gesture, Speech, Tts, Interaction],
            Role::GpuHost => &[Detector, Learner],
            Role::All => &[Wam, Gesture, Speech, Tts, Interaction, Detector, Learner],
        }
    }

    /// Whether the role runs `actor`.
    pub fn runs(self, actor: Actor) -> bool {
        self.actors().contains(&actor)
    }
}

/// An actor that `hri run` starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Actor {
    Wam,
    Gesture,
    Speech,
    Tts,
    Interaction,
    Detector,
    Learner,
}

impl Actor {
    /// Its name on the bus: key segment, status key, liveliness token, supervisor child.
    pub fn name(self) -> &'static str {
        match self {
            Actor::Wam => hri_wam::ACTOR_NAME,
            Actor::Gesture => hri_gesture::ACTOR_NAME,
            Actor::Speech => hri_speech::ACTOR_NAME,
            Actor::Tts => hri_tts::ACTOR_NAME,
            Actor::Interaction => hri_interaction::ACTOR_NAME,
            // The crates are left out of builds without the `torch` feature; the names are
            // checked against theirs in the tests.
            Actor::Detector => "detector",
            Actor::Learner => "learner",
        }
    }

    /// Whether this build has it (the detector and the learner need the `torch` feature).
    pub fn in_build(self) -> bool {
        cfg!(feature = "torch") || !matches!(self, Actor::Detector | Actor::Learner)
    }
}

/// A role config file (TOML). Every key is optional.
#[derive(Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RoleConfig {
    /// Robot id, overriding `--robot`.
    pub robot: Option<String>,
    /// Zenoh config (json5), relative to the role file; `--zenoh` overrides it.
    pub zenoh: Option<std::path::PathBuf>,
    /// Restart intensity of the root supervisor.
    #[serde(default)]
    pub restart: RestartConfig,
    /// The simulated workbench (and person) in place of the real cameras and operator;
    /// absent: no simulation. Only roles that run the arm (robot-pc, all) may have it.
    pub sim: Option<SimConfig>,
    /// Settings of each actor; see each crate's config type for the keys.
    #[serde(default)]
    pub actors: ActorConfigs,
    /// Start although the Zenoh config listens beyond this host without mutual TLS and access
    /// control (anyone who reaches the port could command the arm); logged at every start.
    #[serde(default)]
    pub insecure_network: bool,
    /// The robots a gpu-host serves; absent: the one robot of `robot` / `--robot`.
    pub fleet: Option<FleetConfig>,
}

/// `[fleet]` of a gpu-host role file: one GPU host serving the detector and the learner of
/// several robots on one Zenoh network.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct FleetConfig {
    /// Every robot served, the role's own `robot` among them.
    pub robots: Vec<String>,
    pub classes: ClassSharing,
}

/// Whether a class taught to one robot of a fleet is known to the others.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ClassSharing {
    /// One registry for the fleet: a lesson, forget or rollback on any robot reaches all of them,
    /// with the teaching robot in the lesson's provenance.
    #[default]
    Shared,
    /// A registry per robot: the role's own robot keeps `[actors.learner] data_dir`, each other
    /// robot has `<data_dir>/fleet/<robot>`.
    PerRobot,
}

/// The robots of a process beside its own (`[fleet]`), on the same session.
#[derive(Debug, Clone, Default)]
pub struct Fleet {
    pub others: Vec<Bus>,
    pub classes: ClassSharing,
}

impl Fleet {
    /// The fleet of `cfg` for a process whose own bus is `bus`; checks the ids and the role.
    pub fn of(cfg: Option<&FleetConfig>, role: Role, bus: &Bus) -> Result<Self> {
        let others = fleet_robots(cfg, role, bus.robot())?.into_iter().map(|r| bus.for_robot(r)).collect();
        Ok(Self { others, classes: cfg.map(|f| f.classes).unwrap_or_default() })
    }
}

/// The robots of `[fleet]` other than `own`, checked: a gpu-host role, valid ids named once,
/// `own` among them.
fn fleet_robots(cfg: Option<&FleetConfig>, role: Role, own: &RobotId) -> Result<Vec<RobotId>> {
    let Some(f) = cfg.filter(|f| !f.robots.is_empty()) else { return Ok(Vec::new()) };
    if role != Role::GpuHost {
        bail!("[fleet] is for a gpu-host serving several robots; robot-pc and all run one robot's arm (drop [fleet] or use --role gpu-host)");
    }
    let mut ids = Vec::new();
    for r in &f.robots {
        let id = RobotId::new(r).with_context(|| format!("[fleet] robots: {r:?}"))?;
        if ids.contains(&id) {
            bail!("[fleet] robots names {r} twice");
        }
        ids.push(id);
    }
    if !ids.contains(own) {
        bail!("[fleet] robots {:?} does not name this host's own robot {own} (`robot` in the role file or --robot)", f.robots);
    }
    Ok(ids.into_iter().filter(|r| r != own).collect())
}

/// `[actors.<name>]` tables of a role file; a missing table takes the actor's defaults.
#[derive(Debug, Default, Clone, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActorConfigs {
    pub wam: hri_wam::WamActorConfig,
    pub gesture: hri_gesture::GestureConfig,
    pub speech: hri_speech::SpeechConfig,
    pub tts: hri_tts::TtsConfig,
    pub interaction: hri_interaction::InteractionConfig,
    #[cfg(feature = "torch")]
    pub detector: hri_detector::DetectorConfig,
    #[cfg(feature = "torch")]
    pub learner: hri_learner::config::LearnerConfig,
}

/// `[sim]` of a role file.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Scenario whose scene is the workbench (and whose script the person plays): a built-in
    /// name (fig1, correct_existing, ambiguous, not_on_table, forget_undo) or a TOML file.
    pub scenario: String,
    /// Seeds the world's appearance and the person's pointing noise.
    pub seed: u64,
    /// Run the simulated person playing the scenario's script.
    pub person: bool,
    /// With `person`: exit when the script ends, 0 when it passed, non-zero when it failed.
    pub exit_when_done: bool,
    /// The world actor: camera sizes and rates, rendering, grasp distances.
    pub world: hri_sim_actors::WorldActorConfig,
    /// The person actor (its `seed` is replaced by `seed` above).
    pub person_settings: hri_sim_actors::PersonConfig,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            scenario: "fig1".into(),
            seed: 7,
            person: false,
            exit_when_done: false,
            world: Default::default(),
            person_settings: Default::default(),
        }
    }
}

/// `[restart]` of a role file.
#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RestartConfig {
    /// Restarts of one actor allowed within `within_s` before the process exits non-zero.
    pub max_restarts: u32,
    pub within_s: u64,
    /// First backoff; doubles per restart up to `backoff_max_ms`.
    pub backoff_ms: u64,
    pub backoff_max_ms: u64,
}

impl Default for RestartConfig {
    fn default() -> Self {
        let p = RestartPolicy::default();
        Self {
            max_restarts: p.max_restarts,
            within_s: p.within.as_secs(),
            backoff_ms: p.backoff_initial.as_millis() as u64,
            backoff_max_ms: p.backoff_max.as_millis() as u64,
        }
    }
}

impl RestartConfig {
    fn policy(&self) -> RestartPolicy {
        RestartPolicy {
            max_restarts: self.max_restarts,
            within: Duration::from_secs(self.within_s),
            backoff_initial: Duration::from_millis(self.backoff_ms),
            backoff_max: Duration::from_millis(self.backoff_max_ms),
        }
    }
}

/// Reads a role file, naming it in errors.
pub fn load_role_config(path: &Path) -> Result<RoleConfig> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut cfg: RoleConfig = toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    if let (Some(z), Some(dir)) = (&cfg.zenoh, path.parent()) {
        if z.is_relative() {
            cfg.zenoh = Some(dir.join(z));
        }
    }
    Ok(cfg)
}

/// The learner settings for robot `robot` of a fleet (`own`: the process's own robot).
#[cfg(feature = "torch")]
fn learner_for(cfg: &hri_learner::config::LearnerConfig, fleet: &Fleet, robot: &RobotId, own: bool) -> hri_learner::config::LearnerConfig {
    let mut l = cfg.clone();
    if !own && fleet.classes == ClassSharing::PerRobot {
        l.data_dir = cfg.data_dir.join("fleet").join(robot.as_str());
    }
    l
}

/// The supervised actors of `role` that this build provides, in start order; a gpu-host
/// serving a `fleet` runs a detector per robot and one learner (shared classes) or one per robot.
pub fn children(role: Role, bus: &Bus, fleet: &Fleet, cfg: &ActorConfigs) -> Vec<ChildSpec> {
    let mut specs = Vec::new();
    let robots: Vec<(&Bus, bool)> = std::iter::once((bus, true)).chain(fleet.others.iter().map(|b| (b, false))).collect();
    for &actor in role.actors() {
        let b = bus.clone();
        let spec: Vec<ChildSpec> = match actor {
            Actor::Wam => vec![hri_wam::child_spec(b, cfg.wam.clone())],
            Actor::Gesture => vec![hri_gesture::child_spec(b, cfg.gesture.clone())],
            Actor::Speech => vec![hri_speech::child_spec(b, cfg.speech.clone())],
            Actor::Tts => vec![hri_tts::child_spec(b, cfg.tts.clone())],
            Actor::Interaction => vec![hri_interaction::child_spec(b, cfg.interaction.clone())],
            #[cfg(feature = "torch")]
            Actor::Detector => robots
                .iter()
                .map(|&(rb, own)| {
                    // Beside its learner the detector applies only updates signed with its key.
                    let mut d = cfg.detector.clone();
                    if role.runs(Actor::Learner) {
                        let l = learner_for(&cfg.learner, fleet, rb.robot(), own);
                        d.model_key.get_or_insert_with(|| l.model_key_path());
                        let cache = if own || fleet.classes == ClassSharing::PerRobot {
                            "detector-head.bin".to_owned()
                        } else {
                            format!("detector-head-{}.bin", rb.robot())
                        };
                        d.head_cache.get_or_insert_with(|| l.data_dir.join(cache));
                    }
                    hri_detector::child_spec(rb.clone(), d).on_bus(rb.clone())
                })
                .collect(),
            #[cfg(feature = "torch")]
            Actor::Learner => match fleet.classes {
                ClassSharing::Shared => vec![hri_learner::actor::child_spec(b, fleet.others.clone(), cfg.learner.clone())],
                ClassSharing::PerRobot => robots
                    .iter()
                    .map(|&(rb, own)| {
                        let l = learner_for(&cfg.learner, fleet, rb.robot(), own);
                        hri_learner::actor::child_spec(rb.clone(), Vec::new(), l).on_bus(rb.clone())
                    })
                    .collect(),
            },
            #[cfg(not(feature = "torch"))]
            Actor::Detector | Actor::Learner => Vec::new(),
        };
        // Beside the arm only the arm's own failure may stop the process (the arm then holds
        // its position): losing the voice, the ears or the detector parks that actor and the
        // arm runs on. The GPU host has no arm: it exits for systemd to restart it.
        let critical = actor == Actor::Wam || !role.runs(Actor::Wam);
        specs.extend(spec.into_iter().map(|s| if critical { s } else { s.non_critical() }));
    }
    specs
}

/// The simulated workbench of a `[sim]` table, as started next to the role's actors.
pub struct SimParts {
    pub scenario: Scenario,
    /// Ground truth: object poses, what was grasped and handed over.
    pub world: SimWorld,
    /// The world actor.
    pub world_spec: ChildSpec,
    /// With `person`: the person actor and its handle (transcript, outcome).
    pub person: Option<(ChildSpec, PersonHandle)>,
}

/// The sim world and person of a `[sim]` table; `voice` renders the person's lines as audio.
pub fn sim_children(sim: &SimConfig, bus: &Bus, voice: Option<Arc<dyn Voice>>) -> Result<SimParts> {
    let scenario = load_scenario(&sim.scenario)?;
    let world = SimWorld::from_scene(&scenario.scene, Some(sim.seed)).context("building the sim world")?;
    let world_spec = hri_sim_actors::world_child_spec(bus.clone(), sim.world.clone(), world.clone())?;
    let person = sim.person.then(|| {
        let cfg = PersonConfig { seed: sim.seed, ..sim.person_settings.clone() };
        hri_sim_actors::person_child_spec_with_voice(bus.clone(), cfg, scenario.clone(), world.clone(), voice)
    });
    Ok(SimParts { scenario, world, world_spec, person })
}

/// What the scenario asks of the robot's actors (`[robot]`): asking about unnamed objects.
pub fn apply_scenario(actors: &mut ActorConfigs, scenario: &Scenario) {
    if scenario.robot.ask {
        actors.interaction.ask.enabled = true;
    }
}

/// A built-in scenario name or a scenario file.
pub fn load_scenario(name: &str) -> Result<Scenario> {
    let p = crate::home::resolve(Path::new(name));
    if p.is_file() {
        return Scenario::load(&p).with_context(|| format!("scenario {}", p.display()));
    }
    Scenario::builtin(name).with_context(|| format!("scenario {name:?} (not a built-in, and no file of that name: {})", crate::home::candidates(Path::new(name)).iter().take(3).map(|c| c.display().to_string()).collect::<Vec<_>>().join(", ")))
}

/// Points the actors' relative paths to shipped files (the model checkpoints) at where they
/// are found from this folder ([`crate::home`]); an error names every path tried.
pub fn find_shipped_files(cfg: &mut ActorConfigs) -> Result<()> {
    #[cfg(feature = "torch")]
    {
        cfg.detector.checkpoint = crate::home::find(&cfg.detector.checkpoint, "the detector's checkpoint").map_err(anyhow::Error::msg)?;
        cfg.learner.checkpoint = crate::home::find(&cfg.learner.checkpoint, "the learner's checkpoint").map_err(anyhow::Error::msg)?;
    }
    #[cfg(not(feature = "torch"))]
    let _ = cfg;
    Ok(())
}

/// Ctrl-C or SIGTERM (systemd's stop).
async fn stop_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        if let Ok(mut term) = signal(SignalKind::terminate()) {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
            }
            return;
        }
    }
    let _ = tokio::signal::ctrl_c().await;
}

/// `hri run`: opens the session, starts the role's actors under the root supervisor, and
/// runs until Ctrl-C or SIGTERM (or, with `[sim] exit_when_done`, until the person's script
/// ends); exits non-zero when the supervisor gives up or the script failed.
pub async fn run(role: Role, config_path: Option<&Path>, zenoh_path: Option<&Path>, robot: RobotId, print_config: bool, console: bool) -> Result<()> {
    let mut cfg = match config_path {
        Some(p) => load_role_config(&crate::home::find(p, "role config").map_err(anyhow::Error::msg)?)?,
        None => RoleConfig::default(),
    };
    if console && role == Role::All {
        // A laptop session: the simulated workbench (fig1's table, no simulated person) and,
        // unless configured, a rendered negative bank, so teaching works out of the box.
        let sim = cfg.sim.get_or_insert_with(SimConfig::default);
        sim.person = false;
        #[cfg(feature = "torch")]
        if cfg.actors.learner.base_dataset.is_none() {
            cfg.actors.learner.base_dataset = Some(negative_bank_dataset(Path::new("data"), sim.seed)?);
        }
        // As in the demo: the compact model is unsure of small objects at the Kinect's distance.
        #[cfg(feature = "torch")]
        if config_path.is_none() {
            cfg.actors.detector.score_threshold = SCORE_THRESHOLD;
        }
    }
    if print_config {
        print!("{}", effective_config_toml(&cfg)?);
        return Ok(());
    }
    if role.runs(Actor::Detector) || role.runs(Actor::Learner) {
        find_shipped_files(&mut cfg.actors)?;
    }
    let robot = match &cfg.robot {
        Some(r) => RobotId::new(r).context("robot in role config")?,
        None => robot,
    };
    if console && !role.runs(Actor::Speech) {
        bail!("--console types what the person says: it needs the speech actor (role all or robot-pc)");
    }
    if cfg.sim.is_some() && role == Role::GpuHost {
        bail!("[sim] runs the world next to the arm: give it to the robot-pc or all role, not gpu-host");
    }
    let absent: Vec<&str> = role.actors().iter().filter(|a| !a.in_build()).map(|a| a.name()).collect();
    if !absent.is_empty() {
        bail!("role {} needs {absent:?}, which this build leaves out (built without the `torch` feature?)", role_name(role));
    }
    let zcfg = match zenoh_path.or(cfg.zenoh.as_deref()) {
        Some(p) => config::from_file(p)?,
        None => zenoh::Config::from_json5(LOCAL_CONFIG).map_err(|e| anyhow::anyhow!("built-in config: {e}"))?,
    };
    if let Some(endpoint) = config::unguarded_listen_endpoint(&zcfg) {
        if !cfg.insecure_network {
            bail!(
                "the Zenoh config listens on {endpoint} without mutual TLS and access control: anyone who reaches it \
                 could command the arm. Use deploy/zenoh/router-tls.json5 (deploy/DEPLOY.md, section 3), listen on \
                 127.0.0.1 only, or set insecure_network = true in the role file to accept the risk"
            );
        }
        warn!(%endpoint, "INSECURE: listening without mutual TLS and access control (insecure_network = true); anyone who reaches it can command the arm");
    }
    let bus = Bus::open(zcfg, robot.clone()).await.context("opening the Zenoh session (is port 7447 taken? pass --zenoh)")?;
    let fleet = Fleet::of(cfg.fleet.as_ref(), role, &bus)?;
    // The supervisor is alive (and reports its restarts) on every robot it serves.
    let mut _alive = Vec::new();
    for b in std::iter::once(&bus).chain(&fleet.others) {
        let node = b.node(&format!("supervisor-{}", role_name(role)))?;
        _alive.push((node.alive().await?, node.spawn_status(Duration::from_secs(1)).await?));
    }
    let mut actors = cfg.actors.clone();
    let (mut specs, person) = match &cfg.sim {
        Some(sim) => {
            let parts = sim_children(sim, &bus, None)?;
            apply_scenario(&mut actors, &parts.scenario);
            let mut specs = vec![parts.world_spec];
            let person = parts.person.map(|(spec, h)| {
                specs.push(spec);
                h
            });
            (specs, person)
        }
        None => (Vec::new(), None),
    };
    let role_specs = children(role, &bus, &fleet, &actors);
    let provided: Vec<&str> = role_specs.iter().map(|s| s.name()).collect();
    let served: Vec<String> = fleet.others.iter().map(|b| b.robot().to_string()).collect();
    info!(robot = %robot, fleet = ?served, classes = ?fleet.classes, role = role_name(role), actors = ?provided, sim = cfg.sim.is_some(), "starting");
    specs.extend(role_specs);
    let exit_when_done = cfg.sim.as_ref().is_some_and(|s| s.exit_when_done);
    let printer = person.as_ref().map(|p| {
        let mut live = p.subscribe();
        tokio::spawn(async move {
            while let Ok(e) = live.recv().await {
                println!("[{:6.1} s] {:?}: {}", e.t_s, e.who, e.text);
            }
        })
    });
    let sup = SupervisorHandle::start(specs, cfg.restart.policy(), Some(bus.clone())).await?;
    let script = person.clone();
    let console_bus = bus.clone();
    let result = sup
        .run_until(async move {
            if console {
                tokio::select! {
                    _ = stop_signal() => {}
                    r = crate::console::run(&console_bus) => if let Err(e) = r { error!(error = %e, "console stopped") },
                }
                return;
            }
            match script {
                Some(p) if exit_when_done => {
                    tokio::select! {
                        _ = stop_signal() => {}
                        _ = p.wait_done(Duration::from_secs(365 * 24 * 3600)) => {}
                    }
                }
                _ => stop_signal().await,
            }
        })
        .await;
    if let Some(t) = printer {
        t.abort();
    }
    let _ = bus.close().await;
    if let Err(e) = result {
        error!(error = %e, "root supervisor gave up");
        bail!("{e}");
    }
    if let Some(p) = person.filter(|_| exit_when_done) {
        match p.outcome() {
            Outcome::Passed { elapsed_s } => println!("scenario PASSED in {elapsed_s:.1} s"),
            Outcome::Failed { step, what, reason, .. } => bail!("scenario FAILED at step {step} ({what}): {reason}"),
            o => bail!("stopped before the scenario ended: {o:?}"),
        }
    }
    info!("stopped");
    Ok(())
}

/// The role config with every default filled in, as TOML (`hri run --print-config`).
pub fn effective_config_toml(cfg: &RoleConfig) -> Result<String> {
    toml::to_string_pretty(cfg).context("writing the effective config as TOML")
}

pub fn role_name(role: Role) -> &'static str {
    match role {
        Role::RobotPc => "robot-pc",
        Role::GpuHost => "gpu-host",
        Role::All => "all",
    }
}

/// The demo's (and the laptop console's) detector score threshold.
#[cfg(feature = "torch")]
pub(crate) const SCORE_THRESHOLD: f32 = 0.3;

/// Base-class images the learner builds its negative bank from: rendered once into
/// `OUT/negatives` (about 2 s) and reused by later runs with the same seed.
#[cfg(feature = "torch")]
pub(crate) fn negative_bank_dataset(out: &Path, seed: u64) -> Result<std::path::PathBuf> {
    let dir = out.join(format!("negatives-seed{seed}"));
    if dir.join("annotations.json").exists() {
        return Ok(dir);
    }
    println!("rendering 60 base-class scenes for the learner's negative bank into {}", dir.display());
    let cfg = hri_sim::dataset::DatasetConfig {
        out: dir.clone(),
        images: 60,
        seed: seed.wrapping_add(1_000_003),
        classes: hri_sim::world::ClassSet::Base,
        size: 400,
        views: hri_sim::dataset::Views::Scene,
    };
    hri_sim::dataset::generate(&cfg, None).context("rendering the negative-bank dataset")?;
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fleet_is_checked_before_anything_starts() {
        let own = RobotId::new("wam1").expect("id");
        let f = |robots: &[&str]| FleetConfig { robots: robots.iter().map(|r| r.to_string()).collect(), classes: ClassSharing::Shared };
        let others = fleet_robots(Some(&f(&["wam1", "wam2", "wam3"])), Role::GpuHost, &own).expect("fleet");
        assert_eq!(others.iter().map(RobotId::as_str).collect::<Vec<_>>(), ["wam2", "wam3"]);
        assert!(fleet_robots(None, Role::GpuHost, &own).expect("none").is_empty());
        assert!(fleet_robots(Some(&f(&[])), Role::RobotPc, &own).expect("empty").is_empty(), "an empty list is no fleet");
        let err = |robots: &[&str], role| fleet_robots(Some(&f(robots)), role, &own).expect_err("refused").to_string();
        assert!(err(&["wam1", "wam2"], Role::RobotPc).contains("gpu-host"));
        assert!(err(&["wam2", "wam3"], Role::GpuHost).contains("own robot wam1"));
        assert!(err(&["wam1", "wam2", "wam2"], Role::GpuHost).contains("twice"));
        assert!(format!("{:#}", fleet_robots(Some(&f(&["wam1", "WAM 2"])), Role::GpuHost, &own).expect_err("bad id")).contains("WAM 2"));
        // The commented example of the shipped gpu-host file parses once uncommented.
        let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("roles/gpu-host.toml")).expect("role file");
        let text = text.replace("# [fleet]", "[fleet]").replace("# robots = ", "robots = ").replace("# classes = ", "classes = ");
        let cfg: RoleConfig = toml::from_str(&text).expect("parses");
        let fleet = cfg.fleet.expect("[fleet]");
        assert_eq!((fleet.robots.len(), fleet.classes), (2, ClassSharing::Shared));
        assert!(toml::from_str::<RoleConfig>("[fleet]\nrobots = [\"a\"]\nclasses = \"everyone\"\n").is_err(), "unknown sharing refused");
    }

    #[test]
    fn shipped_role_files_parse_and_name_existing_zenoh_configs() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("roles");
        for role in ["all", "robot-pc", "gpu-host"] {
            let cfg = load_role_config(&dir.join(format!("{role}.toml"))).expect("role file");
            let z = cfg.zenoh.expect("zenoh path");
            config::from_file(&z).unwrap_or_else(|e| panic!("{role}: {e}"));
            assert!(cfg.restart.max_restarts > 0);
        }
    }

    #[test]
    fn robot_pc_is_a_router_gpu_host_a_client_and_the_tls_configs_load() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let mode = |role: &str| {
            let cfg = load_role_config(&root.join(format!("roles/{role}.toml"))).expect("role file");
            let z = config::from_file(&cfg.zenoh.expect("zenoh")).expect("zenoh config");
            z.get_json("mode").expect("mode")
        };
        assert_eq!(mode("robot-pc"), "\"router\"");
        assert_eq!(mode("gpu-host"), "\"client\"");
        // The client waits for a router that starts after it instead of failing at once.
        let gz = config::from_file(&root.join("zenoh/client.json5")).expect("client");
        assert_eq!(gz.get_json("connect/timeout_ms").expect("timeout"), "30000");
        for f in ["router-tls.json5", "client-tls.json5"] {
            let z = config::from_file(&root.join("zenoh").join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
            assert_eq!(z.get_json("transport/link/tls/enable_mtls").expect("mtls"), "true", "{f}");
        }
        let z = config::from_file(&root.join("zenoh/router-tls.json5")).expect("router-tls");
        assert_eq!(z.get_json("access_control/enabled").expect("acl"), "true");
        let stale = hri_bus::acl::differs_from_generated(&z);
        assert_eq!(stale, None, "router-tls.json5's access control is not the key table's: paste `hri acl` into it");
    }

    #[cfg(feature = "torch")]
    #[test]
    fn the_torch_actors_names_are_their_crates() {
        assert_eq!(Actor::Detector.name(), hri_detector::ACTOR_NAME);
        assert_eq!(Actor::Learner.name(), hri_learner::ACTOR_NAME);
    }

    #[test]
    fn every_actor_a_role_starts_is_in_the_key_table_on_its_host() {
        use hri_protocol::keys::{Host, ACTORS};
        for (role, host) in [(Role::RobotPc, Host::RobotPc), (Role::GpuHost, Host::GpuHost)] {
            let supervisor = format!("supervisor-{}", role_name(role));
            for name in role.actors().iter().map(|a| a.name()).chain([supervisor.as_str()]) {
                assert!(ACTORS.contains(&(name, host)), "{name} of {} is not in keys::ACTORS on {host:?}", role_name(role));
            }
        }
        assert!(ACTORS.contains(&(hri_sim_actors::WORLD_ACTOR, Host::RobotPc)));
        assert!(ACTORS.contains(&(hri_sim_actors::PERSON_ACTOR, Host::RobotPc)));
    }

    #[test]
    fn sim_table_parses_and_print_config_round_trips() {
        let dir = tempfile::tempdir().expect("dir");
        let p = dir.path().join("r.toml");
        std::fs::write(&p, "[sim]\nscenario = \"fig1\"\nperson = true\n[sim.world.kinect]\nwidth = 400\nheight = 400\nrate_hz = 2.0\n").expect("write");
        let cfg = load_role_config(&p).expect("sim role");
        let sim = cfg.sim.as_ref().expect("sim");
        assert!(sim.person && !sim.exit_when_done);
        assert_eq!(sim.world.kinect.rate_hz, 2.0);
        let text = effective_config_toml(&cfg).expect("toml");
        std::fs::write(&p, &text).expect("write");
        let again = load_role_config(&p).expect("printed config loads");
        assert_eq!(effective_config_toml(&again).expect("toml"), text);
    }

    #[test]
    fn unknown_keys_are_refused() {
        let dir = tempfile::tempdir().expect("dir");
        let p = dir.path().join("bad.toml");
        std::fs::write(&p, "robto = \"x\"\n").expect("write");
        let err = load_role_config(&p).expect_err("typo");
        assert!(format!("{err:#}").contains("robto"), "{err:#}");
    }
}
