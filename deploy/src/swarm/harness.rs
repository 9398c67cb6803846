//! The discrete-event harness: N [`AgentCore`]s, the in-process rigid plant and the
//! [`Network`] on one mission clock (integer microseconds), driven from one seed — no threads,
//! no wall clock, the same run for the same seed.
//!
//! Each agent is driven as its process shell drives it (module-agent/src/run.rs): woken by a
//! sensor frame or a command, it hands the core the newest frame, the presences received, a
//! liveness answer when asked, then the commands; its outputs leave after a short compute time.
//! An agent back from a hang longer than a stall on a network first settles
//! ([`module_agent::settle`]) and then reports the gap ([`AgentCore::on_stall`]). The plant
//! publishes frame k at k · dt, applies each setpoint as it arrives (refusing those older than
//! the ESC timeout, [`plant_sim::sensing::too_old`]) and steps at (k + 1) · dt: real time, not
//! lockstep, so that latency matters.

use super::{
    network::Network,
    schedule::{Fault, Links, Schedule, Target},
};
use crate::plant_logs::{AppliedRow, CommandRow};
use array_coordinator::control::gains::GainSet;
use module_agent::{
    agent::{AgentConfig, AgentCore, AgentTuning, Outbox},
    settle::{Settle, stalled},
};
use mrfa_shared::{
    ModuleId, ModuleSpec,
    array::ArrayConfig,
    rng::Rng,
    scenario::Scenario,
    wire::{
        Frame, Header,
        agent_to_all::{EventKind, Presence},
        agent_to_plant::{Hold, MotorSetpoint},
        coordinator_to_agent::ArrayCommand,
        name_hash,
        plant_to_agent::SensorFrame,
    },
};
use plant_sim::{World, rigid::RigidPlant};
use std::{collections::BTreeMap, rc::Rc, time::Duration};

/// Wake-up period of an idle agent (run.rs `IDLE_PERIOD`): a longer absence is a stall.
const IDLE_US: u64 = 10_000;
/// A killed process is reported dead by the transport's liveliness this long after [µs].
const LIVELINESS_US: u64 = 1_300;
/// Pre-mission: the agents exchange presences for at most this long before the plant starts.
const DISCOVERY_US: u64 = 500_000;
/// Poll period of a settling agent (run.rs `SETTLE_POLL`).
const SETTLE_POLL_US: u64 = 1_000;

mod delivery;
mod faults;
mod plant;

/// One line of the trace.
#[derive(Debug, Clone)]
pub struct TraceLine {
    /// Mission time [s] (negative before the plant starts).
    pub t_s: f64,
    /// Who.
    pub id: ModuleId,
    /// What.
    pub text: String,
}

/// What one harness run produced.
#[derive(Debug, Default)]
pub struct Record {
    /// Every setpoint the plant applied, as applied.csv would hold it.
    pub applied: Vec<AppliedRow>,
    /// Every command published, as commands.csv would hold it.
    pub commands: Vec<CommandRow>,
    /// Setpoints refused as older than the ESC timeout.
    pub stale_setpoints_refused: u64,
    /// Why the plant crashed, if it did.
    pub crash: Option<String>,
    /// Ticks flown.
    pub ticks: u64,
    /// Largest tilt [deg] and height error [m] in flight.
    pub max_tilt_deg: f64,
    /// Largest |z − z_ref| [m].
    pub max_height_error_m: f64,
    /// Claims of leadership (ELECTED events).
    pub elections: u64,
    /// Modules killed at the end (never restarted).
    pub dead: Vec<ModuleId>,
    /// Per live agent at the end: the leader it follows, and whether it claims.
    pub leaders: BTreeMap<ModuleId, (ModuleId, bool)>,
    /// Events of the agents and the harness's own actions, in order.
    pub trace: Vec<TraceLine>,
}

enum Ev {
    Tick,
    Frame(ModuleId, Rc<SensorFrame>),
    Presence(ModuleId, Presence),
    Command(ModuleId, Rc<ArrayCommand>),
    Setpoint(MotorSetpoint),
    Wake(ModuleId),
    SettlePoll(ModuleId),
    Fault(usize),
    Restore(usize),
    Restart(ModuleId),
}

#[derive(Default)]
struct Node {
    core: Option<AgentCore>,
    killed_at_us: Option<u64>,
    frame: Option<Rc<SensorFrame>>,
    presences: Vec<Presence>,
    commands: Vec<Rc<ArrayCommand>>,
    hung_until_us: u64,
    wake_queued: bool,
    last_ran_us: u64,
    /// When its last setpoint reaches the plant [µs] (the on-board link is FIFO).
    last_setpoint_us: u64,
    /// Settling after a stall: the shell's state, when it began, how long it was away.
    settling: Option<(Settle, u64, Duration)>,
}

/// The harness.
pub struct Harness<'a> {
    schedule: &'a Schedule,
    cfg: AgentConfig,
    ids: Vec<ModuleId>,
    specs: BTreeMap<ModuleId, ModuleSpec>,
    nodes: BTreeMap<ModuleId, Node>,
    network: Network,
    causal: bool,
    rng: Rng,
    queue: BTreeMap<(u64, u64), Ev>,
    seq: u64,
    now_us: u64,
    /// Harness time of tick 0 [µs] (after discovery).
    t0_us: u64,
    plant: RigidPlant,
    frame: SensorFrame,
    hash: u32,
    plant_seq: u64,
    k: u64,
    dt_us: u64,
    substeps: usize,
    total_ticks: u64,
    esc_timeout_ticks: u64,
    /// Resolved targets of each step (for its restore).
    resolved: BTreeMap<usize, Vec<ModuleId>>,
    /// The model's reference point in the lattice (whose height the profile prescribes).
    reference_point: nalgebra::Vector3<f64>,
    trace_on: bool,
    rec: Record,
}

impl<'a> Harness<'a> {
    /// A harness for `array` flying `scenario` under `schedule`; `trace` keeps every event.
    pub fn new(array: &ArrayConfig, scenario: &Scenario, gains: &GainSet, schedule: &'a Schedule, trace: bool) -> Self {
        let seed = schedule.seed;
        let instance = format!("swarm-{seed}");
        let me = array.modules[0];
        let (causal, latency) = match schedule.links {
            Links::Causal => (true, (0, 0)),
            Links::Network { min_us, max_us } => (false, (min_us, max_us)),
        };
        let cfg = AgentConfig {
            array: array.clone(),
            instance: instance.clone(),
            me,
            scenario: scenario.clone(),
            gains: gains.clone(),
            tuning: AgentTuning { causal_transport: causal, ..AgentTuning::default() },
        };
        let sc = scenario;
        let mut plant = RigidPlant::new(&array.modules, &array.params, sc.environment.clone(), seed, sc.initial.z_m, sc.initial.on_ground);
        plant.set_euler(nalgebra::Vector3::new(
            sc.initial.roll_deg.to_radians(),
            sc.initial.pitch_deg.to_radians(),
            sc.initial.yaw_deg.to_radians(),
        ));
        let dt = sc.control_dt_s();
        let mut h = Self {
            schedule,
            ids: array.modules.iter().map(|m| m.id).collect(),
            specs: array.modules.iter().map(|m| (m.id, *m)).collect(),
            nodes: BTreeMap::new(),
            network: Network::new(seed, latency),
            causal,
            rng: Rng::new(seed, 0x11a7),
            queue: BTreeMap::new(),
            seq: 0,
            now_us: 0,
            t0_us: 0,
            plant,
            frame: SensorFrame::default(),
            hash: name_hash(&instance),
            plant_seq: 0,
            k: 0,
            dt_us: (dt * 1e6).round() as u64,
            substeps: (dt / sc.environment.physics_dt_s).round().max(1.0) as usize,
            total_ticks: (sc.duration_s / dt).round() as u64,
            esc_timeout_ticks: (sc.environment.esc_timeout_s / dt).round() as u64,
            resolved: BTreeMap::new(),
            reference_point: array.model(sc.control.model).reference_in_lattice_m,
            trace_on: trace,
            rec: Record::default(),
            cfg,
        };
        for id in h.ids.clone() {
            let core = h.core_for(id);
            h.nodes.insert(id, Node { core: Some(core), ..Node::default() });
        }
        h
    }

    fn core_for(&self, id: ModuleId) -> AgentCore {
        AgentCore::new(AgentConfig { me: self.specs[&id], ..self.cfg.clone() })
    }

    /// Flies the schedule to the end (or the crash) and returns what happened.
    pub fn run(mut self) -> Record {
        self.discover();
        self.t0_us = self.now_us.div_ceil(1_000) * 1_000;
        self.push(self.t0_us, Ev::Tick);
        for (i, step) in self.schedule.steps.iter().enumerate() {
            self.push(self.t0_us + step.at_ms * 1_000, Ev::Fault(i));
        }
        while let Some(((t, _), ev)) = self.queue.pop_first() {
            self.now_us = t;
            if !self.handle(ev) {
                break;
            }
        }
        for (&id, n) in &self.nodes {
            match &n.core {
                Some(core) => {
                    self.rec.leaders.insert(id, (core.leader(), core.claimed_epoch().is_some()));
                }
                None => self.rec.dead.push(id),
            }
        }
        self.rec
    }

    /// Before the plant starts: the agents announce themselves every idle period until each
    /// follows one leader that claims (run.rs `on_idle`).
    fn discover(&mut self) {
        let mut round = 0;
        while self.now_us < DISCOVERY_US {
            for id in self.ids.clone() {
                let mut out = Outbox::default();
                let node = self.nodes.get_mut(&id).expect("node");
                let core = node.core.as_mut().expect("alive");
                for p in std::mem::take(&mut node.presences) {
                    core.on_presence(&p, &mut out);
                }
                core.on_idle(false, &mut out);
                node.last_ran_us = self.now_us;
                self.flush(id, self.now_us, out);
            }
            // Deliver what is in flight before the next round.
            let next = self.now_us + IDLE_US;
            while let Some(entry) = self.queue.first_entry() {
                if entry.key().0 >= next {
                    break;
                }
                let ((t, _), ev) = entry.remove_entry();
                self.now_us = t;
                self.handle(ev);
            }
            self.now_us = next;
            round += 1;
            let leaders: Vec<(ModuleId, bool)> =
                self.nodes.values().filter_map(|n| n.core.as_ref()).map(|c| (c.leader(), c.claimed_epoch().is_some())).collect();
            let leader = leaders[0].0;
            if round > 2 && leader != 0 && leaders.iter().all(|l| l.0 == leader) && leaders.iter().filter(|l| l.1).count() == 1 {
                return;
            }
        }
    }

    fn push(&mut self, t_us: u64, ev: Ev) {
        self.seq += 1;
        self.queue.insert((t_us, self.seq), ev);
    }

    fn mission_s(&self) -> f64 {
        (self.now_us as f64 - self.t0_us as f64) / 1e6
    }

    fn note(&mut self, id: ModuleId, text: String) {
        if self.trace_on {
            let t_s = self.mission_s();
            self.rec.trace.push(TraceLine { t_s, id, text });
        }
    }

    /// Uniform in lo..=hi.
    fn jitter(&mut self, lo: u64, hi: u64) -> u64 {
        lo + self.rng.next_u64() % (hi - lo + 1)
    }

    /// Handles one event; false ends the run.
    fn handle(&mut self, ev: Ev) -> bool {
        match ev {
            Ev::Tick => return self.tick(),
            Ev::Frame(to, f) => {
                if let Some(n) = self.nodes.get_mut(&to).filter(|n| n.core.is_some()) {
                    n.frame = Some(f);
                    self.wake(to);
                }
            }
            Ev::Presence(to, p) => {
                if let Some(n) = self.nodes.get_mut(&to).filter(|n| n.core.is_some()) {
                    n.presences.push(p);
                }
            }
            Ev::Command(to, c) => {
                if let Some(n) = self.nodes.get_mut(&to).filter(|n| n.core.is_some()) {
                    n.commands.push(c);
                    self.wake(to);
                }
            }
            Ev::Setpoint(sp) => self.apply(&sp),
            Ev::Wake(id) => self.on_wake(id),
            Ev::SettlePoll(id) => self.on_settle_poll(id),
            Ev::Fault(i) => self.strike(i),
            Ev::Restore(i) => self.restore(i),
            Ev::Restart(id) => {
                let core = self.core_for(id);
                let n = self.nodes.get_mut(&id).expect("node");
                *n = Node { core: Some(core), last_ran_us: self.now_us, ..Node::default() };
                self.note(id, "restarted".into());
            }
        }
        true
    }

    /// Queues a wake-up of `id` after its scheduling latency (none while one is queued).
    fn wake(&mut self, id: ModuleId) {
        let at = self.now_us + self.jitter(5, 80);
        let n = self.nodes.get_mut(&id).expect("node");
        if !n.wake_queued {
            n.wake_queued = true;
            let at = at.max(n.hung_until_us);
            self.push(at, Ev::Wake(id));
        }
    }

    fn on_wake(&mut self, id: ModuleId) {
        let now = self.now_us;
        let causal = self.causal;
        let n = self.nodes.get_mut(&id).expect("node");
        if n.core.is_none() || now < n.hung_until_us {
            return; // killed, or stopped (its wake-up at the hang's end is queued)
        }
        n.wake_queued = false;
        if n.settling.is_some() {
            return; // the shell is in its settle loop
        }
        let overslept = Duration::from_micros((now - n.last_ran_us).saturating_sub(IDLE_US));
        if stalled(overslept) && !causal {
            let core = n.core.as_ref().expect("alive");
            let newest = n.frame.as_ref().filter(|f| core.accepts(&***f)).map(|f| f.tick);
            n.settling = Some((Settle::new(newest), now, overslept));
            self.push(now + SETTLE_POLL_US, Ev::SettlePoll(id));
            return;
        }
        self.body(id, None);
    }

    fn on_settle_poll(&mut self, id: ModuleId) {
        let now = self.now_us;
        let n = self.nodes.get_mut(&id).expect("node");
        let Some(core) = n.core.as_ref() else { return };
        let Some((settle, began, away)) = n.settling.as_mut() else { return };
        let newest = n.frame.as_ref().filter(|f| core.accepts(&***f)).map(|f| (f.tick, f.t_s));
        let newest_presence = n.presences.iter().filter(|p| core.accepts(*p) && p.id != core.id()).map(|p| p.t_s).reduce(f64::max);
        let elapsed = Duration::from_micros(now - *began);
        if settle.poll(elapsed, newest, newest_presence, core.presence_period_s()) {
            let away = *away;
            n.settling = None;
            self.note(id, format!("back from {:.0} ms away: settled for {:.1} ms", away.as_secs_f64() * 1e3, elapsed.as_secs_f64() * 1e3));
            self.body(id, Some(away));
        } else {
            self.push(now + SETTLE_POLL_US, Ev::SettlePoll(id));
        }
    }

    /// One pass of the shell's loop for `id`; `resumed`: back from a stall of that length.
    fn body(&mut self, id: ModuleId, resumed: Option<Duration>) {
        let now = self.now_us;
        let alive = self.alive_at(now);
        let send_at = now + self.jitter(10, 120);
        let n = self.nodes.get_mut(&id).expect("node");
        let core = n.core.as_mut().expect("alive");
        let mut out = Outbox::default();
        let frame = n.frame.take();
        if let Some(f) = &frame {
            core.advance_clock(f);
        }
        for p in std::mem::take(&mut n.presences) {
            core.on_presence(&p, &mut out);
        }
        if let (Some(away), Some(f)) = (resumed, &frame) {
            core.on_stall(f, away.as_secs_f64(), &mut out);
        }
        if core.wants_liveness() {
            core.on_liveness(|id| Some(alive.contains(&id)));
        }
        if let Some(f) = &frame {
            core.on_sensors(f, &mut out);
        }
        self.flush(id, send_at, out);
        let n = self.nodes.get_mut(&id).expect("node");
        let core = n.core.as_mut().expect("alive");
        let mut out = Outbox::default();
        for c in std::mem::take(&mut n.commands) {
            core.on_command(&c, &mut out);
        }
        n.last_ran_us = now;
        self.flush(id, send_at, out);
    }
}
