//! The run's randomness: a counter-based generator, so that every random decision is a pure
//! function of `(seed, stream, tick)`. Nothing depends on the order in which decisions are drawn,
//! so the multi-process and the in-process runs, and a run and its replay, agree bit for bit.
//!
//! A draw is xxh3-64 over the four words `(seed, stream, tick, lane)`: xxh3 passes SMHasher's
//! avalanche tests, which is what a counter-based generator needs (each output bit depends on
//! every input bit), and the trace digest uses it too. It lives in the contract because the plant draws its
//! sensors' noise from it, in its own process.

use xxhash_rust::xxh3::xxh3_64;

/// A named sequence of draws within a run: faults and wind models each take their own.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stream {
    seed: u64,
    id: u64,
}

impl Stream {
    /// Stream `id` of the run seeded with `seed`.
    pub fn new(seed: u64, id: u64) -> Self {
        Self { seed, id }
    }

    fn bits(&self, tick: u64, lane: u64) -> u64 {
        let mut words = [0u8; 32];
        for (i, w) in [self.seed, self.id, tick, lane].iter().enumerate() {
            words[i * 8..i * 8 + 8].copy_from_slice(&w.to_le_bytes());
        }
        xxh3_64(&words)
    }

    /// Uniform on `[0, 1)`, 53 bits.
    pub fn uniform(&self, tick: u64, lane: u64) -> f64 {
        (self.bits(tick, lane) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform integer on `0..=max`.
    pub fn below_or_equal(&self, tick: u64, lane: u64, max: u64) -> u64 {
        // 64-bit multiply-shift: bias below 2⁻³² for the small ranges used here.
        ((self.bits(tick, lane) as u128 * (max as u128 + 1)) >> 64) as u64
    }

    /// Standard normal (Box–Muller on lanes `2·lane` and `2·lane + 1`).
    pub fn normal(&self, tick: u64, lane: u64) -> f64 {
        let u1 = 1.0 - self.uniform(tick, 2 * lane); // (0, 1]: ln is finite
        let u2 = self.uniform(tick, 2 * lane + 1);
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_pure_functions_with_the_right_moments() {
        let s = Stream::new(7, 3);
        assert_eq!(s.uniform(10, 0), Stream::new(7, 3).uniform(10, 0));
        assert_ne!(s.uniform(10, 0), Stream::new(8, 3).uniform(10, 0));
        assert_ne!(s.uniform(10, 0), Stream::new(7, 4).uniform(10, 0));
        let n = 200_000u64;
        let (mut sum, mut sum_sq, mut below) = (0.0, 0.0, 0u64);
        let mut counts = [0u64; 4];
        for k in 0..n {
            let z = s.normal(k, 0);
            sum += z;
            sum_sq += z * z;
            below += u64::from(s.uniform(k, 9) < 0.2);
            counts[s.below_or_equal(k, 5, 3) as usize] += 1;
        }
        let mean = sum / n as f64;
        let var = sum_sq / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01 && (var - 1.0).abs() < 0.015, "mean {mean}, var {var}");
        assert!((below as f64 / n as f64 - 0.2).abs() < 0.005);
        for c in counts {
            assert!((c as f64 / n as f64 - 0.25).abs() < 0.005, "{counts:?}");
        }
    }
}
