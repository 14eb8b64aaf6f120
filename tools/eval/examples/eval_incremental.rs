//! Runs `hri eval incremental` without the `hri` binary: `cargo run -p hri-eval --example
//! eval_incremental -- --added 10 --source robot --checkpoint PATH`.

use clap::Parser;
use hri_eval::cli::{run, EvalCommand};

#[derive(Debug, Parser)]
struct Cli {
    #[command(subcommand)]
    cmd: EvalCommand,
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli.cmd) {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}
