//! `mrfa kill | fault | attach | detach | restart`: requests to the supervisor of a running
//! array (`mrfa up` / `mrfa fly`), which executes them through the leader and the plant
//! ([`crate::supervisor`]) and answers with what happened or why it was refused.

use crate::requests::request_of;
use anyhow::{Result, bail};
use mrfa_shared::{
    channels::{Channel, Inbox, node_name},
    events::Action,
    transport::{
        Transport,
        any::{AnyTransport, TransportArgs, TransportKind},
        iceoryx,
    },
    wire::{
        Header, name_hash,
        world::{WorldRequest, WorldResponse},
    },
};
use std::time::{Duration, Instant};

/// Longest wait for the supervisor's answer (an attach starts a process).
const ANSWER_TIMEOUT: Duration = Duration::from_secs(30);

/// Opens the transport of an observer or tool (`role`) on the running array `array`, with the
/// names of its live processes (this one excluded). Fails, naming the array, when none is alive;
/// iceoryx2 is checked before anything is created in the namespace.
pub fn open_running(array: &str, role: &str, targs: &TransportArgs) -> Result<(AnyTransport, Vec<String>)> {
    mrfa_shared::array::validate_name(array).map_err(|e| anyhow::anyhow!("array name {e}"))?;
    let name = node_name(&format!("{role}{}", std::process::id()), 0);
    let where_ = match targs.transport {
        TransportKind::Iceoryx2 => "in its iceoryx2 namespace".to_string(),
        TransportKind::Zenoh => format!("reachable over Zenoh ({})", targs.zenoh_connect.join(", ")),
    };
    if targs.transport == TransportKind::Iceoryx2 && iceoryx::live_nodes(array)?.is_empty() {
        bail!("array {array:?} is not running (no live process {where_})");
    }
    let t = targs.open_tool(array, &name)?;
    let nodes: Vec<String> = t.live_nodes(array)?.into_iter().filter(|n| *n != name).collect();
    if nodes.is_empty() {
        bail!("array {array:?} is not running (no live process {where_})");
    }
    Ok((t, nodes))
}

/// Sends `action` to the supervisor of `array`; returns its answer, or an error naming why the
/// action was refused.
pub fn request(array: &str, action: &Action, targs: &TransportArgs) -> Result<String> {
    let (t, nodes) = open_running(array, "cli", targs)?;
    if !nodes.iter().any(|n| n == "launcher") {
        bail!("array {array:?} has no launcher (start it with `mrfa up {array}`)");
    }
    let me = std::process::id();
    let mut requests = t.publisher::<WorldRequest>(Channel::Supervisor)?;
    let mut replies = t.subscriber::<WorldResponse>(Channel::SupervisorReply)?;
    let mut wake = t.notifier(Inbox::Monitor)?;
    let mut inbox = t.listener(Inbox::Monitor)?;
    let hash = name_hash(array);
    // Unique enough across concurrent CLIs: pid in the high bits, time in the low bits.
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.subsec_nanos());
    let request_id = ((me as u64) << 32) | nanos as u64;
    requests.publish(&request_of(action, Header::new(hash, 0, 1), request_id))?;
    wake.notify()?;
    let deadline = Instant::now() + ANSWER_TIMEOUT;
    loop {
        while let Some(r) = replies.try_recv()? {
            if r.request_id == request_id && r.header.array_hash == hash {
                return if r.done() { Ok(r.message().to_string()) } else { bail!("{}", r.message()) };
            }
        }
        if Instant::now() >= deadline {
            bail!("the supervisor of {array:?} did not answer within {ANSWER_TIMEOUT:?}");
        }
        inbox.wait(Duration::from_millis(20))?;
    }
}
