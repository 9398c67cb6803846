//! `mrfa bench reconfig --table`: flight quality through every shipped reconfiguration
//! scenario (issue 16's targets), on real processes in lockstep (mission time): for each
//! scenario × model (`origin`, the paper's; `com`) × seed, the worst 2 s excursion after an
//! event and the whole flight's max |error|. An emergency landing is reported apart: events
//! after which control is short of full, and the flight from the first of them on, are not in
//! the two columns but in the last one.

use crate::{files, flight};
use anyhow::{Context, Result};
use serde::Serialize;
use std::path::Path;

/// The shipped scenarios that reconfigure the array on one host (the partition scenarios cut
/// hosts and need network namespaces: `tests/tests/partitions.rs` and `mrfa fly … --hosts netns:K`).
pub const SCENARIOS: [&str; 8] =
    ["kill-follower", "kill-leader", "hang-leader", "motor-off", "motor-stuck", "attach-detach", "flagship", "cascade"];

/// Targets: per event (2 s after it) and over the flight (lockstep, seeds 1–3).
pub const EVENT_TARGET: (f64, f64) = (0.5, 0.5);
/// Whole-flight target (cm, deg).
pub const FLIGHT_TARGET: (f64, f64) = (1.0, 1.0);

/// One flight of the table.
#[derive(Debug, Clone, Serialize)]
pub struct ScenarioRow {
    /// Shipped scenario.
    pub scenario: String,
    /// Model reference point.
    pub model: String,
    /// Seed.
    pub seed: u64,
    /// Worst max |e_z| in the 2 s after an event flown with full control [cm].
    pub event_altitude_cm: f64,
    /// Worst max attitude error in the 2 s after such an event [deg].
    pub event_attitude_deg: f64,
    /// max |e_z| over the flight, up to a landing [cm].
    pub flight_altitude_cm: f64,
    /// max attitude error over the flight, up to a landing [deg].
    pub flight_attitude_deg: f64,
    /// The emergency landing, if control went short of full.
    pub landing: Option<Landing>,
    /// The plant logged a crash.
    pub crashed: bool,
}

/// An emergency landing, reported apart from the targets.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Landing {
    /// Mission time it began (the first event after which control was short of full) [s].
    pub from_s: f64,
    /// Worst roll or pitch error from then on, until touchdown [deg] (yaw is given up).
    pub tilt_deg: f64,
}

impl ScenarioRow {
    /// Within the targets (an emergency landing's own part excepted), and no crash.
    pub fn meets_targets(&self) -> bool {
        !self.crashed
            && self.event_altitude_cm <= EVENT_TARGET.0
            && self.event_attitude_deg <= EVENT_TARGET.1
            && self.flight_altitude_cm <= FLIGHT_TARGET.0
            && self.flight_attitude_deg <= FLIGHT_TARGET.1
    }
}

/// Flies `scenario` with `model` and `seed` in lockstep under `dir` and measures it.
pub fn measure(dir: &Path, scenario: &str, model: &str, seed: u64) -> Result<ScenarioRow> {
    let base = files::SCENARIOS.iter().find(|s| s.0 == scenario).with_context(|| format!("no shipped scenario {scenario}"))?.1;
    let name = format!("{scenario}-{model}");
    let text = files::edit_scenario(base, &[(&["name"], name.as_str().into()), (&["control", "model"], model.into())])?;
    let (summary, out, sc) = crate::bench_reconfig::fly(dir, &name, &text, seed)?;
    let full = |e: &crate::event_metrics::EventMetrics| e.control.as_deref().is_none_or(|c| c.starts_with("full control"));
    let landing_from_s = summary.events.iter().find(|e| !full(e)).map(|e| e.t_s);
    let in_full: Vec<_> = summary.events.iter().filter(|e| full(e)).collect();
    let truth = flight::read_truth(&out.join("truth.csv"))?;
    let array = files::load_array(&sc.array)?;
    let centre = flight::first_leader_centre(&array, &summary.elections);
    let (mut z, mut a, mut tilt) = (0.0f64, 0.0f64, 0.0f64);
    for t in flight::tracked(&truth, &sc, centre).iter().filter(|t| t.in_flight) {
        if landing_from_s.is_none_or(|l| t.t_s < l) {
            z = z.max(t.error[0]);
            a = a.max(t.error[1].max(t.error[2]).max(t.error[3]).to_degrees());
        } else {
            tilt = tilt.max(t.error[1].max(t.error[2]).to_degrees());
        }
    }
    Ok(ScenarioRow {
        scenario: scenario.into(),
        model: model.into(),
        seed,
        event_altitude_cm: in_full.iter().map(|e| e.max_altitude_excursion_m * 100.0).fold(0.0, f64::max),
        event_attitude_deg: in_full.iter().map(|e| e.max_attitude_excursion_deg).fold(0.0, f64::max),
        flight_altitude_cm: z * 100.0,
        flight_attitude_deg: a,
        landing: landing_from_s.map(|from_s| Landing { from_s, tilt_deg: tilt }),
        crashed: summary.crashed,
    })
}

/// Every scenario × model × seed in 1..=seeds.
pub fn table(dir: &Path, seeds: u64, progress: bool) -> Result<Vec<ScenarioRow>> {
    let mut rows = Vec::new();
    for scenario in SCENARIOS {
        for model in ["origin", "com"] {
            for seed in 1..=seeds {
                let row = measure(dir, scenario, model, seed)?;
                if progress {
                    eprintln!(
                        "  {scenario} {model} seed {seed}: event {:.2} cm {:.2}°, flight {:.2} cm {:.2}°",
                        row.event_altitude_cm, row.event_attitude_deg, row.flight_altitude_cm, row.flight_attitude_deg
                    );
                }
                rows.push(row);
            }
        }
    }
    Ok(rows)
}

/// The table as Markdown.
pub fn describe(rows: &[ScenarioRow]) -> String {
    let mut t = format!(
        "| scenario | model | seed | worst event (2 s) cm / ° | flight max cm / ° | emergency landing | within {:.1} cm / {:.1}° per event, {:.0} cm / {:.0}° per flight |\n|---|---|---|---|---|---|---|\n",
        EVENT_TARGET.0, EVENT_TARGET.1, FLIGHT_TARGET.0, FLIGHT_TARGET.1
    );
    for r in rows {
        t += &format!(
            "| {} | {} | {} | {:.2} / {:.2} | {:.2} / {:.2} | {} | {} |\n",
            r.scenario,
            r.model,
            r.seed,
            r.event_altitude_cm,
            r.event_attitude_deg,
            r.flight_altitude_cm,
            r.flight_attitude_deg,
            r.landing.map_or("-".to_string(), |l| format!("from {:.1} s: roll/pitch ≤ {:.2}° to touchdown", l.from_s, l.tilt_deg)),
            if r.crashed {
                "crash"
            } else if r.meets_targets() {
                "yes"
            } else {
                "no"
            }
        );
    }
    t
}
