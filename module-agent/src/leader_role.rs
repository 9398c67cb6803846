//! The coordinator role of the elected leader: which docked module enters the model how (its
//! slot), rebuilding the model and reallocating when a slot changes, and the command of each
//! tick. Pure: the agent's roster and mission time in, a command and notes out.

use array_coordinator::{
    alloc::MotorHealth,
    control::{ftsmc::Controller, gains::GainSet},
    coordinator::{ColumnRamp, Coordinator, LandingPlan, Measurement, Ramp},
};
use mrfa_shared::{
    ModuleId, ModuleSpec,
    model::{ArrayModel, ModelKind},
    params::ModuleParams,
    scenario::Scenario,
    wire::{
        MAX_MODULES,
        agent_to_all::EventKind,
        coordinator_to_agent::{ArrayCommand, MAX_RAMPS, RampEntry},
        plant_to_agent::ModuleReading,
    },
};
use nalgebra::Vector3;
use std::collections::{BTreeMap, BTreeSet};

mod roster;
pub use roster::{Roster, Slot};

/// Something the role did that the agent logs as an event (kind, value, text, module concerned).
#[derive(Debug, Clone, PartialEq)]
pub struct Note {
    /// What the event reports.
    pub kind: EventKind,
    /// The event's value.
    pub value: f64,
    /// Human-readable text.
    pub text: String,
    /// The module concerned (0: the leader itself).
    pub about: ModuleId,
}

impl Note {
    fn new(kind: EventKind, value: f64, text: impl Into<String>) -> Self {
        Self { kind, value, text: text.into(), about: 0 }
    }
}

/// The fixed inputs of the role: who leads, the array's parameters, the flight's scenario.
#[derive(Debug, Clone, Copy)]
pub struct RoleSetup<'a> {
    /// This module (the origin of the model).
    pub me: ModuleId,
    /// Module parameters.
    pub params: &'a ModuleParams,
    /// Profile, control settings and environment.
    pub scenario: &'a Scenario,
    /// Controller gains.
    pub gains: &'a GainSet,
}

struct Built {
    coordinator: Coordinator,
    ids: Vec<ModuleId>,
    key: Vec<(ModuleId, Slot)>,
    kind: ModelKind,
}

/// The coordinator role: empty until the first tick this agent commands.
#[derive(Default)]
pub struct LeaderRole {
    built: Option<Built>,
    /// Counts model builds: each rebuild is a new membership version on the wire.
    membership_version: u64,
    /// The live set of the previous tick (membership-change notes).
    last_live: Option<Vec<ModuleId>>,
    /// Columns ramping in or out, and since when (mission time) [s].
    ramps: BTreeMap<ModuleId, (Ramp, f64)>,
    /// The payload estimate last reported: (mission time, mass [kg], CoM in the lattice frame [m]).
    reported: Option<(f64, f64, [f64; 2])>,
    /// What the last command this agent accepted said of the flight, where its own coordinator
    /// starts when it becomes the leader.
    inherited: Inherited,
    /// Buffers kept from tick to tick (the tick path allocates nothing): the live ids, the
    /// slots, their key and their health.
    live_ids: Vec<ModuleId>,
    slots: Vec<(ModuleSpec, Slot)>,
    key: Vec<(ModuleId, Slot)>,
    health: Vec<MotorHealth>,
}

/// The flight state a command hands over to whoever leads next (issue 16, bumpless handover).
#[derive(Debug, Clone, Copy, Default)]
struct Inherited {
    /// The payload estimate (ArrayCommand::payload).
    payload: [f64; 3],
    /// The emergency landing being flown.
    landing: Option<LandingPlan>,
    /// The column ramps in progress.
    ramps: [RampEntry; MAX_RAMPS],
}

/// An estimate is reported when the mass moved by this fraction or the CoM by this much since
/// the last report, at most once per [`ESTIMATE_REPORT_S`].
const ESTIMATE_MASS_STEP: f64 = 0.02;
const ESTIMATE_COM_STEP_M: f64 = 0.005;
const ESTIMATE_REPORT_S: f64 = 0.5;

/// The ESTIMATE note when the coordinator's estimate moved enough since `reported`.
fn estimate_note(c: &Coordinator, t_s: f64, reported: &mut Option<(f64, f64, [f64; 2])>) -> Option<Note> {
    let e = c.payload_estimate()?;
    let nominal = c.nominal();
    let (mass, com) = e.totals(&nominal, &c.model().reference_in_lattice_m);
    // Nothing reported yet: the first estimate is news.
    let moved = match *reported {
        None => true,
        Some((_, m0, c0)) => {
            (mass - m0).abs() > ESTIMATE_MASS_STEP * nominal.mass_kg || (com[0] - c0[0]).hypot(com[1] - c0[1]) > ESTIMATE_COM_STEP_M
        }
    };
    let t0 = reported.map_or(f64::NEG_INFINITY, |r| r.0);
    if !moved || t_s - t0 < ESTIMATE_REPORT_S {
        return None;
    }
    *reported = Some((t_s, mass, com));
    let text = format!(
        "mass {mass:.3} kg ({:+.3} kg vs model), CoM ({:+.0}, {:+.0}) mm in the lattice frame",
        e.delta_mass_kg,
        com[0] * 1e3,
        com[1] * 1e3
    );
    Some(Note::new(EventKind::Estimate, mass, text))
}

/// True when a slot's motor takes a share of the allocation.
fn driven(slot: Slot) -> bool {
    matches!(slot, Slot::Live(MotorHealth::Healthy | MotorHealth::Degraded(_)))
}

fn leaving(slot: Slot) -> bool {
    matches!(slot, Slot::Leaving(_))
}

/// The PWM at which a leaver's motor carries its own weight: `hover_u` (m g / K_f) healthy,
/// hover_u / η degraded (its thrust is η K_f u), at most full throttle.
fn own_weight_u(hover_u: f64, slot: Slot) -> f64 {
    match slot {
        Slot::Leaving(MotorHealth::Degraded(eta)) if eta > 0.0 => (hover_u / eta).min(1.0),
        _ => hover_u,
    }
}

impl LeaderRole {
    /// Leadership starts afresh (claimed) or ended (stood down): the next tick rebuilds.
    pub fn reset(&mut self, forget_members: bool) {
        self.built = None;
        self.ramps.clear();
        self.reported = None;
        if forget_members {
            self.last_live = None;
        }
    }

    /// Notes the flight state an accepted command carries (the leader's payload estimate,
    /// emergency landing and column ramps), kept for a takeover.
    pub fn inherit(&mut self, c: &ArrayCommand) {
        let [since_s, from_z_m, yaw_rad] = c.landing_plan;
        self.inherited = Inherited {
            payload: c.payload,
            landing: (c.landing == 1).then_some(LandingPlan { since_s, from_z_m, yaw_rad }),
            ramps: c.ramps,
        };
    }

    /// While no model is built (the first tick of a term): the flight state the role would
    /// take over ([`Self::inherit`]); None once built. The coordinator journal records it.
    pub fn pending_inheritance(&self) -> Option<crate::journal::Inheritance> {
        if self.built.is_some() {
            return None;
        }
        let i = &self.inherited;
        let (landing, landing_plan) = match i.landing {
            Some(p) => (1, [p.since_s, p.from_z_m, p.yaw_rad]),
            None => (0, [0.0; 3]),
        };
        Some(crate::journal::Inheritance { payload: i.payload, landing, landing_plan, ramps: i.ramps })
    }

    /// The current membership version.
    pub fn membership_version(&self) -> u64 {
        self.membership_version
    }

    fn membership_notes(&mut self, live_ids: &[ModuleId], transport_dead: &BTreeSet<ModuleId>, notes: &mut Vec<Note>) {
        if self.last_live.as_deref() == Some(live_ids) {
            return; // unchanged: nothing to note (and nothing to allocate)
        }
        let Some(prev) = self.last_live.replace(live_ids.to_vec()) else { return };
        for &id in prev.iter().filter(|id| !live_ids.contains(id)) {
            let dead = transport_dead.contains(&id);
            let how = if dead { "the transport reports its process dead" } else { "its presence is stale" };
            notes.push(Note { about: id, ..Note::new(EventKind::MemberLost, dead as u8 as f64, format!("module {id} lost: {how}")) });
        }
        for &id in live_ids.iter().filter(|id| !prev.contains(id)) {
            notes.push(Note { about: id, ..Note::new(EventKind::MemberJoined, 0.0, format!("module {id} is live")) });
        }
    }

    /// Rebuilds the model when a slot or the model kind changed; otherwise only the health of a
    /// lost motor's predicted output is updated. False: no model could ever be built.
    fn refresh(&mut self, setup: &RoleSetup, roster: &Roster, notes: &mut Vec<Note>) -> bool {
        let env = &setup.scenario.environment;
        let (mut slots, mut key, mut health) =
            (std::mem::take(&mut self.slots), std::mem::take(&mut self.key), std::mem::take(&mut self.health));
        roster.slots_into(&mut slots);
        key.clear();
        key.extend(slots.iter().map(|(s, slot)| (s.id, *slot)));
        health.clear();
        health.extend(slots.iter().map(|(s, slot)| roster.slot_health(s.id, *slot, env.esc_timeout_s, env.motor_tau_s)));
        let result = self.refresh_with(setup, roster, &slots, &key, &health, notes);
        (self.slots, self.key, self.health) = (slots, key, health);
        result
    }

    // One function (~85 lines): the rebuild decision and the rebuild share the new key, the
    // previous model and the notes; the helpers it needs are already apart.
    fn refresh_with(
        &mut self,
        setup: &RoleSetup,
        roster: &Roster,
        slots: &[(ModuleSpec, Slot)],
        key: &[(ModuleId, Slot)],
        health: &[MotorHealth],
        notes: &mut Vec<Note>,
    ) -> bool {
        // An emergency landing flies on the CoM-aware model (MATH.md §16): at a corner of the
        // box (MRFA-1 without #2 and #6) the origin model's gravity compensation pins the total
        // thrust to the weight, and the array could not descend.
        // A new leader of a landing array flies the landing its predecessor began.
        let landing = match self.built.as_ref() {
            Some(b) => b.coordinator.landing(),
            None => self.inherited.landing.is_some(),
        };
        let kind = if landing { ModelKind::Com } else { setup.scenario.control.model };
        let switching = self.built.as_ref().is_some_and(|b| b.kind != kind);
        let ramp_s = setup.scenario.control.ramp_s;
        if self.built.as_ref().is_some_and(|b| b.key == key && b.kind == kind) {
            let b = self.built.as_mut().expect("checked");
            if b.coordinator.health() != health {
                // Only a lost motor's predicted output moved: same model, new right-hand side.
                let _ = b.coordinator.set_health(health.to_vec());
            }
            let before = self.ramps.len();
            self.ramps.retain(|_, (ramp, since)| matches!(ramp, Ramp::Out { .. }) || roster.now_s - *since < ramp_s);
            if self.ramps.len() != before {
                let ramps = column_ramps(&self.ramps, &b.ids, ramp_s);
                b.coordinator.set_ramps(ramps);
            }
            return true;
        }
        let previous: Option<Vec<(ModuleId, Slot)>> = self.built.as_ref().map(|b| b.key.clone());
        if previous.is_none() {
            self.inherit_ramps(key, roster.now_s, ramp_s, setup.params.hover_u());
        }
        self.update_ramps(previous.as_deref(), key, roster.now_s, setup.params.hover_u(), notes);
        let specs: Vec<ModuleSpec> = slots.iter().map(|(s, _)| *s).collect();
        let model = ArrayModel::new(&specs, setup.params, setup.me, kind).map_err(|e| e.to_string());
        let result = match (model, self.built.as_mut()) {
            (Err(e), _) => Err(e),
            (Ok(model), Some(b)) => b.coordinator.reconfigure(model, health.to_vec(), setup.me).map(|_| ()).map_err(|e| e.to_string()),
            (Ok(model), None) => {
                let controller = Controller::new(setup.gains.clone(), setup.scenario.control.controller);
                let sc = setup.scenario;
                let inherited = self.inherited;
                Coordinator::new(model, health.to_vec(), controller, sc.profile.clone(), sc.control.clone(), setup.me)
                    .map(|mut coordinator| {
                        // Bumpless: the estimator starts where the last leader's was, and a
                        // landing goes on down the same descent.
                        coordinator.seed_payload(inherited.payload);
                        if let Some(plan) = inherited.landing {
                            coordinator.resume_landing(plan);
                        }
                        self.built = Some(Built { coordinator, ids: Vec::new(), key: Vec::new(), kind })
                    })
                    .map_err(|e| e.to_string())
            }
        };
        if let Err(why) = result {
            notes.push(Note::new(EventKind::Reallocated, -1.0, format!("cannot build a model: {why}")));
            return self.built.is_some();
        }
        self.membership_version += 1;
        let long_term: Vec<MotorHealth> =
            slots.iter().map(|(_, slot)| if let Slot::Live(h) = slot { *h } else { MotorHealth::Dead }).collect();
        let b = self.built.as_mut().expect("built above");
        let class = b.coordinator.classify_as(&long_term);
        b.ids = slots.iter().map(|(s, _)| s.id).collect();
        b.key = key.to_vec();
        b.kind = kind;
        b.coordinator.set_ramps(column_ramps(&self.ramps, &b.ids, ramp_s));
        let version = self.membership_version as f64;
        if switching {
            notes.push(Note::new(EventKind::Reallocated, version, "landing on the CoM-aware model"));
        }
        let live_motors = health.iter().filter(|h| !matches!(h, MotorHealth::Dead | MotorHealth::Stuck(_))).count();
        let text = format!("model of {} modules about module {}, {live_motors} driven motors", slots.len(), setup.me);
        notes.push(Note::new(EventKind::Reallocated, version, text));
        notes.push(Note::new(EventKind::Control, class.acai(), format!("{} (ACAI {:.4})", class.describe(), class.acai())));
        true
    }

    /// Takes over the ramps of the last accepted command at the first model of a term: a column
    /// still ramping in (and still driven) goes on from where it is, a leaver goes on ramping
    /// out. Ramps the old leader would have ended by now are not restarted.
    fn inherit_ramps(&mut self, key: &[(ModuleId, Slot)], now_s: f64, ramp_s: f64, hover_u: f64) {
        for r in self.inherited.ramps.iter().filter(|r| r.id != 0) {
            let Some(&(_, slot)) = key.iter().find(|(id, _)| *id == r.id) else { continue };
            if r.out == 1 && leaving(slot) {
                self.ramps.insert(r.id, (Ramp::Out { to_u: own_weight_u(hover_u, slot) }, r.since_s));
            } else if r.out == 0 && driven(slot) && now_s - r.since_s < ramp_s {
                self.ramps.insert(r.id, (Ramp::In, r.since_s));
            }
        }
    }

    /// Starts and ends column ramps for a change of slots from `previous` (None: the first model
    /// of a term, flown as it is) to `key` at `now_s`: a module that takes a share again ramps
    /// in, one that leaves ramps out to `own_weight_u`; a module that stops being driven (lost,
    /// a motor verdict) leaves the allocation at once, ramp or not.
    fn update_ramps(
        &mut self,
        previous: Option<&[(ModuleId, Slot)]>,
        key: &[(ModuleId, Slot)],
        now_s: f64,
        hover_u: f64,
        notes: &mut Vec<Note>,
    ) {
        self.ramps.retain(|id, _| key.iter().any(|(k, slot)| k == id && (driven(*slot) || leaving(*slot))));
        for &(id, slot) in key {
            let before = previous.and_then(|p| p.iter().find(|(k, _)| *k == id).map(|(_, s)| *s));
            if leaving(slot) {
                if !matches!(self.ramps.get(&id), Some((Ramp::Out { .. }, _))) {
                    let own_weight_u = own_weight_u(hover_u, slot);
                    self.ramps.insert(id, (Ramp::Out { to_u: own_weight_u }, now_s));
                    notes.push(Note {
                        about: id,
                        ..Note::new(
                            EventKind::Reallocated,
                            own_weight_u,
                            format!("module {id} ramps out to its own weight (PWM {own_weight_u:.3})"),
                        )
                    });
                }
            } else if driven(slot) && previous.is_some() && !before.is_some_and(driven) {
                self.ramps.insert(id, (Ramp::In, now_s));
                notes.push(Note { about: id, ..Note::new(EventKind::Reallocated, 0.0, format!("module {id} ramps into the allocation")) });
            }
        }
    }

    /// One tick of the role: refreshes the model, runs the controller on the leader's own
    /// reading, and returns the command (no header yet) for the live members. `epoch` is the
    /// claimed epoch; `reading` is this module's reading of the tick's frame.
    pub fn tick(
        &mut self,
        setup: &RoleSetup,
        roster: &Roster,
        transport_dead: &BTreeSet<ModuleId>,
        epoch: u64,
        frame: (u64, f64, Option<&ModuleReading>),
        notes: &mut Vec<Note>,
    ) -> Option<ArrayCommand> {
        let (tick, t_s, reading) = frame;
        let mut live_ids = std::mem::take(&mut self.live_ids);
        live_ids.clear();
        live_ids.extend(roster.live.iter().map(|m| m.spec.id));
        self.membership_notes(&live_ids, transport_dead, notes);
        let cmd = self.tick_with(setup, roster, epoch, (tick, t_s, reading), &live_ids, notes);
        self.live_ids = live_ids;
        cmd
    }

    fn tick_with(
        &mut self,
        setup: &RoleSetup,
        roster: &Roster,
        epoch: u64,
        (tick, t_s, reading): (u64, f64, Option<&ModuleReading>),
        live_ids: &[ModuleId],
        notes: &mut Vec<Note>,
    ) -> Option<ArrayCommand> {
        if !self.refresh(setup, roster, notes) {
            return None;
        }
        let reading = reading?;
        let meas = Measurement {
            z_m: reading.z_m,
            vz_m_s: reading.vz_m_s,
            euler_rad: Vector3::from(reading.euler_rad),
            body_rate_rad_s: Vector3::from(reading.body_rate_rad_s),
        };
        let b = self.built.as_mut()?;
        let out = b.coordinator.tick(t_s, &meas);
        let mut cmd =
            ArrayCommand { epoch, membership_version: self.membership_version, tick, t_s, leader_id: setup.me, ..Default::default() };
        // The membership of a command: the live docked modules (lost ones are in the model
        // for their mass, but are not told anything — S3).
        let mut n = 0;
        for (&id, &u) in b.ids.iter().zip(out.u.iter()) {
            if n < MAX_MODULES && live_ids.contains(&id) {
                cmd.ids[n] = id;
                cmd.u[n] = u;
                n += 1;
            }
        }
        cmd.count = n as u32;
        notes.extend(estimate_note(&b.coordinator, t_s, &mut self.reported));
        cmd.payload = b.coordinator.payload_in_lattice();
        if let Some(plan) = b.coordinator.landing_plan() {
            cmd.landing = 1;
            cmd.landing_plan = [plan.since_s, plan.from_z_m, plan.yaw_rad];
        }
        for (entry, (&id, &(ramp, since_s))) in cmd.ramps.iter_mut().zip(self.ramps.iter()) {
            *entry = RampEntry { since_s, id, out: matches!(ramp, Ramp::Out { .. }) as u8, _pad: [0; 5] };
        }
        Some(cmd)
    }
}

/// The coordinator's view of the ramps: model indices in place of ids.
fn column_ramps(ramps: &BTreeMap<ModuleId, (Ramp, f64)>, ids: &[ModuleId], duration_s: f64) -> Vec<ColumnRamp> {
    ramps
        .iter()
        .filter_map(|(id, &(ramp, since_s))| ids.iter().position(|m| m == id).map(|index| ColumnRamp { index, ramp, since_s, duration_s }))
        .collect()
}

#[cfg(test)]
mod tests;
