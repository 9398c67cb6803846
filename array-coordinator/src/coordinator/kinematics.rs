//! Attitude kinematics the coordinator needs (ZYX Euler angles).

use nalgebra::Vector3;

/// Sines and cosines of roll φ and pitch θ: every formula below from one evaluation.
#[derive(Debug, Clone, Copy)]
pub struct Tilt {
    sphi: f64,
    cphi: f64,
    sth: f64,
    cth: f64,
}

impl Tilt {
    /// Of the ZYX Euler angles `euler`.
    pub fn of(euler: &Vector3<f64>) -> Self {
        let (sphi, cphi) = euler[0].sin_cos();
        let (sth, cth) = euler[1].sin_cos();
        Self { sphi, cphi, sth, cth }
    }

    /// ZYX Euler-angle rates from body rates `w`.
    pub fn euler_rates(&self, w: &Vector3<f64>) -> Vector3<f64> {
        let Self { sphi, cphi, sth, .. } = *self;
        let cth = self.cth.max(1e-6);
        let tth = sth / cth;
        Vector3::new(w[0] + (w[1] * sphi + w[2] * cphi) * tth, w[1] * cphi - w[2] * sphi, (w[1] * sphi + w[2] * cphi) / cth)
    }

    /// Third row of world_from_body: how a body vector projects on z (its z entry is
    /// cos φ cos θ, the cosine of the tilt).
    pub fn world_z_row(&self) -> Vector3<f64> {
        Vector3::new(-self.sth, self.cth * self.sphi, self.cth * self.cphi)
    }
}

/// ZYX Euler-angle rates from body rates.
pub fn euler_rates(euler: &Vector3<f64>, w: &Vector3<f64>) -> Vector3<f64> {
    Tilt::of(euler).euler_rates(w)
}

/// Third row of world_from_body for ZYX Euler angles: how a body vector projects on z.
pub fn world_z_row(euler: &Vector3<f64>) -> Vector3<f64> {
    Tilt::of(euler).world_z_row()
}
