//! Either backend, chosen at run time (`--transport iceoryx2|zenoh`). The command-line flags
//! are derived only with the `cli` feature (the process binaries and `mrfa` enable it): the
//! library itself knows no command-line parser.

use super::{
    Listener, Notifier, Publisher, Subscriber, Transport, TransportError,
    ground::GROUND_CLIENT_CONFIG,
    iceoryx::{self, Iceoryx},
    zenoh::{CLIENT_CONFIG, PEER_CONFIG, Zenoh, ZenohOptions, load_config},
};
use crate::{
    channels::{Channel, Inbox},
    codec::Codec,
};
use std::{ffi::OsString, path::PathBuf, time::Duration};

/// Which backend, and how to reach the others (Zenoh).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct TransportArgs {
    /// Transport between the processes: iceoryx2 (shared memory, one host) or zenoh (network).
    #[cfg_attr(feature = "cli", arg(long, value_enum, default_value = "iceoryx2"))]
    pub transport: TransportKind,
    /// Zenoh: json5 config file (default, built in: shared/zenoh/peer.json5 for the processes of
    /// an array, shared/zenoh/client.json5 for tools).
    #[cfg_attr(feature = "cli", arg(long, value_name = "FILE"))]
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh: endpoint to connect to, replacing the config's (repeatable), e.g. tcp/127.0.0.1:7447.
    #[cfg_attr(feature = "cli", arg(long, value_name = "ENDPOINT"))]
    pub zenoh_connect: Vec<String>,
    /// Zenoh: endpoint to listen on, replacing the config's (repeatable).
    #[cfg_attr(feature = "cli", arg(long, value_name = "ENDPOINT"))]
    pub zenoh_listen: Vec<String>,
    /// Zenoh: set a config key (repeatable), e.g.
    /// 'transport/link/tls/connect_certificate="/etc/mrfa/tls/module-3.pem"'.
    #[cfg_attr(feature = "cli", arg(long, value_name = "KEY=JSON5"))]
    pub zenoh_set: Vec<String>,
    /// Zenoh tools: open with a ground station's config (Zenoh's default transport,
    /// shared/zenoh/ground/client.json5) instead of the array's; set by `--ground ENDPOINT`.
    #[cfg_attr(feature = "cli", arg(skip))]
    pub ground: bool,
}

/// A transport backend.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum TransportKind {
    /// Zero-copy shared memory on one host.
    #[default]
    Iceoryx2,
    /// Zenoh sessions (TCP/TLS), on one host or across hosts.
    Zenoh,
}

impl TransportKind {
    /// As written on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            TransportKind::Iceoryx2 => "iceoryx2",
            TransportKind::Zenoh => "zenoh",
        }
    }
}

impl TransportArgs {
    /// Zenoh options of these arguments.
    pub fn zenoh(&self) -> ZenohOptions {
        ZenohOptions {
            config: self.zenoh_config.clone(),
            connect: self.zenoh_connect.clone(),
            listen: self.zenoh_listen.clone(),
            set: self.zenoh_set.clone(),
        }
    }

    /// The same arguments for a child process.
    pub fn to_args(&self) -> Vec<OsString> {
        let mut out: Vec<OsString> = vec!["--transport".into(), self.transport.as_str().into()];
        if let Some(c) = &self.zenoh_config {
            out.extend(["--zenoh-config".into(), c.clone().into_os_string()]);
        }
        for e in &self.zenoh_connect {
            out.extend(["--zenoh-connect".into(), e.into()]);
        }
        for e in &self.zenoh_listen {
            out.extend(["--zenoh-listen".into(), e.into()]);
        }
        for e in &self.zenoh_set {
            out.extend(["--zenoh-set".into(), e.into()]);
        }
        out
    }

    /// Opens the transport of process `node_name` in `array` (Zenoh default: a loopback peer,
    /// shared/zenoh/peer.json5).
    pub fn open(&self, array: &str, node_name: &str) -> Result<AnyTransport, TransportError> {
        self.open_with(array, node_name, PEER_CONFIG)
    }

    /// Opens the transport of a tool (`mrfa echo | status | kill …`; Zenoh default: a client of
    /// the launcher of `mrfa up` on tcp/127.0.0.1:7447, shared/zenoh/client.json5).
    pub fn open_tool(&self, array: &str, node_name: &str) -> Result<AnyTransport, TransportError> {
        self.open_with(array, node_name, if self.ground { GROUND_CLIENT_CONFIG } else { CLIENT_CONFIG })
    }

    /// A read-only tool on the ground endpoint `endpoint` of a Zenoh array
    /// ([`super::ground`]): Zenoh's default transport, as a third-party ground station.
    pub fn ground(endpoint: &str) -> Self {
        Self { transport: TransportKind::Zenoh, zenoh_connect: vec![endpoint.to_string()], ground: true, ..Default::default() }
    }

    fn open_with(&self, array: &str, node_name: &str, default: &str) -> Result<AnyTransport, TransportError> {
        Ok(match self.transport {
            TransportKind::Iceoryx2 => AnyTransport::Iceoryx(Box::new(Iceoryx::new(array, node_name)?)),
            TransportKind::Zenoh => AnyTransport::Zenoh(Box::new(Zenoh::open(array, node_name, load_config(&self.zenoh(), default)?)?)),
        })
    }
}

/// An open transport of either kind.
pub enum AnyTransport {
    /// iceoryx2.
    Iceoryx(Box<Iceoryx>),
    /// Zenoh.
    Zenoh(Box<Zenoh>),
}

impl AnyTransport {
    /// The Zenoh session, for what needs more than channels (the ground relay).
    pub fn zenoh_session(&self) -> Option<&zenoh::Session> {
        match self {
            AnyTransport::Iceoryx(_) => None,
            AnyTransport::Zenoh(z) => Some(z.session()),
        }
    }

    /// Node names of the array's live processes, this one included (Zenoh: the liveliness
    /// tokens, waiting up to 1 s for a fresh session to see them).
    pub fn live_nodes(&self, array: &str) -> Result<Vec<String>, TransportError> {
        match self {
            AnyTransport::Iceoryx(_) => Ok(iceoryx::live_nodes(array)?.into_iter().map(|(n, _)| n).collect()),
            AnyTransport::Zenoh(z) => z.live_nodes(Duration::from_secs(1)),
        }
    }
}

impl Transport for AnyTransport {
    fn publisher<T: Codec>(&self, channel: Channel) -> Result<Box<dyn Publisher<T>>, TransportError> {
        match self {
            AnyTransport::Iceoryx(t) => t.publisher(channel),
            AnyTransport::Zenoh(t) => t.publisher(channel),
        }
    }
    fn subscriber<T: Codec>(&self, channel: Channel) -> Result<Box<dyn Subscriber<T>>, TransportError> {
        match self {
            AnyTransport::Iceoryx(t) => t.subscriber(channel),
            AnyTransport::Zenoh(t) => t.subscriber(channel),
        }
    }
    fn observer<T: Codec>(&self, channel: Channel) -> Result<Box<dyn Subscriber<T>>, TransportError> {
        match self {
            AnyTransport::Iceoryx(t) => t.observer(channel),
            AnyTransport::Zenoh(t) => t.observer(channel),
        }
    }
    fn notifier(&self, inbox: Inbox) -> Result<Box<dyn Notifier>, TransportError> {
        match self {
            AnyTransport::Iceoryx(t) => t.notifier(inbox),
            AnyTransport::Zenoh(t) => t.notifier(inbox),
        }
    }
    fn listeners(&self, inboxes: &[Inbox]) -> Result<Box<dyn Listener>, TransportError> {
        match self {
            AnyTransport::Iceoryx(t) => t.listeners(inboxes),
            AnyTransport::Zenoh(t) => t.listeners(inboxes),
        }
    }
    fn live_agents(&self) -> Option<Vec<u16>> {
        match self {
            AnyTransport::Iceoryx(t) => t.live_agents(),
            AnyTransport::Zenoh(t) => t.live_agents(),
        }
    }
    fn agent_alive(&self, id: u16) -> Option<bool> {
        match self {
            AnyTransport::Iceoryx(t) => t.agent_alive(id),
            AnyTransport::Zenoh(t) => t.agent_alive(id),
        }
    }
    fn causal(&self) -> bool {
        match self {
            AnyTransport::Iceoryx(t) => t.causal(),
            AnyTransport::Zenoh(t) => t.causal(),
        }
    }
    fn drops(&self) -> super::Drops {
        match self {
            AnyTransport::Iceoryx(t) => t.drops(),
            AnyTransport::Zenoh(t) => t.drops(),
        }
    }
}
