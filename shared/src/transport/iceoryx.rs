//! iceoryx2 backend: zero-copy shared memory on one host.
//!
//! Every array instance gets its own namespace: a file prefix derived from the instance name,
//! so parallel runs and tests never see each other's services, nodes or shared memory. Port
//! limits of every service are set here and nowhere else (TRANSPORT.md pitfall 7: the defaults
//! of 2 publishers / 8 subscribers / 20 nodes are far too small for an array).

use super::{Listener, Notifier, Publisher, Subscriber, Transport, TransportError};
use crate::{
    channels::{Channel, Inbox, agent_id_of},
    codec::Codec,
    wire::{Frame, MAX_MODULES, name_hash},
};
use iceoryx2::{
    node::NodeView,
    port::listener::{Listener as IoxListener, ListenerWaitError},
    prelude::*,
};
use nix::{
    poll::{PollFd, PollFlags, ppoll},
    sys::time::TimeSpec,
};
use std::time::Duration;

mod alive;

/// Ports per service: every module plus the plant, the launcher and monitors.
const PORTS: usize = MAX_MODULES + 8;
/// Nodes per service.
const NODES: usize = MAX_MODULES + 16;

/// Samples a subscriber keeps per publisher. Sensor frames: only the newest matters. Commands:
/// the plant logs every one for the S3 check, and may be descheduled for tens of milliseconds.
pub(crate) fn buffer_of(channel: Channel) -> usize {
    match channel {
        Channel::Sensors => 4,
        Channel::Events | Channel::Command => 256,
        _ => 16,
    }
}

/// Samples an observer's subscriber keeps per publisher ([`Transport::observer`]): the
/// service's limit, of which control subscribers use [`buffer_of`]. Sensor frames: 64 ms at
/// 1 kHz (a recorder descheduled for more than 4 ms on 2 loaded vCPUs lost half of them from
/// the 4-frame control buffer: CI, 1 run). The publisher's segment grows with it: 72 ports ×
/// 66 samples × 5.7 kB ≈ 27 MB of shared memory for the plant's sensor publisher (measured:
/// the largest /dev/shm segment of `mrfa fly hover --lockstep` is 27.2 MB; ≈ 2.5 MB by the same formula before).
pub(crate) fn observer_buffer_of(channel: Channel) -> usize {
    match channel {
        Channel::Sensors => 64,
        _ => buffer_of(channel),
    }
}

/// An iceoryx2 node of one process in one array namespace.
pub struct Iceoryx {
    node: Node<ipc::Service>,
    config: Config,
    array: String,
    /// Which agents hold their liveness token ([`alive`]).
    alive: alive::Alive,
    /// This process's token when it is an agent (node `agent-{id}`).
    _token: Option<alive::Token>,
}

fn open_err(what: impl Into<String>, e: impl std::fmt::Debug) -> TransportError {
    TransportError::Open { what: what.into(), reason: format!("{e:?}") }
}

/// The iceoryx2 configuration of an array namespace.
pub fn namespace_config(array: &str) -> Result<Config, TransportError> {
    let mut config = Config::default();
    let prefix = namespace_prefix(array);
    config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| open_err("namespace prefix", e))?;
    Ok(config)
}

/// Quietens iceoryx2's "no config file" warning (TRANSPORT.md pitfall 9).
pub fn init_logging() {
    set_log_level_from_env_or(LogLevel::Error);
}

/// Removes what dead processes of this namespace left behind (after a SIGKILL); returns how
/// many dead nodes were cleaned.
pub fn clean_stale(array: &str) -> Result<usize, TransportError> {
    let config = namespace_config(array)?;
    let mut cleaned = 0;
    Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            cleaned += 1;
        }
        CallbackProgression::Continue
    })
    .map_err(|e| open_err("node list", e))?;
    Ok(cleaned)
}

/// Removes every trace of a namespace once no process of it is alive: stale node resources,
/// and the per-namespace files iceoryx2 keeps on purpose (its global management segment in
/// /dev/shm survives the last process). Returns the number of files removed; does nothing
/// (returns 0) while any node of the namespace is alive.
pub fn remove_namespace(array: &str) -> Result<usize, TransportError> {
    if !live_nodes(array)?.is_empty() {
        return Ok(0);
    }
    clean_stale(array)?;
    let prefix = namespace_prefix(array);
    let mut removed = alive::remove_unheld(&alive_dir(&namespace_config(array)?), &prefix);
    for dir in ["/dev/shm", "/tmp/iceoryx2/nodes", "/tmp/iceoryx2/services"] {
        let Ok(entries) = std::fs::read_dir(dir) else { continue };
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix) && e.path().is_file() && std::fs::remove_file(e.path()).is_ok() {
                removed += 1;
            }
        }
    }
    Ok(removed)
}

/// Files this namespace has in /dev/shm (a test checks that a finished run leaves none).
pub fn namespace_files(array: &str) -> Vec<String> {
    let prefix = namespace_prefix(array);
    std::fs::read_dir("/dev/shm")
        .map(|it| it.flatten().map(|e| e.file_name().to_string_lossy().to_string()).filter(|n| n.starts_with(&prefix)).collect())
        .unwrap_or_default()
}

/// The folder of the liveness tokens of `config`'s namespace.
fn alive_dir(config: &Config) -> std::path::PathBuf {
    use std::os::unix::ffi::OsStrExt;
    alive::dir(std::path::Path::new(std::ffi::OsStr::from_bytes(config.global.root_path().as_bytes())))
}

fn namespace_prefix(array: &str) -> String {
    format!("mrfa{:08x}_", name_hash(array))
}

/// The live nodes of this namespace when a process of theirs still runs; empty when none does.
/// A SIGKILLed process keeps its node's file lock, so the node reads alive, until the kernel has
/// torn its address space down: on a loaded machine that ends milliseconds after the process
/// has left `ps` (its /proc/<pid>/cmdline already empty). Nodes of such exiting processes are
/// waited out for up to `settle`; a run started right after `kill -9` was refused as "already
/// running" (CI, 1 run).
pub fn running_nodes(array: &str, settle: Duration) -> Result<Vec<(String, u32)>, TransportError> {
    let deadline = std::time::Instant::now() + settle;
    loop {
        let live = live_nodes(array)?;
        if live.is_empty() || live.iter().any(|(_, pid)| process_runs(*pid)) || std::time::Instant::now() >= deadline {
            return Ok(live);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Whether `pid` is a process that has not begun to exit (an unknown pid, 0, counts as running).
fn process_runs(pid: u32) -> bool {
    pid == 0 || std::fs::read(format!("/proc/{pid}/cmdline")).is_ok_and(|c| !c.is_empty())
}

/// Names of the live nodes of this namespace, with their process ids.
pub fn live_nodes(array: &str) -> Result<Vec<(String, u32)>, TransportError> {
    let config = namespace_config(array)?;
    let mut out = Vec::new();
    Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Alive(view) = state
            && let Some(details) = view.details()
        {
            out.push((details.name().to_string(), view.id().pid::<ipc::Service>().map(|p| p.value() as u32).unwrap_or(0)));
        }
        CallbackProgression::Continue
    })
    .map_err(|e| open_err("node list", e))?;
    Ok(out)
}

impl Iceoryx {
    /// A node named `node_name` in the namespace of `array`.
    pub fn new(array: &str, node_name: &str) -> Result<Self, TransportError> {
        init_logging();
        let config = namespace_config(array)?;
        let name = NodeName::new(node_name).map_err(|e| open_err(format!("node name {node_name}"), e))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            // We handle SIGINT/SIGTERM ourselves and drop the node, which removes its resources.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| open_err(format!("node {node_name}"), e))?;
        // Whoever starts cleans up after processes that died before it (pitfall 7).
        let _ = node.try_cleanup_dead_nodes();
        let alive = alive::Alive::new(&alive_dir(&config), &namespace_prefix(array))?;
        // After the node: a namespace clean-up that finds no node alive spares held tokens only.
        let _token = agent_id_of(node_name).map(|id| alive.take(id)).transpose()?;
        Ok(Self { node, config, array: array.to_string(), alive, _token })
    }

    fn service_name(&self, name: &str) -> Result<ServiceName, TransportError> {
        ServiceName::new(name).map_err(|e| open_err(name, e))
    }

    fn pubsub<T: Frame>(
        &self,
        channel: Channel,
    ) -> Result<(String, iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>), TransportError> {
        let name = channel.name(&self.array);
        let buffer = observer_buffer_of(channel);
        let svc = self
            .node
            .service_builder(&self.service_name(&name)?)
            .publish_subscribe::<T>()
            .max_publishers(PORTS)
            .max_subscribers(PORTS)
            .max_nodes(NODES)
            .subscriber_max_buffer_size(buffer)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| open_err(&name, e))?;
        Ok((name, svc))
    }

    fn event(&self, inbox: Inbox) -> Result<(String, iceoryx2::service::port_factory::event::PortFactory<ipc::Service>), TransportError> {
        let name = inbox.name(&self.array);
        let svc = self
            .node
            .service_builder(&self.service_name(&name)?)
            .event()
            // Every notification carries the default event id 0. A listener's drain swaps one
            // atomic counter per possible id (iceoryx2's default allows 256): 2 kB of shared
            // counters on each of the ≈ 4 drains of every wake-up, 14 % of an agent's CPU in
            // `perf record` of `mrfa bench loop`.
            .event_id_max_value(0)
            .max_notifiers(PORTS)
            .max_listeners(PORTS)
            .max_nodes(NODES)
            .open_or_create()
            .map_err(|e| open_err(&name, e))?;
        Ok((name, svc))
    }

    /// The iceoryx2 configuration of this namespace.
    pub fn config(&self) -> &Config {
        &self.config
    }
}

struct IoxPublisher<T: Frame> {
    name: String,
    port: iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>,
}

impl<T: Codec> Publisher<T> for IoxPublisher<T> {
    fn publish(&mut self, frame: &T) -> Result<usize, TransportError> {
        self.port.send_copy(*frame).map_err(|e| TransportError::Send { channel: self.name.clone(), reason: format!("{e:?}") })
    }
}

struct IoxSubscriber<T: Frame> {
    name: String,
    port: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
}

impl<T: Codec> Subscriber<T> for IoxSubscriber<T> {
    fn try_recv(&mut self) -> Result<Option<T>, TransportError> {
        match self.port.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(e) => Err(TransportError::Receive { channel: self.name.clone(), reason: format!("{e:?}") }),
        }
    }
}

struct IoxNotifier {
    name: String,
    port: iceoryx2::port::notifier::Notifier<ipc::Service>,
}

impl Notifier for IoxNotifier {
    fn notify(&mut self) -> Result<(), TransportError> {
        self.port.notify().map(|_| ()).map_err(|e| TransportError::Send { channel: self.name.clone(), reason: format!("{e:?}") })
    }
}

struct IoxInbox {
    name: String,
    ports: Vec<IoxListener<ipc::Service>>,
    /// One poll entry per port, made once; `polled` takes the masked ones each wait (within
    /// its capacity: a wait allocates nothing).
    poll_entries: Vec<PollFd<'static>>,
    polled: Vec<PollFd<'static>>,
}

impl IoxInbox {
    fn new(name: String, ports: Vec<IoxListener<ipc::Service>>) -> Self {
        let poll_entries = ports
            .iter()
            .map(|p| {
                // SAFETY: the descriptor belongs to a listener port owned by the same IoxInbox,
                // which keeps it open for as long as these entries exist.
                let fd = unsafe { std::os::fd::BorrowedFd::borrow_raw(p.file_descriptor().native_handle()) };
                PollFd::new(fd, PollFlags::POLLIN)
            })
            .collect::<Vec<_>>();
        let polled = Vec::with_capacity(poll_entries.len());
        Self { name, ports, poll_entries, polled }
    }
}

impl Listener for IoxInbox {
    fn wait_on(&mut self, mask: u32, timeout: Duration) -> Result<bool, TransportError> {
        let err = |e: &dyn std::fmt::Debug| TransportError::Receive { channel: self.name.clone(), reason: format!("{e:?}") };
        let mut woken = false;
        // The listener's own timed_wait rests on SO_RCVTIMEO, which the kernel rounds to
        // scheduler ticks (4 ms here) — useless for a 1 kHz loop. So: a precise ppoll on the
        // descriptors, then a non-blocking drain of every inbox. A signal (SIGTERM to stop us,
        // SIGCONT after a SIGSTOP) is just an early wake-up: the caller checks its flag.
        //
        // Drain first, though: iceoryx2 coalesces notifications. A notifier that finds the
        // listener's state NOTIFIED sets its event bit and sends no datagram; if our previous
        // drain swallowed the datagram of that NOTIFIED state, the socket stays empty while an
        // event is pending, and ppoll would sleep through it to the timeout (the plant waited
        // out its 1 s lockstep guard a few times a flight with every setpoint already in).
        let mut pending = false;
        for (i, p) in self.ports.iter().enumerate() {
            let mut got = false;
            match p.try_wait(|_| got = true) {
                Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
                Err(e) => return Err(err(&e)),
            }
            pending |= got && mask & (1 << i) != 0;
        }
        if pending {
            return Ok(true);
        }
        self.polled.clear();
        self.polled.extend(self.poll_entries.iter().enumerate().filter(|(i, _)| mask & (1 << i) != 0).map(|(_, e)| e.clone()));
        match ppoll(&mut self.polled, Some(TimeSpec::from_duration(timeout)), None) {
            Ok(_) | Err(nix::errno::Errno::EINTR) => {}
            Err(e) => return Err(err(&e)),
        }
        // Drain what ppoll found ready, or the next wait returns at once (pitfall 6). Only
        // those: a try_wait on an idle port costs two recvfrom (iceoryx2 polls the socket,
        // then empties it), and whatever came after ppoll, or to a port not waited on, is
        // taken by the next wait's drain above.
        let waited = self.ports.iter().enumerate().filter(|(i, _)| mask & (1 << i) != 0).map(|(_, p)| p);
        for (p, polled) in waited.zip(&self.polled) {
            if polled.any() == Some(false) {
                continue;
            }
            match p.try_wait(|_| woken = true) {
                Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
                Err(e) => return Err(err(&e)),
            }
        }
        Ok(woken)
    }
}

impl Transport for Iceoryx {
    fn publisher<T: Codec>(&self, channel: Channel) -> Result<Box<dyn Publisher<T>>, TransportError> {
        let (name, svc) = self.pubsub::<T>(channel)?;
        let port = svc.publisher_builder().create().map_err(|e| open_err(format!("publisher on {name}"), e))?;
        Ok(Box::new(IoxPublisher { name, port }))
    }

    fn subscriber<T: Codec>(&self, channel: Channel) -> Result<Box<dyn Subscriber<T>>, TransportError> {
        let (name, svc) = self.pubsub::<T>(channel)?;
        let buffer = buffer_of(channel);
        let port = svc.subscriber_builder().buffer_size(buffer).create().map_err(|e| open_err(format!("subscriber on {name}"), e))?;
        Ok(Box::new(IoxSubscriber { name, port }))
    }

    fn observer<T: Codec>(&self, channel: Channel) -> Result<Box<dyn Subscriber<T>>, TransportError> {
        let (name, svc) = self.pubsub::<T>(channel)?;
        let buffer = observer_buffer_of(channel);
        let port = svc.subscriber_builder().buffer_size(buffer).create().map_err(|e| open_err(format!("observer on {name}"), e))?;
        Ok(Box::new(IoxSubscriber { name, port }))
    }

    fn notifier(&self, inbox: Inbox) -> Result<Box<dyn Notifier>, TransportError> {
        let (name, svc) = self.event(inbox)?;
        let port = svc.notifier_builder().create().map_err(|e| open_err(format!("notifier on {name}"), e))?;
        Ok(Box::new(IoxNotifier { name, port }))
    }

    fn listeners(&self, inboxes: &[Inbox]) -> Result<Box<dyn Listener>, TransportError> {
        let mut ports = Vec::with_capacity(inboxes.len());
        let mut names = Vec::new();
        for inbox in inboxes.iter().take(32) {
            let (name, svc) = self.event(*inbox)?;
            ports.push(svc.listener_builder().create().map_err(|e| open_err(format!("listener on {name}"), e))?);
            names.push(name);
        }
        Ok(Box::new(IoxInbox::new(names.join("+"), ports)))
    }

    fn causal(&self) -> bool {
        true
    }

    fn live_agents(&self) -> Option<Vec<u16>> {
        self.alive.holders()
    }

    fn agent_alive(&self, id: u16) -> Option<bool> {
        self.alive.holds(id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    /// Removes the test's namespace when dropped, also when the test panics.
    struct Namespace(String);
    impl Drop for Namespace {
        fn drop(&mut self) {
            let _ = remove_namespace(&self.0);
        }
    }

    #[test]
    fn a_coalesced_notification_wakes_the_inbox_at_once() {
        let array = format!("t-coalesce-{}", std::process::id());
        let _cleanup = Namespace(array.clone());
        {
            let t = Iceoryx::new(&array, "plant").unwrap();
            let (_, svc) = t.event(Inbox::Plant).unwrap();
            let mut inbox = IoxInbox::new("plant".into(), vec![svc.listener_builder().create().unwrap()]);
            let (mut a, mut b) = (t.notifier(Inbox::Plant).unwrap(), t.notifier(Inbox::Plant).unwrap());
            a.notify().unwrap(); // the listener's state is now NOTIFIED, one datagram queued
            // What a drain racing a notifier leaves: that datagram gone, the state still NOTIFIED.
            let mut buf = [0u8; 64];
            // SAFETY: the listener's descriptor, alive for the test; a non-blocking recv into a
            // local buffer.
            let n = unsafe {
                let fd = inbox.ports[0].file_descriptor().native_handle();
                libc::recv(fd, buf.as_mut_ptr().cast(), buf.len(), libc::MSG_DONTWAIT)
            };
            assert!(n > 0, "a datagram was queued");
            b.notify().unwrap(); // finds NOTIFIED: sets its bit, sends no datagram
            let t0 = Instant::now();
            assert!(inbox.wait(Duration::from_secs(10)).unwrap(), "the pending event is reported");
            assert!(t0.elapsed() < Duration::from_secs(5), "woke at once, not at the timeout: {:?}", t0.elapsed());
        }
    }

    #[test]
    fn a_notification_during_the_wait_ends_it_and_is_drained_by_it() {
        // The drain after ppoll takes only the ports ppoll found ready: the one notified while
        // the wait slept must be among them, or the next wait would return at once.
        let array = format!("t-during-{}", std::process::id());
        let _cleanup = Namespace(array.clone());
        {
            let t = Iceoryx::new(&array, "agent-1").unwrap();
            let mut inbox = t.listeners(&[Inbox::Sensors, Inbox::Agents]).unwrap();
            let notifier = std::thread::spawn({
                let array = array.clone();
                move || {
                    let t = Iceoryx::new(&array, "plant").unwrap();
                    let mut agents = t.notifier(Inbox::Agents).unwrap();
                    std::thread::sleep(Duration::from_millis(50));
                    agents.notify().unwrap();
                }
            });
            let t0 = Instant::now();
            assert!(inbox.wait_on(0b11, Duration::from_secs(10)).unwrap(), "the notification woke it");
            assert!(t0.elapsed() < Duration::from_secs(5), "woke after {:?}", t0.elapsed());
            notifier.join().unwrap();
            let wait = Duration::from_millis(30);
            let t0 = Instant::now();
            assert!(!inbox.wait_on(0b11, wait).unwrap(), "nothing was pending");
            assert!(t0.elapsed() >= wait, "woke after {:?}: the notification was left pending", t0.elapsed());
        }
    }

    #[test]
    fn a_masked_out_inbox_neither_ends_the_wait_nor_stays_pending() {
        // What a leader relies on (module_agent::wake): its own command's notification of the
        // agents' inbox does not wake it, and is gone by its next wait.
        let array = format!("t-mask-{}", std::process::id());
        let _cleanup = Namespace(array.clone());
        {
            let t = Iceoryx::new(&array, "agent-1").unwrap();
            let mut inbox = t.listeners(&[Inbox::Sensors, Inbox::Agents]).unwrap();
            let (mut sensors, mut agents) = (t.notifier(Inbox::Sensors).unwrap(), t.notifier(Inbox::Agents).unwrap());
            agents.notify().unwrap();
            let wait = Duration::from_millis(30);
            let t0 = Instant::now();
            // Only the sensor inbox (bit 0) may end it: it runs to its timeout.
            inbox.wait_on(1, wait).unwrap();
            assert!(t0.elapsed() >= wait, "a masked-out notification ended the wait after {:?}", t0.elapsed());
            // Drained by that wait: the next one, on both inboxes, sleeps to its timeout too.
            let t0 = Instant::now();
            assert!(!inbox.wait_on(0b11, wait).unwrap(), "nothing was pending");
            assert!(t0.elapsed() >= wait, "woke after {:?}", t0.elapsed());
            // A sensor frame still ends it at once.
            sensors.notify().unwrap();
            let t0 = Instant::now();
            assert!(inbox.wait_on(1, Duration::from_secs(10)).unwrap());
            assert!(t0.elapsed() < Duration::from_secs(5), "woke after {:?}", t0.elapsed());
        }
    }
}
