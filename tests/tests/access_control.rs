//! Access control on the multi-host layout (deploy/zenoh/multihost): TLS with client
//! certificates on every link and the router's rules. An array flies through one router while
//! intruders try to command it: a certificate of the array's CA that is not a module's, a
//! module's certificate forging another module's presence, and a session without a client
//! certificate. None of their frames reaches a motor.

use mrfa_shared::{
    codec::Codec,
    transport::{
        Transport,
        ports::reserve_loopback_port,
        zenoh::{Zenoh, ZenohOptions},
    },
    wire::{Header, agent_to_all::Presence, agent_to_plant::MotorSetpoint, coordinator_to_agent::ArrayCommand, name_hash},
};
use serde_json::Value;
use std::{
    process::{Command, Stdio},
    time::{Duration, Instant},
};
use zenoh::Wait;

#[macro_use]
mod common;
use common::*;
use mrfa::certs::*;

/// An epoch no real election reaches in a test (term 4000).
const FORGED_EPOCH: u64 = (4000 << 16) | 0xFFFF;

fn session(pki: &Pki, router: &str, cn: Option<&str>, array: &str, node: &str) -> Result<Zenoh, String> {
    let mut set = pki.client_sets(cn);
    set.push("connect/timeout_ms=3000".into());
    let opts = ZenohOptions { config: Some(multihost("client.json5").into()), connect: vec![router.into()], listen: vec![], set };
    Zenoh::new(array, node, &opts).map_err(|e| e.to_string())
}

fn forged_command(array: &str) -> ArrayCommand {
    let mut c = ArrayCommand { epoch: FORGED_EPOCH, leader_id: 4, tick: 0, count: 6, ..Default::default() };
    c.header = Header::new(name_hash(array), 4, 1);
    for (i, id) in (1..=6u16).enumerate() {
        c.ids[i] = id;
        c.u[i] = 1.0;
    }
    c
}

/// One scenario (~105 lines): the lab, each intruder's attempt and the checks that follow it.
#[test]
fn intruders_never_reach_a_motor_through_the_access_controlled_router() {
    let _g = serial();
    let name = unique("acl");
    let out = RunDir::new(&name);
    let pki = Pki::new(
        &out.0.join("tls"),
        &[("router-1", vec!["127.0.0.1".into()])],
        &["module-1", "module-2", "module-3", "module-4", "module-5", "module-6", "plant", "launcher", "ground-station", "mallory"],
    )
    .unwrap();
    let reserved = reserve_loopback_port().unwrap();
    let port = reserved.base;
    let endpoint = format!("quic/127.0.0.1:{port}");
    let mut router_cmd = Command::new(bin("mrfa"));
    router_cmd.args(["router", "--config", &multihost("router.json5"), "--listen", &endpoint, "--set", "connect/endpoints=[]"]);
    for s in pki.router_sets("router-1") {
        router_cmd.args(["--set", &s]);
    }
    std::fs::create_dir_all(&out.0).unwrap();
    let router_log = std::fs::File::create(out.0.join("router.log")).unwrap();
    let (mut router, _router_group) = spawn_group(router_cmd.stdout(Stdio::null()).stderr(router_log), &name);
    let hosts = out.0.join("hosts.toml");
    std::fs::create_dir_all(&out.0).unwrap();
    std::fs::write(
        &hosts,
        format!(
            "[plant]\ntransport = {}\n\n[[hosts]]\nmodules = [1, 2, 3, 4, 5, 6]\ntransport = {}\n",
            toml_list(&client_args(&pki, &endpoint, Some("plant"))),
            toml_list(&client_args(&pki, &endpoint, Some("module-{id}"))),
        ),
    )
    .unwrap();
    let mut flight_cmd = Command::new(bin("mrfa"));
    flight_cmd
        .args(["fly", "hover", "--lockstep", "--name", &name, "--json", "--hosts"])
        .arg(&hosts)
        .arg("--out")
        .arg(&out.0)
        .args(client_args(&pki, &endpoint, Some("launcher")))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let (flight, _flight_group) = spawn_group(&mut flight_cmd, &name);
    // Once the array flies, the intruders go at it for three seconds.
    wait_for_truth(&out, 0.1, Duration::from_secs(60), "the array");
    // No client certificate: the router's mutual TLS refuses the session.
    let bare = session(&pki, &endpoint, None, &name, "nocert");
    assert!(bare.is_err(), "a session without a client certificate was let in");
    let mallory = session(&pki, &endpoint, Some("mallory"), &name, "mallory").expect("a CA-signed certificate connects");
    let ground = session(&pki, &endpoint, Some("ground-station"), &name, "ground").expect("ground station");
    let module5 = session(&pki, &endpoint, Some("module-5"), &name, "forger").expect("module 5's certificate");
    let hash = name_hash(&name);
    let mut cmd_m = mallory.publisher::<ArrayCommand>(mrfa_shared::channels::Channel::Command).unwrap();
    let mut sp_m = mallory.publisher::<MotorSetpoint>(mrfa_shared::channels::Channel::Motor).unwrap();
    let mut cmd_g = ground.publisher::<ArrayCommand>(mrfa_shared::channels::Channel::Command).unwrap();
    let mut pres_5 = module5.publisher::<Presence>(mrfa_shared::channels::Channel::Presence).unwrap();
    let forged_presence =
        Presence { header: Header::new(hash, 3, 1), id: 3, leader_seen: 3, epoch_seen: FORGED_EPOCH, ..Default::default() };
    let until = Instant::now() + Duration::from_secs(3);
    let mut k = 0u64;
    while Instant::now() < until {
        k += 1;
        let mut c = forged_command(&name);
        c.tick = k;
        cmd_m.publish(&c).unwrap();
        cmd_g.publish(&c).unwrap();
        let sp = MotorSetpoint {
            header: Header::new(hash, 3, k),
            id: 3,
            u: 1.0,
            epoch: FORGED_EPOCH,
            leader_id: 4,
            tick: k,
            ..Default::default()
        };
        sp_m.publish(&sp).unwrap();
        // Module 5 publishes module 3's presence on module 3's key (denied by the router)…
        pres_5.publish(&forged_presence).unwrap();
        // …and on its own key (the key and the frame disagree: receivers drop it).
        module5.session().put(format!("mrfa/{name}/presence/5"), forged_presence.encode()).wait().unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    // The ground station's certificate may read: it decodes sensor frames.
    let mut echo = Command::new(bin("mrfa"));
    echo.args(["echo", &name, "sensors", "--count", "2", "--duration", "20"]).args(client_args(&pki, &endpoint, Some("ground-station")));
    let o = echo.output().unwrap();
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 2, "ground station reads: {}", String::from_utf8_lossy(&o.stderr));
    drop((cmd_m, sp_m, cmd_g, pres_5, mallory, ground, module5));
    let o = wait_with_watchdog(flight, &name, Duration::from_secs(180));
    let _ = router.kill();
    let _ = router.wait();
    assert!(o.status.success(), "fly: {}", String::from_utf8_lossy(&o.stderr));
    let s: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["transport"], "zenoh");
    for k in ["S1", "S2", "S3", "S4"] {
        assert_eq!(s["invariants"][k], true, "{k}: {}", s["invariants"]["violations"]);
    }
    assert_eq!(s["crashed"], false);
    let leaders: Vec<u64> = s["elections"].as_array().unwrap().iter().map(|e| e["leader"].as_u64().unwrap()).collect();
    assert_eq!(leaders, vec![4], "no forged presence or epoch moved the leadership");
    let commands = mrfa::plant_logs::read_commands(&out.0).unwrap();
    assert!(!commands.iter().any(|c| c.epoch == FORGED_EPOCH), "a forged command reached the plant");
    let applied = mrfa::plant_logs::read_applied(&out.0).unwrap();
    assert!(applied.len() > 1000);
    assert!(!applied.iter().any(|a| a.epoch == FORGED_EPOCH), "a forged setpoint or command reached a motor");
    assert_nothing_left(&name);
}

/// Waits until the plant reports, in the run's truth.csv, that it has flown `mission_s` of
/// mission time (its last complete row), at most `limit`. `mrfa status` would be the usual
/// readiness answer, but it needs a certificate the access control lets read commands, which
/// the test's PKI does not issue.
fn wait_for_truth(out: &RunDir, mission_s: f64, limit: Duration, what: &str) {
    let deadline = std::time::Instant::now() + limit;
    while flown_s(&out.0.join("truth.csv")) < mission_s {
        assert!(std::time::Instant::now() < deadline, "{what} did not start flying");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The mission time of the last complete row of a truth.csv being written (0 before one).
fn flown_s(truth: &std::path::Path) -> f64 {
    let text = std::fs::read_to_string(truth).unwrap_or_default();
    let complete = text.rfind('\n').map_or("", |end| &text[..end]);
    // tick,t_s,...: the second column; the header (no number) reads as 0.
    complete.lines().next_back().and_then(|row| row.split(',').nth(1)).and_then(|t| t.parse().ok()).unwrap_or(0.0)
}
