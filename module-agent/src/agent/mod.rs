//! The agent's decision core: presence, membership, election, fencing, the coordinator role,
//! and the hold / fail-safe policy. Pure: frames and mission time in, frames out.

use crate::{
    docking::{check_join, predicted_output},
    election::{Election, Transition, View},
    fault_detect::{FaultDetector, probe},
    hold::{Hold, HoldTuning},
    membership::{Member, Membership, spec_of},
};
use array_coordinator::{
    acai::acai,
    alloc::MotorHealth,
    control::{ftsmc::Controller, gains::GainSet},
    coordinator::{Coordinator, Measurement},
};
use mrfa_shared::{
    Cell, Hand, ModuleId, ModuleSpec,
    array::ArrayConfig,
    model::{ArrayModel, ModelKind},
    scenario::Scenario,
    wire::{
        Frame, Header, MAX_MODULES, Reject, RejectCounts,
        agent_to_all::{Event, Presence, event_kind, health, presence_flags},
        agent_to_plant::{MotorSetpoint, hold},
        coordinator_to_agent::ArrayCommand,
        name_hash,
        plant_to_agent::{SensorFrame, frame_flags},
        world::{WorldRequest, WorldResponse, admin},
    },
};
use nalgebra::Vector3;
use std::collections::{BTreeMap, BTreeSet};

/// Tunables of an agent, with the reason for each default.
#[derive(Debug, Clone)]
pub struct AgentTuning {
    /// A member whose presence is older than this (mission time) is taken as gone (a hung
    /// agent: SIGSTOP). 12 ms = six presence periods of slack, so a hang is detected 10–13 ms
    /// after it starts: inside the 15 ms target and far below the 50 ms ESC timeout, which is
    /// what bounds the damage (MATH.md §15: ≤ 0.6 cm / 0.8° for detection within 20 ms).
    pub member_timeout_s: f64,
    /// Presence period on the mission clock (2 ms = 500 Hz; the brief asks for ≥ 100 Hz).
    pub presence_period_s: f64,
    /// A member whose presence is this late is looked up in the transport's liveliness (a
    /// SIGKILLed process is reported dead within ≈ 1.3 ms): 1.5 presence periods.
    pub liveness_after_s: f64,
    /// Least mission time between two liveliness look-ups (one costs ≈ 110 µs on iceoryx2).
    pub liveness_every_s: f64,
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
            member_timeout_s: 0.012,
            presence_period_s: 0.002,
            liveness_after_s: 0.003,
            liveness_every_s: 0.002,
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
    /// Answers to admin requests (leader).
    pub replies: Vec<WorldResponse>,
}

/// How a docked module enters the leader's model (its key decides when to rebuild).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Slot {
    /// Live, reporting this motor health.
    Live(MotorHealth),
    /// Graceful detach accepted: column dropped, mass kept.
    Leaving,
    /// Agent lost: mass kept, column replaced by the predicted output of its ESC.
    Lost,
}

struct Role {
    coordinator: Coordinator,
    ids: Vec<ModuleId>,
    key: Vec<(ModuleId, Slot)>,
    kind: ModelKind,
}

/// The agent core.
pub struct AgentCore {
    cfg: AgentConfig,
    hash: u32,
    membership: Membership,
    election: Election,
    role: Option<Role>,
    membership_version: u64,
    now_s: f64,
    last_tick: Option<u64>,
    hold: Hold,
    hold_log: crate::hold_log::HoldLog,
    last_presence_s: f64,
    last_frame_s: f64,
    /// Newest mission time seen in a peer's presence (how far the others have got).
    peers_clock_s: f64,
    /// Handling frames more than a member timeout behind its peers (draining a backlog).
    lagging: bool,
    discovery_done: bool,
    own_health: MotorHealth,
    seq: u64,
    /// What this agent believes is docked (array file, joins, minus detaches).
    docked: BTreeMap<ModuleId, ModuleSpec>,
    /// Modules that left (commit time): their late presences are ignored.
    departed: BTreeMap<ModuleId, f64>,
    /// Detaches accepted by the leader (column dropped).
    leaving: BTreeSet<ModuleId>,
    me_leaving: bool,
    left: bool,
    /// Members the transport reports dead (until a fresh presence).
    transport_dead: BTreeSet<ModuleId>,
    liveness_checked_s: f64,
    /// Last commanded PWM per module and when (for the predicted output of a lost motor).
    last_u: BTreeMap<ModuleId, (f64, f64)>,
    detector: FaultDetector,
    /// Leader: the live set of the previous tick (membership-change events).
    last_live: Option<Vec<ModuleId>>,
    refused: BTreeSet<ModuleId>,
    pending_detach: BTreeMap<u64, ModuleId>,
    /// Frames dropped, by reason.
    pub rejects: RejectCounts,
    /// Commands dropped as stale (older epoch) — fencing at work.
    pub stale_commands: u64,
}

impl AgentCore {
    /// A core for `cfg`.
    pub fn new(cfg: AgentConfig) -> Self {
        let hash = name_hash(&cfg.instance);
        let mut docked: BTreeMap<ModuleId, ModuleSpec> = cfg.array.modules.iter().map(|m| (m.id, *m)).collect();
        docked.insert(cfg.me.id, cfg.me);
        let detector = FaultDetector::new(cfg.scenario.environment.motor_tau_s, cfg.scenario.control_dt_s());
        Self {
            docked,
            departed: BTreeMap::new(),
            leaving: BTreeSet::new(),
            me_leaving: false,
            left: false,
            transport_dead: BTreeSet::new(),
            liveness_checked_s: f64::NEG_INFINITY,
            last_u: BTreeMap::new(),
            detector,
            last_live: None,
            refused: BTreeSet::new(),
            pending_detach: BTreeMap::new(),
            cfg,
            hash,
            membership: Membership::default(),
            election: Election::default(),
            role: None,
            membership_version: 0,
            now_s: 0.0,
            last_tick: None,
            hold: Hold::default(),
            hold_log: Default::default(),
            last_presence_s: f64::NEG_INFINITY,
            last_frame_s: 0.0,
            peers_clock_s: 0.0,
            lagging: false,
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
        self.election.leader(self.cfg.me.id)
    }
    /// The epoch this agent leads with, if it leads.
    pub fn claimed_epoch(&self) -> Option<u64> {
        self.election.claimed()
    }
    /// Highest epoch seen.
    pub fn highest_epoch(&self) -> u64 {
        self.election.highest_epoch()
    }
    /// The other docked modules whose presence is fresh (within the member timeout).
    pub fn fresh_peers(&self) -> Vec<ModuleId> {
        let me = self.cfg.me.id;
        self.live_members().into_iter().map(|m| m.spec.id).filter(|&id| id != me).collect()
    }
    /// Presence cadence [s].
    pub fn presence_period_s(&self) -> f64 {
        self.cfg.tuning.presence_period_s
    }
    /// The last sensor tick handled.
    pub fn last_tick(&self) -> Option<u64> {
        self.last_tick
    }
    /// Whether a frame belongs to this array and wire version.
    pub fn accepts(&self, f: &impl Frame) -> bool {
        f.check(self.hash).is_ok()
    }
    /// True once this module's detach was committed: the process should exit.
    pub fn has_left(&self) -> bool {
        self.left
    }

    fn event(&mut self, kind: u16, value: f64, text: &str) -> Event {
        let h = self.header();
        Event::new(h, self.now_s, kind, self.cfg.me.id, self.leader(), self.election.epoch(), value, text)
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
            flags: if self.me_leaving { presence_flags::LEAVING } else { 0 },
            health_value: value,
            mass_kg: self.cfg.array.params.mass_kg,
            epoch_seen: self.election.highest_epoch(),
            t_s: self.now_s,
        }
    }

    /// Handles a received presence (validated here; drops are counted). A module not docked
    /// yet joins only if its id is new and its cell free and adjacent (ARCHITECTURE.md §4); a
    /// presence contradicting a docked module's cell or handedness is refused.
    pub fn on_presence(&mut self, p: &Presence, out: &mut Outbox) {
        if let Err(r) = p.check(self.hash) {
            self.rejects.count(r);
            return;
        }
        if p.id == self.cfg.me.id {
            return;
        }
        self.peers_clock_s = self.peers_clock_s.max(p.t_s);
        if let Some(&gone) = self.departed.get(&p.id) {
            // A late presence of a module that has left (clocks of agents differ by a few
            // ticks in real time): ignored unless it is clearly newer than the departure.
            if p.t_s <= gone + 2.0 * self.cfg.tuning.member_timeout_s {
                return;
            }
            self.departed.remove(&p.id);
        }
        let spec = spec_of(p);
        let refusal = match self.docked.get(&p.id) {
            Some(known) if *known != spec => Some(format!(
                "presence of module {} at cell ({}, {}) {} contradicts the docked module {} at ({}, {}) {}: duplicate id",
                p.id, spec.cell.q, spec.cell.r, spec.hand, known.id, known.cell.q, known.cell.r, known.hand
            )),
            Some(_) => None,
            None => match check_join(&self.docked, &spec) {
                Ok(()) => {
                    self.docked.insert(spec.id, spec);
                    self.refused.remove(&spec.id);
                    None
                }
                Err(e) => Some(format!("module {} refused: {e}", p.id)),
            },
        };
        if let Some(why) = refusal {
            self.rejects.count(Reject::UnknownModule);
            if self.election.claimed().is_some() && self.refused.insert(p.id) {
                let e = self.event(event_kind::REFUSED, p.id as f64, &why);
                out.events.push(e);
            }
            return;
        }
        self.transport_dead.remove(&p.id);
        self.election.observe_epoch(p.epoch_seen);
        self.membership.observe(p, self.now_s);
    }

    /// Whether the shell should ask the transport which agents are alive now: a member's
    /// presence is late (see [`AgentTuning::liveness_after_s`]).
    pub fn wants_liveness(&self) -> bool {
        let t = &self.cfg.tuning;
        if self.now_s - self.liveness_checked_s < t.liveness_every_s {
            return false;
        }
        self.late_members().next().is_some()
    }

    /// Members whose presence is late enough to ask the transport about: any member for the
    /// leader (it reallocates), only the leader for a follower (it would elect) — so one
    /// look-up per late member, not one per agent.
    fn late_members(&self) -> impl Iterator<Item = ModuleId> + '_ {
        let me = self.cfg.me.id;
        let leading = self.election.claimed().is_some();
        let followed = self.election.fencing().leader;
        let after = self.cfg.tuning.liveness_after_s;
        self.live_members()
            .into_iter()
            .filter(move |m| m.spec.id != me && (leading || m.spec.id == followed) && self.now_s - m.last_seen_s >= after)
            .map(|m| m.spec.id)
    }

    /// The transport's answer: `alive` agent ids (None: the transport cannot tell). A late
    /// member that is not alive is dropped at once.
    pub fn on_liveness(&mut self, alive: Option<&[ModuleId]>) {
        self.liveness_checked_s = self.now_s;
        let Some(alive) = alive else { return };
        let late: Vec<ModuleId> = self.late_members().collect();
        for id in late {
            if !alive.contains(&id) {
                self.transport_dead.insert(id);
            }
        }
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
        let me = Member {
            spec: self.cfg.me,
            health: self.own_health,
            last_seen_s: self.now_s,
            epoch_seen: self.election.highest_epoch(),
            leader_seen: self.leader(),
            leaving: self.me_leaving,
        };
        self.membership.observe_self(me);
    }

    /// Docked members whose presence is fresh and whom the transport does not report dead.
    fn live_members(&self) -> Vec<Member> {
        let mut live = self.membership.live(self.now_s, self.cfg.tuning.member_timeout_s);
        live.retain(|m| self.docked.contains_key(&m.spec.id) && !self.transport_dead.contains(&m.spec.id));
        live
    }

    fn is_leaving(&self, m: &Member) -> bool {
        m.leaving || self.leaving.contains(&m.spec.id)
    }

    /// One election round ([`crate::election`]) over this agent's membership view.
    fn elect(&mut self, out: &mut Outbox) {
        if !self.discovery_done {
            return;
        }
        let live = self.live_members();
        let timeout = self.cfg.tuning.member_timeout_s;
        let eligible: Vec<Member> = self
            .membership
            .live(self.now_s, 2.0 * timeout)
            .into_iter()
            .filter(|m| self.docked.contains_key(&m.spec.id) && !self.transport_dead.contains(&m.spec.id) && !self.is_leaving(m))
            .collect();
        let followed = self.election.fencing().leader;
        let view = View {
            now_s: self.now_s,
            me: self.cfg.me.id,
            timeout_s: timeout,
            live_count: live.len(),
            eligible: &eligible,
            followed_is_live: live.iter().any(|m| m.spec.id == followed && !self.is_leaving(m)),
            last_command_s: self.hold.last_command_s(),
            reported_leader: live
                .iter()
                .filter(|m| m.spec.id != self.cfg.me.id && m.leader_seen != 0)
                .max_by_key(|m| m.epoch_seen)
                .map_or(0, |m| m.leader_seen),
        };
        let transition = self.election.decide(&view);
        self.on_transition(transition, out);
    }

    /// Acts on a change of own leadership: the coordinator role starts afresh or ends.
    fn on_transition(&mut self, t: Option<Transition>, out: &mut Outbox) {
        let me = self.cfg.me.id;
        match t {
            None => {}
            Some(Transition::Claimed { term, epoch }) => {
                self.role = None;
                self.last_live = None;
                let e = self.event(event_kind::ELECTED, term as f64, &format!("module {me} leads in term {term} (epoch {epoch})"));
                out.events.push(e);
            }
            Some(Transition::StoodDown { epoch, why }) => {
                self.role = None;
                let text = format!("module {me} stands down from epoch {epoch}: {why}");
                let e = self.event(event_kind::STOOD_DOWN, epoch as f64, &text);
                out.events.push(e);
            }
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

    /// The shell saw this agent not run for `away_s` of wall time (its waits overran:
    /// [`crate::settle`]) and now holds frame `f`. If frames were published meanwhile, it is
    /// back from a gap whatever their mission-time distance (a backlog drained after a stop can
    /// resume 4 ms after the last frame handled): it yields, listens before commanding, and
    /// stands down if a newer epoch has been seen. A starved agent the plant waited for
    /// (lockstep: nothing published meanwhile) is unaffected.
    pub fn on_stall(&mut self, f: &SensorFrame, away_s: f64, out: &mut Outbox) {
        if f.check(self.hash).is_err() || self.last_tick.is_none_or(|k| f.tick <= k + 1) {
            return;
        }
        let back = format!("did not run for {:.0} ms", away_s * 1e3);
        let t = self.election.back_from_gap(self.now_s, self.cfg.tuning.member_timeout_s, &back);
        self.on_transition(t, out);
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
        let first = self.last_tick.is_none();
        let gap = f.t_s - self.last_frame_s;
        self.now_s = f.t_s;
        self.last_frame_s = f.t_s;
        self.last_tick = Some(f.tick);
        self.discovery_done = true;
        // Over a network a stopped agent gets, when it resumes, everything that queued up on
        // each link, each at its own pace: frames more than a member timeout behind its peers'
        // presences are a backlog. It does not act on them (no election, no command: what it
        // sees is old), and once caught up it is treated as back from a gap (below).
        let timeout = self.cfg.tuning.member_timeout_s;
        let behind = self.peers_clock_s - f.t_s > timeout;
        let caught_up = self.lagging && !behind;
        self.lagging = behind;
        if first && f.t_s > self.cfg.tuning.member_timeout_s {
            // Started mid-flight (attached, restarted): listen for one member timeout before
            // it may claim, so that it finds the leader instead of competing with it.
            self.election.yield_until(self.now_s + self.cfg.tuning.member_timeout_s);
        } else if gap > timeout || caught_up {
            // This agent was not running (hung, stopped, descheduled) for longer than the
            // member timeout: the others may have moved on. It waits one timeout before it
            // may claim again; if it led and anyone has seen a newer epoch (the presences
            // drained before this frame say so), it stands down before commanding — never
            // with its old epoch. If nobody took over, it goes on (fencing keeps that safe).
            // The presences that would show a newer epoch need not arrive before the first
            // frame (after a network partition heals they come by another route): it listens
            // for one member timeout before it commands again, so that its old epoch is
            // never applied after a takeover (a healed partition in tests/multihost.rs).
            if gap > self.cfg.scenario.environment.esc_timeout_s {
                // Its ESC has timed out: holding its old setpoints would be a surprise.
                self.hold.forget();
            }
            let back = if caught_up {
                "caught up with its peers".to_string()
            } else {
                format!("resumed after {:.0} ms without frames", gap * 1e3)
            };
            let t = self.election.back_from_gap(self.now_s, timeout, &back);
            self.on_transition(t, out);
        }
        self.detect_fault(f, out);
        self.refresh_self();
        if !behind {
            self.elect(out);
            if self.election.may_command(self.now_s) {
                self.lead(f, out);
            }
        }
        if out.presence.is_none() && self.now_s - self.last_presence_s >= self.cfg.tuning.presence_period_s - 1e-9 {
            self.last_presence_s = self.now_s;
            out.presence = Some(self.presence());
        }
        self.maybe_hold(f.tick, out);
        if f.flags & frame_flags::LOCKSTEP != 0 {
            // Published after this frame's command (if leading) and hold: the plant steps once
            // every live agent has acknowledged and every commanded member has answered.
            let header = self.header();
            let fencing = self.election.fencing();
            out.setpoints.push(MotorSetpoint {
                header,
                epoch: fencing.epoch,
                tick: f.tick,
                command_tick: self.hold.last_command_tick().unwrap_or(0),
                u: 0.0,
                id: self.cfg.me.id,
                leader_id: fencing.leader,
                hold: hold::ACK,
                _pad: [0; 3],
            });
        }
    }

    /// ESC telemetry against what reached the ESC (see [`crate::fault_detect`]).
    fn detect_fault(&mut self, f: &SensorFrame, out: &mut Outbox) {
        let Some(reading) = f.reading(self.cfg.me.id) else { return };
        // What acted over the last tick is what the ESC reports it followed, not the agent's
        // last setpoint: on a loaded machine that one can reach the plant a tick late, and the
        // older setpoint held meanwhile read as a weak motor (false Degraded verdicts, issue 12).
        let commanded = (reading.esc_failsafe == 0).then_some(reading.esc_input);
        if let Some(h) = self.detector.update(f.tick, reading.esc_output, commanded) {
            self.own_health = h;
            let text = format!("module {}: motor {h:?} (from ESC telemetry)", self.cfg.me.id);
            let code = match h {
                MotorHealth::Healthy => health::HEALTHY,
                MotorHealth::Dead => health::DEAD,
                MotorHealth::Stuck(_) => health::STUCK,
                MotorHealth::Degraded(_) => health::DEGRADED,
            };
            let e = self.event(event_kind::HEALTH, code as f64, &text);
            out.events.push(e);
            // Announce at once: the leader reallocates on the tick it hears of it.
            self.last_presence_s = self.now_s;
            out.presence = Some(self.presence());
        }
    }

    /// The model slot of each docked module, ascending id.
    fn slots(&self, live: &[Member]) -> Vec<(ModuleSpec, Slot)> {
        self.docked
            .values()
            .map(|spec| {
                let slot = match live.iter().find(|m| m.spec.id == spec.id) {
                    Some(m) if self.is_leaving(m) => Slot::Leaving,
                    Some(m) => Slot::Live(m.health),
                    None if self.leaving.contains(&spec.id) => Slot::Leaving,
                    None => Slot::Lost,
                };
                (*spec, slot)
            })
            .collect()
    }

    /// Motor health of a slot as the allocator sees it at `now_s`.
    fn slot_health(&self, id: ModuleId, slot: Slot) -> MotorHealth {
        match slot {
            Slot::Live(h) => h,
            Slot::Leaving => MotorHealth::Dead,
            Slot::Lost => {
                let env = &self.cfg.scenario.environment;
                self.last_u
                    .get(&id)
                    .and_then(|&(t, u)| predicted_output(u, t, self.now_s, env.esc_timeout_s, env.motor_tau_s))
                    .map_or(MotorHealth::Dead, MotorHealth::Stuck)
            }
        }
    }

    fn membership_events(&mut self, live_ids: &[ModuleId], out: &mut Outbox) {
        let Some(prev) = self.last_live.replace(live_ids.to_vec()) else { return };
        for &id in prev.iter().filter(|id| !live_ids.contains(id)) {
            let dead = self.transport_dead.contains(&id);
            let how = if dead { "the transport reports its process dead" } else { "its presence is stale" };
            let mut e = self.event(event_kind::MEMBER_LOST, dead as u8 as f64, &format!("module {id} lost: {how}"));
            e.id = id;
            out.events.push(e);
        }
        for &id in live_ids.iter().filter(|id| !prev.contains(id)) {
            let mut e = self.event(event_kind::MEMBER_JOINED, 0.0, &format!("module {id} is live"));
            e.id = id;
            out.events.push(e);
        }
    }

    fn lead(&mut self, f: &SensorFrame, out: &mut Outbox) {
        let me = self.cfg.me.id;
        let live = self.live_members();
        let live_ids: Vec<ModuleId> = live.iter().map(|m| m.spec.id).collect();
        self.membership_events(&live_ids, out);
        let slots = self.slots(&live);
        let key: Vec<(ModuleId, Slot)> = slots.iter().map(|(s, slot)| (s.id, *slot)).collect();
        let ids: Vec<ModuleId> = slots.iter().map(|(s, _)| s.id).collect();
        let health: Vec<MotorHealth> = slots.iter().map(|(s, slot)| self.slot_health(s.id, *slot)).collect();
        // An emergency landing flies on the CoM-aware model (MATH.md §16): at a corner of the
        // box (MRFA-1 without #2 and #6) the origin model's gravity compensation pins the total
        // thrust to the weight, and the array could not descend.
        let kind =
            if self.role.as_ref().is_some_and(|r| r.coordinator.landing()) { ModelKind::Com } else { self.cfg.scenario.control.model };
        let switching = self.role.as_ref().is_some_and(|r| r.kind != kind);
        if self.role.as_ref().is_none_or(|r| r.key != key || r.kind != kind) {
            let specs: Vec<ModuleSpec> = slots.iter().map(|(s, _)| *s).collect();
            let model = ArrayModel::new(&specs, &self.cfg.array.params, me, kind).map_err(|e| e.to_string());
            let result = match (model, self.role.as_mut()) {
                (Err(e), _) => Err(e),
                (Ok(model), Some(role)) => role.coordinator.reconfigure(model, health.clone(), me).map_err(|e| e.to_string()),
                (Ok(model), None) => {
                    let controller = Controller::new(self.cfg.gains.clone(), self.cfg.scenario.control.controller);
                    let sc = &self.cfg.scenario;
                    Coordinator::new(model, health.clone(), controller, sc.profile.clone(), sc.control.clone(), me)
                        .map(|c| {
                            let class = c.controllability();
                            self.role = Some(Role { coordinator: c, ids: Vec::new(), key: Vec::new(), kind });
                            class
                        })
                        .map_err(|e| e.to_string())
                }
            };
            match result {
                Ok(_) => {
                    self.membership_version += 1;
                    let long_term: Vec<MotorHealth> =
                        slots.iter().map(|(_, slot)| if let Slot::Live(h) = slot { *h } else { MotorHealth::Dead }).collect();
                    let role = self.role.as_mut().expect("built above");
                    let class = role.coordinator.classify_as(&long_term);
                    role.ids = ids;
                    role.key = key;
                    role.kind = kind;
                    if switching {
                        let e = self.event(event_kind::REALLOCATED, self.membership_version as f64, "landing on the CoM-aware model");
                        out.events.push(e);
                    }
                    let live_motors = health.iter().filter(|h| !matches!(h, MotorHealth::Dead | MotorHealth::Stuck(_))).count();
                    let text = format!("model of {} modules about module {me}, {live_motors} driven motors", slots.len());
                    let e = self.event(event_kind::REALLOCATED, self.membership_version as f64, &text);
                    out.events.push(e);
                    let text = format!("{} (ACAI {:.4})", class.describe(), class.acai());
                    let e = self.event(event_kind::CONTROL, class.acai(), &text);
                    out.events.push(e);
                }
                Err(why) => {
                    let e = self.event(event_kind::REALLOCATED, -1.0, &format!("cannot build a model: {why}"));
                    out.events.push(e);
                    if self.role.is_none() {
                        return;
                    }
                }
            }
        } else if let Some(role) = self.role.as_mut()
            && role.coordinator.health() != health.as_slice()
        {
            // Only a lost motor's predicted output moved: same model, new right-hand side.
            let _ = role.coordinator.set_health(health);
        }
        let Some(reading) = f.reading(me) else { return };
        let meas = Measurement {
            z_m: reading.z_m,
            vz_m_s: reading.vz_m_s,
            euler_rad: Vector3::from(reading.euler_rad),
            body_rate_rad_s: Vector3::from(reading.body_rate_rad_s),
        };
        let epoch = self.election.claimed().unwrap_or(0);
        let version = self.membership_version;
        let Some(role) = self.role.as_mut() else { return };
        let tick = role.coordinator.tick(f.t_s, &meas);
        let mut cmd = ArrayCommand { epoch, membership_version: version, tick: f.tick, t_s: f.t_s, leader_id: me, ..Default::default() };
        // The membership of a command: the live docked modules (lost ones are in the model
        // for their mass, but are not told anything — S3).
        let mut n = 0;
        for (&id, &u) in role.ids.iter().zip(tick.u.iter()) {
            if n < MAX_MODULES && live_ids.contains(&id) {
                cmd.ids[n] = id;
                cmd.u[n] = u;
                n += 1;
            }
        }
        cmd.count = n as u32;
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
        let verdict = self.election.on_command(self.now_s, me, self.cfg.tuning.member_timeout_s, c.epoch, c.leader_id);
        self.on_transition(verdict.stood_down, out);
        if !verdict.admitted {
            self.stale_commands += 1;
            return;
        }
        for (&id, &u) in c.members().iter().zip(c.u.iter()) {
            self.last_u.insert(id, (c.t_s, u));
        }
        let Some(u) = c.slot(me) else { return }; // S3: never act on a membership without me
        self.election.accept(c.epoch, c.leader_id);
        self.hold.on_command(c.tick, c.t_s, u, self.cfg.tuning.hold_window_s);
        if let Some((ms, text)) = self.hold_log.on_command(self.now_s) {
            let e = self.event(event_kind::HOLDING, ms, &text);
            out.events.push(e);
        }
        let u = probe(self.own_health, u, c.t_s);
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

    /// No valid command for the previous tick: hold the recent average, then ramp down
    /// ([`crate::hold`]).
    fn maybe_hold(&mut self, tick: u64, out: &mut Outbox) {
        let t = &self.cfg.tuning;
        let tuning =
            HoldTuning { grace_s: t.hold_grace_s, window_s: t.hold_window_s, timeout_s: t.hold_timeout_s, ramp_per_s: t.ramp_per_s };
        let Some(step) = self.hold.step(self.now_s, &tuning) else { return };
        let last = step.command_tick;
        if let Some((ms, text)) = self.hold_log.on_hold(self.now_s, &step) {
            let e = self.event(event_kind::HOLDING, ms, &text);
            out.events.push(e);
        }
        let header = self.header();
        let fencing = self.election.fencing();
        out.setpoints.push(MotorSetpoint {
            header,
            epoch: fencing.epoch,
            tick,
            command_tick: last,
            u: step.u,
            id: self.cfg.me.id,
            leader_id: fencing.leader,
            hold: if step.failsafe { hold::FAILSAFE } else { hold::HOLD },
            _pad: [0; 3],
        });
    }

    fn reply(&mut self, req: &WorldRequest, ok: u8, text: &str, out: &mut Outbox) {
        let mut r = WorldResponse::new(self.header(), req.request_id, ok == 1, text);
        r.ok = ok;
        out.replies.push(r);
        if ok == 0 {
            let e = self.event(event_kind::REFUSED, req.request_id as f64, text);
            out.events.push(e);
        }
    }

    /// ACAI of the array without module `gone` (its mass and its column removed), with the
    /// current health of the others; the refusal text when it is not > 0.
    fn acai_without(&self, gone: ModuleId) -> Result<f64, String> {
        let live = self.live_members();
        let slots: Vec<(ModuleSpec, Slot)> = self.slots(&live).into_iter().filter(|(s, _)| s.id != gone).collect();
        let specs: Vec<ModuleSpec> = slots.iter().map(|(s, _)| *s).collect();
        let health: Vec<MotorHealth> = slots.iter().map(|(s, slot)| self.slot_health(s.id, *slot)).collect();
        let origin = if gone == self.cfg.me.id { specs.first().map_or(0, |s| s.id) } else { self.cfg.me.id };
        let model = ArrayModel::new(&specs, &self.cfg.array.params, origin, self.cfg.scenario.control.model)
            .map_err(|e| format!("without module {gone} the array is not valid: {e}"))?;
        match acai(&model, &health) {
            Some(a) if a > 0.0 => Ok(a),
            Some(a) => Err(format!("refused: without module {gone} the ACAI would be {a:.4} <= 0 (hover not attainable with margin)")),
            None => Err(format!("refused: without module {gone} fewer than three motors are left")),
        }
    }

    /// Handles an admin request (ARCHITECTURE.md §4). Only the leader answers; every agent
    /// applies a committed detach.
    pub fn on_admin(&mut self, req: &WorldRequest, out: &mut Outbox) {
        if let Err(r) = req.check(self.hash) {
            self.rejects.count(r);
            return;
        }
        let me = self.cfg.me.id;
        let leading = self.election.claimed().is_some();
        match req.kind {
            admin::CHECK_ATTACH if leading => {
                let hand = if req.kappa == 2 { Hand::Cw } else { Hand::Ccw };
                let spec = ModuleSpec { id: req.id, cell: Cell::new(req.cell_q, req.cell_r), hand };
                match check_join(&self.docked, &spec) {
                    Ok(()) => {
                        self.departed.remove(&req.id);
                        self.reply(req, 1, &format!("module {} may dock at ({}, {}) {hand}", req.id, req.cell_q, req.cell_r), out)
                    }
                    Err(e) => self.reply(req, 0, &format!("attach refused: {e}"), out),
                }
            }
            admin::PREPARE_DETACH => {
                self.pending_detach.insert(req.request_id, req.id);
                if !leading {
                    return;
                }
                let id = req.id;
                if !self.docked.contains_key(&id) {
                    return self.reply(req, 0, &format!("detach refused: module {id} is not docked"), out);
                }
                if !self.live_members().iter().any(|m| m.spec.id == id) {
                    return self.reply(
                        req,
                        0,
                        &format!("detach refused: module {id} is not live (a lost module cannot leave gracefully)"),
                        out,
                    );
                }
                let margin = match self.acai_without(id) {
                    Ok(a) => a,
                    Err(why) => return self.reply(req, 0, &format!("detach {why}"), out),
                };
                if id == me {
                    // The leader leaves: hand over first. Marked leaving, it is no candidate;
                    // the next most central module claims a higher epoch and this one stands
                    // down when it sees it. The requester asks again, of the new leader.
                    self.me_leaving = true;
                    self.election.invalidate();
                    let text = format!("module {id} leads: handing over before it leaves (ACAI without it {margin:.4}); ask again");
                    return self.reply(req, 2, &text, out);
                }
                self.leaving.insert(id);
                self.reply(req, 1, &format!("module {id} may leave: ACAI without it {margin:.4}; its column is dropped"), out);
            }
            admin::COMMIT_DETACH => {
                let id = req.id;
                self.docked.remove(&id);
                self.membership.forget(id);
                self.leaving.remove(&id);
                self.transport_dead.remove(&id);
                self.departed.insert(id, self.now_s);
                self.election.invalidate();
                if id == me {
                    self.left = true;
                }
                if leading && id != me {
                    self.reply(req, 1, &format!("module {id} has left the model"), out);
                }
            }
            _ => {}
        }
    }

    /// Sees the leader's answers: an accepted detach marks the module as leaving everywhere
    /// (so a later leader keeps its column dropped), and the module itself announces it.
    pub fn on_admin_reply(&mut self, r: &WorldResponse) {
        if r.check(self.hash).is_err() {
            return;
        }
        let Some(id) = self.pending_detach.remove(&r.request_id) else { return };
        if r.ok == 1 {
            self.leaving.insert(id);
            if id == self.cfg.me.id {
                self.me_leaving = true;
            }
        }
    }
}
