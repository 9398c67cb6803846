//! Closed-loop flights in process: the paper's scenarios converge and FTSMC beats [29]; the
//! CoM-free controller flies the flyable profile on the true rigid plant for all four arrays.

use mrfa::{
    files,
    sim::{self, SimRun, SimSetup},
};
use mrfa_shared::{model::ModelKind, scenario::ControllerKind};

fn fly(scenario: &str, array: Option<&str>, controller: Option<ControllerKind>, model: Option<ModelKind>) -> SimRun {
    let sc = files::load_scenario(scenario).unwrap();
    let a = files::load_array(array.unwrap_or(&sc.array)).unwrap();
    let g = files::load_gains(&sc.control.gains).unwrap();
    let mut setup = SimSetup::new(a, sc, g);
    if let Some(c) = controller {
        setup.controller = c;
    }
    if let Some(m) = model {
        setup.model = m;
    }
    sim::run(&setup, &mut |_| {}).unwrap()
}

#[test]
fn paper_scenarios_converge_and_ftsmc_accumulates_less_height_and_yaw_error_than_ref29() {
    for scenario in ["paper-a1", "paper-a2", "paper-a3"] {
        let f = fly(scenario, None, Some(ControllerKind::Ftsmc), None).summary;
        let r = fly(scenario, None, Some(ControllerKind::Ref29), None).summary;
        for s in [&f, &r] {
            let end = &s.final_state;
            assert!(approx::abs_diff_eq!(end.z_m, 5.0, epsilon = 0.01), "{scenario} {:?}: final z {}", s.controller, end.z_m);
            for (name, a) in [("phi", end.phi_rad), ("theta", end.theta_rad), ("psi", end.psi_rad)] {
                assert!(approx::abs_diff_eq!(a, 0.0, epsilon = 1e-3), "{scenario} {:?}: final {name} {a}", s.controller);
            }
            assert!(!s.crashed);
        }
        let (ef, er) = (f.accumulated_error, r.accumulated_error);
        assert!(ef.z < er.z, "{scenario}: E_z FTSMC {} vs [29] {}", ef.z, er.z);
        assert!(ef.psi < er.psi, "{scenario}: E_psi FTSMC {} vs [29] {}", ef.psi, er.psi);
        // MATH.md §11 reference (same equations, other noise realisation): E_z ≈ 1400, E_ψ ≈ 315.
        assert!(
            approx::abs_diff_eq!(ef.z, 1400.0, epsilon = 50.0) && approx::abs_diff_eq!(ef.psi, 313.0, epsilon = 20.0),
            "{scenario}: {ef:?}"
        );
    }
}

#[test]
fn the_paper_run_needs_unbounded_inputs_as_math_md_says() {
    let s = fly("paper-a1", None, None, None).summary;
    assert!(s.u_min < -10.0 && s.u_max > 35.0, "u in [{}, {}]; MATH.md §11 saw [-14, 40]", s.u_min, s.u_max);
}

#[test]
fn flyable_flies_on_all_four_arrays_with_both_models() {
    let mut table = String::new();
    for array in ["mrfa-1", "mrfa-2", "mrfa-3", "hex-19"] {
        for model in [ModelKind::Origin, ModelKind::Com] {
            let s = fly("flyable", Some(array), None, Some(model)).summary;
            let e = s.max_abs_error;
            table += &format!(
                "{array} {model:?}: z {:.2} cm, roll {:.2} deg, pitch {:.2} deg, yaw {:.2} deg, saturated {:.2} %\n",
                e.z * 100.0,
                e.phi.to_degrees(),
                e.theta.to_degrees(),
                e.psi.to_degrees(),
                s.saturated_fraction * 100.0
            );
            assert!(!s.crashed, "{array} {model:?}: {:?}", s.crash_reason);
            assert!(e.z <= 0.01, "{array} {model:?}: altitude error {} m", e.z);
            assert!(e.psi.to_degrees() <= 1.0, "{array} {model:?}: yaw error {} deg", e.psi.to_degrees());
            assert!(s.saturated_fraction < 0.01, "{array} {model:?}: saturated {}", s.saturated_fraction);
            assert_eq!(s.unattained_fraction, 0.0, "{array} {model:?}: wrench not attained");
            assert!(s.final_state.grounded, "{array} {model:?}: landed and disarmed");
            // The origin model was worst where the CoM is offset from the origin (MATH.md §16:
            // MRFA-2 roll 2.8°); with the acceleration feed-forward both stay within 1°.
            assert!(e.phi.to_degrees() < 1.0 && e.theta.to_degrees() < 1.0, "{array} {model:?}: {e:?}");
        }
    }
    println!("{table}");
}

#[test]
fn hex61_flies_flyable_large_and_lacks_the_yaw_authority_for_the_60_degree_turn() {
    // The 61-module hexagon, the largest array the wire carries, through the flyable profile
    // with a 30° turn (deploy/scenarios/flyable-large.toml says why not 60°).
    let s = fly("flyable-large", None, None, None).summary;
    let e = s.max_abs_error;
    assert!(!s.crashed, "{:?}", s.crash_reason);
    assert!(e.z <= 0.01, "altitude error {} m", e.z);
    assert!(e.phi.to_degrees() < 1.0 && e.theta.to_degrees() < 1.0 && e.psi.to_degrees() < 1.0, "{e:?}");
    // The turn and the doublets are near the authority of the radius-4 hexagon: the bounded
    // allocator trims the asked yaw (thrust, roll and pitch first) in ≈ 5 % of the steps.
    assert!(s.unattained_fraction < 0.1, "wrench not attained in {} of the steps", s.unattained_fraction);
    assert!(s.final_state.grounded, "landed and disarmed");
    // The 60° turn asks 0.24 rad/s² of yaw, hex-61 has ≈ 0.15: saturated, it trails by > 10°.
    let s = fly("flyable", Some("hex-61"), None, None).summary;
    assert!(!s.crashed && s.max_abs_error.psi.to_degrees() > 10.0 && s.saturated_fraction > 0.3, "{:?}", s.max_abs_error);
}

/// `flyable` on MRFA-2 with `model`, the acceleration feed-forward on or off.
fn mrfa2_roll(model: ModelKind, feedforward: bool) -> f64 {
    let mut sc = files::load_scenario("flyable").unwrap();
    sc.control.acceleration_feedforward = feedforward;
    let mut setup = SimSetup::new(files::load_array("mrfa-2").unwrap(), sc, files::load_gains("fly").unwrap());
    setup.model = model;
    sim::run(&setup, &mut |_| {}).unwrap().summary.max_abs_error.phi
}

#[test]
fn the_com_model_tracks_offset_axes_better_than_the_paper_origin_model() {
    // MATH.md §16, the paper's (10) alone: MRFA-2 roll 2.8° vs 0.3°.
    let (o, c) = (mrfa2_roll(ModelKind::Origin, false), mrfa2_roll(ModelKind::Com, false));
    assert!(c * 3.0 < o, "MRFA-2 roll: com {c} vs origin {o}");
}

#[test]
fn the_acceleration_feedforward_closes_most_of_the_origin_models_gap() {
    // Most of §16's gap is m r_c × a, the moment of the vertical acceleration about an origin
    // off the centre of mass, which (10) leaves out (ArrayModel::acceleration_moment).
    let paper = mrfa2_roll(ModelKind::Origin, false);
    let fed = mrfa2_roll(ModelKind::Origin, true);
    let com = mrfa2_roll(ModelKind::Com, true);
    assert!(fed * 3.0 < paper, "origin model: {fed} with the feed-forward vs {paper} without");
    assert!(fed < 2.0 * com, "origin model with the feed-forward {fed} vs the CoM model {com}");
}

#[test]
fn a_seeded_run_is_reproducible_and_another_seed_differs() {
    let a = fly("flyable", None, None, None);
    let b = fly("flyable", None, None, None);
    assert_eq!(a.summary.accumulated_error.z.to_bits(), b.summary.accumulated_error.z.to_bits());
    let sc = files::load_scenario("flyable").unwrap();
    let mut setup = SimSetup::new(files::load_array("mrfa-1").unwrap(), sc.clone(), files::load_gains("fly").unwrap());
    setup.seed = 7;
    let c = sim::run(&setup, &mut |_| {}).unwrap();
    assert_ne!(a.summary.accumulated_error.z, c.summary.accumulated_error.z);
}

#[test]
fn an_unknown_payload_is_learnt_and_flown_within_the_targets_and_without_the_estimator_it_is_not() {
    use mrfa::bench_payload::{self, ESTIMATE_TARGET, SETTLED_TARGET, TRANSIENT_TARGET};
    // The payload scenario: 30 % of MRFA-1's mass under module 2, picked up at 4.5 s in hover,
    // dropped at 22.5 s. The coordinator is not told.
    let with = fly("payload", None, None, None);
    let events: Vec<(&str, bool)> = with.summary.events.iter().map(|e| (e.kind, e.applied)).collect();
    assert_eq!(events, [("payload", true), ("payload_drop", true)]);
    let at = |t: f64| with.samples.iter().find(|s| s.t_s >= t - 1e-9).unwrap();
    // Before the pick-up: the nominal model is right, and the estimate says so.
    let before = at(4.4);
    let (m, c) = before.estimated.expect("the scenario turns the estimator on");
    assert!(approx::abs_diff_eq!(m / before.true_mass_kg, 1.0, epsilon = 0.02), "before: {m} kg vs {}", before.true_mass_kg);
    // 2 s after the pick-up: within 5 % of the true mass and 1 cm of the true CoM.
    let after = at(6.5);
    approx::assert_abs_diff_eq!(after.true_mass_kg, 1.3 * 1.41, epsilon = 1e-9);
    let (m, c_hat) = after.estimated.unwrap();
    assert!(approx::abs_diff_eq!(m / after.true_mass_kg, 1.0, epsilon = ESTIMATE_TARGET.0), "mass {m} vs {}", after.true_mass_kg);
    let miss = (c_hat[0] - after.true_com_m[0]).hypot(c_hat[1] - after.true_com_m[1]);
    assert!(miss <= ESTIMATE_TARGET.1, "CoM {c_hat:?} vs {:?}", after.true_com_m);
    assert!((c_hat[0] - c[0]).hypot(c_hat[1] - c[1]) > 0.05, "the CoM estimate moved towards module 2");
    // 2 s after the drop it is back at the nominal array.
    let dropped = at(24.5);
    let (m, c_hat) = dropped.estimated.unwrap();
    assert!(
        approx::abs_diff_eq!(m / dropped.true_mass_kg, 1.0, epsilon = ESTIMATE_TARGET.0)
            && approx::abs_diff_eq!(c_hat[0], dropped.true_com_m[0], epsilon = ESTIMATE_TARGET.1)
    );
    // The flight: the bench's measures, with the estimator and without it.
    let on = bench_payload::measure("payload", ModelKind::Origin, true, 1).unwrap();
    assert!(on.meets_targets(), "{on:?}");
    assert!(on.transient.attitude_deg <= TRANSIENT_TARGET.1 && on.settled.attitude_deg <= SETTLED_TARGET.1);
    let off = bench_payload::measure("payload", ModelKind::Origin, false, 1).unwrap();
    assert!(off.estimate.is_none());
    assert!(off.settled.attitude_deg > 5.0, "without the estimator the payload tilts the array: {off:?}");
}
