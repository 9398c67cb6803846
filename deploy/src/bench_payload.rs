//! `mrfa bench payload`: the unknown-payload scenarios (issue 16, item 4) side by side, in
//! process (mission time): the paper's model and the CoM-aware one, each without and with the
//! online estimator, seeds 1…N. Per flight: the worst error in the 2 s after the pick-up and
//! after the drop (the transients), the worst from 2 s after each until the next event or the
//! end (the settled part), and the estimate's error 2 s after each against the plant's truth.

use crate::{files, flight::tracking_error, sim};
use anyhow::{Context, Result, bail};
use mrfa_shared::{events::Action, model::ModelKind};
use serde::Serialize;

/// The shipped payload scenarios.
pub const SCENARIOS: [&str; 2] = ["payload", "payload-hex19"];
/// Transient after a pick-up or a drop, with the estimator (cm, deg).
pub const TRANSIENT_TARGET: (f64, f64) = (2.0, 2.0);
/// From 2 s after it on (cm, deg).
pub const SETTLED_TARGET: (f64, f64) = (1.0, 1.0);
/// The estimate 2 s after: mass within this fraction, CoM within this distance [m].
pub const ESTIMATE_TARGET: (f64, f64) = (0.05, 0.01);
/// How long a transient lasts [s].
const TRANSIENT_S: f64 = 2.0;

/// Max |error| over a stretch of flight: height [cm], attitude (roll, pitch, yaw) [deg].
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Worst {
    /// Height [cm].
    pub altitude_cm: f64,
    /// Largest of roll, pitch and yaw [deg].
    pub attitude_deg: f64,
}

/// The estimate against the truth.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct EstimateError {
    /// |m̂/m − 1| [%].
    pub mass_pct: f64,
    /// |ĉ − c| in the plane [cm].
    pub com_cm: f64,
}

/// One flight of the table.
#[derive(Debug, Clone, Serialize)]
pub struct PayloadRow {
    /// Scenario.
    pub scenario: String,
    /// Model reference point.
    pub model: ModelKind,
    /// Estimator on.
    pub estimator: bool,
    /// Seed.
    pub seed: u64,
    /// 2 s after the pick-up and after the drop (worse of the two).
    pub transient: Worst,
    /// From 2 s after each to the next event or the landing's touchdown.
    pub settled: Worst,
    /// 2 s after the pick-up and after the drop (worse of the two); None without the estimator.
    pub estimate: Option<EstimateError>,
    /// The plant crashed.
    pub crashed: bool,
}

impl PayloadRow {
    /// Within the targets (flights without the estimator are the baseline: no target).
    pub fn meets_targets(&self) -> bool {
        let within = |w: &Worst, (cm, deg): (f64, f64)| w.altitude_cm <= cm && w.attitude_deg <= deg;
        !self.estimator
            || (!self.crashed
                && within(&self.transient, TRANSIENT_TARGET)
                && within(&self.settled, SETTLED_TARGET)
                && self.estimate.is_some_and(|e| e.mass_pct <= 100.0 * ESTIMATE_TARGET.0 && e.com_cm <= 100.0 * ESTIMATE_TARGET.1))
    }
}

/// Flies one variant in process and measures it.
pub fn measure(scenario: &str, model: ModelKind, estimator: bool, seed: u64) -> Result<PayloadRow> {
    let mut sc = files::load_scenario(scenario)?;
    let array = files::load_array(&sc.array)?;
    let gains = files::load_gains(&sc.control.gains)?;
    sc.control.estimator.enabled = estimator;
    let times: Vec<f64> =
        sc.events.iter().filter(|e| matches!(e.action, Action::Payload { .. } | Action::PayloadDrop)).map(|e| e.t_s).collect();
    if times.is_empty() {
        bail!("scenario {scenario} has no payload or payload_drop event");
    }
    let mut setup = sim::SimSetup::new(array, sc, gains);
    setup.model = model;
    setup.seed = seed;
    let run = sim::run(&setup, &mut |_| {}).with_context(|| format!("{scenario}, {model:?}, seed {seed}"))?;
    let worst_in = |from: f64, to: f64| {
        let mut w = Worst::default();
        for s in run.samples.iter().filter(|s| s.t_s >= from && s.t_s <= to && s.armed && !s.grounded) {
            let e = tracking_error(s.actual, s.reference);
            w.altitude_cm = w.altitude_cm.max(100.0 * e[0]);
            w.attitude_deg = w.attitude_deg.max(e[1].max(e[2]).max(e[3]).to_degrees());
        }
        w
    };
    let worse =
        |a: Worst, b: Worst| Worst { altitude_cm: a.altitude_cm.max(b.altitude_cm), attitude_deg: a.attitude_deg.max(b.attitude_deg) };
    let (mut transient, mut settled, mut estimate) = (Worst::default(), Worst::default(), None::<EstimateError>);
    for (i, &t0) in times.iter().enumerate() {
        let next = times.get(i + 1).copied().unwrap_or(f64::INFINITY);
        transient = worse(transient, worst_in(t0, t0 + TRANSIENT_S));
        settled = worse(settled, worst_in(t0 + TRANSIENT_S, next));
        let at = run.samples.iter().find(|s| s.t_s >= t0 + TRANSIENT_S - 1e-9);
        if let Some((s, (mass, com))) = at.and_then(|s| s.estimated.map(|e| (s, e))) {
            let e = EstimateError {
                mass_pct: 100.0 * (mass / s.true_mass_kg - 1.0).abs(),
                com_cm: 100.0 * (com[0] - s.true_com_m[0]).hypot(com[1] - s.true_com_m[1]),
            };
            estimate = Some(estimate.map_or(e, |o| EstimateError { mass_pct: o.mass_pct.max(e.mass_pct), com_cm: o.com_cm.max(e.com_cm) }));
        }
    }
    Ok(PayloadRow { scenario: scenario.into(), model, estimator, seed, transient, settled, estimate, crashed: run.summary.crashed })
}

/// Every scenario × model × estimator × seed 1…`seeds`.
pub fn table(seeds: u64) -> Result<Vec<PayloadRow>> {
    let mut rows = Vec::new();
    for scenario in SCENARIOS {
        for model in [ModelKind::Origin, ModelKind::Com] {
            for estimator in [false, true] {
                for seed in 1..=seeds {
                    rows.push(measure(scenario, model, estimator, seed)?);
                }
            }
        }
    }
    Ok(rows)
}

/// The table as text.
pub fn describe(rows: &[PayloadRow]) -> String {
    let mut t = format!(
        "Unknown payloads, in process (mission time); targets with the estimator: transient <= {} cm / {} deg, settled <= {} cm / {} deg, estimate within {} % and {} cm\n",
        TRANSIENT_TARGET.0,
        TRANSIENT_TARGET.1,
        SETTLED_TARGET.0,
        SETTLED_TARGET.1,
        100.0 * ESTIMATE_TARGET.0,
        100.0 * ESTIMATE_TARGET.1
    );
    t += &format!(
        "{:<14} {:<7} {:<9} {:>4}  {:>17}  {:>17}  {:>16}\n",
        "scenario", "model", "estimator", "seed", "transient cm/deg", "settled cm/deg", "estimate %/cm"
    );
    for r in rows {
        let est = r.estimate.map_or("-".to_string(), |e| format!("{:.1} / {:.2}", e.mass_pct, e.com_cm));
        t += &format!(
            "{:<14} {:<7} {:<9} {:>4}  {:>8.2} / {:>6.2}  {:>8.2} / {:>6.2}  {:>16}{}{}\n",
            r.scenario,
            format!("{:?}", r.model).to_lowercase(),
            if r.estimator { "on" } else { "off" },
            r.seed,
            r.transient.altitude_cm,
            r.transient.attitude_deg,
            r.settled.altitude_cm,
            r.settled.attitude_deg,
            est,
            if r.crashed { "  CRASHED" } else { "" },
            if r.meets_targets() { "" } else { "  MISSES TARGET" }
        );
    }
    let with: Vec<&PayloadRow> = rows.iter().filter(|r| r.estimator).collect();
    t += &format!("with the estimator: {}/{} flights within every target\n", with.iter().filter(|r| r.meets_targets()).count(), with.len());
    t
}
