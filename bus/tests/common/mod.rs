//! Shared fixture: an actor-side session listening on a free loopback port and a MockPeer
//! with its own session connected to it, so every message crosses a real Zenoh link.

#![allow(dead_code)]

use hri_bus::{config, Bus, MockPeer};
use hri_protocol::RobotId;

pub async fn actor_side_and_mock(robot: &str) -> (Bus, MockPeer) {
    let robot = RobotId::new(robot).expect("robot id");
    let port = config::free_tcp_port().expect("free port");
    let bus = Bus::open(config::loopback_peer(Some(port), &[]).expect("config"), robot.clone()).await.expect("actor session");
    let mock = MockPeer::connect_loopback(port, robot).await.expect("mock session");
    (bus, mock)
}
