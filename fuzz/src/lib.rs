//! The fuzz targets' input decoder: libFuzzer's bytes as numbers, mostly
//! plausible (inside a given range) and sometimes any bit pattern at all
//! (NaN, infinities, huge, subnormal), so that coverage reaches past the
//! input checks. Running out of bytes gives zeros.

/// A cursor over the fuzzer's bytes.
pub struct Input<'a> {
    bytes: &'a [u8],
}

impl<'a> Input<'a> {
    /// Reads from `bytes`.
    #[must_use]
    pub fn new(bytes: &'a [u8]) -> Self {
        Self { bytes }
    }

    /// The next byte (0 when exhausted).
    pub fn byte(&mut self) -> u8 {
        match self.bytes.split_first() {
            Some((b, rest)) => {
                self.bytes = rest;
                *b
            }
            None => 0,
        }
    }

    /// The next eight bytes as a `u64`.
    pub fn u64(&mut self) -> u64 {
        (0..8).fold(0, |acc, _| (acc << 8) | u64::from(self.byte()))
    }

    /// The next four bytes as a `u32`.
    pub fn u32(&mut self) -> u32 {
        (0..4).fold(0, |acc, _| (acc << 8) | u32::from(self.byte()))
    }

    /// A number in `[lo, hi]` three times in four, else any `f64` bits.
    pub fn real(&mut self, lo: f64, hi: f64) -> f64 {
        if self.byte() < 192 {
            lo + (hi - lo) * f64::from(self.u32()) / f64::from(u32::MAX)
        } else {
            f64::from_bits(self.u64())
        }
    }

    /// `N` numbers of [`Self::real`].
    pub fn reals<const N: usize>(&mut self, lo: f64, hi: f64) -> [f64; N] {
        core::array::from_fn(|_| self.real(lo, hi))
    }

    /// Whether bytes remain.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }
}
