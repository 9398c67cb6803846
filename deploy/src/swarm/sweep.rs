//! Many seeds at once, and what `mrfa sim --swarm` prints.

use super::{Outcome, SwarmSetup, harness::TraceLine, run_seed, schedule::Links};
use std::{fmt::Write, ops::Range};

/// Flies every seed of `seeds` on `threads` threads (each seed stays single-threaded and
/// deterministic); outcomes in seed order.
pub fn sweep(setup: &SwarmSetup, seeds: Range<u64>, threads: usize) -> Vec<Outcome> {
    let threads = threads.max(1) as u64;
    let mut all: Vec<Outcome> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let seeds = seeds.clone();
                s.spawn(move || seeds.filter(|seed| seed % threads == t).map(|seed| run_seed(setup, seed, false).0).collect::<Vec<_>>())
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().expect("a swarm thread panicked")).collect()
    });
    all.sort_by_key(|o| o.schedule.seed);
    all
}

/// One seed in words: the schedule, the trace (if any) and the verdict.
pub fn describe(o: &Outcome, trace: &[TraceLine]) -> String {
    let mut s = String::new();
    let links = match o.schedule.links {
        Links::Causal => "shared memory (causal)".to_string(),
        Links::Network { min_us, max_us } => format!("a network ({min_us}–{max_us} µs per frame)"),
    };
    let _ = writeln!(s, "swarm seed {} on {} over {links}:", o.schedule.seed, o.array);
    for step in &o.schedule.steps {
        let _ = writeln!(s, "  {step}");
    }
    for line in trace {
        let who = if line.id == 0 { "harness".to_string() } else { format!("#{}", line.id) };
        let _ = writeln!(s, "  {:8.4} s {who:>7}: {}", line.t_s, line.text);
    }
    let inv = o.verdict.invariants;
    let _ = writeln!(
        s,
        "{} ticks, {} elections, S1 {} S3 {} S4 {}, max tilt {:.2}°, max height error {:.2} cm, {} stale setpoints refused{}",
        o.ticks,
        o.elections,
        ok(inv.s1),
        ok(inv.s3),
        ok(inv.s4),
        o.max_tilt_deg,
        o.max_height_error_m * 100.0,
        o.stale_setpoints_refused,
        o.crash.as_ref().map_or(String::new(), |c| format!(", crashed: {c}"))
    );
    let failures = o.failures();
    if failures.is_empty() {
        let _ = writeln!(s, "passed: leader #{} followed by every live agent", o.claimants.first().copied().unwrap_or(0));
    } else {
        let _ = writeln!(s, "FAILED:");
        for f in &failures {
            let _ = writeln!(s, "  {f}");
        }
    }
    s
}

fn ok(b: bool) -> &'static str {
    if b { "ok" } else { "BROKEN" }
}

/// A sweep in words: counts, and each failing seed with the command that replays it.
pub fn describe_sweep(all: &[Outcome]) -> String {
    let mut s = String::new();
    let failed: Vec<&Outcome> = all.iter().filter(|o| !o.failures().is_empty()).collect();
    let elections: u64 = all.iter().map(|o| o.elections).sum();
    let crashed = all.iter().filter(|o| o.crash.is_some()).count();
    let _ = writeln!(
        s,
        "{} seeds, {} passed, {} failed; {elections} elections, {crashed} crashed (excused only when ACAI ≤ 0)",
        all.len(),
        all.len() - failed.len(),
        failed.len()
    );
    for o in failed {
        let _ = writeln!(s, "seed {}: {}\n  replay: {}", o.schedule.seed, o.failures().join("; "), o.replay);
    }
    s
}
