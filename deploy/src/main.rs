//! `mrfa`: check arrays, allocate, simulate, reproduce the paper, plot.
//! With no arguments it runs the embedded default: MRFA-1 flies the flagship scenario as 7 processes.
//! The command line is `args.rs`; this file dispatches to the `mrfa` library.

use anyhow::{Context, Result, bail};
use array_coordinator::control::laws::{QKind, RKind, ReachingGains};
use clap::Parser;
use mrfa::{analysis, files, plots, sim};
use mrfa_shared::transport::any::TransportArgs;
use mrfa_shared::{ModuleId, events::Action, scenario::Environment};
use serde::Serialize;
use std::io::IsTerminal;

mod args;
use args::*;

fn live(array: &str, action: Action, transport: &TransportArgs) -> Result<()> {
    let answer = mrfa::live::request(array, &action, transport)?;
    println!("{answer}");
    Ok(())
}

fn emit<T: Serialize>(json: bool, value: &T, human: impl FnOnce(&T) -> String) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(value)?);
    } else {
        print!("{}", human(value));
    }
    Ok(())
}

fn fmt_row(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x:>9.4}")).collect::<Vec<_>>().join(" ")
}

/// Counts heap allocations (`mrfa bench loop` reports them per tick; the hidden plant and agent roles run in this binary).
#[global_allocator]
static ALLOC: mrfa_shared::alloc_count::CountingAlloc = mrfa_shared::alloc_count::CountingAlloc;

fn main() {
    if let Err(e) = run(Cli::parse()) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        None => mrfa::commands::default_flight(),
        Some(Command::Fly {
            scenario,
            array,
            name,
            transport,
            lockstep,
            seed,
            out,
            json,
            no_record,
            no_journal,
            hosts,
            realtime,
            observe,
        }) => {
            let progress = !json && std::io::stderr().is_terminal();
            let opts = mrfa::launcher::FlyOptions {
                scenario,
                array,
                instance: name,
                lockstep,
                out,
                seed,
                duration_s: None,
                progress,
                transport,
                hosts,
                realtime: realtime.mode,
                record: !no_record,
                journal: !no_journal,
                ground: true,
                ground_listen: observe.ground_listen,
                view: observe.view,
            };
            let lab = opts.hosts.as_deref().and_then(|p| p.to_str()).and_then(|s| s.strip_prefix("netns:")).map(str::to_string);
            match lab {
                Some(k) => {
                    let k: usize = k.parse().map_err(|_| anyhow::anyhow!("--hosts netns:{k}: expected a number of hosts, e.g. netns:3"))?;
                    mrfa::netns::fly(&opts, k, json)
                }
                None => mrfa::commands::fly(&opts, json),
            }
        }
        Some(Command::Up { array, scenario, name, transport, out, realtime, observe }) => {
            let opts = mrfa::launcher::FlyOptions {
                scenario,
                array: Some(array),
                instance: name,
                lockstep: false,
                out,
                seed: None,
                duration_s: Some(f64::INFINITY),
                progress: std::io::stderr().is_terminal(),
                transport,
                hosts: None,
                realtime: realtime.mode,
                record: false,
                journal: false,
                ground: true,
                ground_listen: observe.ground_listen,
                view: observe.view,
            };
            mrfa::commands::fly(&opts, false)
        }
        Some(Command::Status { array, json, transport }) => mrfa::commands::status(&array, json, &transport),
        Some(Command::Echo { array, channel, count, duration, ground, transport }) => {
            let transport = ground.or(transport);
            mrfa::echo::echo(&array, &channel, count, duration, &transport)
        }
        Some(Command::View { array, listen, endpoint_file, ground, transport }) => {
            mrfa::recording::view::view(&array, &listen, &ground.or(transport), endpoint_file.as_deref())
        }
        Some(Command::Replay { run_dir, gains, controller, json }) => {
            let overrides = module_agent::replay::Overrides {
                gains: gains.as_deref().map(files::load_gains).transpose()?,
                controller: controller.map(Into::into),
            };
            let unchanged = overrides.gains.is_none() && overrides.controller.is_none();
            let summary = mrfa::replay::replay(&run_dir, &overrides)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&summary)?);
            } else {
                mrfa::replay::print(&summary);
            }
            if unchanged && !summary.identical {
                std::process::exit(2);
            }
            Ok(())
        }
        Some(Command::Record { array, out, duration, report, ground, transport }) => {
            let transport = ground.or(transport);
            mrfa::recording::record::record(&array, &out, duration, &transport, report.as_deref()).map(|_| ())
        }
        Some(Command::Kill { array, id, signal, transport }) => {
            let signal = mrfa_shared::events::Signal::parse(&signal).map_err(anyhow::Error::msg)?;
            live(&array, Action::Kill { id, signal }, &transport)
        }
        Some(Command::Restart { array, id, transport }) => live(&array, Action::Restart { id }, &transport),
        Some(Command::Fault { array, id, fault, transport }) => {
            let fault = mrfa_shared::events::FaultSpec::parse(&fault).map_err(|e| anyhow::anyhow!("{e}"))?;
            live(&array, Action::Fault { id, fault }, &transport)
        }
        Some(Command::Attach { array, id, cell, hand, transport }) => {
            let parsed: Vec<i32> = cell.split(',').map(|x| x.trim().parse()).collect::<Result<_, _>>().unwrap_or_default();
            let [q, r] = parsed[..] else { bail!("--cell {cell:?}: expected Q,R (two integers, e.g. -1,1)") };
            let hand = mrfa_shared::Hand::parse(&hand).with_context(|| format!("--hand {hand:?}: expected cw or ccw"))?;
            live(&array, Action::Attach { spec: mrfa_shared::ModuleSpec { id, cell: mrfa_shared::Cell::new(q, r), hand } }, &transport)
        }
        Some(Command::Detach { array, id, transport }) => live(&array, Action::Detach { id }, &transport),
        Some(Command::Bench { what: BenchCommand::Reconfig { seeds, table, json } }) => {
            mrfa::bench_reconfig::bench_reconfig(seeds, table, json)
        }
        Some(Command::Bench { what: BenchCommand::Payload { seeds, json } }) => {
            let rows = mrfa::bench_payload::table(seeds)?;
            emit(json, &rows, |rows| mrfa::bench_payload::describe(rows))
        }
        Some(Command::Bench { what: BenchCommand::Failover { signal, kills, run } }) => {
            let signal = mrfa_shared::events::Signal::parse(&signal).map_err(anyhow::Error::msg)?;
            let opts = mrfa::bench_failover::FailoverOptions { transport: run.transport, signal, kills, realtime: run.realtime.mode };
            mrfa::bench_failover::bench_failover(&opts, run.json).map(|_| ())
        }
        Some(Command::Bench { what: BenchCommand::Loop { modules, rate, ticks, run } }) => {
            mrfa::bench::bench_loop(modules, rate, ticks, run.json, &run.transport, run.realtime.mode)
        }
        Some(Command::Router { config, listen, connect, set }) => mrfa::router::run(config.as_deref(), &listen, &connect, &set),
        Some(Command::Certs { out, router, modules, client }) => {
            let mut routers = Vec::new();
            for r in &router {
                let (name, addrs) = r.split_once('=').with_context(|| format!("--router {r:?}: expected NAME=ADDRESS,ADDRESS"))?;
                routers.push((name, addrs.split(',').map(str::to_string).collect::<Vec<_>>()));
            }
            let mut clients: Vec<String> =
                mrfa::router::parse_ids(&modules)?.iter().map(|&i| mrfa_shared::transport::acl::module_cn(i)).collect();
            clients.extend(if client.is_empty() { vec!["plant".into(), "launcher".into(), "ground-station".into()] } else { client });
            let names: Vec<&str> = clients.iter().map(String::as_str).collect();
            mrfa::certs::Pki::new(&out, &routers, &names)?;
            println!("wrote ca.pem and {} certificates to {}", routers.len() + names.len(), out.display());
            Ok(())
        }
        Some(Command::ZenohAcl { modules, hosts }) => {
            let ids = mrfa::router::parse_ids(&modules)?;
            println!("{}", serde_json::to_string_pretty(&mrfa_shared::transport::acl::access_control(&ids, hosts))?);
            Ok(())
        }
        Some(Command::Verify { run, json }) => {
            let v = mrfa::verify::verify(&run)?;
            emit(json, &v, |v| mrfa::verify::describe(v, 20))?;
            if !v.ok {
                anyhow::bail!("{}: {} invariant violation(s)", run.display(), v.violations.len());
            }
            Ok(())
        }
        Some(Command::Agent(args)) => module_agent::cli::run(args),
        Some(Command::PlantSim(args)) => plant_sim::cli::run(args),
        Some(Command::Check { array, origin, model, json }) => {
            let a = files::load_array(&array)?;
            let r = analysis::check(&a, origin, model.into())?;
            emit(json, &r, |r| {
                let mut s = format!("array {} ({} modules), origin #{}, model {:?}\n", r.array, r.modules.len(), r.origin, r.model);
                s += &format!(
                    "mass {:.3} kg, rank(B_e1) = {}, cond = {:.2}, ACAI = {}\n",
                    r.mass_kg,
                    r.rank,
                    r.cond,
                    r.acai.map_or("n/a".into(), |a| format!("{a:.4}"))
                );
                s += "inertia about the reference point [kg m²]:\n";
                for row in &r.inertia_about_origin {
                    s += &format!("  {}\n", fmt_row(row));
                }
                s += &format!(
                    "modules:  {}\n",
                    r.modules.iter().map(|m| format!("#{} {} {}", m.id, m.cell, m.hand)).collect::<Vec<_>>().join(", ")
                );
                s += "B_e1:\n";
                for row in &r.b_e1 {
                    s += &format!("  {}\n", fmt_row(row));
                }
                s += &format!("hover u:  {}\n", fmt_row(&r.hover_u));
                s
            })
        }
        Some(Command::Alloc { array, wrench, origin, failed, stuck, bounded, json }) => {
            if wrench.len() != 4 {
                bail!("--wrench takes 4 comma-separated values TZ,TX,TY,TZ; got {}", wrench.len());
            }
            let a = files::load_array(&array)?;
            let stuck = stuck
                .iter()
                .map(|s| {
                    let (id, u) = s.split_once('=').with_context(|| format!("--stuck {s:?}: expected ID=U"))?;
                    Ok((
                        id.trim().parse::<ModuleId>().with_context(|| format!("--stuck {s:?}: bad module id"))?,
                        u.trim().parse::<f64>().with_context(|| format!("--stuck {s:?}: bad value"))?,
                    ))
                })
                .collect::<Result<Vec<_>>>()?;
            let r = analysis::alloc(&a, [wrench[0], wrench[1], wrench[2], wrench[3]], origin, &failed, &stuck, bounded)?;
            emit(json, &r, |r| {
                format!(
                    "ids:        {}\nu:          {}\nunattained: {}\nmethod {:?}, (12) saturated: {}, ACAI {}\n",
                    r.ids.iter().map(|i| format!("{i:>9}")).collect::<Vec<_>>().join(" "),
                    fmt_row(&r.u),
                    fmt_row(&r.unattained),
                    r.method,
                    r.saturated,
                    r.acai.map_or("n/a".into(), |a| format!("{a:.4}"))
                )
            })
        }
        Some(Command::ReachingLaw { k1, k2, k3, p, lambda, mu, dbar, delta, json }) => {
            for (name, v) in [("k1", k1), ("k2", k2), ("k3", k3), ("p", p), ("lambda", lambda), ("mu", mu), ("dbar", dbar)] {
                if !v.is_finite() || v < 0.0 {
                    bail!("--{name} {v} must be finite and >= 0");
                }
            }
            if p <= 1.0 || !(0.0..1.0).contains(&lambda) || !(mu > 0.0 && mu <= 1.0) || k1 <= 0.0 {
                bail!("need --p > 1, --lambda in (0,1), --mu in (0,1], --k1 > 0 (got p {p}, lambda {lambda}, mu {mu}, k1 {k1})");
            }
            let g = ReachingGains { k1, k2, k3, p, lambda, mu, q_kind: QKind::Switching, r_kind: RKind::Exponential };
            let r = analysis::reaching_law(&g, dbar, delta)?;
            emit(json, &r, |r| {
                let mut s = format!("T_max (22) = {:.5} s (dbar {}, delta {})\n", r.tmax_s, r.dbar, r.delta);
                for run in &r.runs {
                    s += &format!("  x0 = {:>5}: reaches 0 at {}\n", run.x0, run.t_reach_s.map_or("never".into(), |t| format!("{t:.4} s")));
                }
                s
            })
        }
        Some(Command::Sim { array, scenario, swarm: true, seed, count, trace, json, .. }) => {
            let setup = mrfa::swarm::SwarmSetup::load(array.as_deref().unwrap_or("mrfa-1"), scenario.as_deref())?;
            let first = seed.unwrap_or(0);
            let failed = if count <= 1 {
                let (o, lines) = mrfa::swarm::run_seed(&setup, first, trace);
                let failed = !o.failures().is_empty();
                emit(json, &o, |o| mrfa::swarm::sweep::describe(o, &lines))?;
                failed
            } else {
                let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
                let all = mrfa::swarm::sweep::sweep(&setup, first..first + count, threads);
                let failed = all.iter().any(|o| !o.failures().is_empty());
                emit(json, &all, |all| mrfa::swarm::sweep::describe_sweep(all))?;
                failed
            };
            if failed {
                bail!("the swarm broke a property (above); the replay command reproduces it");
            }
            Ok(())
        }
        Some(Command::Sim { array, scenario, controller, seed, plant, model, estimator, out, json, .. }) => {
            let sc = files::load_scenario(scenario.as_deref().unwrap_or("flyable"))?;
            let a = files::load_array(array.as_deref().unwrap_or(&sc.array))?;
            let gains = files::load_gains(&sc.control.gains)?;
            let mut setup = sim::SimSetup::new(a, sc, gains);
            if let Some(c) = controller {
                setup.controller = c.into();
            }
            if let Some(s) = seed {
                setup.seed = s;
            }
            if let Some(p) = plant {
                setup.plant = p.into();
            }
            if let Some(m) = model {
                setup.model = m.into();
            }
            if let Some(e) = estimator {
                setup.scenario.control.estimator.enabled = e == OnOff::On;
            }
            let run = mrfa::report::run_with_progress(&setup, !json && std::io::stderr().is_terminal())?;
            if let Some(dir) = &out {
                std::fs::create_dir_all(dir).with_context(|| format!("failed to create {}", dir.display()))?;
                sim::write_csv(&run, &dir.join("trajectory.csv"))?;
                sim::write_estimates(&run, &dir.join("estimate.csv"))?;
                plots::sim_plots(&run, dir, setup.array.params.gravity_m_s2)?;
                std::fs::write(dir.join("summary.json"), serde_json::to_string_pretty(&run.summary)?)?;
            }
            emit(json, &run.summary, |s| mrfa::report::describe(s, out.as_deref()))
        }
        Some(Command::Plant { array, commands, duration, height, motor_tau, json }) => {
            let a = files::load_array(&array)?;
            let file = commands.display().to_string();
            let text = std::fs::read_to_string(&commands).with_context(|| format!("failed to read {file}"))?;
            let rows = analysis::parse_commands(&text, &file, a.modules.len())?;
            if !(motor_tau.is_finite() && motor_tau >= 0.0) {
                bail!("--motor-tau {motor_tau} must be finite and >= 0");
            }
            let env = Environment { motor_tau_s: motor_tau, ..Environment::default() };
            let r = analysis::plant(&a, &rows, duration, height, env)?;
            emit(json, &r, |r| {
                let last = r.samples.last().expect("at least one sample");
                format!(
                    "CoM in the array frame: ({:.4}, {:.4}) m\nafter {:.3} s: CoM at ({:.4}, {:.4}, {:.4}) m, q = [{:.5}, {:.5}, {:.5}, {:.5}], rates ({:.4}, {:.4}, {:.4}) rad/s\n",
                    r.com_in_array_m[0],
                    r.com_in_array_m[1],
                    last.t,
                    last.com_pos_m[0],
                    last.com_pos_m[1],
                    last.com_pos_m[2],
                    last.quat_wxyz[0],
                    last.quat_wxyz[1],
                    last.quat_wxyz[2],
                    last.quat_wxyz[3],
                    last.rate_rad_s[0],
                    last.rate_rad_s[1],
                    last.rate_rad_s[2]
                )
            })
        }
        Some(Command::Report { out, json }) => {
            let r = mrfa::report::paper_report(&out, !json && std::io::stderr().is_terminal())?;
            emit(json, &r, mrfa::report::describe_report)
        }
    }
}
