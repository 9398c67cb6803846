//! The channels only the plant knows: the true pose of the array (world → array, the lattice
//! frame the scene is drawn in) and the tracking of the profile, from a run folder's truth.csv.

use super::{TF, TRACKING, Topic, foxglove};
use crate::flight::{TruthRow, tracked};
use mrfa_shared::scenario::Scenario;
use nalgebra::Vector3;
use serde_json::{Value, json};

/// World → array every this many ticks (100 Hz at 1 kHz).
const TF_EVERY: usize = 10;

/// The messages of `truth` (tracking measured at the lattice point `centre`, as the summary does).
pub fn messages(truth: &[TruthRow], scenario: &Scenario, centre: Vector3<f64>) -> Vec<(&'static Topic, f64, Value)> {
    let mut out = Vec::with_capacity(truth.len() + truth.len() / TF_EVERY + 1);
    for (i, r) in truth.iter().enumerate() {
        if i % TF_EVERY == 0 {
            // The lattice origin in the world: the CoM minus the rotated CoM offset.
            let origin = r.com - r.q * Vector3::new(r.com_lattice[0], r.com_lattice[1], 0.0);
            let q = r.q.quaternion();
            out.push((&TF, r.t_s, foxglove::frame_transform(r.t_s, "world", "array", origin.into(), [q.w, q.i, q.j, q.k])));
        }
    }
    for t in tracked(truth, scenario, centre) {
        out.push((
            &TRACKING,
            t.t_s,
            json!({ "t_s": t.t_s, "reference": t.reference, "actual": t.actual, "error": t.error, "in_flight": t.in_flight,
                    "channels": ["z_m", "roll_rad", "pitch_rad", "yaw_rad"] }),
        ));
    }
    out
}
