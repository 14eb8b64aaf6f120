//! The inference thread: owns the [`Engine`], runs the network off the async runtime on the
//! latest frame only (a newer frame replaces one still waiting, counted as a drop), and
//! applies head updates in arrival order between frames.

use std::collections::VecDeque;
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use hri_protocol::{CameraFrame, Detections, ModelUpdate};
use serde::{Deserialize, Serialize};
use tracing::info_span;

use crate::engine::{Engine, UpdateOutcome};
use crate::error::DetectorError;

/// What the inference thread reports.
#[derive(Debug)]
pub enum WorkerEvent {
    /// Detections of one frame, with the time from hand-over to the result.
    Detections { detections: Detections, waited: Duration, inference: Duration },
    /// The result of one head update.
    Update(UpdateOutcome),
    /// A frame that could not be processed.
    FrameError { frame_id: u64, error: String },
    /// The thread stopped on a panic; the actor must restart.
    Died(String),
}

/// Counters of the detector actor (frames, drops, head updates, collections).
#[derive(Debug, Default)]
pub struct Stats {
    pub frames_received: AtomicU64,
    pub frames_dropped: AtomicU64,
    pub frames_processed: AtomicU64,
    pub frame_errors: AtomicU64,
    pub updates_applied: AtomicU64,
    pub updates_stale: AtomicU64,
    pub updates_rejected: AtomicU64,
    /// Updates not from this installation's learner (unsigned, forged, implausible).
    pub updates_refused: AtomicU64,
    pub collections_sent: AtomicU64,
    pub collections_failed: AtomicU64,
    pub crops_kept: AtomicU64,
    /// Helix views whose tracked box lay too far from the collection's target (no crop).
    pub crops_rejected: AtomicU64,
    /// Detections dropped because they lay at the grasp centre while the hand held an object.
    pub held_dropped: AtomicU64,
    /// Time spent in the network and centroids, microseconds, over all processed frames.
    pub inference_us: AtomicU64,
}

/// A copy of [`Stats`] at one moment.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct StatsSnapshot {
    pub frames_received: u64,
    pub frames_dropped: u64,
    pub frames_processed: u64,
    pub frame_errors: u64,
    pub updates_applied: u64,
    pub updates_stale: u64,
    pub updates_rejected: u64,
    pub updates_refused: u64,
    pub collections_sent: u64,
    pub collections_failed: u64,
    pub crops_kept: u64,
    pub crops_rejected: u64,
    pub held_dropped: u64,
    pub inference_us: u64,
    /// Head version serving now.
    pub model_version: u64,
}

impl Stats {
    pub fn bump(c: &AtomicU64) {
        c.fetch_add(1, Ordering::Relaxed);
    }

    pub fn snapshot(&self, model_version: u64) -> StatsSnapshot {
        let g = |c: &AtomicU64| c.load(Ordering::Relaxed);
        StatsSnapshot {
            frames_received: g(&self.frames_received),
            frames_dropped: g(&self.frames_dropped),
            frames_processed: g(&self.frames_processed),
            frame_errors: g(&self.frame_errors),
            updates_applied: g(&self.updates_applied),
            updates_stale: g(&self.updates_stale),
            updates_rejected: g(&self.updates_rejected),
            updates_refused: g(&self.updates_refused),
            collections_sent: g(&self.collections_sent),
            collections_failed: g(&self.collections_failed),
            crops_kept: g(&self.crops_kept),
            crops_rejected: g(&self.crops_rejected),
            held_dropped: g(&self.held_dropped),
            inference_us: g(&self.inference_us),
            model_version,
        }
    }
}

#[derive(Default)]
struct Inbox {
    frame: Option<(CameraFrame, Instant)>,
    updates: VecDeque<ModelUpdate>,
    stop: bool,
}

struct Shared {
    inbox: Mutex<Inbox>,
    ready: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Inbox> {
        self.inbox.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// Handle on the inference thread; stops and joins it when dropped.
pub struct Worker {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for Worker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Worker").finish_non_exhaustive()
    }
}

impl Worker {
    /// Starts the thread with `engine`; every result goes to `sink` (called on that thread).
    pub fn spawn<F>(engine: Engine, threads: usize, sink: F) -> Result<Self, DetectorError>
    where
        F: Fn(WorkerEvent) + Send + 'static,
    {
        let shared = Arc::new(Shared { inbox: Mutex::new(Inbox::default()), ready: Condvar::new() });
        let s = shared.clone();
        let thread = std::thread::Builder::new()
            .name("detector-infer".into())
            .spawn(move || {
                hri_models::detector::init_threads(threads);
                let mut engine = engine;
                let run = std::panic::catch_unwind(AssertUnwindSafe(|| run(&s, &mut engine, &sink)));
                if let Err(p) = run {
                    let why = p
                        .downcast_ref::<&str>()
                        .map(|s| (*s).to_owned())
                        .or_else(|| p.downcast_ref::<String>().cloned())
                        .unwrap_or_else(|| "unknown panic".into());
                    sink(WorkerEvent::Died(why));
                }
            })
            .map_err(|e| DetectorError::Worker(format!("cannot start: {e}")))?;
        Ok(Self { shared, thread: Some(thread) })
    }

    /// Hands over a frame; returns `true` when it replaced one the thread had not started on.
    pub fn submit_frame(&self, frame: CameraFrame) -> bool {
        let replaced = self.shared.lock().frame.replace((frame, Instant::now())).is_some();
        self.shared.ready.notify_one();
        replaced
    }

    /// Queues a head update, applied before the next frame.
    pub fn submit_update(&self, update: ModelUpdate) {
        self.shared.lock().updates.push_back(update);
        self.shared.ready.notify_one();
    }

    /// Stops the thread after the frame in progress and waits for it.
    pub fn stop(&mut self) {
        self.shared.lock().stop = true;
        self.shared.ready.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.stop();
    }
}

fn run<F: Fn(WorkerEvent)>(shared: &Shared, engine: &mut Engine, sink: &F) {
    loop {
        let (updates, frame) = {
            let mut inbox = shared.lock();
            while !inbox.stop && inbox.frame.is_none() && inbox.updates.is_empty() {
                inbox = shared.ready.wait(inbox).unwrap_or_else(|p| p.into_inner());
            }
            if inbox.stop {
                return;
            }
            (std::mem::take(&mut inbox.updates), inbox.frame.take())
        };
        for u in updates {
            let _span = info_span!("model_update", version = u.version).entered();
            let outcome = engine.apply_update(&u);
            if matches!(outcome, UpdateOutcome::Applied { .. }) {
                if let Err(e) = engine.keep_head(&u) {
                    tracing::warn!(error = %e, "applied head not kept for the next start");
                }
            }
            sink(WorkerEvent::Update(outcome));
        }
        if let Some((frame, handed)) = frame {
            let frame_id = frame.frame_id;
            let _span = info_span!("detect", frame_id).entered();
            let started = Instant::now();
            match engine.detect(frame) {
                Ok(detections) => sink(WorkerEvent::Detections { detections, waited: started - handed, inference: started.elapsed() }),
                Err(e) => sink(WorkerEvent::FrameError { frame_id, error: e.to_string() }),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::mpsc;

    use hri_models::DetectorNet;
    use hri_protocol::{CameraId, ClassInfo, HeadWeights, Intrinsics};
    use nalgebra::Isometry3;
    use tch::Device;

    use super::*;
    use crate::config::DetectorConfig;
    use crate::fixtures;

    const WAIT: Duration = Duration::from_secs(10);

    fn engine() -> Engine {
        tch::manual_seed(1);
        let net = DetectorNet::new(&fixtures::tiny_config(), 2, Device::Cpu).expect("net");
        Engine::from_net(net, fixtures::classes(2), &DetectorConfig { score_threshold: 0.0, ..DetectorConfig::default() }).expect("engine")
    }

    fn frame(id: u64) -> CameraFrame {
        let k = Intrinsics { width: 32, height: 24, fx: 30.0, fy: 30.0, cx: 16.0, cy: 12.0 };
        let rgb = (0..32 * 24 * 3).map(|i| (i * 7 % 251) as u8).collect();
        CameraFrame { camera: CameraId::Kinect, frame_id: id, stamp_ns: id, intrinsics: k, pose: Isometry3::identity(), rgb, depth_mm: Vec::new() }
    }

    #[test]
    fn a_newer_frame_replaces_the_waiting_one() {
        let (tx, rx) = mpsc::channel();
        let (gate_tx, gate_rx) = mpsc::channel::<()>();
        let gate = Mutex::new(gate_rx);
        let mut worker = Worker::spawn(engine(), 1, move |ev| {
            if let WorkerEvent::Detections { detections, .. } = ev {
                let _ = tx.send(detections.frame_id);
                let _ = gate.lock().map(|g| g.recv());
            }
        })
        .expect("worker");
        assert!(!worker.submit_frame(frame(1)));
        assert_eq!(rx.recv_timeout(WAIT).ok(), Some(1));
        // The thread is held in the sink after frame 1: frame 2 waits and frame 3 replaces it.
        assert!(!worker.submit_frame(frame(2)));
        assert!(worker.submit_frame(frame(3)));
        gate_tx.send(()).expect("release");
        assert_eq!(rx.recv_timeout(WAIT).ok(), Some(3));
        drop(gate_tx);
        assert!(rx.recv_timeout(Duration::from_millis(200)).is_err(), "frame 2 must never run");
        worker.stop();
    }

    #[test]
    fn updates_queued_before_a_frame_apply_before_it_in_order() {
        let (tx, rx) = mpsc::channel();
        let worker = Worker::spawn(engine(), 1, move |ev| {
            let _ = tx.send(ev);
        })
        .expect("worker");
        let head = |v: u64, cols: u32| ModelUpdate {
            version: v,
            classes: ["background", "cup", "pliers"].iter().enumerate().map(|(i, n)| ClassInfo { id: i as u32, name: (*n).into() }).collect(),
            head: HeadWeights { rows: 3, cols, weight: vec![0.0; 3 * cols as usize], bias: vec![0.0, 0.0, 9.0] },
            trunk: String::new(),
            epoch: 0,
            signature: Vec::new(),
        };
        worker.submit_update(head(2, 32));
        worker.submit_update(head(3, 31));
        worker.submit_update(head(1, 32));
        worker.submit_frame(frame(5));
        let mut seen = Vec::new();
        while let Ok(ev) = rx.recv_timeout(WAIT) {
            let done = matches!(ev, WorkerEvent::Detections { .. });
            seen.push(ev);
            if done {
                break;
            }
        }
        assert!(matches!(seen[0], WorkerEvent::Update(UpdateOutcome::Applied { from: 0, to: 2, classes: 2 })), "{seen:?}");
        assert!(matches!(&seen[1], WorkerEvent::Update(UpdateOutcome::Rejected { version: 3, reason }) if reason.contains("31 columns")));
        assert!(matches!(seen[2], WorkerEvent::Update(UpdateOutcome::Stale { current: 2, got: 1 })));
        let WorkerEvent::Detections { detections, .. } = &seen[3] else { panic!("{seen:?}") };
        assert_eq!(detections.model_version, 2);
        assert!(!detections.detections.is_empty());
        assert!(detections.detections.iter().all(|d| d.label == "pliers" && d.label_id == 2));
    }
}
