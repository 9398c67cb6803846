//! `mrfa bench loop`: tick latency of the real runtime (plant publishes tick k → plant holds
//! every setpoint of tick k) and, in the same command, the same hops over the bare transport
//! (iceoryx2, or Zenoh through the same hub) with the same processes and payload sizes (the
//! physical floor); CPU time of all processes.

use crate::{files, launcher};
use anyhow::{Context, Result, bail};
use mrfa_shared::{Hand, ModuleSpec, model::ArrayModel, params::ModuleParams, transport::any::TransportArgs};
use plant_sim::tick_latency::fmt_us;
use serde::Serialize;
use std::collections::BTreeMap;
use std::{
    path::{Path, PathBuf},
    sync::{Arc, atomic::AtomicBool},
};

/// Percentiles [µs] over every tick, ticks never answered ranked infinitely late
/// (plant-sim/src/tick_latency.rs): null when the rank lands on one of those.
#[derive(Debug, Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: Option<f64>,
    /// 99th percentile.
    pub p99: Option<f64>,
    /// Largest.
    pub max: Option<f64>,
}

impl Percentiles {
    fn of(plant_json: &serde_json::Value) -> Self {
        let g = |k: &str| plant_json[k].as_f64();
        Self { p50: g("latency_p50_us"), p99: g("latency_p99_us"), max: g("latency_max_us") }
    }
}

/// `mrfa bench loop --json`.
#[derive(Debug, Serialize)]
pub struct LoopReport {
    /// Transport (iceoryx2 or zenoh).
    pub transport: &'static str,
    /// Modules (agent processes).
    pub modules: usize,
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// Ticks flown.
    pub ticks: u64,
    /// The runtime's tick latency.
    pub tick_latency_us: Percentiles,
    /// The bare-transport floor of the same hops.
    pub floor_latency_us: Percentiles,
    /// p50 over p50 (null when either is undefined).
    pub ratio_to_floor: Option<f64>,
    /// Ticks of the runtime that missed their deadline (late or never answered).
    pub deadline_misses: u64,
    /// Of those, ticks some agent never answered.
    pub ticks_unanswered: u64,
    /// The floor's deadline misses, as a fraction of its ticks.
    pub floor_deadline_miss_fraction: f64,
    /// Fraction of ticks that missed.
    pub deadline_miss_fraction: f64,
    /// Cores the runtime's processes used over their ticks after the warm-up: the sum over the
    /// processes of process CPU time over wall time, each over its own window
    /// ([`mrfa_shared::cpu_window`]); null when no process measured one.
    pub cpu_cores: Option<f64>,
    /// Same for the floor run.
    pub floor_cpu_cores: Option<f64>,
    /// Times the runtime's processes were woken (voluntary context switches) per tick over the
    /// same windows, all processes together ([`mrfa_shared::cpu_window`]).
    pub wakeups_per_tick: Option<f64>,
    /// Same for the floor run.
    pub floor_wakeups_per_tick: Option<f64>,
    /// The real-time scheduling the runtime's processes were granted (distinct answers).
    pub realtime: Vec<String>,
    /// Heap allocations per tick and process after a warm-up, by role: `plant`, `leader` (the
    /// agent while it leads), `follower` (an agent while it follows, averaged over them). The
    /// whole process's allocations, transport threads included ([`mrfa_shared::alloc_count`]).
    pub allocations_per_tick: BTreeMap<String, f64>,
}

/// Cores used by the processes of `reports` over their steady-state windows (None: none measured).
pub fn cpu_cores(reports: &[mrfa_shared::transport::DropReport]) -> Option<f64> {
    mrfa_shared::cpu_window::cores_of(reports.iter().filter_map(|r| r.cpu.as_ref()))
}

/// Allocations per tick by role, from the processes' reports (their sums over processes).
pub fn allocations_per_tick(reports: &[mrfa_shared::transport::DropReport]) -> BTreeMap<String, f64> {
    let mut sums: BTreeMap<String, mrfa_shared::alloc_count::TickAllocations> = BTreeMap::new();
    for (role, a) in reports.iter().flat_map(|r| r.allocations.iter()) {
        let s = sums.entry(role.clone()).or_default();
        s.ticks += a.ticks;
        s.allocations += a.allocations;
    }
    sums.into_iter().filter_map(|(role, a)| a.per_tick().map(|v| (role, v))).collect()
}

/// A compact hexagonal blob of `n` modules with alternating spins, rank 4.
fn blob_array(n: usize) -> Result<String> {
    let cells = mrfa_shared::lattice::hex_blob(n);
    let specs: Vec<ModuleSpec> = cells
        .iter()
        .enumerate()
        .map(|(i, &cell)| ModuleSpec { id: i as u16 + 1, cell, hand: if i % 2 == 0 { Hand::Cw } else { Hand::Ccw } })
        .collect();
    ArrayModel::new(&specs, &ModuleParams::default(), 1, Default::default()).context("generated blob is not controllable")?;
    let mut t = format!("name = \"blob-{n}\"\n");
    for m in &specs {
        t += &format!("\n[[modules]]\nid = {}\ncell = [{}, {}]\nhand = \"{}\"\n", m.id, m.cell.q, m.cell.r, m.hand);
    }
    Ok(t)
}

/// Writes the array (MRFA-1, hex-19 or a generated blob of `modules`) and the hover scenario at
/// `rate` for `ticks` into `dir`; returns their paths.
fn write_inputs(dir: &Path, modules: usize, rate: f64, ticks: u64) -> Result<(PathBuf, PathBuf)> {
    std::fs::create_dir_all(dir)?;
    let array_text = match modules {
        6 => files::ARRAYS.iter().find(|a| a.0 == "mrfa-1").unwrap().1.to_string(),
        19 => files::ARRAYS.iter().find(|a| a.0 == "hex-19").unwrap().1.to_string(),
        n => blob_array(n)?,
    };
    let array = dir.join("array.toml");
    std::fs::write(&array, array_text)?;
    let duration = ticks as f64 / rate;
    let hover = files::SCENARIOS.iter().find(|s| s.0 == "hover").unwrap().1;
    let scenario_text = files::edit_scenario(hover, &[(&["duration_s"], duration.into()), (&["control", "rate_hz"], rate.into())])?;
    let scenario = dir.join("scenario.toml");
    std::fs::write(&scenario, scenario_text)?;
    Ok((array, scenario))
}

/// The report as a table for people.
fn describe(r: &LoopReport, dir: &Path) -> String {
    use std::fmt::Write as _;
    let mut t = String::new();
    writeln!(t, "| {} modules at {} Hz, {} ticks | p50 µs | p99 µs | max µs |", r.modules, r.rate_hz, r.ticks)
        .expect("writing to a String");
    writeln!(t, "|---|---|---|---|").expect("writing to a String");
    let figure = |c: Option<f64>| c.map_or_else(|| "unmeasured".to_string(), |c| format!("{c:.2}"));
    let row = |label: &str, p: &Percentiles| format!("| {label} | {} | {} | {} |", fmt_us(p.p50), fmt_us(p.p99), fmt_us(p.max));
    writeln!(t, "{}", row("runtime (plant → agents → leader → agents → plant)", &r.tick_latency_us)).expect("writing to a String");
    writeln!(t, "{}", row(&format!("bare {} floor, same hops and payloads", r.transport), &r.floor_latency_us))
        .expect("writing to a String");
    writeln!(
        t,
        "wall clock; ratio to floor (p50) {}; deadline misses {} ({:.2} %, {} never answered; floor {:.2} %); CPU over the ticks after {} {} cores (floor {}), wake-ups a tick {} (floor {}); realtime {}; folder {}",
        r.ratio_to_floor.map_or_else(|| "undefined".to_string(), |v| format!("{v:.2}")),
        r.deadline_misses,
        100.0 * r.deadline_miss_fraction,
        r.ticks_unanswered,
        100.0 * r.floor_deadline_miss_fraction,
        mrfa_shared::cpu_window::WARMUP_TICKS,
        figure(r.cpu_cores),
        figure(r.floor_cpu_cores),
        figure(r.wakeups_per_tick),
        figure(r.floor_wakeups_per_tick),
        r.realtime.join(" / "),
        dir.display()
    ).expect("writing to a String");
    let allocs: Vec<String> = r.allocations_per_tick.iter().map(|(role, v)| format!("{role} {v:.2}")).collect();
    writeln!(
        t,
        "heap allocations per tick and process after {} ticks (transport threads included): {}",
        mrfa_shared::cpu_window::WARMUP_TICKS,
        allocs.join(", ")
    )
    .expect("writing to a String");
    t
}

/// Runs the benchmark and prints the report (~80 lines: the runtime run, the floor run and
/// the report that compares them).
pub fn bench_loop(
    modules: usize,
    rate: f64,
    ticks: u64,
    json: bool,
    transport: &TransportArgs,
    realtime: mrfa_shared::realtime::RealtimeMode,
) -> Result<()> {
    if !(4..=mrfa_shared::wire::MAX_MODULES).contains(&modules) {
        bail!("--modules {modules} must be in 4..={}", mrfa_shared::wire::MAX_MODULES);
    }
    if !(rate.is_finite() && rate > 0.0 && (2000.0 / rate).fract() == 0.0) {
        bail!("--rate {rate}: the control period must be a multiple of the 0.5 ms physics step");
    }
    let dir = PathBuf::from(format!("runs/bench-loop-{modules}-{}", std::process::id()));
    let (array, scenario) = write_inputs(&dir, modules, rate, ticks)?;
    let instance = format!("bench{}", std::process::id());
    if !json {
        let t = transport.transport.as_str();
        eprintln!("bench loop: {modules} modules at {rate} Hz for {ticks} ticks over {t}: the runtime first, then the bare-{t} floor");
    }
    let opts = launcher::FlyOptions {
        scenario: scenario.display().to_string(),
        array: Some(array.display().to_string()),
        instance: Some(instance.clone()),
        lockstep: false,
        out: Some(dir.join("runtime")),
        seed: None,
        duration_s: None,
        progress: false,
        transport: transport.clone(),
        hosts: None,
        realtime,
        record: false,
        journal: false,
        ground: false,
        ground_listen: None,
        view: None,
    };
    let run = launcher::fly(&opts, Arc::new(AtomicBool::new(false)))?;
    let plant: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(run.out.join("plant.json"))?)?;
    let leader = run.events.iter().find(|e| e.is(mrfa_shared::wire::agent_to_all::EventKind::Elected)).map(|e| e.id).unwrap_or(1);
    let setup = crate::floor::FloorSetup { modules, leader, rate_hz: rate, ticks, transport, realtime };
    let floor = crate::floor::run(&dir.join("floor"), &format!("{instance}f"), &setup)?;
    let reports = crate::drops::gather(&run.out, &plant)?;
    let misses = plant["deadline_misses"].as_u64().unwrap_or(0);
    let flown = plant["ticks"].as_u64().unwrap_or(0);
    let report = LoopReport {
        transport: transport.transport.as_str(),
        modules,
        rate_hz: rate,
        ticks: flown,
        tick_latency_us: Percentiles::of(&plant),
        floor_latency_us: Percentiles::of(&floor),
        ratio_to_floor: plant["latency_p50_us"].as_f64().zip(floor["latency_p50_us"].as_f64()).map(|(r, f)| r / f.max(1e-9)),
        deadline_misses: misses,
        ticks_unanswered: plant["ticks_unanswered"].as_u64().unwrap_or(0),
        floor_deadline_miss_fraction: floor["deadline_misses"].as_u64().unwrap_or(0) as f64
            / floor["ticks_published"].as_u64().unwrap_or(0).max(1) as f64,
        deadline_miss_fraction: misses as f64 / flown.max(1) as f64,
        cpu_cores: cpu_cores(&reports),
        floor_cpu_cores: floor["cpu_cores"].as_f64(),
        wakeups_per_tick: mrfa_shared::cpu_window::wakeups_per_tick(reports.iter().filter_map(|r| r.cpu.as_ref()), rate),
        floor_wakeups_per_tick: floor["wakeups_per_tick"].as_f64(),
        realtime: {
            let mut g: Vec<String> = run.processes.iter().map(|p| p.realtime.clone().unwrap_or_else(|| "not reported".into())).collect();
            g.sort();
            g.dedup();
            g
        },
        allocations_per_tick: allocations_per_tick(&reports),
    };
    std::fs::write(dir.join("bench.json"), serde_json::to_string_pretty(&report)?)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", describe(&report, &dir));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use mrfa_shared::{alloc_count::TickAllocations, transport::DropReport};

    #[test]
    fn allocations_per_tick_sum_the_processes_of_each_role() {
        let with = |role: &str, ticks, allocations| DropReport {
            allocations: [(role.to_string(), TickAllocations { ticks, allocations })].into(),
            ..Default::default()
        };
        // Two followers (100 and 300 ticks), a leader, and a process that counted nothing.
        let reports = [with("follower", 100, 200), with("follower", 300, 1000), with("leader", 50, 500), DropReport::default()];
        let per = allocations_per_tick(&reports);
        assert_eq!(per.len(), 2);
        approx::assert_abs_diff_eq!(per["follower"], 3.0);
        approx::assert_abs_diff_eq!(per["leader"], 10.0);
    }

    #[test]
    fn the_counting_allocator_counts_this_process_only_when_installed() {
        // The test binary keeps the system allocator: nothing counted, so no figure is made up.
        let before = mrfa_shared::alloc_count::allocations();
        let v: Vec<u64> = (0..1000).collect();
        assert_eq!(v.len(), 1000);
        assert_eq!(mrfa_shared::alloc_count::allocations(), before);
    }
}
