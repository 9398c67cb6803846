//! The transport layer: typed publishers and subscribers per [`Channel`], inbox events that
//! wake a waiting process, and transport-level liveness of the processes of an array.
//!
//! Processes are written against [`Transport`]; [`iceoryx::Iceoryx`] is the shared-memory
//! backend for one host, [`zenoh::Zenoh`] the network backend, [`any::AnyTransport`] either. Receivers always validate frames ([`crate::wire::Frame::check`]).

pub mod acl;
pub mod any;
pub mod ground;
pub mod iceoryx;
pub mod ports;
pub mod zenoh;

use crate::{
    channels::{Channel, Inbox},
    codec::Codec,
};
use std::time::Duration;

/// A transport failure (creating ports, sending, receiving).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TransportError {
    /// A node, service or port could not be created or opened.
    #[error("cannot open {what}: {reason}")]
    Open {
        /// What (service name or port).
        what: String,
        /// Backend message.
        reason: String,
    },
    /// Sending failed.
    #[error("cannot send on {channel}: {reason}")]
    Send {
        /// Channel name.
        channel: String,
        /// Backend message.
        reason: String,
    },
    /// Receiving failed.
    #[error("cannot receive on {channel}: {reason}")]
    Receive {
        /// Channel name.
        channel: String,
        /// Backend message.
        reason: String,
    },
}

/// Sends frames of one channel.
pub trait Publisher<T: Codec> {
    /// Sends one frame; returns how many receivers it reached.
    fn publish(&mut self, frame: &T) -> Result<usize, TransportError>;
}

/// Receives frames of one channel (unvalidated: the caller checks them).
pub trait Subscriber<T: Codec> {
    /// The next pending frame, if any.
    fn try_recv(&mut self) -> Result<Option<T>, TransportError>;
}

/// Wakes the processes waiting on an inbox.
pub trait Notifier {
    /// Wakes every listener of the inbox.
    fn notify(&mut self) -> Result<(), TransportError>;
}

/// Blocks a process until one of its inboxes is notified.
pub trait Listener {
    /// Waits up to `timeout` for a notification on the inboxes whose bit is set in `mask`
    /// (bit i = the i-th inbox the listener was opened on), then drains every inbox.
    fn wait_on(&mut self, mask: u32, timeout: Duration) -> Result<bool, TransportError>;
    /// Waits on all its inboxes.
    fn wait(&mut self, timeout: Duration) -> Result<bool, TransportError> {
        self.wait_on(u32::MAX, timeout)
    }
}

/// A transport instance bound to one array (namespace) and one process role.
pub trait Transport {
    /// Publisher of `channel`.
    fn publisher<T: Codec>(&self, channel: Channel) -> Result<Box<dyn Publisher<T>>, TransportError>;
    /// Subscriber of `channel`.
    fn subscriber<T: Codec>(&self, channel: Channel) -> Result<Box<dyn Subscriber<T>>, TransportError>;
    /// Subscriber of `channel` for an observer that records every frame (a recorder, a ground
    /// station): where the transport can, it buffers about a second of the channel, so that an
    /// observer descheduled for a few ticks loses nothing. A control process wants
    /// [`Self::subscriber`] (the newest frames only).
    fn observer<T: Codec>(&self, channel: Channel) -> Result<Box<dyn Subscriber<T>>, TransportError> {
        self.subscriber(channel)
    }
    /// Notifier of `inbox`.
    fn notifier(&self, inbox: Inbox) -> Result<Box<dyn Notifier>, TransportError>;
    /// Listener of `inbox`.
    fn listener(&self, inbox: Inbox) -> Result<Box<dyn Listener>, TransportError> {
        self.listeners(&[inbox])
    }
    /// One listener over several inboxes (at most 32).
    fn listeners(&self, inboxes: &[Inbox]) -> Result<Box<dyn Listener>, TransportError>;
    /// Module ids whose agent process the transport knows to be alive (None: no liveness).
    fn live_agents(&self) -> Option<Vec<u16>>;
    /// Whether agent `id`'s process is alive, as [`Self::live_agents`] tells (None: no liveness).
    /// What agents ask when a member is late: a backend answers it without a list.
    fn agent_alive(&self, id: u16) -> Option<bool> {
        self.live_agents().map(|a| a.contains(&id))
    }
    /// Whether a published frame is visible to every subscriber before anything its publisher
    /// sends afterwards reaches anyone (one shared memory: iceoryx2). Over a network each pair
    /// of processes has its own link, so an agent may see the plant's next frame before a peer's
    /// presence: lockstep agents then wait for their peers' presences
    /// (`module_agent::barrier`).
    fn causal(&self) -> bool;
    /// Frames this process's transport received and dropped before any subscriber saw them.
    fn drops(&self) -> Drops {
        Drops::default()
    }
}

/// What one process dropped, as it reports it at exit (`--report FILE`; summary.json `drops`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DropReport {
    /// The process: `plant-sim`, `agent-4`, `agent-4.1` (its second run), ….
    pub process: String,
    /// Frames its own checks refused ([`crate::wire::Frame::check`]), by reason.
    pub rejects: crate::wire::RejectCounts,
    /// Commands fencing refused (an older epoch): fencing at work, not a fault.
    pub stale_commands: u64,
    /// Frames its transport dropped before any check.
    pub transport: Drops,
    /// Heap allocations of the process per tick after a warm-up, by role (`plant`, `leader`,
    /// `follower`; [`crate::alloc_count`]); empty when not counted.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub allocations: std::collections::BTreeMap<String, crate::alloc_count::TickAllocations>,
    /// CPU over the same ticks ([`crate::cpu_window`]); None when not measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu: Option<crate::cpu_window::CpuWindow>,
}

/// Frames a transport dropped on receipt, by reason (summary.json `drops`). iceoryx2 checks
/// types and sizes at the service, so nothing is decoded and nothing counted there; a full
/// iceoryx2 buffer overwrites its oldest sample without telling.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Drops {
    /// Bytes that are no frame of the channel's type (postcard decode failed).
    pub decode_failures: u64,
    /// A frame on a per-module key that names another module (access control binds keys to
    /// module certificates).
    pub key_mismatches: u64,
    /// The oldest queued frame discarded for a newer one: the reader fell behind its queue.
    pub queue_overflows: u64,
}
