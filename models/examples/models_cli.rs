//! Stand-alone runner of the model commands and of the simulator's dataset generator, for
//! use before the `hri` binary mounts them: `models_cli train ...`, `models_cli eval detect
//! ...`, `models_cli sim dataset ...`.

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
struct Cli {
    #[command(subcommand)]
    cmd: Top,
}

#[derive(Debug, Subcommand)]
enum Top {
    #[command(flatten)]
    Models(hri_models::cli::Command),
    /// Simulator commands.
    Sim {
        #[command(subcommand)]
        cmd: hri_sim::cli::SimCommand,
    },
}

fn main() -> std::process::ExitCode {
    let r = match Cli::parse().cmd {
        Top::Models(c) => hri_models::cli::run(c).map_err(|e| e.to_string()),
        Top::Sim { cmd } => hri_sim::cli::run(cmd).map_err(|e| e.to_string()),
    };
    match r {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
