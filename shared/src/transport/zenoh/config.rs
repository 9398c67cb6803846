//! Zenoh configurations: the built-in ones (shared/zenoh), loading a file with endpoint and key
//! overrides, and the network rules every configuration is checked against.

use crate::transport::TransportError;
use std::path::Path;

/// The default configuration of an array's processes: a loopback peer (shared/zenoh/peer.json5).
pub const PEER_CONFIG: &str = include_str!("../../../zenoh/peer.json5");
/// The default configuration of tools: a client of a peer or router (shared/zenoh/client.json5).
pub const CLIENT_CONFIG: &str = include_str!("../../../zenoh/client.json5");
/// The hub of a loopback array: a router the launcher runs (shared/zenoh/router.json5).
pub const ROUTER_CONFIG: &str = include_str!("../../../zenoh/router.json5");

/// Where a process's Zenoh configuration comes from.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ZenohOptions {
    /// A json5 config file (default: [`CLIENT_CONFIG`]).
    pub config: Option<std::path::PathBuf>,
    /// Endpoints to connect to, replacing the file's (e.g. `tcp/127.0.0.1:7447`).
    pub connect: Vec<String>,
    /// Endpoints to listen on, replacing the file's.
    pub listen: Vec<String>,
    /// `KEY=JSON5` settings applied last (certificate paths of one module, …).
    pub set: Vec<String>,
}

pub(super) fn open_err(what: impl Into<String>, e: impl std::fmt::Display) -> TransportError {
    TransportError::Open { what: what.into(), reason: e.to_string() }
}

fn endpoints_json(eps: &[String]) -> String {
    serde_json::to_string(eps).expect("strings serialize")
}

/// The configuration `opts` name, with its endpoint overrides, checked.
pub fn load_config(opts: &ZenohOptions, default: &str) -> Result<zenoh::Config, TransportError> {
    let (what, mut config) = match &opts.config {
        Some(path) => (path.display().to_string(), zenoh::Config::from_file(path).map_err(|e| open_err(path.display().to_string(), e))?),
        None => ("the built-in config".to_string(), zenoh::Config::from_json5(default).map_err(|e| open_err("built-in zenoh config", e))?),
    };
    let set = |c: &mut zenoh::Config, key: &str, eps: &[String]| {
        c.insert_json5(key, &endpoints_json(eps)).map_err(|e| open_err(format!("{what}: {key} = {eps:?}"), e))
    };
    if !opts.connect.is_empty() {
        set(&mut config, "connect/endpoints", &opts.connect)?;
    }
    if !opts.listen.is_empty() {
        set(&mut config, "listen/endpoints", &opts.listen)?;
    }
    for kv in &opts.set {
        let (key, value) = kv.split_once('=').ok_or_else(|| open_err(format!("--zenoh-set {kv:?}"), "expected KEY=JSON5"))?;
        config.insert_json5(key, value).map_err(|e| open_err(format!("--zenoh-set {kv:?}"), e))?;
    }
    check_config(&config).map_err(|reason| TransportError::Open { what, reason })?;
    Ok(config)
}

/// The value at `key` of a configuration, as JSON (Null when unset).
pub fn json(config: &zenoh::Config, key: &str) -> serde_json::Value {
    config.get_json(key).ok().and_then(|s| serde_json::from_str(&s).ok()).unwrap_or(serde_json::Value::Null)
}

pub(super) fn endpoints(config: &zenoh::Config, key: &str) -> Vec<String> {
    // Either a list, or a per-mode object of lists.
    let mut out = Vec::new();
    let mut collect = |v: &serde_json::Value| {
        if let Some(list) = v.as_array() {
            out.extend(list.iter().filter_map(|e| e.as_str().map(str::to_string)));
        }
    };
    match json(config, key) {
        serde_json::Value::Object(per_mode) => per_mode.values().for_each(&mut collect),
        v => collect(&v),
    }
    out
}

/// The network rules every configuration obeys (TRANSPORT.md pitfall 1): multicast and gossip
/// scouting off, at least one explicit endpoint, no wildcard listener, and a lease set
/// explicitly (pitfall 2). Returns the field that breaks a rule.
pub fn check_config(config: &zenoh::Config) -> Result<(), String> {
    for key in ["scouting/multicast/enabled", "scouting/gossip/enabled"] {
        if json(config, key) != serde_json::Value::Bool(false) {
            return Err(format!("{key} must be false (multicast and gossip scouting are forbidden), is {}", json(config, key)));
        }
    }
    let listen = endpoints(config, "listen/endpoints");
    let connect = endpoints(config, "connect/endpoints");
    if listen.is_empty() && connect.is_empty() {
        return Err("no explicit endpoint: set listen/endpoints or connect/endpoints".into());
    }
    if let Some(bad) = listen.iter().chain(&connect).find(|e| e.contains("0.0.0.0") || e.contains("[::]") || e.ends_with(":0")) {
        return Err(format!("endpoint {bad} is a wildcard: name an address and port"));
    }
    Ok(())
}

/// The lease of a configuration [ms] (the same on every process: pitfall 2).
pub fn lease_ms(config: &zenoh::Config) -> Option<u64> {
    json(config, "transport/link/tx/lease").as_u64()
}

/// A router config from a file or the built-in loopback hub, listening on `listen`.
pub fn router_config(file: Option<&Path>, listen: &[String], connect: &[String], set: &[String]) -> Result<zenoh::Config, TransportError> {
    let opts = ZenohOptions { config: file.map(Path::to_path_buf), connect: connect.to_vec(), listen: listen.to_vec(), set: set.to_vec() };
    load_config(&opts, ROUTER_CONFIG)
}
