//! Runs the world actor on a loopback Zenoh link for a few seconds and reports the frame rate
//! a subscriber receives and the render time per frame.
//!
//! `cargo run -p hri-sim-actors --example world_stream -- [seconds] [kinect_hz] [size]`
//! (defaults: 10 s, the default config's 3 Hz, 400 px).

use std::time::{Duration, Instant};

use hri_bus::supervisor::{RestartPolicy, SupervisorHandle};
use hri_bus::{config, Bus, MockPeer};
use hri_protocol::{keys, CameraId, RobotId};
use hri_sim::{SceneSpec, SimWorld};
use hri_sim_actors::{world_child_spec, WorldActorConfig};

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let secs: f64 = args.first().map(|s| s.parse()).transpose()?.unwrap_or(10.0);
    let mut cfg = WorldActorConfig::default();
    if let Some(hz) = args.get(1) {
        cfg.kinect.rate_hz = hz.parse()?;
    }
    if let Some(size) = args.get(2) {
        let s: u32 = size.parse()?;
        cfg.kinect.width = s;
        cfg.kinect.height = s;
        cfg.eye_in_hand.width = s;
        cfg.eye_in_hand.height = s;
    }
    let robot = RobotId::new("stream")?;
    let port = config::free_tcp_port()?;
    let bus = Bus::open(config::loopback_peer(Some(port), &[])?, robot.clone()).await?;
    let mock = MockPeer::connect_loopback(port, robot.clone()).await?;
    let world = SimWorld::from_scene(&SceneSpec::default(), None)?;
    let mut kinect = mock.expect(&keys::camera_frame(&robot, CameraId::Kinect)).await?;
    let sup = SupervisorHandle::start(vec![world_child_spec(bus.clone(), cfg.clone(), world.clone())?], RestartPolicy::default(), Some(bus)).await?;
    kinect.next(Duration::from_secs(10)).await?;
    // One arm state, so the eye-in-hand camera has a pose for its periodic frames.
    let c = world.center_of("multimeter").ok_or("no multimeter")?;
    let cam = hri_sim::helix_views(&c, 0.25, 0.05, 1.0, 2)[0];
    let state = hri_protocol::ArmState {
        stamp_ns: 1,
        joints: [0.0; 7],
        velocities: [0.0; 7],
        tool_pose: cam,
        camera_pose: cam,
        motion_id: None,
        status: hri_protocol::ArmStatus::Idle,
        overruns: 0,
    };
    mock.publish(&keys::arm_state(&robot), &state).await?;
    let start_stats = world.truth().frames;
    let t0 = Instant::now();
    let mut received = 0u64;
    let mut latency_ms = Vec::new();
    while t0.elapsed().as_secs_f64() < secs {
        if let Ok(env) = kinect.next(Duration::from_millis(500)).await {
            received += 1;
            let now = hri_protocol::envelope::now_ns();
            latency_ms.push(now.saturating_sub(env.body.stamp_ns) as f64 / 1e6);
        }
    }
    let el = t0.elapsed().as_secs_f64();
    let s = world.truth().frames;
    latency_ms.sort_by(f64::total_cmp);
    let med = latency_ms.get(latency_ms.len() / 2).copied().unwrap_or(f64::NAN);
    let rendered = (s.kinect_frames + s.eye_frames) - (start_stats.kinect_frames + start_stats.eye_frames);
    let render_ms = (s.render_ms_total - start_stats.render_ms_total) / rendered.max(1) as f64;
    println!(
        "kinect {}x{} asked {:.1} Hz: received {:.2} Hz over {el:.1} s; eye-in-hand {:.2} Hz; render {render_ms:.1} ms/frame (wall); \
         capture-to-receipt median {med:.1} ms; periodic frames dropped {}",
        cfg.kinect.width,
        cfg.kinect.height,
        cfg.kinect.rate_hz,
        received as f64 / el,
        (s.eye_frames - start_stats.eye_frames) as f64 / el,
        s.dropped - start_stats.dropped,
    );
    sup.shutdown().await;
    Ok(())
}
