//! Command line of the `module-agent` process (also reachable as `mrfa agent`).

use crate::agent::{AgentConfig, AgentTuning};
use anyhow::{Context, Result};
use clap::Parser;
use mrfa_shared::{array::ArrayConfig, channels::node_name, scenario::Scenario, transport::any::TransportArgs};
use std::path::PathBuf;

#[derive(Parser, Debug, Clone)]
#[command(
    name = "module-agent",
    version,
    about = "One flight module of an MRFA: presence, election, its motor, and the coordinator role when elected"
)]
/// Command-line arguments.
pub struct Args {
    /// Array file (module parameters and the modules expected at start).
    #[arg(long)]
    pub array: PathBuf,
    /// This module's id in the array file.
    #[arg(long)]
    pub id: u16,
    /// Scenario file (the coordinator role's reference profile and options).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Gains file of the coordinator role.
    #[arg(long)]
    pub gains: PathBuf,
    /// Array instance name: the namespace of the channels (default: the array's name).
    #[arg(long)]
    pub instance: Option<String>,
    /// The plant runs in lockstep: over a transport that is not causal (Zenoh) the agent
    /// keeps in step with its peers' presences so that lockstep stays exact (see `barrier`).
    #[arg(long)]
    pub lockstep: bool,
    /// At exit, write what this process dropped (frames refused, stale commands, transport
    /// drops) to this JSON file (the launcher gathers them into summary.json `drops`).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Keep a coordinator journal in this file: every tick this agent leads, its role's inputs
    /// and command (`mrfa replay` runs the role again from it; `mrfa fly` keeps one per agent
    /// process in logs/).
    #[arg(long)]
    pub journal: Option<PathBuf>,
    /// Member timeout on the mission clock [ms].
    #[arg(long, default_value_t = 12.0)]
    pub member_timeout_ms: f64,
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
        eprintln!("module-agent: error: {e:#}");
        std::process::exit(1);
    }
}

/// Runs the process with parsed arguments.
pub fn run(args: Args) -> Result<()> {
    // First, before any thread exists: threads started later inherit the policy.
    let zenoh = args.transport.transport == mrfa_shared::transport::any::TransportKind::Zenoh;
    mrfa_shared::realtime::prepare_process("module-agent", args.realtime, mrfa_shared::realtime::AGENT_PRIORITY, zenoh)?;
    // Read once: what is parsed is what a journal records.
    let read = |p: &PathBuf| std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()));
    let (array_toml, scenario_toml, gains_toml) = (read(&args.array)?, read(&args.scenario)?, read(&args.gains)?);
    let array = ArrayConfig::from_str(&array_toml, &args.array.display().to_string())?;
    let me = *array.module(args.id).with_context(|| format!("module {} is not in {}", args.id, args.array.display()))?;
    let scenario = Scenario::from_str(&scenario_toml, &args.scenario.display().to_string())?;
    let gains = array_coordinator::control::gains::GainSet::from_str(&gains_toml, &args.gains.display().to_string())?;
    let instance = args.instance.unwrap_or_else(|| array.name.clone());
    mrfa_shared::array::validate_name(&instance).map_err(|e| anyhow::anyhow!("--instance {e}"))?;
    let tuning = AgentTuning { member_timeout_s: args.member_timeout_ms / 1e3, ..AgentTuning::default() };
    let shutdown = mrfa_shared::shutdown_on_signals().context("failed to install signal handlers")?;
    let transport = args.transport.open(&instance, &node_name("agent", me.id))?;
    let journal = match &args.journal {
        // A journal is a record, not a flight function: one that cannot be created costs the
        // replay of this process, never its flight.
        Some(path) => match std::fs::File::create(path) {
            Err(e) => {
                eprintln!("module-agent {}: --journal {}: cannot create ({e}); flying without a journal", me.id, path.display());
                None
            }
            Ok(file) => {
                let header = crate::journal::Header {
                    format: crate::journal::FORMAT,
                    module_id: me.id,
                    instance: instance.clone(),
                    build_id: BUILD_ID.to_string(),
                    array_toml,
                    scenario_toml,
                    gains_toml,
                };
                Some((header, file))
            }
        },
        None => None,
    };
    let cfg = AgentConfig { array, instance, me, scenario, gains, tuning };
    let (core, allocs) = crate::run::run(cfg, &transport, args.lockstep, journal, &shutdown)?;
    if core.rejects.total() > 0 {
        eprintln!("module-agent {}: dropped frames {:?}", me.id, core.rejects);
    }
    if let Some(path) = &args.report {
        let process = path.file_stem().map_or_else(|| format!("agent-{}", me.id), |s| s.to_string_lossy().into_owned());
        let report = mrfa_shared::transport::DropReport {
            process,
            rejects: core.rejects,
            stale_commands: core.stale_commands,
            transport: mrfa_shared::transport::Transport::drops(&transport),
            allocations: [("leader", allocs.leader), ("follower", allocs.follower)]
                .into_iter()
                .filter(|(_, a)| a.ticks > 0)
                .map(|(k, a)| (k.to_string(), a))
                .collect(),
            cpu: allocs.cpu.cores().is_some().then_some(allocs.cpu),
        };
        // A report that cannot be written (a host without the run folder) costs the count only.
        if let Err(e) = std::fs::write(path, serde_json::to_string_pretty(&report).expect("plain data serializes")) {
            eprintln!("module-agent {}: cannot write {}: {e}", me.id, path.display());
        }
    }
    Ok(())
}
