//! MCAP files of hri messages: a sink that writes envelope bytes untouched, one channel per
//! key, in chunks it closes itself (by size or age) so a crash loses at most the open chunk;
//! and a streaming reader that also reads such a crashed file up to its last whole chunk.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use hri_protocol::keys::kind_of_key;
use hri_protocol::codec::decode_header;
use mcap::records::MessageHeader;
use mcap::sans_io::LinearReaderOptions;

use crate::RecordError;

/// Channel message encoding: an hri envelope, bincode 2 `standard()`.
pub const MESSAGE_ENCODING: &str = "hri-bincode2";
/// Schema encoding; the schema's name is the message type (`CameraFrame`, ...).
pub const SCHEMA_ENCODING: &str = "hri-protocol";
/// MCAP profile of the header.
pub const PROFILE: &str = "hri";
/// Channel metadata key holding the protocol version of the channel's messages.
pub const VERSION_KEY: &str = "protocol_version";

const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// One message as it was on the bus.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordedMessage {
    /// The Zenoh key it was published on.
    pub key: String,
    /// The envelope's `stamp_ns` (the receive time when the header did not parse).
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    /// The envelope's `seq`, low 32 bits.
    pub sequence: u32,
    /// The envelope bytes, untouched.
    pub data: Vec<u8>,
}

/// How the sink chunks and compresses.
#[derive(Debug, Clone, PartialEq)]
pub struct SinkOptions {
    /// A chunk is closed once this many message bytes are in it.
    pub chunk_bytes: u64,
    /// ... or once it is this old, so an idle crash loses at most this much.
    pub flush_interval: Duration,
    /// zstd (level 1) on each chunk.
    pub compress: bool,
}

impl Default for SinkOptions {
    fn default() -> Self {
        SinkOptions { chunk_bytes: 4 << 20, flush_interval: Duration::from_secs(1), compress: true }
    }
}

/// What a sink has written.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SinkStats {
    pub messages: u64,
    /// Message bytes (before compression).
    pub bytes: u64,
    /// Chunks closed and flushed to the file.
    pub chunks: u64,
    /// Messages whose envelope header did not parse (recorded with the receive time).
    pub unstamped: u64,
}

/// Writes hri messages to an MCAP file.
pub struct McapSink<W: Write + Seek> {
    writer: mcap::Writer<W>,
    name: String,
    channels: HashMap<(String, Option<u16>), u16>,
    schemas: HashMap<(&'static str, u16), u16>,
    unflushed: u64,
    opened: Instant,
    opts: SinkOptions,
    stats: SinkStats,
}

impl<W: Write + Seek> std::fmt::Debug for McapSink<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapSink").field("name", &self.name).field("stats", &self.stats).finish_non_exhaustive()
    }
}

impl McapSink<BufWriter<File>> {
    /// Creates (truncates) `path`.
    pub fn create(path: &Path, opts: SinkOptions) -> Result<Self, RecordError> {
        let file = File::create(path).map_err(|e| RecordError::io(path, e))?;
        Self::new(BufWriter::with_capacity(1 << 20, file), &path.display().to_string(), opts)
    }
}

impl<W: Write + Seek> McapSink<W> {
    /// A sink on any seekable writer; `name` labels errors.
    pub fn new(w: W, name: &str, opts: SinkOptions) -> Result<Self, RecordError> {
        if opts.chunk_bytes == 0 {
            return Err(RecordError::Options("chunk size must be positive".into()));
        }
        let wo = mcap::WriteOptions::new()
            .profile(PROFILE)
            .library(concat!("hri-record ", env!("CARGO_PKG_VERSION")))
            .chunk_size(None)
            .compression(opts.compress.then_some(mcap::Compression::Zstd))
            .compression_level(1)
            .compression_threads(0);
        let writer = wo.create(w).map_err(|e| RecordError::mcap(name, e))?;
        Ok(McapSink {
            writer,
            name: name.to_owned(),
            channels: HashMap::new(),
            schemas: HashMap::new(),
            unflushed: 0,
            opened: Instant::now(),
            opts,
            stats: SinkStats::default(),
        })
    }

    /// Writes one message received on `key` at `recv_ns`; closes the chunk when it is full.
    pub fn write(&mut self, key: &str, recv_ns: u64, data: &[u8]) -> Result<(), RecordError> {
        let header = decode_header(data).ok();
        let version = header.as_ref().map(|h| h.version);
        let (log_time, sequence) = match &header {
            Some(h) => (h.stamp_ns, (h.seq & u64::from(u32::MAX)) as u32),
            None => {
                self.stats.unstamped += 1;
                (recv_ns, 0)
            }
        };
        let channel_id = self.channel(key, version)?;
        let mh = MessageHeader { channel_id, sequence, log_time, publish_time: log_time };
        self.writer.write_to_known_channel(&mh, data).map_err(|e| RecordError::mcap(&self.name, e))?;
        self.stats.messages += 1;
        self.stats.bytes += data.len() as u64;
        self.unflushed += data.len() as u64;
        if self.unflushed >= self.opts.chunk_bytes {
            self.flush()?;
        }
        Ok(())
    }

    /// Closes the open chunk if it is older than the flush interval.
    pub fn flush_if_due(&mut self) -> Result<(), RecordError> {
        if self.unflushed > 0 && self.opened.elapsed() >= self.opts.flush_interval {
            self.flush()?;
        }
        Ok(())
    }

    /// Closes the open chunk and flushes it to the file: a crash from here on keeps it.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        if self.unflushed > 0 {
            self.writer.flush().map_err(|e| RecordError::mcap(&self.name, e))?;
            self.stats.chunks += 1;
            self.unflushed = 0;
        }
        self.opened = Instant::now();
        Ok(())
    }

    pub fn stats(&self) -> &SinkStats {
        &self.stats
    }

    /// Writes the summary (indexes, statistics) and the footer.
    pub fn finish(mut self) -> Result<SinkStats, RecordError> {
        self.flush()?;
        self.writer.finish().map_err(|e| RecordError::mcap(&self.name, e))?;
        let mut w = self.writer.into_inner();
        w.flush().map_err(|e| RecordError::Io { path: self.name.clone(), source: e })?;
        Ok(std::mem::take(&mut self.stats))
    }

    fn channel(&mut self, key: &str, version: Option<u16>) -> Result<u16, RecordError> {
        if let Some(&id) = self.channels.get(&(key.to_owned(), version)) {
            return Ok(id);
        }
        let schema_id = match (kind_of_key(key), version) {
            (Some(kind), Some(v)) => self.schema(kind.name(), v)?,
            _ => 0,
        };
        let mut meta = BTreeMap::new();
        meta.insert(VERSION_KEY.to_owned(), version.map_or_else(|| "unknown".to_owned(), |v| v.to_string()));
        let id = self.writer.add_channel(schema_id, key, MESSAGE_ENCODING, &meta).map_err(|e| RecordError::mcap(&self.name, e))?;
        self.channels.insert((key.to_owned(), version), id);
        Ok(id)
    }

    fn schema(&mut self, type_name: &'static str, version: u16) -> Result<u16, RecordError> {
        if let Some(&id) = self.schemas.get(&(type_name, version)) {
            return Ok(id);
        }
        let data = serde_json::json!({
            "type": type_name,
            "protocol_version": version,
            "codec": "bincode 2, standard() config",
            "envelope": ["version: u16", "sender: string", "seq: u64", "stamp_ns: u64", format!("body: {type_name}")],
        })
        .to_string();
        let id = self.writer.add_schema(type_name, SCHEMA_ENCODING, data.as_bytes()).map_err(|e| RecordError::mcap(&self.name, e))?;
        self.schemas.insert((type_name, version), id);
        Ok(id)
    }
}

/// Streams the messages of a recording in file order. A file cut short by a crash is read up
/// to its last whole chunk; [`RecordingReader::truncated`] then says why it stopped.
pub struct RecordingReader {
    inner: mcap::io::MessageReader<BufReader<File>>,
    truncated: Option<String>,
    done: bool,
}

impl std::fmt::Debug for RecordingReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordingReader").field("truncated", &self.truncated).finish_non_exhaustive()
    }
}

impl RecordingReader {
    /// Opens `path`; fails unless it starts with the MCAP magic.
    pub fn open(path: &Path) -> Result<Self, RecordError> {
        let mut file = File::open(path).map_err(|e| RecordError::io(path, e))?;
        let mut magic = [0u8; 8];
        let n = read_up_to(&mut file, &mut magic).map_err(|e| RecordError::io(path, e))?;
        if n < magic.len() || &magic != MAGIC {
            return Err(RecordError::Options(format!("{} is not an MCAP file", path.display())));
        }
        file.rewind().map_err(|e| RecordError::io(path, e))?;
        let opts = LinearReaderOptions::default().with_skip_end_magic(true);
        Ok(RecordingReader { inner: mcap::io::MessageReader::new_with_options(BufReader::new(file), opts), truncated: None, done: false })
    }

    /// Why reading stopped before the end of the data section, if it did.
    pub fn truncated(&self) -> Option<&str> {
        self.truncated.as_deref()
    }
}

fn read_up_to(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

impl Iterator for RecordingReader {
    type Item = RecordedMessage;

    fn next(&mut self) -> Option<RecordedMessage> {
        if self.done {
            return None;
        }
        match self.inner.next() {
            Some(Ok(m)) => Some(RecordedMessage {
                key: m.channel.topic.clone(),
                log_time_ns: m.log_time,
                publish_time_ns: m.publish_time,
                sequence: m.sequence,
                data: m.data.into_owned(),
            }),
            Some(Err(e)) => {
                self.truncated = Some(e.to_string());
                self.done = true;
                None
            }
            None => {
                self.done = true;
                None
            }
        }
    }
}

/// Every message of a recording, and whether it was cut short.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReadSummary {
    pub messages: Vec<RecordedMessage>,
    pub truncated: Option<String>,
}

/// Reads a whole recording into memory (tests, small files).
pub fn read_all(path: &Path) -> Result<ReadSummary, RecordError> {
    let mut reader = RecordingReader::open(path)?;
    let messages: Vec<RecordedMessage> = reader.by_ref().collect();
    Ok(ReadSummary { messages, truncated: reader.truncated.take() })
}

/// What [`recover`] rebuilt.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recovered {
    /// Messages copied (every one of the input's complete chunks).
    pub messages: u64,
    /// Why the input ended early (`None`: it was a whole file).
    pub truncated: Option<String>,
}

/// Rebuilds a valid MCAP file (summary, indexes, footer) at `output` from every message of
/// `input` up to its last complete chunk, as a recorder killed by SIGKILL or a power loss
/// leaves it. Written to a temporary file beside `output` and renamed, so `output` is whole or absent.
pub fn recover(input: &Path, output: &Path, opts: SinkOptions) -> Result<Recovered, RecordError> {
    let same = |a: &Path, b: &Path| a.canonicalize().ok().zip(b.canonicalize().ok()).is_some_and(|(a, b)| a == b);
    if same(input, output) {
        return Err(RecordError::Options(format!("{}: recover into another file, not the input", output.display())));
    }
    let mut reader = RecordingReader::open(input)?;
    let name = output.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "recovered.mcap".into());
    let tmp = output.with_file_name(format!(".{name}.partial"));
    let result = (|| {
        let mut sink = McapSink::create(&tmp, opts)?;
        let mut messages = 0u64;
        for m in reader.by_ref() {
            // An unstamped message was logged at its receive time: keep that.
            sink.write(&m.key, m.log_time_ns, &m.data)?;
            messages += 1;
        }
        sink.finish()?;
        let f = File::open(&tmp).map_err(|e| RecordError::io(&tmp, e))?;
        f.sync_all().map_err(|e| RecordError::io(&tmp, e))?;
        std::fs::rename(&tmp, output).map_err(|e| RecordError::io(output, e))?;
        Ok(messages)
    })();
    match result {
        Ok(messages) => Ok(Recovered { messages, truncated: reader.truncated.take() }),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hri_protocol::{encode, Envelope, Say, Spoken};

    fn say(seq: u64, stamp: u64, text: &str) -> Vec<u8> {
        encode(&Envelope::new("interaction", seq, stamp, Say { id: seq, text: text.into(), interrupt: false })).expect("encode")
    }

    #[test]
    fn messages_come_back_in_order_with_their_stamps_and_schemas() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("a.mcap");
        let mut sink = McapSink::create(&path, SinkOptions { chunk_bytes: 100, ..Default::default() }).expect("create");
        let mut sent = Vec::new();
        for i in 0..20u64 {
            let (key, data) = if i % 3 == 0 {
                ("hri/wam1/tts/spoken", encode(&Envelope::new("tts", i, 1000 + i, Spoken { id: i, text: "hi".into(), outcome: hri_protocol::SpokenOutcome::Done, duration_s: 0.5 })).expect("encode"))
            } else {
                ("hri/wam1/tts/say", say(i, 1000 + i, "hello there"))
            };
            sink.write(key, 5, &data).expect("write");
            sent.push((key.to_owned(), 1000 + i, data));
        }
        sink.write("hri/wam1/tts/say", 77, b"not an envelope").expect("garbage is recorded too");
        sent.push(("hri/wam1/tts/say".into(), 77, b"not an envelope".to_vec()));
        let stats = sink.finish().expect("finish");
        assert_eq!((stats.messages, stats.unstamped), (21, 1));
        assert!(stats.chunks > 3, "{stats:?}");

        let got = read_all(&path).expect("read");
        assert_eq!(got.truncated, None);
        let got: Vec<(String, u64, Vec<u8>)> = got.messages.into_iter().map(|m| (m.key, m.log_time_ns, m.data)).collect();
        assert_eq!(got, sent);

        // The mcap crate's own indexed view agrees: channels per key, schema = type name.
        let bytes = std::fs::read(&path).expect("bytes");
        let summary = mcap::Summary::read(&bytes).expect("summary").expect("has a summary");
        let mut topics: Vec<(String, String, String)> = summary
            .channels
            .values()
            .map(|c| {
                let s = c.schema.as_ref().map_or(String::new(), |s| s.name.clone());
                (c.topic.clone(), s, c.metadata.get(VERSION_KEY).cloned().unwrap_or_default())
            })
            .collect();
        topics.sort();
        assert_eq!(
            topics,
            vec![
                ("hri/wam1/tts/say".into(), String::new(), "unknown".into()),
                ("hri/wam1/tts/say".into(), "Say".into(), hri_protocol::PROTOCOL_VERSION.to_string()),
                ("hri/wam1/tts/spoken".into(), "Spoken".into(), hri_protocol::PROTOCOL_VERSION.to_string()),
            ]
        );
        assert_eq!(summary.stats.expect("stats").message_count, 21);
    }

    #[test]
    fn a_crashed_sink_leaves_every_flushed_chunk_readable() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("crash.mcap");
        let mut sink = McapSink::create(&path, SinkOptions { chunk_bytes: 1 << 30, ..Default::default() }).expect("create");
        for i in 0..10 {
            sink.write("hri/wam1/tts/say", 0, &say(i, i, "before the flush")).expect("write");
        }
        sink.flush().expect("flush");
        for i in 10..15 {
            sink.write("hri/wam1/tts/say", 0, &say(i, i, "in the open chunk")).expect("write");
        }
        // A crash: no finish, no drop (whose finish would write the summary), buffers lost.
        std::mem::forget(sink);
        let got = read_all(&path).expect("read");
        assert_eq!(got.messages.len(), 10);
        assert!(got.messages.iter().enumerate().all(|(i, m)| m.data == say(i as u64, i as u64, "before the flush")));
        assert!(got.truncated.is_some(), "the reader says it stopped early");
    }

    #[test]
    fn recover_rebuilds_a_whole_file_from_a_crashed_one() {
        let dir = tempfile::tempdir().expect("tmp");
        let (path, out) = (dir.path().join("crash.mcap"), dir.path().join("fixed.mcap"));
        let mut sink = McapSink::create(&path, SinkOptions { chunk_bytes: 200, ..Default::default() }).expect("create");
        for i in 0..30 {
            sink.write("hri/wam1/tts/say", 0, &say(i, 100 + i, "a sentence")).expect("write");
        }
        sink.write("hri/wam1/tts/say", 555, b"not an envelope").expect("write");
        sink.flush().expect("flush");
        sink.write("hri/wam1/tts/say", 0, &say(99, 99, "lost in the open chunk")).expect("write");
        std::mem::forget(sink);
        let before = read_all(&path).expect("read");
        assert!(before.truncated.is_some());
        assert!(mcap::Summary::read(&std::fs::read(&path).expect("bytes")).map_or(true, |s| s.is_none()), "no summary before");

        let r = recover(&path, &out, SinkOptions::default()).expect("recover");
        assert_eq!((r.messages, r.truncated.is_some()), (31, true));
        let after = read_all(&out).expect("read");
        assert_eq!((after.truncated, after.messages), (None, before.messages));
        let summary = mcap::Summary::read(&std::fs::read(&out).expect("bytes")).expect("summary").expect("has one");
        assert_eq!(summary.stats.expect("stats").message_count, 31);
        assert!(!dir.path().join(".fixed.mcap.partial").exists());

        assert!(matches!(recover(&out, &out, SinkOptions::default()), Err(RecordError::Options(_))), "not onto itself");
        std::fs::write(&path, b"garbage").expect("write");
        assert!(recover(&path, &dir.path().join("x.mcap"), SinkOptions::default()).is_err());
        assert!(!dir.path().join("x.mcap").exists(), "nothing written for a file that is not MCAP");
    }

    #[test]
    fn an_idle_chunk_is_flushed_after_the_interval() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("idle.mcap");
        let opts = SinkOptions { chunk_bytes: 1 << 30, flush_interval: Duration::from_millis(1), compress: false };
        let mut sink = McapSink::create(&path, opts).expect("create");
        sink.write("hri/wam1/tts/say", 0, &say(0, 0, "x")).expect("write");
        std::thread::sleep(Duration::from_millis(5));
        sink.flush_if_due().expect("flush");
        assert_eq!(sink.stats().chunks, 1);
        std::mem::forget(sink);
        assert_eq!(read_all(&path).expect("read").messages.len(), 1);
    }

    #[test]
    fn a_file_that_is_not_mcap_is_refused() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("x.mcap");
        std::fs::write(&path, b"hello").expect("write");
        assert!(matches!(RecordingReader::open(&path), Err(RecordError::Options(_))));
        assert!(matches!(RecordingReader::open(&dir.path().join("none")), Err(RecordError::Io { .. })));
    }
}
