//! Scalar building blocks of the control laws (MATH.md §6–§9): sliding surfaces (26)–(28),
//! the reaching law (21) with its state-dependent q and r, the chattering-suppressed law (41)
//! and the comparison law of [29].

use serde::{Deserialize, Serialize};

/// sgn with sgn(0) = 0.
pub fn sgn(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// |x|^p for x ≥ 0, with exact fast paths for the exponents the shipped gains use most
/// (1.5 and 0.5: a square root instead of `powf`, the control step's largest cost).
pub fn pow(x: f64, p: f64) -> f64 {
    if p == 1.5 {
        x * x.sqrt()
    } else if p == 0.5 {
        x.sqrt()
    } else if p == 1.0 {
        x
    } else {
        x.powf(p)
    }
}

/// sig^a(x) = |x|^a sgn(x) (0 at 0 for a > 0).
pub fn sig(x: f64, a: f64) -> f64 {
    if x == 0.0 { 0.0 } else { x.abs().powf(a) * sgn(x) }
}

/// Surface parameters of one channel: s = ė + c1 sig^α(e) + c2 φ(e).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SurfaceGains {
    /// c_{i1} > 0.
    pub c1: f64,
    /// α_i > 1.
    pub alpha: f64,
    /// c_{i2} > 0.
    pub c2: f64,
    /// 0 < β_i < 1.
    pub beta: f64,
    /// ε_i > 0: below |e| = ε the singular sig^β is replaced by a C¹ quadratic.
    pub eps: f64,
}

impl SurfaceGains {
    fn l1(&self) -> f64 {
        (2.0 - self.beta) * self.eps.powf(self.beta - 1.0)
    }
    fn l2(&self) -> f64 {
        (self.beta - 1.0) * self.eps.powf(self.beta - 2.0)
    }
    /// φ(e) of (26) with l1, l2 of (27).
    pub fn phi(&self, e: f64) -> f64 {
        if e.abs() >= self.eps { sig(e, self.beta) } else { self.l1() * e + self.l2() * sig(e, 2.0) }
    }
    /// φ'(e): bounded everywhere, so the surface is free of singularity.
    pub fn phi_prime(&self, e: f64) -> f64 {
        if e.abs() >= self.eps { self.beta * e.abs().powf(self.beta - 1.0) } else { self.l1() + 2.0 * self.l2() * e.abs() }
    }
    /// Sliding variable (28).
    pub fn s(&self, e: f64, e_dot: f64) -> f64 {
        e_dot + self.c1 * sig(e, self.alpha) + self.c2 * self.phi(e)
    }
    /// g(e) = ∂s/∂e, so that ṡ = ë + g(e) ė.
    pub fn g(&self, e: f64) -> f64 {
        self.c1 * self.alpha * e.abs().powf(self.alpha - 1.0) + self.c2 * self.phi_prime(e)
    }
    /// The blend coefficients (l1, l2) of φ below `eps`: constants of the gains, which
    /// [`crate::control::ftsmc::Controller`] computes once.
    pub fn blend(&self) -> (f64, f64) {
        (self.l1(), self.l2())
    }
    /// (s, g(e)) together with two `powf` instead of four (the control step's hot path);
    /// equal to [`Self::s`] and [`Self::g`] up to round-off.
    pub fn s_and_g(&self, e: f64, e_dot: f64) -> (f64, f64) {
        self.s_and_g_blended(e, e_dot, self.blend())
    }
    /// [`Self::s_and_g`] with the blend coefficients of [`Self::blend`] given.
    pub fn s_and_g_blended(&self, e: f64, e_dot: f64, (l1, l2): (f64, f64)) -> (f64, f64) {
        let a = e.abs();
        if a == 0.0 {
            return (e_dot, self.c2 * l1);
        }
        let pow_alpha = pow(a, self.alpha);
        let (phi, phi_prime) = if a >= self.eps {
            let pow_beta = pow(a, self.beta);
            (pow_beta * sgn(e), self.beta * pow_beta / a)
        } else {
            (l1 * e + l2 * e * a, l1 + 2.0 * l2 * a)
        };
        (e_dot + self.c1 * pow_alpha * sgn(e) + self.c2 * phi, self.c1 * self.alpha * pow_alpha / a + self.c2 * phi_prime)
    }
}

/// Exponent function of q(x) = |x|^{γ(x)}.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum QKind {
    /// γ(x) = (p+λ)/2 + ((p−λ)/2) sgn(|x|−1): p far from the origin, λ near it (reconstructed).
    #[default]
    Switching,
    /// γ ≡ p: the classical power rate.
    Power,
}

/// Coefficient function r(x).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RKind {
    /// r(x) = 1 / (μ + (1−μ) e^{−|x|}): 1 at the origin, 1/μ far away (reconstructed).
    #[default]
    Exponential,
    /// r ≡ 1.
    One,
}

/// Parameters of the reaching law (21) for one channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReachingGains {
    /// k1: gain of the variable-exponent term.
    pub k1: f64,
    /// k2: linear gain (the c-term of Lemma 2).
    pub k2: f64,
    /// k3: switching gain, must exceed the disturbance bound d̄.
    pub k3: f64,
    /// p > 1: far-field exponent.
    pub p: f64,
    /// λ ∈ (0, 1): near-field exponent.
    pub lambda: f64,
    /// μ ∈ (0, 1]: r(∞) = 1/μ.
    pub mu: f64,
    /// Exponent function.
    pub q_kind: QKind,
    /// Coefficient function.
    pub r_kind: RKind,
}

impl ReachingGains {
    /// The paper's Theorem-1 demo: k1=2, k2=6, k3=2, p=1.2, λ=0.2, μ=0.1.
    pub fn theorem1_demo() -> Self {
        Self { k1: 2.0, k2: 6.0, k3: 2.0, p: 1.2, lambda: 0.2, mu: 0.1, q_kind: QKind::Switching, r_kind: RKind::Exponential }
    }
    /// γ(x).
    pub fn gamma(&self, x: f64) -> f64 {
        match self.q_kind {
            QKind::Switching => (self.p + self.lambda) / 2.0 + (self.p - self.lambda) / 2.0 * sgn(x.abs() - 1.0),
            QKind::Power => self.p,
        }
    }
    /// q(x) = |x|^{γ(x)}, 0 at 0.
    pub fn q(&self, x: f64) -> f64 {
        if x == 0.0 { 0.0 } else { pow(x.abs(), self.gamma(x)) }
    }
    /// r(x).
    pub fn r(&self, x: f64) -> f64 {
        self.r_of_decay(|| (-x.abs()).exp())
    }
    /// r with e^{−|x|} given by `decay` (evaluated only when r needs it).
    #[inline]
    fn r_of_decay(&self, decay: impl FnOnce() -> f64) -> f64 {
        match self.r_kind {
            RKind::Exponential => 1.0 / (self.mu + (1.0 - self.mu) * decay()),
            RKind::One => 1.0,
        }
    }
    /// Right-hand side of (21) without the disturbance: −k1 q r sgn − k2 x − k3 sgn.
    pub fn rate(&self, x: f64) -> f64 {
        -self.k1 * self.q(x) * self.r(x) * sgn(x) - self.k2 * x - self.k3 * sgn(x)
    }
}

/// Parameters of the chattering-suppressed law (41).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ChatteringGains {
    /// ε_{i1}: width of tanh(s/ε1) that replaces k3 sgn(s).
    pub eps1: f64,
    /// l > 1: N1(∞).
    pub l: f64,
    /// 0 < o < 1: N1(0).
    pub o: f64,
    /// Coefficient in exp(−coef |s|^exp) (the prose flattens coefficient and exponent into one z1).
    pub n_coef: f64,
    /// Exponent in exp(−coef |s|^exp).
    pub n_exp: f64,
}

impl ChatteringGains {
    /// N1(s) = l + (o − l) exp(−coef |s|^exp).
    pub fn n1(&self, s: f64) -> f64 {
        let p = pow(s.abs(), self.n_exp);
        self.l + (self.o - self.l) * (-self.n_coef * p).exp()
    }
}

/// Parameters of the comparison law [29]: ṡ = −k1 |s|^{γ(s)} sgn(s) − k3 sgn(s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Ref29Gains {
    /// k1.
    pub k1: f64,
    /// k3.
    pub k3: f64,
    /// p.
    pub p: f64,
    /// λ.
    pub lambda: f64,
}

impl Ref29Gains {
    /// Desired ṡ.
    pub fn rate(&self, s: f64) -> f64 {
        let gamma = (self.p + self.lambda) / 2.0 + (self.p - self.lambda) / 2.0 * sgn(s.abs() - 1.0);
        let q = if s == 0.0 { 0.0 } else { s.abs().powf(gamma) };
        -self.k1 * q * sgn(s) - self.k3 * sgn(s)
    }
}

/// Which reaching part the FTSMC uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LawKind {
    /// (31): −k1 q r sgn − k2 s − k3 sgn.
    Plain,
    /// (41): −k1 N1 q r sgn − k2 s − k3 tanh(s/ε1).
    #[default]
    Chattering,
}

/// Everything one channel needs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ChannelGains {
    /// Sliding surface.
    pub surface: SurfaceGains,
    /// Reaching law.
    pub reaching: ReachingGains,
    /// Chattering suppression.
    pub chattering: ChatteringGains,
    /// Comparison law.
    pub ref29: Ref29Gains,
}

impl ChannelGains {
    /// Desired ṡ of the FTSMC for `law`.
    pub fn ftsmc_rate(&self, law: LawKind, s: f64) -> f64 {
        let r = &self.reaching;
        match law {
            LawKind::Plain => r.rate(s),
            LawKind::Chattering => {
                let c = &self.chattering;
                // With N1's exponent the plain |s| (n_coef = n_exp = 1, the shipped gains), N1
                // and r share one e^{−|s|}: the same bits, one `exp` fewer a channel and tick.
                let (n1, r_s) = if c.n_coef == 1.0 && c.n_exp == 1.0 {
                    let decay = (-s.abs()).exp();
                    (c.l + (c.o - c.l) * decay, r.r_of_decay(|| decay))
                } else {
                    (c.n1(s), r.r(s))
                };
                -r.k1 * n1 * r.q(s) * r_s * sgn(s) - r.k2 * s - r.k3 * (s / c.eps1).tanh()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn surface_is_c1_at_eps() {
        let g = SurfaceGains { c1: 2.0, alpha: 1.5, c2: 2.0, beta: 0.6, eps: 0.01 };
        let h = 1e-9;
        for e in [g.eps, -g.eps] {
            approx::assert_abs_diff_eq!(g.phi(e - h), g.phi(e + h), epsilon = 1e-6);
            approx::assert_abs_diff_eq!(g.phi_prime(e - h), g.phi_prime(e + h), epsilon = 1e-5);
        }
        assert_eq!(g.phi(0.0), 0.0);
        assert!(g.g(0.0).is_finite());
    }

    #[test]
    fn the_fused_surface_matches_s_and_g() {
        let g = SurfaceGains { c1: 2.0, alpha: 1.5, c2: 2.0, beta: 0.6, eps: 0.01 };
        for e in [-3.0, -0.5, -0.01, -0.004, 0.0, 1e-9, 0.003, 0.01, 0.2, 7.0] {
            let (s, gg) = g.s_and_g(e, 0.3);
            assert!(approx::abs_diff_eq!(s, g.s(e, 0.3), epsilon = 1e-12 * (1.0 + s.abs())), "s at {e}");
            assert!(approx::abs_diff_eq!(gg, g.g(e), epsilon = 1e-12 * (1.0 + gg.abs())), "g at {e}");
        }
    }

    #[test]
    fn q_is_continuous_at_one_and_q_r_dominates_the_power() {
        let r = ReachingGains::theorem1_demo();
        assert!(approx::abs_diff_eq!(r.q(1.0 - 1e-12), 1.0, epsilon = 1e-9) && approx::abs_diff_eq!(r.q(1.0 + 1e-12), 1.0, epsilon = 1e-9));
        for i in 1..2000 {
            let x = i as f64 * 0.01;
            assert!(r.q(x) * r.r(x) >= x.powf(r.p) * (1.0 - 1e-12), "x = {x}");
        }
    }

    #[test]
    fn the_shared_decay_gives_exactly_the_law_as_written() {
        let written = |g: &ChannelGains, s: f64| {
            let (r, c) = (&g.reaching, &g.chattering);
            -r.k1 * c.n1(s) * r.q(s) * r.r(s) * sgn(s) - r.k2 * s - r.k3 * (s / c.eps1).tanh()
        };
        let table_iii = crate::control::gains::table_iii_channel();
        let mut other_exponent = table_iii;
        other_exponent.chattering.n_exp = 2.0;
        let mut r_one = table_iii;
        r_one.reaching.r_kind = RKind::One;
        for g in [table_iii, other_exponent, r_one] {
            for k in -4000..4000 {
                let s = k as f64 * 1.37e-3;
                let (got, want) = (g.ftsmc_rate(LawKind::Chattering, s), written(&g, s));
                assert_eq!(got.to_bits(), want.to_bits(), "s = {s}: {got:e} against {want:e}");
            }
        }
    }

    #[test]
    fn n1_runs_from_o_to_l() {
        let c = ChatteringGains { eps1: 0.005, l: 1.5, o: 0.8, n_coef: 1.0, n_exp: 1.0 };
        assert_eq!(c.n1(0.0), 0.8);
        approx::assert_abs_diff_eq!(c.n1(100.0), 1.5, epsilon = 1e-12);
    }
}
