//! `mrfa sim`: a scenario in one process, or with --swarm the deterministic swarm.

use super::emit;
use crate::args::{OnOff, SimArgs};
use anyhow::{Context, Result, bail};
use mrfa::{files, plots, sim};
use std::io::IsTerminal;

/// `mrfa sim`.
pub fn sim(a: SimArgs) -> Result<()> {
    if a.swarm {
        return swarm(a);
    }
    let sc = files::load_scenario(a.scenario.as_deref().unwrap_or("flyable"))?;
    let array = files::load_array(a.array.as_deref().unwrap_or(&sc.array))?;
    let gains = files::load_gains(&sc.control.gains)?;
    let mut setup = sim::SimSetup::new(array, sc, gains);
    if let Some(c) = a.controller {
        setup.controller = c.into();
    }
    if let Some(s) = a.seed {
        setup.seed = s;
    }
    if let Some(p) = a.plant {
        setup.plant = p.into();
    }
    if let Some(m) = a.model {
        setup.model = m.into();
    }
    if let Some(e) = a.estimator {
        setup.scenario.control.estimator.enabled = e == OnOff::On;
    }
    let run = mrfa::report::run_with_progress(&setup, !a.json && std::io::stderr().is_terminal())?;
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("failed to create {}", dir.display()))?;
        sim::write_csv(&run, &dir.join("trajectory.csv"))?;
        sim::write_estimates(&run, &dir.join("estimate.csv"))?;
        plots::sim_plots(&run, dir, setup.array.params.gravity_m_s2)?;
        std::fs::write(dir.join("summary.json"), serde_json::to_string_pretty(&run.summary)?)?;
    }
    emit(a.json, &run.summary, |s| mrfa::report::describe(s, a.out.as_deref()))
}

/// `mrfa sim --swarm`: one seed (with --trace, every event), or a sweep of --count seeds.
fn swarm(a: SimArgs) -> Result<()> {
    let setup = mrfa::swarm::SwarmSetup::load(a.array.as_deref().unwrap_or("mrfa-1"), a.scenario.as_deref())?;
    let first = a.seed.unwrap_or(0);
    let failed = if a.count <= 1 {
        let (o, lines) = mrfa::swarm::run_seed(&setup, first, a.trace);
        emit(a.json, &o, |o| mrfa::swarm::sweep::describe(o, &lines))?;
        !o.failures().is_empty()
    } else {
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let all = mrfa::swarm::sweep::sweep(&setup, first..first + a.count, threads);
        emit(a.json, &all, |all| mrfa::swarm::sweep::describe_sweep(all))?;
        all.iter().any(|o| !o.failures().is_empty())
    };
    if failed {
        bail!("the swarm broke a property (above); the replay command reproduces it");
    }
    Ok(())
}
