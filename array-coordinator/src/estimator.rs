//! Online estimate of what the model does not know: the mass and the first moment of an
//! unknown payload (docs/control.md, "Unknown payloads"). A pure per-tick core: what the
//! coordinator commanded and what its own module measured in, an estimate out.
//!
//! With the specific thrust a_T = T/m (the body-z specific force of a body driven by thrust
//! alone), the vertical dynamics and the moments about the reference point P read
//!
//! ```text
//!   T                         = m   · a_T            a_T = (g + z̈) / (cos φ cos θ)
//!   τ_x − (J ω̇ + ω × J ω)_x   = S_y · a_T            S = m (c − P), the first moment about P
//!   (J ω̇ + ω × J ω)_y − τ_y   = S_x · a_T
//! ```
//!
//! (Euler's equation about P with the gravity and inertial moments of the CoM folded into
//! S × (g − a_c) = −S × a_T ẑ). All three share the scalar regressor a_T, so recursive least
//! squares with exponential forgetting is three weighted means over one denominator. The
//! unknowns are the differences from the nominal model (Δm, ΔS), so a model rebuild keeps
//! them: a payload stays on when a module leaves. Both sides go through the same low-pass
//! filter, which also differentiates v_z and ω without a noisy finite difference.

use mrfa_shared::scenario::EstimatorOptions;
use nalgebra::{Matrix3, Vector2, Vector3, Vector4};
use serde::Serialize;

/// What the estimator believes the model lacks.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Estimate {
    /// Mass beyond the model's [kg].
    pub delta_mass_kg: f64,
    /// First moment beyond the model's, about the reference point [kg m] (x, y).
    pub delta_moment_kg_m: [f64; 2],
}

impl Estimate {
    /// The extra inertia about the reference point, as a point mass at the estimated position
    /// (none for a lighter-than-nominal estimate or a negligible one).
    pub fn delta_inertia(&self, nominal_mass_kg: f64) -> Matrix3<f64> {
        if self.delta_mass_kg <= 0.02 * nominal_mass_kg {
            return Matrix3::zeros();
        }
        let p = Vector3::new(self.delta_moment_kg_m[0], self.delta_moment_kg_m[1], 0.0) / self.delta_mass_kg;
        self.delta_mass_kg * (Matrix3::identity() * p.norm_squared() - p * p.transpose())
    }

    /// Total mass [kg] and CoM in the lattice frame [m] (x, y) this estimate stands for, on
    /// top of `nominal` about `reference_in_lattice_m`.
    pub fn totals(&self, nominal: &Nominal, reference_in_lattice_m: &Vector3<f64>) -> (f64, [f64; 2]) {
        let m = nominal.mass_kg + self.delta_mass_kg;
        let s = nominal.moment_kg_m + Vector2::from(self.delta_moment_kg_m);
        (m, [reference_in_lattice_m.x + s.x / m, reference_in_lattice_m.y + s.y / m])
    }

    /// The corrected gravity wrench on top of the model's B_e2 G: [0 (total convention),
    /// g ΔS_y, −g ΔS_x, 0] (MATH.md (6) with the payload as one more weight).
    pub fn gravity_wrench(&self, gravity_m_s2: f64) -> Vector4<f64> {
        Vector4::new(0.0, gravity_m_s2 * self.delta_moment_kg_m[1], -gravity_m_s2 * self.delta_moment_kg_m[0], 0.0)
    }
}

/// What one tick feeds the estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorInput {
    /// Vertical speed of the reference point [m/s].
    pub vz_m_s: f64,
    /// Height of the reference point [m].
    pub z_m: f64,
    /// [φ, θ, ψ] [rad].
    pub euler_rad: Vector3<f64>,
    /// Body rates [rad/s].
    pub body_rate_rad_s: Vector3<f64>,
    /// The motor wrench the allocation produced last tick [T_z, τ_x, τ_y, τ_z] (None while
    /// disarmed: nothing to learn from).
    pub produced: Option<Vector4<f64>>,
}

/// The nominal model the differences are taken from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nominal {
    /// m [kg].
    pub mass_kg: f64,
    /// S about the reference point [kg m] (x, y).
    pub moment_kg_m: Vector2<f64>,
    /// J about the reference point.
    pub inertia_kg_m2: Matrix3<f64>,
    /// g [m/s²].
    pub gravity_m_s2: f64,
}

/// Recursive least squares with forgetting on the three scalar regressions above.
#[derive(Debug, Clone, PartialEq)]
pub struct PayloadEstimator {
    options: EstimatorOptions,
    dt_s: f64,
    /// Filter states: v_z, ω, the lagged produced wrench and its filtered value, g/(cφcθ).
    vz_f: f64,
    rate_f: Vector3<f64>,
    lagged: Vector4<f64>,
    wrench_f: Vector4<f64>,
    gravity_f: f64,
    primed: bool,
    /// The estimate flown with (window `window_s`) and the quick one that watches for a change
    /// (window `change_window_s`).
    slow: Sums,
    fast: Sums,
    updates: u64,
    changes: u64,
}

/// Σ λ^k a_T² (plus the prior weight) and Σ λ^k a_T y for Δm, ΔS_x, ΔS_y.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Sums {
    info: f64,
    sums: Vector3<f64>,
}

impl Sums {
    fn add(&mut self, lambda: f64, a_t: f64, y: &Vector3<f64>) {
        self.info = lambda * self.info + a_t * a_t;
        self.sums = self.sums * lambda + y * a_t;
    }
    fn theta(&self, prior: f64) -> Vector3<f64> {
        self.sums / (self.info + prior)
    }
}

/// Weight of the prior "no payload", in seconds of data at a_T = g: it decides the estimate
/// only until data comes in (on the ground, before take-off). Small next to the quick
/// window's data, or it would shrink the quick estimate towards "no payload".
const PRIOR_S: f64 = 0.001;

impl PayloadEstimator {
    /// An estimator for a loop of period `dt_s`.
    pub fn new(options: EstimatorOptions, dt_s: f64) -> Self {
        Self {
            options,
            dt_s,
            vz_f: 0.0,
            rate_f: Vector3::zeros(),
            lagged: Vector4::zeros(),
            wrench_f: Vector4::zeros(),
            gravity_f: 0.0,
            primed: false,
            slow: Sums::default(),
            fast: Sums::default(),
            updates: 0,
            changes: 0,
        }
    }

    /// Times the quick estimate left the flown one by more than the change thresholds (a
    /// payload picked up or dropped) and restarted it from the recent data.
    pub fn changes(&self) -> u64 {
        self.changes
    }

    fn prior(&self, gravity_m_s2: f64) -> f64 {
        gravity_m_s2 * gravity_m_s2 * PRIOR_S / self.dt_s
    }

    /// Ticks that updated the estimate so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// The current estimate (the prior, no payload, until data comes in).
    pub fn estimate(&self, gravity_m_s2: f64) -> Estimate {
        let s = self.slow.theta(self.prior(gravity_m_s2));
        Estimate { delta_mass_kg: s[0], delta_moment_kg_m: [s[1], s[2]] }
    }

    /// Starts from `seed` (a predecessor's estimate, e.g. the old leader's), trusted like
    /// `weight_s` seconds of data at a_T = g: new data move it as they would have moved the
    /// predecessor's own estimate after that long.
    pub fn seed(&mut self, seed: &Estimate, weight_s: f64, gravity_m_s2: f64) {
        let info = gravity_m_s2 * gravity_m_s2 * weight_s / self.dt_s;
        let theta = Vector3::new(seed.delta_mass_kg, seed.delta_moment_kg_m[0], seed.delta_moment_kg_m[1]);
        // sums / (info + prior) is the seed exactly.
        self.slow = Sums { info, sums: theta * (info + self.prior(gravity_m_s2)) };
        self.fast = self.slow;
    }

    /// The reference point moved by `shift_m` (array frame, new minus old): the same payload
    /// has the first moment ΔS − Δm·shift about the new point.
    pub fn move_reference(&mut self, shift_m: Vector2<f64>) {
        for s in [&mut self.slow, &mut self.fast] {
            let dm = s.sums[0];
            s.sums[1] -= dm * shift_m.x;
            s.sums[2] -= dm * shift_m.y;
        }
    }

    /// One tick. `nominal` is the model in use, `correction` the estimate the coordinator
    /// applied (its inertia enters J ω̇).
    pub fn update(&mut self, input: &EstimatorInput, nominal: &Nominal, applied: &Estimate) {
        let o = self.options;
        let tilt = input.euler_rad[0].cos() * input.euler_rad[1].cos();
        let g_over_tilt = nominal.gravity_m_s2 / tilt.max(0.5);
        let Some(produced) = input.produced else {
            // Disarmed: follow the signals so that the filters start from where they are.
            self.prime(input, g_over_tilt, Vector4::zeros());
            return;
        };
        if !self.primed {
            self.prime(input, g_over_tilt, produced);
        }
        let lp = |tau: f64| if tau > 0.0 { 1.0 - (-self.dt_s / tau).exp() } else { 1.0 };
        let (a_m, a_f) = (lp(o.motor_tau_s), lp(o.filter_s));
        self.lagged += (produced - self.lagged) * a_m;
        self.wrench_f += (self.lagged - self.wrench_f) * a_f;
        // s/(τs + 1) of v_z and ω: the filtered derivatives.
        let zdd_f = (input.vz_m_s - self.vz_f) / o.filter_s;
        let wdot_f = (input.body_rate_rad_s - self.rate_f) / o.filter_s;
        self.vz_f += (input.vz_m_s - self.vz_f) * a_f;
        self.rate_f += (input.body_rate_rad_s - self.rate_f) * a_f;
        self.gravity_f += (g_over_tilt - self.gravity_f) * a_f;
        // Only in free flight, near level, with the thrust carrying the array.
        let carried = self.wrench_f[0] > 0.5 * nominal.mass_kg * nominal.gravity_m_s2;
        if input.z_m < o.min_height_m || tilt < 0.8 || !carried {
            return;
        }
        let a_t = self.gravity_f + zdd_f / tilt;
        let j = nominal.inertia_kg_m2 + applied.delta_inertia(nominal.mass_kg);
        let w = self.rate_f;
        let jw = j * wdot_f + w.cross(&(j * w));
        let y = Vector3::new(
            self.wrench_f[0] - nominal.mass_kg * a_t,
            jw.y - self.wrench_f[2] - nominal.moment_kg_m.x * a_t,
            self.wrench_f[1] - jw.x - nominal.moment_kg_m.y * a_t,
        );
        self.slow.add((-self.dt_s / o.window_s).exp(), a_t, &y);
        self.fast.add((-self.dt_s / o.change_window_s).exp(), a_t, &y);
        self.updates += 1;
        // A sudden change (a payload picked up or dropped) shows in the quick estimate first:
        // the flown one restarts from the quick one's data, so it forgets what no longer holds
        // and its memory grows back to `window_s` (a covariance reset, in RLS terms).
        let prior = self.prior(nominal.gravity_m_s2);
        let gap = self.fast.theta(prior) - self.slow.theta(prior);
        let mass_now = nominal.mass_kg + self.slow.theta(prior)[0];
        if gap[0].abs() > o.change_mass_fraction * nominal.mass_kg || gap.fixed_rows::<2>(1).norm() > o.change_com_m * mass_now {
            self.slow = self.fast;
            self.changes += 1;
        }
    }

    fn prime(&mut self, input: &EstimatorInput, g_over_tilt: f64, produced: Vector4<f64>) {
        self.vz_f = input.vz_m_s;
        self.rate_f = input.body_rate_rad_s;
        self.gravity_f = g_over_tilt;
        self.lagged = produced;
        self.wrench_f = produced;
        self.primed = input.produced.is_some();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options() -> EstimatorOptions {
        EstimatorOptions { enabled: true, ..EstimatorOptions::default() }
    }

    fn nominal() -> Nominal {
        Nominal {
            mass_kg: 1.41,
            moment_kg_m: Vector2::new(0.0, 0.0),
            inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(0.05, 0.05, 0.1)),
            gravity_m_s2: 9.81,
        }
    }

    fn hover(vz: f64, produced: Vector4<f64>) -> EstimatorInput {
        EstimatorInput { vz_m_s: vz, z_m: 2.0, euler_rad: Vector3::zeros(), body_rate_rad_s: Vector3::zeros(), produced: Some(produced) }
    }

    #[test]
    fn a_hovering_array_that_needs_more_thrust_and_moment_carries_a_payload_there() {
        // Hover with 0.42 kg more at (0.35, 0.2) m: T = 1.83 g, τ_x = g ΔS_y, τ_y = −g ΔS_x.
        let (n, g) = (nominal(), 9.81);
        let (dm, at) = (0.42, Vector2::new(0.35, 0.2));
        let produced = Vector4::new((n.mass_kg + dm) * g, g * dm * at.y, -g * dm * at.x, 0.0);
        let mut e = PayloadEstimator::new(options(), 0.001);
        assert_eq!(e.estimate(g), Estimate::default(), "the prior: no payload");
        for _ in 0..3000 {
            let applied = e.estimate(g);
            e.update(&hover(0.0, produced), &n, &applied);
        }
        let est = e.estimate(g);
        approx::assert_abs_diff_eq!(est.delta_mass_kg, dm, epsilon = 0.01 * dm);
        approx::assert_abs_diff_eq!(est.delta_moment_kg_m[0], dm * at.x, epsilon = 0.002);
        approx::assert_abs_diff_eq!(est.delta_moment_kg_m[1], dm * at.y, epsilon = 0.002);
        // About a point 0.1 m further along x the same payload is 0.1 m closer.
        e.move_reference(Vector2::new(0.1, 0.0));
        approx::assert_abs_diff_eq!(e.estimate(g).delta_moment_kg_m[0], dm * (at.x - 0.1), epsilon = 0.002);
    }

    #[test]
    fn accelerating_is_not_mistaken_for_mass() {
        // The nominal array climbing at 1 m/s²: T = m (g + 1), v_z ramps. No payload.
        let (n, g, dt) = (nominal(), 9.81, 0.001);
        let produced = Vector4::new(n.mass_kg * (g + 1.0), 0.0, 0.0, 0.0);
        let mut e = PayloadEstimator::new(EstimatorOptions { motor_tau_s: 0.0, ..options() }, dt);
        for k in 0..2000 {
            e.update(&hover(k as f64 * dt, produced), &n, &Estimate::default());
        }
        approx::assert_abs_diff_eq!(e.estimate(g).delta_mass_kg, 0.0, epsilon = 0.01);
    }

    #[test]
    fn nothing_is_learnt_on_the_ground_or_disarmed() {
        let (n, g) = (nominal(), 9.81);
        let mut e = PayloadEstimator::new(options(), 0.001);
        let low = EstimatorInput { z_m: 0.0, ..hover(0.0, Vector4::new(2.0, 0.0, 0.0, 0.0)) };
        let disarmed = EstimatorInput { produced: None, ..hover(0.0, Vector4::zeros()) };
        for _ in 0..1000 {
            e.update(&low, &n, &Estimate::default());
            e.update(&disarmed, &n, &Estimate::default());
        }
        assert_eq!(e.updates(), 0);
        assert_eq!(e.estimate(g), Estimate::default());
    }

    #[test]
    fn the_point_mass_inertia_is_the_parallel_axis_term() {
        let est = Estimate { delta_mass_kg: 0.5, delta_moment_kg_m: [0.5 * 0.3, 0.0] };
        let j = est.delta_inertia(1.41);
        approx::assert_abs_diff_eq!(j[(1, 1)], 0.5 * 0.09, epsilon = 1e-12);
        approx::assert_abs_diff_eq!(j[(2, 2)], 0.5 * 0.09, epsilon = 1e-12);
        approx::assert_abs_diff_eq!(j[(0, 0)], 0.0, epsilon = 1e-12);
        assert_eq!(Estimate { delta_mass_kg: -0.2, ..est }.delta_inertia(1.41), Matrix3::zeros());
    }
}
