//! Zenoh backend: the same channels across hosts.
//!
//! Channels are key expressions (`mrfa/{array}/{segment}`, per-module streams
//! `mrfa/{array}/{segment}/{id}` so that access control can bind a key to a module
//! certificate); frames travel as postcard bytes ([`crate::codec`]). Every process holds a
//! liveliness token `mrfa/{array}/alive/{node}`; [`Transport::live_agents`] is the set of agent
//! tokens alive right now (a SIGKILLed process's token goes within ≈ 1–2 ms, when its TCP link
//! closes). Subscribers are callbacks that queue the decoded frame and wake this process's
//! inbox listeners (the Zenoh analogue of the iceoryx2 event services, so notifiers are no-ops).
//!
//! Every configuration is checked before use ([`check_config`]): multicast and gossip scouting
//! off, explicit endpoints (TRANSPORT.md pitfall 1).

use super::{Listener, Notifier, Publisher, Subscriber, Transport, TransportError};
use crate::{
    channels::{Channel, Inbox, agent_id_of},
    codec::Codec,
};
use std::{
    collections::{BTreeSet, HashMap, VecDeque},
    sync::{
        Arc, Condvar, Mutex,
        atomic::{AtomicU64, Ordering},
    },
    time::{Duration, Instant},
};
use zenoh::{
    Wait,
    qos::{CongestionControl, Priority},
    sample::SampleKind,
};

mod config;
mod router;
pub mod runtime;
use config::open_err;
pub use config::{CLIENT_CONFIG, PEER_CONFIG, ROUTER_CONFIG, ZenohOptions, check_config, json, lease_ms, load_config, router_config};
pub use router::Router;

/// The inbox whose listeners a frame on `channel` wakes (what the iceoryx2 senders notify).
fn inbox_of(channel: Channel) -> Option<Inbox> {
    match channel {
        Channel::Sensors => Some(Inbox::Sensors),
        Channel::Command | Channel::Admin => Some(Inbox::Agents),
        Channel::Motor | Channel::WorldRequest => Some(Inbox::Plant),
        Channel::WorldResponse | Channel::Events | Channel::AdminReply | Channel::Supervisor | Channel::SupervisorReply => {
            Some(Inbox::Monitor)
        }
        Channel::Presence => None,
    }
}

fn inbox_bit(inbox: Inbox) -> u32 {
    match inbox {
        Inbox::Sensors => 1,
        Inbox::Agents => 2,
        Inbox::Plant => 4,
        Inbox::Monitor => 8,
    }
}

/// The per-tick control path (sensors → command → setpoints) before everything else.
fn priority_of(channel: Channel) -> Priority {
    match channel {
        Channel::Sensors | Channel::Command | Channel::Motor => Priority::RealTime,
        Channel::Presence => Priority::DataHigh,
        _ => Priority::Data,
    }
}

/// Channels with one key per module (access control binds them to a module certificate).
fn per_module(channel: Channel) -> bool {
    matches!(channel, Channel::Presence | Channel::Motor)
}

/// What the subscriber callbacks of one session dropped.
#[derive(Default)]
struct DropCounters {
    decode_failures: AtomicU64,
    key_mismatches: AtomicU64,
    queue_overflows: AtomicU64,
}

/// Pending inbox bits of this process, and the condition variable its listeners wait on.
#[derive(Default)]
struct Wakes {
    pending: Mutex<u32>,
    cond: Condvar,
}

impl Wakes {
    fn raise(&self, bit: u32) {
        *self.pending.lock().expect("wake lock") |= bit;
        self.cond.notify_all();
    }
}

/// A Zenoh session of one process in one array.
pub struct Zenoh {
    session: zenoh::Session,
    array: String,
    wakes: Arc<Wakes>,
    nodes: Arc<Mutex<BTreeSet<String>>>,
    module: Option<u16>,
    drops: Arc<DropCounters>,
    _token: zenoh::liveliness::LivelinessToken,
    _alive: zenoh::pubsub::Subscriber<()>,
}

/// Quietens Zenoh's logging unless `RUST_LOG` asks for it (TRANSPORT.md pitfall 9).
pub fn init_logging() {
    // Not zenoh::init_log_from_env_or: it logs to stdout, where `mrfa fly --json` prints its
    // summary and the launcher reads its children's `ready` (Zenoh's shutdown errors broke a
    // test's JSON). Logs go to stderr (the process's log file), RUST_LOG or errors only.
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("error"));
    let _ =
        tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_ansi(false).with_thread_names(true).try_init();
}

fn alive_key(array: &str, node: &str) -> String {
    format!("mrfa/{array}/alive/{node}")
}

impl Zenoh {
    /// A subscriber of `channel` whose queue keeps the newest `capacity` frames.
    fn subscribe<T: Codec>(&self, channel: Channel, capacity: usize) -> Result<Box<dyn Subscriber<T>>, TransportError> {
        let key = if per_module(channel) { format!("{}/*", channel.name(&self.array)) } else { channel.name(&self.array) };
        let queue = Arc::new(Mutex::new(VecDeque::new()));
        let (q, wakes, bit, drops) = (queue.clone(), self.wakes.clone(), inbox_of(channel).map(inbox_bit), self.drops.clone());
        let per_module = per_module(channel);
        let port = self
            .session
            .declare_subscriber(key.clone())
            .callback(move |s| {
                let Ok(frame) = T::decode(&s.payload().to_bytes()) else {
                    drops.decode_failures.fetch_add(1, Ordering::Relaxed);
                    return;
                };
                // A per-module key must carry that module's frames: access control binds the
                // key to the module's certificate, this binds the frame to the key.
                if per_module && s.key_expr().as_str().rsplit('/').next().and_then(|k| k.parse::<u16>().ok()) != frame.source_module() {
                    drops.key_mismatches.fetch_add(1, Ordering::Relaxed);
                    return;
                }
                {
                    let mut q = q.lock().expect("queue lock");
                    if q.len() >= capacity {
                        q.pop_front();
                        drops.queue_overflows.fetch_add(1, Ordering::Relaxed);
                    }
                    q.push_back(frame);
                }
                if let Some(bit) = bit {
                    wakes.raise(bit);
                }
            })
            .wait()
            .map_err(|e| open_err(format!("subscriber on {key}"), e))?;
        Ok(Box::new(ZSubscriber { queue, _port: port }))
    }

    /// Opens a session with `config`, declares this node's liveliness token and follows the
    /// tokens of the array's agents.
    pub fn open(array: &str, node_name: &str, config: zenoh::Config) -> Result<Self, TransportError> {
        init_logging();
        let session = zenoh::open(config).wait().map_err(|e| open_err(format!("zenoh session of {node_name}"), e))?;
        let token = session.liveliness().declare_token(alive_key(array, node_name)).wait().map_err(|e| open_err("liveliness token", e))?;
        let nodes = Arc::new(Mutex::new(BTreeSet::new()));
        let seen = nodes.clone();
        let alive = session
            .liveliness()
            .declare_subscriber(format!("mrfa/{array}/alive/*"))
            .history(true)
            .callback(move |s| {
                let Some(node) = s.key_expr().as_str().rsplit('/').next() else { return };
                let mut set = seen.lock().expect("liveness lock");
                match s.kind() {
                    SampleKind::Put => set.insert(node.to_string()),
                    SampleKind::Delete => set.remove(node),
                };
            })
            .wait()
            .map_err(|e| open_err("liveliness subscriber", e))?;
        Ok(Self {
            session,
            array: array.to_string(),
            wakes: Arc::default(),
            nodes,
            module: agent_id_of(node_name),
            drops: Arc::default(),
            _token: token,
            _alive: alive,
        })
    }

    /// Opens a session from options (default config: [`CLIENT_CONFIG`]).
    pub fn new(array: &str, node_name: &str, opts: &ZenohOptions) -> Result<Self, TransportError> {
        Self::open(array, node_name, load_config(opts, CLIENT_CONFIG)?)
    }

    /// Node names of the array's live processes, this one included: the liveliness tokens
    /// seen so far; a session opened just now waits up to `timeout` for others' tokens to
    /// arrive, then 50 ms more for the rest of them.
    pub fn live_nodes(&self, timeout: Duration) -> Result<Vec<String>, TransportError> {
        let deadline = Instant::now() + timeout;
        while self.nodes.lock().expect("liveness lock").len() < 2 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
        std::thread::sleep(Duration::from_millis(50));
        Ok(self.nodes.lock().expect("liveness lock").iter().cloned().collect())
    }

    /// The session (for tools that need more than channels).
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }
}

impl Drop for Zenoh {
    fn drop(&mut self) {
        // Close explicitly so peers see our token go at once, not after a lease.
        let _ = self.session.close().wait();
    }
}

struct ZPublisher {
    channel: String,
    array: String,
    segment: &'static str,
    per_module: bool,
    priority: Priority,
    session: zenoh::Session,
    ports: HashMap<Option<u16>, zenoh::pubsub::Publisher<'static>>,
}

impl ZPublisher {
    fn port(&mut self, id: Option<u16>) -> Result<&zenoh::pubsub::Publisher<'static>, TransportError> {
        if !self.ports.contains_key(&id) {
            let key = match id {
                Some(id) => format!("mrfa/{}/{}/{id}", self.array, self.segment),
                None => self.channel.clone(),
            };
            let port = self
                .session
                .declare_publisher(key.clone())
                // A hung receiver must never stall the 1 kHz loop (pitfall 3); the per-tick
                // streams go first, unbatched.
                .congestion_control(CongestionControl::Drop)
                .priority(self.priority)
                .express(true)
                .wait()
                .map_err(|e| open_err(format!("publisher on {key}"), e))?;
            self.ports.insert(id, port);
        }
        Ok(&self.ports[&id])
    }
}

impl<T: Codec> Publisher<T> for ZPublisher {
    fn publish(&mut self, frame: &T) -> Result<usize, TransportError> {
        let id = if self.per_module { Some(frame.source_module().unwrap_or(0)) } else { None };
        let bytes = frame.encode();
        let sent = self.port(id)?.put(bytes).wait();
        sent.map_err(|e| TransportError::Send { channel: self.channel.clone(), reason: e.to_string() })?;
        // Zenoh does not say how many subscribers a put reached.
        Ok(1)
    }
}

struct ZSubscriber<T> {
    queue: Arc<Mutex<VecDeque<T>>>,
    _port: zenoh::pubsub::Subscriber<()>,
}

impl<T: Codec> Subscriber<T> for ZSubscriber<T> {
    fn try_recv(&mut self) -> Result<Option<T>, TransportError> {
        Ok(self.queue.lock().expect("queue lock").pop_front())
    }
}

struct NoopNotifier;

impl Notifier for NoopNotifier {
    fn notify(&mut self) -> Result<(), TransportError> {
        // Receivers are woken by their subscriber callbacks.
        Ok(())
    }
}

struct ZListener {
    bits: u32,
    wakes: Arc<Wakes>,
}

impl Listener for ZListener {
    fn wait_on(&mut self, mask: u32, timeout: Duration) -> Result<bool, TransportError> {
        // Bit i of `mask` is the i-th inbox of this listener; translate to inbox bits.
        let mut want = 0;
        let mut i = 0;
        for bit in [1u32, 2, 4, 8] {
            if self.bits & bit != 0 {
                if mask & (1 << i) != 0 {
                    want |= bit;
                }
                i += 1;
            }
        }
        let deadline = Instant::now() + timeout;
        let mut pending = self.wakes.pending.lock().expect("wake lock");
        while *pending & want == 0 {
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            pending = self.wakes.cond.wait_timeout(pending, deadline - now).expect("wake lock").0;
        }
        let woken = *pending & self.bits != 0;
        // Drain every inbox of this listener, as the iceoryx2 backend does.
        *pending &= !self.bits;
        Ok(woken)
    }
}

/// Capacity of a subscriber queue (the newest frames are kept), as the iceoryx2 buffers. An
/// iceoryx2 buffer is per publisher; a Zenoh subscription has one queue for every sender, so a
/// per-module stream gets one buffer per module (16 was one tick of hex-19's setpoints).
/// Frames an observer's subscriber queues: a second of sensor frames at 1 kHz.
const OBSERVER_QUEUE: usize = 1024;

fn queue_of(channel: Channel) -> usize {
    let per_sender = super::iceoryx::buffer_of(channel);
    if per_module(channel) { per_sender * crate::wire::MAX_MODULES } else { per_sender }
}

impl Transport for Zenoh {
    fn publisher<T: Codec>(&self, channel: Channel) -> Result<Box<dyn Publisher<T>>, TransportError> {
        let mut p = ZPublisher {
            channel: channel.name(&self.array),
            array: self.array.clone(),
            segment: channel.segment(),
            per_module: per_module(channel),
            priority: priority_of(channel),
            session: self.session.clone(),
            ports: HashMap::new(),
        };
        // Declared now, not at the first frame: the first frames (an agent's election event)
        // must not wait on the declaration reaching the routers.
        let own = if p.per_module { self.module } else { None };
        if !p.per_module || own.is_some() {
            p.port(own)?;
        }
        Ok(Box::new(p))
    }

    fn subscriber<T: Codec>(&self, channel: Channel) -> Result<Box<dyn Subscriber<T>>, TransportError> {
        self.subscribe(channel, queue_of(channel))
    }

    fn observer<T: Codec>(&self, channel: Channel) -> Result<Box<dyn Subscriber<T>>, TransportError> {
        // Frames are queued in this process (by Zenoh's receiving thread): a deep queue costs
        // the publishers nothing. A recorder descheduled for more than 4 ms on 2 loaded vCPUs
        // lost up to 31 % of the sensor frames from the 4-frame control queue (CI once; 1 run in
        // 4 under two `yes` hogs).
        self.subscribe(channel, queue_of(channel).max(OBSERVER_QUEUE))
    }

    fn notifier(&self, _inbox: Inbox) -> Result<Box<dyn Notifier>, TransportError> {
        Ok(Box::new(NoopNotifier))
    }

    fn listeners(&self, inboxes: &[Inbox]) -> Result<Box<dyn Listener>, TransportError> {
        // Listener bit order must follow `inboxes`' order: keep it by sorting into bit order
        // only when the caller's order already is (it is, everywhere: Sensors before Agents).
        let bits = inboxes.iter().fold(0, |b, i| b | inbox_bit(*i));
        let ordered: Vec<u32> = inboxes.iter().map(|i| inbox_bit(*i)).collect();
        if ordered.windows(2).any(|w| w[0] >= w[1]) {
            return Err(open_err("listener", format!("inboxes {inboxes:?} must be given in the order Sensors, Agents, Plant, Monitor")));
        }
        Ok(Box::new(ZListener { bits, wakes: self.wakes.clone() }))
    }

    fn drops(&self) -> super::Drops {
        let d = &self.drops;
        super::Drops {
            decode_failures: d.decode_failures.load(Ordering::Relaxed),
            key_mismatches: d.key_mismatches.load(Ordering::Relaxed),
            queue_overflows: d.queue_overflows.load(Ordering::Relaxed),
        }
    }

    fn causal(&self) -> bool {
        false
    }

    fn live_agents(&self) -> Option<Vec<u16>> {
        Some(self.nodes.lock().expect("liveness lock").iter().filter_map(|n| agent_id_of(n)).collect())
    }

    fn agent_alive(&self, id: u16) -> Option<bool> {
        Some(self.nodes.lock().expect("liveness lock").iter().any(|n| agent_id_of(n) == Some(id)))
    }
}
