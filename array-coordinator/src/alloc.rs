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

mod last_resort;
mod newton;

use last_resort::{lexicographic_lp, min_norm_active_set};
use newton::dual_newton;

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
