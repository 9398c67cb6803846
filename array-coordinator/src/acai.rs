//! Available control authority index (MATH.md §13; Du, Quan, Yang, Cai).
//!
//! The attainable wrench set of the live motors, Ω = {B u : u ∈ [0,1]^m} (plus the constant
//! wrench of stuck motors), is a zonotope. Its facets have normals ξ orthogonal to three
//! linearly independent columns of B; along ξ the zonotope spans [h⁻(ξ), h⁺(ξ)] with
//! h± = Σ max/min(0, ξ·b_j). ACAI is the smallest distance from the hover wrench w_h to any
//! facet, negative when w_h lies outside: ACAI > 0 means hover is attainable with margin.
//!
//! Cost: C(m, 3) facets, each summed over the m columns, so O(m⁴): 41 664 facets × 64 columns
//! at m = 64, run on the leader's tick whenever its model changes. Two things keep that short:
//! h⁺ − h⁻ = Σ |ξ·b_j| and h⁺ + h⁻ = ξ·Σ b_j, so a facet needs only the branch-free sum of
//! |ξ·b_j| (over the columns stored by coordinate, four partial sums); and the normal of
//! (b_i, b_j, b_k) comes from the six 2 × 2 minors of (b_i, b_j), made once per pair, with
//! nothing allocated per facet.

use crate::alloc::MotorHealth;
use mrfa_shared::model::ArrayModel;
use nalgebra::Vector4;

/// The six 2 × 2 minors of two 4-vectors a, b: m_rs = a_r b_s − a_s b_r.
struct PairMinors {
    m01: f64,
    m02: f64,
    m03: f64,
    m12: f64,
    m13: f64,
    m23: f64,
}

impl PairMinors {
    fn of(a: &Vector4<f64>, b: &Vector4<f64>) -> Self {
        let m = |r: usize, s: usize| a[r] * b[s] - a[s] * b[r];
        Self { m01: m(0, 1), m02: m(0, 2), m03: m(0, 3), m12: m(1, 2), m13: m(1, 3), m23: m(2, 3) }
    }

    /// Unit vector orthogonal to a, b and `c` (the generalised cross product: the 3 × 3 minors
    /// of [a b c], each expanded along c), None when the three are dependent (its norm at most
    /// `tiny`).
    fn normal_with(&self, c: &Vector4<f64>, tiny: f64) -> Option<Vector4<f64>> {
        let minor0 = c[1] * self.m23 - c[2] * self.m13 + c[3] * self.m12;
        let minor1 = c[0] * self.m23 - c[2] * self.m03 + c[3] * self.m02;
        let minor2 = c[0] * self.m13 - c[1] * self.m03 + c[3] * self.m01;
        let minor3 = c[0] * self.m12 - c[1] * self.m02 + c[2] * self.m01;
        let n = Vector4::new(minor0, -minor1, minor2, -minor3);
        let norm = n.norm();
        if norm <= tiny { None } else { Some(n / norm) }
    }
}

/// The columns by coordinate, for the sums over all columns of one facet.
struct ByCoordinate([Vec<f64>; 4]);

impl ByCoordinate {
    fn of(columns: &[Vector4<f64>]) -> Self {
        Self(std::array::from_fn(|r| columns.iter().map(|c| c[r]).collect()))
    }

    /// Σ_j |ξ·b_j|, in four partial sums (independent chains the compiler can pair up).
    fn spread(&self, xi: &Vector4<f64>) -> f64 {
        let [x0, x1, x2, x3] = &self.0;
        let (a, b, c, d) = (xi[0], xi[1], xi[2], xi[3]);
        let mut acc = [0.0f64; 4];
        let m = x0.len();
        let whole = m - m % 4;
        for t in (0..whole).step_by(4) {
            for (l, s) in acc.iter_mut().enumerate() {
                let u = t + l;
                *s += (a * x0[u] + b * x1[u] + c * x2[u] + d * x3[u]).abs();
            }
        }
        for u in whole..m {
            acc[0] += (a * x0[u] + b * x1[u] + c * x2[u] + d * x3[u]).abs();
        }
        (acc[0] + acc[1]) + (acc[2] + acc[3])
    }
}

/// ACAI of the columns `b` (each a wrench per unit PWM) about the wrench `w_h`. Returns None
/// when no three columns are independent (nothing can be controlled).
pub fn acai_of(columns: &[Vector4<f64>], w_h: &Vector4<f64>) -> Option<f64> {
    let m = columns.len();
    let scale = columns.iter().map(|c| c.norm()).fold(0.0, f64::max).max(1e-300);
    let tiny = 1e-9 * scale.powi(3);
    let by_coordinate = ByCoordinate::of(columns);
    let sum: Vector4<f64> = columns.iter().sum();
    let mut best: Option<f64> = None;
    for i in 0..m {
        for j in (i + 1)..m {
            let pair = PairMinors::of(&columns[i], &columns[j]);
            for c in &columns[j + 1..] {
                let Some(xi) = pair.normal_with(c, tiny) else {
                    continue;
                };
                let (spread, centre) = (by_coordinate.spread(&xi), xi.dot(&sum));
                let (h_plus, h_minus) = (0.5 * (centre + spread), 0.5 * (centre - spread));
                let proj = xi.dot(w_h);
                let d = (h_plus - proj).min(proj - h_minus);
                best = Some(best.map_or(d, |b: f64| b.min(d)));
            }
        }
    }
    best
}

/// ACAI of `model` with the motors' `health` (model order): dead motors drop out, degraded
/// ones are scaled, stuck ones shift the hover wrench. Works for any rank (a rank-3 set gives
/// ACAI ≤ 0).
pub fn acai(model: &ArrayModel, health: &[MotorHealth]) -> Option<f64> {
    let eff = model.effectiveness();
    let mut w_h = model.hover_motor_wrench();
    let mut cols = Vec::with_capacity(eff.ncols());
    for (j, h) in health.iter().enumerate() {
        let c = Vector4::from_iterator(eff.column(j).iter().copied());
        match *h {
            MotorHealth::Healthy => cols.push(c),
            MotorHealth::Degraded(eta) => cols.push(c * eta),
            MotorHealth::Stuck(u) => w_h -= c * u,
            MotorHealth::Dead => {}
        }
    }
    acai_of(&cols, &w_h)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;
    use proptest::prelude::*;

    /// The definition, term by term: the normal from four 3 × 3 determinants, h± as the sums
    /// of the positive and the negative projections (the implementation before 2026-12-21).
    fn acai_by_definition(columns: &[Vector4<f64>], w_h: &Vector4<f64>) -> Option<f64> {
        let scale = columns.iter().map(|c| c.norm()).fold(0.0, f64::max).max(1e-300);
        let mut best: Option<f64> = None;
        let m = columns.len();
        for i in 0..m {
            for j in (i + 1)..m {
                for k in (j + 1)..m {
                    let (a, b, c) = (&columns[i], &columns[j], &columns[k]);
                    let minor = |skip: usize| {
                        let rows: Vec<usize> = (0..4).filter(|&r| r != skip).collect();
                        Matrix3::from_fn(|r, col| [a, b, c][col][rows[r]]).determinant()
                    };
                    let n = Vector4::new(minor(0), -minor(1), minor(2), -minor(3));
                    if n.norm() <= 1e-9 * scale.powi(3) {
                        continue;
                    }
                    let xi = n / n.norm();
                    let hp: f64 = columns.iter().map(|c| xi.dot(c).max(0.0)).sum();
                    let hm: f64 = columns.iter().map(|c| xi.dot(c).min(0.0)).sum();
                    let proj = xi.dot(w_h);
                    let d = (hp - proj).min(proj - hm);
                    best = Some(best.map_or(d, |b: f64| b.min(d)));
                }
            }
        }
        best
    }

    fn column() -> impl Strategy<Value = Vector4<f64>> {
        (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64).prop_map(|(a, b, c, d)| Vector4::new(a, b, c, d))
    }

    proptest! {
        #[test]
        fn matches_the_definition(columns in prop::collection::vec(column(), 3..14), w in column()) {
            let (fast, slow) = (acai_of(&columns, &w), acai_by_definition(&columns, &w));
            prop_assert_eq!(fast.is_some(), slow.is_some());
            if let (Some(f), Some(s)) = (fast, slow) {
                // Two roundings of one formula: a near-dependent triple (a normal of tiny norm)
                // amplifies them, hence not 1e-15.
                prop_assert!((f - s).abs() <= 1e-9 * (1.0 + s.abs()), "fast {} vs definition {}", f, s);
            }
        }
    }

    #[test]
    fn dependent_columns_have_no_facet() {
        let c = Vector4::new(1.0, 0.2, -0.3, 0.01);
        assert_eq!(acai_of(&[c, c * 2.0, c * -0.5, c * 3.0], &Vector4::zeros()), None);
    }
}
