//! The recorder: a Zenoh subscriber on a key expression whose callback hands each sample's
//! bytes to a writer thread through a queue bounded in bytes (a full queue drops and counts,
//! it never blocks Zenoh), and the thread writing them to an [`McapSink`].

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Duration;

use hri_protocol::envelope::now_ns;
use zenoh::sample::Sample;

use crate::file::{McapSink, SinkOptions, SinkStats};
use crate::RecordError;

/// What to record and how much memory the queue may hold.
#[derive(Debug, Clone, PartialEq)]
pub struct RecorderOptions {
    /// Zenoh key expression, e.g. `hri/wam1/**`.
    pub key_expr: String,
    /// Most message bytes waiting for the writer; beyond it samples are dropped and counted.
    pub queue_bytes: u64,
    pub sink: SinkOptions,
}

impl RecorderOptions {
    pub fn new(key_expr: impl Into<String>) -> Self {
        RecorderOptions { key_expr: key_expr.into(), queue_bytes: 256 << 20, sink: SinkOptions::default() }
    }
}

/// Counters of a running or finished recording.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RecordStats {
    /// Samples the subscriber saw.
    pub received: u64,
    /// Samples dropped because the queue was full.
    pub dropped: u64,
    /// What the sink wrote (final after [`Recorder::stop`]).
    pub sink: SinkStats,
}

#[derive(Default)]
struct Shared {
    received: AtomicU64,
    dropped: AtomicU64,
    queued_bytes: AtomicU64,
    written: AtomicU64,
    written_bytes: AtomicU64,
    chunks: AtomicU64,
}

struct Queued {
    key: String,
    recv_ns: u64,
    data: Vec<u8>,
}

/// A recording in progress; [`Recorder::stop`] finishes the file.
pub struct Recorder {
    subscriber: Option<zenoh::pubsub::Subscriber<()>>,
    tx: Option<mpsc::Sender<Queued>>,
    writer: Option<std::thread::JoinHandle<Result<SinkStats, RecordError>>>,
    shared: Arc<Shared>,
    path: PathBuf,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder").field("path", &self.path).finish_non_exhaustive()
    }
}

impl Recorder {
    /// Creates `path` and starts recording every sample on `opts.key_expr`.
    pub async fn start(session: &zenoh::Session, path: &Path, opts: RecorderOptions) -> Result<Recorder, RecordError> {
        let key_expr = zenoh::key_expr::KeyExpr::try_from(opts.key_expr.clone())
            .map_err(|e| RecordError::KeyExpr { expr: opts.key_expr.clone(), reason: e.to_string() })?;
        let sink = McapSink::create(path, opts.sink.clone())?;
        let shared = Arc::new(Shared::default());
        let (tx, rx) = mpsc::channel::<Queued>();
        let writer = {
            let shared = shared.clone();
            let interval = opts.sink.flush_interval;
            std::thread::Builder::new()
                .name("hri-record-writer".into())
                .spawn(move || write_loop(sink, rx, &shared, interval))
                .map_err(|e| RecordError::io(path, e))?
        };
        let cb_tx = tx.clone();
        let cb_shared = shared.clone();
        let budget = opts.queue_bytes;
        let subscriber = session
            .declare_subscriber(key_expr)
            .callback(move |s: Sample| {
                cb_shared.received.fetch_add(1, Ordering::Relaxed);
                let len = s.payload().len() as u64;
                if cb_shared.queued_bytes.load(Ordering::Relaxed) + len > budget {
                    cb_shared.dropped.fetch_add(1, Ordering::Relaxed);
                    return;
                }
                cb_shared.queued_bytes.fetch_add(len, Ordering::Relaxed);
                let sample = Queued { key: s.key_expr().as_str().to_owned(), recv_ns: now_ns(), data: s.payload().to_bytes().into_owned() };
                if cb_tx.send(sample).is_err() {
                    cb_shared.dropped.fetch_add(1, Ordering::Relaxed);
                }
            })
            .await
            .map_err(RecordError::zenoh)?;
        Ok(Recorder { subscriber: Some(subscriber), tx: Some(tx), writer: Some(writer), shared, path: path.to_path_buf() })
    }

    /// Counters so far (the sink's are those of the chunks written until now).
    pub fn stats(&self) -> RecordStats {
        let s = &self.shared;
        RecordStats {
            received: s.received.load(Ordering::Relaxed),
            dropped: s.dropped.load(Ordering::Relaxed),
            sink: SinkStats {
                messages: s.written.load(Ordering::Relaxed),
                bytes: s.written_bytes.load(Ordering::Relaxed),
                chunks: s.chunks.load(Ordering::Relaxed),
                unstamped: 0,
            },
        }
    }

    /// Stops the subscription, writes what is queued, and finishes the file.
    pub async fn stop(mut self) -> Result<RecordStats, RecordError> {
        if let Some(sub) = self.subscriber.take() {
            sub.undeclare().await.map_err(RecordError::zenoh)?;
        }
        self.tx.take();
        let writer = self.writer.take().ok_or_else(|| RecordError::Writer("already stopped".into()))?;
        let sink = tokio::task::spawn_blocking(move || writer.join())
            .await
            .map_err(|e| RecordError::Writer(e.to_string()))?
            .map_err(|_| RecordError::Writer("the writer thread panicked".into()))??;
        Ok(RecordStats { sink, ..self.stats() })
    }
}

fn write_loop(mut sink: McapSink<std::io::BufWriter<std::fs::File>>, rx: mpsc::Receiver<Queued>, shared: &Shared, interval: Duration) -> Result<SinkStats, RecordError> {
    let tick = interval.min(Duration::from_millis(200));
    loop {
        match rx.recv_timeout(tick) {
            Ok(s) => {
                shared.queued_bytes.fetch_sub(s.data.len() as u64, Ordering::Relaxed);
                sink.write(&s.key, s.recv_ns, &s.data)?;
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        sink.flush_if_due()?;
        let st = sink.stats();
        shared.written.store(st.messages, Ordering::Relaxed);
        shared.written_bytes.store(st.bytes, Ordering::Relaxed);
        shared.chunks.store(st.chunks, Ordering::Relaxed);
    }
    sink.finish()
}
