//! Zenoh bus for hri actors.
