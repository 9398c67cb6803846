//! The distributed runtime as real processes: `mrfa fly` starts plant-sim and one module-agent
//! per module on their own iceoryx2 namespace or Zenoh mesh (most tests run on both). Every test uses its own array name, runs under a
//! watchdog, and checks that nothing is left behind.

use mrfa::{files, sim};
use mrfa_shared::{
    channels::{Channel, Inbox, node_name},
    transport::{Transport, iceoryx},
    wire::{Header, WIRE_VERSION, agent_to_plant::MotorSetpoint, coordinator_to_agent::ArrayCommand, name_hash},
};
use serde_json::Value;
use std::{
    process::{Command, Stdio},
    time::Duration,
};

#[macro_use]
mod common;
use common::*;

on_each_transport! {
    fn mrfa1_flies_flyable_as_seven_processes_and_module_4_leads(t) {
        let _g = serial();
        let name = unique("m1");
        let out = RunDir::new(&name);
        let s = fly_on(t, &["flyable", "--lockstep"], &name, &out);
        assert_flew(&s, 4, "mrfa-1");
        let procs = s["processes"].as_array().unwrap();
        let flight = procs.iter().filter(|p| p["role"] == "plant-sim" || p["role"] == "module-agent").count();
        assert_eq!(flight, 7, "plant-sim and six agents: {procs:?}");
        assert_eq!(procs.iter().filter(|p| p["role"] == "recorder").count(), 1, "and the flight recorder: {procs:?}");
        assert_eq!(s["transport"], t);
        assert_eq!(s["ticks"], 20_500);
        assert_eq!(s["elections"].as_array().unwrap().len(), 1, "no re-election in a no-fault lockstep run");
        for file in ["truth.csv", "applied.csv", "commands.csv", "events.jsonl", "summary.json", "tracking.png", "flight.mcap"] {
            assert!(out.0.join(file).exists(), "{file} missing");
        }
        assert_nothing_left(&name);
    }
}

on_each_transport! {
    fn mrfa2_mrfa3_and_hex19_fly_flyable_as_separate_processes(t) {
        let _g = serial();
        // The most central module: MRFA-2 #2; MRFA-3 ties #2, #4 and #5, the lowest id wins; the
        // centre (0, 0) of hex-19 is module 10.
        // hex-19 over Zenoh is 20 processes in a full mesh (190 links): on a 2-vCPU machine it
        // runs at ≈ 12 ms a lockstep tick with lease-breaking stalls, so it is flown on iceoryx2.
        let arrays: &[(&str, u64)] = if t == "zenoh" { &[("mrfa-2", 2), ("mrfa-3", 2)] } else { &[("mrfa-2", 2), ("mrfa-3", 2), ("hex-19", 10)] };
        for &(array, leader) in arrays {
            let name = unique(array);
            let out = RunDir::new(&name);
            // No wire recording: the test above flies the recorder; over Zenoh its path costs
            // as much CPU as the flight (tests/reconfiguration.rs, `fly_in`).
            let s = fly_on(t, &["flyable", "--array", array, "--lockstep", "--no-record"], &name, &out);
            assert_flew(&s, leader, array);
            assert_nothing_left(&name);
        }
    }
}

on_each_transport! {
    fn a_lockstep_run_reproduces_the_in_process_simulation(t) {
        let _g = serial();
        let name = unique("repro");
        let out = RunDir::new(&name);
        fly_on(t, &["flyable", "--lockstep"], &name, &out);
        let truth = mrfa::flight::read_truth(&out.0.join("truth.csv")).unwrap();
        let setup = sim::SimSetup::new(
            files::load_array("mrfa-1").unwrap(),
            files::load_scenario("flyable").unwrap(),
            files::load_gains("fly").unwrap(),
        );
        let reference = sim::run(&setup, &mut |_| {}).unwrap();
        assert_eq!(truth.len(), reference.samples.len());
        let mut worst: f64 = 0.0;
        for (row, s) in truth.iter().zip(&reference.samples) {
            approx::assert_abs_diff_eq!(row.t_s, s.t_s, epsilon = 1e-9);
            let q = row.q.quaternion();
            let d = [
                row.com.x - s.com_pos_m[0],
                row.com.y - s.com_pos_m[1],
                row.com.z - s.com_pos_m[2],
                q.w - s.quat_wxyz[0],
                q.i - s.quat_wxyz[1],
                q.j - s.quat_wxyz[2],
                q.k - s.quat_wxyz[3],
                row.rate.x - s.body_rate_rad_s[0],
                row.rate.y - s.body_rate_rad_s[1],
                row.rate.z - s.body_rate_rad_s[2],
            ];
            let m = d.iter().fold(0.0f64, |a, x| a.max(x.abs()));
            worst = worst.max(m);
            assert!(m <= 1e-9, "tick {}: distributed and in-process differ by {m:e}", row.tick);
        }
        println!("worst difference over {} ticks: {worst:e}", truth.len());
    }
}

on_each_transport! {
    fn a_real_time_flight_holds_the_invariants(t) {
        let _g = serial();
        let name = unique("rt");
        let out = RunDir::new(&name);
        let s = fly_on(t, &["hover"], &name, &out);
        assert_eq!(s["lockstep"], false);
        assert_eq!(s["crashed"], false);
        for k in ["S1", "S2", "S3", "S4"] {
            assert_eq!(s["invariants"][k], true, "{k}: {}", s["invariants"]["violations"]);
        }
        assert_eq!(s["elections"][0]["leader"], 4);
        // In process this hover stays within 0.3 cm; the bound leaves room for a fenced failover
        // after a scheduling stall on a loaded two-core CI machine.
        assert!(f(&s["tracking"]["max_abs_error"]["z"]) < 0.05, "real-time hover altitude error {}", s["tracking"]["max_abs_error"]["z"]);
        // Every tick is accounted for, and a tick is timed to its last setpoint: a round trip
        // through three other processes is never the microsecond it takes to give up on one.
        let ticks = s["ticks"].as_u64().unwrap();
        let (answered, unanswered) = (s["ticks_answered"].as_u64().unwrap(), s["ticks_unanswered"].as_u64().unwrap());
        assert_eq!(answered + unanswered, ticks, "every tick answered or not");
        // The answered ticks' latencies (latency_us.txt) are round trips, and the reported
        // median, which ranks unanswered ticks infinitely late, is never below theirs. How
        // many ticks are answered at all is a benchmark's figure (`mrfa bench loop`): under
        // load a real-time Zenoh hover leaves more than half unanswered, and p50 is then null.
        let text = std::fs::read_to_string(out.0.join("latency_us.txt")).unwrap();
        let mut answered_us: Vec<f64> = text.lines().map(|l| l.parse().unwrap()).collect();
        assert_eq!(answered_us.len() as u64, answered, "latency_us.txt holds one latency per answered tick");
        assert!(!answered_us.is_empty(), "no tick of a {ticks}-tick hover was answered");
        answered_us.sort_by(f64::total_cmp);
        let answered_median = answered_us[answered_us.len() / 2];
        assert!(answered_median > 5.0, "answered ticks' median latency {answered_median} µs");
        match s["tick_latency_us"]["p50"].as_f64() {
            Some(p50) => assert!(p50 >= answered_median, "p50 {p50} µs below the answered ticks' median {answered_median} µs"),
            None => assert!(unanswered * 2 >= ticks, "p50 undefined with {unanswered} of {ticks} ticks unanswered"),
        }
        assert_nothing_left(&name);
    }
}

on_each_transport! {
    fn sigint_to_the_launcher_stops_every_child_and_status_shows_the_live_array(t) {
        let _g = serial();
        let name = unique("sigint");
        let out = RunDir::new(&name);
        let up = start_up(t, &name, &out);
        let child = up.child;
        assert_eq!(processes_of(&name).len(), 7, "plant-sim and six agents");
        // Module 4 leads unless a scheduling stall on this shared machine caused a (fenced)
        // failover; whoever leads, every member names it (a snapshot taken mid-handover may
        // not: the status is read until it agrees, at most 5 s).
        let names = |l: u64, st: &Value| st["members"].as_array().is_some_and(|ms| ms.iter().all(|m| m["leader_seen"].as_u64() == Some(l)));
        let st = wait_for_status(&name, &up.tool_args, Duration::from_secs(5), "one leader named by every member", |l, _, st| names(l, st));
        let leader = st["leader"].as_u64().unwrap();
        let members = st["members"].as_array().unwrap();
        assert_eq!(members.len(), 6);
        assert!(members.iter().any(|m| m["id"].as_u64() == Some(leader)), "the leader is a member: {st}");
        assert!(st["members"].as_array().unwrap().iter().all(|m| m["u"].as_f64().is_some_and(|u| (0.0..=1.0).contains(&u))));
        send(child.id(), nix::sys::signal::Signal::SIGINT);
        let o = wait_with_watchdog(child, &name, Duration::from_secs(20));
        assert!(o.status.success(), "launcher after SIGINT: {}", String::from_utf8_lossy(&o.stderr));
        let summary: Value = serde_json::from_str(&std::fs::read_to_string(out.0.join("summary.json")).unwrap()).unwrap();
        assert_eq!(summary["interrupted"], true);
        assert_nothing_left(&name);
    }
}

fn agent_pid(instance: &str, id: u16) -> u32 {
    let needle = format!("--id\0{id}\0");
    processes_of(instance)
        .into_iter()
        .find(|pid| std::fs::read(format!("/proc/{pid}/cmdline")).map(|c| String::from_utf8_lossy(&c).contains(&needle)).unwrap_or(false))
        .unwrap_or_else(|| panic!("no agent {id} in {instance}"))
}

on_each_transport! {
    fn killing_the_leader_elects_the_next_most_central_module(t) {
        let _g = serial();
        let name = unique("failover");
        let out = RunDir::new(&name);
        let up = start_up(t, &name, &out);
        // Synchronised on the mission clock (`mrfa status`), not on sleeps: #4 leads and has flown
        // a second, is killed, someone else commands, and the array flies a second under it.
        let st = wait_for_status(&name, &up.tool_args, Duration::from_secs(20), "#4 leading for 1 s", |l, k, _| l == 4 && k >= 1000);
        let killed_at = st["tick"].as_u64().unwrap();
        send(agent_pid(&name, 4), nix::sys::signal::Signal::SIGKILL);
        let st = wait_for_status(&name, &up.tool_args, Duration::from_secs(20), "a new leader", |l, k, _| l != 4 && k > killed_at);
        let new_at = st["tick"].as_u64().unwrap();
        wait_for_status(&name, &up.tool_args, Duration::from_secs(20), "1 s under the new leader", |l, k, _| l != 4 && k >= new_at + 1000);
        let child = up.child;
        send(child.id(), nix::sys::signal::Signal::SIGINT);
        let o = wait_with_watchdog(child, &name, Duration::from_secs(20));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s: Value = serde_json::from_str(&std::fs::read_to_string(out.0.join("summary.json")).unwrap()).unwrap();
        let leaders: Vec<u64> = s["elections"].as_array().unwrap().iter().map(|e| e["leader"].as_u64().unwrap()).collect();
        assert_eq!(leaders.first(), Some(&4));
        // Without #4, modules 1 and 5 are equally central: the lower id wins the tie. In real time
        // #5 may win it when #1 is stalled for more than two member timeouts at that moment (the
        // lockstep test `a_killed_leader_fails_over_…` pins #1 exactly).
        assert!(matches!(leaders.last(), Some(&1) | Some(&5)), "elections {leaders:?}");
        assert_eq!(s["crashed"], false, "{}", s["crash_reason"]);
        for k in ["S1", "S2", "S3", "S4"] {
            assert_eq!(s["invariants"][k], true, "{k}: {}", s["invariants"]["violations"]);
        }
        assert_nothing_left(&name);
    }
}

#[test]
fn a_run_after_a_sigkilled_run_starts_cleanly() {
    let _g = serial();
    let name = unique("kill9");
    let first = RunDir::new(&format!("{name}-a"));
    let mut child = start_up("iceoryx2", &name, &first).child;
    // SIGKILL everything: nobody cleans up, iceoryx2 resources stay behind.
    let _ = child.kill();
    let _ = child.wait();
    for pid in processes_of(&name) {
        let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), nix::sys::signal::Signal::SIGKILL);
    }
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while !processes_of(&name).is_empty() {
        assert!(std::time::Instant::now() < deadline, "SIGKILLed processes of {name} still running: {:?}", processes_of(&name));
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(!iceoryx::namespace_files(&name).is_empty(), "a SIGKILLed run leaves shared memory (what this test is about)");
    let second = RunDir::new(&format!("{name}-b"));
    let s = fly(&["hover", "--lockstep"], &name, &second);
    assert_eq!(s["crashed"], false);
    assert_eq!(s["elections"][0]["leader"], 4);
    assert_nothing_left(&name);
}

on_each_transport! {
    fn two_arrays_with_different_names_fly_at_the_same_time(t) {
        let _g = serial();
        let (a, b) = (unique("pair-a"), unique("pair-b"));
        let (da, db) = (RunDir::new(&a), RunDir::new(&b));
        let (sa, sb) = std::thread::scope(|scope| {
            let ha = scope.spawn(|| fly_on(t, &["hover", "--lockstep"], &a, &da));
            let hb = scope.spawn(|| fly_on(t, &["hover", "--lockstep", "--array", "mrfa-3"], &b, &db));
            (ha.join().unwrap(), hb.join().unwrap())
        });
        assert_eq!(sa["elections"][0]["leader"], 4);
        assert_eq!(sb["elections"][0]["leader"], 2, "the second array is MRFA-3: its own membership, its own leader");
        for s in [&sa, &sb] {
            assert_eq!(s["crashed"], false);
            // Every process of both arrays (not only the plant) refused no frame of another array:
            // the namespaces kept them apart, nothing crossed to be refused.
            let drops = s["drops"].as_array().expect("drops per process");
            assert_eq!(drops.len(), 7, "{drops:?}");
            for d in drops {
                assert_eq!(d["rejects"]["foreign_array"], 0, "{} saw the other array's frames: {d}", d["process"]);
                assert_eq!(d["transport"]["decode_failures"], 0, "{d}");
            }
            assert_eq!(s["elections"].as_array().unwrap().len(), 1);
        }
        assert_nothing_left(&a);
        assert_nothing_left(&b);
    }
}

/// One scenario (~85 lines): a flight, each kind of bad frame injected, then the counts.
#[test]
fn malformed_or_foreign_frames_are_dropped_and_counted_never_applied() {
    let _g = serial();
    let name = unique("forge");
    let out = RunDir::new(&name);
    let up = start_up("iceoryx2", &name, &out);
    // The forged setpoint of tick 0 below must be older than the 50 ms ESC timeout when it
    // arrives: under load the intruder used to start 30 ticks into the flight, where tick 0 is
    // still fresh and rightly applied (1 run in 4 under two `yes` hogs).
    wait_for_status(&name, &up.tool_args, Duration::from_secs(30), "200 ticks into the flight", |_, tick, _| tick >= 200);
    let child = up.child;
    let t = iceoryx::Iceoryx::new(&name, &node_name("intruder", 0)).unwrap();
    let mut motor = t.publisher::<MotorSetpoint>(Channel::Motor).unwrap();
    let mut command = t.publisher::<ArrayCommand>(Channel::Command).unwrap();
    let mut wake_plant = t.notifier(Inbox::Plant).unwrap();
    let mut wake_agents = t.notifier(Inbox::Agents).unwrap();
    let hash = name_hash(&name);
    let good = MotorSetpoint { header: Header::new(hash, 3, 1), id: 3, u: 0.9, epoch: u64::MAX, tick: u64::MAX, ..Default::default() };
    let forged = [
        MotorSetpoint { header: Header::new(name_hash("another-array"), 3, 1), ..good },
        MotorSetpoint { header: Header { wire_version: WIRE_VERSION + 1, ..good.header }, ..good },
        MotorSetpoint { u: f64::NAN, ..good },
        MotorSetpoint { id: 42, header: Header::new(hash, 42, 1), ..good },
        // Valid, but computed from tick 0: older than the ESC timeout once the flight is on.
        MotorSetpoint { epoch: 7777, tick: 0, ..good },
    ];
    let mut bad_cmd = ArrayCommand {
        header: Header::new(name_hash("another-array"), 4, 1),
        epoch: u64::MAX,
        leader_id: 4,
        count: 6,
        ..Default::default()
    };
    bad_cmd.ids[..6].copy_from_slice(&[1, 2, 3, 4, 5, 6]);
    bad_cmd.u[..6].copy_from_slice(&[1.0; 6]);
    for _ in 0..50 {
        for sp in &forged {
            motor.publish(sp).unwrap();
        }
        command.publish(&bad_cmd).unwrap();
        let mut nan_cmd = bad_cmd;
        nan_cmd.header = Header::new(hash, 4, 1);
        nan_cmd.u[0] = f64::NAN;
        command.publish(&nan_cmd).unwrap();
        wake_plant.notify().unwrap();
        wake_agents.notify().unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    drop((motor, command, wake_plant, wake_agents, t));
    send(child.id(), nix::sys::signal::Signal::SIGINT);
    let o = wait_with_watchdog(child, &name, Duration::from_secs(20));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let plant: Value = serde_json::from_str(&std::fs::read_to_string(out.0.join("plant.json")).unwrap()).unwrap();
    let r = &plant["rejects"];
    for k in ["foreign_array", "wire_version", "non_finite", "unknown_module"] {
        assert!(r[k].as_u64().unwrap() >= 1, "plant counted no {k} rejects: {r}");
    }
    for row in mrfa::plant_logs::read_applied(&out.0).unwrap() {
        assert_ne!(row.id, 42, "a setpoint for a module outside the array was applied");
        assert!(row.u.is_finite(), "a non-finite setpoint was applied: {row:?}");
        assert_ne!(row.epoch, u64::MAX, "a forged setpoint was applied: {row:?}");
        assert_ne!(row.epoch, 7777, "a setpoint older than the ESC timeout was applied: {row:?}");
    }
    assert!(plant["stale_setpoints_refused"].as_u64().unwrap() >= 1, "no stale setpoint refused: {plant}");
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(out.0.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["crashed"], false);
    // Every process says what it dropped: the plant counted the forged frames above.
    let drops = summary["drops"].as_array().expect("drops per process");
    let processes: Vec<&str> = drops.iter().map(|d| d["process"].as_str().unwrap()).collect();
    assert_eq!(processes, ["plant-sim", "agent-1", "agent-2", "agent-3", "agent-4", "agent-5", "agent-6"], "{drops:?}");
    assert_eq!(drops[0]["rejects"], plant["rejects"]);
    assert!(
        drops.iter().all(|d| d["transport"]["decode_failures"].as_u64().is_some() && d["stale_commands"].as_u64().is_some()),
        "{drops:?}"
    );
    // Each agent refused the foreign and the non-finite commands (50 of each were published).
    for d in &drops[1..] {
        assert!(d["rejects"]["foreign_array"].as_u64().unwrap() >= 1 && d["rejects"]["non_finite"].as_u64().unwrap() >= 1, "{d}");
    }
    for k in ["S1", "S2", "S3", "S4"] {
        assert_eq!(summary["invariants"][k], true, "{k}: {}", summary["invariants"]["violations"]);
    }
    assert_nothing_left(&name);
}

#[test]
fn realtime_on_is_granted_to_every_process_or_refused_with_the_reason() {
    let _g = serial();
    let name = unique("rt");
    let out = RunDir::new(&name);
    let mut cmd = Command::new(bin("mrfa"));
    cmd.args(["fly", "hover", "--lockstep", "--realtime", "on", "--name", &name, "--json", "--out"])
        .arg(&out.0)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let (child, _group) = spawn_group(&mut cmd, &name);
    let o = wait_with_watchdog(child, &name, Duration::from_secs(180));
    if o.status.success() {
        let s: Value = serde_json::from_slice(&o.stdout).unwrap();
        for p in s["processes"].as_array().unwrap() {
            if p["role"] == "recorder" {
                assert!(p["realtime"].as_str().unwrap().starts_with("normal scheduling (an observer"), "{p}");
                continue;
            }
            let want = if p["role"] == "plant-sim" { "SCHED_FIFO 50, memory locked" } else { "SCHED_FIFO 40, memory locked" };
            assert_eq!(p["realtime"], want, "{p}");
        }
        assert_eq!(s["crashed"], false);
    } else {
        // Not permitted here: the processes said why, and the launcher passed it on.
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("exited during start-up"), "{err}");
        let log = std::fs::read_to_string(out.0.join("logs/plant-sim.log")).unwrap_or_default();
        assert!(log.contains("--realtime on: ") && log.contains("use --realtime auto to fall back"), "{log}");
    }
    assert_nothing_left(&name);
}
