//! The physical floor of `mrfa bench loop`: the same processes, hops and payload sizes as a real
//! tick (sensor frame → leader → command → every agent → setpoint → plant) over the bare
//! transport, with no election, control, allocation, physics or logging in between. The floor
//! roles run in the `mrfa` binary (`mrfa floor-plant`, `mrfa floor-agent`, hidden): the process
//! crates know nothing of benchmarks.

pub mod agent;
pub mod plant;

use crate::{
    mesh::{FlightTransport, Slot},
    process,
};
use anyhow::{Context, Result, bail};
use mrfa_shared::{
    channels::node_name,
    cpu_window::CpuWindow,
    realtime::{self, RealtimeMode},
    transport::{
        any::{TransportArgs, TransportKind},
        iceoryx,
    },
};
use plant_sim::tick_latency::fmt_us;
use std::{path::Path, path::PathBuf, process::Command, sync::mpsc, time::Duration};

/// `mrfa floor-plant`: publishes the frames and times the round trips.
#[derive(Debug, clap::Args)]
pub struct PlantArgs {
    /// Array instance name (the namespace of the channels).
    #[arg(long)]
    pub instance: String,
    /// Modules whose agents answer (ids 1..=N).
    #[arg(long)]
    pub modules: u16,
    /// Tick rate [Hz].
    #[arg(long)]
    pub rate: f64,
    /// Ticks to publish.
    #[arg(long)]
    pub ticks: u64,
    /// Folder for floor.json.
    #[arg(long)]
    pub out: PathBuf,
    /// Real-time scheduling, as the plant's (`plant-sim --realtime`).
    #[arg(long, default_value = "auto")]
    pub realtime: RealtimeMode,
    /// Transport.
    #[command(flatten)]
    pub transport: TransportArgs,
}

/// `mrfa floor-agent`: relays frames as module `id`.
#[derive(Debug, clap::Args)]
pub struct AgentArgs {
    /// Array instance name (the namespace of the channels).
    #[arg(long)]
    pub instance: String,
    /// This module's id.
    #[arg(long)]
    pub id: u16,
    /// The module that answers sensor frames with commands.
    #[arg(long)]
    pub leader: u16,
    /// Where to write the CPU it used over the ticks after the warm-up (JSON) at exit.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Real-time scheduling, as the agent's (`module-agent --realtime`).
    #[arg(long, default_value = "auto")]
    pub realtime: RealtimeMode,
    /// Transport.
    #[command(flatten)]
    pub transport: TransportArgs,
}

/// Applies the real-time policy and the Zenoh runtime layout first, as the runtime's processes
/// do ([`realtime::prepare_process`]), so that the floor is measured with the same settings.
fn apply_realtime(role: &str, mode: RealtimeMode, priority: i32, transport: &TransportArgs) -> Result<()> {
    realtime::prepare_process(role, mode, priority, transport.transport == TransportKind::Zenoh)?;
    Ok(())
}

/// Runs the plant side of the floor (`mrfa floor-plant`).
pub fn run_plant(a: PlantArgs) -> Result<()> {
    apply_realtime("floor-plant", a.realtime, realtime::PLANT_PRIORITY, &a.transport)?;
    let shutdown = mrfa_shared::shutdown_on_signals().context("failed to install signal handlers")?;
    let transport = a.transport.open(&a.instance, &node_name("plant", 0))?;
    let r = plant::run(&a.instance, a.modules, a.rate, a.ticks, &a.out, &transport, &shutdown)?;
    eprintln!("floor plant: {} ticks, p50 {} µs, p99 {} µs", r.ticks_published, fmt_us(r.latency_p50_us), fmt_us(r.latency_p99_us));
    Ok(())
}

/// Runs the agent side of the floor (`mrfa floor-agent`).
pub fn run_agent(a: AgentArgs) -> Result<()> {
    apply_realtime("floor-agent", a.realtime, realtime::AGENT_PRIORITY, &a.transport)?;
    let shutdown = mrfa_shared::shutdown_on_signals().context("failed to install signal handlers")?;
    let transport = a.transport.open(&a.instance, &node_name("agent", a.id))?;
    let cpu = agent::run(&a.instance, a.id, a.leader, &transport, &shutdown)?;
    if let Some(path) = &a.report {
        std::fs::write(path, serde_json::to_string(&cpu)?).with_context(|| format!("failed to write {}", path.display()))?;
    }
    Ok(())
}

/// The CPU windows of the floor's processes over their ticks after the warm-up: the plant's in
/// floor.json and each agent's report.
fn floor_windows(dir: &Path, floor: &serde_json::Value, modules: usize) -> Vec<CpuWindow> {
    let agents = (1..=modules).filter_map(|id| {
        let text = std::fs::read_to_string(dir.join(format!("logs/agent-{id}.cpu.json"))).ok()?;
        serde_json::from_str::<CpuWindow>(&text).ok()
    });
    serde_json::from_value::<CpuWindow>(floor["cpu"].clone()).ok().into_iter().chain(agents).collect()
}

/// What the floor of one `mrfa bench loop` runs.
pub struct FloorSetup<'a> {
    /// Agents (ids 1..=N).
    pub modules: usize,
    /// The module that plays the leader (the runtime's elected one).
    pub leader: u16,
    /// Tick rate [Hz].
    pub rate_hz: f64,
    /// Ticks to publish.
    pub ticks: u64,
    /// The runtime's transport.
    pub transport: &'a TransportArgs,
    /// The runtime's real-time mode.
    pub realtime: RealtimeMode,
}

/// Runs the floor as N + 1 processes of this binary in `dir` and returns its floor.json, with
/// `cpu_cores` and `wakeups_per_tick` added: the processes' over their ticks after the warm-up.
pub fn run(dir: &Path, instance: &str, setup: &FloorSetup) -> Result<serde_json::Value> {
    let n = setup.modules;
    std::fs::create_dir_all(dir.join("logs"))?;
    let mesh = FlightTransport::new(setup.transport, false)?;
    // Agents start first and dial the lower ids; the plant comes last and dials them all.
    let all: Vec<Slot> = (1..=n as u16).map(Slot::Agent).collect();
    let lower = |id: u16| -> Vec<Slot> { (1..id).map(Slot::Agent).collect() };
    let (tx, rx) = mpsc::channel();
    let me = std::env::current_exe()?;
    let realtime = setup.realtime.to_string();
    let mut children = Vec::new();
    let result = (|| -> Result<()> {
        for id in 1..=n as u16 {
            let mut c = Command::new(&me);
            c.args(["floor-agent", "--instance", instance, "--id", &id.to_string(), "--leader", &setup.leader.to_string()])
                .args(["--realtime", &realtime, "--report"])
                .arg(dir.join(format!("logs/agent-{id}.cpu.json")))
                .args(mesh.args_for(Slot::Agent(id), &lower(id)).to_args());
            children.push(process::spawn(c, "floor-agent", Some(id), &dir.join(format!("logs/agent-{id}.log")), tx.clone())?);
        }
        for _ in 0..n {
            rx.recv_timeout(Duration::from_secs(20)).context("floor agents did not start")?;
        }
        let mut c = Command::new(&me);
        c.args(["floor-plant", "--instance", instance, "--modules", &n.to_string(), "--rate", &setup.rate_hz.to_string()])
            .args(["--ticks", &setup.ticks.to_string(), "--realtime", &realtime, "--out"])
            .arg(dir)
            .args(mesh.args_for(Slot::Plant, &all).to_args());
        children.insert(0, process::spawn(c, "floor-plant", None, &dir.join("logs/plant-sim.log"), tx.clone())?);
        let status = children[0].child.wait()?;
        if !status.success() {
            bail!("floor plant failed: {status}");
        }
        Ok(())
    })();
    process::stop_all(&mut children);
    if setup.transport.transport == TransportKind::Iceoryx2 {
        iceoryx::remove_namespace(instance)?;
    }
    result?;
    let mut floor: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("floor.json"))?)?;
    let windows = floor_windows(dir, &floor, n);
    floor["cpu_cores"] = mrfa_shared::cpu_window::cores_of(&windows).into();
    floor["wakeups_per_tick"] = mrfa_shared::cpu_window::wakeups_per_tick(&windows, setup.rate_hz).into();
    Ok(floor)
}
