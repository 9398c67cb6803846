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
    scenario::{ControllerKind, Scenario},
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

/// One control step as flown: the `flyable` flight on its 1 ms grid, the measurement on the
/// reference with errors of the size the flights show (0.2 cm, 0.2°), so that the bench walks
/// the phases a flight walks (idle, climb, doublets, turn, landing) with the allocation tiers
/// they need. The mean of a step over the whole flight is what the in-process `flyable` bench
/// (deploy/benches/sim.rs) pays per tick besides the physics. (An earlier version froze a hover
/// measurement while the clock ran on: the errors grew with criterion's iteration count, the
/// allocation saturated, and the figure — 6.8 µs — exceeded the whole simulated tick, 1.2 µs.)
fn control_step(c: &mut Criterion) {
    let array = ArrayConfig::from_str(include_str!("../../deploy/arrays/mrfa-1.toml"), "mrfa-1").unwrap();
    let gains = GainSet::from_str(include_str!("../../deploy/params/fly.toml"), "fly").unwrap();
    let scenario = Scenario::from_str(include_str!("../../deploy/scenarios/flyable.toml"), "flyable").unwrap();
    let fresh = Coordinator::new(
        array.model(ModelKind::Origin),
        vec![MotorHealth::Healthy; 6],
        Controller::new(gains, ControllerKind::Ftsmc),
        scenario.profile.clone(),
        scenario.control.clone(),
        4,
    )
    .unwrap();
    let dt_s = scenario.control_dt_s();
    let flight: Vec<(f64, Measurement)> = (0..scenario.ticks())
        .map(|k| {
            let t_s = k as f64 * dt_s;
            let r = scenario.profile.at(t_s);
            let error = if k % 2 == 0 { 1.0 } else { -1.0 };
            let meas = Measurement {
                z_m: r[0].value + 0.002 * error,
                vz_m_s: r[0].d1,
                euler_rad: Vector3::new(r[1].value, r[2].value, r[3].value) + Vector3::repeat(0.2f64.to_radians() * error),
                body_rate_rad_s: Vector3::new(r[1].d1, r[2].d1, r[3].d1),
            };
            (t_s, meas)
        })
        .collect();
    let mut coordinator = fresh.clone();
    let mut k = 0;
    c.bench_function("control_step_ftsmc_bounded_n6_flyable", |b| {
        b.iter(|| {
            if k == flight.len() {
                // The next flight (the copy is once per 20 500 steps).
                coordinator = fresh.clone();
                k = 0;
            }
            let (t_s, meas) = &flight[k];
            k += 1;
            black_box(coordinator.tick(black_box(*t_s), black_box(meas)).u[0])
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
