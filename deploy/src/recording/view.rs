//! The live view: `mrfa view NAME [--listen ADDR]` (and `mrfa up|fly --view [ADDR]`) serves the
//! tap's channels — the scene, the leader's estimate, the log, sensors, commands, setpoints,
//! presences, events, motors: what `flight.mcap` holds but the plant's truth — as a Foxglove
//! WebSocket server (subprotocol `foxglove.websocket.v1`, JSON messages), so Foxglove or
//! Lichtblick (Open connection → Foxglove WebSocket → ws://ADDR) watch the array fly.
//!
//! The tap runs on this thread as for a recording; each message goes to a broadcast queue; a
//! tokio runtime on another thread serves the clients. A client that falls behind loses the
//! oldest messages (counted in its log line), never slows the tap.

use super::{Sink, TOPICS, Topic, nanos, tap::Tap};
use anyhow::{Context, Result, bail};
use futures_util::{SinkExt, StreamExt};
use mrfa_shared::{params::ModuleParams, transport::any::TransportArgs};
use serde_json::{Value, json};
use std::{
    collections::HashMap,
    io::Write,
    path::Path,
    sync::{Arc, atomic::Ordering},
};
use tokio::sync::broadcast;
use tokio_tungstenite::tungstenite::{
    Message,
    handshake::server::{ErrorResponse, Request, Response},
    http::{HeaderValue, StatusCode},
};

/// The WebSocket subprotocol of Foxglove's live connections.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// Binary opcode of a message on a subscription.
pub const OP_MESSAGE_DATA: u8 = 0x01;
/// Messages a slow client may be behind before it loses the oldest.
const BACKLOG: usize = 4096;

/// The channels the live view serves: the tap's (the true pose and the tracking need the
/// plant's logs, which exist only after the flight).
fn live_topics() -> Vec<(u32, &'static Topic)> {
    TOPICS.iter().filter(|t| **t != super::TF && **t != super::TRACKING).enumerate().map(|(i, t)| (i as u32 + 1, t)).collect()
}

/// One message for the clients: channel id, log time [ns], JSON bytes.
#[derive(Debug, Clone)]
struct Outgoing {
    channel: u32,
    log_time_ns: u64,
    data: Arc<Vec<u8>>,
}

/// The tap's sink: every message to the broadcast queue.
struct Live {
    ids: HashMap<&'static str, u32>,
    tx: broadcast::Sender<Outgoing>,
}

impl Sink for Live {
    fn log(&mut self, topic: &Topic, t_s: f64, msg: &Value) -> Result<()> {
        // No client connected: nothing to serialize for (the view is one more process on the
        // array's machine).
        if self.tx.receiver_count() == 0 {
            return Ok(());
        }
        if let Some(&channel) = self.ids.get(topic.name) {
            // A client gone meanwhile: nothing to send to (not an error).
            let _ = self.tx.send(Outgoing { channel, log_time_ns: nanos(t_s), data: Arc::new(serde_json::to_vec(msg)?) });
        }
        Ok(())
    }
}

/// The `advertise` message of every live channel.
pub fn advertise() -> Value {
    let channels: Vec<Value> = live_topics()
        .into_iter()
        .map(|(id, t)| {
            json!({ "id": id, "topic": t.name, "encoding": "json", "schemaName": t.schema, "schema": t.schema_json, "schemaEncoding": "jsonschema" })
        })
        .collect();
    json!({ "op": "advertise", "channels": channels })
}

/// A binary message-data frame: opcode, subscription id, log time, payload.
pub fn message_data(subscription: u32, log_time_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut b = Vec::with_capacity(13 + payload.len());
    b.push(OP_MESSAGE_DATA);
    b.extend_from_slice(&subscription.to_le_bytes());
    b.extend_from_slice(&log_time_ns.to_le_bytes());
    b.extend_from_slice(payload);
    b
}

/// A client's request, as far as this server acts on it: channel id per subscription id.
fn apply_request(text: &str, subs: &mut HashMap<u32, u32>) -> Result<()> {
    let v: Value = serde_json::from_str(text).context("not JSON")?;
    match v["op"].as_str() {
        Some("subscribe") => {
            for s in v["subscriptions"].as_array().context("subscribe without subscriptions")? {
                let (Some(id), Some(ch)) = (s["id"].as_u64(), s["channelId"].as_u64()) else {
                    bail!("subscription {s}: needs id and channelId")
                };
                if !live_topics().iter().any(|(c, _)| u64::from(*c) == ch) {
                    bail!("subscription {id}: no channel {ch}");
                }
                subs.insert(id as u32, ch as u32);
            }
        }
        Some("unsubscribe") => {
            for id in v["subscriptionIds"].as_array().context("unsubscribe without subscriptionIds")? {
                subs.remove(&(id.as_u64().unwrap_or(u64::MAX) as u32));
            }
        }
        // Capabilities this server does not advertise (parameters, services, publishing).
        other => bail!("op {other:?} is not served"),
    }
    Ok(())
}

async fn serve_client(stream: tokio::net::TcpStream, mut rx: broadcast::Receiver<Outgoing>, array: String) -> Result<()> {
    let peer = stream.peer_addr()?;
    #[allow(clippy::result_large_err)] // the handshake callback's signature is tungstenite's
    let pick = |req: &Request, mut resp: Response| -> Result<Response, ErrorResponse> {
        let offered = req
            .headers()
            .get_all("sec-websocket-protocol")
            .iter()
            .filter_map(|h| h.to_str().ok())
            .any(|h| h.split(',').any(|p| p.trim() == SUBPROTOCOL));
        if !offered {
            let mut e = ErrorResponse::new(Some(format!("this server speaks the {SUBPROTOCOL} subprotocol only")));
            *e.status_mut() = StatusCode::BAD_REQUEST;
            return Err(e);
        }
        resp.headers_mut().insert("sec-websocket-protocol", HeaderValue::from_static(SUBPROTOCOL));
        Ok(resp)
    };
    let ws = tokio_tungstenite::accept_hdr_async(stream, pick).await.with_context(|| format!("handshake with {peer}"))?;
    let (mut out, mut inc) = ws.split();
    let info = json!({ "op": "serverInfo", "name": format!("mrfa {array}"), "capabilities": [], "supportedEncodings": [], "metadata": {}, "sessionId": format!("{}", std::process::id()) });
    out.send(Message::text(info.to_string())).await?;
    out.send(Message::text(advertise().to_string())).await?;
    let mut subs: HashMap<u32, u32> = HashMap::new();
    let mut lost = 0u64;
    loop {
        tokio::select! {
            m = inc.next() => match m {
                Some(Ok(Message::Text(t))) => {
                    if let Err(e) = apply_request(t.as_str(), &mut subs) {
                        let status = json!({ "op": "status", "level": 1, "message": format!("{e:#}") });
                        out.send(Message::text(status.to_string())).await?;
                    }
                }
                Some(Ok(Message::Close(_))) | None => break,
                Some(Ok(_)) => {}
                Some(Err(e)) => return Err(e.into()),
            },
            o = rx.recv() => match o {
                Ok(o) => {
                    for (&sub, _) in subs.iter().filter(|(_, ch)| **ch == o.channel) {
                        out.send(Message::binary(message_data(sub, o.log_time_ns, &o.data))).await?;
                    }
                }
                Err(broadcast::error::RecvError::Lagged(n)) => lost += n,
                Err(broadcast::error::RecvError::Closed) => break,
            },
        }
    }
    eprintln!("view: {peer} left ({lost} messages lost behind)");
    Ok(())
}

/// Serves the live view of `array` on `listen` until the array stops or Ctrl-C; writes the
/// bound address (`ws://HOST:PORT`) to `endpoint_file` and stdout before `ready`.
pub fn view(array: &str, listen: &str, targs: &TransportArgs, endpoint_file: Option<&Path>) -> Result<()> {
    let shutdown = mrfa_shared::shutdown_on_signals()?;
    let (t, _) = crate::live::open_running(array, "view", targs)?;
    let mut tap = Tap::open(&t, array, ModuleParams::default().side_m)?;
    let listener = std::net::TcpListener::bind(listen).with_context(|| format!("--view {listen}: cannot listen"))?;
    listener.set_nonblocking(true)?;
    let url = format!("ws://{}", listener.local_addr()?);
    let (tx, _) = broadcast::channel(BACKLOG);
    let mut live = Live { ids: live_topics().into_iter().map(|(id, t)| (t.name, id)).collect(), tx: tx.clone() };
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let name = array.to_string();
    let server = std::thread::Builder::new().name("view-server".into()).spawn(move || {
        rt.block_on(async move {
            let listener = tokio::net::TcpListener::from_std(listener)?;
            loop {
                let (stream, _) = listener.accept().await?;
                let (rx, array) = (tx.subscribe(), name.clone());
                tokio::spawn(async move {
                    if let Err(e) = serve_client(stream, rx, array).await {
                        eprintln!("view: client: {e:#}");
                    }
                });
            }
            #[allow(unreachable_code)]
            Ok::<(), anyhow::Error>(())
        })
    })?;
    if let Some(p) = endpoint_file {
        std::fs::write(p, format!("{url}\n")).with_context(|| format!("cannot write {}", p.display()))?;
    }
    println!("view: {url} (Foxglove or Lichtblick: Open connection → Foxglove WebSocket)");
    println!("realtime: normal scheduling (an observer, never raised)");
    println!("ready");
    std::io::stdout().flush()?;
    tap.follow(&t, array, "view", &mut live, || !shutdown.load(Ordering::Relaxed) && !server.is_finished())?;
    if server.is_finished() {
        return match server.join() {
            Ok(Err(e)) => Err(e.context(format!("the view server on {url} stopped"))),
            _ => bail!("the view server on {url} stopped"),
        };
    }
    // The server thread ends with the process.
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn message_data_is_opcode_subscription_time_payload() {
        let b = message_data(7, 0x0102_0304_0506_0708, b"{}");
        assert_eq!(b[0], OP_MESSAGE_DATA);
        assert_eq!(u32::from_le_bytes(b[1..5].try_into().unwrap()), 7);
        assert_eq!(u64::from_le_bytes(b[5..13].try_into().unwrap()), 0x0102_0304_0506_0708);
        assert_eq!(&b[13..], b"{}");
    }

    #[test]
    fn subscriptions_name_advertised_channels_and_bad_requests_are_refused() {
        let mut subs = HashMap::new();
        apply_request(r#"{"op":"subscribe","subscriptions":[{"id":3,"channelId":1},{"id":4,"channelId":2}]}"#, &mut subs).unwrap();
        assert_eq!(subs, HashMap::from([(3, 1), (4, 2)]));
        apply_request(r#"{"op":"unsubscribe","subscriptionIds":[3]}"#, &mut subs).unwrap();
        assert_eq!(subs, HashMap::from([(4, 2)]));
        let e = apply_request(r#"{"op":"subscribe","subscriptions":[{"id":5,"channelId":999}]}"#, &mut subs).unwrap_err();
        assert!(format!("{e}").contains("no channel 999"), "{e}");
        assert!(apply_request(r#"{"op":"advertise"}"#, &mut subs).is_err());
        assert!(apply_request("not json", &mut subs).is_err());
        assert_eq!(subs.len(), 1, "a refused request changes nothing");
    }

    #[test]
    fn the_scene_and_sensors_are_advertised_with_their_schemas() {
        let a = advertise();
        let chans = a["channels"].as_array().unwrap();
        let scene = chans.iter().find(|c| c["topic"] == "/scene").unwrap();
        assert_eq!(scene["schemaName"], "foxglove.SceneUpdate");
        assert_eq!(scene["encoding"], "json");
        assert!(chans.iter().any(|c| c["topic"] == "/sensors"));
        assert!(!chans.iter().any(|c| c["topic"] == "/tf"), "the true pose is not live");
        let ids: std::collections::BTreeSet<u64> = chans.iter().map(|c| c["id"].as_u64().unwrap()).collect();
        assert_eq!(ids.len(), chans.len(), "unique channel ids");
    }
}
