//! The plant-sim process loop: steps the rigid plant on the mission clock, publishes sensor
//! frames, applies each module's latest setpoint through its ESC model, serves world requests,
//! and writes the ground-truth logs.
//!
//! Real-time mode paces ticks against the monotonic clock. Lockstep mode publishes tick k and
//! steps as soon as every live module's setpoint for tick k is held (bounded by a wall-clock
//! guard), which makes a no-fault run reproduce the in-process simulator exactly.

use crate::{
    World,
    rigid::{MotorFault, RigidPlant},
};
use anyhow::{Context, Result};
use mrfa_shared::{
    Cell, Hand, ModuleSpec,
    array::ArrayConfig,
    channels::{Channel, Inbox},
    scenario::Scenario,
    transport::Transport,
    wire::{
        Frame, Header, MAX_MODULES, Reject, RejectCounts,
        agent_to_all::{Event, event_kind},
        agent_to_plant::{MotorSetpoint, hold},
        coordinator_to_agent::ArrayCommand,
        name_hash,
        plant_to_agent::{ModuleReading, SensorFrame, frame_flags},
        world::{WorldRequest, WorldResponse, kind},
    },
};
use nalgebra::Vector3;
use serde::Serialize;
use std::{
    collections::BTreeSet,
    fs::File,
    io::{BufWriter, Write},
    path::PathBuf,
    sync::atomic::{AtomicBool, Ordering},
    time::{Duration, Instant},
};

/// How plant-sim runs.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// Array (the bodies at start).
    pub array: ArrayConfig,
    /// Scenario (environment, rates, duration, initial state).
    pub scenario: Scenario,
    /// Array instance name (channel namespace).
    pub instance: String,
    /// Lockstep instead of real time.
    pub lockstep: bool,
    /// Wait for a START request before tick 0.
    pub wait_start: bool,
    /// Run folder for the logs.
    pub out: PathBuf,
    /// Seed of gusts and sensor noise.
    pub seed: u64,
    /// Lockstep: longest wall time to wait for the setpoints of one tick.
    pub lockstep_guard: Duration,
    /// Mission duration [s] (infinite: until STOP).
    pub duration_s: f64,
    /// Pause before each scheduled scenario event and announce it (EVENT_DUE) for the
    /// launcher, which executes it and resumes the clock.
    pub scheduled_events: bool,
}

/// What a run measured (written as plant.json).
#[derive(Debug, Clone, Default, Serialize)]
pub struct ServerReport {
    /// Ticks stepped.
    pub ticks: u64,
    /// Mission time reached [s].
    pub sim_time_s: f64,
    /// Wall time from tick 0 [s].
    pub wall_time_s: f64,
    /// Per tick: sensors published → every expected setpoint held [µs] (ticks where all arrived).
    #[serde(skip)]
    pub latencies_us: Vec<f64>,
    /// Median latency [µs].
    pub latency_p50_us: f64,
    /// 99th percentile [µs].
    pub latency_p99_us: f64,
    /// Largest [µs].
    pub latency_max_us: f64,
    /// Ticks whose setpoints were not all held by the deadline (real time) or guard (lockstep).
    pub deadline_misses: u64,
    /// Real time: ticks that started more than one period late (the schedule was re-anchored).
    pub overruns: u64,
    /// Setpoints applied.
    pub setpoints_applied: u64,
    /// Frames dropped.
    pub rejects: RejectCounts,
    /// First crash: "t = … s: why".
    pub crash: Option<String>,
}

/// Percentile of sorted values.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

struct Logs {
    truth: BufWriter<File>,
    applied: BufWriter<File>,
    commands: BufWriter<File>,
}

impl Logs {
    fn create(out: &std::path::Path, ids: &[u16]) -> Result<Self> {
        std::fs::create_dir_all(out).with_context(|| format!("failed to create {}", out.display()))?;
        let open = |f: &str| -> Result<BufWriter<File>> {
            let p = out.join(f);
            Ok(BufWriter::new(File::create(&p).with_context(|| format!("failed to create {}", p.display()))?))
        };
        let mut truth = open("truth.csv")?;
        write!(truth, "tick,t_s,x_m,y_m,z_m,qw,qx,qy,qz,p_rad_s,q_rad_s,r_rad_s,com_lx_m,com_ly_m,grounded")?;
        for id in ids {
            write!(truth, ",w_{id}")?;
        }
        writeln!(truth)?;
        let mut applied = open("applied.csv")?;
        writeln!(applied, "t_s,tick,id,u,epoch,leader,setpoint_tick,command_tick,hold")?;
        let mut commands = open("commands.csv")?;
        writeln!(commands, "tick,epoch,leader,membership_version,members")?;
        Ok(Self { truth, applied, commands })
    }
}

/// Runs plant-sim until the mission ends, a STOP request, or `shutdown`.
pub fn run(cfg: &ServerConfig, transport: &impl Transport, shutdown: &AtomicBool) -> Result<ServerReport> {
    let sc = &cfg.scenario;
    let hash = name_hash(&cfg.instance);
    let mut plant =
        RigidPlant::new(&cfg.array.modules, &cfg.array.params, sc.environment.clone(), cfg.seed, sc.initial.z_m, sc.initial.on_ground);
    plant.set_euler(Vector3::new(sc.initial.roll_deg.to_radians(), sc.initial.pitch_deg.to_radians(), sc.initial.yaw_deg.to_radians()));
    let ids: Vec<u16> = plant.modules().iter().map(|m| m.id).collect();
    let schedule = if cfg.scheduled_events { sc.schedule(cfg.seed, &ids) } else { Vec::new() };
    let mut next_event = 0usize;
    let mut logs = Logs::create(&cfg.out, &ids)?;
    let mut events_pub = transport.publisher::<Event>(Channel::Events)?;
    let mut sensors = transport.publisher::<SensorFrame>(Channel::Sensors)?;
    let mut setpoints = transport.subscriber::<MotorSetpoint>(Channel::Motor)?;
    let mut commands = transport.subscriber::<ArrayCommand>(Channel::Command)?;
    let mut requests = transport.subscriber::<WorldRequest>(Channel::WorldRequest)?;
    let mut responses = transport.publisher::<WorldResponse>(Channel::WorldResponse)?;
    let mut wake_agents = transport.notifier(Inbox::Sensors)?;
    let mut wake_monitor = transport.notifier(Inbox::Monitor)?;
    let mut inbox = transport.listener(Inbox::Plant)?;
    println!("ready");
    std::io::stdout().flush().ok();

    let dt = sc.control_dt_s();
    let substeps = (dt / sc.environment.physics_dt_s).round().max(1.0) as usize;
    let physics_dt = dt / substeps as f64;
    let total_ticks = if cfg.duration_s.is_finite() { (cfg.duration_s / dt).round() as u64 } else { u64::MAX };
    let mut report = ServerReport::default();
    let (mut started, mut paused, mut stop) = (!cfg.wait_start, false, false);
    let mut seq = 0u64;
    // Modules not waited for in lockstep (silent since a guard miss, stopped or killed by
    // the launcher, or docked without a setpoint yet) until a setpoint of theirs arrives.
    let mut dead: BTreeSet<u16> = BTreeSet::new();
    let mut wall0 = Instant::now();
    let mut k = 0u64;
    let mut frame = SensorFrame::default();

    macro_rules! serve_requests {
        () => {
            while let Some(req) = requests.try_recv()? {
                if let Err(r) = req.check(hash) {
                    report.rejects.count(r);
                    continue;
                }
                let (ok, msg) = handle_request(&req, &mut plant, &mut started, &mut paused, &mut stop, &mut wall0, k, dt);
                if ok && (req.kind == kind::RESUME || req.kind == kind::ATTACH) && req.id != 0 {
                    dead.insert(req.id); // the launcher froze, killed or just docked it
                }
                seq += 1;
                responses.publish(&WorldResponse::new(Header::new(hash, 0, seq), req.request_id, ok, &msg))?;
                wake_monitor.notify()?;
            }
        };
    }

    while !shutdown.load(Ordering::Relaxed) && k < total_ticks {
        serve_requests!();
        if stop {
            break;
        }
        if !started || paused {
            inbox.wait(Duration::from_millis(20))?;
            continue;
        }
        let t_k = k as f64 * dt;
        if next_event < schedule.len() && schedule[next_event].t_s <= t_k + 1e-9 {
            let ev = &schedule[next_event];
            paused = true;
            seq += 1;
            let text = format!("event {next_event} due at t = {t_k:.3} s: {} {}", ev.action.kind(), ev.action.id());
            events_pub.publish(&Event::new(
                Header::new(hash, 0, seq),
                t_k,
                event_kind::EVENT_DUE,
                ev.action.id(),
                0,
                k,
                next_event as f64,
                &text,
            ))?;
            wake_monitor.notify()?;
            next_event += 1;
            continue;
        }
        if !cfg.lockstep {
            // Never burst to catch up: a tick that starts more than one period late re-anchors
            // the schedule (the lost wall time is dropped, and counted as a deadline miss), so
            // mission time never runs ahead of what the agents can follow.
            let due = wall0 + Duration::from_secs_f64(k as f64 * dt);
            if let Some(late) = Instant::now().checked_duration_since(due)
                && late > Duration::from_secs_f64(dt)
            {
                wall0 += late;
                report.overruns += 1;
            }
        }
        let count = plant.module_count().min(MAX_MODULES);
        for i in 0..count {
            let s = plant.sense_module(i);
            frame.modules[i] = ModuleReading {
                id: s.id,
                esc_failsafe: s.esc_failsafe as u8,
                _pad: [0; 5],
                z_m: s.z_m,
                vz_m_s: s.vz_m_s,
                euler_rad: s.euler_rad,
                body_rate_rad_s: s.body_rate_rad_s,
                esc_output: s.esc_output,
            };
        }
        seq += 1;
        frame.header = Header::new(hash, 0, seq);
        frame.tick = k;
        frame.t_s = t_k;
        frame.count = count as u32;
        frame.flags = if cfg.lockstep { frame_flags::LOCKSTEP } else { 0 };
        sensors.publish(&frame)?;
        wake_agents.notify()?;
        let published = Instant::now();
        let docked: Vec<u16> = plant.modules().iter().map(|m| m.id).collect();
        let mut held: BTreeSet<u16> = BTreeSet::new();
        // Lockstep: agents that acknowledged frame k, and the members named by commands of k.
        let mut acked: BTreeSet<u16> = BTreeSet::new();
        let mut commanded: BTreeSet<u16> = BTreeSet::new();
        let mut complete = false;
        let deadline = if cfg.lockstep { published + cfg.lockstep_guard } else { wall0 + Duration::from_secs_f64((k + 1) as f64 * dt) };
        loop {
            while let Some(sp) = setpoints.try_recv()? {
                if let Err(r) = sp.check(hash) {
                    report.rejects.count(r);
                    continue;
                }
                if sp.tick >= k {
                    acked.insert(sp.id);
                }
                if sp.hold == hold::ACK {
                    dead.remove(&sp.id);
                    continue;
                }
                if !plant.set_motor(sp.id, t_k, sp.u) {
                    report.rejects.count(Reject::UnknownModule);
                    continue;
                }
                report.setpoints_applied += 1;
                writeln!(
                    logs.applied,
                    "{t_k:.6},{k},{},{:.12},{},{},{},{},{}",
                    sp.id, sp.u, sp.epoch, sp.leader_id, sp.tick, sp.command_tick, sp.hold
                )?;
                dead.remove(&sp.id);
                if sp.tick >= k {
                    held.insert(sp.id);
                }
            }
            while let Some(c) = commands.try_recv()? {
                if c.check(hash).is_ok() {
                    if c.tick == k {
                        commanded.extend(c.members().iter().copied());
                    }
                    let members: Vec<String> = c.members().iter().map(|m| m.to_string()).collect();
                    writeln!(logs.commands, "{},{},{},{},{}", c.tick, c.epoch, c.leader_id, c.membership_version, members.join(";"))?;
                }
            }
            serve_requests!();
            let answered = if cfg.lockstep {
                // Every live agent has seen frame k (a leader acknowledges after its command),
                // and every member named by a command of k has applied it.
                docked.iter().all(|id| acked.contains(id) || dead.contains(id))
                    && commanded.iter().all(|id| held.contains(id) || dead.contains(id) || !docked.contains(id))
            } else {
                docked.iter().all(|id| held.contains(id) || dead.contains(id))
            };
            if !complete && answered {
                complete = true;
                report.latencies_us.push(published.elapsed().as_secs_f64() * 1e6);
                if cfg.lockstep {
                    break;
                }
            }
            let now = Instant::now();
            if now >= deadline {
                if !complete {
                    report.deadline_misses += 1;
                    // Whoever stayed silent is not waited for again (until a setpoint of
                    // theirs arrives): a dead or hung agent costs one guard, not one per tick.
                    dead.extend(docked.iter().copied().filter(|id| !held.contains(id)));
                }
                break;
            }
            inbox.wait(deadline - now)?;
        }
        for _ in 0..substeps {
            plant.step(physics_dt);
        }
        k += 1;
        let t = plant.truth();
        let q = t.world_from_body.quaternion();
        write!(
            logs.truth,
            "{k},{:.6},{:.12},{:.12},{:.12},{:.12},{:.12},{:.12},{:.12},{:.12},{:.12},{:.12},{:.6},{:.6},{}",
            t.t_s,
            t.com_pos_m.x,
            t.com_pos_m.y,
            t.com_pos_m.z,
            q.w,
            q.i,
            q.j,
            q.k,
            t.body_rate_rad_s.x,
            t.body_rate_rad_s.y,
            t.body_rate_rad_s.z,
            t.com_in_lattice_m.x,
            t.com_in_lattice_m.y,
            t.grounded as u8
        )?;
        // Motor outputs of the modules docked at start (attached ones are not columns here).
        let now_ids: Vec<u16> = plant.modules().iter().map(|m| m.id).collect();
        for id in &ids {
            match now_ids.iter().position(|m| m == id) {
                Some(i) => write!(logs.truth, ",{:.9}", t.motor_output[i])?,
                None => write!(logs.truth, ",")?,
            }
        }
        writeln!(logs.truth)?;
        if report.crash.is_none()
            && let Some((tc, why)) = &t.crash
        {
            report.crash = Some(format!("t = {tc:.3} s: {why}"));
        }
    }
    report.ticks = k;
    report.sim_time_s = k as f64 * dt;
    report.wall_time_s = wall0.elapsed().as_secs_f64();
    let mut sorted = report.latencies_us.clone();
    sorted.sort_by(f64::total_cmp);
    report.latency_p50_us = percentile(&sorted, 0.5);
    report.latency_p99_us = percentile(&sorted, 0.99);
    report.latency_max_us = sorted.last().copied().unwrap_or(0.0);
    for w in [&mut logs.truth, &mut logs.applied, &mut logs.commands] {
        w.flush()?;
    }
    std::fs::write(cfg.out.join("plant.json"), serde_json::to_string_pretty(&report)?)?;
    let lat: Vec<String> = report.latencies_us.iter().map(|l| format!("{l:.1}")).collect();
    std::fs::write(cfg.out.join("latency_us.txt"), lat.join("\n"))?;
    Ok(report)
}

#[allow(clippy::too_many_arguments)]
fn handle_request(
    req: &WorldRequest,
    plant: &mut RigidPlant,
    started: &mut bool,
    paused: &mut bool,
    stop: &mut bool,
    wall0: &mut Instant,
    k: u64,
    dt: f64,
) -> (bool, String) {
    match req.kind {
        kind::START => {
            if !*started {
                *started = true;
                *wall0 = Instant::now();
            }
            (true, "started".into())
        }
        kind::PAUSE => {
            *paused = true;
            (true, format!("paused at tick {k}"))
        }
        kind::RESUME => {
            *paused = false;
            // Real-time pacing resumes from now, not from the original start.
            *wall0 = Instant::now() - Duration::from_secs_f64(k as f64 * dt);
            (true, "resumed".into())
        }
        kind::STOP => {
            *stop = true;
            (true, "stopping".into())
        }
        kind::FAULT => {
            if req.fault == 2 {
                if !(0.0..=1.0).contains(&req.value) {
                    return (false, format!("stuck value {} must be in [0, 1]", req.value));
                }
                return match plant.stick(req.id, req.value) {
                    Ok(()) => (true, format!("module {}: motor stuck at {}", req.id, req.value)),
                    Err(e) => (false, e.to_string()),
                };
            }
            let fault = match req.fault {
                0 => MotorFault::None,
                1 => MotorFault::Off,
                3 if req.value > 0.0 && req.value <= 1.0 => MotorFault::Degraded(req.value),
                3 => return (false, format!("degradation factor {} must be in (0, 1]", req.value)),
                other => return (false, format!("unknown fault code {other}")),
            };
            match plant.set_fault(req.id, fault) {
                Ok(()) => (true, format!("module {}: {fault:?}", req.id)),
                Err(e) => (false, e.to_string()),
            }
        }
        kind::GUST => {
            plant.push(Vector3::new(req.value, 0.0, 0.0), plant.time_s() + 0.1);
            (true, format!("gust of {} N along x for 0.1 s", req.value))
        }
        kind::ATTACH => {
            let hand = if req.kappa == 2 { Hand::Cw } else { Hand::Ccw };
            let spec = ModuleSpec { id: req.id, cell: Cell::new(req.cell_q, req.cell_r), hand };
            match plant.attach(spec) {
                Ok(()) => (true, format!("module {} docked at ({}, {}) {hand}", req.id, req.cell_q, req.cell_r)),
                Err(e) => (false, format!("attach refused: {e}")),
            }
        }
        kind::DETACH => match plant.detach(req.id) {
            Ok(()) => (true, format!("module {} released", req.id)),
            Err(e) => (false, format!("detach refused: {e}")),
        },
        other => (false, format!("unknown request kind {other}")),
    }
}
