//! Per-event numbers of a flight (summary.json `events`): detection, failover and
//! reallocation times and the worst excursion in the 2 s after each event, computed from the
//! launcher's action log, the agents' events and the plant's logs.

use crate::supervisor::ActionRecord;
use mrfa_shared::{
    ModuleId,
    wire::agent_to_all::{Event, EventKind},
};
use serde::Serialize;

/// How long after an event its excursion is measured [s].
pub const EXCURSION_WINDOW_S: f64 = 2.0;

/// One event's numbers.
#[derive(Debug, Clone, Serialize)]
pub struct EventMetrics {
    /// Mission time [s].
    pub t_s: f64,
    /// Kind.
    pub kind: String,
    /// Module.
    pub id: ModuleId,
    /// The host (cut and heal).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
    /// Executed (false: refused).
    pub ok: bool,
    /// What happened.
    pub message: String,
    /// Event → the change is known: the leader's membership change (member lost or joined),
    /// the new leader's claim (leader lost), or the module's own motor-health report (fault).
    pub detection_ms: Option<f64>,
    /// Leader lost → first setpoint of the new epoch applied by the plant (null unless the
    /// leader was lost).
    pub failover_ms: Option<f64>,
    /// Event → first command computed for a new membership or health (new epoch or version).
    pub reallocation_ms: Option<f64>,
    /// max |z − z_d| within 2 s after the event [m].
    pub max_altitude_excursion_m: f64,
    /// max(|φ − φ_d|, |θ − θ_d|, |ψ − ψ_d|) within 2 s after the event [deg].
    pub max_attitude_excursion_deg: f64,
    /// max(|φ − φ_d|, |θ − θ_d|) within 2 s after the event [deg] (yaw is given up after some
    /// losses; this is what "attitude first" keeps).
    pub max_tilt_excursion_deg: f64,
    /// What the leader said about control after the event ("full control", "yaw lost,
    /// landing", "uncontrollable …"), if it said anything.
    pub control: Option<String>,
}

/// Per tick: (t_s, |e_z| m, |e_φ|, |e_θ|, |e_ψ| deg).
pub type ErrorRow = (f64, f64, f64, f64, f64);

/// First applied (t_s, epoch) rows, in order.
pub type AppliedRow = (f64, u64);

/// Computes the metrics of every action. One function (~90 lines): one match arm per action
/// kind, each naming the event that ends its measurement.
pub fn metrics(
    actions: &[ActionRecord],
    events: &[Event],
    commands: &[crate::plant_logs::CommandRow],
    applied: &[AppliedRow],
    errors: &[ErrorRow],
    dt_s: f64,
) -> Vec<EventMetrics> {
    actions
        .iter()
        .map(|a| {
            let t0 = a.t_s;
            let ms = |t: f64| ((t - t0) * 1e3 * 1e3).round() / 1e3;
            let after = |e: &&Event| e.t_s >= t0 - 1e-9;
            // The command in force when the event happened, and its leader.
            let before = commands.iter().rev().find(|c| (c.tick as f64) * dt_s < t0 - 1e-9);
            let cut_modules: &[ModuleId] = a.host.as_ref().map_or(&[], |(_, m)| m.as_slice());
            let hit = |id: ModuleId| id == a.id || (a.kind == "cut" && cut_modules.contains(&id));
            let leader_lost =
                a.ok && matches!(a.kind.as_str(), "kill" | "hang" | "detach" | "cut") && before.is_some_and(|c| hit(c.leader));
            let detection_ms = if !a.ok {
                None
            } else if leader_lost {
                events.iter().filter(after).find(|e| e.is(EventKind::Elected)).map(|e| ms(e.t_s))
            } else {
                match a.kind.as_str() {
                    "kill" | "hang" => events.iter().filter(after).find(|e| e.is(EventKind::MemberLost) && e.id == a.id).map(|e| ms(e.t_s)),
                    "fault" => events.iter().filter(after).find(|e| e.is(EventKind::Health) && e.id == a.id).map(|e| ms(e.t_s)),
                    "attach" | "restart" | "resume" => {
                        events.iter().filter(after).find(|e| e.is(EventKind::MemberJoined) && e.id == a.id).map(|e| ms(e.t_s))
                    }
                    // A host: the first of its modules the leader loses (cut) or takes back (heal).
                    "cut" => {
                        events.iter().filter(after).find(|e| e.is(EventKind::MemberLost) && cut_modules.contains(&e.id)).map(|e| ms(e.t_s))
                    }
                    "heal" => events
                        .iter()
                        .filter(after)
                        .find(|e| e.is(EventKind::MemberJoined) && cut_modules.contains(&e.id))
                        .map(|e| ms(e.t_s)),
                    _ => None,
                }
            };
            let failover_ms = if leader_lost {
                let old = before.map_or(0, |c| c.epoch);
                applied.iter().find(|&&(t, epoch)| t >= t0 - 1e-9 && epoch > old).map(|&(t, _)| ms(t))
            } else {
                None
            };
            let reallocation_ms = if a.ok && !mrfa_shared::events::plant_only(&a.kind) {
                let key = before.map(|c| (c.epoch, c.version));
                commands
                    .iter()
                    .find(|c| (c.tick as f64) * dt_s >= t0 - 1e-9 && Some((c.epoch, c.version)) != key)
                    .map(|c| ms(c.tick as f64 * dt_s))
            } else {
                None
            };
            let window = errors.iter().filter(|r| r.0 >= t0 - 1e-9 && r.0 <= t0 + EXCURSION_WINDOW_S);
            let (mut z, mut att, mut tilt) = (0.0f64, 0.0f64, 0.0f64);
            for r in window {
                z = z.max(r.1);
                tilt = tilt.max(r.2).max(r.3);
                att = att.max(r.2).max(r.3).max(r.4);
            }
            let control = events
                .iter()
                .filter(|_| a.ok)
                .rev()
                .find(|e| e.t_s >= t0 - 1e-9 && e.t_s <= t0 + EXCURSION_WINDOW_S && e.is(EventKind::Control))
                .map(|e| e.text().to_string());
            EventMetrics {
                t_s: t0,
                kind: a.kind.clone(),
                id: a.id,
                host: a.host.as_ref().map(|(h, _)| h.clone()),
                ok: a.ok,
                message: a.message.clone(),
                detection_ms,
                failover_ms,
                reallocation_ms,
                max_altitude_excursion_m: z,
                max_attitude_excursion_deg: att,
                max_tilt_excursion_deg: tilt,
                control,
            }
        })
        .collect()
}
