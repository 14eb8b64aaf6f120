//! bincode 2 (`standard()`) encoding of envelopes, with a byte limit per size class that the
//! decoder enforces before allocating, so a forged length field cannot exhaust memory.

use bincode::config::{self, Configuration, Limit};

use crate::envelope::{Envelope, PROTOCOL_VERSION};
use crate::validate::ValidationError;
use crate::Message;

/// Bounds the encoded size of a message, chosen per topic by its message type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SizeClass {
    /// Commands, events, states, detections: 64 KiB.
    Control,
    /// Camera frames: 8 MiB (a 640x480 RGB-D frame is 1.5 MiB).
    Frame,
    /// Teach requests with crops and model updates with head weights: 32 MiB.
    Bulk,
}

/// 64 KiB.
pub const CONTROL_LIMIT: usize = 64 * 1024;
/// 8 MiB.
pub const FRAME_LIMIT: usize = 8 * 1024 * 1024;
/// 32 MiB.
pub const BULK_LIMIT: usize = 32 * 1024 * 1024;

impl SizeClass {
    /// Largest encoded envelope accepted, in bytes.
    pub const fn limit(self) -> usize {
        match self {
            SizeClass::Control => CONTROL_LIMIT,
            SizeClass::Frame => FRAME_LIMIT,
            SizeClass::Bulk => BULK_LIMIT,
        }
    }
}

/// Why bytes could not become a message, or a message bytes.
#[derive(Debug, thiserror::Error)]
pub enum CodecError {
    #[error("{len} bytes exceed the {limit}-byte limit of {ty}")]
    TooLarge { ty: &'static str, len: usize, limit: usize },
    #[error("protocol version {got} is not supported (this build speaks {PROTOCOL_VERSION})")]
    UnknownVersion { got: u16 },
    #[error("malformed {ty}: {reason}")]
    Malformed { ty: &'static str, reason: String },
    #[error("{trailing} trailing bytes after a {ty}")]
    TrailingBytes { ty: &'static str, trailing: usize },
    #[error("{ty} failed validation: {source}")]
    Invalid { ty: &'static str, source: ValidationError },
    #[error("cannot encode {ty}: {reason}")]
    Encode { ty: &'static str, reason: String },
}

impl CodecError {
    /// Short name of the error kind, used as a counter label.
    pub fn kind(&self) -> &'static str {
        match self {
            CodecError::TooLarge { .. } => "oversize",
            CodecError::UnknownVersion { .. } => "version",
            CodecError::Malformed { .. } | CodecError::TrailingBytes { .. } => "malformed",
            CodecError::Invalid { .. } => "invalid",
            CodecError::Encode { .. } => "encode",
        }
    }
}

type Limited<const N: usize> = Configuration<config::LittleEndian, config::Varint, Limit<N>>;

const fn limited<const N: usize>() -> Limited<N> {
    config::standard().with_limit::<N>()
}

/// Encodes an envelope; fails when the result would exceed the size class limit.
pub fn encode<M: Message>(env: &Envelope<M>) -> Result<Vec<u8>, CodecError> {
    encode_ref(&EnvelopeRef { version: env.version, sender: &env.sender, seq: env.seq, stamp_ns: env.stamp_ns, body: &env.body })
}

/// Encodes an envelope of the current version around a borrowed body, so a publisher need
/// not clone a frame to send it. The bytes are those of [`encode`].
pub fn encode_parts<M: Message>(sender: &str, seq: u64, stamp_ns: u64, body: &M) -> Result<Vec<u8>, CodecError> {
    encode_ref(&EnvelopeRef { version: PROTOCOL_VERSION, sender, seq, stamp_ns, body })
}

/// [`Envelope`] with borrowed fields; serialises field for field the same.
#[derive(serde::Serialize)]
struct EnvelopeRef<'a, M> {
    version: u16,
    sender: &'a str,
    seq: u64,
    stamp_ns: u64,
    body: &'a M,
}

fn encode_ref<M: Message>(env: &EnvelopeRef<'_, M>) -> Result<Vec<u8>, CodecError> {
    let err = |e: bincode::error::EncodeError| CodecError::Encode { ty: M::NAME, reason: e.to_string() };
    // Size first (no copying), so a frame is written into one allocation of the right size.
    let mut size = bincode::enc::write::SizeWriter::default();
    bincode::serde::encode_into_writer(env, &mut size, config::standard()).map_err(err)?;
    let limit = M::SIZE.limit();
    if size.bytes_written > limit {
        return Err(CodecError::TooLarge { ty: M::NAME, len: size.bytes_written, limit });
    }
    let mut bytes = Vec::with_capacity(size.bytes_written);
    bincode::serde::encode_into_std_write(env, &mut bytes, config::standard()).map_err(err)?;
    Ok(bytes)
}

/// Decodes and validates an envelope: checks the length against the limit, the version
/// before the body, that nothing trails, then [`crate::Validate`].
pub fn decode<M: Message>(bytes: &[u8]) -> Result<Envelope<M>, CodecError> {
    let env = decode_unvalidated::<M>(bytes)?;
    use crate::Validate;
    env.validate().map_err(|source| CodecError::Invalid { ty: M::NAME, source })?;
    Ok(env)
}

/// Like [`decode`] without the semantic checks; for tools that show bad messages.
pub fn decode_unvalidated<M: Message>(bytes: &[u8]) -> Result<Envelope<M>, CodecError> {
    let limit = M::SIZE.limit();
    if bytes.len() > limit {
        return Err(CodecError::TooLarge { ty: M::NAME, len: bytes.len(), limit });
    }
    let version = peek_version(bytes).map_err(|reason| CodecError::Malformed { ty: M::NAME, reason })?;
    if version != PROTOCOL_VERSION {
        return Err(CodecError::UnknownVersion { got: version });
    }
    let result = match M::SIZE {
        SizeClass::Control => bincode::serde::decode_from_slice(bytes, limited::<CONTROL_LIMIT>()),
        SizeClass::Frame => bincode::serde::decode_from_slice(bytes, limited::<FRAME_LIMIT>()),
        SizeClass::Bulk => bincode::serde::decode_from_slice(bytes, limited::<BULK_LIMIT>()),
    };
    let (env, read): (Envelope<M>, usize) =
        result.map_err(|e| CodecError::Malformed { ty: M::NAME, reason: e.to_string() })?;
    if read != bytes.len() {
        return Err(CodecError::TrailingBytes { ty: M::NAME, trailing: bytes.len() - read });
    }
    Ok(env)
}

/// Like [`decode`] for a payload held in several slices (a reassembled Zenoh message), without
/// first copying it into one buffer.
pub fn decode_parts<M: Message>(parts: &[&[u8]]) -> Result<Envelope<M>, CodecError> {
    if let [one] = parts {
        return decode(one);
    }
    let len: usize = parts.iter().map(|p| p.len()).sum();
    let limit = M::SIZE.limit();
    if len > limit {
        return Err(CodecError::TooLarge { ty: M::NAME, len, limit });
    }
    let mut head = [0u8; 3];
    let n = PartsReader::new(parts).read_up_to(&mut head);
    let version = peek_version(&head[..n]).map_err(|reason| CodecError::Malformed { ty: M::NAME, reason })?;
    if version != PROTOCOL_VERSION {
        return Err(CodecError::UnknownVersion { got: version });
    }
    let mut reader = PartsReader::new(parts);
    let malformed = |e: bincode::error::DecodeError| CodecError::Malformed { ty: M::NAME, reason: e.to_string() };
    let env: Envelope<M> = match M::SIZE {
        SizeClass::Control => bincode::serde::decode_from_std_read(&mut reader, limited::<CONTROL_LIMIT>()),
        SizeClass::Frame => bincode::serde::decode_from_std_read(&mut reader, limited::<FRAME_LIMIT>()),
        SizeClass::Bulk => bincode::serde::decode_from_std_read(&mut reader, limited::<BULK_LIMIT>()),
    }
    .map_err(malformed)?;
    let trailing = reader.remaining();
    if trailing != 0 {
        return Err(CodecError::TrailingBytes { ty: M::NAME, trailing });
    }
    use crate::Validate;
    env.validate().map_err(|source| CodecError::Invalid { ty: M::NAME, source })?;
    Ok(env)
}

/// `std::io::Read` over a list of slices.
struct PartsReader<'a> {
    parts: &'a [&'a [u8]],
    pos: usize,
}

impl<'a> PartsReader<'a> {
    fn new(parts: &'a [&'a [u8]]) -> Self {
        Self { parts, pos: 0 }
    }

    fn read_up_to(&mut self, buf: &mut [u8]) -> usize {
        let mut n = 0;
        while n < buf.len() {
            match std::io::Read::read(self, &mut buf[n..]) {
                Ok(0) | Err(_) => break,
                Ok(k) => n += k,
            }
        }
        n
    }

    fn remaining(&self) -> usize {
        self.parts.iter().map(|p| p.len()).sum::<usize>() - self.pos
    }
}

impl std::io::Read for PartsReader<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let mut skip = self.pos;
        for part in self.parts {
            if skip >= part.len() {
                skip -= part.len();
                continue;
            }
            let n = (part.len() - skip).min(buf.len());
            buf[..n].copy_from_slice(&part[skip..skip + n]);
            self.pos += n;
            return Ok(n);
        }
        Ok(0)
    }
}

/// The envelope's header fields, read without knowing the body's type (recorders, replay).
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize)]
pub struct EnvelopeHeader {
    pub version: u16,
    pub sender: String,
    pub seq: u64,
    pub stamp_ns: u64,
}

/// Reads the header fields that lead every envelope of any version-1 message; the body is
/// not looked at. Fails on an unknown version or a header that does not parse.
pub fn decode_header(bytes: &[u8]) -> Result<EnvelopeHeader, CodecError> {
    let version = peek_version(bytes).map_err(|reason| CodecError::Malformed { ty: "envelope", reason })?;
    if version != PROTOCOL_VERSION {
        return Err(CodecError::UnknownVersion { got: version });
    }
    let (header, _): (EnvelopeHeader, usize) = bincode::serde::decode_from_slice(bytes, limited::<CONTROL_LIMIT>())
        .map_err(|e| CodecError::Malformed { ty: "envelope", reason: e.to_string() })?;
    Ok(header)
}

/// Reads the protocol version, the first field of every envelope.
pub fn peek_version(bytes: &[u8]) -> Result<u16, String> {
    bincode::decode_from_slice::<u16, _>(bytes, limited::<8>())
        .map(|(v, _)| v)
        .map_err(|e| format!("no version header: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::{Say, Utterance, UtteranceSource};

    fn say() -> Envelope<Say> {
        Envelope::new("interaction", 3, 42, Say { id: 7, text: "hello".into(), interrupt: false })
    }

    #[test]
    fn header_reads_without_the_body_type() {
        let bytes = encode(&say()).expect("encode");
        let h = decode_header(&bytes).expect("header");
        assert_eq!((h.version, h.sender.as_str(), h.seq, h.stamp_ns), (PROTOCOL_VERSION, "interaction", 3, 42));
        assert_eq!(decode_header(b"junk").expect_err("junk").kind(), "version");
        assert_eq!(decode_header(&bytes[..4]).expect_err("cut").kind(), "malformed");
    }

    #[test]
    fn round_trip() {
        let env = say();
        let bytes = encode(&env).expect("encode");
        assert_eq!(decode::<Say>(&bytes).expect("decode"), env);
    }

    #[test]
    fn borrowed_encoding_matches_owned() {
        let env = say();
        let a = encode(&env).expect("owned");
        let b = encode_parts(&env.sender, env.seq, env.stamp_ns, &env.body).expect("borrowed");
        assert_eq!(a, b);
    }

    #[test]
    fn split_payloads_decode_like_whole_ones() {
        let env = say();
        let bytes = encode(&env).expect("encode");
        for cut in 0..bytes.len() {
            let (a, b) = bytes.split_at(cut);
            assert_eq!(decode_parts::<Say>(&[a, b]).expect("parts"), env, "cut at {cut}");
        }
        let (a, b) = bytes.split_at(2);
        assert!(matches!(decode_parts::<Say>(&[a, b, &[0]]), Err(CodecError::TrailingBytes { trailing: 1, .. })));
        assert!(decode_parts::<Say>(&[a, &b[..b.len() - 1]]).is_err());
    }

    #[test]
    fn trailing_bytes_rejected() {
        let mut bytes = encode(&say()).expect("encode");
        bytes.push(0);
        assert!(matches!(decode::<Say>(&bytes), Err(CodecError::TrailingBytes { trailing: 1, .. })));
    }

    #[test]
    fn unknown_version_rejected() {
        let mut env = say();
        env.version = 9;
        let bytes = bincode::serde::encode_to_vec(&env, config::standard()).expect("encode");
        assert!(matches!(decode::<Say>(&bytes), Err(CodecError::UnknownVersion { got: 9 })));
    }

    #[test]
    fn oversize_rejected_both_ways() {
        let env = Envelope::new("x", 0, 0, Say { id: 0, text: "a".repeat(CONTROL_LIMIT), interrupt: false });
        assert!(matches!(encode(&env), Err(CodecError::TooLarge { .. })));
        let big = vec![0u8; CONTROL_LIMIT + 1];
        assert!(matches!(decode::<Say>(&big), Err(CodecError::TooLarge { .. })));
    }

    #[test]
    fn forged_length_does_not_allocate() {
        // This version, sender of claimed length u64::MAX: must fail on the limit, not allocate.
        let mut bytes = vec![PROTOCOL_VERSION as u8, 0xFF];
        bytes.extend_from_slice(&u64::MAX.to_le_bytes());
        let err = decode::<Utterance>(&bytes).expect_err("forged length");
        assert_eq!(err.kind(), "malformed");
    }

    #[test]
    fn invalid_content_rejected() {
        let env = Envelope::new("speech", 0, 0, Utterance { id: 1, text: "x".into(), source: UtteranceSource::Speech { confidence: f32::NAN, margin: None, snr_db: None } });
        let bytes = encode(&env).expect("encode");
        assert!(matches!(decode::<Utterance>(&bytes), Err(CodecError::Invalid { .. })));
    }
}
