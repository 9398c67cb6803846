//! A Zenoh router in this process.

use super::{
    config::{endpoints, open_err, router_config},
    init_logging,
};
use crate::transport::TransportError;
use zenoh::Wait;

/// A Zenoh router running in this process (the hub of a loopback array, or a host's router);
/// closed on drop.
pub struct Router {
    session: zenoh::Session,
    /// The endpoints it listens on.
    pub listen: Vec<String>,
}

impl Router {
    /// Opens a router with `config`.
    pub fn open(config: zenoh::Config) -> Result<Self, TransportError> {
        init_logging();
        let listen = endpoints(&config, "listen/endpoints");
        let session = zenoh::open(config).wait().map_err(|e| open_err(format!("zenoh router on {listen:?}"), e))?;
        Ok(Self { session, listen })
    }

    /// The hub of an array on this host: a router on `listen`, or on a free loopback port.
    pub fn loopback_hub(listen: &[String]) -> Result<Self, TransportError> {
        if !listen.is_empty() {
            return Self::open(router_config(None, listen, &[], &[])?);
        }
        // Held until the router has bound the port.
        let port = crate::transport::ports::reserve_loopback_port()?;
        Self::open(router_config(None, &[format!("tcp/127.0.0.1:{}", port.base)], &[], &[])?)
    }
}

impl Drop for Router {
    fn drop(&mut self) {
        let _ = self.session.close().wait();
    }
}
