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
use hri_protocol::{CameraFrame, CameraId, Intrinsics as BusIntrinsics};
use tracing::{debug, warn};

use crate::camera::Camera;
use crate::render::{Renderer, RgbdImage};
use crate::sim_world::SimWorld;
use crate::world::World;

/// Most view frames waiting; beyond it the oldest is dropped.
pub const MAX_VIEW_JOBS: usize = 64;

/// The protocol's intrinsics for a simulator camera (same pixel-centre convention).
pub fn bus_intrinsics(k: &crate::camera::Intrinsics) -> BusIntrinsics {
    BusIntrinsics { width: k.width, height: k.height, fx: k.fx, fy: k.fy, cx: k.cx, cy: k.cy }
}

/// A rendered image as a bus frame: RGB u8, depth in mm, intrinsics, camera-to-world pose.
pub fn to_camera_frame(camera: CameraId, frame_id: u64, stamp_ns: u64, cam: &Camera, image: &RgbdImage) -> CameraFrame {
    CameraFrame {
        camera,
        frame_id,
        stamp_ns,
        intrinsics: bus_intrinsics(&cam.intrinsics),
        pose: cam.pose,
        rgb: image.rgb.clone(),
        depth_mm: image.depth_mm(),
    }
}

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Intrinsics;
    use hri_protocol::Validate;

    #[test]
    fn frame_conversion_is_valid_and_keeps_depth() {
        let world = crate::scene::SceneSpec::default().build(None).expect("scene").world;
        let cam = Camera::fixed(Intrinsics::square(48));
        let img = Renderer::default().render(&world, &cam).image;
        let f = to_camera_frame(CameraId::Kinect, 3, 5, &cam, &img);
        f.validate().expect("valid frame");
        assert_eq!(f.rgb.len(), 48 * 48 * 3);
        assert_eq!(f.depth_mm.len(), 48 * 48);
        let mid = (24 * 48 + 24) as usize;
        assert_eq!(f.depth_mm[mid], (img.depth[mid] * 1000.0).round() as u16);
        assert!(f.depth_mm[mid] > 500 && f.depth_mm[mid] < 3000, "{}", f.depth_mm[mid]);
        assert_eq!(f.pose, cam.pose);
    }
}
