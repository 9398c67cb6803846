//! The exact expectations of MATH.md §12 and §15 for the model, allocation and ACAI.

use array_coordinator::{
    acai::acai,
    alloc::{Allocator, Method, MotorHealth},
};
use mrfa_shared::{
    array::ArrayConfig,
    model::{ArrayModel, ModelKind, ThrustConvention},
};
use nalgebra::Vector4;

fn load(name: &str) -> ArrayConfig {
    let path = format!("{}/../deploy/arrays/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    ArrayConfig::from_file(std::path::Path::new(&path)).unwrap()
}

#[test]
fn mrfa1_inertia_about_module_4_is_diag_0_09635_0_18095_0_27730() {
    let m = load("mrfa-1").model(ModelKind::Origin);
    let j = m.inertia_kg_m2;
    for (got, want) in [(j[(0, 0)], 0.09635), (j[(1, 1)], 0.18095), (j[(2, 2)], 0.27730)] {
        assert!(approx::abs_diff_eq!(got, want, epsilon = 5e-6), "{got} vs {want}");
    }
    assert!(
        approx::abs_diff_eq!(j[(0, 1)], 0.0, epsilon = 1e-12)
            && approx::abs_diff_eq!(j[(0, 2)], 0.0, epsilon = 1e-12)
            && approx::abs_diff_eq!(j[(1, 2)], 0.0, epsilon = 1e-12)
    );
}

#[test]
fn mrfa2_and_mrfa3_inertia_keep_the_product_term() {
    let j2 = load("mrfa-2").model(ModelKind::Origin).inertia_kg_m2;
    let want2 = [[0.07520, 0.03663], [0.03663, 0.14570]];
    let j3 = load("mrfa-3").model(ModelKind::Origin).inertia_kg_m2;
    let want3 = [[0.09635, 0.02442], [0.02442, 0.12455]];
    for (j, w, jzz) in [(j2, want2, 0.22090), (j3, want3, 0.22090)] {
        for r in 0..2 {
            for c in 0..2 {
                assert!(approx::abs_diff_eq!(j[(r, c)], w[r][c], epsilon = 5e-6), "J[{r}{c}] = {} vs {}", j[(r, c)], w[r][c]);
            }
        }
        approx::assert_abs_diff_eq!(j[(2, 2)], jzz, epsilon = 5e-6);
    }
}

#[test]
fn hover_allocation_is_0_2882_for_every_module_of_the_three_paper_layouts() {
    for name in ["mrfa-1", "mrfa-2", "mrfa-3"] {
        let a = load(name);
        for conv in [ThrustConvention::Total, ThrustConvention::Net] {
            let m = ArrayModel::with_convention(&a.modules, &a.params, a.origin, ModelKind::Origin, conv).unwrap();
            let alloc = Allocator::healthy(&m).unwrap();
            let out = alloc.unbounded(&m.motor_wrench(&m.hover_virtual_input()));
            for u in out.u.iter() {
                assert!(approx::abs_diff_eq!(*u, 0.235 * 9.81 / 8.0, epsilon = 1e-12), "{name}: {u}");
            }
            assert!(approx::abs_diff_eq!(u_sum(&out.u) * 8.0, m.mass_kg * 9.81, epsilon = 1e-9), "sum of thrusts = required lift");
        }
    }
}

#[test]
fn hex19_hover_balances_its_ten_cw_against_nine_ccw_rotors() {
    // 10 CW + 9 CCW: a uniform 0.2882 would yaw, so (12) trades a little thrust between spins.
    let a = load("hex-19");
    assert_eq!(a.modules.iter().filter(|m| m.hand == mrfa_shared::Hand::Cw).count(), 10);
    let m = a.model(ModelKind::Origin);
    let out = Allocator::healthy(&m).unwrap().unbounded(&m.hover_motor_wrench());
    assert!(out.unattained.norm() < 1e-9);
    approx::assert_abs_diff_eq!(u_sum(&out.u) * 8.0, m.mass_kg * 9.81, epsilon = 1e-9);
    assert!(out.u.iter().all(|u| approx::abs_diff_eq!(*u, 0.2882, epsilon = 0.02)));
}

fn u_sum(u: &nalgebra::DVector<f64>) -> f64 {
    u.iter().sum()
}

#[test]
fn mrfa1_climb_increment_goes_2x_to_modules_3_and_4_and_half_to_the_rest() {
    let m = load("mrfa-1").model(ModelKind::Origin);
    let alloc = Allocator::healthy(&m).unwrap();
    let hover = alloc.unbounded(&m.hover_motor_wrench()).u;
    let climb = alloc.unbounded(&(m.hover_motor_wrench() + Vector4::new(1.0, 0.0, 0.0, 0.0))).u;
    let du = climb - hover;
    let mean = du.mean();
    let ratio: Vec<f64> = du.iter().map(|d| d / mean).collect();
    for (got, want) in ratio.iter().zip([0.5, 0.5, 2.0, 2.0, 0.5, 0.5]) {
        assert!(approx::abs_diff_eq!(*got, want, epsilon = 1e-9), "{ratio:?}");
    }
}

#[test]
fn mrfa1_condition_number_is_4_34() {
    let m = load("mrfa-1").model(ModelKind::Origin);
    let svd = m.b_e1.clone().svd(false, false);
    let cond = svd.singular_values.max() / svd.singular_values.min();
    assert!(approx::abs_diff_eq!(cond, 4.34, epsilon = 0.01), "cond = {cond}");
}

#[test]
fn hex19_has_acai_0_70_intact_and_after_any_single_loss() {
    let m = load("hex-19").model(ModelKind::Origin);
    let healthy = vec![MotorHealth::Healthy; 19];
    let intact = acai(&m, &healthy).unwrap();
    assert!(approx::abs_diff_eq!(intact, 0.70, epsilon = 0.01), "intact ACAI {intact}");
    let svd = m.b_e1.clone().svd(false, false);
    let cond = svd.singular_values.max() / svd.singular_values.min();
    assert!(approx::abs_diff_eq!(cond, 2.64, epsilon = 0.01), "cond = {cond}");
    for i in 0..19 {
        let mut h = healthy.clone();
        h[i] = MotorHealth::Dead;
        let a = acai(&m, &h).unwrap();
        assert!(approx::abs_diff_eq!(a, intact, epsilon = 0.01), "loss of #{}: {a}", i + 1);
    }
}

#[test]
fn mrfa1_double_losses_split_six_full_control_and_the_rest_not() {
    let a = load("mrfa-1");
    let m = a.model(ModelKind::Origin);
    let mut positive = Vec::new();
    for i in 0..6 {
        for j in (i + 1)..6 {
            let mut h = vec![MotorHealth::Healthy; 6];
            h[i] = MotorHealth::Dead;
            h[j] = MotorHealth::Dead;
            if acai(&m, &h).unwrap_or(-1.0) > 0.0 {
                positive.push((i + 1, j + 1));
            }
        }
    }
    assert_eq!(positive, vec![(1, 4), (1, 6), (2, 3), (2, 5), (3, 6), (4, 5)]);
}

#[test]
fn bounded_allocator_finds_the_mrfa1_corner_hover_without_2_and_6() {
    let m = load("mrfa-1").model(ModelKind::Origin);
    let mut h = vec![MotorHealth::Healthy; 6];
    h[1] = MotorHealth::Dead;
    h[5] = MotorHealth::Dead;
    let alloc = Allocator::new(&m, &h).unwrap();
    let out = alloc.bounded(&m.hover_motor_wrench());
    assert_eq!(out.method, Method::ExactFallback);
    // Thrust, roll and pitch are attained exactly; only yaw is given up.
    assert!(
        approx::abs_diff_eq!(out.unattained[0], 0.0, epsilon = 1e-9)
            && approx::abs_diff_eq!(out.unattained[1], 0.0, epsilon = 1e-9)
            && approx::abs_diff_eq!(out.unattained[2], 0.0, epsilon = 1e-9),
        "{:?}",
        out.unattained
    );
    assert!(out.unattained[3].abs() > 1e-3, "yaw cannot be attained: {:?}", out.unattained);
    assert!(out.u.iter().all(|&u| (0.0..=1.0).contains(&u)));
    assert!(
        approx::abs_diff_eq!(out.u[0], 0.86, epsilon = 0.01) && approx::abs_diff_eq!(out.u[4], 0.86, epsilon = 0.01),
        "#1 and #5 carry everything: {:?}",
        out.u
    );
    assert_eq!((out.u[1], out.u[5]), (0.0, 0.0));
}

#[test]
fn stuck_and_degraded_motors_are_accounted_for() {
    let m = load("mrfa-1").model(ModelKind::Origin);
    let mut h = vec![MotorHealth::Healthy; 6];
    h[0] = MotorHealth::Stuck(0.4);
    h[2] = MotorHealth::Degraded(0.7);
    let alloc = Allocator::new(&m, &h).unwrap();
    let w = m.hover_motor_wrench();
    let out = alloc.bounded(&w);
    assert_eq!(out.u[0], 0.4);
    let eff = m.effectiveness();
    let mut produced = Vector4::zeros();
    for i in 0..6 {
        let eta = if i == 2 { 0.7 } else { 1.0 };
        produced += Vector4::from_iterator(eff.column(i).iter().copied()) * out.u[i] * eta;
    }
    assert!((produced - w).norm() < 1e-9, "produced {produced:?} vs {w:?}");
}

#[test]
fn losing_3_and_4_is_rejected_as_rank_3_and_names_the_lost_axis() {
    let m = load("mrfa-1").model(ModelKind::Origin);
    let mut h = vec![MotorHealth::Healthy; 6];
    h[2] = MotorHealth::Dead;
    h[3] = MotorHealth::Dead;
    let err = Allocator::new(&m, &h).unwrap_err();
    assert!(err.to_string().contains("rank 3"), "{err}");
}

#[test]
fn the_acceleration_moment_is_the_weight_moment_scaled_by_a_over_g_and_vanishes_about_the_com() {
    let a = load("mrfa-1");
    let m = a.model(ModelKind::Origin);
    let g = m.params.gravity_m_s2;
    // MRFA-1's CoM is 0.1732 m along +x from #4: m r_c × a ẑ = (0, −m x_c a, 0) about #4.
    let am = m.acceleration_moment(2.0);
    approx::assert_abs_diff_eq!(am[2], m.gravity_wrench()[2] * 2.0 / g, epsilon = 1e-12);
    assert!(approx::abs_diff_eq!(am[2], -(1.41 * 0.173_205 * 2.0), epsilon = 1e-4), "{am}");
    assert!(am[0] == 0.0 && am[3] == 0.0 && approx::abs_diff_eq!(am[1], 0.0, epsilon = 1e-12));
    let about_com = a.model(ModelKind::Com).acceleration_moment(2.0);
    assert!(about_com.norm() < 1e-12, "{about_com}");
}
