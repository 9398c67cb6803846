//! `mrfa fly` / `mrfa up`: start plant-sim and one module-agent per module as separate OS
//! processes on one iceoryx2 namespace (or one Zenoh hub), wait for readiness and an elected
//! leader, fly, and stop everything cleanly — no process and no shared-memory file left behind.

use crate::{
    files,
    supervisor::{ActionRecord, Ports, Supervisor, SupervisorSetup},
};
use anyhow::{Context, Result, anyhow, bail};
use mrfa_shared::{
    channels::{Channel, Inbox, node_name},
    transport::{
        Transport,
        any::{AnyTransport, TransportArgs, TransportKind},
        ground::GroundRelay,
        iceoryx,
    },
    wire::{
        agent_to_all::{Event, event_kind},
        name_hash,
        world::{WorldRequest, WorldResponse, kind},
    },
};
use serde::Serialize;
use std::{
    io::{BufRead, BufReader, Write},
    os::unix::process::CommandExt,
    path::{Path, PathBuf},
    process::{Child, Command, Stdio},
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

/// A process's place in a flight's Zenoh mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot {
    /// The launcher (port `base`: where `mrfa echo | status | kill …` connect as clients).
    Launcher,
    /// plant-sim (`base + 1`).
    Plant,
    /// The agent of a module (`base + 1 + id`).
    Agent(u16),
}

/// Module ids whose mesh ports are checked free at launch (attached modules beyond it still
/// get `base + 1 + id`, unchecked).
const MESH_IDS: u16 = mrfa_shared::transport::ports::MESH_PORTS - 2;

/// The transport of a flight. iceoryx2, or Zenoh with the user's config (routed layouts): every
/// process gets the same arguments. Zenoh on this host without a config: a mesh of peers on
/// loopback, each listening on its slot's port and connecting to the others' — no hop, no router.
#[derive(Debug, Clone)]
pub enum FlightTransport {
    /// The same arguments for every process.
    Same(TransportArgs),
    /// A loopback peer mesh from port `base`.
    Mesh {
        /// The user's arguments (transport zenoh).
        args: TransportArgs,
        /// Port of the launcher's slot.
        base: u16,
        /// The range's reservation while the flight lives (none when the user chose the port).
        _reserved: Option<std::sync::Arc<mrfa_shared::transport::ports::ReservedPorts>>,
    },
}

impl FlightTransport {
    /// For `fly` (`fixed_port` false: a free range) or `up` (the launcher on 7447, or on the port of
    /// `--zenoh-listen tcp/127.0.0.1:PORT`).
    pub fn new(args: &TransportArgs, fixed_port: bool) -> Result<Self> {
        if args.transport != TransportKind::Zenoh || args.zenoh_config.is_some() || !args.zenoh_connect.is_empty() {
            return Ok(Self::Same(args.clone()));
        }
        let asked = args.zenoh_listen.first().map(|e| {
            e.strip_prefix("tcp/127.0.0.1:")
                .and_then(|p| p.parse::<u16>().ok())
                .ok_or_else(|| anyhow!("--zenoh-listen {e}: the mesh needs tcp/127.0.0.1:PORT"))
        });
        let width = MESH_IDS + 2;
        let (base, reserved) = match asked {
            Some(p) => (p?, None),
            None if fixed_port => (7447, None),
            None => {
                let r = mrfa_shared::transport::ports::reserve_loopback_range(width)?;
                (r.base, Some(std::sync::Arc::new(r)))
            }
        };
        let free = (0..width).all(|i| base.checked_add(i).is_some_and(|p| std::net::TcpListener::bind(("127.0.0.1", p)).is_ok()));
        if !free {
            bail!(
                "loopback ports {base}..{} are not all free (the Zenoh mesh of this array needs them); pick another --zenoh-listen",
                base + MESH_IDS + 1
            );
        }
        Ok(Self::Mesh { args: TransportArgs { zenoh_listen: Vec::new(), ..args.clone() }, base, _reserved: reserved })
    }

    fn port(base: u16, slot: Slot) -> u16 {
        match slot {
            Slot::Launcher => base,
            Slot::Plant => base + 1,
            Slot::Agent(id) => base + 1 + id,
        }
    }

    /// The arguments of the process in `me`, whose peers are `others`.
    pub fn args_for(&self, me: Slot, others: &[Slot]) -> TransportArgs {
        match self {
            Self::Same(a) => a.clone(),
            Self::Mesh { args, base, .. } => {
                let ep = |s: Slot| format!("tcp/127.0.0.1:{}", Self::port(*base, s));
                let mut a = args.clone();
                a.zenoh_config = None;
                a.zenoh_listen = vec![ep(me)];
                a.zenoh_connect = others.iter().filter(|s| **s != me).map(|s| ep(*s)).collect();
                if a.zenoh_connect.is_empty() {
                    // No peers to dial (the launcher, first up): an empty --zenoh-connect keeps the
                    // config's endpoint, tcp/127.0.0.1:7447 — for `mrfa up` its own port, dialled
                    // every 200 ms for the whole flight (CONNECTION_TO_SELF, 5 errors a second),
                    // for `mrfa fly` whatever other array listens there.
                    a.zenoh_set.push("connect/endpoints=[]".into());
                }
                a
            }
        }
    }

    /// Where tools reach the flight (the launcher's endpoint), if Zenoh.
    pub fn tool_endpoint(&self) -> Option<String> {
        match self {
            Self::Mesh { base, .. } => Some(format!("tcp/127.0.0.1:{base}")),
            Self::Same(_) => None,
        }
    }
}

/// One child process.
#[derive(Debug, Clone, Serialize)]
pub struct ProcessInfo {
    /// "plant-sim" or "module-agent".
    pub role: String,
    /// Module id (agents).
    pub module_id: Option<u16>,
    /// OS process id.
    pub pid: u32,
    /// What real-time scheduling it was granted (`--realtime`), as it reported it.
    pub realtime: Option<String>,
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

/// A started child.
pub struct Running {
    /// What it is.
    pub info: ProcessInfo,
    /// The process.
    pub child: Child,
    /// Reaped.
    pub exited: bool,
}

/// The directory of this executable: where `plant-sim` and `module-agent` are built.
fn exe_dir() -> Result<PathBuf> {
    Ok(std::env::current_exe()?.parent().context("executable has no folder")?.to_path_buf())
}

/// True when the `role` binary at `path` was built from the same sources as this launcher's
/// copy of that role (build-support/build_id.rs: the ids are computed over the same crates).
fn same_build(path: &Path, role: &str) -> bool {
    let expected = if role == "plant-sim" { env!("MRFA_PLANT_BUILD_ID") } else { env!("MRFA_AGENT_BUILD_ID") };
    Command::new(path).arg("--build-id").output().is_ok_and(|o| o.status.success() && String::from_utf8_lossy(&o.stdout).trim() == expected)
}

/// How a role's process is started.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub enum Launch {
    /// The sibling `plant-sim` / `module-agent` binary (built from the same sources).
    Binary(PathBuf),
    /// This `mrfa` binary's hidden role subcommand: the same library code in its own process,
    /// used when the sibling binaries are missing or stale (e.g. after `cargo run --release`,
    /// which builds only `mrfa`).
    SelfExec(PathBuf),
}

/// How `role` (`plant-sim` or `module-agent`) will be started.
pub fn launch_of(role: &str) -> Result<Launch> {
    let sibling = exe_dir()?.join(role);
    if sibling.is_file() && same_build(&sibling, role) {
        return Ok(Launch::Binary(sibling));
    }
    Ok(Launch::SelfExec(std::env::current_exe()?))
}

/// The command for `role` under `launch`.
pub fn role_command(launch: &Launch, role: &str) -> Command {
    match launch {
        Launch::Binary(p) => Command::new(p),
        Launch::SelfExec(me) => {
            let mut c = Command::new(me);
            c.arg(if role == "plant-sim" { "plant-sim" } else { "agent" });
            c
        }
    }
}

/// A child is ready: its pid and the real-time grant it printed (`realtime: …`) before `ready`.
pub type Ready = (u32, Option<String>);

/// Spawns one child with its stderr to `log`; `ready` receives its pid (and its real-time
/// grant) when it prints `ready`.
pub fn spawn(mut cmd: Command, info_role: &str, module_id: Option<u16>, log: &Path, ready: mpsc::Sender<Ready>) -> Result<Running> {
    let stderr = std::fs::File::create(log).with_context(|| format!("failed to create {}", log.display()))?;
    cmd.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(stderr);
    // If the launcher dies (even by SIGKILL), the kernel stops its children.
    unsafe {
        cmd.pre_exec(|| nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM).map_err(std::io::Error::other));
    }
    let mut child = cmd.spawn().with_context(|| format!("failed to start {info_role}"))?;
    let pid = child.id();
    let stdout = child.stdout.take().expect("piped");
    std::thread::spawn(move || {
        let mut realtime = None;
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Some(grant) = line.strip_prefix("realtime: ") {
                realtime = Some(grant.trim().to_string());
            }
            if line.trim() == "ready" {
                let _ = ready.send((pid, realtime.take()));
            }
        }
    });
    Ok(Running { info: ProcessInfo { role: info_role.into(), module_id, pid, realtime: None }, child, exited: false })
}

fn signal(pid: u32, sig: nix::sys::signal::Signal) {
    let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), sig);
}

/// SIGTERM, then SIGKILL after 3 s, for every child.
pub fn stop_all(children: &mut [Running]) {
    use nix::sys::signal::Signal;
    for c in children.iter().filter(|c| !c.exited) {
        signal(c.info.pid, Signal::SIGTERM);
    }
    let deadline = Instant::now() + Duration::from_secs(3);
    for c in children.iter_mut().filter(|c| !c.exited) {
        loop {
            match c.child.try_wait() {
                Ok(Some(_)) => break,
                _ if Instant::now() >= deadline => {
                    let _ = c.child.kill();
                    let _ = c.child.wait();
                    break;
                }
                _ => std::thread::sleep(Duration::from_millis(5)),
            }
        }
    }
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
        // `mrfa up` on 7447: its ground beside it, as deploy/zenoh/ground/relay.json5 says.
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

/// Flies: returns when the mission ends, or the plant stops, or on SIGINT/SIGTERM.
pub fn fly(opts: &FlyOptions, shutdown: Arc<AtomicBool>) -> Result<FlightRun> {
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
    let targs = mesh.args_for(Slot::Launcher, &[]);
    let (array_file, scenario_file, gains_file) = write_config(&out, opts)?;
    let seed = opts.seed.unwrap_or(sc.seed);
    let ids: Vec<u16> = array.modules.iter().map(|m| m.id).collect();
    let schedule = sc.schedule(seed, &ids);
    if let Some(why) = hosts.check_partitions(&schedule) {
        bail!("{why}");
    }
    let transport = targs.open(&instance, &node_name("launcher", 0))?;
    if matches!(mesh, FlightTransport::Same(_)) && !iox && transport.live_nodes(&instance)?.iter().any(|n| n != "launcher") {
        bail!("array instance {instance:?} is already running on this Zenoh network; pick another --name");
    }
    let ground = open_ground(opts, &mesh, &transport, &instance, &out)?;
    let hash = name_hash(&instance);
    let mut cli_requests = transport.subscriber::<WorldRequest>(Channel::Supervisor)?;
    let mut cli_replies = transport.publisher::<WorldResponse>(Channel::SupervisorReply)?;
    let mut wake_monitors = transport.notifier(Inbox::Monitor)?;
    let setup = SupervisorSetup {
        instance: instance.clone(),
        out: out.clone(),
        array: array.clone(),
        agent_launch: launch_of("module-agent")?,
        scenario_file: scenario_file.clone(),
        gains_file,
        transport: mesh.clone(),
        hosts: hosts.clone(),
        lockstep: opts.lockstep,
        journal: opts.journal,
        realtime: opts.realtime,
        ramp_s: sc.control.ramp_s,
    };
    let mut sup = Supervisor::new(setup, Ports::open(&transport)?, mpsc::channel());
    let result = (|| -> Result<(f64, bool)> {
        let plant_launch = launch_of("plant-sim")?;
        let mut plant = role_command(&plant_launch, "plant-sim");
        plant
            .args(["--array"])
            .arg(&array_file)
            .arg("--scenario")
            .arg(&scenario_file)
            .args(["--instance", &instance, "--wait-start", "--out"])
            .arg(&out)
            .args(["--seed", &seed.to_string(), "--realtime", &opts.realtime.to_string()]);
        if opts.lockstep {
            plant.arg("--lockstep");
        }
        if !schedule.is_empty() {
            plant.arg("--events");
        }
        if let Some(d) = opts.duration_s {
            plant.args(["--duration", &if d.is_finite() { d.to_string() } else { "0".into() }]);
        }
        let plant = hosts.plant.command(&plant, &mesh.args_for(Slot::Plant, &[Slot::Launcher]).to_args(), None);
        let plant = spawn(plant, "plant-sim", None, &out.join("logs/plant-sim.log"), sup.ready_sender())?;
        sup.children.push(plant);
        sup.start_agents(&array_file)?;
        // Readiness: every process has its ports open…
        let n = sup.children.len();
        sup.wait_ready(n, Duration::from_secs(20))?;
        // …and every agent follows the same elected leader.
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            sup.poll()?;
            let leaders: Vec<u16> = array.modules.iter().filter_map(|m| sup.presence.get(&m.id).map(|p| p.leader_seen)).collect();
            if leaders.len() == array.modules.len() && leaders.iter().all(|&l| l != 0 && l == leaders[0]) {
                break;
            }
            if Instant::now() >= deadline || shutdown.load(Ordering::Relaxed) {
                bail!("no agreed leader within 20 s: {:?}", sup.presence.values().map(|p| (p.id, p.leader_seen)).collect::<Vec<_>>());
            }
            sup.ports.inbox.wait(Duration::from_millis(10))?;
        }
        // The flight recorder: `mrfa record` on the public channels, as a ground station
        // would tap them (flight.mcap is merged from it and truth.csv after the flight).
        if opts.record {
            let mut rec = Command::new(std::env::current_exe().context("cannot find the mrfa executable")?);
            rec.arg("record").arg(&instance).arg("--out").arg(out.join(crate::recording::record::WIRE_FILE));
            rec.arg("--report").arg(out.join(crate::recording::record::WIRE_REPORT));
            rec.args(observer_args(&mesh, ground.as_ref()));
            sup.children.push(spawn(rec, "recorder", None, &out.join("logs/recorder.log"), sup.ready_sender())?);
            sup.wait_ready(1, Duration::from_secs(20))?;
        }
        if let Some(addr) = &opts.view {
            let mut v = Command::new(std::env::current_exe().context("cannot find the mrfa executable")?);
            v.arg("view").arg(&instance).args(["--listen", addr]).arg("--endpoint-file").arg(out.join("view-endpoint.txt"));
            v.args(observer_args(&mesh, ground.as_ref()));
            sup.children.push(spawn(v, "view", None, &out.join("logs/view.log"), sup.ready_sender())?);
            sup.wait_ready(1, Duration::from_secs(20))?;
            if opts.progress {
                let url = std::fs::read_to_string(out.join("view-endpoint.txt")).unwrap_or_default();
                eprintln!("  live view (Foxglove or Lichtblick: Open connection → Foxglove WebSocket): {}", url.trim());
            }
        }
        // START is idempotent at the plant: sent again until answered (over Zenoh a request
        // sent before the plant's subscription has reached the launcher goes nowhere).
        let mut start_ids = vec![sup.send(kind::START, 0)?];
        let started = Instant::now();
        let mut start_sent = Instant::now();
        let mut acknowledged = false;
        let mut stop_sent = false;
        let mut last_progress = Instant::now();
        let mut scanned = 0usize;
        let total = opts.duration_s.unwrap_or(sc.duration_s);
        loop {
            sup.ports.inbox.wait(Duration::from_millis(50))?;
            while let Some(r) = sup.ports.responses.try_recv()? {
                if start_ids.contains(&r.request_id) {
                    acknowledged = true;
                }
            }
            sup.poll()?;
            // Scheduled events: the plant holds the clock at the event's tick until we resume.
            while scanned < sup.events.len() {
                let e = sup.events[scanned];
                scanned += 1;
                if e.kind == event_kind::EVENT_DUE && e.header.sender == 0 {
                    sup.paused = true;
                    match schedule.get(e.value as usize) {
                        Some(ev) => {
                            let rec = sup.execute(&ev.action, Some(e.t_s));
                            if opts.progress {
                                eprintln!("\r  t = {:6.3} s  {} {}: {}", rec.t_s, rec.kind, rec.id, rec.message);
                            }
                        }
                        None => sup.resume(0)?,
                    }
                }
            }
            // Live requests: `mrfa kill | fault | attach | detach`.
            while let Some(req) = cli_requests.try_recv()? {
                if req.header.array_hash == hash {
                    sup.serve(&req, &mut *cli_replies)?;
                    wake_monitors.notify()?;
                }
            }
            if opts.progress && last_progress.elapsed() > Duration::from_millis(250) {
                last_progress = Instant::now();
                let leader = sup.events.iter().rev().find(|e| e.kind == event_kind::ELECTED).map(|e| e.id).unwrap_or(0);
                let total_txt = if total.is_finite() { format!("{total:.1}") } else { "∞".into() };
                let running = sup.children.iter().filter(|c| !c.exited).count();
                eprint!("\r  t = {:6.2} / {total_txt} s   leader #{leader}   {running} processes   ", sup.t_s);
            }
            if let Ok(Some(status)) = sup.children[0].child.try_wait() {
                sup.children[0].exited = true;
                if !status.success() {
                    bail!("plant-sim failed ({status}); see {}/logs/plant-sim.log", out.display());
                }
                break;
            }
            if !acknowledged && started.elapsed() > Duration::from_secs(20) {
                bail!("plant-sim did not acknowledge START within 20 s");
            }
            if !acknowledged && start_sent.elapsed() > Duration::from_millis(500) {
                start_ids.push(sup.send(kind::START, 0)?);
                start_sent = Instant::now();
            }
            if shutdown.load(Ordering::Relaxed) && !stop_sent {
                sup.send(kind::STOP, 0)?;
                stop_sent = true;
            }
        }
        if opts.progress {
            eprintln!();
        }
        Ok((started.elapsed().as_secs_f64(), stop_sent))
    })();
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
    drop((cli_requests, cli_replies, wake_monitors));
    drop(transport);
    if iox {
        iceoryx::remove_namespace(&instance)?;
    }
    let (wall_time_s, interrupted) = result?;
    write_events(&out.join("events.jsonl"), &events)?;
    Ok(FlightRun {
        out,
        transport: opts.transport.transport.as_str(),
        instance,
        processes,
        events,
        actions,
        wall_time_s,
        interrupted,
        seed,
    })
}

/// The name events.jsonl and recordings give an event kind.
pub fn event_kind_name(kind: u16) -> &'static str {
    match kind {
        event_kind::ELECTED => "elected",
        event_kind::STOOD_DOWN => "stood_down",
        event_kind::REALLOCATED => "reallocated",
        event_kind::REJECTED => "rejected",
        event_kind::READY => "ready",
        event_kind::HOLDING => "holding",
        event_kind::MEMBER_LOST => "member_lost",
        event_kind::MEMBER_JOINED => "member_joined",
        event_kind::HEALTH => "motor_health",
        event_kind::CONTROL => "control",
        event_kind::EVENT_DUE => "event_due",
        event_kind::ACTION => "action",
        event_kind::REFUSED => "refused",
        event_kind::ESTIMATE => "estimate",
        _ => "other",
    }
}

fn write_events(path: &Path, events: &[Event]) -> Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    for e in events {
        let kind = event_kind_name(e.kind);
        let line = serde_json::json!({ "t_s": e.t_s, "kind": kind, "id": e.id, "leader": e.leader, "epoch": e.epoch, "value": e.value, "text": e.text() });
        writeln!(f, "{line}")?;
    }
    f.flush()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{FlightTransport, Slot};
    use mrfa_shared::transport::{
        any::{TransportArgs, TransportKind},
        zenoh::load_config,
    };

    #[test]
    fn a_mesh_process_dials_exactly_its_peers() {
        let args = TransportArgs { transport: TransportKind::Zenoh, ..Default::default() };
        let mesh = FlightTransport::Mesh { args, base: 7447, _reserved: None };
        let connect = |me: Slot, others: &[Slot]| {
            let c = load_config(&mesh.args_for(me, others).zenoh(), mrfa_shared::transport::zenoh::PEER_CONFIG).unwrap();
            serde_json::from_str::<Vec<String>>(&c.get_json("connect/endpoints").unwrap()).unwrap()
        };
        assert!(connect(Slot::Launcher, &[]).is_empty(), "the launcher dialled the config's 7447: its own port");
        assert_eq!(connect(Slot::Plant, &[Slot::Launcher]), ["tcp/127.0.0.1:7447"]);
        assert_eq!(connect(Slot::Agent(2), &[Slot::Launcher, Slot::Plant, Slot::Agent(1)]).len(), 3);
    }

    #[test]
    fn the_launcher_expects_the_build_ids_the_roles_print() {
        assert_eq!(env!("MRFA_AGENT_BUILD_ID"), module_agent::cli::BUILD_ID);
        assert_eq!(env!("MRFA_PLANT_BUILD_ID"), plant_sim::cli::BUILD_ID);
    }
}
