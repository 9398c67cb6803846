//! Why a flight crashed: the plant only sees the end (`tilt 60.0 deg beyond 60 deg`); the logs
//! show what came first. In the seconds before the crash this looks for modules that stopped
//! getting fresh setpoints (stale), motors pinned at 0 or 1 (saturation), motor verdicts,
//! elections and the actions injected, and tells them in the order they began. Pure function
//! of the logs.

use crate::{
    attribution::{Election, MotorVerdict},
    plant_logs::AppliedRow,
    supervisor::ActionRecord,
};
use mrfa_shared::ModuleId;
use serde::Serialize;
use std::collections::BTreeMap;

/// How far before the crash incidents are looked for [s].
pub const LOOKBACK_S: f64 = 3.0;
/// A module without a fresh setpoint this long is stale [s] (the default ESC timeout).
pub const STALE_S: f64 = 0.05;
/// A motor pinned at a bound this long is saturated [s].
pub const SATURATED_S: f64 = 0.1;
/// Within this of 0 or 1 a PWM is at its bound.
const AT_BOUND: f64 = 1e-3;

/// Something seen before a crash.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Incident {
    /// When it began (mission time) [s].
    pub t_s: f64,
    /// What.
    pub what: String,
}

/// The crash time in the plant's crash text (`t = 11.100 s: tilt …`).
pub fn crash_time(crash: &str) -> Option<f64> {
    crash.strip_prefix("t = ")?.split_once(" s:")?.0.trim().parse().ok()
}

fn ids(list: &[ModuleId]) -> String {
    list.iter().map(|i| format!("#{i}")).collect::<Vec<_>>().join(", ")
}

/// Stale modules: a gap of at least [`STALE_S`] in a module's fresh setpoints that began in
/// the window (one incident per start tick, the modules that went stale together).
fn stale(applied: &[AppliedRow], dt: f64, from_tick: u64, crash_tick: u64) -> Vec<Incident> {
    let gap = (STALE_S / dt).round().max(1.0) as u64;
    let mut fresh: BTreeMap<ModuleId, Vec<u64>> = BTreeMap::new();
    for r in applied.iter().filter(|r| r.fresh() && r.tick <= crash_tick) {
        fresh.entry(r.id).or_default().push(r.tick);
    }
    let mut starts: BTreeMap<u64, Vec<ModuleId>> = BTreeMap::new();
    for (id, ticks) in &fresh {
        let ends = ticks.windows(2).map(|w| (w[0], w[1])).chain(ticks.last().map(|&l| (l, crash_tick)));
        if let Some((last, _)) = ends.into_iter().find(|&(a, b)| b - a > gap && a + 1 >= from_tick) {
            starts.entry(last + 1).or_default().push(*id);
        }
    }
    starts
        .into_iter()
        .map(|(tick, m)| Incident {
            t_s: tick as f64 * dt,
            what: format!("{} stale (no fresh setpoint for more than {:.0} ms)", ids(&m), STALE_S * 1e3),
        })
        .collect()
}

/// Saturation: the first run of at least [`SATURATED_S`] in which some motor sat at 0 or 1
/// (motors in `faulted` left out: a dead motor's setpoint is 0 by design).
fn saturation(applied: &[AppliedRow], dt: f64, from_tick: u64, crash_tick: u64, faulted: &[ModuleId]) -> Option<Incident> {
    let mut pinned: BTreeMap<u64, Vec<ModuleId>> = BTreeMap::new();
    for r in applied.iter().filter(|r| r.fresh() && (from_tick..=crash_tick).contains(&r.tick) && !faulted.contains(&r.id)) {
        if r.u <= AT_BOUND || r.u >= 1.0 - AT_BOUND {
            pinned.entry(r.tick).or_default().push(r.id);
        }
    }
    let need = (SATURATED_S / dt).round().max(1.0) as u64;
    let (mut start, mut prev, mut who): (Option<u64>, u64, Vec<ModuleId>) = (None, 0, Vec::new());
    for (&tick, m) in &pinned {
        match start {
            Some(_) if tick == prev + 1 => {}
            _ => {
                start = Some(tick);
                who.clear();
            }
        }
        prev = tick;
        for id in m {
            if !who.contains(id) {
                who.push(*id);
            }
        }
        if let Some(s) = start.filter(|&s| tick + 1 - s >= need) {
            who.sort_unstable();
            return Some(Incident { t_s: s as f64 * dt, what: format!("motors {} saturated at 0 or 1", ids(&who)) });
        }
    }
    None
}

/// The incidents in the [`LOOKBACK_S`] before `crash_t_s`, in order, and the sentence for
/// summary.json `crash_reason`: the first cause, what followed, and the plant's crash.
pub fn explain(
    crash: &str,
    crash_t_s: f64,
    applied: &[AppliedRow],
    dt: f64,
    elections: &[Election],
    verdicts: &[MotorVerdict],
    actions: &[ActionRecord],
) -> (String, Vec<Incident>) {
    let from_s = (crash_t_s - LOOKBACK_S).max(0.0);
    let (from_tick, crash_tick) = ((from_s / dt).floor() as u64, (crash_t_s / dt).ceil() as u64);
    let window = |t: f64| t >= from_s && t <= crash_t_s;
    // Injected actions first: at equal times the (stable) sort keeps them before what they caused.
    let mut seen: Vec<Incident> = actions
        .iter()
        .filter(|a| a.ok && window(a.t_s) && !mrfa_shared::events::plant_only(&a.kind))
        .map(|a| Incident { t_s: a.t_s, what: format!("{} #{} injected ({})", a.kind, a.id, a.message) })
        .collect();
    seen.extend(stale(applied, dt, from_tick, crash_tick));
    let faulted: Vec<ModuleId> = verdicts.iter().filter(|v| v.verdict != "healthy" && v.t_s <= crash_t_s).map(|v| v.module).collect();
    seen.extend(saturation(applied, dt, from_tick, crash_tick, &faulted));
    for v in verdicts.iter().filter(|v| v.verdict != "healthy" && window(v.t_s)) {
        let why = if v.fault_injected { "injected fault" } else { "no fault injected" };
        seen.push(Incident { t_s: v.t_s, what: format!("#{} motor verdict {} ({why})", v.module, v.verdict) });
    }
    for e in elections.iter().filter(|e| window(e.t_s)) {
        seen.push(Incident { t_s: e.t_s, what: format!("#{} elected ({})", e.leader, e.cause.name()) });
    }
    seen.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    let told: Vec<String> = seen.iter().map(|i| format!("{} at t = {:.3} s", i.what, i.t_s)).collect();
    let reason = match told.split_first() {
        None => format!("{crash} (nothing seen in the {LOOKBACK_S} s before)"),
        Some((first, [])) => format!("first {first}; crashed {crash}"),
        Some((first, rest)) => format!("first {first}; then {}; crashed {crash}", rest.join("; ")),
    };
    (reason, seen)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attribution::Cause;

    const DT: f64 = 0.001;

    fn row(tick: u64, id: ModuleId, u: f64, hold: u8) -> AppliedRow {
        AppliedRow {
            line: 0,
            t_s: tick as f64 * 1e-3,
            tick,
            id,
            u,
            epoch: 1,
            leader: 4,
            setpoint_tick: tick,
            command_tick: tick,
            hold,
            membership_version: 1,
        }
    }

    #[test]
    fn the_crash_time_is_read_from_the_plant_text() {
        assert_eq!(crash_time("t = 11.100 s: tilt 60.0 deg beyond 60 deg"), Some(11.1));
        assert_eq!(crash_time("tilt"), None);
    }

    #[test]
    fn stale_modules_come_first_then_saturation_then_the_crash() {
        // Six modules at hover until tick 10000; #2 and #3 stop getting fresh setpoints at
        // 10001 (holds), the others saturate from 10200; the crash at 11.0 s.
        let mut applied = Vec::new();
        for tick in 8000..=11000u64 {
            for id in 1..=6u16 {
                let stale = (id == 2 || id == 3) && tick > 10000;
                let u = if tick >= 10200 && id == 1 { 1.0 } else { 0.3 };
                applied.push(row(tick, id, u, if stale { 1 } else { 0 }));
            }
        }
        let elections = [
            Election { t_s: 10.3, leader: 1, epoch: 2, term: 2, cause: Cause::Spurious },
            Election { t_s: 0.0, leader: 4, epoch: 1, term: 1, cause: Cause::Start },
        ];
        let (reason, seen) = explain("t = 11.000 s: tilt 60.0 deg beyond 60 deg", 11.0, &applied, DT, &elections, &[], &[]);
        let whats: Vec<&str> = seen.iter().map(|i| i.what.as_str()).collect();
        assert_eq!(
            whats,
            ["#2, #3 stale (no fresh setpoint for more than 50 ms)", "motors #1 saturated at 0 or 1", "#1 elected (spurious)"],
            "{seen:?}"
        );
        assert!(approx::abs_diff_eq!(seen[0].t_s, 10.001, epsilon = 1e-9) && approx::abs_diff_eq!(seen[1].t_s, 10.2, epsilon = 1e-9));
        assert!(reason.starts_with("first #2, #3 stale"), "{reason}");
        assert!(reason.ends_with("crashed t = 11.000 s: tilt 60.0 deg beyond 60 deg"), "{reason}");
    }

    #[test]
    fn a_module_that_vanishes_is_stale_and_short_gaps_are_not() {
        let mut applied = Vec::new();
        for tick in 0..=3000u64 {
            // #1 misses 30 ticks (less than 50 ms): not stale. #5 vanishes at 2500.
            if !(1000..1030).contains(&tick) {
                applied.push(row(tick, 1, 0.3, 0));
            }
            if tick < 2500 {
                applied.push(row(tick, 5, 0.3, 0));
            }
        }
        let (_, seen) = explain("t = 3.000 s: ground impact at 3.10 m/s", 3.0, &applied, DT, &[], &[], &[]);
        assert_eq!(seen.len(), 1, "{seen:?}");
        assert_eq!(seen[0].what, "#5 stale (no fresh setpoint for more than 50 ms)");
        approx::assert_abs_diff_eq!(seen[0].t_s, 2.5, epsilon = 1e-9);
    }

    #[test]
    fn verdicts_are_told_with_whether_a_fault_explains_them_and_nothing_seen_says_so() {
        let v = MotorVerdict { t_s: 2.0, module: 4, verdict: "degraded", detail: String::new(), fault_injected: false };
        let (reason, _) = explain("t = 3.000 s: tilt", 3.0, &[], DT, &[], &[v], &[]);
        assert_eq!(reason, "first #4 motor verdict degraded (no fault injected) at t = 2.000 s; crashed t = 3.000 s: tilt");
        let (reason, seen) = explain("t = 3.000 s: tilt", 3.0, &[], DT, &[], &[], &[]);
        assert!(seen.is_empty() && reason.contains("nothing seen"), "{reason}");
    }
}
