//! Ramped joins and leaves of one column (docs/control.md).

/// Which way a column ramps (docs/control.md, "Ramped joins and leaves").
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ramp {
    /// Joining, restarted or recovered: its share goes from 0 to what the allocation gives it.
    In,
    /// Leaving gracefully: its share goes from what the allocation gives it to `to_u` (the PWM
    /// that carries its own weight), and stays there until the plant releases it.
    Out {
        /// Final PWM.
        to_u: f64,
    },
}

/// One column's ramp: module index in the model, direction, start and length [s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColumnRamp {
    /// Column (model index).
    pub index: usize,
    /// Direction.
    pub ramp: Ramp,
    /// Mission time the ramp began [s].
    pub since_s: f64,
    /// Its length [s].
    pub duration_s: f64,
}

impl ColumnRamp {
    /// Progress w ∈ [0, 1] at `t_s`: a smoothstep 3x² − 2x³ (no step in the slope at either end).
    pub fn weight(&self, t_s: f64) -> f64 {
        if self.duration_s <= 0.0 {
            return 1.0;
        }
        let x = ((t_s - self.since_s) / self.duration_s).clamp(0.0, 1.0);
        x * x * (3.0 - 2.0 * x)
    }

    /// The PWM the column is held at, given what the unramped allocation gives it.
    pub fn pwm(&self, t_s: f64, allocated_u: f64) -> f64 {
        let w = self.weight(t_s);
        let u = match self.ramp {
            Ramp::In => w * allocated_u,
            Ramp::Out { to_u } => (1.0 - w) * allocated_u + w * to_u,
        };
        u.clamp(0.0, 1.0)
    }

    /// True while it changes anything at `t_s` (an in-ramp ends; an out-ramp holds).
    pub fn active(&self, t_s: f64) -> bool {
        matches!(self.ramp, Ramp::Out { .. }) || self.weight(t_s) < 1.0
    }
}
