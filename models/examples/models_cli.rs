//! Stand-alone runner of the model commands before the `hri` binary mounts them:
//! `models_cli train ...`, `models_cli eval detect ...`.

use clap::Parser;

#[derive(Debug, Parser)]
struct Cli {
    #[command(subcommand)]
    cmd: hri_models::cli::Command,
}

fn main() -> std::process::ExitCode {
    match hri_models::cli::run(Cli::parse().cmd) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
