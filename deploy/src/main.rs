//! `hri`: the composition root. Starts the actors of a role under the root supervisor, and
//! gives integrators tools to look at the bus.

mod annotate;
#[cfg(feature = "torch")]
mod bench;
#[cfg(feature = "torch")]
mod bench_fleet;
#[cfg(feature = "torch")]
mod bench_speech;
#[cfg(feature = "torch")]
mod eval_asking;
#[cfg(feature = "torch")]
mod eval_table;
mod certs;
mod classes;
mod console;
mod cost;
mod demo;
mod home;
mod output;
mod recording;
mod roles;
mod scoring;
mod tools;
#[cfg(feature = "viz")]
mod viz;
#[cfg(not(feature = "viz"))]
#[path = "viz_off.rs"]
mod viz;

use std::path::{Path, PathBuf};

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
    /// Recognise a WAV file with the grammar of the command set; one JSON line.
    Listen(hri_speech::cli::ListenArgs),
    /// Adapt the speech recogniser's acoustic model to a person's voice and room from WAVs of
    /// sentences they said (an MLLR transform, then the means MAP re-estimated: a model for
    /// `recognizer.decoder.hmm`).
    Adapt(hri_speech::cli::AdaptArgs),
    /// Speak a sentence (or write it to a WAV file) with Festival / espeak-ng.
    Say(hri_tts::cli::SayArgs),
    /// Make a CA and host certificates for Zenoh mutual TLS (see deploy/DEPLOY.md).
    Certs(certs::CertsArgs),
    /// Print the robot PC router's access control, generated from the key table (paste it
    /// into your router-tls.json5), or check a config's against it.
    Acl {
        /// Compare this Zenoh config's access_control with the generated one; exit 1 if it differs.
        #[arg(long)]
        check: Option<PathBuf>,
    },
    /// Train the detector on a COCO-format dataset (writes .safetensors + .json sidecar).
    #[cfg(feature = "torch")]
    Train(hri_models::cli::TrainArgs),
    /// Evaluate: the detector (AP50, top-1, total accuracy, ms/frame) or incremental learning.
    #[cfg(feature = "torch")]
    #[command(subcommand)]
    Eval(EvalCmd),
    /// Run the detector on one image.
    #[cfg(feature = "torch")]
    #[command(subcommand)]
    Detector(hri_detector::cli::DetectorCmd),
    /// Benchmarks of the whole system in the simulator (e.g. `hri bench tables --n 30`).
    #[cfg(feature = "torch")]
    #[command(subcommand)]
    Bench(bench::BenchCmd),
}

/// `hri eval ...`.
#[cfg(feature = "torch")]
#[derive(Debug, Subcommand)]
enum EvalCmd {
    /// AP at IoU 0.5, top-1 recognition, total accuracy and inference time on a COCO dataset.
    Detect(hri_models::cli::EvalDetectArgs),
    /// Teach K novel classes one after another on N random tables and score every object on
    /// the table from the fixed camera after each lesson (precision, recall, duplicates).
    Table(eval_table::TableEvalArgs),
    /// Which objects on N random tables the idle robot would ask "What is this?" about, per
    /// `[actors.interaction.ask] max_score`: novel objects asked about, base ones needlessly.
    Asking(eval_asking::AskingEvalArgs),
    #[command(flatten)]
    Learner(hri_eval::cli::EvalCommand),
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
        /// Print the role config with every default filled in (TOML) and exit.
        #[arg(long)]
        print_config: bool,
        /// Be the person at the keyboard: typed lines are utterances, `:point N` points at
        /// what the fixed camera sees (the role must run speech; `all` or `robot-pc`).
        #[arg(long)]
        console: bool,
    },
    /// Run the dialogue of Fig. 1 in the simulator, everything in this process.
    Demo(demo::DemoArgs),
    /// Record every message on the robot's keys (or --keys) to an MCAP file.
    Record(hri_record::cli::RecordArgs),
    /// Republish an MCAP recording with its original timing (or --rate, --fast).
    Replay(hri_record::cli::ReplayArgs),
    /// What the robot knows: the learner's classes and versions; forget a class, roll back.
    #[command(subcommand)]
    Classes(classes::ClassesCmd),
}

fn main() -> Result<()> {
    passive_openmp()?;
    let cli = Cli::parse();
    // The demo and the console print the dialogue on stdout; their actors' logs stay at
    // warnings unless RUST_LOG asks.
    let quiet = matches!(cli.cmd, Cmd::Bus(BusCmd::Demo(_)) | Cmd::Bus(BusCmd::Run { console: true, .. }));
    let default_filter = if quiet { "warn" } else { "info,zenoh=warn" };
    tracing_subscriber::fmt()
        .with_env_filter(EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default_filter)))
        .with_writer(std::io::stderr)
        .init();
    let cmd = match cli.cmd {
        Cmd::Sim(cmd) => return hri_sim::cli::run(cmd).context("hri sim"),
        Cmd::Arm(cmd) => return hri_wam::cli::run(cmd).context("hri arm"),
        Cmd::Listen(mut args) => {
            if args.labels.iter().all(|l| l.trim().is_empty()) {
                let sidecar = home::find(Path::new(home::SHIPPED_SIDECAR), "the shipped checkpoint's sidecar").map_err(anyhow::Error::msg)?;
                args.labels = home::sidecar_classes(&sidecar).map_err(anyhow::Error::msg).context("hri listen: no --labels given")?;
                eprintln!("labels: the {} classes of {}", args.labels.len(), sidecar.display());
            }
            return hri_speech::cli::run(hri_speech::cli::SpeechCommand::Listen(args)).context("hri listen");
        }
        Cmd::Adapt(mut args) => {
            if args.labels.iter().all(|l| l.trim().is_empty()) {
                args.labels = home::voice_labels().map_err(anyhow::Error::msg).context("hri adapt: no --labels given")?;
            }
            return hri_speech::cli::run(hri_speech::cli::SpeechCommand::Adapt(args)).context("hri adapt");
        }
        Cmd::Say(args) => return hri_tts::cli::run(hri_tts::cli::TtsCommand::Say(args)).context("hri say"),
        Cmd::Certs(args) => return certs::run(&args).context("hri certs"),
        Cmd::Acl { check: None } => {
            print!("{}", hri_bus::acl::access_control_json5());
            return Ok(());
        }
        Cmd::Acl { check: Some(path) } => {
            let cfg = hri_bus::config::from_file(&path).context("hri acl --check")?;
            return match hri_bus::acl::differs_from_generated(&cfg) {
                None => {
                    println!("{}: access control is the generated one", path.display());
                    Ok(())
                }
                Some(why) => anyhow::bail!("{}: access control differs from `hri acl`: {why}", path.display()),
            };
        }
        #[cfg(feature = "torch")]
        Cmd::Train(args) => return hri_models::cli::run(hri_models::cli::Command::Train(args)).context("hri train"),
        #[cfg(feature = "torch")]
        Cmd::Eval(EvalCmd::Detect(args)) => {
            let what = hri_models::cli::EvalCommand::Detect(args);
            return hri_models::cli::run(hri_models::cli::Command::Eval { what }).context("hri eval detect");
        }
        #[cfg(feature = "torch")]
        Cmd::Eval(EvalCmd::Table(args)) => return eval_table::run(&args).context("hri eval table"),
        #[cfg(feature = "torch")]
        Cmd::Eval(EvalCmd::Asking(args)) => return eval_asking::run(&args).context("hri eval asking"),
        #[cfg(feature = "torch")]
        Cmd::Eval(EvalCmd::Learner(cmd)) => return hri_eval::cli::run(cmd).context("hri eval"),
        #[cfg(feature = "torch")]
        Cmd::Detector(cmd) => return hri_detector::cli::run(cmd).context("hri detector"),
        #[cfg(feature = "torch")]
        Cmd::Bench(cmd) => return bench::run(cmd).context("hri bench"),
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
            BusCmd::Run { role, config, print_config, console } => {
                roles::run(role, config.as_deref(), cli.zenoh.as_deref(), robot, print_config, console).await
            }
            BusCmd::Demo(args) => demo::demo(robot, args).await,
            BusCmd::Record(args) => recording::record(tools::tool_config(cli.zenoh.as_deref())?, robot, args).await,
            BusCmd::Replay(args) => recording::replay(tools::tool_config(cli.zenoh.as_deref())?, args).await,
            BusCmd::Classes(cmd) => classes::run(tools::tool_config(cli.zenoh.as_deref())?, robot, cmd).await,
        }
    })
}

/// libgomp reads `OMP_WAIT_POLICY` when it is loaded, before `main`; its default spinning
/// threads make inference 12 times slower on a busy 2-core machine. Re-executes this process
/// with `PASSIVE` unless the caller chose a policy.
fn passive_openmp() -> Result<()> {
    #[cfg(all(unix, feature = "torch"))]
    if std::env::var_os("OMP_WAIT_POLICY").is_none() {
        use std::os::unix::process::CommandExt;
        let exe = std::env::current_exe().context("locating the hri binary")?;
        let err = std::process::Command::new(exe).args(std::env::args_os().skip(1)).env("OMP_WAIT_POLICY", "PASSIVE").exec();
        return Err(err).context("re-executing with OMP_WAIT_POLICY=PASSIVE");
    }
    Ok(())
}
