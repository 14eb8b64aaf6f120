//! The world actor's render thread: takes render jobs from a small queue, ray-casts them and
//! publishes `CameraFrame`s, so the actor's mailbox never waits on a render. Periodic frames
//! keep only the newest job per camera (older ones are dropped and counted); frames for a
//! `ViewReached` event are queued (up to [`MAX_VIEW_JOBS`]) because the detector needs each.

use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Instant;

use hri_bus::Publisher;
use hri_protocol::envelope::now_ns;
use hri_protocol::{CameraFrame, CameraId};
use hri_sim::wire::to_camera_frame;
use hri_sim::{Camera, Renderer, SimWorld, World};
use tracing::{debug, warn};

/// Most view frames waiting; beyond it the oldest is dropped.
pub const MAX_VIEW_JOBS: usize = 64;

/// One frame to render.
pub(crate) struct Job {
    pub camera: CameraId,
    pub cam: Camera,
    pub world: World,
    /// Set for a `ViewReached` frame.
    pub view: bool,
}

#[derive(Default)]
struct Pending {
    views: VecDeque<Job>,
    kinect: Option<Job>,
    eye: Option<Job>,
    /// Alternates the periodic cameras so neither starves.
    kinect_next: bool,
    closed: bool,
}

type Shared = Arc<(Mutex<Pending>, Condvar)>;

fn lock(s: &Shared) -> MutexGuard<'_, Pending> {
    s.0.lock().unwrap_or_else(|p| p.into_inner())
}

/// Handle on the render thread; dropping it stops the thread after its current frame.
pub(crate) struct RenderQueue {
    shared: Shared,
    world: SimWorld,
    thread: Option<JoinHandle<()>>,
}

impl RenderQueue {
    /// Starts the render thread, publishing Kinect and eye-in-hand frames.
    pub fn spawn(
        renderer: Renderer,
        kinect: Arc<Publisher<CameraFrame>>,
        eye: Arc<Publisher<CameraFrame>>,
        world: SimWorld,
    ) -> std::io::Result<Self> {
        let shared: Shared = Arc::new((Mutex::new(Pending::default()), Condvar::new()));
        let s = shared.clone();
        let w = world.clone();
        let thread = std::thread::Builder::new()
            .name("sim-render".into())
            .spawn(move || render_loop(&s, &renderer, &kinect, &eye, &w))?;
        Ok(Self { shared, world, thread: Some(thread) })
    }

    /// Queues a job: a view frame joins the queue, a periodic frame replaces the waiting one
    /// of its camera.
    pub fn submit(&self, job: Job) {
        let dropped = {
            let mut p = lock(&self.shared);
            if job.view {
                let over = p.views.len() >= MAX_VIEW_JOBS;
                if over {
                    p.views.pop_front();
                    warn!("eye-in-hand view queue full; oldest view dropped");
                }
                p.views.push_back(job);
                over
            } else {
                let slot = match job.camera {
                    CameraId::Kinect => &mut p.kinect,
                    CameraId::EyeInHand => &mut p.eye,
                };
                slot.replace(job).is_some()
            }
        };
        if dropped {
            self.world.update_frames(|f| f.dropped += 1);
        }
        self.shared.1.notify_one();
    }

    /// Whether a periodic frame of `camera` is still waiting (the caller may skip building one).
    pub fn periodic_waiting(&self, camera: CameraId) -> bool {
        let p = lock(&self.shared);
        match camera {
            CameraId::Kinect => p.kinect.is_some(),
            CameraId::EyeInHand => p.eye.is_some(),
        }
    }
}

impl Drop for RenderQueue {
    fn drop(&mut self) {
        lock(&self.shared).closed = true;
        self.shared.1.notify_all();
        if let Some(t) = self.thread.take() {
            // The thread exits after at most one frame; do not block the async runtime on it.
            drop(t);
        }
    }
}

fn next_job(shared: &Shared) -> Option<Job> {
    let mut p = lock(shared);
    loop {
        if p.closed {
            return None;
        }
        if let Some(j) = p.views.pop_front() {
            return Some(j);
        }
        let kinect_first = p.kinect_next;
        let job = if kinect_first { p.kinect.take().or_else(|| p.eye.take()) } else { p.eye.take().or_else(|| p.kinect.take()) };
        if let Some(j) = job {
            p.kinect_next = j.camera != CameraId::Kinect;
            return Some(j);
        }
        p = shared.1.wait(p).unwrap_or_else(|e| e.into_inner());
    }
}

fn render_loop(
    shared: &Shared,
    renderer: &Renderer,
    kinect: &Publisher<CameraFrame>,
    eye: &Publisher<CameraFrame>,
    world: &SimWorld,
) {
    let mut ids = [0u64; 2];
    while let Some(job) = next_job(shared) {
        let stamp = now_ns();
        let t0 = Instant::now();
        let frame = renderer.render(&job.world, &job.cam);
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        let slot = usize::from(job.camera == CameraId::EyeInHand);
        let id = ids[slot];
        ids[slot] += 1;
        let msg = to_camera_frame(job.camera, id, stamp, &job.cam, &frame.image);
        let publisher = if slot == 0 { kinect } else { eye };
        let ok = match publisher.publish_blocking(&msg) {
            Ok(()) => true,
            Err(e) => {
                warn!(camera = job.camera.as_str(), error = %e, "frame not published");
                false
            }
        };
        debug!(camera = job.camera.as_str(), frame_id = id, view = job.view, render_ms = ms, "frame");
        world.update_frames(|f| {
            if !ok {
                f.publish_errors += 1;
            }
            match job.camera {
                CameraId::Kinect => f.kinect_frames += 1,
                CameraId::EyeInHand => {
                    f.eye_frames += 1;
                    if job.view {
                        f.view_frames += 1;
                    }
                }
            }
            f.render_ms_total += ms;
            f.render_ms_last = ms;
        });
    }
}
