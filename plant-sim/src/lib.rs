//! The physical world of an MRFA, as a library so that the `plant-sim` process and the
//! in-process simulator (`mrfa sim`) step exactly the same code.
//!
//! * [`rigid::RigidPlant`]: the true rigid body of MATH.md §14 — quaternion attitude, the true
//!   centre of mass, first-order motor lag, ESC timeout, ground contact, attach and detach of
//!   module bodies, motor faults, gusts and sensor noise. It never uses the controller's
//!   CoM-independent shortcuts.
//! * [`paper::PaperPlant`]: the paper's model (4)–(5)+(6) integrated exactly as the
//!   controller assumes, with the disturbances of §11 entering as accelerations. It is kept
//!   only to reproduce the paper's figures and tables.
//!
//! ```
//! use mrfa_shared::{array::ArrayConfig, scenario::Environment};
//! use plant_sim::{World, rigid::RigidPlant};
//! let array = ArrayConfig::from_str(include_str!("../../deploy/arrays/mrfa-1.toml"), "mrfa-1").unwrap();
//! let mut plant = RigidPlant::new(&array.modules, &array.params, Environment::default(), 1, 10.0, true);
//! plant.set_commands(0.0, &[0.2882; 6]);
//! plant.step(0.0005);
//! assert!(plant.truth().com_pos_m.z < 10.0); // motors still spinning up: it sinks
//! ```
#![warn(missing_docs)]

pub mod cli;
pub mod command_audit;
pub mod paper;
pub mod rigid;
pub mod sensing;
pub mod server;
pub mod tick_latency;

use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

/// What one module's IMU, altimeter and ESC report.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct ModuleSensors {
    /// Module id.
    pub id: u16,
    /// Height of the module's own centre [m].
    pub z_m: f64,
    /// Its vertical speed [m/s].
    pub vz_m_s: f64,
    /// ZYX Euler angles of the array [φ, θ, ψ] [rad].
    pub euler_rad: [f64; 3],
    /// Body rates [p, q, r] [rad/s].
    pub body_rate_rad_s: [f64; 3],
    /// ESC telemetry: actual motor output w ∈ [0, 1].
    pub esc_output: f64,
    /// The ESC's input averaged over the time since this module's last reading (0 while in
    /// fail-safe): what reached the motor, which over a loaded transport can be an older
    /// setpoint than the agent's last, or a new one for part of the tick.
    pub esc_input: f64,
    /// True when the ESC has timed out and commands 0.
    pub esc_failsafe: bool,
}

/// Ground truth of the world.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    /// Simulated time [s].
    pub t_s: f64,
    /// Centre-of-mass position, earth frame, z up [m].
    pub com_pos_m: Vector3<f64>,
    /// Centre-of-mass velocity [m/s].
    pub com_vel_m_s: Vector3<f64>,
    /// Attitude, world_from_body.
    pub world_from_body: UnitQuaternion<f64>,
    /// The same attitude as ZYX Euler angles [φ, θ, ψ] (`world_from_body.euler_angles()`).
    pub euler_rad: Vector3<f64>,
    /// Body rates [rad/s].
    pub body_rate_rad_s: Vector3<f64>,
    /// Centre of mass in the lattice frame [m].
    pub com_in_lattice_m: Vector3<f64>,
    /// Total mass, payload included [kg].
    pub mass_kg: f64,
    /// Motor outputs, ascending module id.
    pub motor_output: Vec<f64>,
    /// Resting on the ground.
    pub grounded: bool,
    /// First crash, if any: (time, reason).
    pub crash: Option<(f64, String)>,
}

impl Truth {
    /// Earth-frame position of a point given in the lattice frame (e.g. a module centre).
    #[inline]
    pub fn point_m(&self, lattice_point_m: &Vector3<f64>) -> Vector3<f64> {
        self.com_pos_m + self.world_from_body * (lattice_point_m - self.com_in_lattice_m)
    }
}

/// ZYX Euler angles [φ, θ, ψ] of an attitude (what [`Truth::euler_rad`] holds).
pub fn euler_rad_of(world_from_body: &UnitQuaternion<f64>) -> Vector3<f64> {
    let (r, p, y) = world_from_body.euler_angles();
    Vector3::new(r, p, y)
}

/// A world the simulator can fly in.
pub trait World {
    /// Latest motor commands (ascending module id), received at mission time `t_s`.
    fn set_commands(&mut self, t_s: f64, u: &[f64]);
    /// Advances the world by `dt_s`.
    fn step(&mut self, dt_s: f64);
    /// Number of docked modules.
    fn module_count(&self) -> usize;
    /// Sensors of the module at `index` (ascending id order) now; draws that module's noise.
    fn sense_module(&mut self, index: usize) -> ModuleSensors;
    /// Every module's sensors now.
    fn sense(&mut self) -> Vec<ModuleSensors> {
        (0..self.module_count()).map(|i| self.sense_module(i)).collect()
    }
    /// Ground truth now.
    fn truth(&self) -> Truth;
    /// Ground truth now, into `out` (a world may reuse its vectors: the plant's tick path
    /// allocates nothing in steady state).
    fn truth_into(&self, out: &mut Truth) {
        *out = self.truth();
    }
    /// Applies a scenario action that only the world hears of (a gust, a payload picked up or
    /// dropped); the text says what happened, the error why not.
    fn apply(&mut self, action: &mrfa_shared::events::Action) -> Result<String, String> {
        Err(format!("this world does not model {} events", action.kind()))
    }
}
