//! Authenticated model updates: the learner signs each [`ModelUpdate`] with the installation's
//! model key (HMAC-SHA256) and the detector applies only what verifies, so a peer on the
//! network cannot replace the classification head or lock the real learner out.
//!
//! The key is 32 random bytes in a file (hex, mode 0600) that the learner and the detector of
//! one installation share; whichever starts first creates it.

use std::io::Write;
use std::path::{Path, PathBuf};

use hmac::{Hmac, Mac};
use sha2::Sha256;

use crate::ModelUpdate;

/// Bytes of a signature.
pub const SIGNATURE_LEN: usize = 32;
const KEY_LEN: usize = 32;

/// Why a model key could not be had.
#[derive(Debug, thiserror::Error)]
pub enum SigningError {
    #[error("model key {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("model key {path}: {reason}")]
    Malformed { path: PathBuf, reason: String },
}

/// The shared secret of one installation's learner and detector.
#[derive(Clone, PartialEq, Eq)]
pub struct ModelKey([u8; KEY_LEN]);

impl std::fmt::Debug for ModelKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ModelKey(..)")
    }
}

impl ModelKey {
    /// A fresh random key.
    pub fn random() -> Self {
        use rand::RngCore;
        let mut k = [0u8; KEY_LEN];
        rand::rngs::OsRng.fill_bytes(&mut k);
        Self(k)
    }

    /// Reads the key at `path`, creating it first (atomically, mode 0600) when absent, so the
    /// learner and the detector starting together end up with the same one.
    pub fn load_or_create(path: &Path) -> Result<Self, SigningError> {
        match Self::load(path) {
            Err(SigningError::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => {}
            other => return other,
        }
        let io = |source| SigningError::Io { path: path.to_owned(), source };
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).map_err(io)?;
        let key = Self::random();
        let tmp = dir.join(format!(".model-key-{}.tmp", std::process::id()));
        {
            let mut f = std::fs::File::create(&tmp).map_err(io)?;
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                f.set_permissions(std::fs::Permissions::from_mode(0o600)).map_err(io)?;
            }
            writeln!(f, "{}", key.hex()).map_err(io)?;
            f.sync_all().map_err(io)?;
        }
        // A hard link fails if the key appeared meanwhile: then the other one is used.
        let linked = std::fs::hard_link(&tmp, path);
        let _ = std::fs::remove_file(&tmp);
        match linked {
            Ok(()) => Ok(key),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Self::load(path),
            Err(e) => Err(io(e)),
        }
    }

    /// Reads the key at `path` (64 hex digits).
    pub fn load(path: &Path) -> Result<Self, SigningError> {
        let text = std::fs::read_to_string(path).map_err(|source| SigningError::Io { path: path.to_owned(), source })?;
        let hex = text.trim();
        let bad = |reason: &str| SigningError::Malformed { path: path.to_owned(), reason: reason.to_owned() };
        if hex.len() != 2 * KEY_LEN {
            return Err(bad(&format!("{} characters, not {} hex digits", hex.len(), 2 * KEY_LEN)));
        }
        let mut k = [0u8; KEY_LEN];
        for (i, b) in k.iter_mut().enumerate() {
            *b = u8::from_str_radix(hex.get(2 * i..2 * i + 2).ok_or_else(|| bad("not ASCII"))?, 16).map_err(|_| bad("not hex"))?;
        }
        Ok(Self(k))
    }

    fn hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    fn mac(&self, u: &ModelUpdate) -> Hmac<Sha256> {
        #[allow(clippy::expect_used)]
        let mut mac = Hmac::<Sha256>::new_from_slice(&self.0).expect("HMAC takes any key length");
        mac.update(&u.version.to_le_bytes());
        mac.update(&u.epoch.to_le_bytes());
        mac.update(&(u.classes.len() as u64).to_le_bytes());
        for c in &u.classes {
            mac.update(&c.id.to_le_bytes());
            mac.update(&(c.name.len() as u64).to_le_bytes());
            mac.update(c.name.as_bytes());
        }
        mac.update(&u.head.rows.to_le_bytes());
        mac.update(&u.head.cols.to_le_bytes());
        for w in u.head.weight.iter().chain(&u.head.bias) {
            mac.update(&w.to_le_bytes());
        }
        mac.update(&(u.trunk.len() as u64).to_le_bytes());
        mac.update(u.trunk.as_bytes());
        mac
    }

    /// Signs `u` (every field but the signature).
    pub fn sign(&self, u: &mut ModelUpdate) {
        u.signature = self.mac(u).finalize().into_bytes().to_vec();
    }

    /// Whether `u` carries this key's signature of its content (constant-time compare).
    pub fn verify(&self, u: &ModelUpdate) -> bool {
        self.mac(u).verify_slice(&u.signature).is_ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ClassInfo, HeadWeights};

    fn update() -> ModelUpdate {
        ModelUpdate {
            version: 3,
            classes: vec![ClassInfo { id: 0, name: "background".into() }, ClassInfo { id: 1, name: "cup".into() }],
            head: HeadWeights { rows: 2, cols: 2, weight: vec![0.5, -0.5, 1.0, 2.0], bias: vec![0.1, -0.1] },
            trunk: "abc123".into(),
            epoch: 17,
            signature: Vec::new(),
        }
    }

    #[test]
    fn a_signed_update_verifies_and_any_change_or_another_key_does_not() {
        let k = ModelKey::random();
        let mut u = update();
        assert!(!k.verify(&u), "unsigned");
        k.sign(&mut u);
        assert_eq!(u.signature.len(), SIGNATURE_LEN);
        assert!(k.verify(&u));
        assert!(!ModelKey::random().verify(&u), "another installation's key");
        let renamed = ModelUpdate { classes: vec![u.classes[0].clone(), ClassInfo { id: 1, name: "gun".into() }], ..u.clone() };
        assert!(!k.verify(&renamed), "a class renamed");
        assert!(!k.verify(&ModelUpdate { version: 1 << 60, ..u.clone() }), "a version raised");
        assert!(!k.verify(&ModelUpdate { epoch: u.epoch + 1, ..u.clone() }), "an epoch raised");
        let mut w = u.clone();
        w.head.weight[3] = 2.5;
        assert!(!k.verify(&w), "a weight changed");
    }

    #[test]
    fn the_key_file_is_created_once_and_read_back() {
        let dir = tempfile::tempdir().expect("dir");
        let p = dir.path().join("sub/model.key");
        let a = ModelKey::load_or_create(&p).expect("create");
        let b = ModelKey::load_or_create(&p).expect("read");
        assert_eq!(a, b);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            assert_eq!(std::fs::metadata(&p).expect("meta").permissions().mode() & 0o777, 0o600);
        }
        std::fs::write(&p, "not a key\n").expect("write");
        let e = ModelKey::load_or_create(&p).expect_err("malformed");
        assert!(e.to_string().contains("hex digits"), "{e}");
    }
}
