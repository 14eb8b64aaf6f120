//! Where the shipped files (weights, role files, Zenoh configs, scenarios) are found, so `hri`
//! works from any folder: a relative path is tried under the working directory, then under
//! `$HRI_HOME`, then under each folder above the executable (`<repo>/target/debug/hri` finds
//! `<repo>`; an install `<prefix>/bin/hri` finds `<prefix>/share/hri`), then in the source tree
//! the binary was built from.

use std::path::{Path, PathBuf};

/// The environment variable naming a folder that holds the shipped files.
pub const HRI_HOME: &str = "HRI_HOME";

/// The places a relative path `p` is looked for, in order.
pub fn candidates(p: &Path) -> Vec<PathBuf> {
    if p.is_absolute() {
        return vec![p.to_path_buf()];
    }
    let mut out = vec![p.to_path_buf()];
    if let Some(home) = std::env::var_os(HRI_HOME).filter(|h| !h.is_empty()) {
        out.push(Path::new(&home).join(p));
    }
    if let Some(dir) = std::env::current_exe().ok().and_then(|e| e.canonicalize().ok()).and_then(|e| e.parent().map(Path::to_path_buf)) {
        for a in dir.ancestors().skip(1) {
            out.push(a.join(p));
            out.push(a.join("share/hri").join(p));
        }
    }
    out.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(p));
    out.dedup();
    out
}

/// The first of [`candidates`] that exists, or `p` itself when none does.
pub fn resolve(p: &Path) -> PathBuf {
    candidates(p).into_iter().find(|c| c.exists()).unwrap_or_else(|| p.to_path_buf())
}

/// The first of [`candidates`] that exists; the error names `what` and every path tried.
pub fn find(p: &Path, what: &str) -> Result<PathBuf, String> {
    let tried = candidates(p);
    if let Some(found) = tried.iter().find(|c| c.exists()) {
        return Ok(found.clone());
    }
    // The folders above the executable are many: name the first few.
    let shown: Vec<String> = tried.iter().take(6).map(|c| c.display().to_string()).collect();
    let more = tried.len().saturating_sub(shown.len());
    let more = if more > 0 { format!(" and {more} more folders above the executable") } else { String::new() };
    Err(format!("{what} {} not found: tried {}{more} (set {HRI_HOME} to the folder that holds it)", p.display(), shown.join(", ")))
}

/// The shipped checkpoint's sidecar (its class names are the robot's base vocabulary).
pub const SHIPPED_SIDECAR: &str = "models/weights/compact.json";

/// Class names of a checkpoint's JSON sidecar, in head-row order: what `hri listen` and other
/// tools take when no labels are given (read without libtorch, for the robot-PC build).
pub fn sidecar_classes(path: &Path) -> Result<Vec<String>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let names: Vec<String> = v["classes"].as_array().map(|a| a.iter().filter_map(|c| c["name"].as_str().map(str::to_owned)).collect()).unwrap_or_default();
    if names.is_empty() {
        return Err(format!("{}: no class names in \"classes\"", path.display()));
    }
    Ok(names)
}

/// The labels of the demo's voice mode, sorted, each once: the shipped checkpoint's classes and
/// the simulator's novel names (the grammar `hri bench speech` and `hri adapt` use).
pub fn voice_labels() -> Result<Vec<String>, String> {
    let sidecar = find(Path::new(SHIPPED_SIDECAR), "the shipped checkpoint's sidecar")?;
    let mut labels = sidecar_classes(&sidecar)?;
    labels.extend(hri_sim::catalog::novel_classes().iter().map(|c| c.name.to_owned()));
    labels.sort();
    labels.dedup();
    Ok(labels)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_relative_path_is_found_in_the_repository_from_any_folder() {
        let shipped = Path::new("models/weights/compact.json");
        let found = find(shipped, "model").expect("found beside the executable or in the source tree");
        assert!(found.ends_with(shipped) && found.exists(), "{}", found.display());
        let abs = std::env::temp_dir();
        assert_eq!(resolve(&abs), abs, "absolute paths are kept");
        let err = find(Path::new("models/weights/no-such.safetensors"), "model").expect_err("absent");
        assert!(err.contains("no-such.safetensors not found: tried") && err.contains(HRI_HOME), "{err}");
    }

    #[test]
    fn the_shipped_sidecar_names_the_base_classes() {
        let names = sidecar_classes(&find(Path::new(SHIPPED_SIDECAR), "sidecar").expect("shipped")).expect("classes");
        assert_eq!(names.len(), 23);
        assert_eq!(&names[..2], ["cup", "bottle"]);
        let dir = tempfile::tempdir().expect("dir");
        let bad = dir.path().join("x.json");
        std::fs::write(&bad, "{\"classes\": []}").expect("write");
        assert!(sidecar_classes(&bad).expect_err("empty").contains("no class names"));
    }
}
