//! What the live motors can still do, as the coordinator decides to fly on or land.

use crate::{
    acai::acai,
    alloc::{Allocator, MotorHealth},
};
use mrfa_shared::model::ArrayModel;
use serde::Serialize;

/// What the live motors can still do (MATH.md §13, §15).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "class", content = "acai")]
pub enum Controllability {
    /// ACAI > 0: hover is attainable with margin on all four axes.
    Full(f64),
    /// ACAI ≤ 0, but thrust, roll and pitch of hover are still attainable (perhaps only at a
    /// corner of the box): yaw is given up and the array lands.
    YawLost(f64),
    /// Hover thrust, roll and pitch are not attainable together: the array descends keeping
    /// attitude first, as well as it can.
    Uncontrollable(f64),
}

impl Controllability {
    /// The ACAI value.
    pub fn acai(self) -> f64 {
        match self {
            Self::Full(a) | Self::YawLost(a) | Self::Uncontrollable(a) => a,
        }
    }
    /// One phrase for logs.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Full(_) => "full control",
            Self::YawLost(_) => "yaw lost, landing",
            Self::Uncontrollable(_) => "uncontrollable, descending attitude-first",
        }
    }
}

/// Classifies `model` with `health`: ACAI first; where it is ≤ 0, the exact allocator tells
/// whether hover thrust, roll and pitch can still be met (the corner cases of MATH.md §15 are
/// found only by an exact solver, so this asks the allocator itself, not a heuristic).
pub fn classify(model: &ArrayModel, health: &[MotorHealth]) -> Controllability {
    let margin = acai(model, health).unwrap_or(f64::NEG_INFINITY);
    if margin > 0.0 {
        return Controllability::Full(margin);
    }
    let Ok(allocator) = Allocator::best_effort(model, health) else { return Controllability::Uncontrollable(margin) };
    let hover = model.hover_motor_wrench();
    let a = allocator.bounded(&hover);
    let tol = 1e-6 * (1.0 + hover.norm());
    if a.unattained.iter().take(3).all(|x| x.abs() <= tol) {
        Controllability::YawLost(margin)
    } else {
        Controllability::Uncontrollable(margin)
    }
}
