//! The ground endpoint of a Zenoh array: a read-only relay of the array's public channels to
//! sessions with Zenoh's default transport settings (shared/zenoh/ground/relay.json5 says why they
//! cannot read the array's lowlatency peers directly).
//!
//! Two sessions: the launcher's own session in the array's mesh (`air`) and a peer with Zenoh's
//! default transport listening on the ground endpoint. For each channel a publisher on the
//! ground side tells (Zenoh's matching status) whether any ground subscriber wants it; only then
//! does the relay subscribe on the array side and forward each frame's bytes unchanged
//! (postcard, `docs/wire.md`). With nobody listening the relay costs the array nothing.
//!
//! The relay subscribes in the air session itself, not as a client of it: the array's links are
//! lowlatency, whose writes block (no queue, no drop), so a relay reached over one more link
//! made the launcher write every relayed frame to a socket from the thread reading an agent's
//! link; on 2 loaded vCPUs the launcher fell behind and the agents' frames queued in the socket
//! buffers (a live view saw the leader's presences 4-17 s late, growing, until it left). Here a
//! frame goes from the launcher's receiving thread into the ground session's queues, which drop
//! (after 50 µs, shared/zenoh/ground/relay.json5) rather than wait.
//! The array's liveliness tokens (`mrfa/{array}/alive/{node}`) are mirrored on the ground side.
//! Nothing flows from the ground into the array.

use super::{
    TransportError,
    zenoh::{ZenohOptions, init_logging, load_config},
};
use crate::channels::Channel;
use std::{
    collections::HashMap,
    sync::{
        Arc, Mutex,
        atomic::{AtomicBool, Ordering},
    },
    thread::JoinHandle,
    time::Duration,
};
use zenoh::{Wait, qos::CongestionControl, sample::SampleKind};

/// The default configuration of the ground session (shared/zenoh/ground/relay.json5).
pub const GROUND_CONFIG: &str = include_str!("../../zenoh/ground/relay.json5");
/// A ground station's session as a third party writes it: Zenoh's default transport, client
/// mode, scouting off (shared/zenoh/ground/client.json5; `mrfa echo|record --ground`).
pub const GROUND_CLIENT_CONFIG: &str = include_str!("../../zenoh/ground/client.json5");

/// How often the relay looks at who listens on the ground side.
const MATCH_POLL: Duration = Duration::from_millis(50);

fn open_err(what: impl Into<String>, e: impl std::fmt::Display) -> TransportError {
    TransportError::Open { what: what.into(), reason: e.to_string() }
}

/// The key expression a ground station subscribes to for `channel`.
pub fn ground_key(array: &str, channel: Channel) -> String {
    match channel {
        Channel::Presence | Channel::Motor => format!("{}/*", channel.name(array)),
        _ => channel.name(array),
    }
}

/// A running ground relay; stops and closes both sessions on drop.
pub struct GroundRelay {
    /// The endpoint ground stations connect to (`tcp/127.0.0.1:PORT`).
    pub endpoint: String,
    stop: Arc<AtomicBool>,
    worker: Option<JoinHandle<()>>,
}

impl GroundRelay {
    /// Relays `array`, as its session `air` in the mesh receives it, to a ground session
    /// listening on `listen`.
    pub fn open(air: &zenoh::Session, array: &str, listen: &str) -> Result<Self, TransportError> {
        init_logging();
        let air = air.clone();
        let ground_cfg = load_config(&ZenohOptions { listen: vec![listen.into()], ..Default::default() }, GROUND_CONFIG)?;
        let ground = zenoh::open(ground_cfg).wait().map_err(|e| open_err(format!("ground session on {listen}"), e))?;
        let mut lanes = Vec::new();
        for channel in Channel::ALL {
            let key = ground_key(array, channel);
            // Declared for its matching status only: frames go out with session.put on their
            // own (concrete) key.
            let probe = ground.declare_publisher(key.clone()).wait().map_err(|e| open_err(format!("ground publisher on {key}"), e))?;
            lanes.push(Lane { key, probe, relay: None });
        }
        // Liveliness mirrored: the ground sees the array's `alive/{node}` tokens.
        let seen: Arc<Mutex<Vec<(String, bool)>>> = Arc::default();
        let seen2 = seen.clone();
        let alive = air
            .liveliness()
            .declare_subscriber(format!("mrfa/{array}/alive/*"))
            .history(true)
            .callback(move |s| {
                seen2.lock().expect("liveliness lock").push((s.key_expr().as_str().to_string(), s.kind() == SampleKind::Put))
            })
            .wait()
            .map_err(|e| open_err("ground relay's liveliness subscriber", e))?;
        let mut tokens: HashMap<String, zenoh::liveliness::LivelinessToken> = HashMap::new();
        let stop = Arc::new(AtomicBool::new(false));
        let stop2 = stop.clone();
        let worker = std::thread::Builder::new()
            .name("ground-relay".into())
            .spawn(move || {
                while !stop2.load(Ordering::Relaxed) {
                    for lane in &mut lanes {
                        lane.follow(&air, &ground);
                    }
                    let changes = std::mem::take(&mut *seen.lock().expect("liveliness lock"));
                    for (key, put) in changes {
                        if !put {
                            tokens.remove(&key);
                            continue;
                        }
                        if let std::collections::hash_map::Entry::Vacant(slot) = tokens.entry(key) {
                            match ground.liveliness().declare_token(slot.key().clone()).wait() {
                                Ok(t) => drop(slot.insert(t)),
                                Err(e) => eprintln!("ground relay: cannot mirror the token {}: {e}", slot.key()),
                            }
                        }
                    }
                    std::thread::sleep(MATCH_POLL);
                }
                lanes.clear();
                tokens.clear();
                drop(alive);
                let _ = ground.close().wait();
                // `air` is the launcher's session: it outlives the relay.
            })
            .map_err(|e| open_err("ground relay thread", e))?;
        Ok(Self { endpoint: listen.to_string(), stop, worker: Some(worker) })
    }
}

impl Drop for GroundRelay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

/// One channel of the relay.
struct Lane {
    key: String,
    probe: zenoh::pubsub::Publisher<'static>,
    relay: Option<zenoh::pubsub::Subscriber<()>>,
}

impl Lane {
    /// Subscribes on the array side while a ground subscriber matches, undeclares after.
    fn follow(&mut self, air: &zenoh::Session, ground: &zenoh::Session) {
        let wanted = self.probe.matching_status().wait().map(|m| m.matching()).unwrap_or(false);
        match (wanted, self.relay.is_some()) {
            (true, false) => {
                let ground = ground.clone();
                let sub = air
                    .declare_subscriber(self.key.clone())
                    .callback(move |s| {
                        // Dropped rather than queued when a ground link is full: an observer
                        // never holds up the relay (pitfall 3).
                        let _ = ground
                            .put(s.key_expr().as_str(), s.payload().clone())
                            .congestion_control(CongestionControl::Drop)
                            .priority(s.priority())
                            .wait();
                    })
                    .wait();
                match sub {
                    Ok(sub) => self.relay = Some(sub),
                    Err(e) => eprintln!("ground relay: cannot subscribe to {}: {e}", self.key),
                }
            }
            (false, true) => self.relay = None,
            _ => {}
        }
    }
}
