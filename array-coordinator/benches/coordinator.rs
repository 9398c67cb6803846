//! Criterion benchmarks: one control step, allocation at scale, ACAI.
//! `cargo bench -p array-coordinator`

use array_coordinator::{
    acai::acai,
    alloc::{Allocator, Method, MotorHealth},
    control::{ftsmc::Controller, gains::GainSet},
    coordinator::{Coordinator, Measurement},
};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use mrfa_shared::{
    Hand, ModuleSpec,
    array::ArrayConfig,
    model::{ArrayModel, ModelKind},
    params::ModuleParams,
    scenario::{ControlOptions, ControllerKind, Scenario},
};
use nalgebra::{DVector, Vector3, Vector4};
use std::hint::black_box;

/// A compact hexagonal blob of `n` cells, alternating spins.
fn blob(n: usize) -> Vec<ModuleSpec> {
    mrfa_shared::lattice::hex_blob(n)
        .into_iter()
        .enumerate()
        .map(|(i, cell)| ModuleSpec { id: i as u16 + 1, cell, hand: if i % 2 == 0 { Hand::Cw } else { Hand::Ccw } })
        .collect()
}

fn control_step(c: &mut Criterion) {
    let array = ArrayConfig::from_str(include_str!("../../deploy/arrays/mrfa-1.toml"), "mrfa-1").unwrap();
    let gains = GainSet::from_str(include_str!("../../deploy/params/fly.toml"), "fly").unwrap();
    let scenario = Scenario::from_str(include_str!("../../deploy/scenarios/flyable.toml"), "flyable").unwrap();
    let model = array.model(ModelKind::Origin);
    let options = ControlOptions { saturation: true, ..scenario.control.clone() };
    let mut coordinator =
        Coordinator::new(model, vec![MotorHealth::Healthy; 6], Controller::new(gains, ControllerKind::Ftsmc), scenario.profile, options, 4)
            .unwrap();
    // Hovering at 2 m between manoeuvres, with errors of the size the flights show.
    let meas = Measurement {
        z_m: 1.998,
        vz_m_s: 0.005,
        euler_rad: Vector3::new(0.002, -0.003, 0.001),
        body_rate_rad_s: Vector3::new(0.01, 0.0, -0.005),
    };
    let mut t = 3.6;
    c.bench_function("control_step_ftsmc_bounded_n6", |b| {
        b.iter(|| {
            t += 1e-6;
            black_box(coordinator.tick(black_box(t), black_box(&meas)).u[0])
        })
    });
}

fn allocation(c: &mut Criterion) {
    let mut g = c.benchmark_group("allocation");
    for n in [6usize, 64, 256, 1024] {
        let model = ArrayModel::new(&blob(n), &ModuleParams::default(), 1, ModelKind::Origin).unwrap();
        let alloc = Allocator::healthy(&model).unwrap();
        let hover = model.hover_motor_wrench();
        let in_box = hover + Vector4::new(0.05 * model.mass_kg * 9.81, 0.02 * n as f64, -0.02 * n as f64, 0.01 * n as f64);
        // Attainable, but only with motors at their bounds: a roll ramp u* clamped to [0, 1].
        // (12) leaves the box; the dual Newton tier runs.
        let y_max = model.pos_in_array_m.iter().map(|p| p.y.abs()).fold(0.0, f64::max);
        let u_star = DVector::from_iterator(n, model.pos_in_array_m.iter().map(|p| (0.45 + 0.9 * p.y / y_max).clamp(0.0, 1.0)));
        let w = model.effectiveness() * &u_star;
        let saturating = Vector4::new(w[0], w[1], w[2], w[3]);
        // Not attainable: a roll moment that drives (12) to u_max = 1.3; the exact
        // lexicographic fallback (simplex + active set) runs.
        let per_unit = alloc.unbounded(&(hover + Vector4::new(0.0, 1.0, 0.0, 0.0))).u - alloc.unbounded(&hover).u;
        let k = (1.3 - alloc.unbounded(&hover).u.max()) / per_unit.max();
        let infeasible = hover + Vector4::new(0.0, k, 0.0, 0.0);
        assert_eq!(alloc.bounded(&saturating).method, Method::DualNewton, "n = {n}");
        assert_eq!(alloc.bounded(&infeasible).method, Method::ExactFallback, "n = {n}");
        g.bench_with_input(BenchmarkId::new("bounded_in_box", n), &in_box, |b, w| b.iter(|| black_box(alloc.bounded(black_box(w)))));
        g.bench_with_input(BenchmarkId::new("bounded_saturating", n), &saturating, |b, w| {
            b.iter(|| black_box(alloc.bounded(black_box(w))))
        });
        if n <= 256 {
            g.bench_with_input(BenchmarkId::new("bounded_infeasible", n), &infeasible, |b, w| {
                b.iter(|| black_box(alloc.bounded(black_box(w))))
            });
        }
    }
    g.finish();
}

fn acai_bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("acai");
    for n in [6usize, 19, 64] {
        let model = ArrayModel::new(&blob(n), &ModuleParams::default(), 1, ModelKind::Origin).unwrap();
        let health = vec![MotorHealth::Healthy; n];
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| b.iter(|| black_box(acai(&model, &health))));
    }
    g.finish();
}

criterion_group!(benches, control_step, allocation, acai_bench);
criterion_main!(benches);
