//! The summary of a distributed flight, computed from the plant's ground-truth logs: tracking,
//! elections, the safety invariants S1–S3 (ARCHITECTURE.md §3) and tick latency.

use crate::{
    event_metrics::{self, EventMetrics},
    launcher::FlightRun,
    plots,
    process::ProcessInfo,
    sim::Channels,
};
use anyhow::{Context, Result};
use array_coordinator::control::ftsmc::wrap_angle;
use mrfa_shared::scenario::Scenario;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use plant_sim::tick_latency::fmt_us;
use serde::Serialize;
use std::path::Path;

pub use crate::attribution::{Cause, Election, MotorVerdict};

/// The safety invariants as checked on the plant's logs ([`crate::verify`]).
#[derive(Debug, Clone, Serialize)]
pub struct Invariants {
    /// S1–S4 (serialized as keys "S1" … "S4").
    #[serde(flatten)]
    pub holds: crate::verify::Holds,
    /// Commands of an epoch lower than one already commanding at their tick (fenced).
    pub stale_epoch_commands: u64,
    /// Commands setpoints name that commands.csv lacks (judged by their membership version).
    pub unlogged_commands: u64,
    /// Violations found (the first 20; `mrfa verify RUN_DIR --json` lists them all).
    pub violations: Vec<String>,
}

/// Percentiles [µs] over every tick, ticks never answered ranked infinitely late
/// (plant-sim/src/tick_latency.rs): null when the rank lands on one of those.
#[derive(Debug, Clone, Serialize)]
pub struct Latency {
    /// Median.
    pub p50: Option<f64>,
    /// 99th percentile.
    pub p99: Option<f64>,
    /// Largest.
    pub max: Option<f64>,
}

/// Tracking numbers.
#[derive(Debug, Clone, Serialize)]
pub struct Tracking {
    /// Σ |x_d − x| per tick.
    pub accumulated_error: Channels,
    /// max |x_d − x| in flight (airborne, armed).
    pub max_abs_error: Channels,
}

/// summary.json of a distributed flight.
#[derive(Debug, Clone, Serialize)]
pub struct FlySummary {
    /// "iceoryx2" or "zenoh".
    pub transport: String,
    /// Lockstep mode.
    pub lockstep: bool,
    /// Array instance.
    pub instance: String,
    /// Scenario.
    pub scenario: String,
    /// Every process that ran.
    pub processes: Vec<ProcessInfo>,
    /// Ticks stepped.
    pub ticks: u64,
    /// Mission time [s].
    pub sim_time_s: f64,
    /// Wall time [s].
    pub wall_time_s: f64,
    /// Tracking of the leader's module against the profile.
    pub tracking: Tracking,
    /// Seed of the flight (sensor noise, gusts, soak incidents).
    pub seed: u64,
    /// Every action executed (scheduled and live), with its mission time and outcome.
    pub actions: Vec<crate::supervisor::ActionRecord>,
    /// Every election (t_s, leader, epoch, term, cause).
    pub elections: Vec<Election>,
    /// Elections no injected action explains ([`Cause::Spurious`]).
    pub spurious_elections: u64,
    /// Every motor verdict of the modules' own agents, and whether a fault was injected there.
    pub motor_verdicts: Vec<MotorVerdict>,
    /// Non-healthy verdicts on motors with no injected fault.
    pub false_fault_verdicts: u64,
    /// Every executed or refused fault-injection and reconfiguration action, with its numbers.
    pub events: Vec<EventMetrics>,
    /// S1–S3.
    pub invariants: Invariants,
    /// The plant logged a crash.
    pub crashed: bool,
    /// Why: the first cause seen in the seconds before, what followed, and the plant's crash
    /// ([`crate::crash::explain`]).
    pub crash_reason: Option<String>,
    /// What was seen before the crash, in order (empty without a crash).
    pub crash_timeline: Vec<crate::crash::Incident>,
    /// Sensors published → all setpoints of the tick held.
    pub tick_latency_us: Latency,
    /// Ticks whose setpoints missed the deadline (real time) or the guard (lockstep): late or
    /// never.
    pub deadline_misses: u64,
    /// Ticks every expected module answered (on time or late).
    pub ticks_answered: u64,
    /// Ticks some expected module never answered (within a second).
    pub ticks_unanswered: u64,
    /// Frames the plant dropped.
    pub frames_dropped: u64,
    /// What each process dropped, by reason ([`crate::drops`]).
    pub drops: Vec<mrfa_shared::transport::DropReport>,
    /// Stopped by a signal before the end.
    pub interrupted: bool,
    /// flight.mcap: messages per channel, sensor frames the tap missed.
    pub recording: crate::recording::record::RecordingSummary,
}

/// One row of truth.csv.
#[derive(Debug, Clone, Copy)]
pub struct TruthRow {
    /// Tick reached.
    pub tick: u64,
    /// Time [s].
    pub t_s: f64,
    /// CoM [m].
    pub com: Vector3<f64>,
    /// world_from_body.
    pub q: UnitQuaternion<f64>,
    /// Body rates.
    pub rate: Vector3<f64>,
    /// CoM in the lattice frame (x, y).
    pub com_lattice: [f64; 2],
    /// On the ground.
    pub grounded: bool,
}

/// Reads truth.csv (through the one log schema, [`mrfa_shared::logs`]).
pub fn read_truth(path: &Path) -> Result<Vec<TruthRow>> {
    Ok(mrfa_shared::logs::read_truth(path)?
        .into_iter()
        .map(|r| TruthRow {
            tick: r.tick,
            t_s: r.t_s,
            com: Vector3::new(r.x_m, r.y_m, r.z_m),
            q: UnitQuaternion::new_unchecked(Quaternion::new(r.qw, r.qx, r.qy, r.qz)),
            rate: Vector3::new(r.p_rad_s, r.q_rad_s, r.r_rad_s),
            com_lattice: [r.com_lx_m, r.com_ly_m],
            grounded: r.grounded,
        })
        .collect())
}

/// The invariants of a run's logs, from the one checker (`mrfa verify`, [`crate::verify`]).
pub fn check_invariants(applied: &[crate::plant_logs::AppliedRow], commands: &[crate::plant_logs::CommandRow]) -> Invariants {
    let v = crate::verify::check(applied, commands);
    let violations =
        v.violations.iter().take(20).map(|x| format!("{} tick {} module {}: {}", x.invariant, x.tick, x.module_id, x.detail)).collect();
    Invariants { holds: v.invariants, stale_epoch_commands: v.stale_epoch_commands, unlogged_commands: v.unlogged_commands, violations }
}

/// One truth row against the profile, at the point the tracking is measured.
#[derive(Debug, Clone, Copy)]
pub struct Tracked {
    /// Time [s].
    pub t_s: f64,
    /// [z (m), φ, θ, ψ (rad)] flown.
    pub actual: [f64; 4],
    /// The same of the reference profile.
    pub reference: [f64; 4],
    /// |actual − reference| (yaw wrapped).
    pub error: [f64; 4],
    /// Armed, off the ground and not yet landed.
    pub in_flight: bool,
}

/// The tracking error |actual − reference| per channel [z m, φ θ ψ rad], yaw wrapped to ±π: the
/// one definition every flight figure uses (`mrfa fly` summaries, `mrfa sim`, recordings).
pub fn tracking_error(actual: [f64; 4], reference: [f64; 4]) -> [f64; 4] {
    std::array::from_fn(|c| {
        let e = actual[c] - reference[c];
        if c == 3 { wrap_angle(e).abs() } else { e.abs() }
    })
}

/// Tracking of `truth` against `scenario`'s profile at the point the coordinator controls:
/// the lattice point `centre` (the centre of the first leader's module) with the paper's
/// model, the true centre of mass with the CoM-aware one. (Measured at the module centre, a
/// CoM-aware flight's ±10° doublets read as a 3 cm height error that is only the lever arm
/// between the two points: 0.17 m × sin 10°.)
pub fn tracked(truth: &[TruthRow], scenario: &Scenario, centre: Vector3<f64>) -> Vec<Tracked> {
    let mut landed = false;
    let at_com = scenario.control.model == mrfa_shared::model::ModelKind::Com;
    truth
        .iter()
        .map(|r| {
            let com_l = Vector3::new(r.com_lattice[0], r.com_lattice[1], 0.0);
            let z = if at_com { r.com.z } else { (r.com + r.q * (centre - com_l)).z };
            let (roll, pitch, yaw) = r.q.euler_angles();
            let actual = [z, roll, pitch, yaw];
            let reference = scenario.profile.at(r.t_s).map(|p| p.value);
            // After landing has begun the coordinator disarms at touchdown height and the
            // array drops the last few centimetres: that drop is not tracking.
            if scenario.control.land_after_s.is_some_and(|t| r.t_s >= t)
                && (r.grounded || z <= array_coordinator::coordinator::TOUCHDOWN_HEIGHT_M)
            {
                landed = true;
            }
            let in_flight = !r.grounded && r.t_s >= scenario.control.arm_s && !landed;
            let error = tracking_error(actual, reference);
            Tracked { t_s: r.t_s, actual, reference, error, in_flight }
        })
        .collect()
}

/// The lattice point [`tracked`] measures the paper's model at: the centre of the module of
/// the leader that flew first — the last elected before the mission clock started (a start-up
/// in which a module claimed before the more central ones were heard of is settled then), else
/// the first elected; the array's origin if nobody led.
pub fn first_leader_centre(array: &mrfa_shared::array::ArrayConfig, elections: &[crate::attribution::Election]) -> Vector3<f64> {
    let before_start = elections.iter().rfind(|e| e.t_s <= 0.0);
    let leader = before_start.or(elections.first()).map_or(array.origin, |e| e.leader);
    array.module(leader).map(|m| m.cell.centre_m(array.params.side_m)).unwrap_or_default()
}

/// The tracking of a flight, from truth.csv: sums and in-flight maxima of the error per
/// channel, the in-flight error rows, and the flown and reference series (z in m, angles in
/// degrees) for the plot.
struct Track {
    accumulated: [f64; 4],
    max_in_flight: [f64; 4],
    errors: Vec<event_metrics::ErrorRow>,
    series: [Vec<(f64, f64)>; 4],
    refs: [Vec<(f64, f64)>; 4],
}

fn track(truth: &[TruthRow], scenario: &Scenario, centre: Vector3<f64>) -> Track {
    let mut tr =
        Track { accumulated: [0.0; 4], max_in_flight: [0.0; 4], errors: Vec::new(), series: Default::default(), refs: Default::default() };
    for t in tracked(truth, scenario, centre) {
        for c in 0..4 {
            tr.accumulated[c] += t.error[c];
            if t.in_flight {
                tr.max_in_flight[c] = tr.max_in_flight[c].max(t.error[c]);
            }
            let k = if c == 0 { 1.0 } else { 57.29577951308232 };
            tr.series[c].push((t.t_s, t.actual[c] * k));
            tr.refs[c].push((t.t_s, t.reference[c] * k));
        }
        if t.in_flight {
            tr.errors.push((t.t_s, t.error[0], t.error[1].to_degrees(), t.error[2].to_degrees(), t.error[3].to_degrees()));
        }
    }
    tr
}

/// tracking.png: flown and reference, one panel per channel.
fn draw_tracking(run: &FlightRun, scenario: &Scenario, mut series: [Vec<(f64, f64)>; 4], mut refs: [Vec<(f64, f64)>; 4]) -> Result<()> {
    let names = [("height z of the leader's module", "z [m]"), ("roll φ", "φ [deg]"), ("pitch θ", "θ [deg]"), ("yaw ψ", "ψ [deg]")];
    let panels: Vec<plots::Panel> = (0..4)
        .map(|c| plots::Panel {
            title: names[c].0.into(),
            y_label: names[c].1.into(),
            series: vec![
                plots::Series { label: "flown".into(), points: std::mem::take(&mut series[c]), color: plots::color(0), dashed: false },
                plots::Series {
                    label: "reference".into(),
                    points: std::mem::take(&mut refs[c]),
                    color: plotters::style::BLACK,
                    dashed: true,
                },
            ],
        })
        .collect();
    plots::draw(
        &run.out.join("tracking.png"),
        &format!("{} on {} ({} processes, {})", scenario.name, run.instance, run.processes.len(), run.transport),
        "t [s]",
        &panels,
    )?;
    Ok(())
}

/// Builds summary.json and the plots for a finished flight.
pub fn summarize(run: &FlightRun, scenario: &Scenario, lockstep: bool) -> Result<FlySummary> {
    let plant: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(run.out.join("plant.json")).context("plant.json missing: plant-sim did not finish")?,
    )?;
    let truth = read_truth(&run.out.join("truth.csv"))?;
    let array = mrfa_shared::array::ArrayConfig::from_file(&run.out.join("config/array.toml"))?;
    let commands = crate::plant_logs::read_commands(&run.out)?;
    let elections = crate::attribution::elections(&run.events, &commands, scenario.control_dt_s(), &run.actions);
    let motor_verdicts = crate::attribution::motor_verdicts(&run.events, &run.actions);
    let centre = first_leader_centre(&array, &elections);
    let recording = crate::recording::record::finish_flight(&run.out, &truth, scenario, centre)?;
    let tr = track(&truth, scenario, centre);
    let dt = scenario.control_dt_s();
    let applied_rows = crate::plant_logs::read_applied(&run.out)?;
    let applied: Vec<event_metrics::AppliedRow> = applied_rows.iter().map(|a| (a.tick as f64 * dt, a.epoch)).collect();
    let events = event_metrics::metrics(&run.actions, &run.events, &commands, &applied, &tr.errors, dt);
    let ch = |a: [f64; 4]| Channels { z: a[0], phi: a[1], theta: a[2], psi: a[3] };
    let get = |k: &str| plant[k].as_f64().unwrap_or(0.0);
    let crash = plant["crash"].as_str().map(str::to_string);
    let (crash_reason, crash_timeline) = match &crash {
        Some(c) => {
            let t = crate::crash::crash_time(c).unwrap_or(get("sim_time_s"));
            let (reason, seen) = crate::crash::explain(c, t, &applied_rows, dt, &elections, &motor_verdicts, &run.actions);
            (Some(reason), seen)
        }
        None => (None, Vec::new()),
    };
    let summary = FlySummary {
        transport: run.transport.into(),
        lockstep,
        instance: run.instance.clone(),
        scenario: scenario.name.clone(),
        processes: run.processes.clone(),
        ticks: plant["ticks"].as_u64().unwrap_or(0),
        sim_time_s: get("sim_time_s"),
        wall_time_s: run.wall_time_s,
        tracking: Tracking { accumulated_error: ch(tr.accumulated), max_abs_error: ch(tr.max_in_flight) },
        seed: run.seed,
        actions: run.actions.clone(),
        spurious_elections: elections.iter().filter(|e| e.cause == Cause::Spurious).count() as u64,
        false_fault_verdicts: crate::attribution::false_fault_verdicts(&motor_verdicts),
        motor_verdicts,
        elections,
        events,
        invariants: check_invariants(&applied_rows, &commands),
        crashed: crash.is_some(),
        crash_reason,
        crash_timeline,
        tick_latency_us: Latency {
            p50: plant["latency_p50_us"].as_f64(),
            p99: plant["latency_p99_us"].as_f64(),
            max: plant["latency_max_us"].as_f64(),
        },
        deadline_misses: plant["deadline_misses"].as_u64().unwrap_or(0),
        ticks_answered: plant["ticks_answered"].as_u64().unwrap_or(0),
        ticks_unanswered: plant["ticks_unanswered"].as_u64().unwrap_or(0),
        frames_dropped: ["foreign_array", "wire_version", "non_finite", "unknown_module", "out_of_range"]
            .iter()
            .map(|k| plant["rejects"][k].as_u64().unwrap_or(0))
            .sum(),
        drops: crate::drops::gather(&run.out, &plant)?,
        interrupted: run.interrupted,
        recording,
    };
    std::fs::write(run.out.join("summary.json"), serde_json::to_string_pretty(&summary)?)?;
    draw_tracking(run, scenario, tr.series, tr.refs)?;
    Ok(summary)
}

/// Human-readable flight summary (~85 lines: one statement per line of the text).
pub fn describe(s: &FlySummary, out: &Path) -> String {
    let e = &s.tracking.max_abs_error;
    let agents = s.processes.iter().filter(|p| p.role == "module-agent").count();
    let mut t = format!(
        "{} on {}: plant-sim + {agents} module-agents over {}{} — {} ticks, {:.2} s simulated in {:.2} s wall\n",
        s.scenario,
        s.instance,
        s.transport,
        if s.lockstep { " (lockstep)" } else { " (real time)" },
        s.ticks,
        s.sim_time_s,
        s.wall_time_s
    );
    for el in &s.elections {
        t += &format!(
            "  election at t = {:.3} s: module {} leads in term {} (epoch {}): {}\n",
            el.t_s,
            el.leader,
            el.term,
            el.epoch,
            el.cause.name()
        );
    }
    t += &format!(
        "  {} spurious elections; {} motor verdicts, {} false (no fault injected)\n",
        s.spurious_elections,
        s.motor_verdicts.len(),
        s.false_fault_verdicts
    );
    let mut grants: Vec<String> =
        s.processes.iter().map(|p| format!("{} {}", p.role, p.realtime.as_deref().unwrap_or("not reported"))).collect();
    grants.sort();
    grants.dedup();
    t += &format!("  realtime: {}\n", grants.join("; "));
    for ev in &s.events {
        let opt = |v: Option<f64>| v.map_or("-".into(), |x| format!("{x:.0} ms"));
        t += &format!(
            "  t = {:.3} s {} {}{}: detection {}, failover {}, reallocation {}; next 2 s: z {:.2} cm, attitude {:.2}°{}\n",
            ev.t_s,
            ev.kind,
            ev.host.clone().unwrap_or_else(|| format!("#{}", ev.id)),
            if ev.ok { String::new() } else { format!(" REFUSED ({})", ev.message) },
            opt(ev.detection_ms),
            opt(ev.failover_ms),
            opt(ev.reallocation_ms),
            ev.max_altitude_excursion_m * 100.0,
            ev.max_attitude_excursion_deg,
            ev.control.as_ref().map_or(String::new(), |c| format!(" — {c}"))
        );
    }
    t += &format!(
        "  max |error| in flight: z {:.2} cm, roll {:.2}°, pitch {:.2}°, yaw {:.2}°\n",
        e.z * 100.0,
        e.phi.to_degrees(),
        e.theta.to_degrees(),
        e.psi.to_degrees()
    );
    t += &format!(
        "  invariants: S1 {} S2 {} S3 {} S4 {}; {} stale-epoch commands (fenced){}\n",
        ok(s.invariants.holds.s1),
        ok(s.invariants.holds.s2),
        ok(s.invariants.holds.s3),
        ok(s.invariants.holds.s4),
        s.invariants.stale_epoch_commands,
        if s.invariants.violations.is_empty() { String::new() } else { format!(" ({})", s.invariants.violations.join("; ")) }
    );
    t += &format!(
        "  tick latency ({}) p50 {} µs, p99 {} µs, max {} µs; {} deadline misses ({} ticks never answered); {} frames dropped\n",
        if s.lockstep { "wall clock, lockstep" } else { "wall clock" },
        fmt_us(s.tick_latency_us.p50),
        fmt_us(s.tick_latency_us.p99),
        fmt_us(s.tick_latency_us.max),
        s.deadline_misses,
        s.ticks_unanswered,
        s.frames_dropped
    );
    t += &match &s.crash_reason {
        Some(why) => format!("  CRASHED: {why}\n"),
        None => "  no crash\n".into(),
    };
    t += &format!(
        "  run folder: {} (summary.json, truth.csv, applied.csv, commands.csv, events.jsonl, tracking.png, logs/)\n",
        out.display()
    );
    t
}

fn ok(b: bool) -> &'static str {
    if b { "ok" } else { "BROKEN" }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_tracking_error_wraps_yaw_only() {
        let pi = std::f64::consts::PI;
        let e = super::tracking_error([1.0, 0.1, -0.2, pi - 0.01], [1.5, 0.0, 0.0, -pi + 0.01]);
        let want = [0.5, 0.1, 0.2, 0.02];
        for (a, b) in e.into_iter().zip(want) {
            approx::assert_abs_diff_eq!(a, b, epsilon = 1e-12);
        }
    }
}
