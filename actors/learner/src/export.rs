//! A taught class as one self-contained file (`hri classes export` / `import`): its positives'
//! features and its lessons with their thumbnails, for another installation with the same
//! trunk, which trains the class against its own negatives.

use hri_protocol::{MAX_EXPORT_BYTES, PROTOCOL_VERSION};
use serde::{Deserialize, Serialize};

use crate::error::LearnerError;
use crate::fsio::{fnv_hex, Features};

/// First bytes of an export file; then 16 hex digits of the payload's FNV-1a 64, then the payload.
pub const MAGIC: &[u8; 8] = b"HRICLS01";
/// The payload's format name.
pub const EXPORT_FORMAT: &str = "hri-class-export/1";

/// What an export file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassExport {
    pub format: String,
    /// The protocol version of the exporting installation.
    pub protocol: u16,
    /// Fingerprint of the trunk the features belong to.
    pub trunk: String,
    pub feature_dim: usize,
    pub label: String,
    /// Every positive of the class, row-major, `feature_dim` values a row.
    pub positives: Vec<f32>,
    pub lessons: Vec<ExportedLesson>,
}

/// One lesson of the exported class, as the exporting installation recorded it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExportedLesson {
    pub version: u64,
    pub request_id: u64,
    pub robot: String,
    pub stamp_ns: u64,
    pub correction_of: Option<String>,
    pub crops: usize,
    /// PNG files.
    pub thumbnails: Vec<Vec<u8>>,
    /// What the person said.
    pub words: String,
}

impl ClassExport {
    /// The file's bytes.
    pub fn encode(&self) -> Result<Vec<u8>, LearnerError> {
        let payload = bincode::serde::encode_to_vec(self, bincode::config::standard())
            .map_err(|e| LearnerError::rejected(format!("cannot encode the export: {e}")))?;
        let mut out = Vec::with_capacity(payload.len() + 24);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(fnv_hex(&payload).as_bytes());
        out.extend_from_slice(&payload);
        if out.len() > MAX_EXPORT_BYTES {
            return Err(LearnerError::rejected(format!("the export of {} is {} bytes, at most {MAX_EXPORT_BYTES}", self.label, out.len())));
        }
        Ok(out)
    }

    /// Reads an export file, checking its framing, checksum, format, protocol version and
    /// shape; `trunk` and `dim` are this installation's.
    pub fn decode(bytes: &[u8], trunk: &str, dim: usize) -> Result<Self, LearnerError> {
        let bad = |why: String| LearnerError::rejected(format!("not a usable class export: {why}"));
        if bytes.len() < 24 || &bytes[..8] != MAGIC {
            return Err(bad("it does not start with the export header (HRICLS01)".into()));
        }
        let (sum, payload) = (&bytes[8..24], &bytes[24..]);
        if fnv_hex(payload).as_bytes() != sum {
            return Err(bad("its checksum does not match: the file is damaged or truncated".into()));
        }
        let cfg = bincode::config::standard().with_limit::<MAX_EXPORT_BYTES>();
        let (e, read): (ClassExport, usize) = bincode::serde::decode_from_slice(payload, cfg).map_err(|e| bad(format!("{e}")))?;
        if read != payload.len() {
            return Err(bad(format!("{} bytes after its end", payload.len() - read)));
        }
        if e.format != EXPORT_FORMAT {
            return Err(bad(format!("format {:?}, this installation reads {EXPORT_FORMAT:?}", e.format)));
        }
        if e.protocol != PROTOCOL_VERSION {
            return Err(bad(format!("made by protocol version {}, this installation speaks {PROTOCOL_VERSION}", e.protocol)));
        }
        if e.trunk != trunk || e.feature_dim != dim {
            return Err(bad(format!(
                "its features come from trunk {} ({} values a row), this learner runs {trunk} ({dim})",
                e.trunk, e.feature_dim
            )));
        }
        hri_protocol::validate::check_label("label", &e.label).map_err(|err| bad(err.to_string()))?;
        if e.positives.is_empty() || e.positives.len() % dim != 0 || e.positives.iter().any(|v| !v.is_finite()) {
            return Err(bad(format!("{} positive values, not whole finite rows of {dim}", e.positives.len())));
        }
        Ok(e)
    }

    /// The positives as feature rows.
    pub fn features(&self) -> Result<Features, LearnerError> {
        Features::from_vec(self.feature_dim, self.positives.clone())
    }

    /// The robots that taught the lessons, comma-separated, for the importing lesson's provenance.
    pub fn robots(&self) -> String {
        let mut r: Vec<&str> = self.lessons.iter().map(|l| l.robot.as_str()).collect();
        r.sort_unstable();
        r.dedup();
        r.join(", ")
    }

    /// What the person said in each lesson that has words, oldest first, fitted to the wire.
    pub fn words(&self) -> String {
        hri_protocol::lesson_words(self.lessons.iter().map(|l| l.words.as_str()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> ClassExport {
        ClassExport {
            format: EXPORT_FORMAT.into(),
            protocol: PROTOCOL_VERSION,
            trunk: "abc".into(),
            feature_dim: 3,
            label: "multimeter".into(),
            positives: vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
            lessons: vec![ExportedLesson { version: 2, request_id: 7, robot: "wam1".into(), stamp_ns: 1, correction_of: None, crops: 10, thumbnails: vec![vec![1, 2, 3]], words: "this is a widget".into() }],
        }
    }

    #[test]
    fn an_export_round_trips_and_every_damage_is_named() {
        let e = sample();
        let bytes = e.encode().expect("encode");
        assert_eq!(ClassExport::decode(&bytes, "abc", 3).expect("decode"), e);
        assert_eq!(e.features().expect("rows").rows(), 2);
        let err = |b: &[u8], trunk: &str, dim: usize| ClassExport::decode(b, trunk, dim).expect_err("refused").to_string();
        assert!(err(&bytes[..bytes.len() - 5], "abc", 3).contains("checksum"), "truncated");
        let mut flipped = bytes.clone();
        let last = flipped.len() - 1;
        flipped[last] ^= 1;
        assert!(err(&flipped, "abc", 3).contains("checksum"));
        assert!(err(b"{\"label\": \"cup\"}", "abc", 3).contains("header"));
        assert!(err(&bytes, "other", 3).contains("trunk"));
        assert!(err(&bytes, "abc", 4).contains("trunk"));
        let old = ClassExport { protocol: PROTOCOL_VERSION + 1, ..e.clone() }.encode().expect("encode");
        assert!(err(&old, "abc", 3).contains("protocol version"));
        let ragged = ClassExport { positives: vec![0.1; 4], ..e.clone() }.encode().expect("encode");
        assert!(err(&ragged, "abc", 3).contains("rows"));
        let nan = ClassExport { positives: vec![f32::NAN; 3], ..e.clone() }.encode().expect("encode");
        assert!(err(&nan, "abc", 3).contains("finite"));
        let bad_label = ClassExport { label: "\u{7}".into(), ..e.clone() }.encode().expect("encode");
        assert!(err(&bad_label, "abc", 3).contains("label"));
        assert_eq!(e.robots(), "wam1");
    }
}
