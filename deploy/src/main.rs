//! `mrfa`: check arrays, allocate, simulate, reproduce the paper, plot.
//! With no arguments it runs the embedded default: MRFA-1 flies the flagship scenario as 7 processes.
//! The command line is `args.rs`; this file dispatches each command to its module in `cmd/`.

use anyhow::Result;
use clap::Parser;
use cmd::emit;

mod args;
mod cmd;
use args::*;

/// Counts heap allocations (`mrfa bench loop` reports them per tick; the hidden plant and agent roles run in this binary).
#[global_allocator]
static ALLOC: mrfa_shared::alloc_count::CountingAlloc = mrfa_shared::alloc_count::CountingAlloc;

fn main() {
    if let Err(e) = run(Cli::parse()) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

/// Dispatch: each command to its module in `cmd/`.
fn run(cli: Cli) -> Result<()> {
    use mrfa_shared::events::Action;
    match cli.command {
        None => mrfa::commands::default_flight(),
        Some(Command::Fly(a)) => cmd::fly::fly(a),
        Some(Command::Up(a)) => cmd::fly::up(a),
        Some(Command::Status { array, json, transport }) => mrfa::commands::status(&array, json, &transport),
        Some(Command::Echo { array, channel, count, duration, ground, transport }) => {
            mrfa::echo::echo(&array, &channel, count, duration, &ground.or(transport))
        }
        Some(Command::View { array, listen, endpoint_file, ground, transport }) => {
            mrfa::recording::view::view(&array, &listen, &ground.or(transport), endpoint_file.as_deref())
        }
        Some(Command::Record { array, out, duration, report, ground, transport }) => {
            mrfa::recording::record::record(&array, &out, duration, &ground.or(transport), report.as_deref()).map(|_| ())
        }
        Some(Command::Replay(a)) => cmd::replay::replay(a),
        Some(Command::Verify { run, json }) => cmd::replay::verify(&run, json),
        Some(Command::Kill { array, id, signal, transport }) => cmd::live::kill(&array, id, &signal, &transport),
        Some(Command::Restart { array, id, transport }) => cmd::live::request(&array, Action::Restart { id }, &transport),
        Some(Command::Fault { array, id, fault, transport }) => cmd::live::fault(&array, id, &fault, &transport),
        Some(Command::Attach(a)) => cmd::live::attach(a),
        Some(Command::Detach { array, id, transport }) => cmd::live::request(&array, Action::Detach { id }, &transport),
        Some(Command::Bench { what }) => bench(what),
        Some(Command::Router { config, listen, connect, set }) => mrfa::router::run(config.as_deref(), &listen, &connect, &set),
        Some(Command::Certs(a)) => cmd::network::certs(a),
        Some(Command::ZenohAcl { modules, hosts }) => cmd::network::zenoh_acl(&modules, hosts),
        Some(Command::Agent(args)) => module_agent::cli::run(args),
        Some(Command::PlantSim(args)) => plant_sim::cli::run(args),
        Some(Command::FloorPlant(args)) => mrfa::floor::run_plant(args),
        Some(Command::FloorAgent(args)) => mrfa::floor::run_agent(args),
        Some(Command::Check(a)) => cmd::analysis::check(a),
        Some(Command::Alloc(a)) => cmd::analysis::alloc(a),
        Some(Command::ReachingLaw(a)) => cmd::analysis::reaching_law(a),
        Some(Command::Plant(a)) => cmd::analysis::plant(a),
        Some(Command::Sim(a)) => cmd::sim::sim(a),
        Some(Command::Report { out, json }) => {
            let r = mrfa::report::paper_report(&out, !json && std::io::IsTerminal::is_terminal(&std::io::stderr()))?;
            emit(json, &r, mrfa::report::describe_report)
        }
    }
}

/// `mrfa bench …`.
fn bench(what: BenchCommand) -> Result<()> {
    match what {
        BenchCommand::Reconfig { seeds, table, json } => mrfa::bench_reconfig::bench_reconfig(seeds, table, json),
        BenchCommand::Payload { seeds, json } => {
            let rows = mrfa::bench_payload::table(seeds)?;
            emit(json, &rows, |rows| mrfa::bench_payload::describe(rows))
        }
        BenchCommand::Failover { signal, kills, run } => {
            let signal = mrfa_shared::events::Signal::parse(&signal).map_err(anyhow::Error::msg)?;
            let opts = mrfa::bench_failover::FailoverOptions { transport: run.transport, signal, kills, realtime: run.realtime.mode };
            mrfa::bench_failover::bench_failover(&opts, run.json).map(|_| ())
        }
        BenchCommand::Loop { modules, rate, ticks, run } => {
            mrfa::bench::bench_loop(modules, rate, ticks, run.json, &run.transport, run.realtime.mode)
        }
    }
}
