//! The in-process simulator: plant, sensors and coordinator in one loop, no transport.
//! It is the reproduction of the paper and the reference a lockstep distributed run must match.

use anyhow::{Context, Result};
use array_coordinator::{
    alloc::MotorHealth,
    control::{ftsmc::Controller, gains::GainSet},
    coordinator::{Coordinator, Measurement},
};
use mrfa_shared::{
    array::ArrayConfig,
    model::{ArrayModel, ModelKind},
    scenario::{ControllerKind, PlantKind, Scenario},
};
use nalgebra::Vector3;
use plant_sim::{World, paper::PaperPlant, rigid::RigidPlant};
use serde::Serialize;

/// Everything a run needs.
#[derive(Debug, Clone)]
pub struct SimSetup {
    /// Array.
    pub array: ArrayConfig,
    /// Scenario.
    pub scenario: Scenario,
    /// Gains.
    pub gains: GainSet,
    /// Control law (overrides the scenario's).
    pub controller: ControllerKind,
    /// Plant (overrides the scenario's).
    pub plant: PlantKind,
    /// Model reference point (overrides the scenario's).
    pub model: ModelKind,
    /// Seed (overrides the scenario's).
    pub seed: u64,
}

/// One logged control tick (state at the end of the tick).
#[derive(Debug, Clone, Serialize)]
pub struct Sample {
    /// Time [s].
    pub t_s: f64,
    /// References [z, φ, θ, ψ].
    pub reference: [f64; 4],
    /// True [z of the reference point, φ, θ, ψ].
    pub actual: [f64; 4],
    /// Virtual input [T_z, τ_x, τ_y, τ_z] (total thrust) commanded this tick.
    pub tau: [f64; 4],
    /// Σ K_f u_i [N].
    pub thrust_sum_n: f64,
    /// Motors armed.
    pub armed: bool,
    /// (12) left the box this tick.
    pub saturated: bool,
    /// Some of the wrench was not attained.
    pub unattained: bool,
    /// Resting on the ground.
    pub grounded: bool,
    /// True CoM position, earth frame [m].
    pub com_pos_m: [f64; 3],
    /// True attitude world_from_body [w, x, y, z].
    pub quat_wxyz: [f64; 4],
    /// True body rates [rad/s].
    pub body_rate_rad_s: [f64; 3],
    /// True mass [kg] and CoM in the lattice frame [m] (x, y): a payload included.
    pub true_mass_kg: f64,
    /// See `true_mass_kg`.
    pub true_com_m: [f64; 2],
    /// The coordinator's estimate of the same (None: `[control.estimator]` off).
    pub estimated: Option<(f64, [f64; 2])>,
}

/// A scenario event as the in-process simulator met it.
#[derive(Debug, Clone, Serialize)]
pub struct SimEvent {
    /// Mission time [s].
    pub t_s: f64,
    /// Kind (as in scenario files).
    pub kind: &'static str,
    /// Applied to the world; false: the in-process simulator cannot (kills, faults, docking
    /// and partitions need the agents: `mrfa fly`, or `mrfa sim --swarm` for elections).
    pub applied: bool,
    /// What happened, or why not.
    pub message: String,
}

/// Per-channel numbers.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Channels {
    /// Height [m].
    pub z: f64,
    /// Roll [rad].
    pub phi: f64,
    /// Pitch [rad].
    pub theta: f64,
    /// Yaw [rad].
    pub psi: f64,
}

impl Channels {
    fn from(a: [f64; 4]) -> Self {
        Self { z: a[0], phi: a[1], theta: a[2], psi: a[3] }
    }
}

/// Final state.
#[derive(Debug, Clone, Serialize)]
pub struct FinalState {
    /// Time [s].
    pub t_s: f64,
    /// [z, φ, θ, ψ] (z of the reference point).
    pub z_m: f64,
    /// Roll [rad].
    pub phi_rad: f64,
    /// Pitch [rad].
    pub theta_rad: f64,
    /// Yaw [rad].
    pub psi_rad: f64,
    /// CoM position, earth frame [m].
    pub com_pos_m: [f64; 3],
    /// CoM velocity [m/s].
    pub com_vel_m_s: [f64; 3],
    /// On the ground.
    pub grounded: bool,
}

/// Summary of a run (the `--json` output of `mrfa sim`).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Array name.
    pub array: String,
    /// Scenario name.
    pub scenario: String,
    /// Control law.
    pub controller: ControllerKind,
    /// Plant.
    pub plant: PlantKind,
    /// Model reference point.
    pub model: ModelKind,
    /// Seed.
    pub seed: u64,
    /// Control period [s] (the accumulated error is a sum over these samples).
    pub dt_s: f64,
    /// Control ticks.
    pub ticks: u64,
    /// Σ |x_d(t_k) − x(t_k)| over all ticks (MATH.md §11).
    pub accumulated_error: Channels,
    /// max |x_d − x| in flight: airborne with the motors armed (the free drop after the
    /// touchdown disarm is not tracking).
    pub max_abs_error: Channels,
    /// State at the end.
    pub final_state: FinalState,
    /// Smallest motor command.
    pub u_min: f64,
    /// Largest motor command.
    pub u_max: f64,
    /// Armed ticks where (12) left [0, 1]ⁿ.
    pub saturated_fraction: f64,
    /// Armed ticks where the wrench was not attained.
    pub unattained_fraction: f64,
    /// True when the plant logged a crash.
    pub crashed: bool,
    /// Why.
    pub crash_reason: Option<String>,
    /// The scenario's events (payload, payload_drop and gust are applied in process).
    pub events: Vec<SimEvent>,
    /// The payload estimate at the end (None: `[control.estimator]` off): mass [kg] and CoM
    /// in the lattice frame [m].
    pub final_estimate: Option<(f64, [f64; 2])>,
    /// Sudden changes the estimator declared (its quick estimate left the flown one).
    pub estimator_changes: Option<u64>,
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct SimRun {
    /// Summary.
    pub summary: Summary,
    /// Every tick.
    pub samples: Vec<Sample>,
    /// Module ids, ascending (column order of `u`).
    pub ids: Vec<u16>,
    /// Every tick's motor commands, ascending id, one row of `ids.len()` per sample (one
    /// buffer, not a vector per tick: [`SimRun::u_at`]).
    pub u: Vec<f64>,
    /// Total mass [kg].
    pub mass_kg: f64,
}

impl SimRun {
    /// The motor commands of sample `k`, ascending id.
    pub fn u_at(&self, k: usize) -> &[f64] {
        let n = self.ids.len();
        &self.u[k * n..(k + 1) * n]
    }
}

impl SimSetup {
    /// A setup with the scenario's own choices.
    pub fn new(array: ArrayConfig, scenario: Scenario, gains: GainSet) -> Self {
        Self {
            controller: scenario.control.controller,
            plant: scenario.plant,
            model: scenario.control.model,
            seed: scenario.seed,
            array,
            scenario,
            gains,
        }
    }
}

/// Runs the scenario; `progress` is called with the tick count every 100 ticks.
pub fn run(setup: &SimSetup, progress: &mut dyn FnMut(u64)) -> Result<SimRun> {
    let sc = &setup.scenario;
    let model = setup.array.model(setup.model);
    let mut world = build_world(setup);
    let own_index = model.index_of(setup.array.origin).context("origin not in model")?;
    let mut coordinator = build_coordinator(setup, &model)?;
    let dt = sc.control_dt_s();
    let physics_dt = if setup.plant == PlantKind::Paper { sc.environment.physics_dt_s.min(dt) } else { sc.environment.physics_dt_s };
    let substeps = (dt / physics_dt).round().max(1.0) as usize;
    let ticks = sc.ticks();
    let mut samples = Vec::with_capacity(ticks as usize);
    let mut u_rows = Vec::with_capacity(ticks as usize * model.len());
    let mut tally = Tally::new();
    let schedule = sc.schedule(setup.seed, &model.ids);
    let mut due = schedule.iter().peekable();
    let mut events = Vec::with_capacity(schedule.len());
    let mut truth = world.truth();
    for k in 0..ticks {
        let t = k as f64 * dt;
        while let Some(ev) = due.next_if(|e| e.t_s <= t + 1e-9) {
            let (applied, message) = match world.apply(&ev.action) {
                Ok(m) => (true, m),
                Err(m) => (false, m),
            };
            events.push(SimEvent { t_s: ev.t_s, kind: ev.action.kind(), applied, message });
        }
        let s = world.sense_module(own_index);
        let meas = Measurement {
            z_m: s.z_m,
            vz_m_s: s.vz_m_s,
            euler_rad: Vector3::from(s.euler_rad),
            body_rate_rad_s: Vector3::from(s.body_rate_rad_s),
        };
        let out = coordinator.tick(t, &meas);
        world.set_commands(t, out.u.as_slice());
        // `SimRun::u_at` reads rows of `ids.len()`: every tick must give one command a module.
        anyhow::ensure!(out.u.len() == model.len(), "tick {k}: {} motor commands for {} modules", out.u.len(), model.len());
        let row = u_rows.len();
        u_rows.extend_from_slice(out.u.as_slice());
        let (tau, armed) = (out.control.tau, out.armed);
        let (saturated, unattained) = match &out.allocation {
            Some(a) => (a.saturated, a.unattained.norm() > 1e-6 * (1.0 + tau.norm())),
            None => (false, false),
        };
        let u = &u_rows[row..];
        for _ in 0..substeps {
            world.step(physics_dt);
        }
        world.truth_into(&mut truth);
        let t_next = (k + 1) as f64 * dt;
        let refs = sc.profile.at(t_next);
        let euler = truth.euler_rad;
        let actual = [truth.point_m(&model.reference_in_lattice_m).z, euler[0], euler[1], euler[2]];
        let reference = [refs[0].value, refs[1].value, refs[2].value, refs[3].value];
        let sample = Sample {
            t_s: t_next,
            reference,
            actual,
            tau: [tau[0], tau[1], tau[2], tau[3]],
            thrust_sum_n: u.iter().sum::<f64>() * setup.array.params.kf_n,
            armed,
            saturated,
            unattained,
            grounded: truth.grounded,
            com_pos_m: truth.com_pos_m.into(),
            quat_wxyz: {
                let q = truth.world_from_body.quaternion();
                [q.w, q.i, q.j, q.k]
            },
            body_rate_rad_s: truth.body_rate_rad_s.into(),
            true_mass_kg: truth.mass_kg,
            true_com_m: [truth.com_in_lattice_m.x, truth.com_in_lattice_m.y],
            estimated: estimated(&coordinator),
        };
        tally.add(&sample, u);
        samples.push(sample);
        if k.is_multiple_of(100) {
            progress(k);
        }
    }
    let summary = summarize(setup, &model.reference_in_lattice_m, world.as_ref(), &tally, events, &coordinator);
    Ok(SimRun { summary, samples, ids: model.ids.clone(), u: u_rows, mass_kg: model.mass_kg })
}

/// The plant the setup names, at the scenario's initial state.
fn build_world(setup: &SimSetup) -> Box<dyn World> {
    let (sc, array) = (&setup.scenario, &setup.array);
    let initial_euler = Vector3::new(sc.initial.roll_deg.to_radians(), sc.initial.pitch_deg.to_radians(), sc.initial.yaw_deg.to_radians());
    match setup.plant {
        PlantKind::Paper => {
            let paper_model = array.model(ModelKind::Origin);
            Box::new(PaperPlant::new(paper_model, sc.disturbance.clone(), setup.seed, sc.initial.z_m, initial_euler))
        }
        PlantKind::Rigid => {
            let mut p =
                RigidPlant::new(&array.modules, &array.params, sc.environment.clone(), setup.seed, sc.initial.z_m, sc.initial.on_ground);
            p.set_euler(initial_euler);
            Box::new(p)
        }
    }
}

/// The origin module's coordinator over `model`, every motor healthy.
fn build_coordinator(setup: &SimSetup, model: &ArrayModel) -> Result<Coordinator> {
    let sc = &setup.scenario;
    let controller = Controller::new(setup.gains.clone(), setup.controller);
    let mut options = sc.control.clone();
    options.model = setup.model;
    Coordinator::new(model.clone(), vec![MotorHealth::Healthy; model.len()], controller, sc.profile.clone(), options, setup.array.origin)
        .context("failed to prepare the coordinator")
}

/// What the summary accumulates tick by tick.
struct Tally {
    accumulated: [f64; 4],
    max_in_flight: [f64; 4],
    u_min: f64,
    u_max: f64,
    armed_ticks: u64,
    saturated: u64,
    unattained: u64,
}

impl Tally {
    fn new() -> Self {
        Self {
            accumulated: [0.0; 4],
            max_in_flight: [0.0; 4],
            u_min: f64::INFINITY,
            u_max: f64::NEG_INFINITY,
            armed_ticks: 0,
            saturated: 0,
            unattained: 0,
        }
    }

    fn add(&mut self, s: &Sample, u: &[f64]) {
        let error = crate::flight::tracking_error(s.actual, s.reference);
        let in_flight = !s.grounded && s.armed;
        for ((acc, max), e) in self.accumulated.iter_mut().zip(&mut self.max_in_flight).zip(error) {
            *acc += e;
            if in_flight {
                *max = max.max(e);
            }
        }
        if s.armed {
            self.armed_ticks += 1;
            self.saturated += s.saturated as u64;
            self.unattained += s.unattained as u64;
            for &x in u {
                self.u_min = self.u_min.min(x);
                self.u_max = self.u_max.max(x);
            }
        }
    }

    /// The fraction of armed ticks `x` is.
    fn of_armed(&self, x: u64) -> f64 {
        if self.armed_ticks == 0 { 0.0 } else { x as f64 / self.armed_ticks as f64 }
    }
}

/// The summary of a finished run.
fn summarize(
    setup: &SimSetup,
    reference_point: &Vector3<f64>,
    world: &dyn World,
    tally: &Tally,
    events: Vec<SimEvent>,
    coordinator: &Coordinator,
) -> Summary {
    let truth = world.truth();
    let euler = truth.euler_rad;
    let finite_or_zero = |v: f64| if v.is_finite() { v } else { 0.0 };
    Summary {
        array: setup.array.name.clone(),
        scenario: setup.scenario.name.clone(),
        controller: setup.controller,
        plant: setup.plant,
        model: setup.model,
        seed: setup.seed,
        dt_s: setup.scenario.control_dt_s(),
        ticks: setup.scenario.ticks(),
        accumulated_error: Channels::from(tally.accumulated),
        max_abs_error: Channels::from(tally.max_in_flight),
        final_state: FinalState {
            t_s: truth.t_s,
            z_m: truth.point_m(reference_point).z,
            phi_rad: euler[0],
            theta_rad: euler[1],
            psi_rad: euler[2],
            com_pos_m: truth.com_pos_m.into(),
            com_vel_m_s: truth.com_vel_m_s.into(),
            grounded: truth.grounded,
        },
        u_min: finite_or_zero(tally.u_min),
        u_max: finite_or_zero(tally.u_max),
        saturated_fraction: tally.of_armed(tally.saturated),
        unattained_fraction: tally.of_armed(tally.unattained),
        crashed: truth.crash.is_some(),
        crash_reason: truth.crash.map(|(t, why)| format!("t = {t:.3} s: {why}")),
        events,
        final_estimate: estimated(coordinator),
        estimator_changes: coordinator.estimator().map(|e| e.changes()),
    }
}

/// Writes `estimate.csv` (nothing when the estimator was off).
pub fn write_estimates(run: &SimRun, path: &std::path::Path) -> Result<()> {
    use mrfa_shared::logs::{CsvLog, ESTIMATE_COLUMNS, EstimateRecord, round_us};
    if run.samples.iter().all(|s| s.estimated.is_none()) {
        return Ok(());
    }
    let mut log = CsvLog::create(path, &ESTIMATE_COLUMNS)?;
    for s in &run.samples {
        let Some((mass_kg, [com_x_m, com_y_m])) = s.estimated else { continue };
        let [true_com_x_m, true_com_y_m] = s.true_com_m;
        log.write(&EstimateRecord {
            t_s: round_us(s.t_s),
            true_mass_kg: s.true_mass_kg,
            true_com_x_m,
            true_com_y_m,
            mass_kg,
            com_x_m,
            com_y_m,
        })?;
    }
    log.flush()?;
    Ok(())
}

/// The coordinator's payload estimate as total mass and lattice-frame CoM.
fn estimated(c: &Coordinator) -> Option<(f64, [f64; 2])> {
    c.payload_estimate().map(|e| e.totals(&c.nominal(), &c.model().reference_in_lattice_m))
}

/// Writes `trajectory.csv` (through the one log schema, [`mrfa_shared::logs`]).
pub fn write_csv(run: &SimRun, path: &std::path::Path) -> Result<()> {
    use mrfa_shared::logs::{CsvLog, TrajectoryRecord, round_us, trajectory_header};
    let mut log = CsvLog::create(path, &trajectory_header(&run.ids))?;
    for (k, s) in run.samples.iter().enumerate() {
        let [z_d, phi_d, theta_d, psi_d] = s.reference;
        let [z, phi, theta, psi] = s.actual;
        let [tz, tx, ty, tzz] = s.tau;
        log.write(&TrajectoryRecord {
            t_s: round_us(s.t_s),
            z_d_m: z_d,
            z_m: z,
            phi_d_rad: phi_d,
            phi_rad: phi,
            theta_d_rad: theta_d,
            theta_rad: theta,
            psi_d_rad: psi_d,
            psi_rad: psi,
            tz_n: tz,
            tau_x_nm: tx,
            tau_y_nm: ty,
            tau_z_nm: tzz,
            thrust_sum_n: s.thrust_sum_n,
            armed: s.armed,
            saturated: s.saturated,
            grounded: s.grounded,
            u: run.u_at(k).to_vec(),
        })?;
    }
    log.flush()?;
    Ok(())
}
