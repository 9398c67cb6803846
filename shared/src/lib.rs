//! Shared core of the MRFA runtime (modular reconfigurable flight array).
//!
//! This crate holds what every process agrees on: the flight-module parameters (MATH.md
//! Table I), the hexagonal lattice the modules dock on (§5), array and scenario files, the
//! centre-of-mass-independent model of an array (inertia by the parallel-axis theorem about
//! a chosen reference point, the effectiveness matrices B_e1, B_e2 and the gravity vector G,
//! §2 and §4), reference profiles and a small seeded random source.
//!
//! ```
//! use mrfa_shared::{array::ArrayConfig, model::{ArrayModel, ModelKind}};
//! let array = ArrayConfig::from_str(include_str!("../../deploy/arrays/mrfa-1.toml"), "mrfa-1.toml").unwrap();
//! let model = ArrayModel::new(&array.modules, &array.params, array.origin, ModelKind::Origin).unwrap();
//! assert!(approx::abs_diff_eq!(model.inertia_kg_m2[(0, 0)], 0.09635, epsilon = 1e-5));
//! ```
#![warn(missing_docs)]

pub mod alloc_count;
pub mod array;
pub mod channels;
pub mod codec;
pub mod cpu_window;
pub mod events;
pub mod lattice;
pub mod logs;
pub mod model;
pub mod params;
pub mod profile;
pub mod realtime;
pub mod rng;
pub mod scenario;
pub mod transport;
pub mod wire;

pub use lattice::Cell;

/// A flag that turns true on SIGINT or SIGTERM: every process loop checks it and returns, so
/// its iceoryx2 node and ports are dropped cleanly (TRANSPORT.md pitfall 8).
pub fn shutdown_on_signals() -> std::io::Result<std::sync::Arc<std::sync::atomic::AtomicBool>> {
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, flag.clone())?;
    }
    Ok(flag)
}

/// Identifier of a flight module, unique within an array.
pub type ModuleId = u16;

/// Propeller handedness seen from above (z up).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Hand {
    /// Counter-clockwise propeller: κ = 1, reacts a −z torque on the airframe.
    Ccw,
    /// Clockwise propeller: κ = 2, reacts a +z torque on the airframe.
    Cw,
}

impl Hand {
    /// The handedness a wire κ names (2 clockwise, 1 counter-clockwise), None for any other:
    /// the one place a κ is decoded.
    pub fn from_kappa(kappa: u8) -> Option<Hand> {
        match kappa {
            1 => Some(Hand::Ccw),
            2 => Some(Hand::Cw),
            _ => None,
        }
    }
    /// κ of the paper: 2 for clockwise, 1 otherwise.
    pub fn kappa(self) -> u8 {
        match self {
            Hand::Cw => 2,
            Hand::Ccw => 1,
        }
    }
    /// (−1)^κ: the sign of this propeller's reaction torque about z.
    pub fn yaw_sign(self) -> f64 {
        match self {
            Hand::Cw => 1.0,
            Hand::Ccw => -1.0,
        }
    }
    /// Parses "cw" / "ccw".
    pub fn parse(s: &str) -> Option<Hand> {
        match s {
            "cw" => Some(Hand::Cw),
            "ccw" => Some(Hand::Ccw),
            _ => None,
        }
    }
}

impl std::fmt::Display for Hand {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Hand::Cw => "cw",
            Hand::Ccw => "ccw",
        })
    }
}

/// One module of an array: its identity, lattice cell and propeller handedness.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ModuleSpec {
    /// Module id, unique in the array.
    pub id: ModuleId,
    /// Axial lattice cell.
    pub cell: Cell,
    /// Propeller handedness.
    pub hand: Hand,
}
