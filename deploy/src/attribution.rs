//! What explains what the array did: each election and each motor verdict of a flight set
//! against the actions that were injected (scheduled or live). An election no injected action
//! explains is `spurious`; a non-healthy motor verdict on a motor nobody faulted is a false
//! fault verdict. Pure functions of the logs.

use crate::{plant_logs::CommandRow, supervisor::ActionRecord};
use mrfa_shared::{
    ModuleId,
    events::FaultSpec,
    wire::agent_to_all::{Event, EventKind, HealthCode},
};
use serde::Serialize;

/// How long after an action an election it explains may come [s, mission time]: detection
/// (a few member timeouts) plus the claim, with room for a loaded machine.
pub const EXPLAIN_WINDOW_S: f64 = 1.0;

/// Why an election happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Cause {
    /// The first leader of the flight.
    Start,
    /// The leader's agent was killed (SIGKILL).
    #[serde(rename = "leader killed")]
    LeaderKilled,
    /// The leader's agent was stopped (SIGSTOP).
    #[serde(rename = "leader hung")]
    LeaderHung,
    /// The leader detached gracefully and handed over.
    #[serde(rename = "leader left")]
    LeaderLeft,
    /// The leader's host was cut off from the others.
    Partition,
    /// A leader change no injected action explains.
    Spurious,
}

impl Cause {
    /// The name summary.json uses.
    pub fn name(self) -> &'static str {
        match self {
            Self::Start => "start",
            Self::LeaderKilled => "leader killed",
            Self::LeaderHung => "leader hung",
            Self::LeaderLeft => "leader left",
            Self::Partition => "partition",
            Self::Spurious => "spurious",
        }
    }
}

/// One election.
#[derive(Debug, Clone, Serialize)]
pub struct Election {
    /// Mission time [s].
    pub t_s: f64,
    /// New leader.
    pub leader: ModuleId,
    /// Its epoch (fencing token, see `mrfa_shared::wire::epoch_of`).
    pub epoch: u64,
    /// The epoch's term (1, 2, …).
    pub term: u64,
    /// Why.
    pub cause: Cause,
}

/// The cause an action gives an election of the leader it hit, if any.
fn cause_of(kind: &str) -> Option<Cause> {
    match kind {
        "kill" => Some(Cause::LeaderKilled),
        "hang" => Some(Cause::LeaderHung),
        "detach" => Some(Cause::LeaderLeft),
        "cut" => Some(Cause::Partition),
        _ => None,
    }
}

/// The claims of a flight: every ELECTED event, and every epoch the plant saw commanding
/// (`commands`, at its first command's tick × `dt`) whose claim event the launcher never heard
/// (over Zenoh an event published before the launcher's subscription reached the publisher is
/// lost: a leader elected before the mission started). In epoch order, one per epoch.
pub fn claims(events: &[Event], commands: &[CommandRow], dt: f64) -> Vec<(f64, ModuleId, u64)> {
    let mut out: Vec<(f64, ModuleId, u64)> = events.iter().filter(|e| e.is(EventKind::Elected)).map(|e| (e.t_s, e.id, e.epoch)).collect();
    for c in commands {
        if !out.iter().any(|&(_, _, epoch)| epoch == c.epoch) {
            out.push((c.tick as f64 * dt, c.leader, c.epoch));
        }
    }
    out.sort_by_key(|&(_, _, epoch)| epoch);
    out
}

/// The elections of a flight ([`claims`]), each with its cause from `actions`: an executed
/// action that hit the leader in office then (kill, hang, detach, cut) explains the first
/// election within [`EXPLAIN_WINDOW_S`] after it, and only that one.
pub fn elections(events: &[Event], commands: &[CommandRow], dt: f64, actions: &[ActionRecord]) -> Vec<Election> {
    let mut used = vec![false; actions.len()];
    let mut out: Vec<Election> = Vec::new();
    for (t_s, leader, epoch) in claims(events, commands, dt) {
        let cause = if out.is_empty() {
            Cause::Start
        } else {
            let explaining = actions.iter().enumerate().find(|(i, a)| {
                let in_office = out.iter().rev().find(|el| el.t_s <= a.t_s).map(|el| el.leader);
                !used[*i]
                    && a.ok
                    && a.t_s <= t_s
                    && t_s - a.t_s <= EXPLAIN_WINDOW_S
                    && cause_of(&a.kind).is_some()
                    && (a.kind == "cut" || in_office == Some(a.id))
            });
            match explaining {
                Some((i, a)) => {
                    used[i] = true;
                    cause_of(&a.kind).unwrap_or(Cause::Spurious)
                }
                None => Cause::Spurious,
            }
        };
        out.push(Election { t_s, leader, epoch, term: mrfa_shared::wire::term_of(epoch), cause });
    }
    out
}

/// One motor verdict of a module's own agent (from ESC telemetry).
#[derive(Debug, Clone, Serialize)]
pub struct MotorVerdict {
    /// Mission time [s].
    pub t_s: f64,
    /// Module whose motor it is.
    pub module: ModuleId,
    /// healthy | dead | stuck | degraded.
    pub verdict: &'static str,
    /// The agent's words (with the estimated value).
    pub detail: String,
    /// A fault was injected on that motor before the verdict (and not cleared since).
    pub fault_injected: bool,
}

fn verdict_name(code: f64) -> &'static str {
    match HealthCode::try_from(code as u8) {
        Ok(HealthCode::Healthy) => "healthy",
        Ok(HealthCode::Dead) => "dead",
        Ok(HealthCode::Stuck) => "stuck",
        Ok(HealthCode::Degraded) => "degraded",
        Err(_) => "unknown",
    }
}

/// Every motor verdict among `events`, each told whether an injected fault explains it.
pub fn motor_verdicts(events: &[Event], actions: &[ActionRecord]) -> Vec<MotorVerdict> {
    events
        .iter()
        .filter(|e| e.is(EventKind::Health))
        .map(|e| {
            // The last executed fault action on this motor before the verdict (actions are in
            // mission-time order); `clear` undoes it.
            let last = actions.iter().rev().find(|a| a.ok && a.kind == "fault" && a.id == e.id && a.t_s <= e.t_s);
            let fault_injected = last.is_some_and(|a| a.fault != Some(FaultSpec::Clear));
            MotorVerdict { t_s: e.t_s, module: e.id, verdict: verdict_name(e.value), detail: e.text().to_string(), fault_injected }
        })
        .collect()
}

/// Non-healthy verdicts on motors with no injected fault.
pub fn false_fault_verdicts(verdicts: &[MotorVerdict]) -> u64 {
    verdicts.iter().filter(|v| v.verdict != "healthy" && !v.fault_injected).count() as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use mrfa_shared::wire::{Header, epoch_of};

    fn elected(t_s: f64, id: ModuleId, term: u64) -> Event {
        Event::new(Header::new(1, id, 0), t_s, EventKind::Elected, id, id, epoch_of(term, id), 0.0, "")
    }
    fn health(t_s: f64, id: ModuleId, code: HealthCode) -> Event {
        Event::new(Header::new(1, id, 0), t_s, EventKind::Health, id, 0, 0, f64::from(code as u8), "module: motor")
    }
    fn action(t_s: f64, kind: &str, id: ModuleId, message: &str) -> ActionRecord {
        let fault = match (kind, message) {
            ("fault", "clear") => Some(FaultSpec::Clear),
            ("fault", _) => Some(FaultSpec::Off),
            _ => None,
        };
        ActionRecord { t_s, kind: kind.into(), id, ok: true, message: message.into(), scheduled: true, fault, host: None }
    }
    fn causes(events: &[Event], actions: &[ActionRecord]) -> Vec<Cause> {
        elections(events, &[], 0.001, actions).iter().map(|e| e.cause).collect()
    }

    fn command(tick: u64, leader: ModuleId, term: u64) -> CommandRow {
        CommandRow { line: 0, tick, epoch: epoch_of(term, leader), leader, version: 1, members: vec![1, 2, 3, 4, 5, 6] }
    }

    #[test]
    fn a_claim_whose_event_was_lost_is_taken_from_the_plants_commands() {
        // #4's claim event never reached the launcher; the plant logged its commands from tick 0.
        let events = [elected(1.599, 1, 2)];
        let commands = [command(0, 4, 1), command(1, 4, 1), command(1599, 1, 2), command(1600, 1, 2)];
        let el = elections(&events, &commands, 0.001, &[action(1.5, "kill", 4, "SIGKILL")]);
        let got: Vec<(ModuleId, u64, Cause)> = el.iter().map(|e| (e.leader, e.term, e.cause)).collect();
        assert_eq!(got, [(4, 1, Cause::Start), (1, 2, Cause::LeaderKilled)]);
        assert_eq!(el[0].t_s, 0.0);
        assert_eq!(el[1].t_s, 1.599, "the event's time wins over the first command's");
    }

    #[test]
    fn each_election_gets_the_cause_of_the_action_that_hit_the_leader() {
        let events = [elected(0.1, 4, 1), elected(5.02, 1, 2), elected(8.03, 2, 3), elected(12.1, 3, 4)];
        let actions = [action(5.0, "kill", 4, "SIGKILL"), action(8.0, "hang", 1, "SIGSTOP"), action(12.0, "detach", 2, "left")];
        use Cause::*;
        assert_eq!(causes(&events, &actions), [Start, LeaderKilled, LeaderHung, LeaderLeft]);
    }

    #[test]
    fn a_leader_change_nothing_explains_is_spurious() {
        use Cause::*;
        // No action at all.
        assert_eq!(causes(&[elected(0.1, 4, 1), elected(3.0, 1, 2)], &[]), [Start, Spurious]);
        // A kill of a module that was not leading.
        assert_eq!(causes(&[elected(0.1, 4, 1), elected(5.01, 1, 2)], &[action(5.0, "kill", 2, "")]), [Start, Spurious]);
        // Too late after the kill to be its consequence.
        assert_eq!(causes(&[elected(0.1, 4, 1), elected(6.5, 1, 2)], &[action(5.0, "kill", 4, "")]), [Start, Spurious]);
        // One kill explains one election: the flap after it is spurious.
        let flap = [elected(0.1, 4, 1), elected(5.02, 1, 2), elected(5.2, 2, 3)];
        assert_eq!(causes(&flap, &[action(5.0, "kill", 4, "")]), [Start, LeaderKilled, Spurious]);
        // A refused action explains nothing.
        let refused = ActionRecord { ok: false, ..action(5.0, "detach", 4, "refused") };
        assert_eq!(causes(&[elected(0.1, 4, 1), elected(5.02, 1, 2)], &[refused]), [Start, Spurious]);
        // Faults, gusts and restarts do not move leadership.
        assert_eq!(causes(&[elected(0.1, 4, 1), elected(5.02, 1, 2)], &[action(5.0, "fault", 4, "off")]), [Start, Spurious]);
    }

    #[test]
    fn a_verdict_on_a_motor_nobody_faulted_is_false() {
        let actions = [action(3.0, "fault", 2, "off"), action(6.0, "fault", 2, "clear"), action(1.0, "kill", 5, "")];
        let events = [
            health(3.1, 2, HealthCode::Dead),     // injected
            health(6.2, 2, HealthCode::Healthy),  // recovered after the clear
            health(7.0, 2, HealthCode::Degraded), // after the clear: false
            health(2.0, 3, HealthCode::Degraded), // never faulted: false
            health(2.5, 2, HealthCode::Stuck),    // before the fault: false
            health(4.0, 6, HealthCode::Healthy),  // healthy verdicts are never false
        ];
        let v = motor_verdicts(&events, &actions);
        assert_eq!(v.iter().map(|v| v.fault_injected).collect::<Vec<_>>(), [true, false, false, false, false, false]);
        assert_eq!(v[0].verdict, "dead");
        assert_eq!(false_fault_verdicts(&v), 3);
    }
}
