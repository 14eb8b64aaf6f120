//! `hri interaction ...`: the interaction's configuration for integrators.

use std::path::PathBuf;

use clap::Subcommand;

use crate::{InteractionConfig, InteractionError};

/// Interaction tools.
#[derive(Debug, Clone, PartialEq, Eq, Subcommand)]
pub enum InteractionCmd {
    /// Print the default configuration (timeouts, helix, sentences) as TOML.
    Config,
    /// Load a TOML configuration (missing fields take their defaults) and check every field.
    Check {
        /// The TOML file.
        file: PathBuf,
    },
}

/// Runs one `hri interaction` command, printing its result on stdout.
pub fn run(cmd: InteractionCmd) -> Result<(), InteractionError> {
    match cmd {
        InteractionCmd::Config => {
            let text = toml::to_string_pretty(&InteractionConfig::default())
                .map_err(|e| InteractionError::Config { field: "(all)".into(), reason: e.to_string() })?;
            print!("{text}");
        }
        InteractionCmd::Check { file } => {
            let cfg = InteractionConfig::load(&file)?;
            println!(
                "{}: ok (helix {} views, radius {} m; speak timeout {} ms)",
                file.display(),
                cfg.helix.views,
                cfg.helix.radius,
                cfg.timeouts.speak_ms
            );
        }
    }
    Ok(())
}
