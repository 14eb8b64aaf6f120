//! `hri`: the composition root. Starts the actors of a role under the root supervisor, and
//! gives integrators tools to look at the bus.

mod roles;
mod tools;

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use hri_protocol::RobotId;
use tracing_subscriber::EnvFilter;

/// A robot that learns new objects from a person pointing and speaking.
#[derive(Debug, Parser)]
#[command(name = "hri", version)]
struct Cli {
    /// Robot id: the `<robot>` segment of every key, so several robots can share a network.
    #[arg(long, global = true, default_value = "wam1", env = "HRI_ROBOT")]
    robot: String,
    /// Zenoh config file (json5). Defaults: `hri run` listens on tcp/127.0.0.1:7447
    /// (deploy/zenoh/local.json5); tools connect to it (deploy/zenoh/tool.json5).
    #[arg(long, global = true, env = "HRI_ZENOH_CONFIG")]
    zenoh: Option<PathBuf>,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    #[command(flatten)]
    Bus(BusCmd),
    /// The simulator: datasets in COCO format and single rendered frames.
    #[command(subcommand)]
    Sim(hri_sim::cli::SimCommand),
    /// WAM kinematics for integrators: forward and inverse kinematics, helix views.
    #[command(subcommand)]
    Arm(hri_wam::cli::ArmCommand),
}

/// Commands that open a Zenoh session.
#[derive(Debug, Subcommand)]
enum BusCmd {
    /// List live actors (liveliness tokens) and their per-key message counters.
    Topics {
        /// How long to listen for status messages, ms (actors publish them every second).
        #[arg(long, default_value_t = 1500)]
        wait_ms: u64,
    },
    /// Print every message on a key expression as JSON lines (decoded and validated).
    Echo {
        /// Key expression, e.g. `hri/wam1/wam/state` or `hri/wam1/**`.
        key_expr: String,
        /// Exit after this many messages.
        #[arg(long)]
        count: Option<u64>,
        /// Print pixel buffers and weights in full instead of their length.
        #[arg(long)]
        full: bool,
    },
    /// Run the actors of a role until Ctrl-C (or until the supervisor gives up).
    Run {
        /// Which actors this process runs.
        #[arg(long, value_enum)]
        role: roles::Role,
        /// Role config (TOML); see deploy/roles/.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Run the dialogue of Fig. 1 in the simulator, everything in this process.
    Demo,
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info,zenoh=warn")))
        .with_writer(std::io::stderr)
        .init();
    let cmd = match cli.cmd {
        Cmd::Sim(cmd) => return hri_sim::cli::run(cmd).context("hri sim"),
        Cmd::Arm(cmd) => return hri_wam::cli::run(cmd).context("hri arm"),
        Cmd::Bus(cmd) => cmd,
    };
    let robot = RobotId::new(&cli.robot).context("--robot")?;
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().context("tokio runtime")?;
    rt.block_on(async move {
        match cmd {
            BusCmd::Topics { wait_ms } => tools::topics(tools::tool_config(cli.zenoh.as_deref())?, robot, wait_ms).await,
            BusCmd::Echo { key_expr, count, full } => {
                tools::echo(tools::tool_config(cli.zenoh.as_deref())?, &key_expr, count, full).await
            }
            BusCmd::Run { role, config } => roles::run(role, config.as_deref(), cli.zenoh.as_deref(), robot).await,
            BusCmd::Demo => roles::demo(robot).await,
        }
    })
}
