//! The paper plant: (4)–(5) with the control relation (6), integrated literally (fixed-step
//! RK4), about the origin module, disturbances as accelerations (MATH.md §11). Inputs are not
//! saturated and act instantly, as in the paper.

use crate::{ModuleSensors, Truth, World};
use mrfa_shared::{model::ArrayModel, rng::HeldNoise, scenario::Disturbance};
use nalgebra::{DVector, SVector, UnitQuaternion, Vector3, Vector4};
use std::f64::consts::TAU;

type State = SVector<f64, 12>; // x y z, vx vy vz, φ θ ψ, φ̇ θ̇ ψ̇

/// The paper's plant.
#[derive(Debug, Clone)]
pub struct PaperPlant {
    model: ArrayModel,
    x: State,
    u: DVector<f64>,
    /// Virtual input produced by `u`: [T_z total, τ_x, τ_y, τ_z] = P B_e1 u − B_e2 G (+ weight row).
    tau: Vector4<f64>,
    t_s: f64,
    noise: [HeldNoise; 4],
    disturbance: Disturbance,
}

impl PaperPlant {
    /// Starts at height `z_m` with Euler angles `euler_rad`, at rest. `model` must be about the
    /// origin module in the total-thrust convention (the paper's).
    pub fn new(model: ArrayModel, disturbance: Disturbance, seed: u64, z_m: f64, euler_rad: Vector3<f64>) -> Self {
        let mut x = State::zeros();
        x[2] = z_m;
        x.fixed_rows_mut::<3>(6).copy_from(&euler_rad);
        let noise =
            std::array::from_fn(|ch| HeldNoise::band_limited(seed, 100 + ch as u64, disturbance.noise_power, disturbance.noise_sample_s));
        let n = model.len();
        let mut plant = Self { model, x, u: DVector::zeros(n), tau: Vector4::zeros(), t_s: 0.0, noise, disturbance };
        plant.set_commands(0.0, &vec![0.0; n]);
        plant
    }

    /// The deterministic part Σ a sin(2πft) of the disturbance (the same on every channel).
    fn sines_at(&self, t_s: f64) -> f64 {
        self.disturbance.sines.iter().map(|s| s.amplitude * (TAU * s.freq_hz * t_s).sin()).sum()
    }

    fn deriv(&self, x: &State, noise: &Vector4<f64>, t_s: f64) -> State {
        let m = &self.model;
        let p = &m.params;
        let tau = &self.tau;
        let thrust = tau[0];
        let h = noise.add_scalar(self.sines_at(t_s));
        let (sphi, cphi) = x[6].sin_cos();
        let (sth, cth) = x[7].sin_cos();
        let (spsi, cpsi) = x[8].sin_cos();
        let rate = Vector3::new(x[9], x[10], x[11]);
        let jw = m.inertia_kg_m2 * rate;
        let ang_acc = m.inertia_inv * (Vector3::new(tau[1], tau[2], tau[3]) - rate.cross(&jw));
        let mut d = State::zeros();
        d.fixed_rows_mut::<3>(0).copy_from(&x.fixed_rows::<3>(3));
        d[3] = (cphi * sth * cpsi + sphi * spsi) * thrust / m.mass_kg;
        d[4] = (cphi * sth * spsi - sphi * cpsi) * thrust / m.mass_kg;
        d[5] = cphi * cth * thrust / m.mass_kg - p.gravity_m_s2 + h[0];
        d.fixed_rows_mut::<3>(6).copy_from(&rate);
        d[9] = ang_acc[0] + h[1];
        d[10] = ang_acc[1] + h[2];
        d[11] = ang_acc[2] + h[3];
        d
    }

    /// State [x y z, v, Θ, Θ̇].
    pub fn state(&self) -> &SVector<f64, 12> {
        &self.x
    }
}

impl World for PaperPlant {
    fn set_commands(&mut self, _t_s: f64, u: &[f64]) {
        self.u = DVector::from_column_slice(u);
        let m = &self.model;
        let wrench = m.effectiveness() * &self.u;
        let moments = &m.b_e2 * &m.gravity_n;
        // Total thrust in row 0 whatever the convention: gravity enters (4) through −g.
        self.tau = Vector4::new(wrench[0], wrench[1] - moments[1], wrench[2] - moments[2], wrench[3]);
    }

    fn step(&mut self, dt: f64) {
        // The band-limited noise is a zero-order hold: sampled once at the step start.
        let noise = Vector4::from_fn(|ch, _| self.noise[ch].at(self.t_s));
        let t = self.t_s;
        let k1 = self.deriv(&self.x, &noise, t);
        let k2 = self.deriv(&(self.x + k1 * (dt / 2.0)), &noise, t + dt / 2.0);
        let k3 = self.deriv(&(self.x + k2 * (dt / 2.0)), &noise, t + dt / 2.0);
        let k4 = self.deriv(&(self.x + k3 * dt), &noise, t + dt);
        self.x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
        self.t_s += dt;
    }

    fn module_count(&self) -> usize {
        self.model.len()
    }

    fn sense_module(&mut self, index: usize) -> ModuleSensors {
        let x = &self.x;
        let r = &self.model.pos_in_array_m[index];
        let (sphi, cphi) = x[6].sin_cos();
        let (sth, cth) = x[7].sin_cos();
        let row = Vector3::new(-sth, cth * sphi, cth * cphi);
        let rate = Vector3::new(x[9], x[10], x[11]);
        ModuleSensors {
            id: self.model.ids[index],
            z_m: x[2] + row.dot(r),
            vz_m_s: x[5] + row.dot(&rate.cross(r)),
            euler_rad: [x[6], x[7], x[8]],
            // The paper's kinematics identify body rates with Euler rates (ω ≈ Θ̇).
            body_rate_rad_s: [x[9], x[10], x[11]],
            esc_output: self.u[index],
            esc_input: self.u[index],
            esc_failsafe: false,
        }
    }

    fn truth(&self) -> Truth {
        let x = &self.x;
        let world_from_body = UnitQuaternion::from_euler_angles(x[6], x[7], x[8]);
        Truth {
            t_s: self.t_s,
            com_pos_m: Vector3::new(x[0], x[1], x[2]),
            com_vel_m_s: Vector3::new(x[3], x[4], x[5]),
            world_from_body,
            euler_rad: crate::euler_rad_of(&world_from_body),
            body_rate_rad_s: Vector3::new(x[9], x[10], x[11]),
            // The paper plant tracks the origin module's centre, so that is its "CoM" point.
            com_in_lattice_m: self.model.reference_in_lattice_m,
            mass_kg: self.model.mass_kg,
            motor_output: self.u.iter().copied().collect(),
            grounded: false,
            crash: None,
        }
    }
}
