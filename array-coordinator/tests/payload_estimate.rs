//! The coordinator flies with its payload estimate, and a new leader started from its
//! predecessor's estimate (the command's `payload`) flies with the same one, about its own
//! reference point.

use array_coordinator::{
    alloc::MotorHealth,
    control::{ftsmc::Controller, gains::GainSet},
    coordinator::{Coordinator, Measurement},
};
use mrfa_shared::{
    array::ArrayConfig,
    model::{ArrayModel, ModelKind},
    scenario::Scenario,
};

fn coordinator(origin: u16, estimator: bool) -> Coordinator {
    let array = ArrayConfig::from_str(include_str!("../../deploy/arrays/mrfa-1.toml"), "mrfa-1").unwrap();
    let sc = Scenario::from_str(include_str!("../../deploy/scenarios/payload.toml"), "payload").unwrap();
    let gains = GainSet::from_str(include_str!("../../deploy/params/fly.toml"), "fly").unwrap();
    let model = ArrayModel::new(&array.modules, &array.params, origin, ModelKind::Origin).unwrap();
    let mut options = sc.control.clone();
    options.estimator.enabled = estimator;
    let controller = Controller::new(gains, sc.control.controller);
    Coordinator::new(model, vec![MotorHealth::Healthy; 6], controller, sc.profile.clone(), options, origin).unwrap()
}

/// Total thrust [N] of the first command at rest on the reference in hover (t = 4 s, z = 2 m).
fn hover_thrust(c: &mut Coordinator) -> f64 {
    let at_rest = Measurement { z_m: 2.0, ..Default::default() };
    c.tick(4.0, &at_rest).u.iter().sum::<f64>() * 8.0
}

#[test]
fn a_seeded_estimate_is_flown_at_once_and_carried_about_any_reference_point() {
    let g = 9.81;
    // 0.4 kg under module 2, at (0.5196, 0.3) m in the lattice frame.
    let payload = [0.4, 0.4 * 0.5196, 0.4 * 0.3];
    let mut old = coordinator(4, true);
    approx::assert_abs_diff_eq!(hover_thrust(&mut coordinator(4, true)), 1.41 * g, epsilon = 1e-6);
    old.seed_payload(payload);
    for (a, b) in old.payload_in_lattice().iter().zip(payload) {
        approx::assert_abs_diff_eq!(*a, b, epsilon = 1e-12);
    }
    approx::assert_abs_diff_eq!(hover_thrust(&mut old), 1.81 * g, epsilon = 1e-6);
    // The new leader #1 sits at (0.1732, 0.3): the same payload is 0.3464 m along x from it.
    let mut new = coordinator(1, true);
    new.seed_payload(payload);
    let e = new.payload_estimate().unwrap();
    approx::assert_abs_diff_eq!(e.delta_moment_kg_m[0], 0.4 * (0.5196 - 0.1732), epsilon = 1e-4);
    approx::assert_abs_diff_eq!(e.delta_moment_kg_m[1], 0.0, epsilon = 1e-4);
    approx::assert_abs_diff_eq!(hover_thrust(&mut new), 1.81 * g, epsilon = 1e-6);
    // Without the estimator a seed changes nothing.
    let mut off = coordinator(4, false);
    off.seed_payload(payload);
    assert_eq!(off.payload_in_lattice(), [0.0; 3]);
    approx::assert_abs_diff_eq!(hover_thrust(&mut off), 1.41 * g, epsilon = 1e-6);
}
