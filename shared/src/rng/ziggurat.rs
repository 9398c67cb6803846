//! Standard normals by the ziggurat method (Marsaglia & Tsang 2000, in the floating-point form
//! of Doornik 2005, "An improved ziggurat method to generate normal random samples"): 128 strips
//! of equal area under e^{−x²/2}; a draw takes one 64-bit word and, about 99 % of the time, one
//! multiply and one compare. The rest falls into a strip's wedge (one `exp` pair) or the tail
//! beyond R (Marsaglia's exponential method). Box–Muller takes a `log`, a `sincos` and a `sqrt`
//! for two normals; with this generator for the sensor noise the in-process simulation took
//! 0.90× the time (`cargo bench -p mrfa --bench sim`, 5 interleaved runs).

use super::Rng;
use std::sync::LazyLock;

/// Strips.
const STRIPS: usize = 128;
/// Where the tail begins (Doornik's R for 128 strips).
const R: f64 = 3.442619855899;
/// The area of each strip (and of the base strip with the tail).
const V: f64 = 9.91256303526217e-3;

/// x of each strip's top edge (x[0]: the base strip's width V / f(R)) and the ratio of the
/// next strip's x to this one's.
struct Tables {
    x: [f64; STRIPS + 1],
    ratio: [f64; STRIPS],
}

static TABLES: LazyLock<Tables> = LazyLock::new(|| {
    let mut x = [0.0; STRIPS + 1];
    let mut f = (-0.5 * R * R).exp();
    x[0] = V / f;
    x[1] = R;
    for i in 2..STRIPS {
        x[i] = (-2.0 * (V / x[i - 1] + f).ln()).sqrt();
        f = (-0.5 * x[i] * x[i]).exp();
    }
    x[STRIPS] = 0.0;
    let ratio = std::array::from_fn(|i| x[i + 1] / x[i]);
    Tables { x, ratio }
});

/// One standard normal from `rng`.
#[inline]
pub(super) fn normal(rng: &mut Rng) -> f64 {
    let t = &*TABLES;
    loop {
        let bits = rng.next_u64();
        // The top 53 bits give u in [−1, 1), the low 7 (disjoint from them) the strip.
        let u = 2.0 * ((bits >> 11) as f64 * (1.0 / (1u64 << 53) as f64)) - 1.0;
        let i = (bits & (STRIPS as u64 - 1)) as usize;
        if u.abs() < t.ratio[i] {
            return u * t.x[i];
        }
        if let Some(x) = outside_the_box(rng, t, i, u) {
            return x;
        }
    }
}

/// The rare rest of a draw: the tail (base strip) or the wedge of strip `i`; None: draw again.
#[inline(never)]
fn outside_the_box(rng: &mut Rng, t: &Tables, i: usize, u: f64) -> Option<f64> {
    if i == 0 {
        return Some(tail(rng, u < 0.0));
    }
    let x = u * t.x[i];
    let f0 = (-0.5 * (t.x[i] * t.x[i] - x * x)).exp();
    let f1 = (-0.5 * (t.x[i + 1] * t.x[i + 1] - x * x)).exp();
    (f1 + rng.uniform() * (f0 - f1) < 1.0).then_some(x)
}

/// A normal beyond R, by Marsaglia's method (1964).
fn tail(rng: &mut Rng, negative: bool) -> f64 {
    loop {
        // 1 − uniform is in (0, 1]: the logarithms are finite.
        let x = (1.0 - rng.uniform()).ln() / R;
        let y = (1.0 - rng.uniform()).ln();
        if -2.0 * y >= x * x {
            return if negative { x - R } else { R - x };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Φ(z), with erfc from Abramowitz & Stegun 7.1.26 (|error| < 1.5e-7).
    fn phi(z: f64) -> f64 {
        let x = z.abs() / std::f64::consts::SQRT_2;
        let t = 1.0 / (1.0 + 0.3275911 * x);
        let poly = t * (0.254829592 + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))));
        let erfc = poly * (-x * x).exp();
        if z >= 0.0 { 1.0 - 0.5 * erfc } else { 0.5 * erfc }
    }

    #[test]
    fn the_strips_close_at_zero_and_each_has_the_same_area() {
        let t = &*TABLES;
        // The last strip's top edge (x[127]) is small and the recursion ends near f = 1.
        assert!(t.x[STRIPS - 1] > 0.0 && t.x[STRIPS - 1] < 0.3, "x[127] = {}", t.x[STRIPS - 1]);
        let f = |x: f64| (-0.5 * x * x).exp();
        for i in 1..STRIPS - 1 {
            // A strip's rectangle: width x[i], height f(x[i+1]) − f(x[i]).
            let area = t.x[i] * (f(t.x[i + 1]) - f(t.x[i]));
            assert!((area - V).abs() < 1e-9, "strip {i}: area {area}");
        }
    }

    #[test]
    fn draws_follow_the_standard_normal_in_the_body_and_the_tails() {
        let mut r = Rng::new(11, 3);
        let n = 2_000_000;
        let xs: Vec<f64> = (0..n).map(|_| normal(&mut r)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.003, "mean {mean}");
        assert!((var - 1.0).abs() < 0.004, "variance {var}");
        for z in [-3.0, -2.0, -1.0, -0.3, 0.0, 0.5, 1.0, 2.0, 3.0, R, 4.0] {
            let below = xs.iter().filter(|&&x| x < z).count() as f64 / n as f64;
            let want = phi(z);
            // Five binomial standard deviations.
            let tol = 5.0 * (want * (1.0 - want) / n as f64).sqrt() + 1e-6;
            assert!((below - want).abs() < tol, "P(X < {z}) = {below}, the normal's {want}");
        }
        let beyond = xs.iter().filter(|x| x.abs() > R).count();
        assert!(beyond > 0, "no draw from the tails");
    }

    #[test]
    fn a_seed_gives_the_same_draws() {
        let (mut a, mut b) = (Rng::new(5, 9), Rng::new(5, 9));
        let (xa, xb): (Vec<f64>, Vec<f64>) = (0..1000).map(|_| (normal(&mut a), normal(&mut b))).unzip();
        assert_eq!(xa, xb);
    }
}
