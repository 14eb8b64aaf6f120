//! Zenoh configurations: files from `deploy/zenoh/`, and the loopback peer used by tests and
//! the single-process demo.

use std::path::Path;

use zenoh::Config;

use crate::BusError;

/// `deploy/zenoh/peer-loopback.json5`: peer mode, multicast scouting off, bounded messages.
pub const PEER_LOOPBACK: &str = include_str!("../../../deploy/zenoh/peer-loopback.json5");

/// Loads a json5 Zenoh config file, naming the file in the error.
pub fn from_file(path: &Path) -> Result<Config, BusError> {
    Config::from_file(path).map_err(|e| BusError::Config { path: path.display().to_string(), reason: e.to_string() })
}

/// A loopback peer that listens on `listen` (if any) and connects to `connect`.
pub fn loopback_peer(listen: Option<u16>, connect: &[u16]) -> Result<Config, BusError> {
    let bad = |e: zenoh::Error| BusError::Config { path: "peer-loopback.json5".into(), reason: e.to_string() };
    let mut c = Config::from_json5(PEER_LOOPBACK).map_err(bad)?;
    let listen: Vec<String> = listen.map(|p| format!("\"tcp/127.0.0.1:{p}\"")).into_iter().collect();
    c.insert_json5("listen/endpoints", &format!("[{}]", listen.join(","))).map_err(bad)?;
    let connect: Vec<String> = connect.iter().map(|p| format!("\"tcp/127.0.0.1:{p}\"")).collect();
    c.insert_json5("connect/endpoints", &format!("[{}]", connect.join(","))).map_err(bad)?;
    Ok(c)
}

/// A currently free TCP port on 127.0.0.1 (the OS picks it; another process could take it
/// before Zenoh binds, which is unlikely on a test machine).
pub fn free_tcp_port() -> Result<u16, BusError> {
    let l = std::net::TcpListener::bind("127.0.0.1:0").map_err(|e| BusError::Zenoh(format!("no free port: {e}")))?;
    l.local_addr().map(|a| a.port()).map_err(|e| BusError::Zenoh(format!("no free port: {e}")))
}
