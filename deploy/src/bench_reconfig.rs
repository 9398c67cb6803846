//! `mrfa bench reconfig`: the reconfiguration targets of the runtime, measured on real
//! processes in lockstep at 1 kHz (mission-clock numbers, reproducible): SIGKILL and SIGSTOP
//! detection, leader failover, excursions against the no-fault run of the same seed, and the
//! 15 double losses of MRFA-1 (MATH.md §15).

use crate::{files, flight, launcher};
use anyhow::{Context, Result};
use serde::Serialize;
use std::{
    path::{Path, PathBuf},
    sync::{Arc, atomic::AtomicBool},
};

/// One measured case.
#[derive(Debug, Clone, Serialize)]
pub struct Case {
    /// What happened.
    pub case: String,
    /// Seed.
    pub seed: u64,
    /// Detection [ms] (mission time).
    pub detection_ms: Option<f64>,
    /// Failover [ms].
    pub failover_ms: Option<f64>,
    /// max |e_z| in the 2 s after the event [cm].
    pub altitude_cm: f64,
    /// max attitude error in the 2 s after the event [deg].
    pub attitude_deg: f64,
    /// Same window of the no-fault run [cm].
    pub baseline_altitude_cm: f64,
    /// Same window of the no-fault run [deg].
    pub baseline_attitude_deg: f64,
}

/// One double loss.
#[derive(Debug, Clone, Serialize)]
pub struct DoubleLoss {
    /// Model reference point of the coordinator (origin: the paper; com: MATH.md §16).
    pub model: String,
    /// The two modules.
    pub pair: [u16; 2],
    /// What the leader said ("full control", "yaw lost, landing", "uncontrollable …").
    pub control: String,
    /// What MATH.md §15 expects.
    pub expected: String,
    /// The plant logged a crash.
    pub crashed: bool,
    /// max(|φ − φ_d|, |θ − θ_d|) in the 2 s after [deg].
    pub tilt_deg: f64,
}

/// Everything the benchmark measured.
#[derive(Debug, Clone, Serialize)]
pub struct ReconfigReport {
    /// Cases (several seeds each).
    pub cases: Vec<Case>,
    /// The 15 double losses.
    pub double_losses: Vec<DoubleLoss>,
    /// Flight quality through every shipped reconfiguration scenario.
    pub scenarios: Vec<crate::bench_scenarios::ScenarioRow>,
}

const HOVER_EVENTS_AT_S: f64 = 5.0;

/// The hover scenario of the shipped failure scenarios, named `name`, with `events` instead of
/// theirs and, if given, another model (edited as TOML data: [`files::edit_scenario`]).
fn hover_with(events: Vec<toml::Value>, name: &str, model: Option<&str>) -> Result<String> {
    let base = files::SCENARIOS.iter().find(|s| s.0 == "kill-follower").expect("shipped").1;
    let mut edits: Vec<(&[&str], toml::Value)> = vec![(&["name"], name.into()), (&["events"], toml::Value::Array(events))];
    if let Some(m) = model {
        edits.push((&["control", "model"], m.into()));
    }
    files::edit_scenario(base, &edits)
}

/// A `kill` event: `signal` to module `id`'s agent at `t_s`.
fn kill_at(id: u16, signal: &str, t_s: f64) -> toml::Value {
    let mut e = toml::Table::new();
    e.insert("t_s".into(), t_s.into());
    e.insert("kind".into(), "kill".into());
    e.insert("id".into(), i64::from(id).into());
    e.insert("signal".into(), signal.into());
    toml::Value::Table(e)
}

fn kill(id: u16, signal: &str) -> toml::Value {
    kill_at(id, signal, HOVER_EVENTS_AT_S)
}

/// Flies the scenario `text` (written to `dir/NAME.toml`) with `seed` in lockstep into
/// `dir/NAME-SEED` and summarizes it.
pub(crate) fn fly(dir: &Path, name: &str, text: &str, seed: u64) -> Result<(flight::FlySummary, PathBuf, mrfa_shared::scenario::Scenario)> {
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(&file, text)?;
    let sc = mrfa_shared::scenario::Scenario::from_file(&file)?;
    let opts = launcher::FlyOptions {
        scenario: file.display().to_string(),
        array: None,
        instance: Some(format!("bench-{name}-{}", std::process::id())),
        lockstep: true,
        out: Some(dir.join(format!("{name}-{seed}"))),
        seed: Some(seed),
        duration_s: None,
        progress: false,
        transport: Default::default(),
        realtime: Default::default(),
        record: false,
        journal: false,
        hosts: None,
        ground: false,
        ground_listen: None,
        view: None,
    };
    let run = launcher::fly(&opts, Arc::new(AtomicBool::new(false))).with_context(|| format!("flying {name}"))?;
    Ok((flight::summarize(&run, &sc, true)?, run.out.clone(), sc))
}

/// Worst excursion of a no-fault run in the 2 s after `t_s`, measured as the flight summary
/// measures events ([`flight::tracked`], in flight only): (altitude m, attitude deg).
fn window(run_dir: &Path, sc: &mrfa_shared::scenario::Scenario, t_s: f64) -> Result<(f64, f64)> {
    let truth = flight::read_truth(&run_dir.join("truth.csv"))?;
    let array = files::load_array(&sc.array)?;
    let centre = array.module(4).map(|m| m.cell.centre_m(array.params.side_m)).unwrap_or_default();
    let (mut z, mut a) = (0.0f64, 0.0f64);
    for t in flight::tracked(&truth, sc, centre).iter().filter(|t| t.in_flight && t.t_s >= t_s && t.t_s <= t_s + 2.0) {
        z = z.max(t.error[0]);
        a = a.max(t.error[1].max(t.error[2]).max(t.error[3]).to_degrees());
    }
    Ok((z, a))
}

/// What MATH.md §15 expects for the loss of `pair` in MRFA-1.
pub fn expected_double_loss(pair: [u16; 2]) -> &'static str {
    const FULL: [[u16; 2]; 6] = [[1, 4], [1, 6], [2, 3], [2, 5], [3, 6], [4, 5]];
    const NONE: [[u16; 2]; 2] = [[1, 2], [5, 6]];
    if FULL.contains(&pair) {
        "full control"
    } else if NONE.contains(&pair) {
        "uncontrollable"
    } else {
        "yaw lost, landing"
    }
}

/// Runs the benchmark; `seeds` runs per case; `table_only`: the scenario table alone.
pub fn bench_reconfig(seeds: u64, table_only: bool, json: bool) -> Result<()> {
    let dir = PathBuf::from(format!("runs/bench-reconfig-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    if table_only {
        let rows = crate::bench_scenarios::table(&dir, seeds, !json)?;
        std::fs::write(dir.join("table.json"), serde_json::to_string_pretty(&rows)?)?;
        if json {
            println!("{}", serde_json::to_string_pretty(&rows)?);
        } else {
            print!("{}", crate::bench_scenarios::describe(&rows));
            println!("folder {}", dir.display());
        }
        return Ok(());
    }
    let mut cases = Vec::new();
    let resume_s = HOVER_EVENTS_AT_S + 0.3;
    let plans: [(&str, Vec<toml::Value>); 4] = [
        ("SIGKILL follower #1", vec![kill(1, "KILL")]),
        ("SIGSTOP follower #1 (300 ms)", vec![kill(1, "STOP"), kill_at(1, "CONT", resume_s)]),
        ("SIGKILL leader #4", vec![kill(4, "KILL")]),
        ("SIGSTOP leader #4 (300 ms)", vec![kill(4, "STOP"), kill_at(4, "CONT", resume_s)]),
    ];
    for seed in 1..=seeds {
        // The no-fault run of the same seed: the envelope the faults are compared with.
        let (_, base_dir, base_sc) = fly(&dir, "baseline", &hover_with(Vec::new(), "baseline", None)?, seed)?;
        let (bz, ba) = window(&base_dir, &base_sc, HOVER_EVENTS_AT_S)?;
        for (i, (what, events)) in plans.iter().enumerate() {
            let name = format!("case{i}");
            let (s, _, _) = fly(&dir, &name, &hover_with(events.clone(), &name, None)?, seed)?;
            let e = s.events.first().context("no event recorded")?;
            if !json {
                eprintln!("  seed {seed}: {what}: detection {:?} ms, failover {:?} ms", e.detection_ms, e.failover_ms);
            }
            cases.push(Case {
                case: what.to_string(),
                seed,
                detection_ms: e.detection_ms,
                failover_ms: e.failover_ms,
                altitude_cm: e.max_altitude_excursion_m * 100.0,
                attitude_deg: e.max_attitude_excursion_deg,
                baseline_altitude_cm: bz * 100.0,
                baseline_attitude_deg: ba,
            });
        }
    }
    let mut double_losses = Vec::new();
    for (model, a, b) in ["origin", "com"].into_iter().flat_map(|m| (1..=6u16).flat_map(move |a| ((a + 1)..=6).map(move |b| (m, a, b)))) {
        {
            let name = format!("pair{a}{b}-{model}");
            let text = hover_with(vec![kill(a, "KILL"), kill(b, "KILL")], &name, Some(model))?;
            let (s, _, _) = fly(&dir, &name, &text, 1)?;
            let control = s.events.iter().rev().find_map(|e| e.control.clone()).unwrap_or_else(|| "-".into());
            let tilt = s.events.iter().map(|e| e.max_tilt_excursion_deg).fold(0.0, f64::max);
            if !json {
                eprintln!("  {model} model, #{a} + #{b}: {control}");
            }
            double_losses.push(DoubleLoss {
                model: model.into(),
                pair: [a, b],
                control,
                expected: expected_double_loss([a, b]).into(),
                crashed: s.crashed,
                tilt_deg: tilt,
            });
        }
    }
    let scenarios = crate::bench_scenarios::table(&dir, seeds, !json)?;
    let report = ReconfigReport { cases, double_losses, scenarios };
    std::fs::write(dir.join("bench.json"), serde_json::to_string_pretty(&report)?)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    print!("{}", describe(&report));
    println!("folder {}", dir.display());
    Ok(())
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The report as Markdown tables (medians over seeds, and the worst).
pub fn describe(r: &ReconfigReport) -> String {
    let mut t = String::from(
        "| MRFA-1 hovering at 2 m, lockstep 1 kHz | detection ms (median / max) | failover ms (median / max) | Δ altitude cm (worst) | Δ attitude ° (worst) |\n|---|---|---|---|---|\n",
    );
    let mut names: Vec<&str> = Vec::new();
    for c in &r.cases {
        if !names.contains(&c.case.as_str()) {
            names.push(&c.case);
        }
    }
    for n in names {
        let cs: Vec<&Case> = r.cases.iter().filter(|c| c.case == n).collect();
        let det: Vec<f64> = cs.iter().filter_map(|c| c.detection_ms).collect();
        let fo: Vec<f64> = cs.iter().filter_map(|c| c.failover_ms).collect();
        let dz = cs.iter().map(|c| c.altitude_cm - c.baseline_altitude_cm).fold(f64::NEG_INFINITY, f64::max);
        let da = cs.iter().map(|c| c.attitude_deg - c.baseline_attitude_deg).fold(f64::NEG_INFINITY, f64::max);
        let pair = |v: &[f64]| {
            if v.is_empty() {
                "-".to_string()
            } else {
                format!("{:.0} / {:.0}", median(v.to_vec()), v.iter().fold(0.0f64, |a, &b| a.max(b)))
            }
        };
        t += &format!("| {n} | {} | {} | {dz:+.2} | {da:+.2} |\n", pair(&det), pair(&fo));
    }
    t += "\n| model | lost pair | leader says | MATH.md §15 | crash | tilt ° (2 s) |\n|---|---|---|---|---|---|\n";
    for d in &r.double_losses {
        let agrees = d.control.starts_with(&d.expected);
        t += &format!(
            "| {} | #{} + #{} | {}{} | {} | {} | {:.2} |\n",
            d.model,
            d.pair[0],
            d.pair[1],
            d.control,
            if agrees { "" } else { " ≠" },
            d.expected,
            if d.crashed { "yes" } else { "no" },
            d.tilt_deg
        );
    }
    t += "\n";
    t += &crate::bench_scenarios::describe(&r.scenarios);
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use mrfa_shared::{model::ModelKind, scenario::Scenario};

    #[test]
    fn a_case_is_the_shipped_hover_with_its_own_events_name_and_model() {
        let text = hover_with(vec![kill(4, "STOP"), kill_at(4, "CONT", 5.3)], "case3", Some("com")).unwrap();
        let sc = Scenario::from_str(&text, "case3.toml").unwrap();
        assert_eq!(sc.name, "case3");
        assert_eq!(sc.control.model, ModelKind::Com);
        let times: Vec<f64> = sc.events.iter().map(|e| e.t_s).collect();
        assert_eq!(times, [5.0, 5.3], "the shipped kill at 5 s is replaced, not kept");
        let baseline = Scenario::from_str(&hover_with(Vec::new(), "baseline", None).unwrap(), "baseline.toml").unwrap();
        assert!(baseline.events.is_empty());
        assert_eq!(baseline.control.model, ModelKind::Origin);
    }
}
