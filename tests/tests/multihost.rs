//! The runtime across computers, simulated on this box by the user feature itself:
//! `mrfa fly partition-… --hosts netns:K --lockstep` (network namespaces on a bridge, a Zenoh
//! router per host with the shipped multi-host configs: QUIC, client certificates, access
//! control; modules round-robin). The scenarios cut hosts off the network and heal them on the
//! mission clock. Each flight must not crash, S1/S3/S4 must hold, cut-off modules rejoin under
//! the current epoch, and nothing is left behind: no namespace, process or shared memory. Needs
//! root (CI is); skipped with a message without.

use serde_json::Value;
use std::{
    process::{Command, Stdio},
    time::Duration,
};

#[macro_use]
mod common;
use common::*;

/// One flight across namespaces at a time. Two at once are two Zenoh meshes of 20 processes and
/// their routers on 2 vCPUs: partition-split (hex-19) beside partition-flap took over 900 s of
/// wall clock for 14 s of mission (CI, 2026-12-21, 1 of 4 runs; S1-S4 held, the watchdog fired;
/// alone it takes 5.5 min), so the tests ran into their own hang detector.
static ONE_FLIGHT: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Flies `scenario` across `hosts` namespaces in lockstep, with the wire recording if `record`
/// (it costs a netns flight a fifth of its wall clock: partition-flap took 62 against 51 s);
/// returns the summary and applied.csv.
fn fly_across(scenario: &str, hosts: usize, record: bool) -> Option<(Value, String, RunDir, String)> {
    if mrfa::netns::missing_privileges().is_some() {
        eprintln!("skipped: network namespaces need root and iproute2 (CI runs as root)");
        return None;
    }
    // A test that failed while holding it poisons it; the next flight is still alone.
    let _alone = ONE_FLIGHT.lock().unwrap_or_else(|e| e.into_inner());
    let name = unique("netns");
    let out = RunDir::new(&name);
    let mut cmd = Command::new(bin("mrfa"));
    cmd.args(["fly", scenario, "--lockstep", "--json", "--name", &name, "--hosts", &format!("netns:{hosts}"), "--out"])
        .arg(&out.0)
        .args(if record { &[][..] } else { &["--no-record"][..] })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let (child, _group) = spawn_group(&mut cmd, &name);
    let pid = child.id();
    let o = wait_with_watchdog(child, &name, Duration::from_secs(900));
    let left: Vec<String> = String::from_utf8_lossy(&Command::new("ip").args(["netns", "list"]).output().unwrap().stdout)
        .lines()
        .filter(|l| l.starts_with(&format!("mrfa-lab{pid}-")))
        .map(str::to_string)
        .collect();
    assert!(left.is_empty(), "namespaces left behind: {left:?}");
    assert!(o.status.success(), "mrfa fly {scenario} --hosts netns:{hosts}: {}", String::from_utf8_lossy(&o.stderr));
    let s: Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in ["S1", "S2", "S3", "S4"] {
        assert_eq!(s["invariants"][k], true, "{k}: {}", s["invariants"]["violations"]);
    }
    assert_eq!(s["crashed"], false, "{}", s["crash_reason"]);
    println!(
        "{scenario} across {hosts} hosts: tick latency p50 {} µs, p99 {} µs; elections {}; max error z {} m, φ {} rad, θ {} rad",
        s["tick_latency_us"]["p50"],
        s["tick_latency_us"]["p99"],
        s["elections"],
        s["tracking"]["max_abs_error"]["z"],
        s["tracking"]["max_abs_error"]["phi"],
        s["tracking"]["max_abs_error"]["theta"]
    );
    let applied = std::fs::read_to_string(out.0.join("applied.csv")).unwrap();
    Some((s, applied, out, name))
}

/// (module, epoch, fresh) of the setpoints of `ids` applied after `tick`.
fn applied_after(applied: &str, ids: &[u64], tick: u64) -> Vec<(u64, u64, bool)> {
    mrfa::plant_logs::parse_applied(applied, "applied.csv")
        .unwrap()
        .iter()
        .filter(|a| ids.contains(&(a.id as u64)) && a.tick > tick)
        .map(|a| (a.id as u64, a.epoch, a.fresh()))
        .collect()
}

#[test]
fn a_flapping_follower_host_is_reallocated_around_and_rejoins_each_time() {
    let _g = serial();
    // h3 carries modules 3 and 6 (MRFA-1 without them: ACAI 0.11, full control); cut 4.0-4.8 s,
    // …, 12.0-12.8 s.
    // The one recorded flight across hosts: the recorder reads every wire channel through
    // the routers (the other two judge the flight alone).
    let Some((s, applied, _out, name)) = fly_across("partition-flap", 3, true) else { return };
    assert_eq!(s["recording"]["wire_channels"], true, "the wire is recorded across hosts: {}", s["recording"]);
    let epochs: Vec<u64> = s["elections"].as_array().unwrap().iter().map(|e| e["epoch"].as_u64().unwrap()).collect();
    assert_eq!(epochs.len(), 1, "the leader kept leading through five cuts: {}", s["elections"]);
    assert_eq!(s["elections"][0]["leader"], 4);
    let cuts = s["actions"].as_array().unwrap().iter().filter(|a| a["kind"] == "cut" && a["ok"] == true).count();
    assert_eq!(cuts, 5, "five cuts executed: {}", s["actions"]);
    let back = applied_after(&applied, &[3, 6], 12_800);
    for id in [3, 6] {
        assert!(back.iter().any(|&(i, e, fresh)| i == id && e == epochs[0] && fresh), "module {id} rejoined after the last heal");
    }
    assert!(back.iter().all(|&(_, e, _)| e == epochs[0]), "a setpoint of another epoch after the heal");
    assert_nothing_left(&name);
}

#[test]
fn the_leaders_host_cut_off_mid_flight_fails_over_and_rejoins_under_the_newer_epoch() {
    let _g = serial();
    // h1 carries the leader #4 and #1 (without them: ACAI 0.04, full control); cut 5-8 s.
    let Some((s, applied, _out, name)) = fly_across("partition-leader", 3, false) else { return };
    let elections = s["elections"].as_array().unwrap();
    assert_eq!(elections[0]["leader"], 4);
    let after = elections.iter().find(|e| ![1, 4].contains(&e["leader"].as_u64().unwrap())).expect("the rest elected a leader of its own");
    assert_eq!(after["cause"], "partition", "{elections:?}");
    let t = after["t_s"].as_f64().unwrap();
    assert!((5.0..5.3).contains(&t), "the claim came {:.0} ms of mission time after the cut", (t - 5.0) * 1e3);
    let new_epoch = after["epoch"].as_u64().unwrap();
    assert!(new_epoch > elections[0]["epoch"].as_u64().unwrap(), "in a higher epoch: {elections:?}");
    assert_eq!(elections.len(), 2, "no other election: {elections:?}");
    let rejoined = applied_after(&applied, &[1, 4], 8_000);
    for id in [1, 4] {
        assert!(
            rejoined.iter().any(|&(i, e, fresh)| i == id && e >= new_epoch && fresh),
            "module {id} rejoined under the newer epoch after the heal at 8 s"
        );
    }
    // Until they hear the newer epoch they hold (their own fallback, stamped with the last epoch
    // they applied); a fresh setpoint of the old epoch would be the old leader commanding.
    let stale: Vec<_> = rejoined.iter().filter(|&&(_, e, fresh)| e < new_epoch && fresh).collect();
    assert!(stale.is_empty(), "old-epoch commands applied after the heal: {stale:?}");
    assert_nothing_left(&name);
}

#[test]
fn a_minority_of_four_or_more_cut_off_does_not_lead_and_rejoins_the_majoritys_epoch() {
    let _g = serial();
    // hex-19: h3 carries 3, 6, 9, 12, 15, 18 (not the leader #10); cut 5-8 s: 13 | 6. Under the
    // quorum rule the six may not claim (6 of 19 docked); under "live4" they did, and their
    // higher epoch took the whole array over at the heal (ARCHITECTURE.md §3).
    let Some((s, applied, _out, name)) = fly_across("partition-split", 3, false) else { return };
    let elections = s["elections"].as_array().unwrap();
    assert_eq!(elections.len(), 1, "only the first leader ever led: {elections:?}");
    assert_eq!(elections[0]["leader"], 10, "{elections:?}");
    let epoch = elections[0]["epoch"].as_u64().unwrap();
    let cut = [3, 6, 9, 12, 15, 18];
    let back = applied_after(&applied, &cut, 8_000);
    for id in cut {
        assert!(back.iter().any(|&(i, e, fresh)| i == id && e == epoch && fresh), "module {id} rejoined the leader's epoch");
    }
    let all = applied_after(&applied, &(1..=19).collect::<Vec<u64>>(), 0);
    assert!(all.iter().all(|&(_, e, _)| e == epoch), "a setpoint of another epoch was applied");
    assert_nothing_left(&name);
}

#[test]
fn a_partition_scenario_without_hosts_is_refused_naming_what_it_needs() {
    let name = unique("nohosts");
    let out = RunDir::new(&name);
    let o =
        Command::new(bin("mrfa")).args(["fly", "partition-leader", "--lockstep", "--name", &name, "--out"]).arg(&out.0).output().unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("cut of host leader at t = 5 s") && err.contains("--hosts netns:K"), "{err}");
    assert_nothing_left(&name);
}
