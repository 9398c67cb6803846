//! Flight recordings: `mrfa record` taps a running array (`mrfa up`) over each transport
//! through its public channels only, and every `mrfa fly` run folder holds flight.mcap with
//! Foxglove's well-known schemas and the plant's truth, on mission time.

use serde_json::Value;
use std::{collections::BTreeMap, process::Command, time::Duration};

#[macro_use]
mod common;
use common::*;

/// Every message: topic, log time [ns], JSON.
type Messages = Vec<(String, u64, Value)>;

/// Messages per topic, and every message as JSON.
fn load(path: &std::path::Path) -> (BTreeMap<String, usize>, Messages) {
    let msgs = mrfa::recording::read(path).unwrap_or_else(|e| panic!("{e:#}"));
    let mut counts = BTreeMap::new();
    let parsed = msgs
        .into_iter()
        .map(|(topic, t, data)| {
            *counts.entry(topic.clone()).or_insert(0) += 1;
            let v: Value = serde_json::from_slice(&data).unwrap_or_else(|e| panic!("{topic} at {t} ns is not JSON: {e}"));
            (topic, t, v)
        })
        .collect();
    (counts, parsed)
}

on_each_transport! {
    fn record_taps_a_running_array_through_its_public_channels(t) {
        let _g = serial();
        let name = unique("rec");
        let out = RunDir::new(&name);
        let Up { child, tool_args, ports: _ports, group: _group } = start_up(t, &name, &out);
        let file = out.0.join("tap.mcap");
        let o = Command::new(bin("mrfa"))
            .args(["record", &name, "--duration", "2", "--out"])
            .arg(&file)
            .args(&tool_args)
            .output()
            .unwrap();
        assert!(o.status.success(), "mrfa record: {}", String::from_utf8_lossy(&o.stderr));
        let summary: Value = serde_json::from_slice(&o.stdout[o.stdout.iter().position(|&b| b == b'{').unwrap()..]).unwrap();
        send(child.id(), nix::sys::signal::Signal::SIGINT);
        let o = wait_with_watchdog(child, &name, Duration::from_secs(60));
        assert!(o.status.success(), "mrfa up after SIGINT: {}", String::from_utf8_lossy(&o.stderr));
        let (counts, msgs) = load(&file);
        for topic in ["/sensors", "/commands", "/setpoints", "/presence", "/motors", "/scene", "/estimate"] {
            assert!(counts.get(topic).is_some_and(|&n| n > 0), "{t}: no {topic} in {counts:?}");
        }
        assert_eq!(summary["messages"]["/sensors"].as_u64(), counts.get("/sensors").map(|&n| n as u64), "the summary counts what is in the file");
        // Two seconds at 1 kHz: most of the frames the plant published between the first and the
        // last recorded (a loaded machine's real-time plant publishes fewer: it never bursts to
        // catch up), each on its own mission time, ticks increasing.
        let sensors: Vec<(u64, &Value)> = msgs.iter().filter(|(tp, _, _)| tp == "/sensors").map(|(_, t, v)| (*t, v)).collect();
        let tick = |v: &Value| v["tick"].as_u64().unwrap();
        let span = tick(sensors.last().unwrap().1) - tick(sensors[0].1) + 1;
        // How far mission time gets in 2 s of wall clock is the machine's speed, not behaviour
        // (over Zenoh on 2 loaded vCPUs the real-time plant made 666 ticks in 2 s): a stretch of
        // the flight, complete, is.
        assert!(span >= 100, "{t}: the recording spans only {span} ticks of mission time in 2 s");
        assert!(sensors.len() as f64 >= 0.8 * span as f64, "{t}: {} of the {span} frames published meanwhile", sensors.len());
        for (ns, v) in &sensors {
            assert_eq!(*ns, (v["t_s"].as_f64().unwrap() * 1e9).round() as u64, "log time = mission time");
        }
        assert!(sensors.windows(2).filter(|w| w[1].1["tick"].as_u64() <= w[0].1["tick"].as_u64()).count() == 0, "{t}: ticks increase");
        let at = msgs.iter().rposition(|(tp, _, _)| tp == "/scene").unwrap();
        let scene = &msgs[at];
        // The leader then: the last command's (or election's) before the scene, in the order
        // the tap wrote them (a loaded machine may elect anew during the recording).
        let mut leader_then = None;
        for (tp, _, v) in &msgs[..at] {
            match tp.as_str() {
                "/commands" => leader_then = v["leader_id"].as_u64(),
                "/events" if v["kind"].as_u64() == Some(u64::from(u16::from(mrfa_shared::wire::agent_to_all::EventKind::Elected))) => leader_then = v["id"].as_u64(),
                _ => {}
            }
        }
        let leader_then = format!("module-{}", leader_then.expect("a command before the last scene"));
        let ids: Vec<&str> = scene.2["entities"].as_array().unwrap().iter().map(|e| e["id"].as_str().unwrap()).collect();
        assert_eq!(ids, ["module-1", "module-2", "module-3", "module-4", "module-5", "module-6"], "{t}: every module drawn");
        let leader = scene.2["entities"].as_array().unwrap().iter().find(|e| !e["spheres"].as_array().unwrap().is_empty()).unwrap();
        assert_eq!(leader["id"], leader_then.as_str(), "{t}: the leader is marked");
        assert_eq!(scene.2["entities"].as_array().unwrap().iter().filter(|e| !e["spheres"].as_array().unwrap().is_empty()).count(), 1, "{t}: one leader");
        assert_eq!(leader["triangles"][0]["points"].as_array().unwrap().len(), 72, "a hexagonal prism");
        drop(out);
        assert_nothing_left(&name);
    }
}

#[test]
fn every_flight_leaves_flight_mcap_with_foxglove_channels_and_the_truth() {
    let _g = serial();
    let name = unique("flightrec");
    let out = RunDir::new(&name);
    let s = fly(&["kill-follower", "--lockstep"], &name, &out);
    let file = out.0.join("flight.mcap");
    let (counts, msgs) = load(&file);
    assert_eq!(s["recording"]["wire_channels"], true);
    // The truth is complete: one /tracking per tick, /tf at 100 Hz.
    let ticks = s["ticks"].as_u64().unwrap() as usize;
    assert_eq!(counts["/tracking"], ticks);
    assert_eq!(counts["/tf"], ticks.div_ceil(10));
    for topic in ["/log", "/scene", "/sensors", "/setpoints", "/commands"] {
        assert!(counts.get(topic).is_some_and(|&n| n > 0), "no {topic}: {counts:?}");
    }
    assert!(msgs.windows(2).all(|w| w[0].1 <= w[1].1), "in log-time order");
    // The kill is in the log, as Foxglove's Log.
    assert!(msgs.iter().any(|(tp, _, v)| tp == "/log" && v["message"].as_str().unwrap().contains("kill")), "the kill is logged");
    let bytes = std::fs::read(&file).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("an indexed file");
    let schema = |topic: &str| summary.channels.values().find(|c| c.topic == topic).and_then(|c| c.schema.as_ref()).map(|s| s.name.clone());
    assert_eq!(schema("/tf").as_deref(), Some("foxglove.FrameTransform"));
    assert_eq!(schema("/scene").as_deref(), Some("foxglove.SceneUpdate"));
    assert_eq!(schema("/log").as_deref(), Some("foxglove.Log"));
    // The tap's own file is merged in and gone.
    assert!(!out.0.join("logs/wire.mcap").exists());
    println!("flight.mcap: {} bytes, {counts:?}, sensor frames missed {}", bytes.len(), s["recording"]["sensor_frames_missed"]);
    assert_nothing_left(&name);
}

/// `mrfa replay RUN --json EXTRA`: exit status and the comparison.
fn replay(run: &std::path::Path, extra: &[&str]) -> (Option<i32>, Value) {
    let o = Command::new(bin("mrfa")).arg("replay").arg(run).arg("--json").args(extra).output().unwrap();
    let v = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("replay {extra:?}: not JSON ({e}): {}", String::from_utf8_lossy(&o.stderr)));
    (o.status.code(), v)
}

on_each_transport! {
    fn a_lockstep_flight_replays_bit_identical_and_other_gains_show_where_it_differs(t) {
        let _g = serial();
        let name = unique("replay");
        let out = RunDir::new(&name);
        let s = fly_on(t, &["kill-leader", "--lockstep"], &name, &out);
        assert_flew(&s, 4, t);
        assert_nothing_left(&name);
        // Unchanged: every leader's coordinator (#4, then #1 after the kill, inheriting the
        // payload estimate and ramps) gives back its commands bit for bit.
        let (code, same) = replay(&out.0, &[]);
        assert_eq!(code, Some(0), "{t}: {same}");
        assert_eq!(same["identical"], true, "{t}: {same:#}");
        assert_eq!(same["first_difference_tick"], Value::Null);
        assert_eq!(f(&same["max_abs_u_difference"]), 0.0);
        assert_eq!(same["commands_not_journaled"], 0);
        let on_wire = same["commands_on_wire"].as_u64().unwrap();
        assert!(on_wire > 11_000 && same["commands"].as_u64().unwrap() >= on_wire, "{t}: {same}");
        let led: Vec<u64> = same["journals"].as_array().unwrap().iter().filter(|j| j["commands"].as_u64() > Some(0)).map(|j| j["module_id"].as_u64().unwrap()).collect();
        assert_eq!(led, [1, 4], "{t}: the journals that led");
        // Other gains: the commands differ from the first armed tick (arm_s = 0.5 s), by a
        // visible amount; another law too.
        let (code, other) = replay(&out.0, &["--gains", "table-iii"]);
        assert_eq!(code, Some(0), "{t}: a comparison with overrides is not a failure");
        assert_eq!(other["identical"], false);
        assert_eq!(other["first_difference_tick"], 500, "{t}: {other}");
        assert!(f(&other["max_abs_u_difference"]) > 0.01, "{t}: {other}");
        let (_, law) = replay(&out.0, &["--controller", "ref29"]);
        assert_eq!(law["identical"], false, "{t}: {law}");
        // A journal that lost its second half (cut mid-record) misses commands the plant saw:
        // the run no longer replays, and says why.
        let j = out.0.join("logs/agent-1.journal");
        let bytes = std::fs::read(&j).unwrap();
        // Five bytes into the record that spans the middle (its length and one byte of it).
        let mut at = 0;
        while at + 4 + (u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize) < bytes.len() / 2 {
            at += 4 + u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
        }
        std::fs::write(&j, &bytes[..at + 5]).unwrap();
        let (code, cut) = replay(&out.0, &[]);
        assert_eq!(code, Some(2), "{t}: {cut}");
        assert_eq!(cut["identical"], false);
        assert!(cut["commands_not_journaled"].as_u64() > Some(1000), "{t}: {cut}");
        assert!(cut["journals"][0]["cut_bytes"].as_u64() > Some(0), "{t}: {cut}");
        // A corrupt record is an error naming the file and the byte: the second record's kind
        // (a varint) overwritten with 0xff, which no record kind is.
        let mut bad = bytes.clone();
        let second = 4 + u32::from_le_bytes(bad[..4].try_into().unwrap()) as usize;
        bad[second + 4..second + 12].fill(0xff);
        std::fs::write(&j, &bad).unwrap();
        let o = Command::new(bin("mrfa")).arg("replay").arg(&out.0).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(&format!("logs/agent-1.journal: byte {second}:")), "{t}: {err}");
    }
}
