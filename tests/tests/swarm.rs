//! The deterministic swarm (issue 11, item 6): every agent core, the network and the rigid
//! plant in one thread on the mission clock (deploy/src/swarm). Thousands of seeded schedules
//! of kills, restarts, hangs, partitions, drops and delays per run, judged on S1/S3/S4, crashes
//! and the final leader; a failure names the command that replays it.

use mrfa::swarm::{SwarmSetup, run_seed, sweep};
use mrfa_shared::scenario::ElectionRule;

/// Seeds that broke a property once, with what was wrong (fixed since): each must pass.
const REGRESSIONS: &[(&str, u64, &str)] = &[
    ("mrfa-1", 1, "S4: the leader cut off kept commanding its own motor until it stood down 24 ms later"),
    ("mrfa-1", 483, "S4: behind 13 ms links the old leader still commanded itself when the new one began"),
    ("mrfa-1", 879, "S4: a follower back from a hang applied its dead leader's queued commands"),
    ("mrfa-1", 409, "S3: setpoints named an older membership version than their command (gone with the lease)"),
    ("mrfa-1", 332, "S4: every follower applied the old epoch 4 ticks after the takeover"),
    ("mrfa-1", 635, "S4: 12 ticks of the old epoch after a takeover"),
    ("mrfa-1", 2592, "S4: a follower behind slow links applied the killed leader's last commands after the takeover"),
    ("mrfa-1", 6590, "crash: a leader behind 14 ms links looked live by arrival; nobody took over"),
    ("mrfa-1", 9377, "crash: the same, tilting past 60°"),
];

/// Seeds per array per run: `MRFA_SWARM_SEEDS` overrides (and `MRFA_SWARM_FIRST` moves the
/// window, to explore beyond the seeds CI flies).
fn seeds(default: u64) -> std::ops::Range<u64> {
    let count = std::env::var("MRFA_SWARM_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(default);
    let first = std::env::var("MRFA_SWARM_FIRST").ok().and_then(|s| s.parse().ok()).unwrap_or(0);
    first..first + count
}

fn threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

fn sweep_passes(array: &str, count: u64) {
    let setup = SwarmSetup::load(array, None).expect("shipped swarm setup");
    let range = seeds(count);
    let all = sweep::sweep(&setup, range.clone(), threads());
    assert_eq!(all.len() as u64, range.end - range.start);
    let failed = all.iter().filter(|o| !o.failures().is_empty()).count();
    assert_eq!(failed, 0, "{}", sweep::describe_sweep(&all));
    // The schedules did strike: leaders changed, and some flights needed several elections.
    let elections: u64 = all.iter().map(|o| o.elections).sum();
    assert!(elections > all.len() as u64, "only {elections} elections in {} flights", all.len());
    assert!(all.iter().all(|o| o.ticks > 0));
}

#[test]
fn mrfa_1_keeps_one_controller_through_1000_seeded_schedules() {
    sweep_passes("mrfa-1", 1000);
}

#[test]
fn hex_19_keeps_one_controller_through_1000_seeded_schedules() {
    sweep_passes("hex-19", 1000);
}

#[test]
fn seeds_that_once_failed_pass() {
    for &(array, seed, what) in REGRESSIONS {
        let setup = SwarmSetup::load(array, None).unwrap();
        let (o, _) = run_seed(&setup, seed, false);
        assert!(o.failures().is_empty(), "regression ({what}) is back: {:?}\n  replay: {}", o.failures(), o.replay);
    }
}

#[test]
fn a_seed_replays_the_same_flight() {
    let setup = SwarmSetup::load("mrfa-1", None).unwrap();
    let (a, trace_a) = run_seed(&setup, 483, true);
    let (b, trace_b) = run_seed(&setup, 483, true);
    assert_eq!(serde_json::to_string(&a).unwrap(), serde_json::to_string(&b).unwrap());
    let lines = |t: &[mrfa::swarm::harness::TraceLine]| t.iter().map(|l| format!("{} {} {}", l.t_s, l.id, l.text)).collect::<Vec<_>>();
    assert_eq!(lines(&trace_a), lines(&trace_b));
    assert!(trace_a.iter().any(|l| l.text.contains("leads in term 2")), "the schedule forced a takeover");
    let (c, _) = run_seed(&setup, 484, false);
    assert_ne!(a.schedule, c.schedule, "another seed, another schedule");
}

/// The judge can fail: under the old rule (any side with four live modules may lead) a
/// partition of hex-19 into two such sides gives the body two controllers, and the harness
/// says so with the seed that shows it.
#[test]
fn the_swarm_catches_two_controllers_under_the_live4_rule() {
    let dir = std::env::temp_dir().join(format!("mrfa-swarm-live4-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("swarm-live4.toml");
    let shipped = include_str!("../../deploy/scenarios/swarm.toml");
    std::fs::write(&file, format!("{shipped}\n[election]\nrule = \"live4\"\n")).unwrap();
    let setup = SwarmSetup::load("hex-19", Some(file.to_str().unwrap())).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(setup.scenario.election.rule, ElectionRule::Live4);
    let caught = (0..200).map(|seed| run_seed(&setup, seed, false).0).find(|o| !o.verdict.invariants.s4);
    let o = caught.expect("no S4 violation in 200 seeds under live4");
    assert!(o.failures().iter().any(|f| f.starts_with("S4")), "{:?}", o.failures());
    assert!(o.schedule.steps.iter().any(|s| matches!(s.fault, mrfa::swarm::schedule::Fault::Partition { .. })), "{:?}", o.schedule);
    assert!(o.replay.contains(&format!("--scenario {} --seed {}", file.display(), o.schedule.seed)), "{}", o.replay);
}
