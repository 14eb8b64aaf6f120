//! An actor's liveliness token is seen by another session and disappears when dropped.

use crate::common;

use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn token_is_seen_and_withdrawn() {
    let (bus, mock) = common::actor_side_and_mock("alive").await;
    let node = bus.node("gesture").expect("node");
    let token = node.alive().await.expect("token");
    let seen = wait_for(&mock, |a| a.iter().any(|n| n == "gesture")).await;
    assert!(seen, "token not seen by the peer");
    drop(token);
    let gone = wait_for(&mock, |a| !a.iter().any(|n| n == "gesture")).await;
    assert!(gone, "token still seen after drop");
}

async fn wait_for(mock: &hri_bus::MockPeer, cond: impl Fn(&[String]) -> bool) -> bool {
    for _ in 0..100 {
        let actors = mock.node().bus().live_actors().await.expect("liveliness get");
        if cond(&actors) {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    false
}
