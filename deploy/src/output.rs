//! What the commands write for people and scripts to read: CSV fields and files replaced
//! atomically, so that a crash or ^C mid-write leaves the old file or the new one.

use std::path::Path;

use anyhow::{Context, Result};

/// `s` as one CSV field (quoted when it holds a comma, a quote or a newline).
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\"").replace(['\n', '\r'], " "))
    } else {
        s.to_owned()
    }
}

/// Writes `bytes` to `path` through a temporary file in the same folder, renamed over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_fields_are_quoted_only_when_they_must_be() {
        assert_eq!(csv_field("cup"), "cup");
        assert_eq!(csv_field("a, b"), "\"a, b\"");
        assert_eq!(csv_field("say \"x\""), "\"say \"\"x\"\"\"");
        assert_eq!(csv_field("two\r\nlines"), "\"two  lines\"");
    }

    #[test]
    fn atomic_writes_replace_and_leave_no_temporary() -> Result<()> {
        let dir = std::env::temp_dir().join(format!("hri-output-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let p = dir.join("summary.json");
        write_atomic(&p, b"old")?;
        write_atomic(&p, b"new")?;
        assert_eq!(std::fs::read(&p)?, b"new");
        assert!(!dir.join("summary.tmp").exists());
        assert!(write_atomic(&dir.join("missing/x.json"), b"x").is_err(), "a folder that is not there is an error");
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }
}
