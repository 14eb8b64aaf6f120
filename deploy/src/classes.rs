//! `hri classes`: what the robot knows, asked of the live learner over the bus; forget, roll
//! back and import make new versions that the detector takes at once; export writes a class
//! to a file another installation imports.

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
    /// The versions that taught, forgot or imported LABEL, or rolled it in or out.
    History { label: String },
    /// Writes the taught class LABEL (its features and lessons) to FILE, for `import` on
    /// another installation with the same detector checkpoint.
    Export { label: String, file: PathBuf },
    /// A new version with the class in FILE (made by `export`), trained here.
    Import { file: PathBuf },
}

/// How long the learner may take to answer (a forget or rollback writes the head; an import
/// trains the class).
const TIMEOUT: Duration = Duration::from_secs(30);

pub async fn run(cfg: zenoh::Config, robot: RobotId, cmd: ClassesCmd) -> Result<()> {
    let command = match &cmd {
        ClassesCmd::List => ClassesCommand::List,
        ClassesCmd::Show { label, .. } => ClassesCommand::Show { label: label.clone() },
        ClassesCmd::Forget { label } => ClassesCommand::Forget { label: label.clone() },
        ClassesCmd::Rollback { version } => ClassesCommand::Rollback { version: *version },
        ClassesCmd::History { label } => ClassesCommand::History { label: label.clone() },
        ClassesCmd::Export { label, .. } => ClassesCommand::Export { label: label.clone() },
        ClassesCmd::Import { file } => {
            let bytes = std::fs::read(file).with_context(|| format!("reading {}", file.display()))?;
            if bytes.is_empty() || bytes.len() > hri_protocol::MAX_EXPORT_BYTES {
                bail!("{}: {} bytes; an export file has 1 to {}", file.display(), bytes.len(), hri_protocol::MAX_EXPORT_BYTES);
            }
            ClassesCommand::Import { file: bytes }
        }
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
        (ClassesReply::Exported { file: bytes, .. }, ClassesCmd::Export { file, .. }) => {
            crate::output::write_atomic(&file, &bytes)?;
            println!("wrote {} ({} bytes)", file.display(), bytes.len());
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
                if !l.words.is_empty() {
                    s += &format!("    the person said: \"{}\"\n", l.words);
                }
            }
        }
        ClassesReply::Changed { version, change } => s += &format!("{change}: now version {version}\n"),
        ClassesReply::Refused { reason } => s += &format!("refused: {reason}\n"),
        ClassesReply::History { label, versions } => {
            s += &format!("{label}: {} version(s) changed it (newest first)\n", versions.len());
            for v in versions {
                let parent = v.parent.map_or_else(String::new, |p| format!(" (from {p})"));
                s += &format!("  {:>6}{parent}: {}\n", v.version, v.change);
            }
        }
        ClassesReply::Exported { label, file } => s += &format!("{label}: export of {} bytes\n", file.len()),
    }
    s
}
