//! The coordinator role of the elected leader: which docked module enters the model how (its
//! slot), rebuilding the model and reallocating when a slot changes, and the command of each
//! tick. Pure: the agent's roster and mission time in, a command and notes out.

use crate::{docking::predicted_output, membership::Member};
use array_coordinator::{
    alloc::MotorHealth,
    control::{ftsmc::Controller, gains::GainSet},
    coordinator::{ColumnRamp, Coordinator, Measurement, Ramp},
};
use mrfa_shared::{
    ModuleId, ModuleSpec,
    model::{ArrayModel, ModelKind},
    params::ModuleParams,
    scenario::Scenario,
    wire::{MAX_MODULES, agent_to_all::event_kind, coordinator_to_agent::ArrayCommand, plant_to_agent::ModuleReading},
};
use nalgebra::Vector3;
use std::collections::{BTreeMap, BTreeSet};

/// How a docked module enters the leader's model (its key decides when to rebuild).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Slot {
    /// Live, reporting this motor health.
    Live(MotorHealth),
    /// Graceful detach accepted: mass kept, its share ramped out to its own weight.
    Leaving,
    /// Agent lost: mass kept, column replaced by the predicted output of its ESC.
    Lost,
}

/// What the agent knows of the array at one moment, as the role needs it.
#[derive(Debug, Clone, Copy)]
pub struct Roster<'a> {
    /// Mission time [s].
    pub now_s: f64,
    /// What this agent believes is docked.
    pub docked: &'a BTreeMap<ModuleId, ModuleSpec>,
    /// Docked members whose presence is fresh and whom the transport does not report dead.
    pub live: &'a [Member],
    /// Detaches accepted by the leader (share ramped out to the own weight).
    pub leaving: &'a BTreeSet<ModuleId>,
    /// Last commanded PWM per module and when it was commanded (t_s, u).
    pub last_u: &'a BTreeMap<ModuleId, (f64, f64)>,
}

impl Roster<'_> {
    fn is_leaving(&self, m: &Member) -> bool {
        m.leaving || self.leaving.contains(&m.spec.id)
    }

    /// The model slot of each docked module, ascending id.
    pub fn slots(&self) -> Vec<(ModuleSpec, Slot)> {
        self.docked
            .values()
            .map(|spec| {
                let slot = match self.live.iter().find(|m| m.spec.id == spec.id) {
                    Some(m) if self.is_leaving(m) => Slot::Leaving,
                    Some(m) => Slot::Live(m.health),
                    None if self.leaving.contains(&spec.id) => Slot::Leaving,
                    None => Slot::Lost,
                };
                (*spec, slot)
            })
            .collect()
    }

    /// Motor health of a slot as the allocator sees it now: a lost motor is stuck at the output
    /// its ESC is predicted to hold ([`predicted_output`]), dead once that has timed out.
    pub fn slot_health(&self, id: ModuleId, slot: Slot, esc_timeout_s: f64, motor_tau_s: f64) -> MotorHealth {
        match slot {
            Slot::Live(h) => h,
            // Driven: the allocation's share is where its out-ramp starts.
            Slot::Leaving => MotorHealth::Healthy,
            Slot::Lost => self
                .last_u
                .get(&id)
                .and_then(|&(t, u)| predicted_output(u, t, self.now_s, esc_timeout_s, motor_tau_s))
                .map_or(MotorHealth::Dead, MotorHealth::Stuck),
        }
    }
}

/// Something the role did that the agent logs as an event (kind, value, text, module concerned).
#[derive(Debug, Clone, PartialEq)]
pub struct Note {
    /// [`event_kind`].
    pub kind: u16,
    /// The event's value.
    pub value: f64,
    /// Human-readable text.
    pub text: String,
    /// The module concerned (0: the leader itself).
    pub about: ModuleId,
}

impl Note {
    fn new(kind: u16, value: f64, text: impl Into<String>) -> Self {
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
    /// The payload estimate of the last command this agent accepted (ArrayCommand::payload):
    /// where its own estimator starts when it becomes the leader.
    inherited: [f64; 3],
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
    Some(Note::new(event_kind::ESTIMATE, mass, text))
}

/// True when a slot's motor takes a share of the allocation.
fn driven(slot: Slot) -> bool {
    matches!(slot, Slot::Live(MotorHealth::Healthy | MotorHealth::Degraded(_)))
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

    /// Notes the payload estimate of an accepted command (the leader's, kept for a takeover).
    pub fn inherit(&mut self, payload_in_lattice: [f64; 3]) {
        self.inherited = payload_in_lattice;
    }

    /// The current membership version.
    pub fn membership_version(&self) -> u64 {
        self.membership_version
    }

    fn membership_notes(&mut self, live_ids: &[ModuleId], transport_dead: &BTreeSet<ModuleId>, notes: &mut Vec<Note>) {
        let Some(prev) = self.last_live.replace(live_ids.to_vec()) else { return };
        for &id in prev.iter().filter(|id| !live_ids.contains(id)) {
            let dead = transport_dead.contains(&id);
            let how = if dead { "the transport reports its process dead" } else { "its presence is stale" };
            notes.push(Note { about: id, ..Note::new(event_kind::MEMBER_LOST, dead as u8 as f64, format!("module {id} lost: {how}")) });
        }
        for &id in live_ids.iter().filter(|id| !prev.contains(id)) {
            notes.push(Note { about: id, ..Note::new(event_kind::MEMBER_JOINED, 0.0, format!("module {id} is live")) });
        }
    }

    /// Rebuilds the model when a slot or the model kind changed; otherwise only the health of a
    /// lost motor's predicted output is updated. False: no model could ever be built.
    fn refresh(&mut self, setup: &RoleSetup, roster: &Roster, notes: &mut Vec<Note>) -> bool {
        let env = &setup.scenario.environment;
        let slots = roster.slots();
        let key: Vec<(ModuleId, Slot)> = slots.iter().map(|(s, slot)| (s.id, *slot)).collect();
        let health: Vec<MotorHealth> =
            slots.iter().map(|(s, slot)| roster.slot_health(s.id, *slot, env.esc_timeout_s, env.motor_tau_s)).collect();
        // An emergency landing flies on the CoM-aware model (MATH.md §16): at a corner of the
        // box (MRFA-1 without #2 and #6) the origin model's gravity compensation pins the total
        // thrust to the weight, and the array could not descend.
        let landing = self.built.as_ref().is_some_and(|b| b.coordinator.landing());
        let kind = if landing { ModelKind::Com } else { setup.scenario.control.model };
        let switching = self.built.as_ref().is_some_and(|b| b.kind != kind);
        let ramp_s = setup.scenario.control.ramp_s;
        if self.built.as_ref().is_some_and(|b| b.key == key && b.kind == kind) {
            let b = self.built.as_mut().expect("checked");
            if b.coordinator.health() != health.as_slice() {
                // Only a lost motor's predicted output moved: same model, new right-hand side.
                let _ = b.coordinator.set_health(health);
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
        self.update_ramps(previous.as_deref(), &key, roster.now_s, setup.params.hover_u(), notes);
        let specs: Vec<ModuleSpec> = slots.iter().map(|(s, _)| *s).collect();
        let model = ArrayModel::new(&specs, setup.params, setup.me, kind).map_err(|e| e.to_string());
        let result = match (model, self.built.as_mut()) {
            (Err(e), _) => Err(e),
            (Ok(model), Some(b)) => b.coordinator.reconfigure(model, health.clone(), setup.me).map(|_| ()).map_err(|e| e.to_string()),
            (Ok(model), None) => {
                let controller = Controller::new(setup.gains.clone(), setup.scenario.control.controller);
                let sc = setup.scenario;
                let inherited = self.inherited;
                Coordinator::new(model, health.clone(), controller, sc.profile.clone(), sc.control.clone(), setup.me)
                    .map(|mut coordinator| {
                        // Bumpless for the estimator: start where the last leader was.
                        coordinator.seed_payload(inherited);
                        self.built = Some(Built { coordinator, ids: Vec::new(), key: Vec::new(), kind })
                    })
                    .map_err(|e| e.to_string())
            }
        };
        if let Err(why) = result {
            notes.push(Note::new(event_kind::REALLOCATED, -1.0, format!("cannot build a model: {why}")));
            return self.built.is_some();
        }
        self.membership_version += 1;
        let long_term: Vec<MotorHealth> =
            slots.iter().map(|(_, slot)| if let Slot::Live(h) = slot { *h } else { MotorHealth::Dead }).collect();
        let b = self.built.as_mut().expect("built above");
        let class = b.coordinator.classify_as(&long_term);
        b.ids = slots.iter().map(|(s, _)| s.id).collect();
        b.key = key;
        b.kind = kind;
        b.coordinator.set_ramps(column_ramps(&self.ramps, &b.ids, ramp_s));
        let version = self.membership_version as f64;
        if switching {
            notes.push(Note::new(event_kind::REALLOCATED, version, "landing on the CoM-aware model"));
        }
        let live_motors = health.iter().filter(|h| !matches!(h, MotorHealth::Dead | MotorHealth::Stuck(_))).count();
        let text = format!("model of {} modules about module {}, {live_motors} driven motors", slots.len(), setup.me);
        notes.push(Note::new(event_kind::REALLOCATED, version, text));
        notes.push(Note::new(event_kind::CONTROL, class.acai(), format!("{} (ACAI {:.4})", class.describe(), class.acai())));
        true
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
        own_weight_u: f64,
        notes: &mut Vec<Note>,
    ) {
        self.ramps.retain(|id, _| key.iter().any(|(k, slot)| k == id && (driven(*slot) || *slot == Slot::Leaving)));
        for &(id, slot) in key {
            let before = previous.and_then(|p| p.iter().find(|(k, _)| *k == id).map(|(_, s)| *s));
            if slot == Slot::Leaving {
                if !matches!(self.ramps.get(&id), Some((Ramp::Out { .. }, _))) {
                    self.ramps.insert(id, (Ramp::Out { to_u: own_weight_u }, now_s));
                    notes.push(Note {
                        about: id,
                        ..Note::new(
                            event_kind::REALLOCATED,
                            own_weight_u,
                            format!("module {id} ramps out to its own weight (PWM {own_weight_u:.3})"),
                        )
                    });
                }
            } else if driven(slot) && previous.is_some() && !before.is_some_and(driven) {
                self.ramps.insert(id, (Ramp::In, now_s));
                notes.push(Note { about: id, ..Note::new(event_kind::REALLOCATED, 0.0, format!("module {id} ramps into the allocation")) });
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
        let live_ids: Vec<ModuleId> = roster.live.iter().map(|m| m.spec.id).collect();
        self.membership_notes(&live_ids, transport_dead, notes);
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
        notes.extend(estimate_note(&b.coordinator, t_s, &mut self.reported));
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
        cmd.payload = b.coordinator.payload_in_lattice();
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
mod tests {
    use super::*;
    use mrfa_shared::array::ArrayConfig;

    struct World {
        array: ArrayConfig,
        scenario: Scenario,
        gains: GainSet,
        docked: BTreeMap<ModuleId, ModuleSpec>,
        leaving: BTreeSet<ModuleId>,
        last_u: BTreeMap<ModuleId, (f64, f64)>,
        dead: BTreeSet<ModuleId>,
    }

    fn world() -> World {
        let array = ArrayConfig::from_str(include_str!("../../deploy/arrays/mrfa-1.toml"), "mrfa-1").unwrap();
        let docked = array.modules.iter().map(|m| (m.id, *m)).collect();
        World {
            scenario: Scenario::from_str(include_str!("../../deploy/scenarios/flyable.toml"), "flyable").unwrap(),
            gains: GainSet::from_str(include_str!("../../deploy/params/fly.toml"), "fly").unwrap(),
            array,
            docked,
            leaving: BTreeSet::new(),
            last_u: BTreeMap::new(),
            dead: BTreeSet::new(),
        }
    }

    fn live(w: &World, ids: &[ModuleId]) -> Vec<Member> {
        ids.iter()
            .map(|id| Member {
                spec: w.docked[id],
                health: MotorHealth::Healthy,
                last_seen_s: 1.0,
                epoch_seen: 0,
                leader_seen: 4,
                leaving: false,
            })
            .collect()
    }

    /// One tick at `t_s` with these live members; the command and the notes' kinds.
    fn tick(role: &mut LeaderRole, w: &World, live_ids: &[ModuleId], t_s: f64) -> (Option<ArrayCommand>, Vec<Note>) {
        let members = live(w, live_ids);
        let setup = RoleSetup { me: 4, params: &w.array.params, scenario: &w.scenario, gains: &w.gains };
        let roster = Roster { now_s: t_s, docked: &w.docked, live: &members, leaving: &w.leaving, last_u: &w.last_u };
        // On the reference, at rest: the command is the hover allocation.
        let z = w.scenario.profile.at(t_s)[0];
        let reading = ModuleReading { id: 4, z_m: z.value, vz_m_s: z.d1, ..Default::default() };
        let mut notes = Vec::new();
        let c = role.tick(&setup, &roster, &w.dead, 7, ((t_s * 1000.0) as u64, t_s, Some(&reading)), &mut notes);
        (c, notes)
    }

    fn kinds(notes: &[Note]) -> Vec<u16> {
        notes.iter().map(|n| n.kind).collect()
    }

    #[test]
    fn the_first_tick_builds_the_model_and_commands_every_live_member() {
        let (w, mut role) = (world(), LeaderRole::default());
        let (c, notes) = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.0);
        let c = c.expect("a command");
        assert_eq!(c.members(), &[1, 2, 3, 4, 5, 6]);
        assert_eq!((c.epoch, c.leader_id, c.membership_version), (7, 4, 1));
        assert!(c.u[..6].iter().all(|u| (0.0..=1.0).contains(u)), "{:?}", &c.u[..6]);
        assert_eq!(kinds(&notes), [event_kind::REALLOCATED, event_kind::CONTROL]);
        // Same roster: no rebuild, no note, same version.
        let (c, notes) = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.001);
        assert_eq!(c.unwrap().membership_version, 1);
        assert!(notes.is_empty(), "{notes:?}");
    }

    #[test]
    fn a_lost_member_is_reallocated_around_and_never_commanded() {
        let (mut w, mut role) = (world(), LeaderRole::default());
        tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.0);
        w.last_u.insert(2, (1.0, 0.3));
        w.dead.insert(2);
        let (c, notes) = tick(&mut role, &w, &[1, 3, 4, 5, 6], 1.001);
        let c = c.unwrap();
        assert_eq!(c.members(), &[1, 3, 4, 5, 6], "S3: a lost module is told nothing");
        assert_eq!(c.membership_version, 2);
        assert_eq!(kinds(&notes), [event_kind::MEMBER_LOST, event_kind::REALLOCATED, event_kind::CONTROL]);
        assert_eq!((notes[0].about, notes[0].value), (2, 1.0), "lost, and the transport said so: {:?}", notes[0]);
        // Its mass stays in the model; its motor is stuck at what its ESC still holds.
        let roster = Roster { now_s: 1.001, docked: &w.docked, live: &live(&w, &[1, 3, 4, 5, 6]), leaving: &w.leaving, last_u: &w.last_u };
        let slots = roster.slots();
        assert_eq!(slots.len(), 6);
        assert_eq!(slots[1].1, Slot::Lost);
        let env = &w.scenario.environment;
        assert!(matches!(roster.slot_health(2, Slot::Lost, env.esc_timeout_s, env.motor_tau_s), MotorHealth::Stuck(_)));
        // Past the ESC timeout it is dead (its ESC has stopped the motor).
        let later = Roster { now_s: 1.0 + env.esc_timeout_s + 0.5, ..roster };
        assert_eq!(later.slot_health(2, Slot::Lost, env.esc_timeout_s, env.motor_tau_s), MotorHealth::Dead);
        // It comes back: joined, rebuilt, commanded again.
        let (c, notes) = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.002);
        assert_eq!(c.unwrap().members(), &[1, 2, 3, 4, 5, 6]);
        assert_eq!(kinds(&notes)[0], event_kind::MEMBER_JOINED);
    }

    #[test]
    fn a_leaving_member_keeps_its_mass_and_is_ramped_out_to_its_own_weight() {
        // In the climb's acceleration (1.2 s): every module's share is above its own weight.
        let (mut w, mut role) = (world(), LeaderRole::default());
        let (c, _) = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.2);
        let share = c.unwrap().u[5];
        w.leaving.insert(6);
        let members = live(&w, &[1, 2, 3, 4, 5, 6]);
        let roster = Roster { now_s: 1.2, docked: &w.docked, live: &members, leaving: &w.leaving, last_u: &w.last_u };
        assert_eq!(roster.slots()[5].1, Slot::Leaving);
        let (c, notes) = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.201);
        let c = c.unwrap();
        assert_eq!(c.membership_version, 2, "{notes:?}");
        assert!(notes.iter().any(|n| n.about == 6 && n.text.contains("ramps out")), "{notes:?}");
        assert_eq!(c.members(), &[1, 2, 3, 4, 5, 6], "it is live: it is told its share");
        approx::assert_abs_diff_eq!(c.u[5], share, epsilon = 0.01); // the ramp starts where it was
        let own = w.array.params.hover_u();
        let mut last = c.u[5];
        for k in 2..=400 {
            let c = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.2 + k as f64 * 0.001).0.unwrap();
            assert!((c.u[5] - last).abs() < 0.01, "tick {k}: a step from {last} to {}", c.u[5]);
            last = c.u[5];
        }
        approx::assert_abs_diff_eq!(last, own, epsilon = 1e-9); // it carries its own weight, then stays there
        assert!((share - own).abs() > 0.02, "the test moves something: share {share}, own {own}");
    }

    #[test]
    fn a_member_that_comes_back_is_ramped_in_and_a_lost_one_drops_out_at_once() {
        let (mut w, mut role) = (world(), LeaderRole::default());
        // In hover (3.5–4.5 s of flyable): the same share all along.
        let (c, _) = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 3.6);
        let share = c.unwrap().u[1];
        // Lost (and its ESC timed out): its column is gone on the next tick.
        w.last_u.insert(2, (3.6, share));
        let (c, _) = tick(&mut role, &w, &[1, 3, 4, 5, 6], 3.7);
        assert_eq!(c.unwrap().members(), &[1, 3, 4, 5, 6]);
        // Back: 0 on its first tick, then up a smooth ramp to its share over ramp_s.
        let ramp_s = w.scenario.control.ramp_s;
        let (c, notes) = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 3.8);
        assert!(notes.iter().any(|n| n.about == 2 && n.text.contains("ramps into")), "{notes:?}");
        let mut last = c.unwrap().u[1];
        assert!(last < 1e-9, "the first share of a module that comes back is 0, not {last}");
        let mut halfway = 0.0;
        for k in 1..=((ramp_s + 0.05) * 1000.0) as usize {
            let t = 3.8 + k as f64 * 0.001;
            let u = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], t).0.unwrap().u[1];
            assert!((u - last).abs() < 0.005, "t = {t}: a step from {last} to {u}");
            if (t - 3.8 - ramp_s / 2.0).abs() < 5e-4 {
                halfway = u;
            }
            last = u;
        }
        approx::assert_abs_diff_eq!(halfway, share / 2.0, epsilon = 0.01);
        approx::assert_abs_diff_eq!(last, share, epsilon = 1e-6); // and no step where the ramp ends
        assert!(role.ramps.is_empty(), "the ramp is over: {:?}", role.ramps);
        // Lost again mid-ramp: no ramp survives it.
        tick(&mut role, &w, &[1, 3, 4, 5, 6], 4.0);
        tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 5.0);
        w.last_u.insert(2, (5.0, 0.0));
        let (c, _) = tick(&mut role, &w, &[1, 3, 4, 5, 6], 5.05);
        assert_eq!(c.unwrap().members(), &[1, 3, 4, 5, 6]);
        assert!(role.ramps.is_empty(), "{:?}", role.ramps);
    }

    /// A fresh role on module `me` and the reading it takes at `t_s` of the array's state,
    /// given at module 4's centre (height, vertical speed, ZYX angles, body rates).
    fn fresh_leader(w: &World, me: ModuleId, state: (f64, f64, [f64; 3], [f64; 3])) -> (LeaderRole, ModuleReading) {
        use array_coordinator::coordinator::world_z_row;
        let (z4, vz4, euler, rates) = state;
        let centre = |id: ModuleId| w.docked[&id].cell.centre_m(w.array.params.side_m);
        let lever = centre(me) - centre(4);
        let (e, om) = (Vector3::from(euler), Vector3::from(rates));
        let row = world_z_row(&e);
        let reading = ModuleReading {
            id: me,
            z_m: z4 + row.dot(&lever),
            vz_m_s: vz4 + row.dot(&om.cross(&lever)),
            euler_rad: euler,
            body_rate_rad_s: rates,
            ..Default::default()
        };
        (LeaderRole::default(), reading)
    }

    fn command_of(w: &World, role: &mut LeaderRole, me: ModuleId, reading: &ModuleReading, t_s: f64) -> ArrayCommand {
        let members = live(w, &[1, 2, 3, 4, 5, 6]);
        let setup = RoleSetup { me, params: &w.array.params, scenario: &w.scenario, gains: &w.gains };
        let roster = Roster { now_s: t_s, docked: &w.docked, live: &members, leaving: &w.leaving, last_u: &w.last_u };
        role.tick(&setup, &roster, &w.dead, 7, ((t_s * 1000.0).round() as u64, t_s, Some(reading)), &mut Vec::new()).unwrap()
    }

    #[test]
    fn a_new_leader_commands_what_the_old_one_did() {
        // The control law is memoryless (docs/control.md): a leader elected this tick, about
        // another module, has no state to warm up. On the reference at rest the two models
        // agree exactly; moving, they regulate points a lever arm apart and differ by that.
        let w = world();
        let hover = w.scenario.profile.at(4.0)[0].value;
        let at_rest = (hover, 0.0, [0.0; 3], [0.0; 3]);
        let (mut a, ra) = fresh_leader(&w, 4, at_rest);
        let (mut b, rb) = fresh_leader(&w, 1, at_rest);
        let (old, new) = (command_of(&w, &mut a, 4, &ra, 4.0), command_of(&w, &mut b, 1, &rb, 4.0));
        for i in 0..6 {
            approx::assert_abs_diff_eq!(old.u[i], new.u[i], epsilon = 1e-9);
        }
        // Moving: the paper's models about #4 and #1 regulate points a lever arm apart, and
        // their commands differ by that (the model's bias, not a controller state); the
        // CoM-aware models of both regulate the centre of mass and agree exactly.
        let moving = (hover - 0.002, 0.005, [0.1f64.to_radians(), -0.1f64.to_radians(), 0.0], [0.01, -0.01, 0.0]);
        let step_with = |w: &World| {
            let (mut a, ra) = fresh_leader(w, 4, moving);
            let (mut b, rb) = fresh_leader(w, 1, moving);
            let (old, new) = (command_of(w, &mut a, 4, &ra, 4.0), command_of(w, &mut b, 1, &rb, 4.0));
            (0..6).map(|i| (old.u[i] - new.u[i]).abs()).fold(0.0, f64::max)
        };
        let origin = step_with(&w);
        assert!(origin > 1e-4 && origin < 0.05, "origin model: a handover step of {origin}");
        let mut com = world();
        com.scenario.control.model = mrfa_shared::model::ModelKind::Com;
        approx::assert_abs_diff_eq!(step_with(&com), 0.0, epsilon = 1e-9);
    }

    #[test]
    fn with_the_estimator_on_the_leader_reports_its_estimate_once_and_again_only_when_it_moves() {
        let mut w = world();
        let all = [1, 2, 3, 4, 5, 6];
        let (_, notes) = tick(&mut LeaderRole::default(), &w, &all, 1.0);
        assert!(!kinds(&notes).contains(&event_kind::ESTIMATE), "estimator off: no estimate");
        w.scenario.control.estimator.enabled = true;
        let mut role = LeaderRole::default();
        let (_, notes) = tick(&mut role, &w, &all, 1.0);
        let estimates: Vec<&Note> = notes.iter().filter(|n| n.kind == event_kind::ESTIMATE).collect();
        assert_eq!(estimates.len(), 1, "{notes:?}");
        approx::assert_abs_diff_eq!(estimates[0].value, 6.0 * 0.235, epsilon = 1e-9);
        assert!(estimates[0].text.starts_with("mass 1.410 kg (+0.000 kg vs model), CoM (+173, +0) mm"), "{}", estimates[0].text);
        // On the ground-effect side of the climb (below 0.3 m) nothing is learnt: unchanged,
        // not reported again.
        for k in 1..200 {
            let t = 1.0 + k as f64 * 1e-3;
            let (_, notes) = tick(&mut role, &w, &all, t);
            assert!(!kinds(&notes).contains(&event_kind::ESTIMATE), "unchanged at {t} s: not reported again");
        }
    }

    #[test]
    fn a_new_leader_starts_its_estimator_from_the_last_accepted_commands_payload() {
        let mut w = world();
        w.scenario.control.estimator.enabled = true;
        let inherited = [0.4, 0.4 * 0.5196, 0.4 * 0.3];
        let mut role = LeaderRole::default();
        role.inherit(inherited);
        let (cmd, notes) = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.0);
        let cmd = cmd.expect("a command");
        for (a, b) in cmd.payload.iter().zip(inherited) {
            approx::assert_abs_diff_eq!(*a, b, epsilon = 1e-12);
        }
        let estimate = notes.iter().find(|n| n.kind == event_kind::ESTIMATE).expect("reported");
        approx::assert_abs_diff_eq!(estimate.value, 1.81, epsilon = 1e-9);
        // Without the estimator the command carries zeros.
        w.scenario.control.estimator.enabled = false;
        let mut role = LeaderRole::default();
        role.inherit(inherited);
        assert_eq!(tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.0).0.unwrap().payload, [0.0; 3]);
    }

    #[test]
    fn a_new_term_starts_without_the_last_terms_members() {
        let (w, mut role) = (world(), LeaderRole::default());
        tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.0);
        role.reset(true);
        let (_, notes) = tick(&mut role, &w, &[1, 2, 4], 2.0);
        assert_eq!(kinds(&notes), [event_kind::REALLOCATED, event_kind::CONTROL], "no member notes across terms: {notes:?}");
        // Standing down keeps them: the next claim's first tick reports who changed meanwhile.
        role.reset(false);
        let (_, notes) = tick(&mut role, &w, &[1, 2, 3, 4], 3.0);
        assert_eq!(kinds(&notes)[0], event_kind::MEMBER_JOINED);
        assert_eq!(notes[0].about, 3);
    }

    #[test]
    fn no_reading_of_its_own_no_command() {
        let (w, mut role) = (world(), LeaderRole::default());
        let members = live(&w, &[1, 2, 3, 4, 5, 6]);
        let setup = RoleSetup { me: 4, params: &w.array.params, scenario: &w.scenario, gains: &w.gains };
        let roster = Roster { now_s: 1.0, docked: &w.docked, live: &members, leaving: &w.leaving, last_u: &w.last_u };
        let mut notes = Vec::new();
        assert!(role.tick(&setup, &roster, &w.dead, 7, (1000, 1.0, None), &mut notes).is_none());
        assert_eq!(role.membership_version(), 1, "the model is built all the same");
    }
}
