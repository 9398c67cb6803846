//! `mrfa verify RUN_DIR`: the safety invariants (ARCHITECTURE.md §3) re-checked from a run
//! folder's logs alone — the plant's applied.csv and commands.csv ([`crate::plant_logs`]).
//!
//! * **S1** per motor, the epochs of applied setpoints never decrease;
//! * **S2** at most one leader per epoch (holds by construction of the epoch encoding: a cheap
//!   check that the logs are what they claim);
//! * **S3** no setpoint is applied from a command whose membership excludes that module (a
//!   command missing from commands.csv is judged by another of the same epoch, leader and
//!   membership version, which the setpoint carries; counted as `unlogged_commands`);
//! * **S4** one body, one controller: in no plant tick are fresh (non-hold) setpoints of two
//!   epochs applied, except in the handover window of [`HANDOVER_TICKS`] ticks after the newer
//!   epoch's first applied setpoint (in real time a follower's setpoint from the old leader's
//!   last command can land in the tick the new leader's first one does);
//! * `stale_epoch_commands`: commands of an epoch lower than one that was already commanding at
//!   their tick — fenced, so no violation, but a sign that a deposed leader still commands.

use crate::plant_logs::{AppliedRow, CommandRow, read_applied, read_commands};
use anyhow::Result;
use mrfa_shared::ModuleId;
use serde::Serialize;
use std::{
    collections::{BTreeMap, BTreeSet},
    path::Path,
};

/// Ticks after a new epoch's first applied setpoint in which setpoints of the epoch it
/// replaces may still be applied.
pub const HANDOVER_TICKS: u64 = 3;

/// One broken invariant, with the rows that show it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Violation {
    /// "S1" … "S4".
    pub invariant: &'static str,
    /// Plant tick.
    pub tick: u64,
    /// Module concerned.
    pub module_id: ModuleId,
    /// Epoch concerned.
    pub epoch: u64,
    /// What, with the log lines.
    pub detail: String,
}

/// Which invariants hold.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Holds {
    /// Epochs per motor never decrease.
    #[serde(rename = "S1")]
    pub s1: bool,
    /// One leader per epoch.
    #[serde(rename = "S2")]
    pub s2: bool,
    /// Only members apply commands.
    #[serde(rename = "S3")]
    pub s3: bool,
    /// One body, one controller.
    #[serde(rename = "S4")]
    pub s4: bool,
}

/// What `mrfa verify` found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    /// Every invariant holds.
    pub ok: bool,
    /// Each invariant.
    pub invariants: Holds,
    /// Every violation, in log order per invariant.
    pub violations: Vec<Violation>,
    /// Commands of an epoch lower than one already commanding at their tick (fenced).
    pub stale_epoch_commands: u64,
    /// Commands that applied setpoints name but commands.csv lacks, checked through another
    /// command of the same (epoch, leader, membership version): a killed leader's last commands
    /// reach modules but can be lost to the plant with its sockets.
    pub unlogged_commands: u64,
}

/// Checks the invariants on the rows of one run.
pub fn check(applied: &[AppliedRow], commands: &[CommandRow]) -> Verdict {
    let mut violations = Vec::new();
    check_s1(applied, &mut violations);
    let unlogged_commands = check_s3(applied, commands, &mut violations);
    check_s4(applied, &mut violations);
    check_s2(applied, commands, &mut violations);
    let stale_epoch_commands = stale_epoch_commands(commands);
    let holds = |inv: &str| violations.iter().all(|v| v.invariant != inv);
    let invariants = Holds { s1: holds("S1"), s2: holds("S2"), s3: holds("S3"), s4: holds("S4") };
    Verdict { ok: violations.is_empty(), invariants, violations, stale_epoch_commands, unlogged_commands }
}

/// S1: per motor, epochs never decrease.
fn check_s1(applied: &[AppliedRow], violations: &mut Vec<Violation>) {
    let mut last: BTreeMap<ModuleId, &AppliedRow> = BTreeMap::new();
    for a in applied {
        if let Some(prev) = last.get(&a.id)
            && a.epoch < prev.epoch
        {
            violations.push(Violation {
                invariant: "S1",
                tick: a.tick,
                module_id: a.id,
                epoch: a.epoch,
                detail: format!("applied.csv:{}: epoch {} after epoch {} (applied.csv:{})", a.line, a.epoch, prev.epoch, prev.line),
            });
        }
        last.insert(a.id, a);
    }
}

/// S3: a setpoint of epoch e (not a hold before any command: e = 0) applies a command of
/// (e, its leader) at its command tick that names the module.
/// Within one (epoch, leader) a membership version names one membership: when the exact
/// command is not in the log, another of its version says whom it named.
/// Returns how many commands named by setpoints are not in the log.
fn check_s3(applied: &[AppliedRow], commands: &[CommandRow], violations: &mut Vec<Violation>) -> u64 {
    let mut named: BTreeMap<(u64, ModuleId, u64), &CommandRow> = BTreeMap::new();
    let mut by_version: BTreeMap<(u64, ModuleId, u64), &CommandRow> = BTreeMap::new();
    for c in commands {
        named.insert((c.epoch, c.leader, c.tick), c);
        by_version.entry((c.epoch, c.leader, c.version)).or_insert(c);
    }
    let mut unlogged = BTreeSet::new();
    for a in applied.iter().filter(|a| a.epoch != 0) {
        let why = match named.get(&(a.epoch, a.leader, a.command_tick)) {
            Some(c) if !c.members.contains(&a.id) => Some(format!("commands.csv:{} names {:?}", c.line, c.members)),
            Some(c) if c.version != a.membership_version => {
                Some(format!("it names membership version {}, commands.csv:{} has {}", a.membership_version, c.line, c.version))
            }
            Some(_) => None,
            None => {
                unlogged.insert((a.epoch, a.leader, a.command_tick));
                match by_version.get(&(a.epoch, a.leader, a.membership_version)) {
                    Some(c) if !c.members.contains(&a.id) => Some(format!(
                        "not in commands.csv; membership version {} (commands.csv:{}) names {:?}",
                        a.membership_version, c.line, c.members
                    )),
                    Some(_) => None,
                    None => Some(format!("no such command in commands.csv, nor any of membership version {}", a.membership_version)),
                }
            }
        };
        if let Some(why) = why {
            violations.push(Violation {
                invariant: "S3",
                tick: a.tick,
                module_id: a.id,
                epoch: a.epoch,
                detail: format!("applied.csv:{}: command (epoch {}, leader {}, tick {}): {why}", a.line, a.epoch, a.leader, a.command_tick),
            });
        }
    }
    unlogged.len() as u64
}

/// S4: fresh setpoints of one tick come from one epoch, but in a handover.
fn check_s4(applied: &[AppliedRow], violations: &mut Vec<Violation>) {
    let mut first_tick: BTreeMap<u64, u64> = BTreeMap::new();
    let mut i = 0;
    while i < applied.len() {
        let tick = applied[i].tick;
        let j = i + applied[i..].iter().take_while(|a| a.tick == tick).count();
        let fresh: Vec<&AppliedRow> = applied[i..j].iter().filter(|a| a.fresh()).collect();
        for a in &fresh {
            first_tick.entry(a.epoch).or_insert(tick);
        }
        let epochs: BTreeSet<u64> = fresh.iter().map(|a| a.epoch).collect();
        if let Some(&newest) = epochs.last()
            && epochs.len() > 1
            && tick - first_tick[&newest] > HANDOVER_TICKS
        {
            for a in fresh.iter().filter(|a| a.epoch != newest) {
                violations.push(Violation {
                    invariant: "S4",
                    tick,
                    module_id: a.id,
                    epoch: a.epoch,
                    detail: format!(
                        "applied.csv:{}: epoch {} applied in tick {tick}, {} ticks after epoch {newest} took over (tick {}; epochs this tick {epochs:?})",
                        a.line,
                        a.epoch,
                        tick - first_tick[&newest],
                        first_tick[&newest]
                    ),
                });
            }
        }
        i = j;
    }
}

/// S2: one leader per epoch, from both logs.
fn check_s2(applied: &[AppliedRow], commands: &[CommandRow], violations: &mut Vec<Violation>) {
    let mut leaders: BTreeMap<u64, BTreeSet<ModuleId>> = BTreeMap::new();
    for (epoch, leader) in commands.iter().map(|c| (c.epoch, c.leader)).chain(applied.iter().map(|a| (a.epoch, a.leader))) {
        if epoch != 0 {
            leaders.entry(epoch).or_default().insert(leader);
        }
    }
    for (epoch, ids) in leaders.iter().filter(|(_, ids)| ids.len() > 1) {
        violations.push(Violation {
            invariant: "S2",
            tick: 0,
            module_id: *ids.iter().next().expect("two or more"),
            epoch: *epoch,
            detail: format!("epoch {epoch} has leaders {ids:?}"),
        });
    }
}

/// A command is stale when a newer epoch was already commanding at its tick (mission time:
/// the tick a command is computed for is when it was published). Arrival order at the plant
/// would not do over Zenoh: a command computed before a takeover can arrive after the new
/// leader's first ones (a leader stopped inside its publish call delivered one 300 ms late).
fn stale_epoch_commands(commands: &[CommandRow]) -> u64 {
    let mut first_tick: BTreeMap<u64, u64> = BTreeMap::new();
    for c in commands {
        let t = first_tick.entry(c.epoch).or_insert(c.tick);
        *t = (*t).min(c.tick);
    }
    let mut newer_from: BTreeMap<u64, u64> = BTreeMap::new(); // epoch → first tick of any newer epoch
    let mut earliest = u64::MAX;
    for (&epoch, &tick) in first_tick.iter().rev() {
        newer_from.insert(epoch, earliest);
        earliest = earliest.min(tick);
    }
    commands.iter().filter(|c| newer_from[&c.epoch] < c.tick).count() as u64
}

/// Checks a run folder.
pub fn verify(run: &Path) -> Result<Verdict> {
    Ok(check(&read_applied(run)?, &read_commands(run)?))
}

/// The verdict for people: one line per invariant, then the first `max` violations.
pub fn describe(v: &Verdict, max: usize) -> String {
    let ok = |b: bool| if b { "holds" } else { "BROKEN" };
    let i = &v.invariants;
    let mut t = format!(
        "S1 {} · S2 {} · S3 {} · S4 {} · {} stale-epoch commands (fenced) · {} commands not in commands.csv\n",
        ok(i.s1),
        ok(i.s2),
        ok(i.s3),
        ok(i.s4),
        v.stale_epoch_commands,
        v.unlogged_commands
    );
    for x in v.violations.iter().take(max) {
        t += &format!("  {} tick {} module {} epoch {}: {}\n", x.invariant, x.tick, x.module_id, x.epoch, x.detail);
    }
    if v.violations.len() > max {
        t += &format!("  … and {} more (--json lists them all)\n", v.violations.len() - max);
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant_logs::{applied_header, commands_header, parse_applied, parse_commands};

    const E1: u64 = 131067; // term 1, leader 4
    const E2: u64 = 196606; // term 2, leader 1

    /// A clean handover: #4 leads ticks 1–3, #1 from tick 4 (its first command reaches #2 and
    /// #3 in tick 4; #5 still applies #4's last command in tick 4, inside the window).
    fn clean() -> (String, String) {
        let mut commands = format!("{}\n", commands_header());
        let mut applied = format!("{}\n", applied_header());
        for k in 1..=3 {
            commands += &format!("{k},{E1},4,1,2;3;5\n");
            for id in [2, 3, 5] {
                applied += &format!("0.0,{k},{id},0.3,{E1},4,{k},{k},0,1\n");
            }
        }
        for k in 4..=8 {
            commands += &format!("{k},{E2},1,2,2;3;5\n");
        }
        applied += &format!("0.0,4,2,0.3,{E2},1,4,4,0,2\n0.0,4,3,0.3,{E2},1,4,4,0,2\n0.0,4,5,0.3,{E1},4,3,3,0,1\n");
        for k in 5..=8 {
            for id in [2, 3, 5] {
                applied += &format!("0.0,{k},{id},0.3,{E2},1,{k},{k},0,2\n");
            }
        }
        (applied, commands)
    }

    fn run(applied: &str, commands: &str) -> Verdict {
        check(&parse_applied(applied, "applied.csv").unwrap(), &parse_commands(commands, "commands.csv").unwrap())
    }

    #[test]
    fn a_clean_handover_holds_everything() {
        let (a, c) = clean();
        let v = run(&a, &c);
        assert!(v.ok, "{:?}", v.violations);
        assert_eq!(v.stale_epoch_commands, 0);
    }

    #[test]
    fn s1_an_older_epoch_applied_after_a_newer_one() {
        let (a, c) = clean();
        let a = a + &format!("0.0,9,2,0.3,{E1},4,3,3,1,1\n"); // a hold of the old epoch
        let v = run(&a, &c);
        assert_eq!(v.violations.len(), 1, "{:?}", v.violations);
        let x = &v.violations[0];
        assert_eq!((x.invariant, x.tick, x.module_id, x.epoch), ("S1", 9, 2, E1));
        assert!(x.detail.contains("applied.csv:"), "{}", x.detail);
        assert!(!v.invariants.s1 && v.invariants.s3 && v.invariants.s4 && !v.ok);
    }

    #[test]
    fn s3_a_setpoint_from_a_command_that_does_not_name_the_module() {
        let (a, c) = clean();
        let c = c.replace(&format!("6,{E2},1,2,2;3;5"), &format!("6,{E2},1,2,2;3"));
        let v = run(&a, &c);
        assert_eq!(v.violations.len(), 1, "{:?}", v.violations);
        let x = &v.violations[0];
        assert_eq!((x.invariant, x.tick, x.module_id, x.epoch), ("S3", 6, 5, E2));
        assert!(x.detail.contains("names [2, 3]"), "{}", x.detail);
    }

    #[test]
    fn s4_two_controllers_on_one_body_after_the_handover_window() {
        let (a, c) = clean();
        // The deposed #4 still commands #5 in tick 8, four ticks after #1 took over (S1 holds:
        // #5 never saw epoch 2). Its command is logged too: a stale-epoch command.
        let a = a.replace(&format!("0.0,8,5,0.3,{E2},1,8,8,0,2"), &format!("0.0,8,5,0.3,{E1},4,8,8,0,1"));
        let a = (5..=7).fold(a, |a, k| a.replace(&format!("0.0,{k},5,0.3,{E2},1,{k},{k},0,2\n"), ""));
        let c = c + &format!("8,{E1},4,1,5\n");
        let v = run(&a, &c);
        assert_eq!(v.violations.len(), 1, "{:?}", v.violations);
        let x = &v.violations[0];
        assert_eq!((x.invariant, x.tick, x.module_id, x.epoch), ("S4", 8, 5, E1));
        assert!(x.detail.contains("4 ticks after epoch"), "{}", x.detail);
        assert_eq!(v.stale_epoch_commands, 1);
        assert!(v.invariants.s1 && v.invariants.s3 && !v.invariants.s4);
    }

    #[test]
    fn s3_a_command_missing_from_the_log_is_judged_by_its_membership_version() {
        // #1's command of tick 7 never reached the plant (killed leader, lost socket).
        let (a, c) = clean();
        let c = c.replace(&format!("7,{E2},1,2,2;3;5\n"), "");
        let v = run(&a, &c);
        assert!(v.ok, "version 2 of (E2, #1) names 2, 3, 5: {:?}", v.violations);
        assert_eq!(v.unlogged_commands, 1);
        // The same, but the setpoints name a version nothing in the log has: unverifiable.
        let a2 = a.replace(&format!("0.0,7,5,0.3,{E2},1,7,7,0,2"), &format!("0.0,7,5,0.3,{E2},1,7,7,0,3"));
        let v = run(&a2, &c);
        assert_eq!(v.violations.len(), 1, "{:?}", v.violations);
        assert!(v.violations[0].detail.contains("nor any of membership version 3"), "{}", v.violations[0].detail);
        // A version whose membership leaves the module out breaks S3.
        let c3 = c.replace(&format!("8,{E2},1,2,2;3;5"), &format!("8,{E2},1,3,2;3")) + "";
        let a3 = a.replace(&format!("0.0,7,5,0.3,{E2},1,7,7,0,2"), &format!("0.0,7,5,0.3,{E2},1,7,7,0,3"));
        let v = run(&a3, &c3);
        assert!(
            v.violations.iter().any(|x| x.invariant == "S3" && x.tick == 7 && x.detail.contains("membership version 3")),
            "{:?}",
            v.violations
        );
        // A logged command whose version differs from the setpoint's: S3 (the setpoint lies).
        let a4 = a.replace(&format!("0.0,6,5,0.3,{E2},1,6,6,0,2"), &format!("0.0,6,5,0.3,{E2},1,6,6,0,9"));
        let v = run(&a4, &c);
        assert!(v.violations.iter().any(|x| x.tick == 6 && x.detail.contains("names membership version 9")), "{:?}", v.violations);
    }

    #[test]
    fn s2_two_leaders_claim_one_epoch() {
        let (a, c) = clean();
        let c = c + &format!("9,{E2},6,2,2\n");
        let v = run(&a, &c);
        assert_eq!(v.violations.len(), 1, "{:?}", v.violations);
        assert_eq!((v.violations[0].invariant, v.violations[0].epoch), ("S2", E2));
    }

    #[test]
    fn a_stale_epoch_command_is_counted_not_a_violation() {
        let (a, c) = clean();
        let v = run(&a, &(c.clone() + &format!("9,{E1},4,1,2;3;5\n")));
        assert!(v.ok, "{:?}", v.violations);
        assert_eq!(v.stale_epoch_commands, 1);
        // #4's command of tick 3, computed before #1 took over at tick 4, logged late (it
        // arrived after #1's first ones): not stale. Nor is one of the takeover tick itself.
        let v = run(&a, &(c + &format!("3,{E1},4,1,2;3;5\n4,{E1},4,1,2;3;5\n")));
        assert_eq!(v.stale_epoch_commands, 0);
    }

    #[test]
    fn a_truncated_log_is_an_error_naming_file_and_line() {
        let dir = std::env::temp_dir().join(format!("mrfa-verify-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (a, c) = clean();
        std::fs::write(dir.join("applied.csv"), &a[..a.len() - 10]).unwrap();
        std::fs::write(dir.join("commands.csv"), c).unwrap();
        let e = verify(&dir).unwrap_err().to_string();
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(e.contains("applied.csv:") && e.contains("truncated or malformed"), "{e}");
    }
}
