//! Zenoh configurations: files from `deploy/zenoh/`, and the loopback peer used by tests and
//! the single-process demo.

use std::path::Path;

use zenoh::Config;

use crate::BusError;

/// `bus/zenoh/peer-loopback.json5`: peer mode, multicast scouting off, bounded messages.
pub const PEER_LOOPBACK: &str = include_str!("../zenoh/peer-loopback.json5");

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

/// The first endpoint `cfg` listens on that another host can reach while nothing guards it:
/// a non-loopback endpoint, unless access control is on and every link is mutual TLS.
/// `None`: only loopback, or guarded.
pub fn unguarded_listen_endpoint(cfg: &Config) -> Option<String> {
    let json = |key: &str| cfg.get_json(key).ok().and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok());
    let mode = json("mode").and_then(|v| v.as_str().map(str::to_owned)).unwrap_or_else(|| "peer".into());
    let mut listen = json("listen/endpoints").unwrap_or_default();
    // Zenoh's defaults are per mode ({router: [...], peer: [...]}; a client listens on none).
    if listen.is_object() {
        listen = listen.get(&mode).cloned().unwrap_or_default();
    }
    let mut endpoints = Vec::new();
    collect_strings(&listen, &mut endpoints);
    let acl = json("access_control/enabled").and_then(|v| v.as_bool()).unwrap_or(false);
    let mtls = json("transport/link/tls/enable_mtls").and_then(|v| v.as_bool()).unwrap_or(false);
    endpoints.into_iter().find(|e| {
        let (proto, rest) = e.split_once('/').unwrap_or(("", e.as_str()));
        let host = rest.rsplit_once(':').map_or(rest, |(h, _)| h).trim_start_matches('[').trim_end_matches(']');
        let local = proto.starts_with("unixsock") || host == "localhost" || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback());
        let guarded = acl && mtls && proto == "tls";
        !local && !guarded
    })
}

/// Every string inside `v` (endpoint lists may be per-mode maps).
fn collect_strings(v: &serde_json::Value, out: &mut Vec<String>) {
    match v {
        serde_json::Value::String(s) => out.push(s.clone()),
        serde_json::Value::Array(a) => a.iter().for_each(|x| collect_strings(x, out)),
        serde_json::Value::Object(m) => m.values().for_each(|x| collect_strings(x, out)),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(json5: &str) -> Config {
        Config::from_json5(json5).expect("config")
    }

    #[test]
    fn a_plain_listener_beyond_loopback_is_unguarded_and_loopback_or_mtls_with_acl_is_not() {
        let plain = cfg(r#"{ mode: "router", listen: { endpoints: ["tcp/0.0.0.0:7447"] } }"#);
        assert_eq!(unguarded_listen_endpoint(&plain).as_deref(), Some("tcp/0.0.0.0:7447"));
        let lo = cfg(r#"{ mode: "router", listen: { endpoints: ["tcp/127.0.0.1:7447", "tcp/[::1]:7448"] } }"#);
        assert_eq!(unguarded_listen_endpoint(&lo), None);
        assert_eq!(unguarded_listen_endpoint(&cfg(r#"{ mode: "client" }"#)), None);
        let shipped = from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/zenoh/router.json5")).expect("router.json5");
        assert!(unguarded_listen_endpoint(&shipped).is_some(), "the plain router is unguarded");
        let tls = from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/zenoh/router-tls.json5")).expect("router-tls.json5");
        assert_eq!(unguarded_listen_endpoint(&tls), None, "mutual TLS with access control");
    }
}
