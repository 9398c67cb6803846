//! Scenario files (TOML): which plant, reference profile, disturbances, environment and the
//! coordinator's options. Unknown keys are rejected; every error names the file and field.

use crate::{
    events::{RawEvent, Soak, TimedEvent},
    model::ModelKind,
    profile::{Channel, Profile},
};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Which world the scenario flies in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlantKind {
    /// (4)–(5)+(6) integrated exactly as the controller assumes (paper reproduction only).
    Paper,
    /// The true rigid body of MATH.md §14.
    Rigid,
}

/// Which control law runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// The paper's fixed-time SMC with varying exponent coefficient.
    Ftsmc,
    /// The comparison controller [29] (Lemma-1 law, hard sign).
    Ref29,
}

/// Which modules may lead (ARCHITECTURE.md §3, "Leadership under partition").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ElectionRule {
    /// A side leads only while it sees a strict majority of the docked modules, or exactly half
    /// including the leader in office; a leader that sees less stands down and its side holds.
    #[default]
    Quorum,
    /// Any side with at least four live modules may claim; an incumbent leads whatever it
    /// sees (the rule before issue 11: two sides of ≥ 4 both lead).
    Live4,
}

/// `[election]`: the agents' election options.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ElectionOptions {
    /// The rule (default `quorum`).
    pub rule: ElectionRule,
}

/// Coordinator options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlOptions {
    /// Control law.
    pub controller: ControllerKind,
    /// Gain set: a name in `deploy/params/` or a path.
    pub gains: String,
    /// Model reference point.
    pub model: ModelKind,
    /// true: bounded allocation u ∈ [0, 1] (MATH.md §13); false: plain (12), unbounded.
    pub saturation: bool,
    /// true: feed the commanded vertical acceleration's moment about the reference point
    /// forward ([`crate::model::ArrayModel::acceleration_moment`]); false: the paper's (10) only.
    pub acceleration_feedforward: bool,
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// Motors are held at 0 until this time [s].
    pub arm_s: f64,
    /// After this time, touching the ground disarms (None: never).
    pub land_after_s: Option<f64>,
    /// Length of the ramp that brings a joining, restarted or recovered module's column into
    /// the allocation, and a gracefully leaving one's out to its own weight [s] (0: at once).
    pub ramp_s: f64,
    /// `[control.estimator]`: the online estimate of an unknown payload's mass and moment.
    pub estimator: EstimatorOptions,
}

/// `[control.estimator]`: the online mass and centre-of-mass estimator (docs/control.md,
/// "Unknown payloads").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorOptions {
    /// Estimate and correct the model (false: the nominal model only).
    pub enabled: bool,
    /// Forgetting time constant of the least squares flown with: the data of the last
    /// `window_s` seconds count [s].
    pub window_s: f64,
    /// Forgetting time constant of the quick estimate that watches for a sudden change [s].
    pub change_window_s: f64,
    /// A change is declared when the quick estimate's mass leaves the flown one's by this
    /// fraction of the nominal mass …
    pub change_mass_fraction: f64,
    /// … or its centre of mass by this distance [m]; the flown estimate then restarts from
    /// the quick one's data.
    pub change_com_m: f64,
    /// Time constant of the low-pass filter both sides of the regression go through (it
    /// differentiates the vertical speed and the body rates) [s].
    pub filter_s: f64,
    /// The motors' first-order lag the estimator assumes between command and thrust [s].
    pub motor_tau_s: f64,
    /// No update below this height (ground effect and contact) [m].
    pub min_height_m: f64,
}

impl Default for EstimatorOptions {
    fn default() -> Self {
        Self {
            enabled: false,
            window_s: 1.0,
            change_window_s: 0.03,
            change_mass_fraction: 0.1,
            change_com_m: 0.03,
            filter_s: 0.02,
            motor_tau_s: 0.02,
            min_height_m: 0.3,
        }
    }
}

impl Default for ControlOptions {
    fn default() -> Self {
        Self {
            controller: ControllerKind::Ftsmc,
            gains: "table-iii".into(),
            model: ModelKind::Origin,
            saturation: false,
            acceleration_feedforward: false,
            rate_hz: 1000.0,
            arm_s: 0.0,
            land_after_s: None,
            ramp_s: 0.25,
            estimator: EstimatorOptions::default(),
        }
    }
}

/// Reference knots as written in the file (angles in degrees).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProfileFile {
    /// Height knots [[t_s, z_m], …].
    pub z_m: Vec<(f64, f64)>,
    /// Roll knots [[t_s, deg], …].
    pub roll_deg: Vec<(f64, f64)>,
    /// Pitch knots.
    pub pitch_deg: Vec<(f64, f64)>,
    /// Yaw knots.
    pub yaw_deg: Vec<(f64, f64)>,
}

/// Initial state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Initial {
    /// Height of the reference point [m].
    pub z_m: f64,
    /// Roll [deg].
    pub roll_deg: f64,
    /// Pitch [deg].
    pub pitch_deg: f64,
    /// Yaw [deg].
    pub yaw_deg: f64,
    /// Resting on the ground (rigid plant).
    pub on_ground: bool,
}

impl Default for Initial {
    fn default() -> Self {
        Self { z_m: 0.0, roll_deg: 0.0, pitch_deg: 0.0, yaw_deg: 0.0, on_ground: false }
    }
}

/// A sinusoid a·sin(2π f t).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sine {
    /// Amplitude (acceleration units of the channel).
    pub amplitude: f64,
    /// Frequency [Hz].
    pub freq_hz: f64,
}

/// The paper's disturbances h(t), entering each channel as an acceleration (MATH.md §11).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Disturbance {
    /// Band-limited white-noise power (0 = none).
    pub noise_power: f64,
    /// Its sample time [s].
    pub noise_sample_s: f64,
    /// Deterministic sinusoids added on every channel.
    pub sines: Vec<Sine>,
}

impl Default for Disturbance {
    fn default() -> Self {
        Self { noise_power: 0.0, noise_sample_s: 0.1, sines: Vec::new() }
    }
}

/// Sensor noise standard deviations per sample.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorNoise {
    /// Euler angles [rad].
    pub angle_rad: f64,
    /// Body rates [rad/s].
    pub rate_rad_s: f64,
    /// Module height [m].
    pub height_m: f64,
    /// Module vertical speed [m/s].
    pub vertical_speed_m_s: f64,
}

/// The rigid plant's environment (MATH.md §14–§15).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Environment {
    /// Physics step [s].
    pub physics_dt_s: f64,
    /// Motor lag τ_m [s] (0 = ideal).
    pub motor_tau_s: f64,
    /// ESC timeout [s]: a setpoint older than this is replaced by 0.
    pub esc_timeout_s: f64,
    /// Gust force σ per earth axis, at the CoM [N].
    pub gust_force_sigma_n: f64,
    /// Gust torque σ per body axis [N m].
    pub gust_torque_sigma_nm: f64,
    /// Gust redraw period [s].
    pub gust_period_s: f64,
    /// Sensor noise.
    pub sensor_noise: SensorNoise,
}

impl Default for Environment {
    fn default() -> Self {
        Self {
            physics_dt_s: 0.0005,
            motor_tau_s: 0.02,
            esc_timeout_s: 0.05,
            gust_force_sigma_n: 0.0,
            gust_torque_sigma_nm: 0.0,
            gust_period_s: 0.1,
            sensor_noise: SensorNoise::default(),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: String,
    #[serde(default)]
    description: String,
    array: String,
    plant: PlantKind,
    duration_s: f64,
    #[serde(default)]
    seed: u64,
    #[serde(default)]
    control: ControlOptions,
    #[serde(default)]
    election: ElectionOptions,
    #[serde(default)]
    profile: ProfileFile,
    #[serde(default)]
    initial: Initial,
    #[serde(default)]
    disturbance: Disturbance,
    #[serde(default)]
    environment: Environment,
    #[serde(default)]
    events: Vec<RawEvent>,
    #[serde(default)]
    soak: Option<Soak>,
}

/// A validated scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// One line for humans.
    pub description: String,
    /// Default array (name in `deploy/arrays/` or path).
    pub array: String,
    /// World.
    pub plant: PlantKind,
    /// Flight duration [s].
    pub duration_s: f64,
    /// Seed of every random source.
    pub seed: u64,
    /// Coordinator options.
    pub control: ControlOptions,
    /// Election options.
    pub election: ElectionOptions,
    /// Reference profile (radians).
    pub profile: Profile,
    /// The profile as written.
    pub profile_file: ProfileFile,
    /// Initial state.
    pub initial: Initial,
    /// Paper-plant disturbances.
    pub disturbance: Disturbance,
    /// Rigid-plant environment.
    pub environment: Environment,
    /// Timed events (`[[events]]`), sorted by time.
    pub events: Vec<TimedEvent>,
    /// Seeded random incidents (`[soak]`).
    pub soak: Option<Soak>,
    /// Source file.
    pub source: String,
}

/// A problem with a scenario file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {problem}")]
pub struct ScenarioError {
    /// File.
    pub file: String,
    /// What is wrong (names the field and value).
    pub problem: String,
}

impl Scenario {
    /// Loads a scenario file.
    pub fn from_file(path: &Path) -> Result<Self, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError { file: file.clone(), problem: format!("cannot read: {e}") })?;
        Self::from_str(&text, &file)
    }

    /// Parses and validates scenario TOML.
    #[allow(clippy::should_implement_trait)]
    pub fn from_str(text: &str, file: &str) -> Result<Self, ScenarioError> {
        let err = |problem: String| ScenarioError { file: file.to_string(), problem };
        let raw: RawScenario = toml::from_str(text).map_err(|e| err(e.to_string().trim_end().to_string()))?;
        check_numbers(&raw).map_err(err)?;
        let profile = profile_of(&raw).map_err(err)?;
        let events = events_of(&raw).map_err(err)?;
        if let Some(s) = &raw.soak {
            s.validate().map_err(err)?;
        }
        Ok(Self {
            name: raw.name,
            description: raw.description,
            array: raw.array,
            plant: raw.plant,
            duration_s: raw.duration_s,
            seed: raw.seed,
            control: raw.control,
            election: raw.election,
            profile,
            profile_file: raw.profile,
            initial: raw.initial,
            disturbance: raw.disturbance,
            environment: raw.environment,
            events,
            soak: raw.soak,
            source: file.to_string(),
        })
    }

    /// Control period [s].
    pub fn control_dt_s(&self) -> f64 {
        1.0 / self.control.rate_hz
    }
    /// Every timed action of this flight for `seed` (events and soak incidents) over the
    /// modules `ids` present at start.
    pub fn schedule(&self, seed: u64, ids: &[crate::ModuleId]) -> Vec<TimedEvent> {
        crate::events::schedule(&self.events, self.soak.as_ref(), seed, ids)
    }
    /// Number of control ticks.
    pub fn ticks(&self) -> u64 {
        (self.duration_s * self.control.rate_hz).round() as u64
    }
}

/// Every number of a scenario in its range (the problem names the field and value).
fn check_numbers(raw: &RawScenario) -> Result<(), String> {
    let positive = |field: &str, v: f64| {
        if v.is_finite() && v > 0.0 { Ok(()) } else { Err(format!("field `{field}` = {v} must be finite and > 0")) }
    };
    let non_negative = |field: &str, v: f64| {
        if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(format!("field `{field}` = {v} must be finite and >= 0")) }
    };
    positive("duration_s", raw.duration_s)?;
    positive("control.rate_hz", raw.control.rate_hz)?;
    non_negative("control.arm_s", raw.control.arm_s)?;
    non_negative("control.ramp_s", raw.control.ramp_s)?;
    let est = &raw.control.estimator;
    positive("control.estimator.window_s", est.window_s)?;
    positive("control.estimator.filter_s", est.filter_s)?;
    positive("control.estimator.change_window_s", est.change_window_s)?;
    positive("control.estimator.change_mass_fraction", est.change_mass_fraction)?;
    positive("control.estimator.change_com_m", est.change_com_m)?;
    non_negative("control.estimator.motor_tau_s", est.motor_tau_s)?;
    non_negative("control.estimator.min_height_m", est.min_height_m)?;
    positive("environment.physics_dt_s", raw.environment.physics_dt_s)?;
    non_negative("environment.motor_tau_s", raw.environment.motor_tau_s)?;
    positive("environment.esc_timeout_s", raw.environment.esc_timeout_s)?;
    non_negative("environment.gust_force_sigma_n", raw.environment.gust_force_sigma_n)?;
    non_negative("environment.gust_torque_sigma_nm", raw.environment.gust_torque_sigma_nm)?;
    positive("environment.gust_period_s", raw.environment.gust_period_s)?;
    let sn = &raw.environment.sensor_noise;
    for (f, v) in [
        ("angle_rad", sn.angle_rad),
        ("rate_rad_s", sn.rate_rad_s),
        ("height_m", sn.height_m),
        ("vertical_speed_m_s", sn.vertical_speed_m_s),
    ] {
        non_negative(&format!("environment.sensor_noise.{f}"), v)?;
    }
    non_negative("disturbance.noise_power", raw.disturbance.noise_power)?;
    positive("disturbance.noise_sample_s", raw.disturbance.noise_sample_s)?;
    for (i, s) in raw.disturbance.sines.iter().enumerate() {
        if !(s.amplitude.is_finite() && s.freq_hz.is_finite()) {
            return Err(format!("field `disturbance.sines[{i}]` = {s:?} must be finite"));
        }
    }
    let control_dt = 1.0 / raw.control.rate_hz;
    let steps = control_dt / raw.environment.physics_dt_s;
    if (steps - steps.round()).abs() > 1e-9 || steps.round() < 1.0 {
        return Err(format!(
            "field `environment.physics_dt_s` = {} must divide the control period {control_dt} s",
            raw.environment.physics_dt_s
        ));
    }
    Ok(())
}

/// The reference profile (angles in radians), each channel validated.
fn profile_of(raw: &RawScenario) -> Result<Profile, String> {
    let deg = |knots: &[(f64, f64)]| Channel { knots: knots.iter().map(|&(t, v)| (t, v.to_radians())).collect() };
    let p = &raw.profile;
    let profile = Profile {
        z_m: if p.z_m.is_empty() { Channel::constant(raw.initial.z_m) } else { Channel { knots: p.z_m.clone() } },
        roll_rad: deg(&p.roll_deg),
        pitch_rad: deg(&p.pitch_deg),
        yaw_rad: deg(&p.yaw_deg),
    };
    for (field, ch) in [
        ("profile.z_m", &profile.z_m),
        ("profile.roll_deg", &profile.roll_rad),
        ("profile.pitch_deg", &profile.pitch_rad),
        ("profile.yaw_deg", &profile.yaw_rad),
    ] {
        ch.validate().map_err(|e| format!("field `{field}`: {e}"))?;
    }
    Ok(profile)
}

/// The scheduled events, parsed, within the flight and in time order.
fn events_of(raw: &RawScenario) -> Result<Vec<TimedEvent>, String> {
    let mut events = Vec::with_capacity(raw.events.len());
    for (i, e) in raw.events.iter().enumerate() {
        let ev = e.parse().map_err(|p| format!("events[{i}]: {p}"))?;
        if ev.t_s > raw.duration_s {
            return Err(format!("events[{i}]: t_s = {} is after the end of the flight (duration_s = {})", ev.t_s, raw.duration_s));
        }
        events.push(ev);
    }
    events.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    Ok(events)
}
