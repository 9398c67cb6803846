//! The true rigid body of the docked modules (MATH.md §14).
//!
//! State: CoM position and velocity (earth frame, z up), attitude q = world_from_body, body
//! rates, and every motor's actual output w. Fixed-step RK4 with the motor commands held over
//! the step; the quaternion is renormalised after each step.

use crate::{ModuleSensors, Truth, World};
use mrfa_shared::{
    Cell, ModuleId, ModuleSpec,
    events::Action,
    model::inertia_about,
    params::ModuleParams,
    rng::{HeldNoise, Rng},
    scenario::Environment,
};
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

mod docking;

pub use docking::{DockError, Payload};

/// A fault injected into one motor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum MotorFault {
    /// No fault.
    #[default]
    None,
    /// Output forced to 0.
    Off,
    /// Output frozen at the value it had when the fault struck.
    Stuck,
    /// Thrust and torque scaled by η.
    Degraded(f64),
}

/// Impact speed above which a touchdown is a crash (MATH.md §14).
pub const CRASH_IMPACT_M_S: f64 = 2.0;
/// Tilt beyond which the array counts as crashed (MATH.md §14).
pub const CRASH_TILT_RAD: f64 = 60.0 * std::f64::consts::PI / 180.0;

#[derive(Debug, Clone)]
struct Motor {
    spec: ModuleSpec,
    centre_lattice_m: Vector3<f64>,
    command: f64,
    command_t_s: Option<f64>,
    output: f64,
    fault: MotorFault,
    /// ∫ target dt and the time since this module's last sensor reading: the ESC's input over
    /// that interval (a setpoint that arrived mid-tick counts for the part it acted).
    input_integral: f64,
    input_time_s: f64,
    /// What the motor is driven towards over the step being taken (set at its start).
    step_target: f64,
    /// This module's own sensor-noise stream, so that reading one module's sensors never
    /// shifts another's noise (the in-process simulator reads only the coordinator's module).
    sensor_rng: Rng,
}

impl Motor {
    /// A motor at rest on module `spec`, its sensor noise seeded from `seed` and the module id.
    fn new(spec: ModuleSpec, side_m: f64, seed: u64) -> Self {
        Self {
            spec,
            centre_lattice_m: spec.cell.centre_m(side_m),
            command: 0.0,
            command_t_s: None,
            output: 0.0,
            fault: MotorFault::None,
            input_integral: 0.0,
            input_time_s: 0.0,
            step_target: 0.0,
            sensor_rng: Rng::new(seed, 1000 + spec.id as u64),
        }
    }
}

/// The rigid plant.
#[derive(Debug, Clone)]
pub struct RigidPlant {
    params: ModuleParams,
    env: Environment,
    motors: Vec<Motor>,
    mass_kg: f64,
    com_lattice_m: Vector3<f64>,
    inertia: Matrix3<f64>,
    inertia_inv: Matrix3<f64>,
    pos_m: Vector3<f64>,
    vel_m_s: Vector3<f64>,
    att: UnitQuaternion<f64>,
    rate_rad_s: Vector3<f64>,
    grounded: bool,
    crash: Option<(f64, String)>,
    t_s: f64,
    gusts: [HeldNoise; 6],
    seed: u64,
    push: Option<(Vector3<f64>, f64)>,
    /// Largest distance of a module centre from the CoM [m].
    reach_m: f64,
    /// Per motor: thrust and torque about the CoM per unit output (rebuilt on every change).
    effects: Vec<Effect>,
    /// The payload carried, if any.
    payload: Option<Payload>,
    /// The Euler angles of the attitude whose coordinates' bits are the key: the sensors and
    /// the truth of one instant share one conversion (two atan2, an asin and their sin/cos).
    /// Bits, not `==`: −0.0 and +0.0 are equal but may convert differently.
    euler_memo: std::cell::Cell<([u64; 4], Vector3<f64>)>,
}

/// Thrust along body z and torque about the CoM (body frame).
#[derive(Debug, Clone, Copy, Default)]
struct Effect {
    thrust_n: f64,
    torque_nm: Vector3<f64>,
}

impl Effect {
    fn add(&mut self, e: &Effect, w: f64) {
        self.thrust_n += e.thrust_n * w;
        self.torque_nm += e.torque_nm * w;
    }
    fn plus(&self, o: &Effect) -> Effect {
        Effect { thrust_n: self.thrust_n + o.thrust_n, torque_nm: self.torque_nm + o.torque_nm }
    }
    /// self + (other − self)·g.
    fn lerp(&self, other: &Effect, g: f64) -> Effect {
        Effect {
            thrust_n: self.thrust_n + (other.thrust_n - self.thrust_n) * g,
            torque_nm: self.torque_nm + (other.torque_nm - self.torque_nm) * g,
        }
    }
}

#[derive(Clone, Copy)]
struct Deriv {
    dp: Vector3<f64>,
    dv: Vector3<f64>,
    dq: Quaternion<f64>,
    dw: Vector3<f64>,
}

impl RigidPlant {
    /// A plant of `modules` with its CoM at height `height_m`, level, at rest, motors off.
    /// `on_ground` puts it resting on the ground instead (height 0).
    pub fn new(modules: &[ModuleSpec], params: &ModuleParams, env: Environment, seed: u64, height_m: f64, on_ground: bool) -> Self {
        let mut sorted = modules.to_vec();
        sorted.sort_by_key(|m| m.id);
        let motors = sorted.iter().map(|&spec| Motor::new(spec, params.side_m, seed)).collect();
        let gust_sigma = |i: usize| {
            if i < 3 { env.gust_force_sigma_n } else { env.gust_torque_sigma_nm }
        };
        let gusts = std::array::from_fn(|i| HeldNoise::new(seed, 200 + i as u64, gust_sigma(i), env.gust_period_s));
        let mut plant = Self {
            params: *params,
            env,
            motors,
            mass_kg: 0.0,
            com_lattice_m: Vector3::zeros(),
            inertia: Matrix3::identity(),
            inertia_inv: Matrix3::identity(),
            pos_m: Vector3::new(0.0, 0.0, if on_ground { 0.0 } else { height_m }),
            vel_m_s: Vector3::zeros(),
            att: UnitQuaternion::identity(),
            rate_rad_s: Vector3::zeros(),
            grounded: on_ground,
            crash: None,
            t_s: 0.0,
            gusts,
            seed,
            push: None,
            reach_m: 0.0,
            effects: Vec::new(),
            payload: None,
            euler_memo: std::cell::Cell::new(([f64::NAN.to_bits(); 4], Vector3::zeros())),
        };
        plant.rebuild_mass_properties();
        // Start with the CoM over the earth origin, whatever the lattice offset.
        plant.pos_m = Vector3::new(0.0, 0.0, if on_ground { 0.0 } else { height_m });
        plant
    }

    /// Sets the attitude from ZYX Euler angles (keeps the CoM where it is).
    pub fn set_euler(&mut self, euler_rad: Vector3<f64>) {
        self.att = UnitQuaternion::from_euler_angles(euler_rad[0], euler_rad[1], euler_rad[2]);
    }

    /// Mission time [s].
    pub fn time_s(&self) -> f64 {
        self.t_s
    }

    /// The docked modules, ascending id.
    pub fn modules(&self) -> Vec<ModuleSpec> {
        self.motors.iter().map(|m| m.spec).collect()
    }

    /// The docked modules' ids, ascending (without a vector).
    pub fn module_ids(&self) -> impl Iterator<Item = ModuleId> + '_ {
        self.motors.iter().map(|m| m.spec.id)
    }

    /// Motor output of module `id`, if docked.
    pub fn motor_output_of(&self, id: ModuleId) -> Option<f64> {
        self.motors.iter().find(|m| m.spec.id == id).map(|m| m.output)
    }

    /// The truth now, its motor outputs written into `motor_output` (cleared first).
    fn truth_with(&self, mut motor_output: Vec<f64>, crash: Option<(f64, String)>) -> Truth {
        motor_output.clear();
        motor_output.extend(self.motors.iter().map(|m| m.output));
        Truth {
            t_s: self.t_s,
            com_pos_m: self.pos_m,
            com_vel_m_s: self.vel_m_s,
            world_from_body: self.att,
            euler_rad: self.euler_rad(),
            body_rate_rad_s: self.rate_rad_s,
            com_in_lattice_m: self.com_lattice_m,
            mass_kg: self.mass_kg,
            motor_output,
            grounded: self.grounded,
            crash,
        }
    }

    /// Mass [kg], CoM in the lattice frame, inertia about the CoM.
    pub fn mass_properties(&self) -> (f64, Vector3<f64>, Matrix3<f64>) {
        (self.mass_kg, self.com_lattice_m, self.inertia)
    }

    fn rebuild_mass_properties(&mut self) {
        let centres: Vec<Vector3<f64>> = self.motors.iter().map(|m| m.centre_lattice_m).collect();
        let old_com = self.com_lattice_m;
        let modules_kg = self.params.mass_kg * centres.len() as f64;
        let (payload_kg, payload_at) = self.payload.map_or((0.0, Vector3::zeros()), |p| (p.mass_kg, p.pos_in_lattice_m));
        self.mass_kg = modules_kg + payload_kg;
        self.com_lattice_m = (centres.iter().sum::<Vector3<f64>>() * self.params.mass_kg + payload_at * payload_kg) / self.mass_kg;
        let r = payload_at - self.com_lattice_m;
        self.inertia = inertia_about(&centres, &self.com_lattice_m, &self.params)
            + payload_kg * (Matrix3::identity() * r.norm_squared() - r * r.transpose());
        self.inertia_inv = self.inertia.try_inverse().expect("positive definite");
        // Keep every material point where it is: the CoM moves in the earth frame, and the new
        // CoM moves with the rigid body's velocity field.
        self.reach_m = centres.iter().map(|c| (c - self.com_lattice_m).norm()).fold(0.0, f64::max);
        self.effects = (0..self.motors.len()).map(|i| self.per_unit_effect(i)).collect();
        let shift = self.com_lattice_m - old_com;
        self.pos_m += self.att * shift;
        self.vel_m_s += self.att * self.rate_rad_s.cross(&shift);
    }

    /// One motor's setpoint received at mission time `t_s` (what its ESC gets). False if no such module.
    pub fn set_motor(&mut self, id: ModuleId, t_s: f64, u: f64) -> bool {
        match self.motors.iter_mut().find(|m| m.spec.id == id) {
            Some(m) => {
                m.command = u;
                m.command_t_s = Some(t_s);
                true
            }
            None => false,
        }
    }

    /// Adds a constant force (earth frame, at the CoM) on top of the gusts until `until_s`.
    pub fn push(&mut self, force_n: Vector3<f64>, until_s: f64) {
        self.push = Some((force_n, until_s));
    }

    /// What each motor is driven towards this step (ESC timeout and faults applied).
    fn target(&self, m: &Motor) -> f64 {
        esc_target(m, self.t_s, self.env.esc_timeout_s)
    }

    /// Thrust and body torque about the CoM produced by motor `i` per unit output.
    fn per_unit_effect(&self, i: usize) -> Effect {
        let m = &self.motors[i];
        let eta = if let MotorFault::Degraded(eta) = m.fault { eta } else { 1.0 };
        let f = self.params.kf_n * eta;
        let r = m.centre_lattice_m - self.com_lattice_m;
        // r × (0, 0, f) plus the propeller's reaction torque about z.
        Effect { thrust_n: f, torque_nm: Vector3::new(r.y * f, -r.x * f, m.spec.hand.yaw_sign() * self.params.ktau_nm * eta) }
    }

    // Inlined into the four RK4 stages: their state then stays in registers instead of
    // passing through the stack (the plant step's largest cost, measured with perf).
    #[inline(always)]
    fn deriv(
        &self,
        vel: &Vector3<f64>,
        att: &Quaternion<f64>,
        rate: &Vector3<f64>,
        e: &Effect,
        f_ext: &Vector3<f64>,
        tau_ext: &Vector3<f64>,
    ) -> Deriv {
        let q = UnitQuaternion::new_unchecked(*att);
        let acc = (q * Vector3::new(0.0, 0.0, e.thrust_n) + f_ext) / self.mass_kg - Vector3::new(0.0, 0.0, self.params.gravity_m_s2);
        let dw = self.inertia_inv * (e.torque_nm + tau_ext - rate.cross(&(self.inertia * rate)));
        let dq = att * Quaternion::from_parts(0.0, *rate) * 0.5;
        Deriv { dp: *vel, dv: acc, dq, dw }
    }

    fn lowest_point_m(&self) -> f64 {
        // No module centre is farther from the CoM than `reach_m`: high up, skip the rotations.
        if self.pos_m.z > self.reach_m {
            return self.pos_m.z - self.reach_m;
        }
        self.motors.iter().map(|m| (self.pos_m + self.att * (m.centre_lattice_m - self.com_lattice_m)).z).fold(f64::INFINITY, f64::min)
    }

    fn yaw_only(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_euler_angles(0.0, 0.0, self.euler_rad().z)
    }

    /// ZYX Euler angles of the attitude now (converted once per attitude).
    fn euler_rad(&self) -> Vector3<f64> {
        let c = &self.att.coords;
        let key = [c.x, c.y, c.z, c.w].map(f64::to_bits);
        let (memo_key, memo) = self.euler_memo.get();
        if memo_key == key {
            return memo;
        }
        let euler = crate::euler_rad_of(&self.att);
        self.euler_memo.set((key, euler));
        euler
    }
}

/// Whether motor `m`'s last command still drives it at `t_s`: its ESC times out
/// `esc_timeout_s` after the last one (and reports failsafe from then on).
#[inline]
fn esc_fresh(m: &Motor, t_s: f64, esc_timeout_s: f64) -> bool {
    m.command_t_s.is_some_and(|t| t_s - t <= esc_timeout_s + 1e-12)
}

/// What motor `m` is driven towards at `t_s`: its command while fresh ([`esc_fresh`]),
/// clamped to [0, 1].
#[inline]
fn esc_target(m: &Motor, t_s: f64, esc_timeout_s: f64) -> f64 {
    if esc_fresh(m, t_s, esc_timeout_s) { m.command.clamp(0.0, 1.0) } else { 0.0 }
}

impl World for RigidPlant {
    fn set_commands(&mut self, t_s: f64, u: &[f64]) {
        for (m, &v) in self.motors.iter_mut().zip(u) {
            m.command = v;
            m.command_t_s = Some(t_s);
        }
    }

    // One function (~85 lines): one physics step in the order the physics happens (motors,
    // forces, integration, ground contact); split, the order would be spread over files.
    fn step(&mut self, dt: f64) {
        let tau_m = self.env.motor_tau_s;
        let push = match self.push {
            Some((f, until)) if self.t_s < until => f,
            _ => Vector3::zeros(),
        };
        let f_ext = Vector3::new(self.gusts[0].at(self.t_s), self.gusts[1].at(self.t_s), self.gusts[2].at(self.t_s)) + push;
        let tau_ext = Vector3::new(self.gusts[3].at(self.t_s), self.gusts[4].at(self.t_s), self.gusts[5].at(self.t_s));
        // Forces are linear in the motor outputs, and each lagging motor follows the linear ODE
        // ẇ = (target − w)/τ_m with the target held over the step. RK4's stage values are then
        // w_k = target + (w₀ − target)·g_k with the scalars below, so the stages only need three
        // aggregated effects: frozen motors, lagging motors at w₀, and lagging motors at target.
        let x = if tau_m > 0.0 { dt / tau_m } else { f64::INFINITY };
        let (g, decay) = if x.is_finite() {
            (
                [1.0, 1.0 - x / 2.0, 1.0 - x / 2.0 + x * x / 4.0, 1.0 - x + x * x / 2.0 - x * x * x / 4.0],
                1.0 - x + x * x / 2.0 - x.powi(3) / 6.0 + x.powi(4) / 24.0,
            )
        } else {
            ([0.0; 4], 0.0)
        };
        let (mut frozen, mut at_start, mut at_target) = (Effect::default(), Effect::default(), Effect::default());
        let (t_s, esc_timeout_s) = (self.t_s, self.env.esc_timeout_s);
        for (m, e) in self.motors.iter_mut().zip(&self.effects) {
            m.step_target = esc_target(m, t_s, esc_timeout_s);
            if matches!(m.fault, MotorFault::Stuck | MotorFault::Off) {
                frozen.add(e, m.output);
            } else {
                at_start.add(e, m.output);
                at_target.add(e, m.step_target);
            }
        }
        let stage = |k: usize| frozen.plus(&at_target.lerp(&at_start, g[k]));
        let (p0, v0, q0, r0) = (self.pos_m, self.vel_m_s, *self.att.quaternion(), self.rate_rad_s);
        let k1 = self.deriv(&v0, &q0, &r0, &stage(0), &f_ext, &tau_ext);
        let (v1, q1, r1) = (v0 + k1.dv * (dt / 2.0), q0 + k1.dq * (dt / 2.0), r0 + k1.dw * (dt / 2.0));
        let k2 = self.deriv(&v1, &q1, &r1, &stage(1), &f_ext, &tau_ext);
        let (v2, q2, r2) = (v0 + k2.dv * (dt / 2.0), q0 + k2.dq * (dt / 2.0), r0 + k2.dw * (dt / 2.0));
        let k3 = self.deriv(&v2, &q2, &r2, &stage(2), &f_ext, &tau_ext);
        let (v3, q3, r3) = (v0 + k3.dv * dt, q0 + k3.dq * dt, r0 + k3.dw * dt);
        let k4 = self.deriv(&v3, &q3, &r3, &stage(3), &f_ext, &tau_ext);
        let h = dt / 6.0;
        for m in &mut self.motors {
            let target = m.step_target;
            m.input_integral += target * dt;
            m.input_time_s += dt;
            if !matches!(m.fault, MotorFault::Stuck | MotorFault::Off) {
                m.output = (target + (m.output - target) * decay).clamp(0.0, 1.0);
            }
        }
        self.t_s += dt;
        if self.grounded {
            // Resting: the ground carries the weight until the thrust exceeds it.
            let thrust: f64 = self.motors.iter().map(|m| m.output * self.params.kf_n).sum();
            if thrust > self.mass_kg * self.params.gravity_m_s2 {
                self.grounded = false;
            } else {
                return;
            }
        }
        self.pos_m = p0 + (k1.dp + k2.dp * 2.0 + k3.dp * 2.0 + k4.dp) * h;
        self.vel_m_s = v0 + (k1.dv + k2.dv * 2.0 + k3.dv * 2.0 + k4.dv) * h;
        self.att = UnitQuaternion::from_quaternion(q0 + (k1.dq + k2.dq * 2.0 + k3.dq * 2.0 + k4.dq) * h);
        self.rate_rad_s = r0 + (k1.dw + k2.dw * 2.0 + k3.dw * 2.0 + k4.dw) * h;
        // cos(tilt) = (R e_z)·e_z = 1 − 2(x² + y²) for a unit quaternion.
        let q = self.att.quaternion();
        let cos_tilt = 1.0 - 2.0 * (q.i * q.i + q.j * q.j);
        if cos_tilt < CRASH_TILT_RAD.cos() && self.crash.is_none() {
            let tilt = cos_tilt.clamp(-1.0, 1.0).acos();
            self.crash = Some((self.t_s, format!("tilt {:.1} deg beyond 60 deg", tilt.to_degrees())));
        }
        // Touchdown is a module reaching the ground while the array descends; a corner that dips
        // while the array lifts off tilted is not a landing (the ground has no contact model
        // beyond rest and impact).
        if self.lowest_point_m() < 0.0 && self.vel_m_s.z <= 0.0 {
            let speed = -self.vel_m_s.z;
            if speed > CRASH_IMPACT_M_S && self.crash.is_none() {
                self.crash = Some((self.t_s, format!("ground impact at {speed:.2} m/s")));
            }
            // A flat, rigid, inelastic ground: the array comes to rest level on it.
            self.att = self.yaw_only();
            self.pos_m.z = 0.0;
            self.vel_m_s = Vector3::zeros();
            self.rate_rad_s = Vector3::zeros();
            self.grounded = true;
        }
    }

    fn module_count(&self) -> usize {
        self.motors.len()
    }

    fn apply(&mut self, action: &Action) -> Result<String, String> {
        match *action {
            Action::Gust { force_n } => {
                self.push(Vector3::new(force_n, 0.0, 0.0), self.t_s + 0.1);
                Ok(format!("gust of {force_n} N along x for 0.1 s"))
            }
            Action::Payload { mass_kg, pos_m: [x, y] } => {
                self.carry(Payload { mass_kg, pos_in_lattice_m: Vector3::new(x, y, 0.0) }).map_err(|e| e.to_string())?;
                Ok(format!("payload of {mass_kg} kg picked up at ({x}, {y}) m"))
            }
            Action::PayloadDrop => self.drop_payload().map(|p| format!("payload of {} kg dropped", p.mass_kg)).map_err(|e| e.to_string()),
            other => Err(format!("{} is not a plant action (it needs the agents: mrfa fly)", other.kind())),
        }
    }

    fn sense_module(&mut self, index: usize) -> ModuleSensors {
        let euler = self.euler_rad();
        let (roll, pitch, yaw) = (euler.x, euler.y, euler.z);
        let noise = &self.env.sensor_noise;
        let current = self.target(&self.motors[index]);
        let m = &mut self.motors[index];
        let esc_input = if m.input_time_s > 0.0 { m.input_integral / m.input_time_s } else { current };
        (m.input_integral, m.input_time_s) = (0.0, 0.0);
        let r = m.centre_lattice_m - self.com_lattice_m;
        let pos = self.pos_m + self.att * r;
        let vel = self.vel_m_s + self.att * self.rate_rad_s.cross(&r);
        let fresh = esc_fresh(m, self.t_s, self.env.esc_timeout_s);
        let rng = &mut m.sensor_rng;
        let mut n = |sigma: f64| if sigma > 0.0 { sigma * rng.fast_normal() } else { 0.0 };
        ModuleSensors {
            id: m.spec.id,
            z_m: pos.z + n(noise.height_m),
            vz_m_s: vel.z + n(noise.vertical_speed_m_s),
            euler_rad: [roll + n(noise.angle_rad), pitch + n(noise.angle_rad), yaw + n(noise.angle_rad)],
            body_rate_rad_s: [
                self.rate_rad_s.x + n(noise.rate_rad_s),
                self.rate_rad_s.y + n(noise.rate_rad_s),
                self.rate_rad_s.z + n(noise.rate_rad_s),
            ],
            // Telemetry reports the delivered output (a degraded motor spins slower).
            esc_output: if let MotorFault::Degraded(eta) = m.fault { m.output * eta } else { m.output },
            esc_input,
            esc_failsafe: !fresh,
        }
    }

    fn truth(&self) -> Truth {
        self.truth_with(Vec::with_capacity(self.motors.len()), self.crash.clone())
    }

    fn truth_into(&self, out: &mut Truth) {
        let crash = if out.crash == self.crash { out.crash.take() } else { self.crash.clone() };
        *out = self.truth_with(std::mem::take(&mut out.motor_output), crash);
    }
}
