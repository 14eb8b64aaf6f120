//! The hri bus: a Zenoh session, typed publishers, subscriptions that deliver decoded and
//! validated messages into ractor actors, typed queries, liveliness tokens, per-key error
//! counters, the process supervisor, and `MockPeer` for testing one actor alone.

pub mod acl;
mod bus;
pub mod config;
mod counters;
mod error;
pub mod mock;
pub mod supervisor;

pub use bus::{Bus, Node, Publisher, StatusTask, Subscription};
pub use counters::KeyStats;
pub use error::BusError;
pub use mock::MockPeer;
