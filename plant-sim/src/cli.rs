//! Command line of the `plant-sim` process (also reachable as `mrfa plant-sim`).

use crate::{
    server::{ServerConfig, run as serve},
    tick_latency::fmt_us,
};
use anyhow::{Context, Result};
use clap::Parser;
use mrfa_shared::{array::ArrayConfig, channels::node_name, scenario::Scenario, transport::any::TransportArgs};
use std::{path::PathBuf, time::Duration};

#[derive(Parser, Debug, Clone)]
#[command(name = "plant-sim", version, about = "The physical world of an MRFA: rigid-body dynamics, motors, sensors, faults")]
/// Command-line arguments.
pub struct Args {
    /// Array file (the bodies at start).
    #[arg(long)]
    pub array: PathBuf,
    /// Scenario file (environment, rates, duration, initial state).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Array instance name: the namespace of the channels (default: the array's name).
    #[arg(long)]
    pub instance: Option<String>,
    /// Step as soon as every live module's setpoint is in, instead of in real time.
    #[arg(long)]
    pub lockstep: bool,
    /// Wait for a START world request before tick 0.
    #[arg(long)]
    pub wait_start: bool,
    /// Run folder for truth.csv, applied.csv, commands.csv, plant.json.
    #[arg(long)]
    pub out: PathBuf,
    /// Seed (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Mission duration [s] (default: the scenario's; 0 = until STOP).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Lockstep guard: longest wait for one tick's setpoints [ms]. A module the launcher stops
    /// or kills is announced and not waited for; the guard catches unannounced silence (a host
    /// cut off) and must outlast a scheduling stall of a live agent on a loaded machine (200 ms
    /// did not, on 2 cores under load: the run was no longer exact).
    #[arg(long, default_value_t = 1000)]
    pub guard_ms: u64,
    /// Pause before each scheduled scenario event and announce it for the launcher.
    #[arg(long)]
    pub events: bool,
    /// Real-time scheduling: auto (SCHED_FIFO and locked memory where permitted, else normal
    /// scheduling, saying why), on (required: an error when refused) or off.
    #[arg(long, default_value = "auto")]
    pub realtime: mrfa_shared::realtime::RealtimeMode,
    /// Transport.
    #[command(flatten)]
    pub transport: TransportArgs,
}

/// Hash of the sources this binary was built from (build.rs; the launcher compares it).
pub const BUILD_ID: &str = env!("MRFA_BUILD_ID");

/// Entry point of the binary.
pub fn main() {
    if std::env::args().nth(1).as_deref() == Some("--build-id") {
        println!("{}", BUILD_ID);
        return;
    }
    if let Err(e) = run(Args::parse()) {
        eprintln!("plant-sim: error: {e:#}");
        std::process::exit(1);
    }
}

/// Runs the process with parsed arguments.
pub fn run(args: Args) -> Result<()> {
    // First, before any thread exists: threads started later inherit the policy.
    let zenoh = args.transport.transport == mrfa_shared::transport::any::TransportKind::Zenoh;
    mrfa_shared::realtime::prepare_process("plant-sim", args.realtime, mrfa_shared::realtime::PLANT_PRIORITY, zenoh)?;
    let array = ArrayConfig::from_file(&args.array)?;
    let scenario = Scenario::from_file(&args.scenario)?;
    let instance = args.instance.unwrap_or_else(|| array.name.clone());
    mrfa_shared::array::validate_name(&instance).map_err(|e| anyhow::anyhow!("--instance {e}"))?;
    let shutdown = mrfa_shared::shutdown_on_signals().context("failed to install signal handlers")?;
    let duration_s = match args.duration {
        Some(d) if d <= 0.0 => f64::INFINITY,
        Some(d) => d,
        None => scenario.duration_s,
    };
    let cfg = ServerConfig {
        seed: args.seed.unwrap_or(scenario.seed),
        array,
        scenario,
        instance: instance.clone(),
        lockstep: args.lockstep,
        wait_start: args.wait_start,
        out: args.out,
        lockstep_guard: Duration::from_millis(args.guard_ms),
        scheduled_events: args.events,
        duration_s,
    };
    let transport = args.transport.open(&instance, &node_name("plant", 0))?;
    let report = serve(&cfg, &transport, &shutdown)?;
    eprintln!(
        "plant-sim: {} ticks, {:.3} s simulated in {:.3} s, latency p50 {} µs p99 {} µs, {} deadline misses, {} frames dropped",
        report.ticks,
        report.sim_time_s,
        report.wall_time_s,
        fmt_us(report.latency.latency_p50_us),
        fmt_us(report.latency.latency_p99_us),
        report.latency.deadline_misses,
        report.rejects.total()
    );
    Ok(())
}
