//! A tiny deterministic pseudo-random generator for `no_std` weight
//! initialisation: SplitMix64 (Steele, Lea & Flood, *Fast splittable
//! pseudorandom number generators*, OOPSLA 2014; the seeding generator of
//! the xoshiro family).
//!
//! It is not cryptographic and not meant for simulation noise; it exists so
//! that [`super::bp_network::WeightInit::SeededUniform`] gives the same
//! weights on every machine and in every run, without `std` or an allocator.
//!
//! Each draw adds the golden-ratio increment `0x9E37_79B9_7F4A_7C15` to a
//! 64-bit state (wrapping) and returns a bijective mix of the new state, so
//! the sequence has period 2⁶⁴ and every seed, zero included, is valid.

use crate::Real;

/// SplitMix64 state: one `u64`; the same seed gives the same sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator whose first draw is the mix of `seed + 0x9E37_79B9_7F4A_7C15`.
    #[must_use]
    pub const fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The next 64 uniformly distributed bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform draw from `[0, 1)`: the top 53 bits of [`Self::next_u64`]
    /// times 2⁻⁵³ (every value is an exact multiple of 2⁻⁵³).
    pub fn next_unit(&mut self) -> Real {
        const SCALE: Real = 1.0 / (1u64 << 53) as Real;
        (self.next_u64() >> 11) as Real * SCALE
    }

    /// A uniform draw from `[−half_width, half_width)`:
    /// `half_width · (2·u − 1)` with `u` from [`Self::next_unit`].
    pub fn next_symmetric(&mut self, half_width: Real) -> Real {
        half_width * (2.0 * self.next_unit() - 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::SplitMix64;

    /// Reference values: the first outputs for seed 0 of Vigna's
    /// `splitmix64.c` (prng.di.unimi.it), recomputed independently with
    /// Python's arbitrary-precision integers.
    #[test]
    fn matches_reference_sequence() {
        let mut rng = SplitMix64::new(0);
        assert_eq!(rng.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(rng.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        assert_eq!(rng.next_u64(), 0x06C4_5D18_8009_454F);
    }

    #[test]
    fn unit_and_symmetric_draws_stay_in_range() {
        let mut rng = SplitMix64::new(42);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for _ in 0..10_000 {
            let u = rng.next_unit();
            assert!((0.0..1.0).contains(&u));
            let s = rng.next_symmetric(0.5);
            assert!((-0.5..0.5).contains(&s));
            lo = lo.min(s);
            hi = hi.max(s);
        }
        // 10 000 uniform draws cover the interval to within a few 1e-3.
        assert!(lo < -0.499 && hi > 0.499, "range [{lo}, {hi}]");
    }
}
