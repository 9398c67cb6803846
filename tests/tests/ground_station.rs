//! Third-party ground stations (issue 15 item 5): a Zenoh session with Zenoh's default settings
//! reads a running array through its ground endpoint without a stall, and the Python examples
//! (examples/python, written from docs/wire.md alone) decode its sensor frames over Zenoh and
//! iceoryx2. The Python tests need `MRFA_PYTHON`, an interpreter with eclipse-zenoh and iceoryx2
//! (`.ci/run` makes one); without it they say so and pass.

mod common;
use common::*;
use mrfa_shared::{
    codec::Codec,
    wire::{agent_to_all::Event, name_hash, plant_to_agent::SensorFrame},
};
use serde_json::Value;
use std::{
    collections::BTreeMap,
    path::{Path, PathBuf},
    process::Command,
    sync::{Arc, Mutex},
    time::{Duration, Instant},
};
use zenoh::Wait;

fn ground_endpoint(out: &RunDir) -> String {
    let p = out.0.join("ground-endpoint.txt");
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display())).trim().to_string()
}

fn stop(up: Up, name: &str) {
    send(up.child.id(), nix::sys::signal::Signal::SIGINT);
    let o = wait_with_watchdog(up.child, name, Duration::from_secs(20));
    assert!(o.status.success(), "launcher after SIGINT: {}", String::from_utf8_lossy(&o.stderr));
    assert_nothing_left(name);
}

/// Per key: frames received, the newest arrival, the longest gap between two arrivals.
#[derive(Default)]
struct Seen {
    frames: u64,
    last: Option<Instant>,
    longest_gap: Duration,
    first_bytes: Option<Vec<u8>>,
}

#[test]
fn a_session_with_zenohs_default_settings_reads_every_public_channel_on_the_ground_endpoint() {
    let _g = serial();
    let name = unique("ground");
    let out = RunDir::new(&name);
    let up = start_up("zenoh", &name, &out);
    let ep = ground_endpoint(&out);
    // What a third party writes: client mode, one endpoint, scouting off, nothing else.
    let mut c = zenoh::Config::default();
    for (k, v) in [
        ("mode", r#""client""#.to_string()),
        ("connect/endpoints", format!(r#"["{ep}"]"#)),
        ("scouting/multicast/enabled", "false".into()),
        ("scouting/gossip/enabled", "false".into()),
    ] {
        c.insert_json5(k, &v).unwrap();
    }
    let session = zenoh::open(c).wait().unwrap();
    let seen: Arc<Mutex<BTreeMap<&'static str, Seen>>> = Arc::default();
    let mut subs = Vec::new();
    for seg in ["sensors", "presence/*", "command", "motor/*", "events"] {
        let seen = seen.clone();
        let sub = session
            .declare_subscriber(format!("mrfa/{name}/{seg}"))
            .callback(move |s| {
                let now = Instant::now();
                let mut all = seen.lock().unwrap();
                let e = all.entry(seg).or_default();
                if let Some(last) = e.last {
                    e.longest_gap = e.longest_gap.max(now - last);
                }
                e.last = Some(now);
                e.frames += 1;
                if e.first_bytes.is_none() {
                    e.first_bytes = Some(s.payload().to_bytes().to_vec());
                }
            })
            .wait()
            .unwrap();
        subs.push(sub);
    }
    let alive = session.liveliness().get(format!("mrfa/{name}/alive/*")).wait().unwrap();
    let mut nodes = Vec::new();
    while let Ok(reply) = alive.recv_timeout(Duration::from_secs(2)) {
        match reply {
            Some(r) => nodes.extend(r.result().ok().map(|s| s.key_expr().as_str().rsplit('/').next().unwrap().to_string())),
            None => break,
        }
    }
    // Before the ground endpoint such a session, on the launcher's endpoint, stopped receiving
    // within 1-6 s in 9 of 9 runs (docs/wire.md, "Ground stations").
    std::thread::sleep(Duration::from_secs(15));
    let all = seen.lock().unwrap();
    let now = Instant::now();
    for seg in ["sensors", "presence/*", "command", "motor/*", "events"] {
        let e = all.get(seg).unwrap_or_else(|| panic!("nothing on {seg} in 15 s"));
        let silent = now - e.last.unwrap();
        if seg != "events" {
            // The 1 kHz streams: never a gap of a second, and still flowing at the end.
            assert!(e.frames > 500, "{seg}: {} frames in 15 s", e.frames);
            assert!(
                e.longest_gap < Duration::from_secs(1) && silent < Duration::from_secs(1),
                "{seg}: gap {:?}, silent {silent:?}",
                e.longest_gap
            );
        }
    }
    let frame = SensorFrame::decode(all["sensors"].first_bytes.as_ref().unwrap()).expect("a postcard sensor frame");
    assert_eq!(frame.header.array_hash, name_hash(&name));
    assert_eq!(frame.readings().len(), 6);
    Event::decode(all["events"].first_bytes.as_ref().unwrap()).expect("a postcard event");
    drop(all);
    nodes.sort();
    assert!(nodes.contains(&"launcher".to_string()) && nodes.contains(&"plant".to_string()), "mirrored liveliness: {nodes:?}");
    assert_eq!(nodes.iter().filter(|n| n.starts_with("agent-")).count(), 6, "mirrored liveliness: {nodes:?}");
    drop(subs);
    session.close().wait().unwrap();
    stop(up, &name);
}

fn python() -> Option<PathBuf> {
    match std::env::var_os("MRFA_PYTHON") {
        Some(p) => Some(PathBuf::from(p)),
        None => {
            eprintln!("MRFA_PYTHON is not set (an interpreter with eclipse-zenoh and iceoryx2; .ci/run makes one): not run");
            None
        }
    }
}

fn run_example(py: &Path, script: &str, args: &[&str]) -> Value {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/python");
    let o = Command::new(py).arg(dir.join(script)).args(args).args(["--summary", "--duration", "8"]).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{script} {args:?}: {}\n{stdout}\n{}", o.status, String::from_utf8_lossy(&o.stderr));
    let last = stdout.lines().last().unwrap_or_default();
    serde_json::from_str::<Value>(last).unwrap_or_else(|e| panic!("{script}: last line {last:?}: {e}"))["summary"].clone()
}

on_each_transport! {
    fn the_python_example_decodes_sensor_frames(t) {
        let Some(py) = python() else { return };
        let _g = serial();
        let name = unique("py");
        let out = RunDir::new(&name);
        let up = start_up(t, &name, &out);
        let s = if t == "zenoh" {
            let ep = ground_endpoint(&out);
            run_example(&py, "zenoh_sensors.py", &[&name, "--endpoint", &ep])
        } else {
            run_example(&py, "iceoryx2_sensors.py", &[&name])
        };
        let frames = s["sensors"].as_u64().unwrap();
        let span = s["last_tick"].as_u64().unwrap() - s["first_tick"].as_u64().unwrap() + 1;
        assert!(frames > 500, "{t}: {s}");
        // Every frame of the span but what a descheduled interpreter's buffer overflowed.
        assert!(frames as f64 >= 0.8 * span as f64, "{t}: {frames} frames of {span} ticks: {s}");
        assert_eq!(s["foreign"], 0, "{t}: {s}");
        if t == "zenoh" {
            assert_eq!(s["decode_errors"], 0, "{s}");
            assert!(s["longest_gap_s"].as_f64().unwrap() < 1.0, "{s}");
        }
        stop(up, &name);
    }
}
