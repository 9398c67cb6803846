//! MATH.md §6–§7 and §12: the settling-time bound (22), Lemma 3, and the Fig.-5 experiment.

use array_coordinator::control::{
    bounds::{SplitVariant, lemma1_tmax, lemma3_delta, reaching_coefficients, reaching_tmax, reaching_tmax_closed_form},
    laws::{QKind, RKind, ReachingGains},
};

#[test]
fn theorem1_bound_is_1_48906_s_with_delta_0_99_and_1_47416_s_with_delta_1() {
    let g = ReachingGains::theorem1_demo();
    let t99 = reaching_tmax(&g, 1.0, 0.99, SplitVariant::Optimal);
    let t1 = reaching_tmax(&g, 1.0, 1.0, SplitVariant::Optimal);
    assert!(approx::abs_diff_eq!(t99, 1.48906, epsilon = 5e-6), "T_max(0.99) = {t99}");
    assert!(approx::abs_diff_eq!(t1, 1.47416, epsilon = 5e-6), "T_max(1) = {t1}");
    approx::assert_abs_diff_eq!(reaching_tmax_closed_form(&g, 1.0, 0.99), t99, epsilon = 1e-12);
}

#[test]
#[allow(clippy::approx_constant)] // 1.41421 is MATH.md's printed value of b, not √2 by intent
fn lemma2_coefficients_match_the_worked_numbers() {
    let (a, b, c, alpha, beta) = reaching_coefficients(&ReachingGains::theorem1_demo(), 1.0);
    assert!(
        approx::abs_diff_eq!(a, 4.28709, epsilon = 5e-5) && approx::abs_diff_eq!(b, 1.41421, epsilon = 5e-5) && c == 12.0,
        "a {a} b {b} c {c}"
    );
    assert_eq!((alpha, beta), (1.1, 0.5));
}

#[test]
fn split_at_one_variant_gives_1_48726_s() {
    let t = reaching_tmax(&ReachingGains::theorem1_demo(), 1.0, 1.0, SplitVariant::AtOne);
    assert!(approx::abs_diff_eq!(t, 1.48726, epsilon = 5e-5), "{t}");
}

#[test]
fn ref29_lemma1_bound_is_3_747_s() {
    let (a, b, _, alpha, beta) = reaching_coefficients(&ReachingGains::theorem1_demo(), 1.0);
    let t = lemma1_tmax(a, b, alpha, beta, 1.0);
    assert!(approx::abs_diff_eq!(t, 3.7468, epsilon = 5e-4), "{t}");
}

#[test]
fn lemma3_delta_solves_its_fixed_point_and_bounds_the_tanh_gap() {
    let d = lemma3_delta();
    approx::assert_abs_diff_eq!(d, (-(d + 1.0)).exp(), epsilon = 1e-12);
    assert!(approx::abs_diff_eq!(d, 0.2785, epsilon = 1e-4), "δ = {d}");
    for eps in [1e-3, 0.005, 0.1, 1.0, 7.0] {
        for i in -2000..=2000 {
            let eta = i as f64 * eps / 200.0;
            let gap = eta.abs() - eta * (eta / eps).tanh();
            assert!(gap >= -1e-15 && gap <= d * eps + 1e-12, "η {eta} ε {eps}: gap {gap}");
        }
    }
}

fn reach_time(g: &ReachingGains, x0: f64, d: impl Fn(f64, f64) -> f64) -> f64 {
    let f = |t: f64, x: f64| g.rate(x) + d(t, x);
    let (mut t, mut x, dt) = (0.0, x0, 1e-5);
    while t < 5.0 {
        let k1 = f(t, x);
        let k2 = f(t + dt / 2.0, x + dt / 2.0 * k1);
        let k3 = f(t + dt / 2.0, x + dt / 2.0 * k2);
        let k4 = f(t + dt, x + dt * k3);
        let nx = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        // RK4 on the discontinuous sign term can park a hair above 0: count |x| <= 1e-4 as reached.
        if nx.signum() != x0.signum() || nx.abs() <= 1e-4 {
            return t + dt * x / (x - nx);
        }
        x = nx;
        t += dt;
    }
    f64::INFINITY
}

#[test]
fn all_six_fig5_trajectories_reach_zero_before_1_489_s() {
    let g = ReachingGains::theorem1_demo();
    let want = [0.278, 0.283, 0.215, 0.243, 0.293, 0.297];
    for (x0, w) in [8.0, 10.0, -5.0, -14.0, 16.0, 20.0].into_iter().zip(want) {
        let t = reach_time(&g, x0, |t, _| (10.0 * t).sin());
        assert!(t < 1.489, "x0 {x0}: {t}");
        assert!(approx::abs_diff_eq!(t, w, epsilon = 1e-3), "x0 {x0}: {t} vs MATH.md §7.5 {w}");
    }
}

#[test]
fn worst_case_disturbance_from_far_away_still_settles_within_the_delta_1_bound() {
    // d = +d̄ sgn(x) pushes away from the origin; any q r ≥ |x|^p must settle within T_max(Δ=1).
    let t_bound = reaching_tmax(&ReachingGains::theorem1_demo(), 1.0, 1.0, SplitVariant::Optimal);
    for (q_kind, r_kind, mu) in
        [(QKind::Switching, RKind::Exponential, 0.1), (QKind::Switching, RKind::One, 1.0), (QKind::Power, RKind::One, 1.0)]
    {
        let g = ReachingGains { q_kind, r_kind, mu, ..ReachingGains::theorem1_demo() };
        let t = reach_time(&g, 1e4, |_, x| x.signum());
        assert!(t <= t_bound, "{q_kind:?}/{r_kind:?}: {t} > {t_bound}");
    }
}
