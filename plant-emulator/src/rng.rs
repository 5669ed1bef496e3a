//! A tiny deterministic random number generator for sensor noise and dropouts:
//! xoshiro256++ (Blackman and Vigna) seeded through SplitMix64, with Gaussian samples by the
//! Box-Muller transform. In-crate so that a seed gives the same stream on every platform and
//! every version of the dependencies (the simulations must be deterministic per seed).

/// xoshiro256++ pseudo-random generator (not cryptographic; period 2^256 - 1).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Xoshiro256pp {
    words: [u64; 4],
}

/// One SplitMix64 step: advances `state` and returns the next output (used for seeding).
fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Xoshiro256pp {
    /// A generator whose whole stream is determined by `seed` (any value, 0 included).
    pub fn seed_from_u64(seed: u64) -> Self {
        let mut sm = seed;
        let words = [
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
        ];
        Self { words }
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.words;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// A uniform sample in [0, 1) with 53 random bits.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// Standard normal samples N(0, 1) by the Box-Muller transform (keeps the second value of
/// each pair for the next call).
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianSource {
    rng: Xoshiro256pp,
    spare: Option<f64>,
}

impl GaussianSource {
    /// A source whose stream is determined by `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: Xoshiro256pp::seed_from_u64(seed),
            spare: None,
        }
    }

    /// The next N(0, 1) sample.
    #[inline]
    pub fn standard_normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        // 1 - uniform is in (0, 1], so the logarithm is finite.
        let radius = (-2.0 * (1.0 - self.rng.uniform()).ln()).sqrt();
        let angle = std::f64::consts::TAU * self.rng.uniform();
        self.spare = Some(radius * angle.sin());
        radius * angle.cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_other_seed_other_stream() {
        let mut a = Xoshiro256pp::seed_from_u64(42);
        let mut b = Xoshiro256pp::seed_from_u64(42);
        let mut c = Xoshiro256pp::seed_from_u64(43);
        let sa: Vec<u64> = (0..16).map(|_| a.next_u64()).collect();
        let sb: Vec<u64> = (0..16).map(|_| b.next_u64()).collect();
        let sc: Vec<u64> = (0..16).map(|_| c.next_u64()).collect();
        assert_eq!(sa, sb);
        assert_ne!(sa, sc);
    }

    #[test]
    fn uniform_stays_in_unit_interval_with_mean_one_half() {
        let mut rng = Xoshiro256pp::seed_from_u64(7);
        let n = 100_000;
        let mut sum = 0.0;
        for _ in 0..n {
            let x = rng.uniform();
            assert!((0.0..1.0).contains(&x));
            sum += x;
        }
        let mean = sum / n as f64;
        // standard error of the mean is 1/sqrt(12 n) = 0.0009
        assert!((mean - 0.5).abs() < 0.005, "mean {mean}");
    }

    #[test]
    fn gaussian_has_zero_mean_unit_variance() {
        let mut g = GaussianSource::new(1);
        let n = 200_000;
        let (mut sum, mut sum_sq, mut beyond_3_sigma) = (0.0, 0.0, 0usize);
        for _ in 0..n {
            let z = g.standard_normal();
            sum += z;
            sum_sq += z * z;
            if z.abs() > 3.0 {
                beyond_3_sigma += 1;
            }
        }
        let mean = sum / n as f64;
        let var = sum_sq / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "variance {var}");
        // P(|z| > 3) = 0.0027 for a normal distribution
        let tail = beyond_3_sigma as f64 / n as f64;
        assert!((0.0015..0.004).contains(&tail), "tail fraction {tail}");
    }
}
