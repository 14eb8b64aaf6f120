//! `hri classes`: what the robot knows, asked of the live learner over the bus; forget and
//! roll back make new versions that the detector takes at once.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use hri_bus::Bus;
use hri_protocol::{keys, ClassesCommand, ClassesReply, ClassesRequest, RobotId};

/// `hri classes ...`.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum ClassesCmd {
    /// The classes of the version the detector runs, and every version kept.
    List,
    /// One class: who taught it, when, from how many crops (writes its thumbnails with --out).
    Show {
        label: String,
        /// Directory for the lessons' thumbnails (PNG).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// A new version without the taught class LABEL (roll back to get it again).
    Forget { label: String },
    /// A new version with the classes of VERSION (one `list` shows).
    Rollback { version: u64 },
}

/// How long the learner may take to answer (a forget or rollback writes the head).
const TIMEOUT: Duration = Duration::from_secs(10);

pub async fn run(cfg: zenoh::Config, robot: RobotId, cmd: ClassesCmd) -> Result<()> {
    let command = match &cmd {
        ClassesCmd::List => ClassesCommand::List,
        ClassesCmd::Show { label, .. } => ClassesCommand::Show { label: label.clone() },
        ClassesCmd::Forget { label } => ClassesCommand::Forget { label: label.clone() },
        ClassesCmd::Rollback { version } => ClassesCommand::Rollback { version: *version },
    };
    let bus = Bus::open(cfg, robot.clone()).await.context("cannot open a Zenoh session (is `hri run` or `hri demo` running?)")?;
    let node = bus.node("classes-tool")?;
    let request = ClassesRequest { request_id: hri_protocol::envelope::now_ns(), command };
    let reply = node
        .query(&keys::classes(&robot), &request, TIMEOUT)
        .await
        .with_context(|| format!("no answer from the learner of robot {robot} on {}", keys::classes(&robot).key()))?
        .body;
    let _ = bus.close().await;
    print!("{}", render(&reply));
    match (reply, cmd) {
        (ClassesReply::Refused { reason }, _) => bail!("refused: {reason}"),
        (ClassesReply::Class { lessons, .. }, ClassesCmd::Show { out: Some(dir), label }) => {
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            for (i, l) in lessons.iter().enumerate() {
                for (j, png) in l.thumbnails.iter().enumerate() {
                    let p = dir.join(format!("{}-lesson{i}-{j}.png", label.replace(' ', "_")));
                    std::fs::write(&p, png).with_context(|| format!("writing {}", p.display()))?;
                    println!("wrote {}", p.display());
                }
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

/// The reply as the lines `hri classes` prints.
pub fn render(reply: &ClassesReply) -> String {
    let mut s = String::new();
    match reply {
        ClassesReply::Registry { version, classes, versions } => {
            s += &format!("version {version}: {} classes\n", classes.len());
            for c in classes {
                let what = if c.base { "shipped".to_owned() } else { format!("taught, {} lesson(s)", c.lessons) };
                s += &format!("  {:<16} {what}\n", c.label);
            }
            s += "versions kept (newest first):\n";
            for v in versions {
                let parent = v.parent.map_or_else(String::new, |p| format!(" (from {p})"));
                s += &format!("  {:>6}{parent}: {}\n", v.version, v.change);
            }
        }
        ClassesReply::Class { label, base, lessons } => {
            s += &format!("{label}: {}\n", if *base { "a class of the shipped model" } else { "taught" });
            for l in lessons {
                let correction = l.correction_of.as_ref().map_or_else(String::new, |c| format!(", correcting {c}"));
                s += &format!(
                    "  version {} from request {} on robot {} at {} ns since the epoch: {} crops{correction}, {} thumbnails\n",
                    l.version,
                    l.request_id,
                    l.robot,
                    l.stamp_ns,
                    l.crops,
                    l.thumbnails.len()
                );
            }
        }
        ClassesReply::Changed { version, change } => s += &format!("{change}: now version {version}\n"),
        ClassesReply::Refused { reason } => s += &format!("refused: {reason}\n"),
    }
    s
}
