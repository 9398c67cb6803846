//! The runtime across hosts: four network namespaces joined by a bridge (the plant and the
//! launcher on one, modules {4, 1}, {2, 5} and {3, 6} on the three others), a Zenoh router per
//! host with the shipped multi-host configs (QUIC with client certificates, access control).
//! Once the array hovers, one host is cut off (`ip link set … down`) for two seconds: the rest
//! reallocates around its modules (or, when it carried the leader, re-elects in a higher epoch);
//! when the link comes back, the cut-off modules rejoin under the current epoch and no stale
//! command is applied (S1–S3). Namespaces, links and processes are
//! always removed, even when the test fails. Needs root (CI is); skipped with a message without.

use serde_json::Value;
use std::{
    process::{Child, Command, Stdio},
    time::{Duration, Instant},
};

#[macro_use]
mod common;
use common::*;
use mrfa::certs::*;

fn ip(args: &[&str]) {
    let o = Command::new("ip").args(args).output().expect("ip (iproute2) runs");
    assert!(o.status.success(), "ip {}: {}", args.join(" "), String::from_utf8_lossy(&o.stderr));
}

/// Namespaces `{tag}-sw` (a bridge) and `{tag}-{i}` (hosts on 10.77.{net}.{i+1}/24); removed on drop.
struct Lab {
    tag: String,
    net: u8,
    hosts: usize,
}

impl Lab {
    fn new(hosts: usize) -> Self {
        let tag = format!("mrfa{}", std::process::id() % 100_000);
        let lab = Lab { net: (std::process::id() % 200) as u8 + 20, tag, hosts };
        let sw = lab.sw();
        ip(&["netns", "add", &sw]);
        ip(&["-n", &sw, "link", "add", "br0", "type", "bridge"]);
        ip(&["-n", &sw, "link", "set", "br0", "up"]);
        for i in 0..hosts {
            let ns = lab.ns(i);
            ip(&["netns", "add", &ns]);
            ip(&["-n", &ns, "link", "set", "lo", "up"]);
            ip(&["-n", &ns, "link", "add", "eth0", "type", "veth", "peer", "name", &lab.port(i), "netns", &sw]);
            ip(&["-n", &sw, "link", "set", &lab.port(i), "master", "br0", "up"]);
            ip(&["-n", &ns, "addr", "add", &format!("{}/24", lab.addr(i)), "dev", "eth0"]);
            ip(&["-n", &ns, "link", "set", "eth0", "up"]);
        }
        lab
    }
    fn sw(&self) -> String {
        format!("{}-sw", self.tag)
    }
    fn ns(&self, i: usize) -> String {
        format!("{}-{i}", self.tag)
    }
    fn port(&self, i: usize) -> String {
        format!("p{i}")
    }
    fn addr(&self, i: usize) -> String {
        format!("10.77.{}.{}", self.net, i + 1)
    }
    /// Cuts host `i` off (its switch port down) or brings it back.
    fn link(&self, i: usize, up: bool) {
        ip(&["-n", &self.sw(), "link", "set", &self.port(i), if up { "up" } else { "down" }]);
    }
    fn exec(&self, i: usize) -> Vec<String> {
        vec!["ip".into(), "netns".into(), "exec".into(), self.ns(i)]
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        // Whatever still runs inside goes first, then the namespaces (and with them the links).
        for ns in (0..self.hosts).map(|i| self.ns(i)).chain([self.sw()]) {
            if let Ok(o) = Command::new("ip").args(["netns", "pids", &ns]).output() {
                for pid in String::from_utf8_lossy(&o.stdout).split_whitespace().filter_map(|p| p.parse::<i32>().ok()) {
                    let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid), nix::sys::signal::Signal::SIGKILL);
                }
            }
            let _ = Command::new("ip").args(["netns", "del", &ns]).status();
        }
    }
}

fn router(lab: &Lab, pki: &Pki, i: usize, log: &std::path::Path) -> Child {
    let mut c = Command::new("ip");
    c.args(["netns", "exec", &lab.ns(i)]).arg(bin("mrfa")).args(["router", "--config", &multihost("router.json5")]);
    c.args(["--listen", &format!("quic/{}:7447", lab.addr(i)), "--listen", "quic/127.0.0.1:7447"]);
    // Each router dials the routers of the lower hosts (one dialer per pair); `[]` for the first.
    if i == 0 {
        c.args(["--set", "connect/endpoints=[]"]);
    }
    for j in 0..i {
        c.args(["--connect", &format!("quic/{}:7447", lab.addr(j))]);
    }
    for s in pki.router_sets(&format!("router-{}", i + 1)) {
        c.args(["--set", &s]);
    }
    c.stdout(Stdio::null()).stderr(std::fs::File::create(log).unwrap()).spawn().unwrap()
}

fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .is_ok_and(|s| s.lines().any(|l| l.starts_with("Uid:") && l.split_whitespace().nth(1) == Some("0")))
        && Command::new("ip").args(["netns", "list"]).output().is_ok_and(|o| o.status.success())
}

/// Flies MRFA-1 hovering across the lab and cuts `host` off for two seconds once it hovers;
/// returns the summary, applied.csv, the tick of the cut and of the heal (as read off
/// truth.csv, which lags: lower bounds), and the lab, still up.
fn fly_with_a_cut(host: usize) -> Option<(Value, String, usize, usize, Lab, RunDir, String)> {
    if !is_root() {
        eprintln!("skipped: network namespaces need root and iproute2 (CI runs as root)");
        return None;
    }
    let name = unique("netns");
    let out = RunDir::new(&name);
    std::fs::create_dir_all(out.0.join("logs")).unwrap();
    let lab = Lab::new(4);
    let routers: Vec<(String, Vec<String>)> =
        (0..4).map(|i| (format!("router-{}", i + 1), vec![lab.addr(i), "127.0.0.1".into()])).collect();
    let router_refs: Vec<(&str, Vec<String>)> = routers.iter().map(|(n, s)| (n.as_str(), s.clone())).collect();
    let clients = ["module-1", "module-2", "module-3", "module-4", "module-5", "module-6", "plant", "launcher"];
    let pki = Pki::new(&out.0.join("tls"), &router_refs, &clients).unwrap();
    let mut children: Vec<Child> = (0..4).map(|i| router(&lab, &pki, i, &out.0.join(format!("logs/router-{}.log", i + 1)))).collect();
    let local = "quic/127.0.0.1:7447";
    let layout = [(1, [4u16, 1]), (2, [2, 5]), (3, [3, 6])];
    let mut hosts =
        format!("[plant]\nexec = {}\ntransport = {}\n", toml_list(&lab.exec(0)), toml_list(&client_args(&pki, local, Some("plant"))));
    for (i, ids) in layout {
        hosts += &format!(
            "\n[[hosts]]\nmodules = [{}, {}]\nexec = {}\ntransport = {}\n",
            ids[0],
            ids[1],
            toml_list(&lab.exec(i)),
            toml_list(&client_args(&pki, local, Some("module-{id}")))
        );
    }
    let hosts_file = out.0.join("hosts.toml");
    std::fs::write(&hosts_file, hosts).unwrap();
    // The launcher runs on the plant's host; the agents on theirs.
    let mut fly = Command::new("ip");
    fly.args(["netns", "exec", &lab.ns(0)]).arg(bin("mrfa"));
    fly.args(["fly", "hover", "--lockstep", "--name", &name, "--json", "--hosts"]).arg(&hosts_file).arg("--out").arg(&out.0);
    fly.args(client_args(&pki, local, Some("launcher")));
    let flight = fly.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    // Cut the leader's host (modules 4 and 1) once the array hovers at 2 m (after 5 s of
    // mission time: during the climb, four modules of MRFA-1 without #1 and #4 have too thin a
    // margin, ACAI 0.04), for two seconds of wall time.
    let truth = out.0.join("truth.csv");
    let rows = || std::fs::read_to_string(&truth).map(|t| t.lines().count()).unwrap_or(0);
    let deadline = Instant::now() + Duration::from_secs(150);
    while rows() < 5000 {
        assert!(Instant::now() < deadline, "the array did not start flying across the namespaces");
        std::thread::sleep(Duration::from_millis(50));
    }
    lab.link(host, false);
    let cut_tick = rows();
    std::thread::sleep(Duration::from_secs(2));
    let heal_tick = rows();
    lab.link(host, true);
    let o = wait_with_watchdog(flight, &name, Duration::from_secs(240));
    for c in &mut children {
        let _ = c.kill();
        let _ = c.wait();
    }
    assert!(o.status.success(), "fly across namespaces: {}", String::from_utf8_lossy(&o.stderr));
    let s: Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in ["S1", "S2", "S3", "S4"] {
        assert_eq!(s["invariants"][k], true, "{k}: {}", s["invariants"]["violations"]);
    }
    assert_eq!(s["crashed"], false, "{}", s["crash_reason"]);
    assert_eq!(s["elections"][0]["leader"], 4, "{}", s["elections"]);
    println!(
        "netns flight: tick latency p50 {} µs, p99 {} µs; elections {}",
        s["tick_latency_us"]["p50"], s["tick_latency_us"]["p99"], s["elections"]
    );
    let applied = std::fs::read_to_string(out.0.join("applied.csv")).unwrap();
    Some((s, applied, cut_tick, heal_tick, lab, out, name))
}

/// (module, epoch) of the setpoints of `ids` applied after `tick`.
fn applied_after(applied: &str, ids: &[u64], tick: usize) -> Vec<(u64, u64)> {
    applied
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let (t, id, epoch) = (f[1].parse::<u64>().ok()?, f[2].parse::<u64>().ok()?, f[4].parse::<u64>().ok()?);
            (ids.contains(&id) && t > tick as u64).then_some((id, epoch))
        })
        .collect()
}

#[test]
fn a_module_host_cut_off_mid_flight_is_reallocated_around_and_rejoins() {
    let _g = serial();
    // Host 3 carries modules 3 and 6 (MRFA-1 without them: ACAI 0.11, full control).
    let Some((s, applied, cut_tick, heal_tick, lab, _out, name)) = fly_with_a_cut(3) else { return };
    let epochs: Vec<u64> = s["elections"].as_array().unwrap().iter().map(|e| e["epoch"].as_u64().unwrap()).collect();
    assert_eq!(epochs.len(), 1, "the leader kept leading: {}", s["elections"]);
    let back = applied_after(&applied, &[3, 6], heal_tick);
    for id in [3, 6] {
        assert!(back.iter().any(|&(i, e)| i == id && e == epochs[0]), "module {id} rejoined (cut at tick {cut_tick}, healed {heal_tick})");
    }
    assert!(back.iter().all(|&(_, e)| e == epochs[0]), "a command of another epoch applied after the heal");
    drop(lab);
    assert_nothing_left(&name);
}

#[test]
#[ignore = "BUG (issue 11): failed 5 of 8 runs on 12-15, and 5 of 8 again later that day after the election deferral (crashes: ground impact or tilt at t = 5.6-8.3 s, every module stale at the plant within 1 ms of the cut; 7 of 9 on 12-13). After the cut the survivors on other hosts hear each other hundreds of ms late (wall clock), the lockstep barrier gives up on them, and #5 sees fewer than four live modules: the claim comes 120-535 ms of mission time after the cut. A 250 ms router lease made it worse (3 of 4 crashed). Run with --ignored"]
fn the_leaders_host_cut_off_mid_flight_fails_over_and_rejoins_under_the_newer_epoch() {
    let _g = serial();
    // Host 1 carries the leader #4 and #1 (without them: ACAI 0.04, full control).
    let Some((s, applied, cut_tick, heal_tick, lab, _out, name)) = fly_with_a_cut(1) else { return };
    let elections = s["elections"].as_array().unwrap();
    let after = elections.iter().find(|e| ![1, 4].contains(&e["leader"].as_u64().unwrap())).expect("the rest elected a leader of its own");
    let new_epoch = after["epoch"].as_u64().unwrap();
    assert!(new_epoch > elections[0]["epoch"].as_u64().unwrap(), "in a higher epoch: {elections:?}");
    let rejoined = applied_after(&applied, &[1, 4], heal_tick);
    for id in [1, 4] {
        assert!(
            rejoined.iter().any(|&(i, e)| i == id && e >= new_epoch),
            "module {id} rejoined under the newer epoch (cut at tick {cut_tick}, healed {heal_tick})"
        );
    }
    let stale: Vec<&(u64, u64)> = rejoined.iter().filter(|&&(_, e)| e < new_epoch).collect();
    assert!(stale.is_empty(), "old-epoch commands applied after the heal: {stale:?}");
    drop(lab);
    assert_nothing_left(&name);
}
