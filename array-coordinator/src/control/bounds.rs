//! Settling-time bounds (MATH.md §6–§7, §9): Lemma 1 (15), Lemma 2 (18) with the optimal or
//! the split-at-1 variant, the reaching-law bound (22), residual sets (16)/(19), Lemma 3's δ.

use super::laws::ReachingGains;
use serde::{Deserialize, Serialize};

/// How the Lemma-2 settling-time integral is split (the reconstructed, uncertain part).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SplitVariant {
    /// At ϱ* where b ϱ^β = a ϱ^α (reproduces the paper's 1.489 s).
    #[default]
    Optimal,
    /// At V = 1 (reduces to Lemma 1 as c → 0).
    AtOne,
}

/// Lemma 1 (15): T_max = 1/(aΔ(α−1)) + 1/(bΔ(1−β)).
pub fn lemma1_tmax(a: f64, b: f64, alpha: f64, beta: f64, delta: f64) -> f64 {
    1.0 / (a * delta * (alpha - 1.0)) + 1.0 / (b * delta * (1.0 - beta))
}

/// Lemma 2 (18): V̇ ≤ −aV^α − bV^β − cV (+ρ).
pub fn lemma2_tmax(a: f64, b: f64, c: f64, alpha: f64, beta: f64, delta: f64, split: SplitVariant) -> f64 {
    match split {
        SplitVariant::Optimal => {
            let rho_star = (b / a).powf(1.0 / (alpha - beta));
            let kappa = c / b * rho_star.powf(1.0 - beta);
            (alpha - beta) / (delta * c * (1.0 - beta) * (alpha - 1.0)) * (1.0 + kappa).ln()
        }
        SplitVariant::AtOne => ((1.0 + c / b).ln() / (c * (1.0 - beta)) + (1.0 + c / a).ln() / (c * (alpha - 1.0))) / delta,
    }
}

/// Lemma-2 coefficients of the reaching law (21) with V = x²/2:
/// a = k1 2^{(p+1)/2}, b = √2 (k3 − d̄), c = 2 k2, α = (p+1)/2, β = 1/2.
pub fn reaching_coefficients(g: &ReachingGains, d_bar: f64) -> (f64, f64, f64, f64, f64) {
    let alpha = (g.p + 1.0) / 2.0;
    (g.k1 * 2f64.powf(alpha), 2f64.sqrt() * (g.k3 - d_bar), 2.0 * g.k2, alpha, 0.5)
}

/// The bound (22) of the reaching law (21) through Lemma 2.
pub fn reaching_tmax(g: &ReachingGains, d_bar: f64, delta: f64, split: SplitVariant) -> f64 {
    let (a, b, c, alpha, beta) = reaching_coefficients(g, d_bar);
    lemma2_tmax(a, b, c, alpha, beta, delta, split)
}

/// Closed form of (22): p/(Δ k2 (p−1)) ln(1 + k2/(k3−d̄) ((k3−d̄)/k1)^{1/p}).
pub fn reaching_tmax_closed_form(g: &ReachingGains, d_bar: f64, delta: f64) -> f64 {
    let net = g.k3 - d_bar;
    g.p / (delta * g.k2 * (g.p - 1.0)) * (1.0 + g.k2 / net * (net / g.k1).powf(1.0 / g.p)).ln()
}

/// Lemma 2's residual set (19): V ≤ min{ρ/((1−Δ)c), (ρ/((1−Δ)b))^{1/β}, (ρ/((1−Δ)a))^{1/α}}.
pub fn lemma2_residual(a: f64, b: f64, c: f64, alpha: f64, beta: f64, rho: f64, delta: f64) -> f64 {
    let k = rho / (1.0 - delta);
    (k / c).min((k / b).powf(1.0 / beta)).min((k / a).powf(1.0 / alpha))
}

/// Lemma 3's δ: the root of δ = e^{−(δ+1)} (≈ 0.2785), by Newton's method.
pub fn lemma3_delta() -> f64 {
    let mut d: f64 = 0.3;
    for _ in 0..50 {
        let f = d - (-(d + 1.0)).exp();
        let df = 1.0 + (-(d + 1.0)).exp();
        d -= f / df;
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn optimal_split_bound_equals_the_closed_form() {
        let g = ReachingGains::theorem1_demo();
        for delta in [1.0, 0.99, 0.9] {
            let a = reaching_tmax(&g, 1.0, delta, SplitVariant::Optimal);
            let b = reaching_tmax_closed_form(&g, 1.0, delta);
            assert!(approx::abs_diff_eq!(a, b, epsilon = 1e-12), "{a} vs {b}");
        }
    }
}
