//! The centre-of-mass-independent model of an array (MATH.md §2 and §4).
//!
//! Positions are taken about a reference point: the centre of the origin module (the paper's
//! model, [`ModelKind::Origin`]) or the geometric centre of mass ([`ModelKind::Com`], §16).
//! From them: the inertia J by the parallel-axis theorem (1)–(3), the effectiveness matrix
//! B_e1 (8), the gravity-moment matrix B_e2 and the weight vector G, and P = diag(K_f, K_f, K_f, K_τ).

use crate::{ModuleId, ModuleSpec, params::ModuleParams};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3, Vector4};
use serde::{Deserialize, Serialize};

/// About which point the coordinator's model is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    /// About the centre of the origin module: the paper's CoM-free model.
    #[default]
    Origin,
    /// About the geometric centre of mass (identical modules: the mean of the centres).
    Com,
}

/// What the first row of B_e2 is (MATH.md §3, §4): both give identical motor commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ThrustConvention {
    /// T_z is the total thrust: first row of B_e2 is zero (recommended).
    #[default]
    Total,
    /// T_z is the thrust net of the weight: first row of B_e2 is all ones.
    Net,
}

/// The four virtual-input axes, in the order of the wrench [T_z, τ_x, τ_y, τ_z].
pub const AXIS_NAMES: [&str; 4] = ["thrust Tz", "roll moment tau_x", "pitch moment tau_y", "yaw moment tau_z"];

/// Why a model cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// Fewer than four modules: the four virtual inputs cannot be independent.
    #[error("an array needs at least 4 modules to control thrust, roll, pitch and yaw; it has {0}")]
    TooFewModules(usize),
    /// The origin module is not one of the modules.
    #[error("origin module {0} is not in the array")]
    UnknownOrigin(ModuleId),
    /// B_e1 has rank < 4.
    #[error("effectiveness matrix B_e1 has rank {rank} < 4: the {lost_axis} is lost (it is a combination of the other axes)")]
    RankDeficient {
        /// Numerical rank found.
        rank: usize,
        /// Name of the axis that dominates the left null vector.
        lost_axis: &'static str,
    },
}

/// The coordinator's model of one array.
#[derive(Debug, Clone)]
pub struct ArrayModel {
    /// Module ids, ascending; every per-module vector and matrix column follows this order.
    pub ids: Vec<ModuleId>,
    /// Module centres relative to the reference point, array frame [m].
    pub pos_in_array_m: Vec<Vector3<f64>>,
    /// Reference point in the lattice frame [m].
    pub reference_in_lattice_m: Vector3<f64>,
    /// Id of the origin module.
    pub origin: ModuleId,
    /// Which reference point the model uses.
    pub kind: ModelKind,
    /// Module parameters.
    pub params: ModuleParams,
    /// Total mass m_A [kg].
    pub mass_kg: f64,
    /// J about the reference point (1) [kg m²].
    pub inertia_kg_m2: Matrix3<f64>,
    /// Its inverse (3).
    pub inertia_inv: Matrix3<f64>,
    /// B_e1 (8), 4×n.
    pub b_e1: DMatrix<f64>,
    /// B_e2, 4×n.
    pub b_e2: DMatrix<f64>,
    /// G = [m_i g], n.
    pub gravity_n: DVector<f64>,
    /// diag(P).
    pub p_diag: Vector4<f64>,
    /// B_e2 G, computed once.
    gravity_wrench: Vector4<f64>,
}

/// J about `point`: Σ [J_module + m ((r·r) I − r rᵀ)] with r = centre − point (MATH.md (1)).
pub fn inertia_about(centres_m: &[Vector3<f64>], point_m: &Vector3<f64>, params: &ModuleParams) -> Matrix3<f64> {
    let j_module = Matrix3::from_diagonal(&Vector3::new(params.jxx_kg_m2(), params.jxx_kg_m2(), params.jzz_kg_m2()));
    centres_m.iter().fold(Matrix3::zeros(), |acc, c| {
        let r = c - point_m;
        acc + j_module + params.mass_kg * (Matrix3::identity() * r.norm_squared() - r * r.transpose())
    })
}

fn numerical_rank(m: &DMatrix<f64>) -> usize {
    // Rank of M equals rank of the Gram matrix M Mᵀ (at most 4×4).
    let gram = m * m.transpose();
    let eig = nalgebra::SymmetricEigen::new(gram);
    let max_ev = eig.eigenvalues.iter().cloned().fold(0.0_f64, f64::max);
    let tol = (max_ev * f64::EPSILON * 64.0 * m.ncols().max(1) as f64).max(1e-300);
    eig.eigenvalues.iter().filter(|&&e| e > tol).count()
}

/// Numerical rank of a 4×n effectiveness matrix and, when it is below 4, the axis that is
/// lost: the first of yaw, pitch, roll, thrust whose row is a combination of the other rows
/// (removing it does not lower the rank). Yaw is checked first: a CW/CCW imbalance is by far
/// the most common cause.
pub fn rank_and_weakest_axis(m: &DMatrix<f64>) -> (usize, &'static str) {
    let rank = numerical_rank(m);
    let lost = [3usize, 2, 1, 0]
        .into_iter()
        .find(|&axis| {
            let rows: Vec<usize> = (0..m.nrows()).filter(|&r| r != axis).collect();
            numerical_rank(&m.select_rows(rows.iter())) == rank
        })
        .unwrap_or(3);
    (rank, AXIS_NAMES[lost])
}

impl ArrayModel {
    /// Builds the model of `modules` about the reference point `kind` selects.
    pub fn new(modules: &[ModuleSpec], params: &ModuleParams, origin: ModuleId, kind: ModelKind) -> Result<Self, ModelError> {
        Self::with_convention(modules, params, origin, kind, ThrustConvention::Total)
    }

    /// As [`ArrayModel::new`], with an explicit B_e2 first-row convention.
    pub fn with_convention(
        modules: &[ModuleSpec],
        params: &ModuleParams,
        origin: ModuleId,
        kind: ModelKind,
        convention: ThrustConvention,
    ) -> Result<Self, ModelError> {
        if modules.len() < 4 {
            return Err(ModelError::TooFewModules(modules.len()));
        }
        let mut sorted = modules.to_vec();
        sorted.sort_by_key(|m| m.id);
        let origin_spec = sorted.iter().find(|m| m.id == origin).ok_or(ModelError::UnknownOrigin(origin))?;
        let centres: Vec<Vector3<f64>> = sorted.iter().map(|m| m.cell.centre_m(params.side_m)).collect();
        let reference = match kind {
            ModelKind::Origin => origin_spec.cell.centre_m(params.side_m),
            ModelKind::Com => centres.iter().sum::<Vector3<f64>>() / centres.len() as f64,
        };
        let n = sorted.len();
        let pos: Vec<Vector3<f64>> = centres.iter().map(|c| c - reference).collect();
        let inertia = inertia_about(&centres, &reference, params);
        let inertia_inv = inertia.try_inverse().expect("planar array inertia is positive definite");
        let thrust_row_e2 = match convention {
            ThrustConvention::Total => 0.0,
            ThrustConvention::Net => 1.0,
        };
        let b_e1 = DMatrix::from_fn(4, n, |row, i| match row {
            0 => 1.0,
            1 => pos[i].y,
            2 => -pos[i].x,
            _ => sorted[i].hand.yaw_sign(),
        });
        let b_e2 = DMatrix::from_fn(4, n, |row, i| match row {
            0 => thrust_row_e2,
            1 => pos[i].y,
            2 => -pos[i].x,
            _ => 0.0,
        });
        let (rank, lost_axis) = rank_and_weakest_axis(&b_e1);
        if rank < 4 {
            return Err(ModelError::RankDeficient { rank, lost_axis });
        }
        let gravity_n = DVector::from_element(n, params.mass_kg * params.gravity_m_s2);
        let gw = &b_e2 * &gravity_n;
        Ok(Self {
            gravity_wrench: Vector4::new(gw[0], gw[1], gw[2], gw[3]),
            ids: sorted.iter().map(|m| m.id).collect(),
            pos_in_array_m: pos,
            reference_in_lattice_m: reference,
            origin,
            kind,
            params: *params,
            mass_kg: params.mass_kg * n as f64,
            inertia_kg_m2: inertia,
            inertia_inv,
            b_e1,
            b_e2,
            gravity_n,
            p_diag: Vector4::new(params.kf_n, params.kf_n, params.kf_n, params.ktau_nm),
        })
    }

    /// Number of modules n.
    pub fn len(&self) -> usize {
        self.ids.len()
    }
    /// Always false: a model has at least four modules.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }
    /// Column index of module `id`.
    pub fn index_of(&self, id: ModuleId) -> Option<usize> {
        self.ids.iter().position(|&m| m == id)
    }
    /// P B_e1 (4×n): wrench per unit PWM of each motor.
    pub fn effectiveness(&self) -> DMatrix<f64> {
        let mut e = self.b_e1.clone();
        for (r, p) in self.p_diag.iter().enumerate() {
            e.row_mut(r).scale_mut(*p);
        }
        e
    }
    /// B_e2 G: the gravity moments about the reference point (and the weight in the net convention).
    #[inline]
    pub fn gravity_wrench(&self) -> Vector4<f64> {
        self.gravity_wrench
    }
    /// The wrench the motors must produce to hover: B_e2 G + [m_A g, 0, 0, 0] in the total
    /// convention (in the net convention the weight is already in B_e2 G).
    pub fn hover_motor_wrench(&self) -> Vector4<f64> {
        self.motor_wrench(&self.hover_virtual_input())
    }
    /// The virtual input τ that hovers: [m_A g, 0, 0, 0] (total) or zero (net).
    pub fn hover_virtual_input(&self) -> Vector4<f64> {
        if self.b_e2[(0, 0)] == 0.0 { Vector4::new(self.mass_kg * self.params.gravity_m_s2, 0.0, 0.0, 0.0) } else { Vector4::zeros() }
    }
    /// The moment about the reference point that accelerating the array vertically by
    /// `a_z_m_s2` takes, on top of (10): Σ m_i r_i × a_z ẑ, i.e. the τ_x, τ_y rows of B_e2 G
    /// scaled by a_z / g (zero about the centre of mass). The paper's model leaves it to the
    /// controller's robustness; off the centre of mass it tilts the array while it climbs or
    /// brakes a descent (MATH.md §4, the note on the inertial coupling).
    #[inline]
    pub fn acceleration_moment(&self, a_z_m_s2: f64) -> Vector4<f64> {
        let k = a_z_m_s2 / self.params.gravity_m_s2;
        Vector4::new(0.0, self.gravity_wrench[1] * k, self.gravity_wrench[2] * k, 0.0)
    }
    /// Required motor effort (10): τ + B_e2 G.
    #[inline]
    pub fn motor_wrench(&self, tau: &Vector4<f64>) -> Vector4<f64> {
        tau + self.gravity_wrench()
    }
    /// Thrust T_z in the total convention for a virtual input τ of this model's convention.
    pub fn total_thrust_n(&self, tau: &Vector4<f64>) -> f64 {
        tau[0] + self.b_e2[(0, 0)] * self.mass_kg * self.params.gravity_m_s2
    }
}
