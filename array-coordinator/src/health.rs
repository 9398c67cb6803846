//! A motor's health: what the allocator is told of each motor (MATH.md §13), and its wire code.

use mrfa_shared::wire::codes::HealthCode;
use serde::Serialize;

/// Health of one motor as the allocator sees it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "lowercase", tag = "state", content = "value")]
pub enum MotorHealth {
    /// Works normally.
    Healthy,
    /// Produces nothing; its column is dropped.
    Dead,
    /// Frozen at this PWM; its wrench is a constant.
    Stuck(f64),
    /// Thrust and torque scaled by this factor η ∈ (0, 1].
    Degraded(f64),
}

impl MotorHealth {
    /// Its wire code and value (the stuck PWM or η; 0 otherwise), exactly.
    pub fn to_wire(self) -> (HealthCode, f64) {
        match self {
            MotorHealth::Healthy => (HealthCode::Healthy, 0.0),
            MotorHealth::Dead => (HealthCode::Dead, 0.0),
            MotorHealth::Stuck(u) => (HealthCode::Stuck, u),
            MotorHealth::Degraded(eta) => (HealthCode::Degraded, eta),
        }
    }

    /// The health a wire code and value stand for, exactly (no clamping: a receiver that
    /// cannot trust the value bounds it itself).
    pub fn from_wire(code: HealthCode, value: f64) -> MotorHealth {
        match code {
            HealthCode::Healthy => MotorHealth::Healthy,
            HealthCode::Dead => MotorHealth::Dead,
            HealthCode::Stuck => MotorHealth::Stuck(value),
            HealthCode::Degraded => MotorHealth::Degraded(value),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_codes_round_trip() {
        for h in [MotorHealth::Healthy, MotorHealth::Dead, MotorHealth::Stuck(0.37), MotorHealth::Degraded(0.5)] {
            let (code, value) = h.to_wire();
            assert_eq!(MotorHealth::from_wire(code, value), h);
        }
    }
}
