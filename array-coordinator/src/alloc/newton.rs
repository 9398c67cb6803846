//! Tier 2 of the bounded allocation: a semismooth Newton method on the 4-dimensional dual.

use nalgebra::{DMatrix, DVector, Matrix4, Vector4};

/// ∫₀ᵗ clamp(s, 0, 1) ds: the dual's per-motor term.
fn phi(t: f64) -> f64 {
    if t <= 0.0 {
        0.0
    } else if t < 1.0 {
        0.5 * t * t
    } else {
        t - 0.5
    }
}

/// Semismooth Newton on the concave dual D(ν) = νᵀw − Σ φ(bᵢᵀν) of
/// min ½‖u‖² s.t. B u = w, 0 ≤ u ≤ 1. Returns u = clamp(Bᵀν) when B u = w to `tol`.
pub(super) fn dual_newton(b: &DMatrix<f64>, w: &Vector4<f64>, mut nu: Vector4<f64>, tol: f64) -> Option<DVector<f64>> {
    const MAX_ITERS: usize = 40;
    let m = b.ncols();
    let mut t = DVector::zeros(m);
    let eval = |nu: &Vector4<f64>, t: &mut DVector<f64>| -> f64 {
        b.tr_mul_to(&DVector::from_column_slice(nu.as_slice()), t);
        nu.dot(w) - t.iter().map(|&x| phi(x)).sum::<f64>()
    };
    let mut d = eval(&nu, &mut t);
    for _ in 0..MAX_ITERS {
        let mut produced = Vector4::zeros();
        let mut hess = Matrix4::zeros();
        for j in 0..m {
            let col = b.fixed_view::<4, 1>(0, j);
            let tj = t[j];
            produced += col * tj.clamp(0.0, 1.0);
            if tj > 0.0 && tj < 1.0 {
                hess += col * col.transpose();
            }
        }
        let grad = w - produced;
        if grad.norm() <= tol {
            return Some(t.map(|x| x.clamp(0.0, 1.0)));
        }
        // A tiny ridge keeps the step defined when fewer than four motors are free.
        let ridge = 1e-12 * (1.0 + hess.trace());
        let step = (hess + Matrix4::identity() * ridge).try_inverse()? * grad;
        let slope = grad.dot(&step);
        let mut alpha = 1.0;
        loop {
            let trial = nu + step * alpha;
            let dt = eval(&trial, &mut t);
            if dt >= d + 1e-4 * alpha * slope {
                nu = trial;
                d = dt;
                break;
            }
            alpha *= 0.5;
            if alpha < 1e-10 {
                return None;
            }
        }
        if !nu.iter().all(|x| x.is_finite()) || nu.norm() > 1e12 {
            return None;
        }
    }
    None
}
