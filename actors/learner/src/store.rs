//! Persistence under the data directory. Layout:
//! `registry-<version>.json` (the manifest, written last: classes, head file, feature files
//! with checksums), `heads/`, `features/` (positives of taught classes), `bank/` (base-class
//! negatives), `requests/` (accepted teach requests not yet done). Every file is replaced
//! atomically; a registry only names files written before it, so a crash at any point leaves
//! the last complete registry loadable. Every file has a checksum (the registry its own). A
//! damaged registry or head makes the loader fall back to the previous good registry and say
//! why; a damaged bank or positives file costs only that file (the bank is rebuilt, the class
//! keeps its head row); and nothing is pruned while anything failed to load.

use std::path::{Path, PathBuf};

use hri_models::HeadWeights;
use hri_protocol::TeachRequest;
use serde::{Deserialize, Serialize};

use crate::error::LearnerError;
use crate::fsio::{self, atomic_write, Features};

/// Format tag of every registry.
pub const REGISTRY_FORMAT: &str = "hri-learner/registry/1";

/// A file the registry depends on, with its checksum.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileRef {
    /// Path relative to the data directory.
    pub file: String,
    /// FNV-1a 64 of the whole file.
    pub fnv: String,
    pub rows: usize,
}

/// What made a version from its parent.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Change {
    /// The checkpoint's classes, or the last good version committed again after a restart.
    Start,
    /// A lesson: a new class, or more positives for a known one (a correction names the label
    /// the model gave the object).
    Taught { label: String, request_id: u64, correction_of: Option<String> },
    /// A taught class removed.
    Forgot { label: String },
    /// The classes, head and samples of an older version, restored.
    RolledBack { to: u64 },
    /// A class from an export file (`from`: the robots that taught it there).
    Imported { label: String, from: String },
}

impl std::fmt::Display for Change {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Change::Start => write!(f, "start"),
            Change::Taught { label, request_id, correction_of: None } => write!(f, "taught {label} (request {request_id})"),
            Change::Taught { label, request_id, correction_of: Some(c) } => {
                write!(f, "taught {label}, correcting {c} (request {request_id})")
            }
            Change::Forgot { label } => write!(f, "forgot {label}"),
            Change::RolledBack { to } => write!(f, "rolled back to version {to}"),
            Change::Imported { label, from } => write!(f, "imported {label} (taught on {from})"),
        }
    }
}

/// One lesson of a class: who taught it, when, from what (provenance).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Lesson {
    /// The version the lesson produced.
    pub version: u64,
    pub request_id: u64,
    /// The robot whose person taught it.
    pub robot: String,
    /// When the lesson was committed, ns since the Unix epoch.
    pub stamp_ns: u64,
    /// Set for a correction: the label the model gave the object.
    pub correction_of: Option<String>,
    /// Crops in the teach request.
    pub crops: usize,
    /// PNGs of the first crops and of the fixed camera's scene, relative to the data directory.
    pub thumbnails: Vec<String>,
    /// What the person said in the exchange that started it (absent in older registries).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub words: String,
}

/// One class of the head (row `index + 1`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassRecord {
    /// COCO-style category id.
    pub id: u32,
    pub name: String,
    /// Part of the checkpoint's head (else taught).
    pub base: bool,
    /// Base-dataset samples of the class in the negative bank.
    pub bank: Option<FileRef>,
    /// Every positive taught for the class.
    pub positives: Option<FileRef>,
    /// Every lesson of a taught class, oldest first (absent in older registries).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lessons: Vec<Lesson>,
}

/// The manifest of one model version.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Registry {
    pub format: String,
    pub version: u64,
    /// Fingerprint of the trunk checkpoint every feature and the head belong to.
    pub trunk: String,
    pub feature_dim: usize,
    pub classes: Vec<ClassRecord>,
    pub head: FileRef,
    /// The latest teach requests this registry includes (most recent last).
    pub completed: Vec<Done>,
    /// Background proposals of base images in the negative bank (absent in older registries).
    #[serde(default)]
    pub background: Option<FileRef>,
    /// The version this one was made from (absent in older registries and the first).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parent: Option<u64>,
    /// What made it (absent in older registries).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub change: Option<Change>,
    /// FNV-1a 64 of this registry's JSON written with `checksum: null` (absent in older ones).
    #[serde(default)]
    pub checksum: Option<String>,
}

impl Registry {
    /// The checksum of this registry's content.
    fn content_checksum(&self) -> Result<String, serde_json::Error> {
        let bare = Registry { checksum: None, ..self.clone() };
        Ok(fsio::fnv_hex(&serde_json::to_vec_pretty(&bare)?))
    }
}

/// A teach request a registry includes: the robot that sent it and its id (ids are unique
/// per robot only, and one learner may serve a fleet).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Done {
    Request { robot: String, request_id: u64 },
    /// A registry written before requests named their robot: matches that id from any robot.
    Legacy(u64),
}

impl Done {
    pub fn is(&self, robot: &str, id: u64) -> bool {
        match self {
            Done::Request { robot: r, request_id } => r == robot && *request_id == id,
            Done::Legacy(i) => *i == id,
        }
    }
}

/// Most completed request ids kept in a registry.
pub const COMPLETED_KEPT: usize = 256;

/// A registry with everything it names read and checked.
#[derive(Debug, Clone)]
pub struct Loaded {
    pub registry: Registry,
    pub head: HeadWeights,
    /// Per class (index = row - 1): bank samples and taught positives.
    pub bank: Vec<Features>,
    pub positives: Vec<Features>,
    pub background: Features,
    /// Bank and positives files that were damaged, and why: loaded empty, their references
    /// cleared in `registry` (so the bank is rebuilt and the class keeps only its head row).
    pub damaged: Vec<(PathBuf, String)>,
}

impl Loaded {
    /// Whether a damaged file emptied part of the negative bank.
    pub fn bank_damaged(&self) -> bool {
        self.damaged.iter().any(|(p, _)| p.starts_with("bank"))
    }
}

/// What the loader found.
#[derive(Debug, Clone, Default)]
pub struct LoadReport {
    /// Newer registries that could not be used, and why.
    pub skipped: Vec<(PathBuf, String)>,
    /// Highest version named by any registry file, usable or not.
    pub max_seen_version: u64,
    /// Bank and positives files of the loaded registry that were damaged, and why.
    pub damaged: Vec<(PathBuf, String)>,
}

/// An accepted teach request waiting on disk, with how often it was started.
#[derive(Debug, Clone)]
pub struct StoredRequest {
    pub path: PathBuf,
    pub attempts: u32,
    /// The robot that sent it; `None` in a file written before requests named their robot.
    pub robot: Option<String>,
    pub request: TeachRequest,
}

/// Request file before robots were named (magic, attempts, envelope, checksum).
impl StoredRequest {
    /// The robot that sent it; `first` for a file from before requests named their robot.
    pub fn robot_or<'a>(&'a self, first: &'a str) -> &'a str {
        self.robot.as_deref().unwrap_or(first)
    }
}

const REQ_MAGIC_V1: &[u8; 8] = b"HRIREQ01";
/// Magic, attempts, robot id length (u8) and bytes, envelope, checksum.
const REQ_MAGIC: &[u8; 8] = b"HRIREQ02";

/// The data directory.
#[derive(Debug)]
pub struct Store {
    dir: PathBuf,
    /// Test hook standing in for a kill: writes still allowed before every later one fails.
    writes_left: Option<usize>,
    /// Set when anything failed to load: pruning is held so no version or file is lost.
    hold_prune: Option<String>,
}

impl Store {
    pub fn open(dir: &Path) -> Result<Self, LearnerError> {
        for sub in ["", "heads", "features", "bank", "requests", "lessons"] {
            let d = dir.join(sub);
            std::fs::create_dir_all(&d).map_err(|e| LearnerError::io(&d, e))?;
        }
        Ok(Store { dir: dir.to_path_buf(), writes_left: None, hold_prune: None })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Lets `n` more writes succeed, then fails every write as a killed process would
    /// (nothing of the failing write reaches its final name). `None` lifts the limit.
    pub fn stop_after_writes(&mut self, n: Option<usize>) {
        self.writes_left = n;
    }

    fn write(&mut self, rel: &str, bytes: &[u8]) -> Result<FileRef, LearnerError> {
        if let Some(n) = self.writes_left.as_mut() {
            if *n == 0 {
                return Err(LearnerError::Config(format!("stopped before writing {rel} (simulated kill)")));
            }
            *n -= 1;
        }
        atomic_write(&self.dir.join(rel), bytes)?;
        Ok(FileRef { file: rel.to_owned(), fnv: fsio::fnv_hex(bytes), rows: 0 })
    }

    /// Writes a file of the data directory (a lesson's thumbnail) atomically.
    pub fn write_file(&mut self, rel: &str, bytes: &[u8]) -> Result<(), LearnerError> {
        self.write(rel, bytes).map(|_| ())
    }

    /// Writes a feature matrix under `rel` (e.g. `features/c024-v00000002.feat`).
    pub fn write_features(&mut self, rel: &str, f: &Features) -> Result<FileRef, LearnerError> {
        let mut r = self.write(rel, &fsio::encode_features(f))?;
        r.rows = f.rows();
        Ok(r)
    }

    pub fn write_head(&mut self, version: u64, head: &HeadWeights) -> Result<FileRef, LearnerError> {
        let mut r = self.write(&format!("heads/head-v{version:010}.bin"), &fsio::encode_head(head))?;
        r.rows = head.rows;
        Ok(r)
    }

    /// Writes the registry (with its checksum): the commit point of a version.
    pub fn write_registry(&mut self, reg: &Registry) -> Result<(), LearnerError> {
        let name = registry_name(reg.version);
        let json = |e| LearnerError::json(self.dir.join(&name), e);
        let reg = Registry { checksum: Some(reg.content_checksum().map_err(json)?), ..reg.clone() };
        let text = serde_json::to_vec_pretty(&reg).map_err(json)?;
        self.write(&name, &text).map(|_| ())
    }

    fn read_checked(&self, r: &FileRef) -> Result<(PathBuf, Vec<u8>), LearnerError> {
        if r.file.contains("..") || Path::new(&r.file).is_absolute() {
            return Err(LearnerError::corrupt(&self.dir, format!("file {:?} leaves the data directory", r.file)));
        }
        let p = self.dir.join(&r.file);
        let bytes = std::fs::read(&p).map_err(|e| LearnerError::io(&p, e))?;
        let got = fsio::fnv_hex(&bytes);
        if got != r.fnv {
            return Err(LearnerError::corrupt(&p, format!("checksum {got} differs from the registry's {}", r.fnv)));
        }
        Ok((p, bytes))
    }

    fn read_features(&self, r: &FileRef, dim: usize) -> Result<Features, LearnerError> {
        let (p, bytes) = self.read_checked(r)?;
        let f = fsio::decode_features(&p, &bytes)?;
        if f.dim != dim || f.rows() != r.rows {
            return Err(LearnerError::corrupt(&p, format!("{}x{} features, registry says {}x{dim}", f.rows(), f.dim, r.rows)));
        }
        Ok(f)
    }

    /// Reads one registry file and checks its format and checksum (not the files it names).
    pub fn read_registry(&self, path: &Path) -> Result<Registry, LearnerError> {
        let bytes = std::fs::read(path).map_err(|e| LearnerError::io(path, e))?;
        let registry: Registry =
            serde_json::from_slice(&bytes).map_err(|e| LearnerError::corrupt(path, format!("not a registry: {e}")))?;
        if registry.format != REGISTRY_FORMAT {
            return Err(LearnerError::corrupt(path, format!("format {:?}, expected {REGISTRY_FORMAT:?}", registry.format)));
        }
        if let Some(want) = &registry.checksum {
            let got = registry.content_checksum().map_err(|e| LearnerError::json(path, e))?;
            if &got != want {
                return Err(LearnerError::corrupt(path, format!("checksum {got} differs from the registry's own {want}")));
            }
        }
        Ok(registry)
    }

    /// Reads one registry and everything it names.
    pub fn load_registry(&self, path: &Path) -> Result<Loaded, LearnerError> {
        let mut registry = self.read_registry(path)?;
        let (hp, hb) = self.read_checked(&registry.head)?;
        let head = fsio::decode_head(&hp, &hb)?;
        if head.rows != registry.classes.len() + 1 || head.cols != registry.feature_dim {
            return Err(LearnerError::corrupt(path, format!("{}x{} head for {} classes of {} features", head.rows, head.cols, registry.classes.len(), registry.feature_dim)));
        }
        let dim = registry.feature_dim;
        let mut damaged = Vec::new();
        // A damaged bank or positives file empties that matrix only (and is named).
        let mut features = |r: &mut Option<FileRef>| match r.as_ref().map(|f| (f.file.clone(), self.read_features(f, dim))) {
            None => Features::new(dim),
            Some((_, Ok(f))) => f,
            Some((file, Err(e))) => {
                damaged.push((PathBuf::from(file), e.to_string()));
                *r = None;
                Features::new(dim)
            }
        };
        let mut bank = Vec::with_capacity(registry.classes.len());
        let mut positives = Vec::with_capacity(registry.classes.len());
        for c in &mut registry.classes {
            bank.push(features(&mut c.bank));
            positives.push(features(&mut c.positives));
        }
        let background = features(&mut registry.background);
        Ok(Loaded { registry, head, bank, positives, background, damaged })
    }

    /// Registry files by version, newest first.
    pub fn registries(&self) -> Result<Vec<(u64, PathBuf)>, LearnerError> {
        let mut v = Vec::new();
        let rd = std::fs::read_dir(&self.dir).map_err(|e| LearnerError::io(&self.dir, e))?;
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if let Some(num) = name.strip_prefix("registry-v").and_then(|s| s.strip_suffix(".json")) {
                if let Ok(n) = num.parse::<u64>() {
                    v.push((n, e.path()));
                }
            }
        }
        v.sort_by(|a, b| b.0.cmp(&a.0));
        Ok(v)
    }

    /// The newest registry that loads completely, with the reasons newer ones were skipped.
    /// A registry for another trunk is an error, not a fallback.
    pub fn load_latest(&mut self, trunk: &str) -> Result<(Option<Loaded>, LoadReport), LearnerError> {
        let regs = self.registries()?;
        let mut report = LoadReport { skipped: vec![], max_seen_version: regs.first().map(|r| r.0).unwrap_or(0), damaged: vec![] };
        for (_, path) in regs {
            match self.load_registry(&path) {
                Ok(l) if l.registry.trunk != trunk => {
                    return Err(LearnerError::TrunkMismatch { dir: self.dir.clone(), stored: l.registry.trunk, current: trunk.to_owned() })
                }
                Ok(l) => {
                    if !l.damaged.is_empty() {
                        self.hold_prune(format!("{} damaged file(s) in version {}", l.damaged.len(), l.registry.version));
                        report.damaged.clone_from(&l.damaged);
                    }
                    return Ok((Some(l), report));
                }
                Err(e) => {
                    self.hold_prune(format!("{} failed to load", path.display()));
                    tracing::warn!(registry = %path.display(), error = %e, "skipping unusable registry; trying the previous one");
                    report.skipped.push((path, e.to_string()));
                }
            }
        }
        Ok((None, report))
    }

    /// Holds pruning for the rest of this store's life (something failed to load).
    fn hold_prune(&mut self, why: String) {
        self.hold_prune.get_or_insert(why);
    }

    /// Keeps the `keep` newest registries and deletes files none of them names, and temp files;
    /// nothing while pruning is held.
    pub fn prune(&mut self, keep: usize) -> Result<(), LearnerError> {
        if let Some(why) = &self.hold_prune {
            tracing::warn!(reason = %why, "not pruning old versions: something failed to load, nothing is deleted");
            return Ok(());
        }
        let regs = self.registries()?;
        let mut referenced = std::collections::HashSet::new();
        for (i, (_, path)) in regs.iter().enumerate() {
            if i >= keep {
                let _ = std::fs::remove_file(path);
                continue;
            }
            let Ok(bytes) = std::fs::read(path) else { continue };
            let Ok(reg) = serde_json::from_slice::<Registry>(&bytes) else { continue };
            referenced.insert(reg.head.file.clone());
            if let Some(b) = &reg.background {
                referenced.insert(b.file.clone());
            }
            for c in &reg.classes {
                for r in [&c.bank, &c.positives].into_iter().flatten() {
                    referenced.insert(r.file.clone());
                }
            }
        }
        if regs.len() < keep.min(1) {
            return Ok(());
        }
        for sub in ["heads", "features", "bank"] {
            let d = self.dir.join(sub);
            let Ok(rd) = std::fs::read_dir(&d) else { continue };
            for e in rd.flatten() {
                let rel = format!("{sub}/{}", e.file_name().to_string_lossy());
                if !referenced.contains(&rel) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        let rd = std::fs::read_dir(&self.dir).map_err(|e| LearnerError::io(&self.dir, e))?;
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().contains(".tmp-") {
                let _ = std::fs::remove_file(e.path());
            }
        }
        Ok(())
    }

    /// Persists an accepted request of `robot` (before it is acknowledged) and returns its file.
    pub fn save_request(&mut self, seq: u64, robot: &str, req: &TeachRequest, attempts: u32) -> Result<PathBuf, LearnerError> {
        let rel = format!("requests/req-{seq:012}-{}.bin", req.request_id);
        self.write_request(&rel, Some(robot), req, attempts)?;
        Ok(self.dir.join(rel))
    }

    fn write_request(&mut self, rel: &str, robot: Option<&str>, req: &TeachRequest, attempts: u32) -> Result<(), LearnerError> {
        let body = hri_protocol::encode_parts("learner", 0, 0, req)?;
        let robot = robot.unwrap_or("").as_bytes();
        let n = u8::try_from(robot.len()).map_err(|_| LearnerError::rejected(format!("robot id of {} bytes", robot.len())))?;
        let mut b = Vec::with_capacity(body.len() + 21 + robot.len());
        b.extend_from_slice(REQ_MAGIC);
        b.extend_from_slice(&attempts.to_le_bytes());
        b.push(n);
        b.extend_from_slice(robot);
        b.extend_from_slice(&body);
        let sum = u64::from_str_radix(&fsio::fnv_hex(&b), 16).unwrap_or(0);
        b.extend_from_slice(&sum.to_le_bytes());
        self.write(rel, &b).map(|_| ())
    }

    /// Records one more start of a stored request.
    pub fn bump_attempts(&mut self, r: &mut StoredRequest) -> Result<(), LearnerError> {
        r.attempts += 1;
        let rel = r.path.strip_prefix(&self.dir).map(|p| p.to_string_lossy().into_owned()).unwrap_or_default();
        self.write_request(&rel, r.robot.as_deref(), &r.request, r.attempts)
    }

    /// Accepted requests not yet done, in acceptance order; unreadable ones are returned as
    /// errors (and should be failed and removed by the caller).
    pub fn load_requests(&self) -> Result<Vec<Result<StoredRequest, (PathBuf, LearnerError)>>, LearnerError> {
        let d = self.dir.join("requests");
        let mut names: Vec<PathBuf> = std::fs::read_dir(&d)
            .map_err(|e| LearnerError::io(&d, e))?
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.file_name().map(|n| n.to_string_lossy().starts_with("req-")).unwrap_or(false))
            .collect();
        names.sort();
        Ok(names.into_iter().map(|p| read_request(&p).map_err(|e| (p.clone(), e))).collect())
    }

    /// Highest acceptance sequence number on disk.
    pub fn max_request_seq(&self) -> u64 {
        let d = self.dir.join("requests");
        std::fs::read_dir(&d)
            .map(|rd| {
                rd.flatten()
                    .filter_map(|e| {
                        let n = e.file_name().to_string_lossy().into_owned();
                        n.strip_prefix("req-")?.split('-').next()?.parse::<u64>().ok()
                    })
                    .max()
                    .unwrap_or(0)
            })
            .unwrap_or(0)
    }

    pub fn remove_request(&self, path: &Path) -> Result<(), LearnerError> {
        match std::fs::remove_file(path) {
            Ok(()) => fsio::sync_dir(&self.dir.join("requests")),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(LearnerError::io(path, e)),
        }
    }
}

fn read_request(path: &Path) -> Result<StoredRequest, LearnerError> {
    let b = std::fs::read(path).map_err(|e| LearnerError::io(path, e))?;
    let v2 = b.get(..8) == Some(REQ_MAGIC.as_slice());
    if b.len() < 20 || !(v2 || &b[..8] == REQ_MAGIC_V1) {
        return Err(LearnerError::corrupt(path, "not a stored teach request"));
    }
    let (body, tail) = b.split_at(b.len() - 8);
    let sum = u64::from_str_radix(&fsio::fnv_hex(body), 16).unwrap_or(0);
    if tail != sum.to_le_bytes() {
        return Err(LearnerError::corrupt(path, "checksum mismatch (truncated or damaged file)"));
    }
    let attempts = u32::from_le_bytes([body[8], body[9], body[10], body[11]]);
    let (robot, rest) = if v2 {
        let n = usize::from(body[12]);
        let name = body.get(13..13 + n).ok_or_else(|| LearnerError::corrupt(path, "robot id past the end"))?;
        let name = std::str::from_utf8(name).map_err(|_| LearnerError::corrupt(path, "robot id is not UTF-8"))?;
        (Some(name.to_owned()).filter(|n| !n.is_empty()), &body[13 + n..])
    } else {
        (None, &body[12..])
    };
    let env = hri_protocol::decode::<TeachRequest>(rest)?;
    Ok(StoredRequest { path: path.to_path_buf(), attempts, robot, request: env.body })
}

pub fn registry_name(version: u64) -> String {
    format!("registry-v{version:010}.json")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(id: u64) -> TeachRequest {
        let bbox = hri_protocol::BBox::from_xywh(0.0, 0.0, 8.0, 8.0);
        let crop = hri_protocol::ImageCrop { width: 8, height: 8, rgb: vec![90; 8 * 8 * 3], frame_id: 1, bbox, object: None };
        TeachRequest { request_id: id, label: "widget".into(), correction_of: None, crops: vec![crop], scene: None, scene_proposals: Vec::new(), words: "this is a widget".into() }
    }

    #[test]
    fn stored_requests_keep_their_robot_and_old_files_still_load() {
        let dir = tempfile::tempdir().expect("tmp");
        let mut store = Store::open(dir.path()).expect("store");
        let path = store.save_request(3, "wam2", &request(9), 1).expect("save");
        let r = read_request(&path).expect("read");
        assert_eq!((r.robot.as_deref(), r.attempts, r.request.request_id), (Some("wam2"), 1, 9));
        let mut r = r;
        store.bump_attempts(&mut r).expect("bump");
        assert_eq!(read_request(&path).expect("read").robot.as_deref(), Some("wam2"), "the robot survives a bump");

        // A file from before requests named their robot.
        let body = hri_protocol::encode_parts("learner", 0, 0, &request(4)).expect("encode");
        let mut b = REQ_MAGIC_V1.to_vec();
        b.extend_from_slice(&2u32.to_le_bytes());
        b.extend_from_slice(&body);
        let sum = u64::from_str_radix(&fsio::fnv_hex(&b), 16).expect("hex");
        b.extend_from_slice(&sum.to_le_bytes());
        let old = dir.path().join("requests/req-000000000001-4.bin");
        std::fs::write(&old, &b).expect("write");
        let r = read_request(&old).expect("old format");
        assert_eq!((r.robot, r.attempts, r.request.request_id), (None, 2, 4));

        // A robot id longer than its length byte says is reported, not read past.
        let mut bad = std::fs::read(&path).expect("read");
        bad[12] = 200;
        let n = bad.len() - 8;
        let sum = u64::from_str_radix(&fsio::fnv_hex(&bad[..n]), 16).expect("hex");
        bad[n..].copy_from_slice(&sum.to_le_bytes());
        std::fs::write(&path, &bad).expect("write");
        assert!(read_request(&path).is_err());
    }

    #[test]
    fn done_requests_are_told_apart_by_robot_and_old_registries_parse() {
        let list: Vec<Done> = serde_json::from_str(r#"[7, {"robot": "wam1", "request_id": 8}]"#).expect("parse");
        assert!(list[0].is("wam2", 7), "an old registry's id matches any robot");
        assert!(list[1].is("wam1", 8));
        assert!(!list[1].is("wam2", 8), "the same id from another robot is another request");
        assert_eq!(serde_json::to_string(&list[0]).expect("json"), "7", "old ids are written back unchanged (checksums hold)");
    }
}
