//! `mrfa fly` / `mrfa up`: start plant-sim and one module-agent per module as separate OS
//! processes on one iceoryx2 namespace (or one Zenoh hub), wait for readiness and an elected
//! leader, fly, and stop everything cleanly — no process and no shared-memory file left behind.

use crate::{
    event_log::write_events,
    files,
    mesh::{FlightTransport, Slot},
    process::{ProcessInfo, launch_of, role_command, signal, spawn, stop_all},
    supervisor::{ActionRecord, Ports, Supervisor, SupervisorSetup},
};
use anyhow::{Context, Result, anyhow, bail};
use mrfa_shared::{
    array::ArrayConfig,
    channels::{Channel, Inbox, node_name},
    events::TimedEvent,
    scenario::Scenario,
    transport::{
        Notifier, Publisher, Subscriber, Transport,
        any::{AnyTransport, TransportArgs, TransportKind},
        ground::GroundRelay,
        iceoryx,
    },
    wire::{
        agent_to_all::{Event, EventKind},
        name_hash,
        world::{RequestKind, WorldRequest, WorldResponse},
    },
};
use std::{
    path::{Path, PathBuf},
    process::Command,
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
        mpsc,
    },
    time::{Duration, Instant},
};

/// How to fly.
#[derive(Debug, Clone)]
pub struct FlyOptions {
    /// Scenario (path or shipped name).
    pub scenario: String,
    /// Array (default: the scenario's).
    pub array: Option<String>,
    /// Instance name = channel namespace (default: the array's name).
    pub instance: Option<String>,
    /// Lockstep mode.
    pub lockstep: bool,
    /// Run folder (default: runs/{instance}-{scenario}).
    pub out: Option<PathBuf>,
    /// Seed (default: the scenario's).
    pub seed: Option<u64>,
    /// Duration (None: the scenario's; infinite: until stopped).
    pub duration_s: Option<f64>,
    /// Progress line on stderr.
    pub progress: bool,
    /// Transport (Zenoh without a config or endpoint: a peer mesh on loopback).
    pub transport: TransportArgs,
    /// Where the plant and the agents run (multi-host layouts): [`crate::hosts`].
    pub hosts: Option<PathBuf>,
    /// Real-time scheduling of plant-sim and the agents (`--realtime auto|on|off`).
    pub realtime: mrfa_shared::realtime::RealtimeMode,
    /// Tap the public channels into flight.mcap (`mrfa record`); off for `mrfa up` (hours of
    /// hovering) and the benchmarks (an observer costs CPU the measured processes would have).
    pub record: bool,
    /// Every agent keeps a coordinator journal in logs/ (`mrfa replay`); off for `mrfa up`
    /// (≈ 280 kB a second of leading) and the benchmarks.
    pub journal: bool,
    /// Serve the ground endpoint of a loopback Zenoh mesh (a read-only relay for sessions with
    /// Zenoh's default settings, [`mrfa_shared::transport::ground`]); off for the benchmarks.
    pub ground: bool,
    /// Where the ground endpoint listens (default: a free loopback port).
    pub ground_listen: Option<String>,
    /// Serve the live view (Foxglove WebSocket) on this address (`mrfa view`).
    pub view: Option<String>,
}

/// What `fly` hands to the summary.
pub struct FlightRun {
    /// Run folder.
    pub out: PathBuf,
    /// Transport ("iceoryx2" or "zenoh").
    pub transport: &'static str,
    /// Instance name.
    pub instance: String,
    /// Children that ran.
    pub processes: Vec<ProcessInfo>,
    /// Every event received.
    pub events: Vec<Event>,
    /// Actions executed (scheduled and live).
    pub actions: Vec<ActionRecord>,
    /// Seed of the flight.
    pub seed: u64,
    /// Wall time of the flight [s].
    pub wall_time_s: f64,
    /// Stopped by a signal.
    pub interrupted: bool,
}

/// Writes the resolved array, scenario and gain files into the run folder (the processes get
/// paths, and the run folder records exactly what flew).
fn write_config(out: &Path, opts: &FlyOptions) -> Result<(PathBuf, PathBuf, PathBuf)> {
    let sc = files::load_scenario(&opts.scenario)?;
    let array_arg = opts.array.clone().unwrap_or(sc.array.clone());
    files::load_array(&array_arg)?;
    files::load_gains(&sc.control.gains)?;
    let dir = out.join("config");
    std::fs::create_dir_all(&dir)?;
    let copy = |what: &str, arg: &str, table: &[(&str, &str)]| -> Result<PathBuf> {
        let text = if Path::new(arg).exists() {
            std::fs::read_to_string(arg)?
        } else {
            table.iter().find(|(n, _)| *n == arg).map(|(_, t)| t.to_string()).ok_or_else(|| anyhow!("no {what} {arg}"))?
        };
        let p = dir.join(format!("{what}.toml"));
        std::fs::write(&p, text)?;
        Ok(p)
    };
    Ok((
        copy("array", &array_arg, files::ARRAYS)?,
        copy("scenario", &opts.scenario, files::SCENARIOS)?,
        copy("gains", &sc.control.gains, files::GAINS)?,
    ))
}

/// The transport arguments of an observer of the flight (`mrfa record`, `mrfa view`): the
/// ground endpoint when the mesh has one. An observer on the array's own lowlatency links holds
/// up the peer that forwards to it when it falls behind (writes block; a live view under load
/// saw presences 14 s late, and the forwarding peer's senders block once the socket buffers
/// fill); on the ground side a slow observer loses frames instead.
fn observer_args(mesh: &FlightTransport, ground: Option<&GroundRelay>) -> Vec<std::ffi::OsString> {
    match (mesh, ground) {
        (_, Some(g)) => vec!["--ground".into(), g.endpoint.clone().into()],
        (FlightTransport::Mesh { .. }, None) => {
            let ep = mesh.tool_endpoint().unwrap_or_default();
            vec!["--transport".into(), "zenoh".into(), "--zenoh-connect".into(), ep.into()]
        }
        (FlightTransport::Same(a), None) => a.to_args(),
    }
}

/// The ground endpoint of a loopback Zenoh mesh (`opts.ground`, or an observer to serve): a
/// read-only relay of the public channels for sessions with Zenoh's default settings, written
/// to `ground-endpoint.txt`.
fn open_ground(opts: &FlyOptions, mesh: &FlightTransport, air: &AnyTransport, instance: &str, out: &Path) -> Result<Option<GroundRelay>> {
    let wanted = opts.ground || opts.record || opts.view.is_some();
    let (true, FlightTransport::Mesh { .. }, Some(air)) = (wanted, mesh, air.zenoh_session()) else { return Ok(None) };
    // Held until the ground session has bound the port.
    let up_default = opts.duration_s == Some(f64::INFINITY) && opts.transport.zenoh_listen.is_empty();
    let (listen, _reserved) = match &opts.ground_listen {
        Some(ep) => (ep.clone(), None),
        // `mrfa up` on 7447: its ground beside it, as shared/zenoh/ground/relay.json5 says.
        None if up_default => ("tcp/127.0.0.1:7446".to_string(), None),
        None => {
            let r = mrfa_shared::transport::ports::reserve_loopback_port()?;
            (format!("tcp/127.0.0.1:{}", r.base), Some(r))
        }
    };
    let relay = GroundRelay::open(air, instance, &listen).with_context(|| format!("--ground-listen {listen}"))?;
    std::fs::write(out.join("ground-endpoint.txt"), format!("{listen}\n"))?;
    if opts.progress {
        eprintln!("  ground endpoint (read only, Zenoh's default settings, e.g. examples/python): {listen}");
    }
    Ok(Some(relay))
}

/// A flight being set up: what was loaded and decided before any process starts.
struct Flight<'a> {
    opts: &'a FlyOptions,
    sc: Scenario,
    array: ArrayConfig,
    instance: String,
    iox: bool,
    out: PathBuf,
    hosts: crate::hosts::Hosts,
    mesh: FlightTransport,
    array_file: PathBuf,
    scenario_file: PathBuf,
    gains_file: PathBuf,
    seed: u64,
    schedule: Vec<TimedEvent>,
}

/// The launcher's own ports for live requests (`mrfa kill | fault | attach | detach`).
struct LivePorts {
    requests: Box<dyn Subscriber<WorldRequest>>,
    replies: Box<dyn Publisher<WorldResponse>>,
    wake_monitors: Box<dyn Notifier>,
}

/// Flies: returns when the mission ends, or the plant stops, or on SIGINT/SIGTERM.
pub fn fly(opts: &FlyOptions, shutdown: Arc<AtomicBool>) -> Result<FlightRun> {
    let f = prepare(opts)?;
    let transport = f.mesh.args_for(Slot::Launcher, &[]).open(&f.instance, &node_name("launcher", 0))?;
    if matches!(f.mesh, FlightTransport::Same(_)) && !f.iox && transport.live_nodes(&f.instance)?.iter().any(|n| n != "launcher") {
        bail!("array instance {:?} is already running on this Zenoh network; pick another --name", f.instance);
    }
    let ground = open_ground(opts, &f.mesh, &transport, &f.instance, &f.out)?;
    let mut live = LivePorts {
        requests: transport.subscriber(Channel::Supervisor)?,
        replies: transport.publisher(Channel::SupervisorReply)?,
        wake_monitors: transport.notifier(Inbox::Monitor)?,
    };
    let mut sup = Supervisor::new(supervisor_setup(&f)?, Ports::open(&transport)?, mpsc::channel());
    // Every step after the first child starts ends in the same clean-up, failed or not.
    let result = start_processes(&mut sup, &f, &shutdown)
        .and_then(|()| start_observers(&mut sup, &f, ground.as_ref()))
        .and_then(|()| run_mission(&mut sup, &f, &mut live, &shutdown));
    let processes: Vec<ProcessInfo> = sup.children.iter().map(|c| c.info.clone()).collect();
    // Hung agents must be resumed to be stopped.
    for c in &sup.children {
        signal(c.info.pid, nix::sys::signal::Signal::SIGCONT);
    }
    stop_all(&mut sup.children);
    // Late events (agents stopping) and the namespace itself.
    let _ = sup.poll();
    let events = std::mem::take(&mut sup.events);
    let actions = std::mem::take(&mut sup.log);
    drop(sup);
    drop(live);
    drop(ground);
    drop(transport);
    if f.iox {
        iceoryx::remove_namespace(&f.instance)?;
    }
    let (wall_time_s, interrupted) = result?;
    write_events(&f.out.join("events.jsonl"), &events)?;
    Ok(FlightRun {
        out: f.out,
        transport: opts.transport.transport.as_str(),
        instance: f.instance,
        processes,
        events,
        actions,
        wall_time_s,
        interrupted,
        seed: f.seed,
    })
}

/// Loads and checks everything, claims the instance name and the run folder, and writes the
/// configuration the processes will read.
fn prepare(opts: &FlyOptions) -> Result<Flight<'_>> {
    let sc = files::load_scenario(&opts.scenario)?;
    let array = files::load_array(opts.array.as_deref().unwrap_or(&sc.array))?;
    let instance = opts.instance.clone().unwrap_or(array.name.clone());
    mrfa_shared::array::validate_name(&instance).map_err(|e| anyhow!("--name {e}"))?;
    let iox = opts.transport.transport == TransportKind::Iceoryx2;
    if iox {
        if !iceoryx::running_nodes(&instance, Duration::from_secs(3))?.is_empty() {
            bail!("array instance {instance:?} is already running (see `mrfa status {instance}`); pick another --name");
        }
        // A run after a SIGKILLed run starts clean (TRANSPORT.md pitfall 7).
        iceoryx::remove_namespace(&instance)?;
    }
    let out = opts.out.clone().unwrap_or_else(|| PathBuf::from(format!("runs/{instance}-{}", sc.name)));
    std::fs::create_dir_all(out.join("logs")).with_context(|| format!("failed to create {}", out.display()))?;
    let hosts = match &opts.hosts {
        Some(p) => crate::hosts::Hosts::from_file(p)?,
        None => Default::default(),
    };
    let mesh = FlightTransport::new(&opts.transport, opts.duration_s == Some(f64::INFINITY))?;
    if let Some(ep) = mesh.tool_endpoint() {
        std::fs::write(out.join("zenoh-endpoint.txt"), format!("{ep}\n"))?;
        if opts.progress {
            eprintln!("  zenoh mesh on loopback; tools connect to {ep} (`mrfa status {instance} --transport zenoh --zenoh-connect {ep}`)");
        }
    }
    let (array_file, scenario_file, gains_file) = write_config(&out, opts)?;
    let seed = opts.seed.unwrap_or(sc.seed);
    let ids: Vec<u16> = array.modules.iter().map(|m| m.id).collect();
    let schedule = sc.schedule(seed, &ids);
    if let Some(why) = hosts.check_partitions(&schedule) {
        bail!("{why}");
    }
    Ok(Flight { opts, sc, array, instance, iox, out, hosts, mesh, array_file, scenario_file, gains_file, seed, schedule })
}

fn supervisor_setup(f: &Flight) -> Result<SupervisorSetup> {
    Ok(SupervisorSetup {
        instance: f.instance.clone(),
        out: f.out.clone(),
        array: f.array.clone(),
        agent_launch: launch_of("module-agent")?,
        scenario_file: f.scenario_file.clone(),
        gains_file: f.gains_file.clone(),
        transport: f.mesh.clone(),
        hosts: f.hosts.clone(),
        lockstep: f.opts.lockstep,
        journal: f.opts.journal,
        realtime: f.opts.realtime,
        ramp_s: f.sc.control.ramp_s,
    })
}

/// plant-sim's command line: it waits for START and, with a schedule, holds the clock at
/// every scheduled event.
fn plant_command(f: &Flight) -> Result<Command> {
    let opts = f.opts;
    let mut plant = role_command(&launch_of("plant-sim")?, "plant-sim");
    plant
        .args(["--array"])
        .arg(&f.array_file)
        .arg("--scenario")
        .arg(&f.scenario_file)
        .args(["--instance", &f.instance, "--wait-start", "--out"])
        .arg(&f.out)
        .args(["--seed", &f.seed.to_string(), "--realtime", &opts.realtime.to_string()]);
    if opts.lockstep {
        plant.arg("--lockstep");
    }
    if !f.schedule.is_empty() {
        plant.arg("--events");
    }
    if let Some(d) = opts.duration_s {
        plant.args(["--duration", &if d.is_finite() { d.to_string() } else { "0".into() }]);
    }
    Ok(f.hosts.plant.command(&plant, &f.mesh.args_for(Slot::Plant, &[Slot::Launcher]).to_args(), None))
}

/// Starts plant-sim and the agents; returns when every process has its ports open and every
/// agent follows the same elected leader.
fn start_processes(sup: &mut Supervisor, f: &Flight, shutdown: &AtomicBool) -> Result<()> {
    let plant = spawn(plant_command(f)?, "plant-sim", None, &f.out.join("logs/plant-sim.log"), sup.ready_sender())?;
    sup.children.push(plant);
    sup.start_agents(&f.array_file)?;
    let n = sup.children.len();
    sup.wait_ready(n, Duration::from_secs(20))?;
    let deadline = Instant::now() + Duration::from_secs(20);
    let modules = &f.array.modules;
    loop {
        sup.poll()?;
        let leaders: Vec<u16> = modules.iter().filter_map(|m| sup.presence.get(&m.id).map(|p| p.leader_seen)).collect();
        if leaders.len() == modules.len() && leaders.iter().all(|&l| l != 0 && l == leaders[0]) {
            sup.stop_watching_presences();
            return Ok(());
        }
        if Instant::now() >= deadline || shutdown.load(Ordering::Relaxed) {
            bail!("no agreed leader within 20 s: {:?}", sup.presence.values().map(|p| (p.id, p.leader_seen)).collect::<Vec<_>>());
        }
        sup.ports.inbox.wait(Duration::from_millis(10))?;
    }
}

/// The flight recorder (`mrfa record` on the public channels, as a ground station would tap
/// them: flight.mcap is merged from it and truth.csv after the flight) and the live view.
fn start_observers(sup: &mut Supervisor, f: &Flight, ground: Option<&GroundRelay>) -> Result<()> {
    let (opts, out) = (f.opts, &f.out);
    if opts.record {
        let mut rec = Command::new(std::env::current_exe().context("cannot find the mrfa executable")?);
        rec.arg("record").arg(&f.instance).arg("--out").arg(out.join(crate::recording::record::WIRE_FILE));
        rec.arg("--report").arg(out.join(crate::recording::record::WIRE_REPORT));
        rec.args(observer_args(&f.mesh, ground));
        sup.children.push(spawn(rec, "recorder", None, &out.join("logs/recorder.log"), sup.ready_sender())?);
        sup.wait_ready(1, Duration::from_secs(20))?;
    }
    if let Some(addr) = &opts.view {
        let mut v = Command::new(std::env::current_exe().context("cannot find the mrfa executable")?);
        v.arg("view").arg(&f.instance).args(["--listen", addr]).arg("--endpoint-file").arg(out.join("view-endpoint.txt"));
        v.args(observer_args(&f.mesh, ground));
        sup.children.push(spawn(v, "view", None, &out.join("logs/view.log"), sup.ready_sender())?);
        sup.wait_ready(1, Duration::from_secs(20))?;
        if opts.progress {
            let url = std::fs::read_to_string(out.join("view-endpoint.txt")).unwrap_or_default();
            eprintln!("  live view (Foxglove or Lichtblick: Open connection → Foxglove WebSocket): {}", url.trim());
        }
    }
    Ok(())
}

/// Starts the mission clock and runs the mission: scheduled events as the plant announces them,
/// live requests as they come, until plant-sim exits. Returns (wall time s, stopped by a signal).
fn run_mission(sup: &mut Supervisor, f: &Flight, live: &mut LivePorts, shutdown: &AtomicBool) -> Result<(f64, bool)> {
    let opts = f.opts;
    let hash = name_hash(&f.instance);
    // START is idempotent at the plant: sent again until answered (over Zenoh a request
    // sent before the plant's subscription has reached the launcher goes nowhere).
    let mut start_ids = vec![sup.send(RequestKind::Start, 0)?];
    let started = Instant::now();
    let mut start_sent = Instant::now();
    let mut acknowledged = false;
    let mut stop_sent = false;
    let mut last_progress = Instant::now();
    let mut scanned = 0usize;
    let total = opts.duration_s.unwrap_or(f.sc.duration_s);
    loop {
        sup.ports.inbox.wait(Duration::from_millis(50))?;
        while let Some(r) = sup.ports.responses.try_recv()? {
            sup.note_response(&r);
            acknowledged |= start_ids.contains(&r.request_id);
        }
        sup.poll()?;
        scanned = execute_due_events(sup, &f.schedule, scanned, opts.progress)?;
        // Live requests: `mrfa kill | fault | attach | detach`.
        while let Some(req) = live.requests.try_recv()? {
            if req.header.array_hash == hash {
                sup.serve(&req, &mut *live.replies)?;
                live.wake_monitors.notify()?;
            }
        }
        if opts.progress && last_progress.elapsed() > Duration::from_millis(250) {
            last_progress = Instant::now();
            print_progress(sup, total);
            sup.send(RequestKind::Clock, 0)?; // its answer is the next line's time
        }
        if let Ok(Some(status)) = sup.children[0].child.try_wait() {
            sup.children[0].exited = true;
            if !status.success() {
                bail!("plant-sim failed ({status}); see {}/logs/plant-sim.log", f.out.display());
            }
            break;
        }
        if !acknowledged && started.elapsed() > Duration::from_secs(20) {
            bail!("plant-sim did not acknowledge START within 20 s");
        }
        if !acknowledged && start_sent.elapsed() > Duration::from_millis(500) {
            start_ids.push(sup.send(RequestKind::Start, 0)?);
            start_sent = Instant::now();
        }
        if shutdown.load(Ordering::Relaxed) && !stop_sent {
            sup.send(RequestKind::Stop, 0)?;
            stop_sent = true;
        }
    }
    if opts.progress {
        eprintln!();
    }
    Ok((started.elapsed().as_secs_f64(), stop_sent))
}

/// Scheduled events: the plant holds the clock at an event's tick (EVENT_DUE) until the
/// supervisor has executed it and resumes. Looks at the events after `scanned`; returns how
/// many have been looked at.
fn execute_due_events(sup: &mut Supervisor, schedule: &[TimedEvent], mut scanned: usize, progress: bool) -> Result<usize> {
    while scanned < sup.events.len() {
        let e = sup.events[scanned];
        scanned += 1;
        if !e.is(EventKind::EventDue) || e.header.sender != 0 {
            continue;
        }
        sup.paused = true;
        match schedule.get(e.value as usize) {
            Some(ev) => {
                let rec = sup.execute(&ev.action, Some(e.t_s));
                if progress {
                    eprintln!("\r  t = {:6.3} s  {} {}: {}", rec.t_s, rec.kind, rec.id, rec.message);
                }
            }
            None => sup.resume(0)?,
        }
    }
    Ok(scanned)
}

fn print_progress(sup: &Supervisor, total_s: f64) {
    let leader = sup.events.iter().rev().find(|e| e.is(EventKind::Elected)).map(|e| e.id).unwrap_or(0);
    let total_txt = if total_s.is_finite() { format!("{total_s:.1}") } else { "∞".into() };
    let running = sup.children.iter().filter(|c| !c.exited).count();
    eprint!("\r  t = {:6.2} / {total_txt} s   leader #{leader}   {running} processes   ", sup.t_s);
}
