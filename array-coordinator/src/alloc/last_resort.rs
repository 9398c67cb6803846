//! Tier 3 of the bounded allocation, the exact last resort: the wrench closest to the request
//! in priority order (lexicographic goal programming by a bounded-variable simplex), then the
//! minimum-norm u attaining it (a primal active-set method).

use super::{PRIORITY, to_v4};
use nalgebra::{DMatrix, DVector, Matrix4, Vector4};

/// The closest attainable wrench and a u in the box attaining it.
pub(super) struct Achieved {
    pub(super) target: Vector4<f64>,
    pub(super) u: DVector<f64>,
}

/// Lexicographic L1 goal programming: for each priority level in turn, minimise the absolute
/// wrench error of that level's rows over the box, keeping the errors already reached at
/// earlier levels. Bounded-variable primal simplex with 4 rows; exact (vertex solutions).
pub(super) fn lexicographic_lp(b: &DMatrix<f64>, w: &Vector4<f64>) -> Achieved {
    let m = b.ncols();
    // Variables: u_0..u_{m-1} in [0,1], then s+_r, s-_r for r = 0..3 (>= 0).
    let nvar = m + 8;
    let col = |j: usize| -> Vector4<f64> {
        if j < m {
            Vector4::from_iterator(b.column(j).iter().copied())
        } else {
            let r = (j - m) / 2;
            let mut e = Vector4::zeros();
            e[r] = if (j - m).is_multiple_of(2) { 1.0 } else { -1.0 };
            e
        }
    };
    let mut lb = vec![0.0; nvar];
    let mut ub = vec![f64::INFINITY; nvar];
    ub[..m].iter_mut().for_each(|x| *x = 1.0);
    let mut x = vec![0.0; nvar];
    let mut basis = [0usize; 4];
    for r in 0..4 {
        let j = if w[r] >= 0.0 { m + 2 * r } else { m + 2 * r + 1 };
        basis[r] = j;
        x[j] = w[r].abs();
    }
    let scale = 1.0 + w.amax() + b.amax();
    for level in PRIORITY {
        let mut cost = vec![0.0; nvar];
        for &r in level {
            cost[m + 2 * r] = 1.0;
            cost[m + 2 * r + 1] = 1.0;
        }
        simplex(&col, &cost, &lb, &ub, &mut x, &mut basis, w, scale);
        // Freeze this level's slacks at the values reached.
        for &r in level {
            for j in [m + 2 * r, m + 2 * r + 1] {
                lb[j] = x[j];
                ub[j] = x[j];
            }
        }
    }
    let u = DVector::from_iterator(m, x[..m].iter().map(|v| v.clamp(0.0, 1.0)));
    let target = to_v4(&(b * &u));
    Achieved { target, u }
}

// One function (~90 lines): the bounded simplex is one algorithm whose phases share the
// basis and tableau state; split, each part would take all of it.
#[allow(clippy::too_many_arguments)]
fn simplex(
    col: &dyn Fn(usize) -> Vector4<f64>,
    cost: &[f64],
    lb: &[f64],
    ub: &[f64],
    x: &mut [f64],
    basis: &mut [usize; 4],
    rhs: &Vector4<f64>,
    scale: f64,
) {
    let nvar = x.len();
    let tol = 1e-11 * scale;
    let mut degenerate_run = 0usize;
    for _iter in 0..(50 * nvar + 200) {
        let bmat = Matrix4::from_columns(&[col(basis[0]), col(basis[1]), col(basis[2]), col(basis[3])]);
        let Some(binv) = bmat.try_inverse() else {
            return;
        };
        // Recompute basic values from the nonbasic ones (keeps round-off from accumulating).
        let mut r = *rhs;
        for (j, &xj) in x.iter().enumerate() {
            if xj != 0.0 && !basis.contains(&j) {
                r -= col(j) * xj;
            }
        }
        let xb = binv * r;
        for (k, &j) in basis.iter().enumerate() {
            x[j] = xb[k];
        }
        let cb = Vector4::new(cost[basis[0]], cost[basis[1]], cost[basis[2]], cost[basis[3]]);
        let y = binv.transpose() * cb;
        // Pricing: Dantzig, or Bland (lowest index) after a run of degenerate pivots.
        let bland = degenerate_run > 20;
        let mut enter: Option<(usize, f64, f64)> = None; // (j, direction, |d|)
        for j in 0..nvar {
            if basis.contains(&j) || lb[j] == ub[j] {
                continue;
            }
            let d = cost[j] - y.dot(&col(j));
            let dir = if (x[j] - lb[j]).abs() <= tol && d < -1e-12 {
                1.0
            } else if (ub[j] - x[j]).abs() <= tol && d > 1e-12 {
                -1.0
            } else {
                continue;
            };
            if bland {
                enter = Some((j, dir, d.abs()));
                break;
            }
            if enter.is_none_or(|(_, _, best)| d.abs() > best) {
                enter = Some((j, dir, d.abs()));
            }
        }
        let Some((j, dir, _)) = enter else { return };
        let dcol = binv * col(j);
        // Ratio test: how far x_j can move in `dir` before a basic variable or x_j hits a bound.
        let mut theta = ub[j] - lb[j];
        let mut leave: Option<(usize, f64)> = None;
        // A pivot on a round-off entry (1e-14 where the exact value is 0) makes the basis
        // near-singular and the next solve garbage: such entries count as zero.
        let pivot_tol = 1e-9 * (1.0 + dcol.amax());
        for k in 0..4 {
            let rate = -dir * dcol[k];
            let bj = basis[k];
            let limit = if rate < -pivot_tol {
                (x[bj] - lb[bj]) / -rate
            } else if rate > pivot_tol {
                (ub[bj] - x[bj]) / rate
            } else {
                continue;
            };
            let limit = limit.max(0.0);
            // Under Bland's rule ties must go to the lowest variable index, or degenerate pivots
            // can cycle until the iteration cap and return a non-optimal vertex.
            let tie = (limit - theta).abs() <= tol && leave.is_some_and(|(kk, _)| bj < basis[kk]);
            if limit < theta - if bland { tol } else { 0.0 } || (bland && tie) {
                theta = limit;
                leave = Some((k, if rate < 0.0 { lb[bj] } else { ub[bj] }));
            }
        }
        if !theta.is_finite() {
            return; // unbounded ray: cannot happen with non-negative costs on slacks
        }
        degenerate_run = if theta <= tol { degenerate_run + 1 } else { 0 };
        x[j] += dir * theta;
        if let Some((k, bound)) = leave {
            let out = basis[k];
            x[out] = bound;
            basis[k] = j;
        }
    }
}

/// Minimum-norm u with B u = target inside the box, by a primal active-set method started at
/// the feasible `u` (bound-active variables are fixed; the free ones take the minimum-norm
/// solution of the remaining equality, found with a pseudo-inverse so rank-deficient free sets
/// are fine). Always returns a feasible point; it is optimal unless the iteration cap hits a
/// degenerate cycle.
pub(super) fn min_norm_active_set(b: &DMatrix<f64>, target: &Vector4<f64>, mut u: DVector<f64>) -> DVector<f64> {
    let m = b.ncols();
    let at_bound = |v: f64| v <= 1e-12 || v >= 1.0 - 1e-12;
    let mut fixed: Vec<bool> = u.iter().map(|&v| at_bound(v)).collect();
    for _ in 0..(4 * m + 50) {
        let free: Vec<usize> = (0..m).filter(|&i| !fixed[i]).collect();
        let mut r = *target;
        for i in (0..m).filter(|&i| fixed[i]) {
            r -= b.fixed_view::<4, 1>(0, i) * u[i];
        }
        let mut gram = Matrix4::zeros();
        for &i in &free {
            let c = b.fixed_view::<4, 1>(0, i);
            gram += c * c.transpose();
        }
        let lambda = pinv_sym4(&gram) * r;
        let step: Vec<f64> = free.iter().map(|&i| b.fixed_view::<4, 1>(0, i).dot(&lambda) - u[i]).collect();
        let step_norm = step.iter().map(|s| s * s).sum::<f64>().sqrt();
        if step_norm <= 1e-13 {
            // Multipliers of the fixed variables: at 0 need bᵀλ ≤ 0, at 1 need bᵀλ ≥ 1.
            let worst = (0..m)
                .filter(|&i| fixed[i])
                .map(|i| {
                    let g = b.fixed_view::<4, 1>(0, i).dot(&lambda);
                    let violation = if u[i] <= 0.5 { g } else { 1.0 - g };
                    (i, violation)
                })
                .filter(|&(_, v)| v > 1e-10)
                .max_by(|a, b| a.1.total_cmp(&b.1));
            match worst {
                Some((i, _)) => fixed[i] = false,
                None => break,
            }
            continue;
        }
        let mut alpha: f64 = 1.0;
        let mut blocking = None;
        for (k, &i) in free.iter().enumerate() {
            let s = step[k];
            let limit = if s < 0.0 {
                u[i] / -s
            } else if s > 0.0 {
                (1.0 - u[i]) / s
            } else {
                continue;
            };
            if limit < alpha {
                alpha = limit.max(0.0);
                blocking = Some(i);
            }
        }
        for (k, &i) in free.iter().enumerate() {
            u[i] = (u[i] + alpha * step[k]).clamp(0.0, 1.0);
        }
        if let Some(i) = blocking {
            u[i] = if step[free.iter().position(|&f| f == i).unwrap()] < 0.0 { 0.0 } else { 1.0 };
            fixed[i] = true;
        }
    }
    u
}

/// Moore–Penrose pseudo-inverse of a symmetric positive semi-definite 4×4 matrix.
fn pinv_sym4(a: &Matrix4<f64>) -> Matrix4<f64> {
    let eig = a.symmetric_eigen();
    let max = eig.eigenvalues.amax();
    let tol = max * 1e-12;
    let mut inv = Matrix4::zeros();
    for k in 0..4 {
        let ev = eig.eigenvalues[k];
        if ev > tol && ev > 0.0 {
            let v = eig.eigenvectors.column(k);
            inv += v * v.transpose() / ev;
        }
    }
    inv
}
