//! The rigid plant obeys the physics it claims (MATH.md §14).

use mrfa_shared::{Cell, Hand, ModuleSpec, array::ArrayConfig, scenario::Environment};
use plant_sim::{
    World,
    rigid::{DockError, MotorFault, RigidPlant},
};

fn mrfa1() -> ArrayConfig {
    ArrayConfig::from_str(include_str!("../../deploy/arrays/mrfa-1.toml"), "mrfa-1").unwrap()
}

fn ideal() -> Environment {
    Environment { motor_tau_s: 0.0, ..Environment::default() }
}

fn run(plant: &mut RigidPlant, u: &[f64], seconds: f64) {
    let dt = 0.0005;
    for _ in 0..(seconds / dt).round() as usize {
        plant.set_commands(plant.time_s(), u);
        plant.step(dt);
    }
}

#[test]
fn with_motors_off_it_falls_freely() {
    let a = mrfa1();
    let mut p = RigidPlant::new(&a.modules, &a.params, ideal(), 0, 10.0, false);
    run(&mut p, &[0.0; 6], 1.0);
    let t = p.truth();
    assert!(approx::abs_diff_eq!(t.com_pos_m.z, (10.0 - 0.5 * 9.81), epsilon = 1e-9), "{}", t.com_pos_m.z);
    assert!(approx::abs_diff_eq!(t.com_vel_m_s.z, -9.81, epsilon = 1e-9));
}

#[test]
fn uniform_hover_input_holds_a_balanced_array_still() {
    // Uniform thrust acts at the geometric centroid = CoM, and MRFA-1 has 3 CW + 3 CCW.
    let a = mrfa1();
    let mut p = RigidPlant::new(&a.modules, &a.params, ideal(), 0, 10.0, false);
    run(&mut p, &[a.params.hover_u(); 6], 2.0);
    let t = p.truth();
    assert!(approx::abs_diff_eq!(t.com_pos_m.z, 10.0, epsilon = 1e-9) && t.body_rate_rad_s.norm() < 1e-12, "{t:?}");
}

#[test]
fn more_thrust_on_the_plus_y_side_rolls_positive_and_cw_rotors_yaw_positive() {
    let a = mrfa1();
    let h = a.params.hover_u();
    // Modules 1 and 2 sit at y = +0.3 m.
    let mut p = RigidPlant::new(&a.modules, &a.params, ideal(), 0, 10.0, false);
    run(&mut p, &[h + 0.01, h + 0.01, h, h, h, h], 0.05);
    let w = p.truth().body_rate_rad_s;
    assert!(w.x > 0.0 && w.x.abs() > 10.0 * w.z.abs(), "{w:?}");
    // CW modules 2, 4, 6 up, CCW down: net +z reaction torque.
    let mut p = RigidPlant::new(&a.modules, &a.params, ideal(), 0, 10.0, false);
    run(&mut p, &[h - 0.01, h + 0.01, h - 0.01, h + 0.01, h - 0.01, h + 0.01], 0.05);
    assert!(p.truth().body_rate_rad_s.z > 0.0);
}

#[test]
fn angular_acceleration_matches_the_inertia_about_the_true_com() {
    let a = mrfa1();
    let h = a.params.hover_u();
    let mut p = RigidPlant::new(&a.modules, &a.params, ideal(), 0, 10.0, false);
    let du = 0.01;
    let dt = 0.0005;
    p.set_commands(0.0, &[h + du, h, h, h, h, h]);
    p.step(dt);
    let (_, com, j) = p.mass_properties();
    let r = a.modules[0].cell.centre_m(a.params.side_m) - com;
    // Module 1 (CCW) adds thrust K_f du at r and a −K_τ du reaction torque.
    let torque = r.cross(&nalgebra::Vector3::new(0.0, 0.0, a.params.kf_n * du)) + nalgebra::Vector3::new(0.0, 0.0, -a.params.ktau_nm * du);
    let expected = j.try_inverse().unwrap() * torque * dt;
    let got = p.truth().body_rate_rad_s;
    assert!((got - expected).norm() < 1e-6 * expected.norm(), "{got:?} vs {expected:?}");
}

#[test]
fn the_motor_lag_is_first_order_with_tau_m() {
    let a = mrfa1();
    let env = Environment { motor_tau_s: 0.02, ..Environment::default() };
    let mut p = RigidPlant::new(&a.modules, &a.params, env, 0, 10.0, false);
    run(&mut p, &[0.5; 6], 0.02);
    let w = p.truth().motor_output[0];
    assert!(approx::abs_diff_eq!(w, 0.5 * (1.0 - (-1.0f64).exp()), epsilon = 1e-6), "after one τ: {w}");
}

#[test]
fn a_silent_esc_times_out_and_stops_its_motor() {
    let a = mrfa1();
    let mut p = RigidPlant::new(&a.modules, &a.params, ideal(), 0, 10.0, false);
    p.set_commands(0.0, &[0.4; 6]);
    let dt = 0.0005;
    for _ in 0..80 {
        p.step(dt); // 40 ms: still within the 50 ms timeout
    }
    assert_eq!(p.truth().motor_output[0], 0.4);
    for _ in 0..40 {
        p.step(dt);
    }
    assert_eq!(p.truth().motor_output[0], 0.0);
    assert!(p.sense()[0].esc_failsafe);
}

#[test]
fn motor_faults_off_stuck_and_degraded() {
    let a = mrfa1();
    let mut p = RigidPlant::new(&a.modules, &a.params, ideal(), 0, 10.0, false);
    run(&mut p, &[0.3; 6], 0.01);
    p.set_fault(1, MotorFault::Off).unwrap();
    p.set_fault(2, MotorFault::Stuck).unwrap();
    run(&mut p, &[0.6; 6], 0.01);
    let t = p.truth();
    assert_eq!((t.motor_output[0], t.motor_output[1], t.motor_output[2]), (0.0, 0.3, 0.6));
    assert_eq!(p.set_fault(42, MotorFault::Off), Err(DockError::UnknownModule(42)));
}

#[test]
fn resting_on_the_ground_until_thrust_exceeds_weight_and_a_hard_landing_is_a_crash() {
    let a = mrfa1();
    let mut p = RigidPlant::new(&a.modules, &a.params, ideal(), 0, 0.0, true);
    run(&mut p, &[0.2; 6], 0.5);
    assert!(p.truth().grounded && p.truth().com_pos_m.z == 0.0);
    run(&mut p, &[0.35; 6], 0.5);
    assert!(!p.truth().grounded && p.truth().com_pos_m.z > 0.0);
    let mut p = RigidPlant::new(&a.modules, &a.params, ideal(), 0, 5.0, false);
    run(&mut p, &[0.0; 6], 2.0);
    let t = p.truth();
    assert!(t.grounded && t.crash.as_ref().is_some_and(|(_, why)| why.contains("impact")), "{:?}", t.crash);
}

#[test]
fn attach_and_detach_rebuild_mass_properties_and_refuse_bad_cells() {
    let a = mrfa1();
    let mut p = RigidPlant::new(&a.modules, &a.params, ideal(), 0, 10.0, false);
    let before = p.truth().point_m(&a.modules[0].cell.centre_m(0.2));
    let new = ModuleSpec { id: 7, cell: Cell::new(-1, 1), hand: Hand::Cw };
    assert_eq!(p.attach(ModuleSpec { id: 3, ..new }), Err(DockError::DuplicateId(3)));
    assert_eq!(p.attach(ModuleSpec { cell: Cell::new(0, 0), ..new }), Err(DockError::CellTaken(Cell::new(0, 0))));
    assert_eq!(p.attach(ModuleSpec { cell: Cell::new(5, 5), ..new }), Err(DockError::NotAdjacent(Cell::new(5, 5))));
    p.attach(new).unwrap();
    let (m, _, _) = p.mass_properties();
    approx::assert_abs_diff_eq!(m, 7.0 * 0.235, epsilon = 1e-12);
    // Material points stay where they were.
    let after = p.truth().point_m(&a.modules[0].cell.centre_m(0.2));
    assert!((after - before).norm() < 1e-12);
    assert_eq!(p.detach(4), Err(DockError::WouldSplit(4)), "#4 is the hub: #5 and #6 would fall off");
    p.detach(7).unwrap();
    assert_eq!(p.modules().len(), 6);
}

#[test]
fn a_payload_moves_the_mass_and_the_com_and_tilts_an_array_flown_for_the_nominal_one() {
    use plant_sim::rigid::Payload;
    let a = mrfa1();
    let h = a.params.hover_u();
    let mut p = RigidPlant::new(&a.modules, &a.params, ideal(), 0, 10.0, false);
    let (m0, c0, j0) = p.mass_properties();
    let at = Cell::new(1, 1).centre_m(a.params.side_m); // under module 2
    let payload = Payload { mass_kg: 0.3 * m0, pos_in_lattice_m: at };
    let bad = |mass_kg, x| Payload { mass_kg, pos_in_lattice_m: nalgebra::Vector3::new(x, 0.0, 0.0) };
    assert_eq!(p.carry(bad(-1.0, 0.0)), Err(DockError::PayloadMass(-1.0)));
    assert_eq!(p.carry(bad(0.2, 5.0)), Err(DockError::PayloadOutside(5.0, 0.0)));
    assert_eq!(p.drop_payload(), Err(DockError::NoPayload));
    let module_2 = p.truth().point_m(&at);
    p.carry(payload).unwrap();
    assert_eq!(p.carry(payload), Err(DockError::PayloadCarried(0.3 * m0)));
    let (m, c, j) = p.mass_properties();
    approx::assert_abs_diff_eq!(m, 1.3 * m0, epsilon = 1e-12);
    let expected_com = (c0 * m0 + at * 0.3 * m0) / m;
    assert!((c - expected_com).norm() < 1e-12, "{c} vs {expected_com}");
    assert!(j[(0, 0)] > j0[(0, 0)] && j[(2, 2)] > j0[(2, 2)]);
    assert!((p.truth().point_m(&at) - module_2).norm() < 1e-12, "picked up without moving the body");
    // Hover thrust for the nominal mass: it sinks, and the payload at +x, +y tips it (negative roll).
    run(&mut p, &[h; 6], 0.2);
    let t = p.truth();
    assert!(t.com_vel_m_s.z < -0.3 && t.body_rate_rad_s.x < -0.1, "{t:?}");
    assert_eq!(p.drop_payload(), Ok(payload));
    let (m, c, _) = p.mass_properties();
    approx::assert_abs_diff_eq!(m, m0, epsilon = 1e-12);
    assert!((c - c0).norm() < 1e-12);
}

#[test]
fn truth_into_reuses_the_buffer_and_says_what_truth_says() {
    let a = mrfa1();
    let mut p = RigidPlant::new(&a.modules, &a.params, ideal(), 0, 10.0, false);
    let mut buf = p.truth();
    run(&mut p, &[0.3, 0.2, 0.4, 0.3, 0.25, 0.35], 0.5);
    p.truth_into(&mut buf);
    assert_eq!(buf, p.truth());
    assert_eq!(p.module_ids().collect::<Vec<_>>(), p.modules().iter().map(|m| m.id).collect::<Vec<_>>());
    let id = p.modules()[2].id;
    assert_eq!(p.motor_output_of(id), Some(p.truth().motor_output[2]));
    assert_eq!(p.motor_output_of(999), None);
}
