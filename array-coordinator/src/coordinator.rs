//! The coordinator role, as a pure per-tick core: measurement of its own module in, motor
//! commands out. No I/O and no clock: the mission time is an argument.

use crate::{
    alloc::{AllocError, Allocation, Allocator, MotorHealth, Workspace},
    control::ftsmc::{ControlOutput, ControlState, Controller},
    estimator::{Estimate, EstimatorInput, Nominal, PayloadEstimator},
};
use mrfa_shared::{
    ModuleId,
    model::ArrayModel,
    profile::{Channel, Profile},
    scenario::ControlOptions,
};
use nalgebra::{DVector, Vector2, Vector3, Vector4};

mod controllability;
mod kinematics;
mod ramp;

pub use controllability::{Controllability, classify};
pub use kinematics::{euler_rates, world_z_row};
pub use ramp::{ColumnRamp, Ramp};

/// What the coordinator's own module measures (its IMU and altimeter).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    /// Height of the module's own centre [m].
    pub z_m: f64,
    /// Its vertical speed [m/s].
    pub vz_m_s: f64,
    /// ZYX Euler angles [φ, θ, ψ] [rad] (world_from_body).
    pub euler_rad: Vector3<f64>,
    /// Body rates [rad/s].
    pub body_rate_rad_s: Vector3<f64>,
}

/// One tick's result, borrowed from the coordinator's buffers (the tick allocates nothing
/// while hovering inside the box).
#[derive(Debug, Clone, PartialEq)]
pub struct TickOutput<'a> {
    /// PWM per module in model (ascending id) order.
    pub u: &'a DVector<f64>,
    /// Control law output (virtual input with total thrust, errors, sliding variables).
    pub control: ControlOutput,
    /// Allocation details (None while disarmed).
    pub allocation: Option<&'a Allocation>,
    /// False before arming and after touchdown.
    pub armed: bool,
    /// State estimate at the model's reference point.
    pub state: ControlState,
}

/// Height below which the array counts as touched down once landing has begun: above the
/// 3 mm altimeter noise, and low enough that cutting the motors drops it by a harmless 3 cm.
pub const TOUCHDOWN_HEIGHT_M: f64 = 0.03;

/// How much a seeded payload estimate (a new leader's, from its predecessor) weighs, in seconds
/// of data: half the flown window, so that the new leader's own data take over within a second.
pub const SEED_WEIGHT_S: f64 = 0.5;

/// How long the live motors must stay short of full control before the coordinator commits
/// to an emergency landing: a member that is only late (a real-time hiccup) comes back within
/// tens of milliseconds, and a landing, once begun, is flown to the ground.
pub const LANDING_DEBOUNCE_S: f64 = 0.1;

/// Descent rate of an emergency landing: the minimum-jerk segment lasts 2.5 s per metre
/// (peak ≈ 0.75 m/s), at least 2 s.
const LANDING_S_PER_M: f64 = 2.5;

/// Coordinator of one array.
#[derive(Debug, Clone)]
pub struct Coordinator {
    model: ArrayModel,
    allocator: Allocator,
    health: Vec<MotorHealth>,
    controller: Controller,
    profile: Profile,
    options: ControlOptions,
    own_index: usize,
    landed: bool,
    controllability: Controllability,
    landing: Landing,
    /// Since when (mission time) control is short of full; None while full.
    short_since: Option<f64>,
    short_pending: bool,
    /// Columns being brought into or out of the allocation (model index order).
    ramps: Vec<ColumnRamp>,
    /// The online payload estimate (`[control.estimator]`), and the motor wrench the last
    /// tick's allocation produced (what it learns from).
    estimator: Option<PayloadEstimator>,
    produced: Option<Vector4<f64>>,
    /// The estimator's estimate within [`Coordinator::bounded`], refreshed when it changes (read
    /// several times a tick: control, the command's `payload`, the leader's report).
    flown: Estimate,
    /// The last tick's allocation, its workspace, and the PWM of a disarmed tick: kept so
    /// that a tick allocates nothing.
    allocation: Allocation,
    workspace: Workspace,
    idle_u: DVector<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Landing {
    /// Flying the scenario's profile.
    No,
    /// Requested: starts from the state of the next tick.
    Requested,
    /// Flying the landing profile.
    Since(LandingPlan),
}

/// An emergency landing in progress: what a new leader needs to fly the same descent (it
/// travels in every command, so a leader lost while landing is succeeded without a bump).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandingPlan {
    /// Mission time the descent began [s].
    pub since_s: f64,
    /// Height it began at [m] (the reference's start).
    pub from_z_m: f64,
    /// Yaw held all the way down [rad].
    pub yaw_rad: f64,
}

impl Coordinator {
    /// A coordinator running on module `own_id`.
    pub fn new(
        model: ArrayModel,
        health: Vec<MotorHealth>,
        controller: Controller,
        profile: Profile,
        options: ControlOptions,
        own_id: ModuleId,
    ) -> Result<Self, AllocError> {
        let (allocator, controllability) = prepare(&model, &health)?;
        let own_index = model.index_of(own_id).unwrap_or(0);
        let estimator = options.estimator.enabled.then(|| PayloadEstimator::new(options.estimator, 1.0 / options.rate_hz));
        let mut c = Self {
            model,
            allocator,
            health,
            controller,
            profile,
            options,
            own_index,
            landed: false,
            controllability,
            landing: Landing::No,
            short_since: None,
            short_pending: false,
            ramps: Vec::new(),
            estimator,
            produced: None,
            flown: Estimate::default(),
            allocation: Allocation::default(),
            workspace: Workspace::default(),
            idle_u: DVector::zeros(0),
        };
        c.land_unless_full();
        Ok(c)
    }

    /// Switches to a new model (membership change) keeping the flight state (landing, landed):
    /// the reallocation happens on the next tick. On error nothing changes.
    pub fn reconfigure(&mut self, model: ArrayModel, health: Vec<MotorHealth>, own_id: ModuleId) -> Result<Controllability, AllocError> {
        let (allocator, controllability) = prepare(&model, &health)?;
        self.own_index = model.index_of(own_id).unwrap_or(0);
        if let Some(e) = self.estimator.as_mut() {
            // The payload stays on; its moment is now taken about the new reference point.
            let shift = model.reference_in_lattice_m - self.model.reference_in_lattice_m;
            e.move_reference(Vector2::new(shift.x, shift.y));
        }
        self.produced = None; // about the old reference point
        self.model = model;
        self.refresh_flown();
        self.allocator = allocator;
        self.health = health;
        self.controllability = controllability;
        self.land_unless_full();
        Ok(controllability)
    }

    /// Starts an emergency landing from the current state (at the next tick). A landing, once
    /// begun, is flown to the ground even if control comes back (a module rejoining).
    pub fn land(&mut self) {
        if self.landing == Landing::No {
            self.landing = Landing::Requested;
        }
    }

    /// True once a landing was requested.
    pub fn landing(&self) -> bool {
        self.landing != Landing::No
    }

    /// The landing being flown, once its descent has begun.
    pub fn landing_plan(&self) -> Option<LandingPlan> {
        match self.landing {
            Landing::Since(plan) => Some(plan),
            _ => None,
        }
    }

    /// Flies `plan`, begun by an earlier leader, from now on: the same reference as the leader
    /// that began it, so a takeover mid-descent neither climbs back to the mission profile nor
    /// restarts the descent from rest.
    pub fn resume_landing(&mut self, plan: LandingPlan) {
        let duration = (LANDING_S_PER_M * plan.from_z_m).max(2.0);
        self.profile = Profile {
            z_m: Channel { knots: vec![(plan.since_s, plan.from_z_m), (plan.since_s + duration, 0.0)] },
            roll_rad: Channel::constant(0.0),
            pitch_rad: Channel::constant(0.0),
            yaw_rad: Channel::constant(plan.yaw_rad),
        };
        let land_after = self.options.land_after_s.map_or(plan.since_s, |t| t.min(plan.since_s));
        self.options.land_after_s = Some(land_after);
        self.landing = Landing::Since(plan);
    }

    /// Reclassifies with `long_term` health instead of the allocation's: a lost module's
    /// motor is allocated as still spinning (its ESC holds, then decays), but what the array
    /// can do from now on is decided as if it were already dead.
    pub fn classify_as(&mut self, long_term: &[MotorHealth]) -> Controllability {
        self.controllability = classify(&self.model, long_term);
        self.land_unless_full();
        self.controllability
    }

    /// What the live motors can do.
    pub fn controllability(&self) -> Controllability {
        self.controllability
    }

    /// Notes whether control is full; the landing starts once it has been short for
    /// [`LANDING_DEBOUNCE_S`] (checked on every tick).
    fn land_unless_full(&mut self) {
        if matches!(self.controllability, Controllability::Full(_)) {
            self.short_since = None;
            self.short_pending = false;
        } else if self.short_since.is_none() {
            self.short_pending = true; // the clock starts at the next tick
        }
    }

    /// The model in use.
    pub fn model(&self) -> &ArrayModel {
        &self.model
    }

    /// Motor health in use.
    pub fn health(&self) -> &[MotorHealth] {
        &self.health
    }

    /// The columns being ramped (replaces the previous set; indices are model indices).
    pub fn set_ramps(&mut self, ramps: Vec<ColumnRamp>) {
        self.ramps = ramps;
    }

    /// The columns being ramped.
    pub fn ramps(&self) -> &[ColumnRamp] {
        &self.ramps
    }

    /// Reallocates for a new health vector (same model); on error nothing changes. Does not
    /// reclassify (it is called every tick while a lost motor's thrust decays).
    pub fn set_health(&mut self, health: Vec<MotorHealth>) -> Result<(), AllocError> {
        self.allocator =
            if self.allocator.full_rank() { Allocator::new(&self.model, &health) } else { Allocator::best_effort(&self.model, &health) }?;
        self.health = health;
        Ok(())
    }

    /// State at the reference point from the own module's measurement (rigid-body kinematics:
    /// the reference point sits at −pos_in_array of the own module, in the body frame).
    pub fn estimate(&self, m: &Measurement) -> ControlState {
        let to_ref = -self.model.pos_in_array_m[self.own_index];
        let tilt = kinematics::Tilt::of(&m.euler_rad);
        let row = tilt.world_z_row();
        ControlState {
            z_m: m.z_m + row.dot(&to_ref),
            vz_m_s: m.vz_m_s + row.dot(&m.body_rate_rad_s.cross(&to_ref)),
            euler_rad: m.euler_rad,
            cos_tilt: row.z,
            euler_rate_rad_s: tilt.euler_rates(&m.body_rate_rad_s),
            body_rate_rad_s: m.body_rate_rad_s,
        }
    }

    /// One control tick at mission time `t_s`.
    pub fn tick(&mut self, t_s: f64, m: &Measurement) -> TickOutput<'_> {
        let state = self.estimate(m);
        if self.short_pending {
            self.short_pending = false;
            self.short_since = Some(t_s);
        }
        if self.short_since.is_some_and(|t0| t_s - t0 >= LANDING_DEBOUNCE_S - 1e-9) {
            self.land();
        }
        if self.landing == Landing::Requested {
            self.begin_landing(t_s, &state);
        }
        let refs = self.profile.at(t_s);
        if let Some(t_land) = self.options.land_after_s
            && t_s >= t_land
            && state.z_m <= TOUCHDOWN_HEIGHT_M
        {
            self.landed = true;
        }
        let p = self.model.params;
        let g = p.gravity_m_s2;
        let estimate = self.update_estimate(&state);
        let mass_kg = self.model.mass_kg + estimate.delta_mass_kg;
        let inertia = self.model.inertia_kg_m2 + estimate.delta_inertia(self.model.mass_kg);
        let control = self.controller.step(mass_kg, g, &inertia, &state, &refs);
        let armed = t_s >= self.options.arm_s && !self.landed;
        if !armed {
            self.produced = None;
            if self.idle_u.len() != self.model.len() {
                self.idle_u = DVector::zeros(self.model.len());
            }
            return TickOutput { u: &self.idle_u, control, allocation: None, armed, state };
        }
        let mut tau: Vector4<f64> = control.tau;
        tau[0] -= self.model.b_e2[(0, 0)] * mass_kg * g; // net convention
        let payload_weight = estimate.gravity_wrench(g);
        let mut wrench = self.model.motor_wrench(&tau) + payload_weight;
        if self.options.acceleration_feedforward {
            // The vertical acceleration the height law commands (its T_z back through (30)).
            let a_z = control.tau[0] * state.cos_tilt / mass_kg - g;
            wrench += self.model.acceleration_moment(a_z) + payload_weight * (a_z / g);
        }
        self.allocate(t_s, &wrench);
        self.produced = Some(wrench - self.allocation.unattained);
        TickOutput { u: &self.allocation.u, control, allocation: Some(&self.allocation), armed, state }
    }

    /// The payload estimate in use (None: `[control.estimator]` is off).
    pub fn payload_estimate(&self) -> Option<Estimate> {
        self.estimator.is_some().then_some(self.flown)
    }

    fn refresh_flown(&mut self) {
        if let Some(e) = &self.estimator {
            self.flown = self.bounded(e.estimate(self.model.params.gravity_m_s2));
        }
    }

    /// The payload estimate as the wire carries it: extra mass [kg] and its first moment about
    /// the lattice origin [kg m] (x, y), independent of which module leads; zeros when off.
    pub fn payload_in_lattice(&self) -> [f64; 3] {
        let Some(e) = self.payload_estimate() else { return [0.0; 3] };
        let p = self.model.reference_in_lattice_m;
        let [sx, sy] = e.delta_moment_kg_m;
        [e.delta_mass_kg, sx + e.delta_mass_kg * p.x, sy + e.delta_mass_kg * p.y]
    }

    /// Starts the estimator from a predecessor's [`Coordinator::payload_in_lattice`] (a new
    /// leader from the last command it accepted), trusted like [`SEED_WEIGHT_S`] of data.
    /// Nothing happens with the estimator off.
    pub fn seed_payload(&mut self, payload_in_lattice: [f64; 3]) {
        let g = self.model.params.gravity_m_s2;
        let p = self.model.reference_in_lattice_m;
        let [dm, sx, sy] = payload_in_lattice;
        if let Some(e) = self.estimator.as_mut() {
            e.seed(&Estimate { delta_mass_kg: dm, delta_moment_kg_m: [sx - dm * p.x, sy - dm * p.y] }, SEED_WEIGHT_S, g);
        }
        self.refresh_flown();
    }

    /// The payload estimator (None: `[control.estimator]` is off).
    pub fn estimator(&self) -> Option<&PayloadEstimator> {
        self.estimator.as_ref()
    }

    /// The nominal model the estimate is a difference from.
    pub fn nominal(&self) -> Nominal {
        let gw = self.model.gravity_wrench();
        let g = self.model.params.gravity_m_s2;
        Nominal {
            mass_kg: self.model.mass_kg,
            // B_e2 G = [.., g S_y, −g S_x, ..] (MATH.md (6)).
            moment_kg_m: Vector2::new(-gw[2] / g, gw[1] / g),
            inertia_kg_m2: self.model.inertia_kg_m2,
            gravity_m_s2: g,
        }
    }

    /// Feeds the estimator this tick's state and the last tick's wrench; the estimate to fly with.
    fn update_estimate(&mut self, state: &ControlState) -> Estimate {
        let Some(applied) = self.payload_estimate() else { return Estimate::default() };
        let nominal = self.nominal();
        let input = EstimatorInput {
            vz_m_s: state.vz_m_s,
            z_m: state.z_m,
            euler_rad: state.euler_rad,
            body_rate_rad_s: state.body_rate_rad_s,
            produced: self.produced,
        };
        if let Some(e) = self.estimator.as_mut() {
            e.update(&input, &nominal, &applied);
        }
        self.refresh_flown();
        self.flown
    }

    /// An estimate the model may use: the total mass within [½, 2] × nominal and the total
    /// CoM within the array's reach (a wrong estimate must not be able to fly the array away).
    fn bounded(&self, e: Estimate) -> Estimate {
        let m0 = self.model.mass_kg;
        let delta_mass_kg = e.delta_mass_kg.clamp(-0.5 * m0, m0);
        let s0 = self.nominal().moment_kg_m;
        let reach = self.model.pos_in_array_m.iter().map(|p| p.norm()).fold(0.0, f64::max);
        let total = s0 + Vector2::from(e.delta_moment_kg_m);
        let limit = reach * (m0 + delta_mass_kg);
        let total = if total.norm() > limit { total * (limit / total.norm()) } else { total };
        let d = total - s0;
        Estimate { delta_mass_kg, delta_moment_kg_m: [d.x, d.y] }
    }

    fn allocate_with(&self, allocator: &Allocator, wrench: &Vector4<f64>) -> Allocation {
        if self.options.saturation { allocator.bounded(wrench) } else { allocator.unbounded(wrench) }
    }

    /// The allocation of `wrench`, with ramping columns held at their ramp's PWM: the full
    /// allocation first, then each ramping column fixed at a blend of its share in it, the
    /// others allocated around that known contribution (a stuck column, MATH.md §13). The
    /// wrench is met exactly at every step, the feedback stays with the other motors, and both
    /// ends are continuous: at w = 1 an in-ramp's fixed share is its own optimum, so the rest
    /// get what the full allocation gives them.
    fn allocate(&mut self, t_s: f64, wrench: &Vector4<f64>) {
        if self.options.saturation {
            self.allocator.bounded_into(wrench, &mut self.workspace, &mut self.allocation);
        } else {
            self.allocation = self.allocator.unbounded(wrench);
        }
        if !self.ramps.iter().any(|r| r.active(t_s) && r.index < self.health.len()) {
            return;
        }
        let full = self.allocation.clone();
        self.allocation = self.ramped(t_s, wrench, full);
    }

    /// The allocation with the active ramps' columns held at their ramp's PWM.
    fn ramped(&self, t_s: f64, wrench: &Vector4<f64>, full: Allocation) -> Allocation {
        let mut health = self.health.clone();
        let n = health.len();
        for r in self.ramps.iter().filter(|r| r.active(t_s) && r.index < n) {
            health[r.index] = MotorHealth::Stuck(r.pwm(t_s, full.u[r.index]));
        }
        let held =
            if self.allocator.full_rank() { Allocator::new(&self.model, &health) } else { Allocator::best_effort(&self.model, &health) };
        match held {
            Ok(a) => self.allocate_with(&a, wrench),
            // The others alone span less than the four axes: no ramp this tick.
            Err(_) => full,
        }
    }

    fn begin_landing(&mut self, t_s: f64, state: &ControlState) {
        self.resume_landing(LandingPlan { since_s: t_s, from_z_m: state.z_m.max(0.0), yaw_rad: state.euler_rad[2] });
    }
}

fn prepare(model: &ArrayModel, health: &[MotorHealth]) -> Result<(Allocator, Controllability), AllocError> {
    let controllability = classify(model, health);
    let allocator = match Allocator::new(model, health) {
        Ok(a) => a,
        Err(AllocError::RankDeficient { .. }) => Allocator::best_effort(model, health)?,
        Err(e) => return Err(e),
    };
    Ok((allocator, controllability))
}
