//! A small seeded random source (xoshiro256** seeded by SplitMix64; Box–Muller normals, and
//! ziggurat normals for the sensor noise).
//!
//! Written out here rather than taken from `rand` on purpose: the noise realisations are part of
//! the test expectations (seeded runs, lockstep-vs-in-process reproduction), so the stream must
//! never change under a dependency upgrade.

/// Deterministic pseudo-random generator.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
    spare_normal: Option<f64>,
}

fn splitmix64(x: &mut u64) -> u64 {
    *x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    /// A generator for `seed` and an independent `stream` (e.g. one per disturbance channel).
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut x = seed ^ stream.wrapping_mul(0xD6E8_FEB8_6659_FD93);
        let s = [splitmix64(&mut x), splitmix64(&mut x), splitmix64(&mut x), splitmix64(&mut x)];
        Self { s, spare_normal: None }
    }

    /// Next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1).
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal, by Box–Muller (two a pair: the gusts and disturbances).
    #[inline]
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare_normal.take() {
            return z;
        }
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        let radius = (-2.0 * u1.ln()).sqrt();
        let angle = std::f64::consts::TAU * u2;
        self.spare_normal = Some(radius * angle.sin());
        radius * angle.cos()
    }

    /// Standard normal, by the ziggurat method ([`ziggurat`]): the plant's sensor noise, drawn
    /// 8 times a tick and module, where Box–Muller cost ≈ 15 % of the in-process simulation.
    /// It draws from the same generator state (never from [`Self::normal`]'s spare).
    #[inline]
    pub fn fast_normal(&mut self) -> f64 {
        ziggurat::normal(self)
    }
}

mod ziggurat;

/// Zero-order-held Gaussian noise redrawn every `period_s` (Simulink band-limited white noise
/// semantics when σ = √(power / period)).
#[derive(Debug, Clone)]
pub struct HeldNoise {
    rng: Rng,
    sigma: f64,
    period_s: f64,
    index: i64,
    value: f64,
    /// Below this time the held interval is certainly still `index` (a margin far above the
    /// round-off of the exact rule in [`Self::at`]), so most calls skip the division.
    hold_until_s: f64,
}

impl HeldNoise {
    /// Noise of standard deviation `sigma`, redrawn every `period_s`.
    pub fn new(seed: u64, stream: u64, sigma: f64, period_s: f64) -> Self {
        Self { rng: Rng::new(seed, stream), sigma, period_s, index: -1, value: 0.0, hold_until_s: f64::NEG_INFINITY }
    }
    /// Band-limited white noise of the given power and sample time.
    pub fn band_limited(seed: u64, stream: u64, power: f64, sample_time_s: f64) -> Self {
        Self::new(seed, stream, (power / sample_time_s).sqrt(), sample_time_s)
    }
    /// The held value at time `t_s` (time must not go back past the current hold interval).
    #[inline]
    pub fn at(&mut self, t_s: f64) -> f64 {
        if t_s < self.hold_until_s { self.value } else { self.advance(t_s) }
    }

    /// [`Self::at`] past the fast path: draws up to the interval of `t_s`.
    #[inline(never)]
    fn advance(&mut self, t_s: f64) -> f64 {
        if self.sigma == 0.0 || self.period_s <= 0.0 {
            // No noise: 0 (the value it was made with) at every time.
            self.hold_until_s = f64::INFINITY;
            return 0.0;
        }
        // The tiny offset makes t = k·period land in interval k despite round-off.
        let k = ((t_s + 1e-12) / self.period_s).floor() as i64;
        while self.index < k {
            self.value = self.sigma * self.rng.normal();
            self.index += 1;
        }
        // The next interval starts at (index + 1)·period − 1e-12 by the rule above; the
        // relative margin of 1e-9 keeps every time that the rule could round into it out of
        // the fast path (the rule's round-off is ≈ 1e-16 relative).
        self.hold_until_s = (self.index + 1) as f64 * self.period_s * (1.0 - 1e-9) - 1e-12;
        self.value
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_have_unit_variance() {
        let mut r = Rng::new(7, 0);
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(approx::abs_diff_eq!(mean, 0.0, epsilon = 0.01), "mean {mean}");
        assert!(approx::abs_diff_eq!(var, 1.0, epsilon = 0.01), "variance {var}");
    }

    #[test]
    fn the_fast_path_holds_exactly_what_the_interval_rule_gives() {
        // The rule of `at` without the fast path, on a fresh stream each time.
        let exact = |ts: &[f64]| {
            let mut w = HeldNoise::new(3, 4, 1.0, 0.0005);
            ts.iter()
                .map(|&t| {
                    w.hold_until_s = f64::NEG_INFINITY;
                    w.at(t)
                })
                .collect::<Vec<_>>()
        };
        // Physics steps of 0.5 ms and of 0.25 ms, boundaries hit exactly and by round-off.
        let ts: Vec<f64> = (0..20_000).map(|k| k as f64 * 0.00025).chain((0..5_000).map(|k| 5.0 + k as f64 * 1e-4 / 3.0)).collect();
        let mut w = HeldNoise::new(3, 4, 1.0, 0.0005);
        let fast: Vec<f64> = ts.iter().map(|&t| w.at(t)).collect();
        assert_eq!(fast, exact(&ts));
        assert!(fast.windows(2).any(|p| p[0] != p[1]) && fast.windows(2).any(|p| p[0] == p[1]));
    }

    #[test]
    #[allow(clippy::approx_constant)] // 0.7071 is MATH.md §11's printed σ
    fn band_limited_noise_holds_for_one_sample_time_and_has_the_simulink_sigma() {
        let mut w = HeldNoise::band_limited(1, 2, 0.05, 0.1);
        assert_eq!(w.at(0.0), w.at(0.0999));
        assert_ne!(w.at(0.0999), w.at(0.1));
        approx::assert_abs_diff_eq!(w.sigma, 0.7071, epsilon = 1e-4);
    }
}
