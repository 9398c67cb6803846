//! Deterministic simulation of the swarm (issue 11, item 6): the bugs real processes show one
//! run in nine, found and replayed from a seed.
//!
//! [`Schedule::generate`] turns a seed into a transport and a fault schedule; the
//! [`harness::Harness`] flies it with every agent core, the [`network::Network`] and the rigid
//! plant in one thread on the mission clock; [`Outcome::failures`] judges the run: the safety
//! invariants S1/S3/S4 of [`crate::verify`] on what the plant applied, no crash while the
//! surviving modules can still control the array (ACAI > 0), and one leader followed by every
//! live agent at the end. `mrfa sim --swarm --seed N` replays a seed with its trace.

pub mod harness;
pub mod network;
pub mod schedule;
pub mod sweep;

use crate::{files, verify};
use anyhow::Result;
use array_coordinator::{acai::acai, alloc::MotorHealth, control::gains::GainSet};
use mrfa_shared::{ModuleId, array::ArrayConfig, scenario::Scenario};
pub use schedule::Schedule;
use serde::Serialize;
use std::collections::BTreeMap;

/// What the harness flies: an array, the swarm scenario and its gains.
#[derive(Debug, Clone)]
pub struct SwarmSetup {
    /// The array.
    pub array: ArrayConfig,
    /// The scenario (the shipped `swarm` unless given).
    pub scenario: Scenario,
    /// Gains of the coordinator role.
    pub gains: GainSet,
    /// The scenario as given (a path or shipped name), when not the shipped `swarm`.
    pub scenario_arg: Option<String>,
}

impl SwarmSetup {
    /// The shipped `swarm` scenario on `array` (a path or shipped name).
    pub fn load(array: &str, scenario: Option<&str>) -> Result<Self> {
        let scenario_arg = scenario;
        let scenario = files::load_scenario(scenario.unwrap_or("swarm"))?;
        let gains = files::load_gains(&scenario.control.gains)?;
        Ok(Self {
            array: files::load_array(array)?,
            scenario,
            gains,
            scenario_arg: scenario_arg.filter(|s| *s != "swarm").map(str::to_string),
        })
    }

    /// The command that replays `seed` on this setup.
    pub fn replay_command(&self, seed: u64) -> String {
        let scenario = self.scenario_arg.as_ref().map_or(String::new(), |s| format!(" --scenario {s}"));
        format!("mrfa sim --swarm --array {}{scenario} --seed {seed}", self.array.name)
    }
}

/// The verdict on one seed.
#[derive(Debug, Clone, Serialize)]
pub struct Outcome {
    /// Array name.
    pub array: String,
    /// The schedule flown.
    pub schedule: Schedule,
    /// S1–S4 on the applied setpoints and published commands.
    pub verdict: verify::Verdict,
    /// Why the plant crashed, if it did.
    pub crash: Option<String>,
    /// ACAI of the modules whose agents are alive at the end (killed ones count as dead motors).
    pub acai_of_survivors: Option<f64>,
    /// Per live agent: the leader it follows at the end.
    pub leaders: BTreeMap<ModuleId, ModuleId>,
    /// Live agents that claim leadership at the end.
    pub claimants: Vec<ModuleId>,
    /// Claims of leadership during the flight (the first included).
    pub elections: u64,
    /// Ticks flown.
    pub ticks: u64,
    /// Largest tilt in flight [deg].
    pub max_tilt_deg: f64,
    /// Largest height error in flight [m].
    pub max_height_error_m: f64,
    /// Setpoints the plant refused as older than the ESC timeout.
    pub stale_setpoints_refused: u64,
    /// The command that replays this seed.
    pub replay: String,
}

impl Outcome {
    /// Everything wrong with the run (empty: it passed).
    pub fn failures(&self) -> Vec<String> {
        let mut f: Vec<String> = self
            .verdict
            .violations
            .iter()
            .take(5)
            .map(|v| format!("{} at tick {} (module {}, epoch {}): {}", v.invariant, v.tick, v.module_id, v.epoch, v.detail))
            .collect();
        if self.verdict.violations.len() > 5 {
            f.push(format!("… {} violations in all", self.verdict.violations.len()));
        }
        if let Some(why) = &self.crash
            && self.acai_of_survivors.is_some_and(|a| a > 0.0)
        {
            f.push(format!("crashed ({why}) while the survivors could control it (ACAI {:.4})", self.acai_of_survivors.unwrap_or(0.0)));
        }
        if self.crash.is_none() {
            let followed: Vec<ModuleId> = self.leaders.values().copied().collect();
            let one = self.claimants.len() == 1 && followed.iter().all(|&l| l == self.claimants[0]);
            if !one {
                f.push(format!("no single leader at the end: claimants {:?}, followed {:?}", self.claimants, self.leaders));
            }
        }
        f
    }
}

/// Flies `seed` on `setup`; `trace`: also return the event trace.
pub fn run_seed(setup: &SwarmSetup, seed: u64, trace: bool) -> (Outcome, Vec<harness::TraceLine>) {
    let ids: Vec<ModuleId> = setup.array.modules.iter().map(|m| m.id).collect();
    let schedule = Schedule::generate(seed, &ids);
    let rec = harness::Harness::new(&setup.array, &setup.scenario, &setup.gains, &schedule, trace).run();
    let model = setup.array.model(setup.scenario.control.model);
    let health: Vec<MotorHealth> =
        model.ids.iter().map(|id| if rec.dead.contains(id) { MotorHealth::Dead } else { MotorHealth::Healthy }).collect();
    let outcome = Outcome {
        array: setup.array.name.clone(),
        verdict: verify::check(&rec.applied, &rec.commands),
        crash: rec.crash,
        acai_of_survivors: acai(&model, &health),
        leaders: rec.leaders.iter().map(|(&id, &(l, _))| (id, l)).collect(),
        claimants: rec.leaders.iter().filter(|(_, (_, c))| *c).map(|(&id, _)| id).collect(),
        elections: rec.elections,
        ticks: rec.ticks,
        max_tilt_deg: rec.max_tilt_deg,
        max_height_error_m: rec.max_height_error_m,
        stale_setpoints_refused: rec.stale_setpoints_refused,
        replay: setup.replay_command(seed),
        schedule,
    };
    (outcome, rec.trace)
}
