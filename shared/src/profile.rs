//! Reference profiles: per channel, knots (t, value) joined by minimum-jerk segments
//! (s = 10τ³ − 15τ⁴ + 6τ⁵), held constant before the first and after the last knot.

use serde::{Deserialize, Serialize};

/// Value and first two time derivatives of a reference.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct RefPoint {
    /// Value.
    pub value: f64,
    /// First derivative.
    pub d1: f64,
    /// Second derivative.
    pub d2: f64,
}

/// One channel: sorted knots.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Channel {
    /// (t_s, value) knots, strictly increasing in t.
    pub knots: Vec<(f64, f64)>,
}

impl Channel {
    /// A constant reference.
    pub fn constant(v: f64) -> Self {
        Self { knots: vec![(0.0, v)] }
    }
    /// The reference at time `t_s`.
    #[inline]
    pub fn at(&self, t_s: f64) -> RefPoint {
        let k = &self.knots;
        match k.len() {
            0 => return RefPoint::default(),
            _ if t_s <= k[0].0 => {
                return RefPoint { value: k[0].1, ..Default::default() };
            }
            _ => {}
        }
        for w in k.windows(2) {
            let ((t0, v0), (t1, v1)) = (w[0], w[1]);
            if t_s < t1 {
                let dur = t1 - t0;
                let tau = (t_s - t0) / dur;
                let dv = v1 - v0;
                let s = tau.powi(3) * (10.0 - 15.0 * tau + 6.0 * tau * tau);
                let ds = 30.0 * tau * tau * (1.0 - tau).powi(2) / dur;
                let dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * tau * tau) / (dur * dur);
                return RefPoint { value: v0 + dv * s, d1: dv * ds, d2: dv * dds };
            }
        }
        RefPoint { value: k[k.len() - 1].1, ..Default::default() }
    }
    /// Checks knot times are finite and strictly increasing; names the first bad index.
    pub fn validate(&self) -> Result<(), String> {
        for (i, (t, v)) in self.knots.iter().enumerate() {
            if !t.is_finite() || !v.is_finite() {
                return Err(format!("knot {i} ({t}, {v}) is not finite"));
            }
            if i > 0 && *t <= self.knots[i - 1].0 {
                return Err(format!("knot {i} at t = {t} s is not after knot {} at t = {} s", i - 1, self.knots[i - 1].0));
            }
        }
        Ok(())
    }
}

/// The reference of all four controlled channels (z up, ZYX Euler angles in rad).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Profile {
    /// Height of the model's reference point [m].
    pub z_m: Channel,
    /// Roll φ [rad].
    pub roll_rad: Channel,
    /// Pitch θ [rad].
    pub pitch_rad: Channel,
    /// Yaw ψ [rad].
    pub yaw_rad: Channel,
}

impl Profile {
    /// [z, φ, θ, ψ] references at `t_s`.
    #[inline]
    pub fn at(&self, t_s: f64) -> [RefPoint; 4] {
        [self.z_m.at(t_s), self.roll_rad.at(t_s), self.pitch_rad.at(t_s), self.yaw_rad.at(t_s)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimum_jerk_segment_has_matching_derivatives() {
        let c = Channel { knots: vec![(1.0, 0.0), (4.0, 2.0)] };
        assert_eq!(c.at(0.0).value, 0.0);
        approx::assert_abs_diff_eq!(c.at(2.5).value, 1.0, epsilon = 1e-12);
        assert_eq!(c.at(5.0).value, 2.0);
        let h = 1e-6;
        for t in [1.3, 2.0, 3.7] {
            let num_d1 = (c.at(t + h).value - c.at(t - h).value) / (2.0 * h);
            let num_d2 = (c.at(t + h).d1 - c.at(t - h).d1) / (2.0 * h);
            approx::assert_abs_diff_eq!(num_d1, c.at(t).d1, epsilon = 1e-6);
            approx::assert_abs_diff_eq!(num_d2, c.at(t).d2, epsilon = 1e-5);
        }
    }
}
