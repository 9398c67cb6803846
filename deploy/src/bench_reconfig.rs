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
}

const HOVER_EVENTS_AT_S: f64 = 5.0;

/// The hover scenario of the shipped failure scenarios with `events` instead of theirs.
fn hover_with(events: &str, name: &str) -> String {
    let base = files::SCENARIOS.iter().find(|s| s.0 == "kill-follower").expect("shipped").1;
    let head = &base[..base.find("[[events]]").unwrap_or(base.len())];
    format!("{}\n{events}", head.replace("name = \"kill-follower\"", &format!("name = \"{name}\"")))
}

fn kill(id: u16, signal: &str) -> String {
    format!("[[events]]\nt_s = {HOVER_EVENTS_AT_S}\nkind = \"kill\"\nid = {id}\nsignal = \"{signal}\"\n\n")
}

fn fly(dir: &Path, name: &str, text: &str, seed: u64) -> Result<(flight::FlySummary, PathBuf, mrfa_shared::scenario::Scenario)> {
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
        hosts: None,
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

/// Runs the benchmark; `seeds` runs per case.
pub fn bench_reconfig(seeds: u64, json: bool) -> Result<()> {
    let dir = PathBuf::from(format!("runs/bench-reconfig-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let mut cases = Vec::new();
    let plans: [(&str, String); 4] = [
        ("SIGKILL follower #1", kill(1, "KILL")),
        ("SIGSTOP follower #1 (300 ms)", format!("{}{}", kill(1, "STOP"), kill(1, "CONT").replace("t_s = 5", "t_s = 5.3"))),
        ("SIGKILL leader #4", kill(4, "KILL")),
        ("SIGSTOP leader #4 (300 ms)", format!("{}{}", kill(4, "STOP"), kill(4, "CONT").replace("t_s = 5", "t_s = 5.3"))),
    ];
    for seed in 1..=seeds {
        // The no-fault run of the same seed: the envelope the faults are compared with.
        let (_, base_dir, base_sc) = fly(&dir, "baseline", &hover_with("", "baseline"), seed)?;
        let (bz, ba) = window(&base_dir, &base_sc, HOVER_EVENTS_AT_S)?;
        for (i, (what, events)) in plans.iter().enumerate() {
            let name = format!("case{i}");
            let (s, _, _) = fly(&dir, &name, &hover_with(events, &name), seed)?;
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
            let text = hover_with(&format!("{}{}", kill(a, "KILL"), kill(b, "KILL")), &name)
                .replace("model = \"origin\"", &format!("model = \"{model}\""));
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
    let report = ReconfigReport { cases, double_losses };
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
    t
}
