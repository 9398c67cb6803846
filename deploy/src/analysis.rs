//! The analyses behind `mrfa check`, `alloc`, `reaching-law` and `plant`: plain functions
//! returning serialisable results.

use anyhow::{Context, Result, bail};
use array_coordinator::{
    acai::acai,
    alloc::{Allocator, Method, MotorHealth},
    control::{
        bounds::{SplitVariant, reaching_tmax},
        laws::ReachingGains,
    },
};
use mrfa_shared::{ModuleId, ModuleSpec, array::ArrayConfig, model::ModelKind, scenario::Environment};
use nalgebra::{DMatrix, Vector4};
use plant_sim::{World, rigid::RigidPlant};
use serde::Serialize;

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows()).map(|r| m.row(r).iter().copied().collect()).collect()
}

/// `mrfa check` output.
#[derive(Debug, Serialize)]
pub struct CheckReport {
    /// Array name.
    pub array: String,
    /// Modules, ascending id.
    pub modules: Vec<ModuleSpec>,
    /// Origin module.
    pub origin: ModuleId,
    /// Model reference point.
    pub model: ModelKind,
    /// m_A [kg].
    pub mass_kg: f64,
    /// J about the origin (or the CoM with `--model com`) [kg m²], rows.
    pub inertia_about_origin: Vec<Vec<f64>>,
    /// B_e1, 4×n rows.
    pub b_e1: Vec<Vec<f64>>,
    /// B_e2, 4×n rows.
    pub b_e2: Vec<Vec<f64>>,
    /// Hover PWM per module.
    pub hover_u: Vec<f64>,
    /// rank(B_e1).
    pub rank: usize,
    /// cond(B_e1).
    pub cond: f64,
    /// Controllability margin with every motor healthy.
    pub acai: Option<f64>,
}

/// Builds the check report of `array` about `origin` (default: the array's origin).
pub fn check(array: &ArrayConfig, origin: Option<ModuleId>, kind: ModelKind) -> Result<CheckReport> {
    let origin = origin.unwrap_or(array.origin);
    let model =
        array.model_about(origin, kind).with_context(|| format!("{}: cannot build the model about module {origin}", array.source))?;
    let alloc = Allocator::healthy(&model)?;
    let hover = alloc.unbounded(&model.hover_motor_wrench());
    let svd = model.b_e1.clone().svd(false, false);
    Ok(CheckReport {
        array: array.name.clone(),
        modules: array.modules.clone(),
        origin,
        model: kind,
        mass_kg: model.mass_kg,
        inertia_about_origin: (0..3).map(|r| (0..3).map(|c| model.inertia_kg_m2[(r, c)]).collect()).collect(),
        b_e1: rows(&model.b_e1),
        b_e2: rows(&model.b_e2),
        hover_u: hover.u.iter().copied().collect(),
        rank: model.b_e1.rank(1e-9),
        cond: svd.singular_values.max() / svd.singular_values.min(),
        acai: acai(&model, &vec![MotorHealth::Healthy; model.len()]),
    })
}

/// `mrfa alloc` output.
#[derive(Debug, Serialize)]
pub struct AllocReport {
    /// PWM per module, ascending id.
    pub u: Vec<f64>,
    /// Requested minus produced motor wrench [N, N m, N m, N m].
    pub unattained: [f64; 4],
    /// Module ids (order of `u`).
    pub ids: Vec<ModuleId>,
    /// (12) left the box.
    pub saturated: bool,
    /// Which tier produced `u`.
    pub method: Method,
    /// Controllability margin with these motors.
    pub acai: Option<f64>,
}

/// Allocates the virtual input `tau` = [T_z, τ_x, τ_y, τ_z] (total thrust) for `array`.
pub fn alloc(
    array: &ArrayConfig,
    tau: [f64; 4],
    origin: Option<ModuleId>,
    failed: &[ModuleId],
    stuck: &[(ModuleId, f64)],
    bounded: bool,
) -> Result<AllocReport> {
    let origin = origin.unwrap_or(array.origin);
    let model = array.model_about(origin, ModelKind::Origin)?;
    let mut health = vec![MotorHealth::Healthy; model.len()];
    for &id in failed {
        let i = model.index_of(id).with_context(|| format!("--failed: module {id} is not in array {}", array.name))?;
        health[i] = MotorHealth::Dead;
    }
    for &(id, u) in stuck {
        let i = model.index_of(id).with_context(|| format!("--stuck: module {id} is not in array {}", array.name))?;
        if !(0.0..=1.0).contains(&u) {
            bail!("--stuck: module {id} value {u} must be in [0, 1]");
        }
        health[i] = MotorHealth::Stuck(u);
    }
    if tau.iter().any(|x| !x.is_finite()) {
        bail!("--wrench: values must be finite, got {tau:?}");
    }
    let allocator = Allocator::new(&model, &health).context("cannot allocate with these motors")?;
    let wrench = model.motor_wrench(&Vector4::from(tau));
    let a = if bounded { allocator.bounded(&wrench) } else { allocator.unbounded(&wrench) };
    Ok(AllocReport {
        u: a.u.iter().copied().collect(),
        unattained: a.unattained.into(),
        ids: model.ids.clone(),
        saturated: a.saturated,
        method: a.method,
        acai: acai(&model, &health),
    })
}

/// One Fig.-5 run.
#[derive(Debug, Serialize)]
pub struct ReachRun {
    /// Initial state.
    pub x0: f64,
    /// First time x reaches 0 [s] (None: not within the horizon).
    pub t_reach_s: Option<f64>,
    /// (t, x) every 1 ms, for plots.
    #[serde(skip)]
    pub trace: Vec<(f64, f64)>,
}

/// `mrfa reaching-law` output.
#[derive(Debug, Serialize)]
pub struct ReachReport {
    /// Bound (22) [s].
    pub tmax_s: f64,
    /// Disturbance bound used.
    pub dbar: f64,
    /// Δ used.
    pub delta: f64,
    /// The six runs of Fig. 5.
    pub runs: Vec<ReachRun>,
}

/// The six initial states of Fig. 5.
pub const FIG5_X0: [f64; 6] = [8.0, 10.0, -5.0, -14.0, 16.0, 20.0];

/// Simulates ẋ = (21) + sin(10 t) from the Fig.-5 initial states (RK4, dt = 1e-5 s).
pub fn reaching_law(g: &ReachingGains, dbar: f64, delta: f64) -> Result<ReachReport> {
    if g.k3.is_nan() || g.k3 <= dbar {
        bail!("k3 = {} must exceed dbar = {dbar} (Lemma 2 needs k3 - dbar > 0)", g.k3);
    }
    if !(delta > 0.0 && delta <= 1.0) {
        bail!("delta = {delta} must be in (0, 1]");
    }
    let tmax = reaching_tmax(g, dbar, delta, SplitVariant::Optimal);
    let f = |t: f64, x: f64| g.rate(x) + (10.0 * t).sin();
    let dt = 1e-5;
    let horizon = 3.0;
    let runs = FIG5_X0
        .iter()
        .map(|&x0| {
            let (mut t, mut x) = (0.0, x0);
            let mut reach = None;
            let mut trace = vec![(0.0, x0)];
            let mut k = 0u64;
            while t < horizon {
                let k1 = f(t, x);
                let k2 = f(t + dt / 2.0, x + dt / 2.0 * k1);
                let k3 = f(t + dt / 2.0, x + dt / 2.0 * k2);
                let k4 = f(t + dt, x + dt * k3);
                let nx = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
                // RK4 on the discontinuous sign term can park a hair above 0: |x| <= 1e-4 counts as reached.
                if reach.is_none() && (nx.abs() <= 1e-4 || nx.signum() != x0.signum()) {
                    reach = Some(if nx.signum() != x0.signum() { t + dt * x / (x - nx) } else { t + dt });
                }
                x = nx;
                t += dt;
                k += 1;
                if k.is_multiple_of(100) {
                    trace.push((t, x));
                }
            }
            ReachRun { x0, t_reach_s: reach, trace }
        })
        .collect();
    Ok(ReachReport { tmax_s: tmax, dbar, delta, runs })
}

/// One sample of `mrfa plant`.
#[derive(Debug, Serialize)]
pub struct PlantSample {
    /// Time [s].
    pub t: f64,
    /// CoM position, earth frame [m].
    pub com_pos_m: [f64; 3],
    /// world_from_body, [w, x, y, z].
    pub quat_wxyz: [f64; 4],
    /// Body rates [rad/s].
    pub rate_rad_s: [f64; 3],
}

/// `mrfa plant` output.
#[derive(Debug, Serialize)]
pub struct PlantReport {
    /// CoM relative to the origin module, array frame [m].
    pub com_in_array_m: [f64; 2],
    /// Samples every 10 ms.
    pub samples: Vec<PlantSample>,
}

/// Parses a command CSV: header `t,u_1..u_n` (or any names), rows of numbers; t increasing;
/// `#` starts a comment line. Read with the `csv` crate; every bad row is an error naming the
/// file, the line and the column.
pub fn parse_commands(text: &str, file: &str, n: usize) -> Result<Vec<(f64, Vec<f64>)>> {
    let mut reader =
        csv::ReaderBuilder::new().has_headers(false).flexible(true).comment(Some(b'#')).trim(csv::Trim::All).from_reader(text.as_bytes());
    let mut rows: Vec<(f64, Vec<f64>)> = Vec::new();
    for record in reader.records() {
        let record = record.with_context(|| format!("{file}: malformed CSV"))?;
        let line = record.position().map_or(0, |p| p.line());
        if record.iter().all(str::is_empty) {
            continue;
        }
        let first_is_number = record.get(0).is_some_and(|t| t.parse::<f64>().is_ok());
        if rows.is_empty() && !first_is_number {
            if record.len() != n + 1 {
                bail!("{file}:{line}: header has {} columns, expected t and {n} motor columns", record.len());
            }
            continue; // header
        }
        if record.len() != n + 1 {
            bail!("{file}:{line}: {} columns, expected t and {n} motor columns", record.len());
        }
        let nums: Vec<f64> = record
            .iter()
            .enumerate()
            .map(|(c, s)| {
                s.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .with_context(|| format!("{file}:{line}: column {}: {s:?} is not a finite number", c + 1))
            })
            .collect::<Result<_>>()?;
        if let Some((t_prev, _)) = rows.last()
            && nums[0] <= *t_prev
        {
            bail!("{file}:{line}: t = {} is not after the previous row's t = {t_prev}", nums[0]);
        }
        rows.push((nums[0], nums[1..].to_vec()));
    }
    if rows.is_empty() {
        bail!("{file}: no command rows");
    }
    Ok(rows)
}

/// Open-loop run of the rigid plant from rest at `height_m` with zero-order-held commands.
pub fn plant(array: &ArrayConfig, commands: &[(f64, Vec<f64>)], duration_s: f64, height_m: f64, env: Environment) -> Result<PlantReport> {
    if !(duration_s.is_finite() && duration_s > 0.0) {
        bail!("--duration {duration_s} must be finite and > 0");
    }
    if !height_m.is_finite() {
        bail!("--height {height_m} must be finite");
    }
    let mut plant = RigidPlant::new(&array.modules, &array.params, env.clone(), 0, height_m, false);
    let (_, com, _) = plant.mass_properties();
    let origin = array.module(array.origin).expect("origin").cell.centre_m(array.params.side_m);
    let dt = env.physics_dt_s;
    let steps = (duration_s / dt).round() as u64;
    let per_sample = (0.01 / dt).round().max(1.0) as u64;
    let mut samples = Vec::new();
    let mut row = 0usize;
    let zero = vec![0.0; array.modules.len()];
    let record = |plant: &RigidPlant, samples: &mut Vec<PlantSample>| {
        let t = plant.truth();
        let q = t.world_from_body.quaternion();
        samples.push(PlantSample {
            t: t.t_s,
            com_pos_m: t.com_pos_m.into(),
            quat_wxyz: [q.w, q.i, q.j, q.k],
            rate_rad_s: t.body_rate_rad_s.into(),
        });
    };
    record(&plant, &mut samples);
    for k in 0..steps {
        let t = k as f64 * dt;
        while row + 1 < commands.len() && commands[row + 1].0 <= t + 1e-12 {
            row += 1;
        }
        let u = if commands[0].0 <= t + 1e-12 { &commands[row].1 } else { &zero };
        plant.set_commands(t, u);
        plant.step(dt);
        if (k + 1) % per_sample == 0 {
            record(&plant, &mut samples);
        }
    }
    Ok(PlantReport { com_in_array_m: [com.x - origin.x, com.y - origin.y], samples })
}
