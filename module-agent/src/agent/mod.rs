//! The agent's decision core: presence, membership, election, fencing, the coordinator role,
//! and the hold / fail-safe policy. Pure: frames and mission time in, frames out.
//!
//! [`AgentCore`] holds the state; its handlers live by concept: [`presence`] (membership and
//! liveness), [`tick`] (election round, coordinator role, commands, hold), [`admin`] (the
//! docking protocol). The decisions themselves are in the crate's pure modules
//! ([`crate::election`], [`crate::leader_role`], [`crate::hold`], [`crate::docking`],
//! [`crate::fault_detect`]), each with its own tests.

mod admin;
mod presence;
mod tick;

use crate::{
    election::Election, fault_detect::FaultDetector, hold::Hold, leader_role::LeaderRole, membership::Membership, suspicion::Suspicion,
};
use array_coordinator::{alloc::MotorHealth, control::gains::GainSet};
use mrfa_shared::{
    ModuleId, ModuleSpec,
    array::ArrayConfig,
    scenario::Scenario,
    wire::{
        Frame, Header, RejectCounts,
        agent_to_all::{Event, EventKind, Presence},
        agent_to_plant::MotorSetpoint,
        coordinator_to_agent::ArrayCommand,
        name_hash,
        world::WorldResponse,
    },
};
use std::collections::{BTreeMap, BTreeSet};

/// Tunables of an agent, with the reason for each default.
#[derive(Debug, Clone)]
pub struct AgentTuning {
    /// A member whose presence is older than this (mission time) is taken as gone (a hung
    /// agent: SIGSTOP). 12 ms = six presence periods of slack, so a hang is detected 10–13 ms
    /// after it starts: inside the 15 ms target and far below the 50 ms ESC timeout, which is
    /// what bounds the damage (MATH.md §15: ≤ 0.6 cm / 0.8° for detection within 20 ms).
    pub member_timeout_s: f64,
    /// The suspicion timeout ([`crate::suspicion`]) is at most this many member timeouts
    /// (1: no stretching, the leader is judged by the member timeout alone).
    pub suspicion_cap_timeouts: f64,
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
    /// The transport is causal (shared memory on one host: a frame is visible to every reader
    /// once published). A leader replaced while it hung then reads the new epoch before it can
    /// command again, so its successor need not wait out its lease (≈ 16 ms of failover, the
    /// swarm harness's shared-memory seeds keep S4 without it). Off (wait) unless the shell
    /// knows its transport is causal.
    pub causal_transport: bool,
}

impl Default for AgentTuning {
    fn default() -> Self {
        Self {
            member_timeout_s: 0.012,
            suspicion_cap_timeouts: crate::suspicion::SUSPICION_CAP_TIMEOUTS,
            presence_period_s: 0.002,
            liveness_after_s: 0.003,
            liveness_every_s: 0.002,
            hold_grace_s: 0.003,
            hold_window_s: 0.02,
            hold_timeout_s: 0.3,
            ramp_per_s: 1.0,
            causal_transport: false,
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

/// The agent core.
pub struct AgentCore {
    cfg: AgentConfig,
    hash: u32,
    membership: Membership,
    /// The election's eligible members, a buffer kept from tick to tick.
    eligible_buf: Vec<crate::membership::Member>,
    /// The coordinator role's live members, a buffer kept from tick to tick.
    believed_buf: Vec<crate::membership::Member>,
    /// Silences live peers came back from: how long a silent member is still believed.
    suspicion: Suspicion,
    election: Election,
    leader_role: LeaderRole,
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
    /// Detaches accepted by the leader (share ramped out to the own weight).
    leaving: BTreeSet<ModuleId>,
    me_leaving: bool,
    left: bool,
    /// Members the transport reports dead (until a fresh presence).
    transport_dead: BTreeSet<ModuleId>,
    liveness_checked_s: f64,
    /// The late members of a liveness question, kept (no allocation per question).
    late_scratch: Vec<ModuleId>,
    /// Last commanded PWM per module and when (for the predicted output of a lost motor).
    last_u: BTreeMap<ModuleId, (f64, f64)>,
    detector: FaultDetector,
    refused: BTreeSet<ModuleId>,
    pending_detach: BTreeMap<u64, ModuleId>,
    /// Membership version of the last command applied (named by holds and acknowledgements).
    accepted_membership_version: u64,
    /// Frames dropped, by reason.
    pub rejects: RejectCounts,
    /// The coordinator journal, when the shell keeps one ([`crate::journal`]).
    journal: Option<crate::journal::RoleJournal>,
    /// Commands dropped as stale (an older epoch than one seen, or computed more than a member
    /// timeout ago) — fencing at work.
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
            eligible_buf: Vec::new(),
            believed_buf: Vec::new(),
            docked,
            departed: BTreeMap::new(),
            leaving: BTreeSet::new(),
            me_leaving: false,
            left: false,
            transport_dead: BTreeSet::new(),
            liveness_checked_s: f64::NEG_INFINITY,
            late_scratch: Vec::new(),
            last_u: BTreeMap::new(),
            detector,
            refused: BTreeSet::new(),
            pending_detach: BTreeMap::new(),
            cfg,
            hash,
            membership: Membership::default(),
            suspicion: Suspicion::default(),
            election: Election::default(),
            leader_role: LeaderRole::default(),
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
            accepted_membership_version: 0,
            rejects: RejectCounts::default(),
            stale_commands: 0,
            journal: None,
        }
    }

    /// Keeps a coordinator journal from now on, starting with `header` ([`crate::journal`]).
    pub fn keep_journal(&mut self, header: &crate::journal::Header) {
        self.journal = Some(crate::journal::RoleJournal::new(header));
    }

    /// Hands the journal records written since the last call to `write` (nothing without a journal).
    pub fn write_journal(&mut self, write: impl FnOnce(&[u8]) -> std::io::Result<()>) -> std::io::Result<()> {
        self.journal.as_mut().map_or(Ok(()), |j| j.take(write))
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
        self.live_members().map(|m| m.spec.id).filter(|&id| id != me).collect()
    }
    /// How many modules this agent has heard of (itself included).
    pub fn known_modules(&self) -> usize {
        self.membership.all().count()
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

    fn event(&mut self, kind: EventKind, value: f64, text: &str) -> Event {
        let h = self.header();
        Event::new(h, self.now_s, kind, self.cfg.me.id, self.leader(), self.election.epoch(), value, text)
    }
}
