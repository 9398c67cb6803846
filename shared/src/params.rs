//! Flight-module parameters (MATH.md Table I).

use serde::{Deserialize, Serialize};

/// Physical parameters of one (homogeneous) flight module.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModuleParams {
    /// Module mass [kg] (235 g, verbatim).
    pub mass_kg: f64,
    /// Hexagon side length a [m] (200 mm, verbatim).
    pub side_m: f64,
    /// Frame thickness t_h [m] (6 mm, verbatim).
    pub thickness_m: f64,
    /// Thrust per unit PWM, F = K_f u [N].
    pub kf_n: f64,
    /// Reaction torque per unit PWM, M = K_τ u [N m].
    pub ktau_nm: f64,
    /// Gravity [m/s²].
    pub gravity_m_s2: f64,
}

impl Default for ModuleParams {
    fn default() -> Self {
        Self { mass_kg: 0.235, side_m: 0.2, thickness_m: 0.006, kf_n: 8.0, ktau_nm: 0.128, gravity_m_s2: 9.81 }
    }
}

impl ModuleParams {
    /// J_xx = J_yy of one module about its own centre: a uniform regular-hexagon lamina,
    /// (5/24) m a² + m t²/12 (MATH.md Table I, proposed).
    pub fn jxx_kg_m2(&self) -> f64 {
        5.0 / 24.0 * self.mass_kg * self.side_m.powi(2) + self.mass_kg * self.thickness_m.powi(2) / 12.0
    }
    /// J_zz of one module about its own centre, (5/12) m a².
    pub fn jzz_kg_m2(&self) -> f64 {
        5.0 / 12.0 * self.mass_kg * self.side_m.powi(2)
    }
    /// Hover PWM of one module carrying its own weight, m g / K_f.
    pub fn hover_u(&self) -> f64 {
        self.mass_kg * self.gravity_m_s2 / self.kf_n
    }
    /// Centre distance of two edge-adjacent modules, √3 a.
    pub fn neighbour_distance_m(&self) -> f64 {
        3f64.sqrt() * self.side_m
    }
    /// Names the first parameter that is not finite and positive.
    pub fn first_invalid(&self) -> Option<(&'static str, f64)> {
        [
            ("mass_kg", self.mass_kg),
            ("side_m", self.side_m),
            ("thickness_m", self.thickness_m),
            ("kf_n", self.kf_n),
            ("ktau_nm", self.ktau_nm),
            ("gravity_m_s2", self.gravity_m_s2),
        ]
        .into_iter()
        .find(|(_, v)| !(v.is_finite() && *v > 0.0))
    }
}
