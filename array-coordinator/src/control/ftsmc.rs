//! The FTSMC height law (30)–(31) and attitude laws (32)–(33), with the chattering-suppressed
//! reaching part (41), and the comparison controller [29] on the same surfaces (MATH.md §8).
//!
//! For every channel the closed loop of the controller's model (29) becomes ṡ = ρ(s) + h(t):
//! the topology enters only through m_A, J (about the model's reference point) and allocation.

use super::gains::GainSet;
use super::laws::LawKind;
use mrfa_shared::{profile::RefPoint, scenario::ControllerKind};
use nalgebra::{Matrix3, Vector3, Vector4};
use std::f64::consts::PI;

/// The controller's estimate of the flight state at its model's reference point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlState {
    /// Height of the reference point [m], z up.
    pub z_m: f64,
    /// Its vertical speed [m/s].
    pub vz_m_s: f64,
    /// ZYX Euler angles [φ, θ, ψ] [rad].
    pub euler_rad: Vector3<f64>,
    /// cos φ cos θ of `euler_rad`: the body z axis's earth-z component.
    pub cos_tilt: f64,
    /// Euler-angle rates [rad/s].
    pub euler_rate_rad_s: Vector3<f64>,
    /// Body rates [p, q, r] [rad/s].
    pub body_rate_rad_s: Vector3<f64>,
}

impl Default for ControlState {
    /// Level and at rest at height 0.
    fn default() -> Self {
        let zero = Vector3::zeros();
        Self { z_m: 0.0, vz_m_s: 0.0, euler_rad: zero, cos_tilt: 1.0, euler_rate_rad_s: zero, body_rate_rad_s: zero }
    }
}

/// One control step's result.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlOutput {
    /// Virtual input [T_z (total thrust), τ_x, τ_y, τ_z] [N, N m].
    pub tau: Vector4<f64>,
    /// Tracking errors [z, φ, θ, ψ].
    pub error: [f64; 4],
    /// Sliding variables [s1..s4].
    pub s: [f64; 4],
}

/// Smallest cos φ cos θ the height law divides by (tilt ≈ 78°): beyond it the array is lost
/// anyway, and the guard keeps the thrust command finite (MATH.md §8.3: |φ|, |θ| < π/2).
const MIN_TILT_COSINE: f64 = 0.2;

/// Wraps an angle difference to (−π, π].
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    let shifted = a + PI;
    // `rem_euclid` is a call to `fmod`; inside [0, 2π) it returns its argument exactly.
    let w = if (0.0..2.0 * PI).contains(&shifted) { shifted } else { shifted.rem_euclid(2.0 * PI) } - PI;
    if w <= -PI { w + 2.0 * PI } else { w }
}

/// The height-and-attitude controller.
#[derive(Debug, Clone)]
pub struct Controller {
    gains: GainSet,
    /// FTSMC or [29].
    pub kind: ControllerKind,
    /// Each channel's surface blend coefficients ([`super::laws::SurfaceGains::blend`]): two
    /// `powf` of constants a channel and tick saved.
    blends: [(f64, f64); 4],
}

impl Controller {
    /// A controller.
    pub fn new(gains: GainSet, kind: ControllerKind) -> Self {
        let blends = std::array::from_fn(|ch| gains.channels[ch].surface.blend());
        Self { gains, kind, blends }
    }

    /// Gains.
    pub fn gains(&self) -> &GainSet {
        &self.gains
    }

    fn rate(&self, channel: usize, s: f64) -> f64 {
        let g = &self.gains.channels[channel];
        match self.kind {
            ControllerKind::Ftsmc => g.ftsmc_rate(self.gains.law, s),
            ControllerKind::Ref29 => g.ref29.rate(s),
        }
    }

    /// Law in use (for reports).
    pub fn law(&self) -> LawKind {
        self.gains.law
    }

    /// One step: virtual input from the state and the references [z, φ, θ, ψ].
    pub fn step(&self, mass_kg: f64, gravity_m_s2: f64, inertia: &Matrix3<f64>, x: &ControlState, refs: &[RefPoint; 4]) -> ControlOutput {
        let mut out = ControlOutput::default();
        // Height (30)–(31)/(41).
        let sz = &self.gains.channels[0].surface;
        let e1 = x.z_m - refs[0].value;
        let e1_dot = x.vz_m_s - refs[0].d1;
        let (s1, g1) = sz.s_and_g_blended(e1, e1_dot, self.blends[0]);
        let tilt = x.cos_tilt.max(MIN_TILT_COSINE);
        out.tau[0] = mass_kg / tilt * (gravity_m_s2 + refs[0].d2 - g1 * e1_dot + self.rate(0, s1));
        out.error[0] = e1;
        out.s[0] = s1;
        // Attitude (32)–(33).
        let mut v = Vector3::zeros();
        for j in 0..3 {
            let ch = j + 1;
            let surf = &self.gains.channels[ch].surface;
            let r = &refs[ch];
            let e = if ch == 3 { wrap_angle(x.euler_rad[j] - r.value) } else { x.euler_rad[j] - r.value };
            let e_dot = x.euler_rate_rad_s[j] - r.d1;
            let (s, g) = surf.s_and_g_blended(e, e_dot, self.blends[ch]);
            v[j] = r.d2 - g * e_dot + self.rate(ch, s);
            out.error[ch] = e;
            out.s[ch] = s;
        }
        let w = x.body_rate_rad_s;
        let moments = inertia * v + w.cross(&(inertia * w));
        out.tau[1] = moments[0];
        out.tau[2] = moments[1];
        out.tau[3] = moments[2];
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_gives_exactly_what_the_plain_rule_gives() {
        let plain = |a: f64| {
            let w = (a + PI).rem_euclid(2.0 * PI) - PI;
            if w <= -PI { w + 2.0 * PI } else { w }
        };
        let edges = [0.0, -0.0, PI, -PI, 2.0 * PI, -2.0 * PI, 3.0 * PI, -3.0 * PI, 1e-300, -1e-300, 7.5, -7.5, 1e6, -1e6];
        let steps = (-20_000..20_000).map(|k| k as f64 * 1e-3 * PI);
        let nudged = edges.into_iter().chain(steps).flat_map(|a| [a, a.next_up(), a.next_down()]);
        for a in nudged {
            let (got, want) = (wrap_angle(a), plain(a));
            assert_eq!(got.to_bits(), want.to_bits(), "wrap_angle({a:e}) = {got:e}, the plain rule {want:e}");
            assert!(got > -PI && got <= PI, "wrap_angle({a:e}) = {got:e} is outside (-pi, pi]");
        }
        assert!(wrap_angle(f64::NAN).is_nan());
    }
}
