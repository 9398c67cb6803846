//! Reconfiguration in flight, as real processes in lockstep (deterministic on the mission
//! clock): one test per shipped scenario, the soak with three seeds, the refusals of attach
//! and detach, a restarted agent, a leader that leaves, and the live CLI against `mrfa up`.
//! Every test checks S1–S3 from the plant's log, no crash, its excursion bounds, and that
//! nothing is left behind.

use serde_json::Value;
use std::{process::Command, time::Duration};

#[macro_use]
mod common;
use common::*;

/// Flies `scenario` in lockstep and checks what every run must satisfy.
fn fly_scenario(t: &str, scenario: &str, tag: &str, extra: &[&str]) -> Value {
    let name = unique(tag);
    fly_in(t, scenario, &name, extra, &RunDir::new(&name))
}

/// The same as instance `name` into `out` (kept by the caller to read the logs), without the
/// wire recording (`--no-record`): these tests judge the mission from the plant's logs, and over
/// Zenoh the recording path (the launcher's ground relay and the recorder process) costs as
/// much CPU as the flight itself (kill-follower: 27 against 14 s of CPU, 15 against 8.4 s of
/// wall clock). The flagship flies as the user runs it, recorder included ([`fly_recorded`]);
/// tests/recording.rs judges the recording.
fn fly_in(t: &str, scenario: &str, name: &str, extra: &[&str], out: &RunDir) -> Value {
    let mut args = extra.to_vec();
    args.push("--no-record");
    fly_recorded(t, scenario, name, &args, out)
}

/// [`fly_in`] with the wire recording, as `mrfa fly` runs by default.
fn fly_recorded(t: &str, scenario: &str, name: &str, extra: &[&str], out: &RunDir) -> Value {
    let mut args = vec![scenario, "--lockstep", "--transport", t];
    args.extend_from_slice(extra);
    let s = fly(&args, name, out);
    assert_eq!(s["crashed"], false, "{scenario}: crashed: {}", s["crash_reason"]);
    for k in ["S1", "S2", "S3", "S4"] {
        assert_eq!(s["invariants"][k], true, "{scenario}: {k} broken: {}", s["invariants"]["violations"]);
    }
    assert_eq!(s["spurious_elections"], 0, "{scenario}: an election nothing explains: {}", s["elections"]);
    assert_eq!(s["false_fault_verdicts"], 0, "{scenario}: a motor verdict nothing explains: {}", s["motor_verdicts"]);
    assert_nothing_left(name);
    s
}

fn events(s: &Value) -> &Vec<Value> {
    s["events"].as_array().expect("events")
}

/// The cause of each election, in order.
fn causes(s: &Value) -> Vec<&str> {
    s["elections"].as_array().unwrap().iter().map(|e| e["cause"].as_str().unwrap()).collect()
}

fn elections(s: &Value) -> Vec<(u64, u64)> {
    s["elections"].as_array().unwrap().iter().map(|e| (e["leader"].as_u64().unwrap(), e["term"].as_u64().unwrap())).collect()
}

/// Every executed event stays within `cm` and `deg` in the 2 s after it.
fn assert_excursions(s: &Value, cm: f64, deg: f64, what: &str) {
    for e in events(s) {
        let z = f(&e["max_altitude_excursion_m"]) * 100.0;
        let a = f(&e["max_attitude_excursion_deg"]);
        assert!(z <= cm && a <= deg, "{what}: {} #{} at {}: {z:.2} cm, {a:.2}° (bounds {cm} cm, {deg}°)", e["kind"], e["id"], e["t_s"]);
    }
}

on_each_transport! {
    fn a_killed_follower_is_dropped_by_transport_liveliness_and_its_mass_kept(t) {
        let _g = serial();
        let s = fly_scenario(t, "kill-follower", "kf", &[]);
        let e = &events(&s)[0];
        assert_eq!((e["kind"].as_str(), e["id"].as_u64(), e["ok"].as_bool()), (Some("kill"), Some(1), Some(true)));
        assert!(f(&e["detection_ms"]) < 12.0, "SIGKILL detected through liveliness, before the 12 ms staleness: {e}");
        assert!(e["failover_ms"].is_null(), "a follower: no failover");
        assert!(e["control"].as_str().unwrap().starts_with("full control"), "{e}");
        assert_eq!(elections(&s), vec![(4, 1)], "the leader stays");
        assert_excursions(&s, 1.0, 1.0, "kill-follower");
    }
}

on_each_transport! {
    fn a_killed_leader_fails_over_to_the_next_most_central_module_in_a_higher_epoch(t) {
        let _g = serial();
        let s = fly_scenario(t, "kill-leader", "kl", &[]);
        assert_eq!(elections(&s), vec![(4, 1), (1, 2)], "#1 is next most central (tie with #5: lowest id)");
        assert_eq!(causes(&s), ["start", "leader killed"]);
        let e = &events(&s)[0];
        assert!(!e["failover_ms"].is_null() && f(&e["failover_ms"]) <= 20.0, "{e}");
        assert_excursions(&s, 1.0, 1.0, "kill-leader");
    }
}

on_each_transport! {
    fn a_hung_leader_is_replaced_and_rejoins_as_a_follower_when_it_resumes(t) {
        let _g = serial();
        let name = unique("hl");
        let out = RunDir::new(&name);
        let s = fly_in(t, "hang-leader", &name, &[], &out);
        assert_eq!(elections(&s), vec![(4, 1), (1, 2)], "no election after the resume: #4 follows");
        assert_eq!(causes(&s), ["start", "leader hung"]);
        // The resumed #4 never commanded again with its old epoch (the plant logs every command).
        let old_epoch = s["elections"][0]["epoch"].as_u64().unwrap();
        let commands = mrfa::plant_logs::read_commands(&out.0).unwrap();
        let late_old: Vec<_> = commands.iter().filter(|c| c.tick >= 5000 && c.epoch == old_epoch).collect();
        assert!(late_old.is_empty(), "commands of the old epoch after the hang: {:?}", &late_old[..late_old.len().min(3)]);
        assert_eq!(s["invariants"]["stale_epoch_commands"], 0, "mrfa verify: stale-epoch commands");
        let hang = &events(&s)[0];
        assert!(f(&hang["detection_ms"]) <= 15.0, "staleness: {hang}");
        let resume = &events(&s)[1];
        assert_eq!(resume["kind"], "resume");
        assert!(!resume["detection_ms"].is_null(), "#4 is live again: {resume}");
        assert_excursions(&s, 1.0, 1.0, "hang-leader");
    }
}

on_each_transport! {
    fn motor_faults_are_detected_from_esc_telemetry_and_reallocated(t) {
        let _g = serial();
        for (scenario, id) in [("motor-off", 2), ("motor-stuck", 6)] {
            let s = fly_scenario(t, scenario, scenario, &[]);
            let e = &events(&s)[0];
            assert_eq!(e["id"].as_u64(), Some(id));
            assert!(!e["detection_ms"].is_null(), "{scenario}: the module's agent reported it: {e}");
            assert!(!e["reallocation_ms"].is_null(), "{scenario}: {e}");
            assert_eq!(elections(&s).len(), 1, "{scenario}: no failover");
            let verdicts = s["motor_verdicts"].as_array().unwrap();
            assert!(
                verdicts.iter().any(|v| v["module"].as_u64() == Some(id) && v["verdict"] != "healthy" && v["fault_injected"] == true),
                "{scenario}: the verdict on #{id} is recorded as explained by the fault: {verdicts:?}"
            );
            assert_excursions(&s, 1.0, 1.0, scenario);
        }
    }
}

on_each_transport! {
    fn a_module_docks_in_flight_and_another_leaves_gracefully(t) {
        let _g = serial();
        let s = fly_scenario(t, "attach-detach", "ad", &[]);
        let ev = events(&s);
        assert!(ev.iter().all(|e| e["ok"] == true), "{ev:?}");
        assert_eq!(ev[0]["kind"], "attach");
        assert!(!ev[0]["detection_ms"].is_null(), "#7 was admitted: {}", ev[0]);
        assert_eq!(ev[1]["kind"], "detach");
        let agents: Vec<u64> = s["processes"].as_array().unwrap().iter().filter_map(|p| p["module_id"].as_u64()).collect();
        assert!(agents.contains(&7), "the new module's agent ran: {agents:?}");
        assert_excursions(&s, 1.0, 1.0, "attach-detach");
    }
}

on_each_transport! {
    fn an_unknown_payload_is_learnt_by_the_leader_and_flown_within_two_cm_and_two_degrees(t) {
        let _g = serial();
        let name = unique("pl");
        let out = RunDir::new(&name);
        let s = fly_in(t, "payload", &name, &[], &out);
        let ev = events(&s);
        let kinds: Vec<&str> = ev.iter().map(|e| e["kind"].as_str().unwrap()).collect();
        assert_eq!(kinds, ["payload", "payload_drop"]);
        assert!(ev.iter().all(|e| e["ok"] == true), "the plant took both: {ev:?}");
        assert!(ev.iter().all(|e| e["reallocation_ms"].is_null()), "nobody else is told, nothing reallocates: {ev:?}");
        assert_excursions(&s, 2.0, 2.0, "payload");
        // The leader's estimate events: the last before the drop is within 5 % of the true
        // 1.833 kg, the last of the flight back at the nominal 1.41 kg.
        let text = std::fs::read_to_string(out.0.join("events.jsonl")).unwrap();
        let estimates: Vec<(f64, f64)> = text
            .lines()
            .map(|l| serde_json::from_str::<Value>(l).unwrap())
            .filter(|e| e["kind"] == "estimate")
            .map(|e| (f(&e["t_s"]), f(&e["value"])))
            .collect();
        let before_drop = estimates.iter().rev().find(|e| e.0 < 22.5).expect("an estimate while carrying");
        assert!(approx::abs_diff_eq!(before_drop.1 / 1.833, 1.0, epsilon = 0.05), "carrying: {before_drop:?} of {estimates:?}");
        let last = estimates.last().unwrap();
        assert!(last.0 > 22.5 && approx::abs_diff_eq!(last.1 / 1.41, 1.0, epsilon = 0.05), "after the drop: {last:?} of {estimates:?}");
    }
}

on_each_transport! {
    fn a_cascade_of_losses_ends_with_acai_saying_stop_and_a_landing(t) {
        let _g = serial();
        let s = fly_scenario(t, "cascade", "cc", &[]);
        let ev = events(&s);
        assert_eq!(ev.len(), 3);
        for e in &ev[..2] {
            assert!(e["control"].as_str().unwrap().starts_with("full control"), "{e}");
            assert!(f(&e["max_altitude_excursion_m"]) <= 0.01 && f(&e["max_attitude_excursion_deg"]) <= 1.0, "{e}");
        }
        let last = &ev[2];
        assert_eq!(last["control"].as_str().map(|c| c.starts_with("yaw lost, landing")), Some(true), "{last}");
        // Attitude first: roll and pitch stay small while yaw is given up and the array lands.
        assert!(f(&last["max_tilt_excursion_deg"]) <= 3.0, "{last}");
    }
}

/// iceoryx2 only: hex-19 over Zenoh is about 12 ms a lockstep tick on 2 vCPUs (12 s of mission
/// would take 2.5 min); the handover itself is transport-independent (the command's fields).
#[test]
fn a_leader_lost_mid_landing_is_succeeded_down_the_same_descent() {
    let (_g, t) = (serial(), "iceoryx2");
    let name = unique("lf");
    let out = RunDir::new(&name);
    let s = fly_in(t, "land-failover", &name, &[], &out);
    assert_eq!(elections(&s).iter().map(|e| e.0).collect::<Vec<_>>(), [10, 5], "{}", s["elections"]);
    let kill = events(&s).iter().find(|e| e["kind"] == "kill").expect("the kill");
    assert_eq!(kill["control"].as_str().map(|c| c.starts_with("yaw lost, landing")), Some(true), "{kill}");
    // The new leader lands on the CoM-aware model from its first tick: no second switch
    // (before the handover: a switch 100 ms later and a 4° tilt).
    let text = std::fs::read_to_string(out.0.join("events.jsonl")).unwrap();
    let switches = text.lines().filter(|l| l.contains("landing on the CoM-aware model")).count();
    assert_eq!(switches, 1, "one switch, by the leader that began the landing");
    assert!(f(&kill["max_tilt_excursion_deg"]) <= 1.0, "{kill}");
    // And the descent never stops: before the handover the new leader flew the mission
    // profile for 100 ms and began a second descent from rest (vertical speed back to 0).
    let tz: Vec<(f64, f64)> = mrfa_shared::logs::read_truth(&out.0.join("truth.csv"))
        .unwrap()
        .iter()
        .map(|r| (r.t_s, r.z_m))
        .filter(|(t, _)| (6.5..=8.0).contains(t))
        .collect();
    let fastest_up = tz.windows(11).map(|w| (w[10].1 - w[0].1) / (w[10].0 - w[0].0)).fold(f64::MIN, f64::max);
    assert!(fastest_up < -0.3, "the descent slowed to {fastest_up:.2} m/s after the takeover");
}

on_each_transport! {
    fn the_corner_double_loss_is_reported_as_yaw_lost_and_lands(t) {
        let _g = serial();
        let s = fly_scenario(t, concat!(env!("CARGO_MANIFEST_DIR"), "/data/double-loss-2-6.toml"), "dl26", &[]);
        let last = events(&s).last().unwrap();
        assert_eq!(last["control"].as_str().map(|c| c.starts_with("yaw lost, landing")), Some(true), "{last}");
    }
}

on_each_transport! {
    ignore_zenoh = "passes (3 seeds in 304 s on 2 vCPUs without the recorder, 12-25; 457 s with it, 12-13) but 360 s of lockstep mission over Zenoh would add 5 min to CI; run with --ignored",
    fn the_soak_survives_random_kills_hangs_restarts_and_motor_faults_for_three_seeds(t) {
        let _g = serial();
        for seed in ["1", "2", "3"] {
            let s = fly_scenario(t, "soak", &format!("soak{seed}"), &["--seed", seed]);
            assert_eq!(s["seed"].as_u64().unwrap().to_string(), seed);
            let ev = events(&s);
            assert!(ev.len() >= 20, "seed {seed}: {} incidents", ev.len());
            let refused: Vec<&Value> = ev.iter().filter(|e| e["ok"] != true).collect();
            assert!(refused.is_empty(), "seed {seed}: refused {refused:?}");
            assert!(f(&s["tracking"]["max_abs_error"]["z"]) <= 0.05, "seed {seed}: altitude {}", s["tracking"]["max_abs_error"]["z"]);
        }
    }
}

on_each_transport! {
    fn attach_and_detach_refusals_name_the_problem_and_change_nothing(t) {
        let _g = serial();
        let s = fly_scenario(t, concat!(env!("CARGO_MANIFEST_DIR"), "/data/refusals.toml"), "ref", &[]);
        let ev = events(&s);
        let refused: Vec<String> = ev.iter().filter(|e| e["ok"] == false).map(|e| e["message"].as_str().unwrap().to_string()).collect();
        assert_eq!(refused.len(), 5, "{refused:?}");
        for (msg, needle) in refused.iter().zip([
            "cell (0, 0) is taken by module 4",
            "not adjacent",
            "module id 3 is already docked",
            "would split",
            "ACAI would be",
        ]) {
            assert!(msg.contains(needle), "{msg:?} should say {needle:?}");
        }
        let agents = s["processes"].as_array().unwrap().iter().filter(|p| p["role"] == "module-agent").count();
        assert_eq!(agents, 6, "no agent was started for a refused attach");
        assert_eq!(elections(&s).len(), 1, "nothing changed the leadership");
    }
}

on_each_transport! {
    fn a_restarted_agent_rejoins_under_the_current_epoch(t) {
        let _g = serial();
        let s = fly_scenario(t, concat!(env!("CARGO_MANIFEST_DIR"), "/data/restart.toml"), "rst", &[]);
        let ev = events(&s);
        assert_eq!(ev[1]["kind"], "restart");
        assert!(!ev[1]["detection_ms"].is_null(), "#2 is live again: {}", ev[1]);
        assert_eq!(elections(&s), vec![(4, 1)]);
        let agents2 = s["processes"].as_array().unwrap().iter().filter(|p| p["module_id"].as_u64() == Some(2)).count();
        assert_eq!(agents2, 2, "two processes of module 2 ran");
        assert_excursions(&s, 1.0, 1.0, "restart");
    }
}

// hex-19 over Zenoh is 20 processes in a 190-link mesh. Ignored from 2026-12-13 (about 12 ms a
// lockstep tick on 2 vCPUs, before the recorder existed); flown without the recorder it took
// 66-70 s quiet and 100 s under two `yes` hogs (2026-12-25, 3 of 3 passed).
on_each_transport! {
    fn a_leader_that_leaves_hands_over_first(t) {
        let _g = serial();
        let s = fly_scenario(t, concat!(env!("CARGO_MANIFEST_DIR"), "/data/detach-leader.toml"), "dl", &[]);
        let e = &events(&s)[0];
        assert_eq!(e["ok"], true, "{e}");
        let el = elections(&s);
        assert_eq!(el.len(), 2, "{el:?}");
        assert_eq!(el[0], (10, 1), "the centre of hex-19 led");
        assert_ne!(el[1].0, 10, "another module took over");
        assert_eq!(causes(&s), ["start", "leader left"]);
        assert_excursions(&s, 1.0, 1.0, "detach-leader");
    }
}

on_each_transport! {
    fn the_flagship_run_survives_a_follower_kill_and_a_leader_kill(t) {
        let _g = serial();
        let name = unique("flag");
        let s = fly_recorded(t, "flagship", &name, &[], &RunDir::new(&name));
        assert_eq!(elections(&s), vec![(4, 1), (1, 2)], "one failover (the leader kill); restarts rejoin as followers");
        assert_eq!(causes(&s), ["start", "leader killed"]);
        assert!(events(&s).iter().all(|e| e["ok"] == true));
        assert_excursions(&s, 1.0, 1.0, "flagship");
        let m = &s["tracking"]["max_abs_error"];
        assert!(f(&m["z"]) <= 0.01, "flagship altitude {} m", m["z"]);
        for k in ["phi", "theta", "psi"] {
            assert!(f(&m[k]).to_degrees() <= 1.0, "flagship {k} {}°", f(&m[k]).to_degrees());
        }
    }
}

on_each_transport! {
    fn live_commands_reach_a_running_array_and_refusals_fail_with_the_reason(t) {
        let _g = serial();
        let name = unique("live");
        let out = RunDir::new(&name);
        let up = start_up(t, &name, &out);
        let mrfa = |args: &[&str]| {
            let o = Command::new(bin("mrfa")).args(args).args(&up.tool_args).output().unwrap();
            (o.status.success(), format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)))
        };
        let (ok, msg) = mrfa(&["attach", &name, "--id", "7", "--cell", "1,1", "--hand", "cw"]);
        assert!(!ok && msg.contains("taken by module 2"), "{msg}");
        let (ok, msg) = mrfa(&["attach", &name, "--id", "7", "--cell", "-1,1", "--hand", "ccw"]);
        assert!(ok && msg.contains("agent started"), "{msg}");
        let (ok, msg) = mrfa(&["fault", &name, "--id", "2", "degrade=0.7"]);
        assert!(ok, "{msg}");
        let (ok, msg) = mrfa(&["fault", &name, "--id", "2", "degrade=1.5"]);
        assert!(!ok && msg.contains("(0, 1]"), "{msg}");
        let (ok, msg) = mrfa(&["kill", &name, "--id", "9"]);
        assert!(!ok && msg.contains("module 9"), "{msg}");
        let (ok, msg) = mrfa(&["detach", &name, "--id", "7"]);
        assert!(ok && msg.contains("agent exited"), "{msg}");
        // `mrfa echo` decodes a channel as JSON lines.
        let o = Command::new(bin("mrfa"))
            .args(["echo", &name, "command", "--count", "3", "--duration", "10"])
            .args(&up.tool_args)
            .output()
            .unwrap();
        let lines: Vec<Value> = String::from_utf8_lossy(&o.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(lines.len(), 3, "{}", String::from_utf8_lossy(&o.stderr));
        assert!(
            lines
                .iter()
                .all(|c| c["ids"].as_array().unwrap().len() == c["count"].as_u64().unwrap() as usize && c["epoch"].as_u64() > Some(0))
        );
        let (ok, msg) = mrfa(&["echo", &name, "nonsense"]);
        assert!(!ok && msg.contains("unknown channel"), "{msg}");
        send(up.child.id(), nix::sys::signal::Signal::SIGINT);
        let o = wait_with_watchdog(up.child, &name, Duration::from_secs(20));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s: Value = serde_json::from_str(&std::fs::read_to_string(out.0.join("summary.json")).unwrap()).unwrap();
        for k in ["S1", "S2", "S3", "S4"] {
            assert_eq!(s["invariants"][k], true, "{k}: {}", s["invariants"]["violations"]);
        }
        let kinds: Vec<&str> = s["events"].as_array().unwrap().iter().map(|e| e["kind"].as_str().unwrap()).collect();
        assert_eq!(kinds, ["attach", "attach", "fault", "kill", "detach"], "refused requests are logged too");
        assert_nothing_left(&name);
    }
}

#[test]
fn a_crash_is_explained_from_its_first_cause_not_only_the_final_tilt() {
    let _g = serial();
    let name = unique("crash");
    let s = fly(&[concat!(env!("CARGO_MANIFEST_DIR"), "/data/crash.toml"), "--lockstep"], &name, &RunDir::new(&name));
    assert_eq!(s["crashed"], true, "three motors lost on one side: the array cannot stay up");
    let reason = s["crash_reason"].as_str().unwrap();
    assert!(reason.starts_with("first fault #"), "the injected faults come first: {reason}");
    let timeline: Vec<&str> = s["crash_timeline"].as_array().unwrap().iter().map(|i| i["what"].as_str().unwrap()).collect();
    for id in [2, 5, 6] {
        assert!(timeline.contains(&format!("#{id} motor verdict dead (injected fault)").as_str()), "#{id}: {timeline:?}");
    }
    assert!(timeline.iter().any(|w| w.ends_with("saturated at 0 or 1")), "the three left saturate: {timeline:?}");
    assert!(reason.contains("crashed t = ") && (reason.contains("ground impact") || reason.contains("tilt")), "{reason}");
    assert_eq!(s["false_fault_verdicts"], 0);
    assert_nothing_left(&name);
}
