//! The agent's decision core: presence, membership, election, fencing, the coordinator role,
//! and the hold / fail-safe policy. Pure: frames and mission time in, frames out.

use crate::{
    election::{Fencing, choose_leader},
    membership::Membership,
};
use array_coordinator::{
    alloc::MotorHealth,
    control::{ftsmc::Controller, gains::GainSet},
    coordinator::{Coordinator, Measurement},
};
use mrfa_shared::{
    ModuleId, ModuleSpec,
    array::ArrayConfig,
    scenario::Scenario,
    wire::{
        Frame, Header, MAX_MODULES, Reject, RejectCounts,
        agent_to_all::{Event, Presence, event_kind, health},
        agent_to_plant::MotorSetpoint,
        coordinator_to_agent::ArrayCommand,
        epoch_of, name_hash,
        plant_to_agent::SensorFrame,
        term_of,
    },
};
use nalgebra::Vector3;
use std::collections::VecDeque;

/// Tunables of an agent, with the reason for each default.
#[derive(Debug, Clone)]
pub struct AgentTuning {
    /// A member whose presence is older than this (mission time) is taken as gone. 25 ms =
    /// five presence periods: slack for scheduling hiccups of real-time runs on two cores,
    /// still half the 50 ms ESC timeout.
    pub member_timeout_s: f64,
    /// Presence period on the mission clock (5 ms = 200 Hz; the brief asks for ≥ 100 Hz).
    pub presence_period_s: f64,
    /// A command may be this late before the agent switches to the averaged hold: one or two
    /// missed ticks are ordinary real-time jitter, and the ESC keeps the last setpoint anyway.
    pub hold_grace_s: f64,
    /// Window of recent setpoints averaged while holding (≈ 20 ms: a raw last sample carries
    /// its noise; MATH.md §15 saw the safe envelope double with it).
    pub hold_window_s: f64,
    /// How long a hold lasts before failing safe.
    pub hold_timeout_s: f64,
    /// Fail-safe ramp-down rate [PWM/s].
    pub ramp_per_s: f64,
}

impl Default for AgentTuning {
    fn default() -> Self {
        Self {
            member_timeout_s: 0.025,
            presence_period_s: 0.005,
            hold_grace_s: 0.003,
            hold_window_s: 0.02,
            hold_timeout_s: 0.3,
            ramp_per_s: 1.0,
        }
    }
}

/// Everything an agent is started with.
#[derive(Debug, Clone)]
pub struct AgentConfig {
    /// The array file (module parameters and the modules expected at start).
    pub array: ArrayConfig,
    /// Array instance name (namespace of the channels).
    pub instance: String,
    /// This module.
    pub me: ModuleSpec,
    /// Scenario (the coordinator role's profile and options).
    pub scenario: Scenario,
    /// Gains of the coordinator role.
    pub gains: GainSet,
    /// Tunables.
    pub tuning: AgentTuning,
}

/// Frames produced by one step of the core.
#[derive(Debug, Default)]
pub struct Outbox {
    /// Presence to publish.
    pub presence: Option<Presence>,
    /// Command to publish (when leader).
    pub command: Option<ArrayCommand>,
    /// Setpoints for this module's motor.
    pub setpoints: Vec<MotorSetpoint>,
    /// Events to log.
    pub events: Vec<Event>,
}

struct Role {
    coordinator: Coordinator,
    members: Vec<(ModuleId, MotorHealth)>,
}

/// The agent core.
pub struct AgentCore {
    cfg: AgentConfig,
    hash: u32,
    membership: Membership,
    fencing: Fencing,
    claimed: Option<u64>,
    highest_epoch: u64,
    yield_until_s: f64,
    /// Who this agent's own view elects (before any command arrives, that is whom it follows).
    candidate: ModuleId,
    election_cache: Option<(Vec<ModuleId>, Option<ModuleId>)>,
    role: Option<Role>,
    membership_version: u64,
    now_s: f64,
    last_tick: Option<u64>,
    last_cmd_tick: Option<u64>,
    last_cmd_s: f64,
    last_presence_s: f64,
    last_frame_s: f64,
    recent: VecDeque<(f64, f64)>,
    hold_since_s: Option<f64>,
    discovery_done: bool,
    own_health: MotorHealth,
    seq: u64,
    /// Frames dropped, by reason.
    pub rejects: RejectCounts,
    /// Commands dropped as stale (older epoch) — fencing at work.
    pub stale_commands: u64,
}

impl AgentCore {
    /// A core for `cfg`.
    pub fn new(cfg: AgentConfig) -> Self {
        let hash = name_hash(&cfg.instance);
        Self {
            cfg,
            hash,
            membership: Membership::default(),
            fencing: Fencing::default(),
            claimed: None,
            highest_epoch: 0,
            yield_until_s: f64::NEG_INFINITY,
            candidate: 0,
            election_cache: None,
            role: None,
            membership_version: 0,
            now_s: 0.0,
            last_tick: None,
            last_cmd_tick: None,
            last_cmd_s: 0.0,
            last_presence_s: f64::NEG_INFINITY,
            last_frame_s: 0.0,
            recent: VecDeque::new(),
            hold_since_s: None,
            discovery_done: false,
            own_health: MotorHealth::Healthy,
            seq: 0,
            rejects: RejectCounts::default(),
            stale_commands: 0,
        }
    }

    fn header(&mut self) -> Header {
        self.seq += 1;
        Header::new(self.hash, self.cfg.me.id, self.seq)
    }

    /// This module's id.
    pub fn id(&self) -> ModuleId {
        self.cfg.me.id
    }
    /// The leader this agent follows or is (0: none yet).
    pub fn leader(&self) -> ModuleId {
        if self.claimed.is_some() {
            self.cfg.me.id
        } else if self.fencing.leader != 0 {
            self.fencing.leader
        } else {
            self.candidate
        }
    }
    /// The epoch this agent leads with, if it leads.
    pub fn claimed_epoch(&self) -> Option<u64> {
        self.claimed
    }
    /// Highest epoch seen.
    pub fn highest_epoch(&self) -> u64 {
        self.highest_epoch
    }

    fn event(&mut self, kind: u16, value: f64, text: &str) -> Event {
        let h = self.header();
        Event::new(h, self.now_s, kind, self.cfg.me.id, self.leader(), self.claimed.unwrap_or(self.fencing.epoch), value, text)
    }

    /// The presence this agent announces now.
    pub fn presence(&mut self) -> Presence {
        let (code, value) = match self.own_health {
            MotorHealth::Healthy => (health::HEALTHY, 0.0),
            MotorHealth::Dead => (health::DEAD, 0.0),
            MotorHealth::Stuck(u) => (health::STUCK, u),
            MotorHealth::Degraded(eta) => (health::DEGRADED, eta),
        };
        let me = self.cfg.me;
        Presence {
            header: self.header(),
            id: me.id,
            kappa: me.hand.kappa(),
            motor_health: code,
            cell_q: me.cell.q,
            cell_r: me.cell.r,
            leader_seen: self.leader(),
            _pad: 0,
            health_value: value,
            mass_kg: self.cfg.array.params.mass_kg,
            epoch_seen: self.highest_epoch,
            t_s: self.now_s,
        }
    }

    /// Handles a received presence (validated here; drops are counted).
    pub fn on_presence(&mut self, p: &Presence) {
        if let Err(r) = p.check(self.hash) {
            self.rejects.count(r);
            return;
        }
        if p.id == self.cfg.me.id {
            return;
        }
        self.highest_epoch = self.highest_epoch.max(p.epoch_seen);
        self.membership.observe(p, self.now_s);
    }

    /// Before the mission clock runs: elect once every module of the array file has been seen
    /// (or, after `discovery_timed_out`, with whoever has been seen), and announce presence.
    pub fn on_idle(&mut self, discovery_timed_out: bool, out: &mut Outbox) {
        self.refresh_self();
        if !self.discovery_done {
            let all_seen = self.cfg.array.modules.iter().all(|m| m.id == self.cfg.me.id || self.membership.knows(m.id));
            self.discovery_done = all_seen || discovery_timed_out;
        }
        self.elect(out);
        out.presence = Some(self.presence());
    }

    fn refresh_self(&mut self) {
        let (h, e, l) = (self.own_health, self.highest_epoch, self.leader());
        self.membership.observe_self(self.cfg.me, h, self.now_s, e, l);
    }

    fn live_members(&self) -> Vec<crate::membership::Member> {
        self.membership.live(self.now_s, self.cfg.tuning.member_timeout_s)
    }

    fn elect(&mut self, out: &mut Outbox) {
        if !self.discovery_done {
            return;
        }
        let live = self.live_members();
        // Fewer than four live modules cannot control thrust, roll, pitch and yaw: nobody leads
        // (the agents hold, then fail safe). The O(n²) centrality is recomputed only when the
        // live set changes (every agent runs this every tick).
        let ids: Vec<ModuleId> = live.iter().map(|m| m.spec.id).collect();
        let best = match &self.election_cache {
            Some((cached, best)) if *cached == ids => *best,
            _ => {
                let best = if live.len() >= 4 { choose_leader(&live) } else { None };
                self.election_cache = Some((ids, best));
                best
            }
        };
        self.candidate = best.unwrap_or(0);
        let me = self.cfg.me.id;
        if best == Some(me) {
            if self.claimed.is_none() && self.now_s >= self.yield_until_s {
                let term = term_of(self.highest_epoch) + 1;
                let epoch = epoch_of(term, me);
                self.claimed = Some(epoch);
                self.highest_epoch = epoch;
                self.role = None;
                let e = self.event(event_kind::ELECTED, term as f64, &format!("module {me} leads in term {term} (epoch {epoch})"));
                out.events.push(e);
            }
        } else if self.claimed.is_some() {
            let why = match best {
                Some(b) => format!("module {b} is more central"),
                None => format!("only {} live modules", live.len()),
            };
            self.stand_down(out, &why);
        }
    }

    fn stand_down(&mut self, out: &mut Outbox, why: &str) {
        if let Some(epoch) = self.claimed.take() {
            self.role = None;
            let text = format!("module {} stands down from epoch {epoch}: {why}", self.cfg.me.id);
            let e = self.event(event_kind::STOOD_DOWN, epoch as f64, &text);
            out.events.push(e);
        }
    }

    /// Advances the mission clock to a valid sensor frame's time before its tick is handled, so
    /// that presences drained in the same wake-up are stamped with the current time (an agent
    /// that was descheduled must not see everyone as stale).
    pub fn advance_clock(&mut self, f: &SensorFrame) {
        if f.check(self.hash).is_ok() && f.t_s > self.now_s {
            self.now_s = f.t_s;
        }
    }

    /// Handles the sensor frame of a control tick.
    pub fn on_sensors(&mut self, f: &SensorFrame, out: &mut Outbox) {
        if let Err(r) = f.check(self.hash) {
            self.rejects.count(r);
            return;
        }
        if self.last_tick.is_some_and(|k| f.tick <= k) {
            return; // already handled
        }
        let gap = f.t_s - self.last_frame_s;
        self.now_s = f.t_s;
        self.last_frame_s = f.t_s;
        self.last_tick = Some(f.tick);
        self.discovery_done = true;
        if gap > self.cfg.tuning.member_timeout_s {
            // This agent was not running (hung, stopped, descheduled) for longer than the
            // member timeout: the others may have moved on. It does not command with its old
            // epoch and waits one timeout before it may claim again.
            self.yield_until_s = self.now_s + self.cfg.tuning.member_timeout_s;
            self.stand_down(out, &format!("resumed after {:.0} ms without frames", gap * 1e3));
        }
        self.refresh_self();
        self.elect(out);
        if self.claimed.is_some() {
            self.lead(f, out);
        }
        if self.now_s - self.last_presence_s >= self.cfg.tuning.presence_period_s - 1e-9 {
            self.last_presence_s = self.now_s;
            out.presence = Some(self.presence());
        }
        self.maybe_hold(f.tick, out);
    }

    fn lead(&mut self, f: &SensorFrame, out: &mut Outbox) {
        let me = self.cfg.me.id;
        let live = self.live_members();
        let members: Vec<(ModuleId, MotorHealth)> = live.iter().map(|m| (m.spec.id, m.health)).collect();
        if self.role.as_ref().is_none_or(|r| r.members != members) {
            let specs: Vec<ModuleSpec> = live.iter().map(|m| m.spec).collect();
            let health: Vec<MotorHealth> = members.iter().map(|m| m.1).collect();
            let built = mrfa_shared::model::ArrayModel::new(&specs, &self.cfg.array.params, me, self.cfg.scenario.control.model)
                .map_err(|e| e.to_string())
                .and_then(|model| {
                    let controller = Controller::new(self.cfg.gains.clone(), self.cfg.scenario.control.controller);
                    Coordinator::new(model, health, controller, self.cfg.scenario.profile.clone(), self.cfg.scenario.control.clone(), me)
                        .map_err(|e| e.to_string())
                });
            match built {
                Ok(coordinator) => {
                    self.membership_version += 1;
                    self.role = Some(Role { coordinator, members: members.clone() });
                    let text = format!("model of {} modules about module {me}", members.len());
                    let e = self.event(event_kind::REALLOCATED, members.len() as f64, &text);
                    out.events.push(e);
                }
                Err(why) if self.role.is_none() => {
                    let e = self.event(event_kind::REALLOCATED, -1.0, &format!("cannot build a model: {why}"));
                    out.events.push(e);
                    return;
                }
                Err(_) => {} // keep flying the previous model
            }
        }
        let Some(reading) = f.reading(me) else { return };
        let meas = Measurement {
            z_m: reading.z_m,
            vz_m_s: reading.vz_m_s,
            euler_rad: Vector3::from(reading.euler_rad),
            body_rate_rad_s: Vector3::from(reading.body_rate_rad_s),
        };
        let epoch = self.claimed.unwrap_or(0);
        let version = self.membership_version;
        let Some(role) = self.role.as_mut() else { return };
        let tick = role.coordinator.tick(f.t_s, &meas);
        let mut cmd = ArrayCommand { epoch, membership_version: version, tick: f.tick, t_s: f.t_s, leader_id: me, ..Default::default() };
        let ids = &role.coordinator.model().ids;
        cmd.count = ids.len().min(MAX_MODULES) as u32;
        for (i, (&id, &u)) in ids.iter().zip(tick.u.iter()).take(MAX_MODULES).enumerate() {
            cmd.ids[i] = id;
            cmd.u[i] = u;
        }
        cmd.header = self.header();
        out.command = Some(cmd);
    }

    /// Handles a received command.
    pub fn on_command(&mut self, c: &ArrayCommand, out: &mut Outbox) {
        if let Err(r) = c.check(self.hash) {
            self.rejects.count(r);
            return;
        }
        if c.header.sender != c.leader_id || c.leader_id == 0 {
            self.rejects.count(Reject::UnknownModule);
            return;
        }
        let me = self.cfg.me.id;
        self.highest_epoch = self.highest_epoch.max(c.epoch);
        if let Some(mine) = self.claimed
            && c.leader_id != me
            && (c.epoch > mine || (c.epoch == mine && c.leader_id < me))
        {
            self.yield_until_s = self.now_s + self.cfg.tuning.member_timeout_s;
            self.stand_down(out, &format!("module {} claims epoch {}", c.leader_id, c.epoch));
        }
        if !self.fencing.admits(c.epoch, c.leader_id) {
            self.stale_commands += 1;
            return;
        }
        let Some(u) = c.slot(me) else { return }; // S3: never act on a membership without me
        self.fencing.accept(c.epoch, c.leader_id);
        self.last_cmd_tick = Some(self.last_cmd_tick.map_or(c.tick, |t| t.max(c.tick)));
        self.last_cmd_s = self.last_cmd_s.max(c.t_s);
        self.hold_since_s = None;
        self.recent.push_back((c.t_s, u));
        while self.recent.front().is_some_and(|&(t, _)| c.t_s - t > self.cfg.tuning.hold_window_s) {
            self.recent.pop_front();
        }
        let header = self.header();
        out.setpoints.push(MotorSetpoint {
            header,
            epoch: c.epoch,
            tick: c.tick,
            command_tick: c.tick,
            u,
            id: me,
            leader_id: c.leader_id,
            hold: 0,
            _pad: [0; 3],
        });
    }

    /// No valid command for the previous tick: hold the recent average, then ramp down.
    fn maybe_hold(&mut self, tick: u64, out: &mut Outbox) {
        let Some(last) = self.last_cmd_tick else { return };
        let t = self.now_s;
        if t - self.last_cmd_s <= self.cfg.tuning.hold_grace_s + 1e-9 {
            return;
        }
        let since = *self.hold_since_s.get_or_insert(t);
        if since == t {
            let e = self.event(event_kind::HOLDING, last as f64, &format!("no valid command since tick {last}: holding"));
            out.events.push(e);
        }
        let avg = if self.recent.is_empty() { 0.0 } else { self.recent.iter().map(|r| r.1).sum::<f64>() / self.recent.len() as f64 };
        let overdue = t - since - self.cfg.tuning.hold_timeout_s;
        let (u, hold) = if overdue > 0.0 { ((avg - self.cfg.tuning.ramp_per_s * overdue).max(0.0), 2) } else { (avg, 1) };
        let header = self.header();
        out.setpoints.push(MotorSetpoint {
            header,
            epoch: self.fencing.epoch,
            tick,
            command_tick: last,
            u,
            id: self.cfg.me.id,
            leader_id: self.fencing.leader,
            hold,
            _pad: [0; 3],
        });
    }
}
