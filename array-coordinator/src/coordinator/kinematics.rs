//! Attitude kinematics the coordinator needs (ZYX Euler angles).

use nalgebra::Vector3;

/// ZYX Euler-angle rates from body rates.
pub fn euler_rates(euler: &Vector3<f64>, w: &Vector3<f64>) -> Vector3<f64> {
    let (sphi, cphi) = euler[0].sin_cos();
    let cth = euler[1].cos().max(1e-6);
    let tth = euler[1].sin() / cth;
    Vector3::new(w[0] + (w[1] * sphi + w[2] * cphi) * tth, w[1] * cphi - w[2] * sphi, (w[1] * sphi + w[2] * cphi) / cth)
}

/// Third row of world_from_body for ZYX Euler angles: how a body vector projects on z.
pub fn world_z_row(euler: &Vector3<f64>) -> Vector3<f64> {
    let (sphi, cphi) = euler[0].sin_cos();
    let (sth, cth) = euler[1].sin_cos();
    Vector3::new(-sth, cth * sphi, cth * cphi)
}
