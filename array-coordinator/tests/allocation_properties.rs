//! Properties of the allocators on random connected lattice arrays (proptest).

use array_coordinator::alloc::{Allocator, MotorHealth};
use mrfa_shared::{
    Cell, Hand, ModuleSpec,
    model::{ArrayModel, ModelKind},
    params::ModuleParams,
};
use nalgebra::{DMatrix, DVector, Vector4};
use proptest::prelude::*;
use std::collections::BTreeSet;

/// A random connected polyhex of `n` cells grown from the origin, with random spins.
fn arb_array() -> impl Strategy<Value = Vec<ModuleSpec>> {
    (4usize..=12, proptest::collection::vec((0usize..64, any::<bool>()), 12)).prop_map(|(n, picks)| {
        let mut cells = vec![Cell::new(0, 0)];
        let mut set: BTreeSet<Cell> = cells.iter().copied().collect();
        let mut k = 0;
        while cells.len() < n {
            let frontier: Vec<Cell> =
                cells.iter().flat_map(|c| c.neighbours()).filter(|c| !set.contains(c)).collect::<BTreeSet<_>>().into_iter().collect();
            let c = frontier[picks[k % picks.len()].0 % frontier.len()];
            set.insert(c);
            cells.push(c);
            k += 1;
        }
        cells
            .into_iter()
            .enumerate()
            .map(|(i, cell)| ModuleSpec { id: i as u16 + 1, cell, hand: if picks[i].1 { Hand::Cw } else { Hand::Ccw } })
            .collect()
    })
}

fn model_of(modules: &[ModuleSpec]) -> Option<ArrayModel> {
    ArrayModel::new(modules, &ModuleParams::default(), modules[0].id, ModelKind::Origin).ok()
}

fn produced(model: &ArrayModel, u: &DVector<f64>) -> Vector4<f64> {
    let w = model.effectiveness() * u;
    Vector4::new(w[0], w[1], w[2], w[3])
}

fn null_space(b: &DMatrix<f64>) -> Vec<DVector<f64>> {
    let n = b.ncols();
    let svd = b.clone().svd(false, true);
    let vt = svd.v_t.unwrap();
    // Full V is not returned for wide matrices: complete the basis by projecting unit vectors.
    let row_space: Vec<DVector<f64>> = (0..vt.nrows()).map(|r| vt.row(r).transpose()).collect();
    let mut basis: Vec<DVector<f64>> = Vec::new();
    for i in 0..n {
        let mut v = DVector::zeros(n);
        v[i] = 1.0;
        for r in row_space.iter().chain(basis.iter()) {
            let d = r.dot(&v);
            v -= r * d;
        }
        if v.norm() > 1e-8 {
            basis.push(v.normalize());
        }
    }
    basis
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn pseudo_inverse_meets_the_wrench_with_minimum_norm(modules in arb_array(), w in proptest::array::uniform4(-5.0f64..5.0), coef in proptest::collection::vec(-1.0f64..1.0, 12)) {
        let Some(model) = model_of(&modules) else { return Ok(()) };
        let alloc = Allocator::healthy(&model).unwrap();
        let wrench = model.hover_motor_wrench() + Vector4::from(w);
        let a = alloc.unbounded(&wrench);
        prop_assert!((produced(&model, &a.u) - wrench).norm() < 1e-9 * (1.0 + wrench.norm()));
        prop_assert!(a.unattained.norm() < 1e-9 * (1.0 + wrench.norm()));
        for (z, c) in null_space(&model.effectiveness()).iter().zip(&coef) {
            let perturbed = &a.u + z * *c;
            prop_assert!(perturbed.norm() >= a.u.norm() - 1e-12, "null-space step lowered the norm");
        }
    }

    #[test]
    fn bounded_equals_the_pseudo_inverse_whenever_that_is_in_bounds(modules in arb_array(), w in proptest::array::uniform4(-0.5f64..0.5)) {
        let Some(model) = model_of(&modules) else { return Ok(()) };
        let alloc = Allocator::healthy(&model).unwrap();
        let wrench = model.hover_motor_wrench() + Vector4::from(w);
        let plain = alloc.unbounded(&wrench);
        let bounded = alloc.bounded(&wrench);
        if plain.u.iter().all(|&u| (0.0..=1.0).contains(&u)) {
            prop_assert!((&plain.u - &bounded.u).amax() <= 1e-12);
        }
        prop_assert!(bounded.u.iter().all(|&u| (0.0..=1.0).contains(&u)));
    }

    #[test]
    fn an_attainable_wrench_is_always_attained_with_no_more_energy_than_a_known_solution(
        modules in arb_array(),
        u_star in proptest::collection::vec(prop_oneof![Just(0.0), Just(1.0), 0.0f64..1.0], 12),
    ) {
        let Some(model) = model_of(&modules) else { return Ok(()) };
        let n = model.len();
        let u_star = DVector::from_iterator(n, u_star.into_iter().take(n));
        let wrench = produced(&model, &u_star);
        let a = Allocator::healthy(&model).unwrap().bounded(&wrench);
        prop_assert!(a.u.iter().all(|&u| (0.0..=1.0).contains(&u)));
        prop_assert!(a.unattained.norm() < 1e-7 * (1.0 + wrench.norm()), "unattained {:?} ({:?})", a.unattained, a.method);
        prop_assert!(a.u.norm() <= u_star.norm() + 1e-7, "{} > {}", a.u.norm(), u_star.norm());
    }

    #[test]
    fn when_infeasible_roll_and_pitch_are_kept_first_then_thrust(
        modules in arb_array(),
        u_star in proptest::collection::vec(0.0f64..1.0, 12),
        extra_thrust in prop_oneof![-1000.0f64..-200.0, 200.0f64..1000.0],
        extra_yaw in -20.0f64..20.0,
    ) {
        let Some(model) = model_of(&modules) else { return Ok(()) };
        let n = model.len();
        let u_star = DVector::from_iterator(n, u_star.into_iter().take(n));
        let reachable = produced(&model, &u_star);
        // Thrust far beyond (or below) anything the motors can do; roll and pitch attainable (by u*).
        let wrench = reachable + Vector4::new(extra_thrust, 0.0, 0.0, extra_yaw);
        let a = Allocator::healthy(&model).unwrap().bounded(&wrench);
        prop_assert!(a.u.iter().all(|&u| (0.0..=1.0).contains(&u)));
        prop_assert!(approx::abs_diff_eq!(a.unattained[1], 0.0, epsilon = 1e-7) && approx::abs_diff_eq!(a.unattained[2], 0.0, epsilon = 1e-7), "roll/pitch given up: {:?}", a.unattained);
        prop_assert!(approx::abs_diff_eq!(a.unattained[0], 0.0, epsilon = extra_thrust.abs() + 1e-7), "thrust worse than u*: {:?}", a.unattained);
    }

    #[test]
    fn a_dead_motor_gets_zero_and_the_rest_still_meet_the_wrench(modules in arb_array(), dead in 0usize..12) {
        let Some(model) = model_of(&modules) else { return Ok(()) };
        let mut h = vec![MotorHealth::Healthy; model.len()];
        h[dead % model.len()] = MotorHealth::Dead;
        let Ok(alloc) = Allocator::new(&model, &h) else { return Ok(()) };
        let a = alloc.unbounded(&model.hover_motor_wrench());
        prop_assert_eq!(a.u[dead % model.len()], 0.0);
        prop_assert!((produced(&model, &a.u) - model.hover_motor_wrench()).norm() < 1e-9);
    }
}
