//! Available control authority index (MATH.md §13; Du, Quan, Yang, Cai).
//!
//! The attainable wrench set of the live motors, Ω = {B u : u ∈ [0,1]^m} (plus the constant
//! wrench of stuck motors), is a zonotope. Its facets have normals ξ orthogonal to three
//! linearly independent columns of B; along ξ the zonotope spans [h⁻(ξ), h⁺(ξ)] with
//! h± = Σ max/min(0, ξ·b_j). ACAI is the smallest distance from the hover wrench w_h to any
//! facet, negative when w_h lies outside: ACAI > 0 means hover is attainable with margin.
//! Cost: C(m, 3) facets, fine at run time for m ≤ 64.

use crate::alloc::MotorHealth;
use mrfa_shared::model::ArrayModel;
use nalgebra::{Matrix3, Vector4};

/// ACAI of the columns `b` (each a wrench per unit PWM) about the wrench `w_h`. Returns None
/// when no three columns are independent (nothing can be controlled).
pub fn acai_of(columns: &[Vector4<f64>], w_h: &Vector4<f64>) -> Option<f64> {
    let m = columns.len();
    let scale = columns.iter().map(|c| c.norm()).fold(0.0, f64::max).max(1e-300);
    let mut best: Option<f64> = None;
    for i in 0..m {
        for j in (i + 1)..m {
            for k in (j + 1)..m {
                let Some(xi) = normal_to(&columns[i], &columns[j], &columns[k], scale) else {
                    continue;
                };
                let (mut hp, mut hm) = (0.0, 0.0);
                for c in columns {
                    let p = xi.dot(c);
                    if p > 0.0 {
                        hp += p;
                    } else {
                        hm += p;
                    }
                }
                let proj = xi.dot(w_h);
                let d = (hp - proj).min(proj - hm);
                best = Some(best.map_or(d, |b: f64| b.min(d)));
            }
        }
    }
    best
}

/// Unit vector orthogonal to three 4-vectors (generalised cross product), None if dependent.
fn normal_to(a: &Vector4<f64>, b: &Vector4<f64>, c: &Vector4<f64>, scale: f64) -> Option<Vector4<f64>> {
    let minor = |skip: usize| {
        let rows: Vec<usize> = (0..4).filter(|&r| r != skip).collect();
        Matrix3::from_fn(|r, col| [a, b, c][col][rows[r]]).determinant()
    };
    let n = Vector4::new(minor(0), -minor(1), minor(2), -minor(3));
    let norm = n.norm();
    if norm <= 1e-9 * scale.powi(3) { None } else { Some(n / norm) }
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
