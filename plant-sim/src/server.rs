//! The plant-sim process loop: steps the rigid plant on the mission clock, publishes sensor
//! frames, applies each module's latest setpoint through its ESC model, serves world requests,
//! and writes the ground-truth logs.
//!
//! Real-time mode paces ticks against the monotonic clock. Lockstep mode publishes tick k and
//! steps as soon as every live module's setpoint for tick k is held (bounded by a wall-clock
//! guard), which makes a no-fault run reproduce the in-process simulator exactly.

use crate::{World, command_audit::CommandAudit, rigid::RigidPlant, tick_latency::TickLatency};
use anyhow::{Context, Result};
use mrfa_shared::alloc_count::allocations;
use mrfa_shared::{
    channels::{Channel, Inbox},
    events::TimedEvent,
    logs::{self, AppliedRecord, CommandRecord, CsvLog, TruthRecord},
    transport::{Listener, Notifier, Publisher, Subscriber, Transport},
    wire::{
        Frame, Header, Reject,
        agent_to_all::{Event, EventKind},
        agent_to_plant::{Hold, MotorSetpoint},
        coordinator_to_agent::ArrayCommand,
        name_hash,
        plant_to_agent::SensorFrame,
        world::{RequestKind, WorldRequest, WorldResponse},
    },
};
mod config;
mod id_set;
mod world_requests;

pub use config::{ServerConfig, ServerReport};
use id_set::IdSet;
use nalgebra::Vector3;
use std::{
    collections::{BTreeMap, BTreeSet},
    fs::File,
    io::Write,
    sync::atomic::{AtomicBool, Ordering},
    time::{Duration, Instant},
};
use world_requests::{Clock, handle_request};

/// The run folder's CSV logs ([`mrfa_shared::logs`]), with the rows reused every tick.
struct Logs {
    truth: CsvLog<File>,
    applied: CsvLog<File>,
    commands: CsvLog<File>,
    truth_row: TruthRecord,
    command_row: CommandRecord,
}

impl Logs {
    fn create(out: &std::path::Path, ids: &[u16]) -> Result<Self> {
        std::fs::create_dir_all(out).with_context(|| format!("failed to create {}", out.display()))?;
        Ok(Self {
            truth: CsvLog::create(&out.join("truth.csv"), &logs::truth_header(ids))?,
            applied: CsvLog::create(&out.join("applied.csv"), &logs::APPLIED_COLUMNS)?,
            commands: CsvLog::create(&out.join("commands.csv"), &logs::COMMAND_COLUMNS)?,
            truth_row: TruthRecord { motor_output: vec![None; ids.len()], ..Default::default() },
            command_row: CommandRecord::default(),
        })
    }
}

/// The process's ports, opened once.
struct Ports {
    events: Box<dyn Publisher<Event>>,
    sensors: Box<dyn Publisher<SensorFrame>>,
    setpoints: Box<dyn Subscriber<MotorSetpoint>>,
    commands: Box<dyn Subscriber<ArrayCommand>>,
    requests: Box<dyn Subscriber<WorldRequest>>,
    responses: Box<dyn Publisher<WorldResponse>>,
    wake_agents: Box<dyn Notifier>,
    wake_monitor: Box<dyn Notifier>,
    inbox: Box<dyn Listener>,
}

impl Ports {
    fn open(transport: &impl Transport) -> Result<Self> {
        Ok(Self {
            events: transport.publisher(Channel::Events)?,
            sensors: transport.publisher(Channel::Sensors)?,
            setpoints: transport.subscriber(Channel::Motor)?,
            commands: transport.subscriber(Channel::Command)?,
            requests: transport.subscriber(Channel::WorldRequest)?,
            responses: transport.publisher(Channel::WorldResponse)?,
            wake_agents: transport.notifier(Inbox::Sensors)?,
            wake_monitor: transport.notifier(Inbox::Monitor)?,
            inbox: transport.listener(Inbox::Plant)?,
        })
    }
}

/// What the wait for one tick's setpoints has seen (reused every tick: no allocation).
#[derive(Default)]
struct TickWait {
    docked: Vec<u16>,
    /// Lockstep: agents that acknowledged frame k, and the members named by commands of k.
    acked: IdSet,
    commanded: IdSet,
    /// Modules whose setpoint computed from frame k (or newer) is held.
    held: IdSet,
}

/// The plant process: the rigid plant, its ports, logs and measurements.
struct Server<'a> {
    cfg: &'a ServerConfig,
    hash: u32,
    plant: RigidPlant,
    ports: Ports,
    logs: Logs,
    report: ServerReport,
    latency: TickLatency,
    clock: Clock,
    /// Modules present at start (the columns of truth.csv).
    ids: Vec<u16>,
    schedule: Vec<TimedEvent>,
    next_event: usize,
    seq: u64,
    /// Modules not waited for (lockstep) or not expected to answer (real time): stopped, killed
    /// or just docked by the launcher; in lockstep also silent since a guard miss. Until a
    /// setpoint of theirs arrives.
    dead: BTreeSet<u16>,
    /// Real time: when each module's last setpoint arrived (wall clock).
    last_heard: BTreeMap<u16, Instant>,
    k: u64,
    /// The last setpoint taken (module, hold code, tick): named when a lockstep tick is slow.
    last_taken: Option<(u16, u8, u64)>,
    dt: f64,
    /// The ESC timeout in ticks: older setpoints are refused.
    esc_timeout_ticks: u64,
    substeps: usize,
    frame: SensorFrame,
    wait: TickWait,
    /// The truth after the last step (its vectors reused tick after tick).
    truth: crate::Truth,
    audit: CommandAudit,
}

/// A lockstep tick slower than this is logged with what came last.
const SLOW_TICK: Duration = Duration::from_millis(100);

/// Longest wait at stop for commands that applied setpoints name and that have not arrived.
const SETTLE: Duration = Duration::from_millis(500);

/// Runs plant-sim until the mission ends, a STOP request, or `shutdown`.
pub fn run(cfg: &ServerConfig, transport: &impl Transport, shutdown: &AtomicBool) -> Result<ServerReport> {
    let mut s = Server::open(cfg, transport)?;
    println!("ready");
    std::io::stdout().flush().ok();
    let total_ticks = if cfg.duration_s.is_finite() { (cfg.duration_s / s.dt).round() as u64 } else { u64::MAX };
    while !shutdown.load(Ordering::Relaxed) && s.k < total_ticks {
        s.serve_requests()?;
        if s.clock.stop {
            break;
        }
        if !s.clock.started || s.clock.paused {
            s.ports.inbox.wait(Duration::from_millis(20))?;
            continue;
        }
        if s.announce_due_event()? {
            continue; // paused until the launcher has executed it
        }
        s.pace();
        let allocs_before = allocations();
        let deadline = s.publish_frame()?;
        s.await_setpoints(deadline)?;
        s.step()?;
        if s.k > mrfa_shared::cpu_window::WARMUP_TICKS {
            s.report.allocations.add(allocs_before);
            s.report.cpu.tick();
        }
    }
    s.report.transport_drops = transport.drops();
    s.finish()
}

impl<'a> Server<'a> {
    fn open(cfg: &'a ServerConfig, transport: &impl Transport) -> Result<Self> {
        let sc = &cfg.scenario;
        let mut plant =
            RigidPlant::new(&cfg.array.modules, &cfg.array.params, sc.environment.clone(), cfg.seed, sc.initial.z_m, sc.initial.on_ground);
        plant.set_euler(Vector3::new(sc.initial.roll_deg.to_radians(), sc.initial.pitch_deg.to_radians(), sc.initial.yaw_deg.to_radians()));
        let ids: Vec<u16> = plant.modules().iter().map(|m| m.id).collect();
        let schedule = if cfg.scheduled_events { sc.schedule(cfg.seed, &ids) } else { Vec::new() };
        let logs = Logs::create(&cfg.out, &ids)?;
        let dt = sc.control_dt_s();
        let substeps = (dt / sc.environment.physics_dt_s).round().max(1.0) as usize;
        let expected_ticks = if cfg.duration_s.is_finite() { (cfg.duration_s / dt).round() as usize } else { 0 };
        Ok(Self {
            hash: name_hash(&cfg.instance),
            ports: Ports::open(transport)?,
            logs,
            report: ServerReport::default(),
            // A tick still unanswered a second of wall time after it was published is given up.
            latency: TickLatency::new((1.0 / dt).ceil() as usize, expected_ticks),
            clock: Clock { started: !cfg.wait_start, paused: false, stop: false, wall0: Instant::now() },
            ids,
            schedule,
            next_event: 0,
            seq: 0,
            dead: BTreeSet::new(),
            last_heard: BTreeMap::new(),
            last_taken: None,
            k: 0,
            dt,
            esc_timeout_ticks: (sc.environment.esc_timeout_s / dt).round() as u64,
            substeps,
            frame: SensorFrame::default(),
            wait: TickWait::default(),
            truth: plant.truth(),
            audit: CommandAudit::default(),
            plant,
            cfg,
        })
    }

    fn t_k(&self) -> f64 {
        self.k as f64 * self.dt
    }

    /// Answers every pending world request.
    fn serve_requests(&mut self) -> Result<()> {
        while let Some(req) = self.ports.requests.try_recv()? {
            if let Err(r) = req.check(self.hash) {
                self.report.rejects.count(r);
                continue;
            }
            let (ok, msg) = handle_request(&req, &mut self.plant, &mut self.clock, self.k, self.dt);
            let kind = RequestKind::try_from(req.kind);
            if ok && matches!(kind, Ok(RequestKind::Resume | RequestKind::Attach)) && req.id != 0 {
                self.dead.insert(req.id); // the launcher froze, killed or just docked it
            }
            self.seq += 1;
            let answer = WorldResponse::new(Header::new(self.hash, 0, self.seq), req.request_id, ok.into(), &msg).at(self.t_k());
            self.ports.responses.publish(&answer)?;
            self.ports.wake_monitor.notify()?;
        }
        Ok(())
    }

    /// A scheduled scenario event is due: pause and announce it (EVENT_DUE) for the launcher.
    fn announce_due_event(&mut self) -> Result<bool> {
        let t_k = self.t_k();
        let Some(ev) = self.schedule.get(self.next_event).filter(|ev| ev.t_s <= t_k + 1e-9) else { return Ok(false) };
        self.clock.paused = true;
        self.seq += 1;
        let text = format!("event {} due at t = {t_k:.3} s: {} {}", self.next_event, ev.action.kind(), ev.action.id());
        let e = Event::new(
            Header::new(self.hash, 0, self.seq),
            t_k,
            EventKind::EventDue,
            ev.action.id(),
            0,
            self.k,
            self.next_event as f64,
            &text,
        );
        self.ports.events.publish(&e)?;
        self.ports.wake_monitor.notify()?;
        self.next_event += 1;
        Ok(true)
    }

    /// Real time: never burst to catch up. A tick that starts more than one period late
    /// re-anchors the schedule (the lost wall time is dropped and counted as an overrun), so
    /// mission time never runs ahead of what the agents can follow.
    fn pace(&mut self) {
        if self.cfg.lockstep {
            return;
        }
        let due = self.clock.wall0 + Duration::from_secs_f64(self.k as f64 * self.dt);
        if let Some(late) = Instant::now().checked_duration_since(due)
            && late > Duration::from_secs_f64(self.dt)
        {
            self.clock.wall0 += late;
            self.report.overruns += 1;
        }
    }

    /// Publishes the sensor frame of tick k, wakes the agents, and starts timing the tick;
    /// returns the tick's deadline.
    fn publish_frame(&mut self) -> Result<Instant> {
        self.seq += 1;
        let (header, t_k) = (Header::new(self.hash, 0, self.seq), self.t_k());
        crate::sensing::fill_frame(&mut self.plant, &mut self.frame, header, self.k, t_k, self.cfg.lockstep);
        self.ports.sensors.publish(&self.frame)?;
        self.ports.wake_agents.notify()?;
        let published = Instant::now();
        let deadline = self.deadline(published);
        let w = &mut self.wait;
        w.docked.clear();
        w.docked.extend(self.plant.module_ids());
        w.acked.clear();
        w.commanded.clear();
        w.held.clear();
        // Expected to answer: docked, not announced stopped/killed/just docked, and (real
        // time) heard from within the ESC timeout — past it the plant no longer acts on a
        // module's setpoints either. A module that falls silent costs the ticks published
        // until then (misses), not every tick after.
        let silent_after = Duration::from_secs_f64(self.cfg.scenario.environment.esc_timeout_s);
        let (dead, last_heard, lockstep) = (&self.dead, &mut self.last_heard, self.cfg.lockstep);
        let expected = w.docked.iter().copied().filter(|id| {
            let heard = *last_heard.entry(*id).or_insert(published);
            !dead.contains(id) && (lockstep || published.duration_since(heard) <= silent_after)
        });
        self.latency.publish(self.k, published, deadline, expected);
        Ok(deadline)
    }

    fn deadline(&self, published: Instant) -> Instant {
        if self.cfg.lockstep {
            published + self.cfg.lockstep_guard
        } else {
            self.clock.wall0 + Duration::from_secs_f64((self.k + 1) as f64 * self.dt)
        }
    }

    /// Applies setpoints and logs commands until tick k is answered (lockstep) or its
    /// deadline passes (real time).
    fn await_setpoints(&mut self, deadline: Instant) -> Result<()> {
        let entered = Instant::now();
        let mut wakes = 0u32;
        loop {
            self.take_setpoints()?;
            self.log_commands()?;
            self.serve_requests()?;
            let w = &self.wait;
            let dead = &self.dead;
            let answered = if self.cfg.lockstep {
                // Every live agent has seen frame k (a leader acknowledges after its command),
                // and every member named by a command of k has applied it.
                w.docked.iter().all(|id| w.acked.contains(id) || dead.contains(id))
                    && w.commanded.iter().all(|id| w.held.contains(id) || dead.contains(id) || !w.docked.contains(id))
            } else {
                false // real time: the tick lasts its period whatever arrives
            };
            if answered {
                let waited = entered.elapsed();
                if waited > SLOW_TICK {
                    eprintln!(
                        "plant-sim: lockstep tick {} took {:.1} ms ({wakes} wake-ups); last setpoint from {:?}",
                        self.k,
                        waited.as_secs_f64() * 1e3,
                        self.last_taken
                    );
                }
                return Ok(());
            }
            let now = Instant::now();
            if now >= deadline {
                if self.cfg.lockstep {
                    // Whoever stayed silent is not waited for again (until a setpoint of
                    // theirs arrives): a dead or hung agent costs one guard, not one per tick.
                    let w = &self.wait;
                    let missing = |set: &IdSet, of: &[u16]| -> Vec<u16> {
                        of.iter().copied().filter(|id| !set.contains(id) && !dead.contains(id)).collect()
                    };
                    let commanded: Vec<u16> = w.commanded.iter().copied().filter(|id| w.docked.contains(id)).collect();
                    let (no_ack, no_setpoint) = (missing(&w.acked, &w.docked), missing(&w.held, &commanded));
                    eprintln!(
                        "plant-sim: lockstep guard at tick {}: no ack from {no_ack:?}, no setpoint from {no_setpoint:?} (commanded {commanded:?})",
                        self.k
                    );
                    // Only the silent ones: marking every module without a held setpoint (all of
                    // them, once the leader is gone and the rest only acknowledge) let the clock
                    // run ahead of live agents, which then lagged and never elected (the
                    // leader-host cut, tests/multihost.rs).
                    self.dead.extend(no_ack.into_iter().chain(no_setpoint));
                }
                return Ok(());
            }
            self.ports.inbox.wait(deadline - now)?;
            wakes += 1;
        }
    }

    /// Drains the setpoints: validates, applies and logs them, and times the ticks they answer.
    fn take_setpoints(&mut self) -> Result<()> {
        let (k, t_k) = (self.k, self.t_k());
        while let Some(sp) = self.ports.setpoints.try_recv()? {
            if let Err(r) = sp.check(self.hash) {
                self.report.rejects.count(r);
                continue;
            }
            let now = Instant::now();
            self.last_taken = Some((sp.id, sp.hold, sp.tick));
            self.latency.answer(sp.id, sp.tick, now);
            if let Some(heard) = self.last_heard.get_mut(&sp.id) {
                *heard = now;
            }
            self.dead.remove(&sp.id);
            if sp.tick >= k {
                self.wait.acked.insert(sp.id);
            }
            if sp.hold == Hold::Ack as u8 {
                continue;
            }
            if crate::sensing::too_old(k, sp.tick, self.esc_timeout_ticks) {
                // Computed before the ESC watchdog would have let it act ([`crate::sensing::too_old`]).
                self.report.stale_setpoints_refused += 1;
                continue;
            }
            if !self.plant.set_motor(sp.id, t_k, sp.u) {
                self.report.rejects.count(Reject::UnknownModule);
                continue;
            }
            self.report.setpoints_applied += 1;
            self.audit.applied((sp.epoch, sp.leader_id, sp.command_tick));
            self.logs.applied.write(&AppliedRecord::of(&sp, k, t_k))?;
            if sp.tick >= k {
                self.wait.held.insert(sp.id);
            }
        }
        Ok(())
    }

    /// Logs every command (commands.csv, for the invariant checks) and, in lockstep, notes the
    /// members named by this tick's commands.
    fn log_commands(&mut self) -> Result<()> {
        while let Some(c) = self.ports.commands.try_recv()? {
            if c.check(self.hash).is_err() {
                continue;
            }
            if c.tick == self.k {
                self.wait.commanded.extend(c.members().iter().copied());
            }
            self.audit.logged((c.epoch, c.leader_id, c.tick));
            let row = &mut self.logs.command_row;
            (row.tick, row.epoch, row.leader, row.version) = (c.tick, c.epoch, c.leader_id, c.membership_version);
            row.members.clear();
            row.members.extend_from_slice(c.members());
            self.logs.commands.write(row)?;
        }
        Ok(())
    }

    /// Steps the physics over one control period and logs the truth.
    fn step(&mut self) -> Result<()> {
        let physics_dt = self.dt / self.substeps as f64;
        for _ in 0..self.substeps {
            self.plant.step(physics_dt);
        }
        self.k += 1;
        self.plant.truth_into(&mut self.truth);
        let t = &self.truth;
        let q = t.world_from_body.quaternion();
        let row = &mut self.logs.truth_row;
        row.tick = self.k;
        row.t_s = logs::round_us(t.t_s);
        (row.x_m, row.y_m, row.z_m) = (t.com_pos_m.x, t.com_pos_m.y, t.com_pos_m.z);
        (row.qw, row.qx, row.qy, row.qz) = (q.w, q.i, q.j, q.k);
        (row.p_rad_s, row.q_rad_s, row.r_rad_s) = (t.body_rate_rad_s.x, t.body_rate_rad_s.y, t.body_rate_rad_s.z);
        (row.com_lx_m, row.com_ly_m) = (t.com_in_lattice_m.x, t.com_in_lattice_m.y);
        row.grounded = t.grounded;
        // Motor outputs of the modules docked at start (attached ones are not columns here).
        for (w, id) in row.motor_output.iter_mut().zip(&self.ids) {
            *w = self.plant.motor_output_of(*id);
        }
        self.logs.truth.write(row)?;
        if self.report.crash.is_none()
            && let Some((tc, why)) = &t.crash
        {
            self.report.crash = Some(format!("t = {tc:.3} s: {why}"));
        }
        Ok(())
    }

    /// Logs the commands still in flight that applied setpoints name (over Zenoh a setpoint can
    /// overtake its command), for at most [`SETTLE`]; what never comes is left for the checker.
    fn settle_commands(&mut self) -> Result<()> {
        let t0 = Instant::now();
        self.log_commands()?;
        self.report.commands_in_flight_at_stop = self.audit.awaited() as u64;
        while self.audit.awaited() > 0 && t0.elapsed() < SETTLE {
            std::thread::sleep(Duration::from_millis(1));
            self.log_commands()?;
        }
        self.report.commands_missing_at_stop = self.audit.awaited() as u64;
        Ok(())
    }

    /// Writes plant.json and latency_us.txt.
    fn finish(mut self) -> Result<ServerReport> {
        self.settle_commands()?;
        let mut report = std::mem::take(&mut self.report);
        report.ticks = self.k;
        report.sim_time_s = self.t_k();
        report.wall_time_s = self.clock.wall0.elapsed().as_secs_f64();
        report.latency = self.latency.finish();
        for w in [&mut self.logs.truth, &mut self.logs.applied, &mut self.logs.commands] {
            w.flush()?;
        }
        let out = &self.cfg.out;
        std::fs::write(out.join("plant.json"), serde_json::to_string_pretty(&report)?)?;
        std::fs::write(out.join("latency_us.txt"), report.latency.latencies_text())?;
        Ok(report)
    }
}
