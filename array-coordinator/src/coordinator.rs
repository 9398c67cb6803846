//! The coordinator role, as a pure per-tick core: measurement of its own module in, motor
//! commands out. No I/O and no clock: the mission time is an argument.

use crate::{
    alloc::{AllocError, Allocation, Allocator, MotorHealth},
    control::ftsmc::{ControlOutput, ControlState, Controller},
};
use mrfa_shared::{ModuleId, model::ArrayModel, profile::Profile, scenario::ControlOptions};
use nalgebra::{DVector, Vector3, Vector4};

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

/// One tick's result.
#[derive(Debug, Clone, PartialEq)]
pub struct TickOutput {
    /// PWM per module in model (ascending id) order.
    pub u: DVector<f64>,
    /// Control law output (virtual input with total thrust, errors, sliding variables).
    pub control: ControlOutput,
    /// Allocation details (None while disarmed).
    pub allocation: Option<Allocation>,
    /// False before arming and after touchdown.
    pub armed: bool,
    /// State estimate at the model's reference point.
    pub state: ControlState,
}

/// Height below which the array counts as touched down once landing has begun: above the
/// 3 mm altimeter noise, and low enough that cutting the motors drops it by a harmless 3 cm.
pub const TOUCHDOWN_HEIGHT_M: f64 = 0.03;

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
}

/// ZYX Euler-angle rates from body rates.
pub fn euler_rates(euler: &Vector3<f64>, w: &Vector3<f64>) -> Vector3<f64> {
    let (sphi, cphi) = euler[0].sin_cos();
    let cth = euler[1].cos().max(1e-6);
    let tth = euler[1].sin() / cth;
    Vector3::new(w[0] + (w[1] * sphi + w[2] * cphi) * tth, w[1] * cphi - w[2] * sphi, (w[1] * sphi + w[2] * cphi) / cth)
}

/// Third row of world_from_body for ZYX Euler angles: how a body vector projects on z.
pub fn world_z_row(euler: &Vector3<f64>) -> Vector3<f64> {
    let (sphi, cphi) = euler[0].sin_cos();
    let (sth, cth) = euler[1].sin_cos();
    Vector3::new(-sth, cth * sphi, cth * cphi)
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
        let allocator = Allocator::new(&model, &health)?;
        let own_index = model.index_of(own_id).unwrap_or(0);
        Ok(Self { model, allocator, health, controller, profile, options, own_index, landed: false })
    }

    /// The model in use.
    pub fn model(&self) -> &ArrayModel {
        &self.model
    }

    /// Motor health in use.
    pub fn health(&self) -> &[MotorHealth] {
        &self.health
    }

    /// Reallocates for a new health vector (same model); on error nothing changes.
    pub fn set_health(&mut self, health: Vec<MotorHealth>) -> Result<(), AllocError> {
        self.allocator = Allocator::new(&self.model, &health)?;
        self.health = health;
        Ok(())
    }

    /// State at the reference point from the own module's measurement (rigid-body kinematics:
    /// the reference point sits at −pos_in_array of the own module, in the body frame).
    pub fn estimate(&self, m: &Measurement) -> ControlState {
        let to_ref = -self.model.pos_in_array_m[self.own_index];
        let row = world_z_row(&m.euler_rad);
        ControlState {
            z_m: m.z_m + row.dot(&to_ref),
            vz_m_s: m.vz_m_s + row.dot(&m.body_rate_rad_s.cross(&to_ref)),
            euler_rad: m.euler_rad,
            euler_rate_rad_s: euler_rates(&m.euler_rad, &m.body_rate_rad_s),
            body_rate_rad_s: m.body_rate_rad_s,
        }
    }

    /// One control tick at mission time `t_s`.
    pub fn tick(&mut self, t_s: f64, m: &Measurement) -> TickOutput {
        let state = self.estimate(m);
        let refs = self.profile.at(t_s);
        if let Some(t_land) = self.options.land_after_s
            && t_s >= t_land
            && state.z_m <= TOUCHDOWN_HEIGHT_M
        {
            self.landed = true;
        }
        let p = &self.model.params;
        let control = self.controller.step(self.model.mass_kg, p.gravity_m_s2, &self.model.inertia_kg_m2, &state, &refs);
        let armed = t_s >= self.options.arm_s && !self.landed;
        if !armed {
            return TickOutput { u: DVector::zeros(self.model.len()), control, allocation: None, armed, state };
        }
        let mut tau: Vector4<f64> = control.tau;
        tau[0] -= self.model.b_e2[(0, 0)] * self.model.mass_kg * p.gravity_m_s2; // net convention
        let wrench = self.model.motor_wrench(&tau);
        let allocation = if self.options.saturation { self.allocator.bounded(&wrench) } else { self.allocator.unbounded(&wrench) };
        let u = allocation.u.clone();
        TickOutput { u, control, allocation: Some(allocation), armed, state }
    }
}
