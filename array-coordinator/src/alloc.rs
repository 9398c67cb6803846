//! Control allocation (MATH.md (10)–(12) and §13).
//!
//! * [`Allocator::unbounded`]: the paper's minimum-energy pseudo-inverse (12) on the live
//!   columns, u = Bᵀ (B Bᵀ)⁻¹ w.
//! * [`Allocator::bounded`]: min ½‖u‖² s.t. B u = w, 0 ≤ u ≤ 1, in three tiers:
//!   1. (12) itself when it lies in the box (returned bit-for-bit, so the paper is untouched);
//!   2. a semismooth Newton method on the 4-dimensional dual, u = clamp(Bᵀν) (fast, exact at
//!      convergence; what runs in ordinary saturation);
//!   3. the exact last resort: a lexicographic bounded-variable simplex that finds the wrench
//!      closest to the request in the **priority order roll and pitch first, then thrust,
//!      yaw last** (PX4's desaturation order), followed by a primal active-set QP for the
//!      minimum-norm u attaining it. It finds a feasible u whenever one exists (MATH.md §15:
//!      the MRFA-1 #2+#6 corner hover).
//!
//! Failed actuators (MATH.md §13): a dead motor's column is dropped (its mass stays in the
//! model), a stuck motor's contribution moves to the right-hand side, a degraded motor's
//! column is scaled by η.

use mrfa_shared::model::{AXIS_NAMES, ArrayModel, rank_and_weakest_axis};
use nalgebra::{DMatrix, DVector, Matrix4, Vector4};
use serde::Serialize;

pub use crate::health::MotorHealth;

/// Why an allocator cannot be prepared.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum AllocError {
    /// The live, non-stuck columns have rank < 4.
    #[error("live motors span rank {rank} < 4: the {lost_axis} is lost")]
    RankDeficient {
        /// Rank of the live columns.
        rank: usize,
        /// The axis that is lost.
        lost_axis: &'static str,
    },
    /// A health entry is out of range.
    #[error("motor {index}: {what}")]
    BadHealth {
        /// Column index.
        index: usize,
        /// What is wrong.
        what: &'static str,
    },
    /// The health vector does not match the model.
    #[error("health has {got} entries, the model {expected}")]
    LengthMismatch {
        /// Model size.
        expected: usize,
        /// Given size.
        got: usize,
    },
}

/// Which tier produced an allocation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// The pseudo-inverse (12).
    PseudoInverse,
    /// The dual semismooth Newton method.
    DualNewton,
    /// Lexicographic simplex + active-set QP.
    ExactFallback,
}

/// The result of one allocation.
#[derive(Debug, Clone, PartialEq)]
pub struct Allocation {
    /// PWM per module, in model (ascending id) order; dead motors 0, stuck ones their value.
    pub u: DVector<f64>,
    /// Requested minus produced motor wrench [N, N m, N m, N m].
    pub unattained: Vector4<f64>,
    /// True when (12) lay outside [0, 1]ⁿ.
    pub saturated: bool,
    /// Tier that produced `u`.
    pub method: Method,
}

impl Default for Allocation {
    fn default() -> Self {
        Self { u: DVector::zeros(0), unattained: Vector4::zeros(), saturated: false, method: Method::PseudoInverse }
    }
}

/// Buffers [`Allocator::bounded_into`] reuses from call to call, so that an allocation inside
/// the box allocates no heap memory once they have their size.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    u_live: DVector<f64>,
    produced: DVector<f64>,
}

/// Priority levels when the wrench is not attainable (rows of [T_z, τ_x, τ_y, τ_z]).
pub const PRIORITY: [&[usize]; 3] = [&[1, 2], &[0], &[3]];

/// An allocator prepared for one model and one health vector.
#[derive(Debug, Clone)]
pub struct Allocator {
    live: Vec<usize>,
    /// Effectiveness of the live motors (4 × live), scaled by η.
    b_live: DMatrix<f64>,
    /// (B Bᵀ)⁻¹ of the live columns; None when they span rank < 4 (best-effort allocator:
    /// every allocation goes through the exact tier, which gives up the lost axis).
    gram_inv: Option<Matrix4<f64>>,
    /// Wrench of stuck motors.
    stuck_wrench: Vector4<f64>,
    /// Fixed u of non-live motors (0 dead, value stuck).
    fixed_u: DVector<f64>,
}

fn to_v4(v: &DVector<f64>) -> Vector4<f64> {
    Vector4::new(v[0], v[1], v[2], v[3])
}

impl Allocator {
    /// Prepares the allocator for `model` with every motor healthy.
    pub fn healthy(model: &ArrayModel) -> Result<Self, AllocError> {
        Self::new(model, &vec![MotorHealth::Healthy; model.len()])
    }

    /// Prepares the allocator for `model` and the motors' `health` (model order).
    pub fn new(model: &ArrayModel, health: &[MotorHealth]) -> Result<Self, AllocError> {
        Self::from_effectiveness(&model.effectiveness(), health)
    }

    /// Prepares the allocator from an effectiveness matrix P B_e1 (4×n).
    pub fn from_effectiveness(eff: &DMatrix<f64>, health: &[MotorHealth]) -> Result<Self, AllocError> {
        Self::prepare(eff, health, false)
    }

    /// Like [`Allocator::new`], but also for live motors of rank < 4: the lost axis is given
    /// up (in the priority order) instead of refusing. The coordinator uses it after losses
    /// that cost yaw, to keep thrust, roll and pitch while it lands (MATH.md §15).
    pub fn best_effort(model: &ArrayModel, health: &[MotorHealth]) -> Result<Self, AllocError> {
        Self::prepare(&model.effectiveness(), health, true)
    }

    /// True when the live motors span all four axes.
    pub fn full_rank(&self) -> bool {
        self.gram_inv.is_some()
    }

    fn prepare(eff: &DMatrix<f64>, health: &[MotorHealth], allow_rank_deficient: bool) -> Result<Self, AllocError> {
        let n = eff.ncols();
        if health.len() != n {
            return Err(AllocError::LengthMismatch { expected: n, got: health.len() });
        }
        let mut live = Vec::with_capacity(n);
        let mut scale = Vec::with_capacity(n);
        let mut stuck_wrench = Vector4::zeros();
        let mut fixed_u = DVector::zeros(n);
        for (i, h) in health.iter().enumerate() {
            match *h {
                MotorHealth::Healthy => {
                    live.push(i);
                    scale.push(1.0);
                }
                MotorHealth::Degraded(eta) => {
                    if !(eta.is_finite() && eta > 0.0 && eta <= 1.0) {
                        return Err(AllocError::BadHealth { index: i, what: "degradation factor must be in (0, 1]" });
                    }
                    live.push(i);
                    scale.push(eta);
                }
                MotorHealth::Dead => {}
                MotorHealth::Stuck(u) => {
                    if !(u.is_finite() && (0.0..=1.0).contains(&u)) {
                        return Err(AllocError::BadHealth { index: i, what: "stuck value must be in [0, 1]" });
                    }
                    fixed_u[i] = u;
                    stuck_wrench += Vector4::from_iterator(eff.column(i).iter().copied()) * u;
                }
            }
        }
        let b_live = DMatrix::from_fn(4, live.len(), |r, j| eff[(r, live[j])] * scale[j]);
        let (rank, lost_axis) = if live.len() < 4 { (live.len(), AXIS_NAMES[3]) } else { rank_and_weakest_axis(&b_live) };
        let gram = &b_live * b_live.transpose();
        let gram = Matrix4::from_iterator(gram.iter().copied());
        let gram_inv = if rank < 4 { None } else { gram.try_inverse() };
        if gram_inv.is_none() && (!allow_rank_deficient || live.is_empty()) {
            return Err(AllocError::RankDeficient { rank: rank.min(3), lost_axis });
        }
        Ok(Self { live, b_live, gram_inv, stuck_wrench, fixed_u })
    }

    /// Indices (model order) of the motors the allocator drives.
    pub fn live(&self) -> &[usize] {
        &self.live
    }

    /// Effectiveness of the live motors (4 × live).
    pub fn live_effectiveness(&self) -> &DMatrix<f64> {
        &self.b_live
    }

    /// Wrench produced by the non-live (stuck) motors.
    pub fn stuck_wrench(&self) -> Vector4<f64> {
        self.stuck_wrench
    }

    fn expand(&self, u_live: &DVector<f64>) -> DVector<f64> {
        let mut u = self.fixed_u.clone();
        for (j, &i) in self.live.iter().enumerate() {
            u[i] = u_live[j];
        }
        u
    }

    fn finish(&self, u_live: DVector<f64>, w: &Vector4<f64>, saturated: bool, method: Method) -> Allocation {
        let produced = to_v4(&(&self.b_live * &u_live));
        Allocation { unattained: w - produced, u: self.expand(&u_live), saturated, method }
    }

    /// [`Self::finish`] into `out`, with `produced` (4 rows) as scratch: the same arithmetic
    /// (B u by the same product), without allocating once `out.u` has its size.
    fn finish_into(
        &self,
        u_live: &DVector<f64>,
        w: &Vector4<f64>,
        saturated: bool,
        method: Method,
        produced: &mut DVector<f64>,
        out: &mut Allocation,
    ) {
        if produced.len() != 4 {
            *produced = DVector::zeros(4);
        }
        self.b_live.mul_to(u_live, produced);
        out.unattained = w - to_v4(produced);
        if out.u.len() == self.fixed_u.len() {
            out.u.copy_from(&self.fixed_u);
        } else {
            out.u = self.fixed_u.clone();
        }
        for (j, &i) in self.live.iter().enumerate() {
            out.u[i] = u_live[j];
        }
        out.saturated = saturated;
        out.method = method;
    }

    /// [`Self::bounded`] into `out`: allocates nothing on the heap when (12) lies in the box
    /// (the hovering case), once `ws` and `out` have their sizes; the saturated tiers allocate.
    pub fn bounded_into(&self, motor_wrench: &Vector4<f64>, ws: &mut Workspace, out: &mut Allocation) {
        let w = motor_wrench - self.stuck_wrench;
        if let Some(gram_inv) = self.gram_inv {
            let nu0 = gram_inv * w;
            if ws.u_live.len() != self.b_live.ncols() {
                ws.u_live = DVector::zeros(self.b_live.ncols());
            }
            self.b_live.tr_mul_to(&nu0, &mut ws.u_live);
            if ws.u_live.iter().all(|&x| (0.0..=1.0).contains(&x)) {
                return self.finish_into(&ws.u_live, &w, false, Method::PseudoInverse, &mut ws.produced, out);
            }
            let tol = 1e-10 * (1.0 + w.norm());
            if let Some(u) = dual_newton(&self.b_live, &w, nu0, tol) {
                return self.finish_into(&u, &w, true, Method::DualNewton, &mut ws.produced, out);
            }
        }
        let achieved = lexicographic_lp(&self.b_live, &w);
        let u = min_norm_active_set(&self.b_live, &achieved.target, achieved.u);
        self.finish_into(&u, &w, true, Method::ExactFallback, &mut ws.produced, out);
    }

    fn pinv_live(&self, w: &Vector4<f64>) -> DVector<f64> {
        let nu = self.gram_inv.unwrap_or_else(Matrix4::zeros) * w;
        self.b_live.tr_mul(&DVector::from_column_slice(nu.as_slice()))
    }

    /// The paper's (12) for the motor wrench `motor_wrench` = τ + B_e2 G. Unbounded.
    pub fn unbounded(&self, motor_wrench: &Vector4<f64>) -> Allocation {
        let w = motor_wrench - self.stuck_wrench;
        if self.gram_inv.is_none() {
            return self.bounded(motor_wrench);
        }
        let u = self.pinv_live(&w);
        let saturated = u.iter().any(|&x| !(0.0..=1.0).contains(&x));
        self.finish(u, &w, saturated, Method::PseudoInverse)
    }

    /// Bounded minimum-energy allocation with u ∈ [0, 1]ⁿ (see the module docs).
    pub fn bounded(&self, motor_wrench: &Vector4<f64>) -> Allocation {
        let mut out = Allocation::default();
        self.bounded_into(motor_wrench, &mut Workspace::default(), &mut out);
        out
    }
}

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
fn dual_newton(b: &DMatrix<f64>, w: &Vector4<f64>, mut nu: Vector4<f64>, tol: f64) -> Option<DVector<f64>> {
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

struct Achieved {
    target: Vector4<f64>,
    u: DVector<f64>,
}

/// Lexicographic L1 goal programming: for each priority level in turn, minimise the absolute
/// wrench error of that level's rows over the box, keeping the errors already reached at
/// earlier levels. Bounded-variable primal simplex with 4 rows; exact (vertex solutions).
fn lexicographic_lp(b: &DMatrix<f64>, w: &Vector4<f64>) -> Achieved {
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
fn min_norm_active_set(b: &DMatrix<f64>, target: &Vector4<f64>, mut u: DVector<f64>) -> DVector<f64> {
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
