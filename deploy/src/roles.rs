//! Roles (which actors a process runs), their config files, and `hri demo`.

use std::path::Path;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use hri_bus::supervisor::{ChildSpec, RestartPolicy, SupervisorHandle};
use hri_bus::{config, Bus};
use hri_protocol::RobotId;
use serde::Deserialize;
use tracing::{error, info};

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
    /// The actors of the role, by name.
    pub fn actors(self) -> &'static [&'static str] {
        match self {
            Role::RobotPc => &["wam", "gesture", "speech", "tts", "interaction"],
            Role::GpuHost => &["detector", "learner"],
            Role::All => &["wam", "gesture", "speech", "tts", "interaction", "detector", "learner"],
        }
    }
}

/// A role config file (TOML). Every key is optional.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoleConfig {
    /// Robot id, overriding `--robot`.
    pub robot: Option<String>,
    /// Zenoh config (json5), relative to the role file; `--zenoh` overrides it.
    pub zenoh: Option<std::path::PathBuf>,
    /// Restart intensity of the root supervisor.
    #[serde(default)]
    pub restart: RestartConfig,
    /// Settings of each actor; see each crate's config type for the keys.
    #[serde(default)]
    pub actors: ActorConfigs,
}

/// `[actors.<name>]` tables of a role file; a missing table takes the actor's defaults.
#[derive(Debug, Default, Clone, Deserialize)]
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

/// `[restart]` of a role file.
#[derive(Debug, Deserialize)]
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

/// The supervised actors of `role` that this build provides, in start order.
pub fn children(role: Role, bus: &Bus, cfg: &ActorConfigs) -> Vec<ChildSpec> {
    let mut specs = Vec::new();
    for name in role.actors() {
        let b = bus.clone();
        let spec = match *name {
            "wam" => Some(hri_wam::child_spec(b, cfg.wam.clone())),
            "gesture" => Some(hri_gesture::child_spec(b, cfg.gesture.clone())),
            "speech" => Some(hri_speech::child_spec(b, cfg.speech.clone())),
            "tts" => Some(hri_tts::child_spec(b, cfg.tts.clone())),
            "interaction" => Some(hri_interaction::child_spec(b, cfg.interaction.clone())),
            #[cfg(feature = "torch")]
            "detector" => Some(hri_detector::child_spec(b, cfg.detector.clone())),
            #[cfg(feature = "torch")]
            "learner" => Some(hri_learner::actor::child_spec(b, cfg.learner.clone())),
            _ => None,
        };
        specs.extend(spec);
    }
    specs
}

/// `hri run`: opens the session, starts the role's actors under the root supervisor, and
/// runs until Ctrl-C; exits non-zero when the supervisor gives up.
pub async fn run(role: Role, config_path: Option<&Path>, zenoh_path: Option<&Path>, robot: RobotId) -> Result<()> {
    let cfg = match config_path {
        Some(p) => load_role_config(p)?,
        None => RoleConfig::default(),
    };
    let robot = match &cfg.robot {
        Some(r) => RobotId::new(r).context("robot in role config")?,
        None => robot,
    };
    let zcfg = match zenoh_path.or(cfg.zenoh.as_deref()) {
        Some(p) => config::from_file(p)?,
        None => zenoh::Config::from_json5(LOCAL_CONFIG).map_err(|e| anyhow::anyhow!("built-in config: {e}"))?,
    };
    let bus = Bus::open(zcfg, robot.clone()).await.context("opening the Zenoh session (is port 7447 taken? pass --zenoh)")?;
    let node = bus.node(&format!("supervisor-{}", role_name(role)))?;
    let _alive = node.alive().await?;
    let _status = node.spawn_status(Duration::from_secs(1)).await?;
    let specs = children(role, &bus, &cfg.actors);
    let provided: Vec<&str> = specs.iter().map(|s| s.name()).collect();
    let missing: Vec<&str> = role.actors().iter().copied().filter(|a| !provided.contains(a)).collect();
    info!(robot = %robot, role = role_name(role), actors = ?provided, "starting");
    if !missing.is_empty() {
        bail!("role {} needs {missing:?}, which this build leaves out (built without the `torch` feature?)", role_name(role));
    }
    let sup = SupervisorHandle::start(specs, cfg.restart.policy(), Some(bus.clone())).await?;
    let result = sup
        .run_until(async {
            let _ = tokio::signal::ctrl_c().await;
        })
        .await;
    let _ = bus.close().await;
    match result {
        Ok(()) => {
            info!("stopped");
            Ok(())
        }
        Err(e) => {
            error!(error = %e, "root supervisor gave up");
            bail!("{e}")
        }
    }
}

pub fn role_name(role: Role) -> &'static str {
    match role {
        Role::RobotPc => "robot-pc",
        Role::GpuHost => "gpu-host",
        Role::All => "all",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn unknown_keys_are_refused() {
        let dir = tempfile::tempdir().expect("dir");
        let p = dir.path().join("bad.toml");
        std::fs::write(&p, "robto = \"x\"\n").expect("write");
        let err = load_role_config(&p).expect_err("typo");
        assert!(format!("{err:#}").contains("robto"), "{err:#}");
    }
}
