//! The live view (issue 15 item 3): `mrfa up --view` serves the array as a Foxglove WebSocket
//! server; a plain WebSocket client speaking foxglove.websocket.v1 subscribes to the scene and
//! the sensor frames and decodes them.

mod common;
use common::*;
use serde_json::Value;
use std::{
    collections::HashMap,
    net::TcpStream,
    process::{Command, Stdio},
    time::{Duration, Instant},
};
use tungstenite::{Message, client::IntoClientRequest, stream::MaybeTlsStream};

type Ws = tungstenite::WebSocket<MaybeTlsStream<TcpStream>>;

fn next_text(ws: &mut Ws) -> Value {
    loop {
        match ws.read().unwrap() {
            Message::Text(t) => return serde_json::from_str(t.as_str()).unwrap(),
            Message::Ping(_) | Message::Pong(_) => {}
            other => panic!("expected a JSON text message, got {other:?}"),
        }
    }
}

on_each_transport! {
    fn a_websocket_client_subscribes_to_the_scene_and_sensors_and_decodes_them(t) {
        let _g = serial();
        let name = unique("view");
        let out = RunDir::new(&name);
        let mut args = vec!["up".to_string(), "mrfa-1".into(), "--name".into(), name.clone(), "--view".into(), "127.0.0.1:0".into(), "--transport".into(), t.into()];
        let mut tool = vec!["--transport".to_string(), t.to_string()];
        let _ports = (t == "zenoh").then(|| {
            let r = mrfa_shared::transport::ports::reserve_loopback_range(mrfa_shared::transport::ports::MESH_PORTS).unwrap();
            args.extend(["--zenoh-listen".into(), format!("tcp/127.0.0.1:{}", r.base)]);
            tool.extend(["--zenoh-connect".into(), format!("tcp/127.0.0.1:{}", r.base)]);
            r
        });
        let mut cmd = Command::new(bin("mrfa"));
        cmd.args(&args).arg("--out").arg(&out.0).stdout(Stdio::null()).stderr(Stdio::piped());
        let (child, _group) = spawn_group(&mut cmd, &name);
        wait_until_commanding(&name, &tool, Duration::from_secs(30));
        let url = std::fs::read_to_string(out.0.join("view-endpoint.txt")).unwrap().trim().to_string();
        assert!(url.starts_with("ws://127.0.0.1:") && !url.ends_with(":0"), "{url}");

        let mut req = url.as_str().into_client_request().unwrap();
        req.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.websocket.v1".parse().unwrap());
        let (mut ws, resp) = tungstenite::connect(req).unwrap();
        assert_eq!(resp.headers().get("sec-websocket-protocol").unwrap(), "foxglove.websocket.v1");
        let info = next_text(&mut ws);
        assert_eq!(info["op"], "serverInfo", "{info}");
        let adv = next_text(&mut ws);
        assert_eq!(adv["op"], "advertise", "{adv}");
        let id_of = |topic: &str| {
            adv["channels"].as_array().unwrap().iter().find(|c| c["topic"] == topic).unwrap_or_else(|| panic!("{topic} not advertised: {adv}"))["id"].as_u64().unwrap()
        };
        let (scene, sensors) = (id_of("/scene"), id_of("/sensors"));
        let sub = serde_json::json!({ "op": "subscribe", "subscriptions": [{ "id": 10, "channelId": scene }, { "id": 11, "channelId": sensors }] });
        ws.send(Message::text(sub.to_string())).unwrap();

        let mut got: HashMap<u32, (u64, Value)> = HashMap::new();
        let deadline = Instant::now() + Duration::from_secs(20);
        // Until a scene shows a module healthy (the first scenes of a run may show every module
        // lost: no presence heard yet within 50 ms of the scene's mission time).
        let healthy = |got: &HashMap<u32, (u64, Value)>| {
            got.get(&10).is_some_and(|(_, v)| v["entities"].as_array().is_some_and(|es| es.iter().any(|e| e["metadata"][0]["value"] == "healthy")))
        };
        while got.len() < 2 || got.values().any(|(n, _)| *n < 3) || !healthy(&got) {
            assert!(Instant::now() < deadline, "within 20 s: {:?}", got.iter().map(|(k, v)| (k, v.0, v.1.to_string().chars().take(300).collect::<String>())).collect::<Vec<_>>());
            let Message::Binary(b) = ws.read().unwrap() else { continue };
            assert_eq!(b[0], 0x01, "message data opcode");
            let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
            let log_time_ns = u64::from_le_bytes(b[5..13].try_into().unwrap());
            assert!(sub == 10 || sub == 11, "a subscription of ours: {sub}");
            assert!(log_time_ns > 0, "mission time");
            let v: Value = serde_json::from_slice(&b[13..]).unwrap();
            let e = got.entry(sub).or_insert((0, Value::Null));
            *e = (e.0 + 1, v);
        }
        let (_, scene_msg) = &got[&10];
        let entities = scene_msg["entities"].as_array().unwrap();
        assert_eq!(entities.len(), 6, "one prism per module: {scene_msg}");
        assert!(entities.iter().all(|e| e["metadata"][0]["key"] == "health"), "{scene_msg}");
        let (_, sensor_msg) = &got[&11];
        assert_eq!(sensor_msg["modules"].as_array().unwrap().len(), 6, "{sensor_msg}");
        eprintln!("scenes until one showed a healthy module: {}", got[&10].0);
        assert!(sensor_msg["tick"].as_u64().unwrap() > 0);
        // An unknown channel is refused with a status, and the stream goes on.
        ws.send(Message::text(r#"{"op":"subscribe","subscriptions":[{"id":12,"channelId":999}]}"#)).unwrap();
        let status = loop {
            if let Message::Text(t) = ws.read().unwrap() {
                break serde_json::from_str::<Value>(t.as_str()).unwrap();
            }
        };
        assert_eq!(status["op"], "status", "{status}");
        assert!(status["message"].as_str().unwrap().contains("999"), "{status}");
        ws.close(None).ok();
        drop(ws);

        send(child.id(), nix::sys::signal::Signal::SIGINT);
        let o = wait_with_watchdog(child, &name, Duration::from_secs(20));
        assert!(o.status.success(), "launcher after SIGINT: {}", String::from_utf8_lossy(&o.stderr));
        assert_nothing_left(&name);
    }
}
