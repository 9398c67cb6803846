//! Running simulations with progress, the paper reproduction (`mrfa report`) and the
//! human-readable summaries.

use crate::{
    analysis::{ReachReport, reaching_law},
    files, plots,
    sim::{self, Channels, SimRun, SimSetup, Summary},
};
use anyhow::{Context, Result};
use array_coordinator::control::laws::ReachingGains;
use mrfa_shared::scenario::ControllerKind;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Runs a setup, with an indicatif bar on stderr when `bar` is set.
pub fn run_with_progress(setup: &SimSetup, bar: bool) -> Result<SimRun> {
    let pb = if bar {
        let pb = indicatif::ProgressBar::new(setup.scenario.ticks());
        pb.set_style(
            indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ticks ({eta})")
                .expect("static template")
                .progress_chars("=> "),
        );
        pb.set_message(format!("{} on {}", setup.scenario.name, setup.array.name));
        pb
    } else {
        indicatif::ProgressBar::hidden()
    };
    let run = sim::run(setup, &mut |k| pb.set_position(k))?;
    pb.finish_and_clear();
    Ok(run)
}

fn channels(c: &Channels, z_unit: &str, angle_deg: bool) -> String {
    let k = if angle_deg { 57.29577951308232 } else { 1.0 };
    let u = if angle_deg { "deg" } else { "rad" };
    format!("z {:.4} {z_unit}, φ {:.4} {u}, θ {:.4} {u}, ψ {:.4} {u}", c.z, c.phi * k, c.theta * k, c.psi * k)
}

/// Human-readable summary of a run.
pub fn describe(s: &Summary, out: Option<&Path>) -> String {
    let mut t = format!(
        "{} on {}: {:?} controller, {:?} plant, {:?} model, seed {}, {} ticks of {} ms\n",
        s.scenario,
        s.array,
        s.controller,
        s.plant,
        s.model,
        s.seed,
        s.ticks,
        s.dt_s * 1e3
    );
    t += &format!("  accumulated error Σ|e| (per 1 ms sample): {}\n", channels(&s.accumulated_error, "m", false));
    t += &format!("  max |error| while airborne:               {}\n", channels(&s.max_abs_error, "m", true));
    t += &format!(
        "  final: z {:.4} m, φ {:.3}°, θ {:.3}°, ψ {:.3}°{}\n",
        s.final_state.z_m,
        s.final_state.phi_rad.to_degrees(),
        s.final_state.theta_rad.to_degrees(),
        s.final_state.psi_rad.to_degrees(),
        if s.final_state.grounded { " (on the ground)" } else { "" }
    );
    t += &format!(
        "  u in [{:.3}, {:.3}], (12) saturated on {:.2}% of armed ticks, wrench unattained on {:.2}%\n",
        s.u_min,
        s.u_max,
        100.0 * s.saturated_fraction,
        100.0 * s.unattained_fraction
    );
    t += &match &s.crash_reason {
        Some(why) => format!("  CRASHED: {why}\n"),
        None => "  no crash\n".into(),
    };
    for e in &s.events {
        t += &format!("  event at {:.3} s: {} {}: {}\n", e.t_s, e.kind, if e.applied { "applied" } else { "NOT applied" }, e.message);
    }
    if let Some((m, [x, y])) = s.final_estimate {
        t += &format!("  estimator at the end: mass {m:.3} kg, CoM ({:+.1}, {:+.1}) mm (lattice frame)\n", x * 1e3, y * 1e3);
    }
    if let Some(dir) = out {
        t += &format!("  wrote {}/trajectory.csv, summary.json, tracking.png, virtual_inputs.png, motor_inputs.png\n", dir.display());
    }
    t
}

/// One row of the accumulated-error table.
#[derive(Debug, Serialize)]
pub struct TableRow {
    /// Array.
    pub array: String,
    /// Scenario.
    pub scenario: String,
    /// Controller.
    pub controller: ControllerKind,
    /// Σ|e| per channel.
    pub accumulated_error: Channels,
    /// Final state.
    pub final_z_m: f64,
    /// Final yaw [rad].
    pub final_psi_rad: f64,
}

/// One flyable run on the true rigid plant: the paper's model beside the CoM-aware one.
#[derive(Debug, Serialize)]
pub struct FlyableRow {
    /// Array.
    pub array: String,
    /// Coordinator model.
    pub model: mrfa_shared::model::ModelKind,
    /// max |error| in flight.
    pub max_abs_error: Channels,
    /// Ticks where (12) left the box.
    pub saturated_fraction: f64,
    /// Ticks where the wrench was not attained.
    pub unattained_fraction: f64,
    /// Crash.
    pub crashed: bool,
}

/// `mrfa report` output.
#[derive(Debug, Serialize)]
pub struct PaperReport {
    /// Output folder.
    pub out: PathBuf,
    /// Fig. 5.
    pub reaching_law: ReachReport,
    /// Table IV analogue.
    pub table: Vec<TableRow>,
    /// `flyable` on all four arrays with `--model origin` and `--model com` (MATH.md §15–§16).
    pub flyable: Vec<FlyableRow>,
    /// PNG files written.
    pub figures: Vec<String>,
}

/// Runs a shipped paper scenario with a controller.
pub fn paper_run(scenario: &str, controller: ControllerKind, bar: bool) -> Result<SimRun> {
    let sc = files::load_scenario(scenario)?;
    let array = files::load_array(&sc.array)?;
    let gains = files::load_gains(&sc.control.gains)?;
    let mut setup = SimSetup::new(array, sc, gains);
    setup.controller = controller;
    run_with_progress(&setup, bar)
}

/// Reproduces the paper's figures and table into `out`.
pub fn paper_report(out: &Path, bar: bool) -> Result<PaperReport> {
    std::fs::create_dir_all(out).with_context(|| format!("failed to create {}", out.display()))?;
    let reach = reaching_law(&ReachingGains::theorem1_demo(), 1.0, 0.99)?;
    let mut figures = Vec::new();
    let mut fig = |file: &str, title: &str, x: &str, panels: &[plots::Panel]| -> Result<()> {
        plots::draw(&out.join(file), title, x, panels)?;
        figures.push(file.to_string());
        Ok(())
    };
    fig("fig05_reaching_law.png", "Fig. 5: reaching law (21) from six initial states", "t [s]", &[plots::reaching_panel(&reach)])?;
    let mut table = Vec::new();
    let mut runs = Vec::new();
    for scenario in ["paper-a1", "paper-a2", "paper-a3"] {
        let f = paper_run(scenario, ControllerKind::Ftsmc, bar)?;
        let r = paper_run(scenario, ControllerKind::Ref29, bar)?;
        for run in [&f, &r] {
            sim::write_csv(run, &out.join(format!("{scenario}-{:?}.csv", run.summary.controller).to_lowercase()))?;
            table.push(TableRow {
                array: run.summary.array.clone(),
                scenario: scenario.into(),
                controller: run.summary.controller,
                accumulated_error: run.summary.accumulated_error,
                final_z_m: run.summary.final_state.z_m,
                final_psi_rad: run.summary.final_state.psi_rad,
            });
        }
        runs.push((f, r));
    }
    let (f1, r1) = &runs[0];
    let pair = [("FTSMC (proposed)", f1), ("[29]", r1)];
    fig("fig06_tracking_mrfa1.png", "Fig. 6: MRFA-1 height and attitude tracking", "t [s]", &plots::tracking_panels(&pair))?;
    fig(
        "fig07_virtual_inputs_ftsmc.png",
        "Fig. 7: virtual inputs of the proposed FTSMC (MRFA-1)",
        "t [s]",
        &plots::virtual_input_panels(f1),
    )?;
    fig("fig08_virtual_inputs_ref29.png", "Fig. 8: virtual inputs of [29] (MRFA-1)", "t [s]", &plots::virtual_input_panels(r1))?;
    fig("fig09_motor_inputs.png", "Fig. 9: per-motor inputs, MRFA-1 (FTSMC)", "t [s]", &[plots::motor_panel(f1)])?;
    fig("fig10_thrust_vs_lift.png", "Fig. 10: sum of thrusts vs required lift, MRFA-1", "t [s]", &[plots::thrust_panel(f1, 9.81)])?;
    for (i, (f, r)) in runs.iter().enumerate().skip(1) {
        let name = format!("MRFA-{}", i + 1);
        let pair = [("FTSMC (proposed)", f), ("[29]", r)];
        let mut panels = plots::tracking_panels(&pair);
        panels.extend(plots::error_panels(&pair));
        fig(
            &format!("fig{}_tracking_mrfa{}.png", 10 + i, i + 1),
            &format!("Fig. {}: {name} tracking and errors", 10 + i),
            "t [s]",
            &panels,
        )?;
    }
    let mut flyable = Vec::new();
    for array in ["mrfa-1", "mrfa-2", "mrfa-3", "hex-19"] {
        for model in [mrfa_shared::model::ModelKind::Origin, mrfa_shared::model::ModelKind::Com] {
            let sc = files::load_scenario("flyable")?;
            let gains = files::load_gains(&sc.control.gains)?;
            let mut setup = SimSetup::new(files::load_array(array)?, sc, gains);
            setup.model = model;
            let s = run_with_progress(&setup, bar)?.summary;
            flyable.push(FlyableRow {
                array: array.into(),
                model,
                max_abs_error: s.max_abs_error,
                saturated_fraction: s.saturated_fraction,
                unattained_fraction: s.unattained_fraction,
                crashed: s.crashed,
            });
        }
    }
    let report = PaperReport { out: out.to_path_buf(), reaching_law: reach, table, flyable, figures };
    std::fs::write(out.join("report.json"), serde_json::to_string_pretty(&report)?)?;
    Ok(report)
}

/// Human-readable paper report.
pub fn describe_report(r: &PaperReport) -> String {
    let mut s = format!("Fig. 5: T_max (22) = {:.5} s; reach times:", r.reaching_law.tmax_s);
    for run in &r.reaching_law.runs {
        s += &format!(" {}→{}", run.x0, run.t_reach_s.map_or("never".into(), |t| format!("{t:.3}s")));
    }
    s += "\n\nAccumulated error Σ|e_k| over 10 s at 1 ms (Table IV analogue):\n";
    s += &format!("  {:<8} {:<10} {:>10} {:>9} {:>9} {:>9}   final z, ψ\n", "array", "controller", "E_z", "E_φ", "E_θ", "E_ψ");
    for row in &r.table {
        let e = &row.accumulated_error;
        s += &format!(
            "  {:<8} {:<10} {:>10.1} {:>9.3} {:>9.3} {:>9.1}   {:.4} m, {:.5} rad\n",
            row.array,
            format!("{:?}", row.controller),
            e.z,
            e.phi,
            e.theta,
            e.psi,
            row.final_z_m,
            row.final_psi_rad
        );
    }
    s += "\n`flyable` on the true rigid plant, max |error| in flight (the paper's origin model beside the CoM model):\n";
    for f in &r.flyable {
        let e = &f.max_abs_error;
        s += &format!(
            "  {:<7} {:<7} z {:.2} cm  roll {:.2}°  pitch {:.2}°  yaw {:.2}°  saturated {:.2} %{}\n",
            f.array,
            format!("{:?}", f.model).to_lowercase(),
            e.z * 100.0,
            e.phi.to_degrees(),
            e.theta.to_degrees(),
            e.psi.to_degrees(),
            f.saturated_fraction * 100.0,
            if f.crashed { "  CRASHED" } else { "" }
        );
    }
    s += &format!("\nwrote {} figures and report.json to {}\n", r.figures.len(), r.out.display());
    s
}
