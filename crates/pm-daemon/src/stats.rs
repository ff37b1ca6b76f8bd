//! Loop statistics without allocation in the loop: fixed-bucket histograms
//! built at start-up, updated in O(1) per cycle.
//!
//! Per cycle (see [`crate::daemon`] for where each time is taken):
//! * **period**: time between consecutive wake-ups on a feedback frame;
//!   **jitter** `|period − nominal|`;
//! * **compute**: from the wake-up to the command sent (drain, checks,
//!   controller, publish);
//! * **latency**: from the feedback frame's timestamp (the drives read their
//!   sensors) to the command sent: what the drives wait for;
//! * **overrun**: a cycle whose latency exceeds one period (its command
//!   reached the drives after their next tick).

/// Sub-buckets per power of two: values are kept to 1/32 (about 3 %).
const SUB: u64 = 32;
/// Buckets: exact below [`SUB`] ns, then [`SUB`] per power of two up to 2⁶⁴.
const BUCKETS: usize = (SUB + (64 - 5) * SUB) as usize;

/// A log-linear histogram of durations (ns): exact below 32 ns, then 32
/// buckets per power of two (3 % resolution at any scale, from a 1 µs
/// jitter to a 100 ms stall), 1920 buckets in all; exact maximum, count
/// and mean. A quantile costs one pass over the buckets.
#[derive(Debug, Clone)]
pub struct Histogram {
    buckets: Box<[u64]>,
    count: u64,
    max: u64,
    sum: u128,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

/// Bucket of `v`.
fn bucket(v: u64) -> usize {
    if v < SUB {
        return v as usize;
    }
    let e = 63 - u64::from(v.leading_zeros());
    let sub = (v >> (e - 5)) & (SUB - 1);
    (SUB + (e - 5) * SUB + sub) as usize
}

/// Lower edge and width of bucket `i`.
fn edges(i: usize) -> (u64, u64) {
    let i = i as u64;
    if i < SUB {
        return (i, 1);
    }
    let shift = (i - SUB) / SUB;
    let sub = (i - SUB) % SUB;
    ((SUB + sub) << shift, 1 << shift)
}

impl Histogram {
    /// An empty histogram; allocates here only.
    #[must_use]
    pub fn new() -> Self {
        Self {
            buckets: vec![0; BUCKETS].into_boxed_slice(),
            count: 0,
            max: 0,
            sum: 0,
        }
    }

    /// Adds one value (ns).
    pub fn record(&mut self, value_ns: u64) {
        if let Some(b) = self.buckets.get_mut(bucket(value_ns)) {
            *b += 1;
        }
        self.count += 1;
        self.max = self.max.max(value_ns);
        self.sum += u128::from(value_ns);
    }

    /// Values recorded.
    #[must_use]
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Largest value (ns; 0 if empty).
    #[must_use]
    pub fn max(&self) -> u64 {
        self.max
    }

    /// Mean (ns; 0 if empty).
    #[must_use]
    pub fn mean(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.sum as f64 / self.count as f64
        }
    }

    /// The `q`-quantile (0–1), as the upper edge of its bucket capped at the
    /// maximum (ns; 0 if empty).
    #[must_use]
    pub fn quantile(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (i, b) in self.buckets.iter().enumerate() {
            seen += b;
            if seen >= rank {
                let (lower, width) = edges(i);
                return (lower + (width - 1)).min(self.max);
            }
        }
        self.max
    }

    /// `[p50, p99, max]` (ns).
    #[must_use]
    pub fn summary(&self) -> [u64; 3] {
        [self.quantile(0.5), self.quantile(0.99), self.max]
    }

    /// Counts of values in `[edges[i], edges[i+1])` (ns), plus one last count
    /// for `≥ edges[last]`, at bucket resolution.
    #[must_use]
    pub fn binned(&self, bin_edges: &[u64]) -> Vec<u64> {
        let mut out = vec![0; bin_edges.len()];
        for (i, b) in self.buckets.iter().enumerate() {
            let (lower, _) = edges(i);
            if let Some(j) = bin_edges.iter().rposition(|e| lower >= *e) {
                out[j] += b;
            }
        }
        out
    }
}

/// The statistics of one loop.
#[derive(Debug, Clone)]
pub struct LoopStats {
    /// Nominal period (ns).
    pub period_ns: u64,
    /// `|period − nominal|` (ns).
    pub jitter: Histogram,
    /// Compute time per cycle (ns).
    pub compute: Histogram,
    /// Feedback-to-command latency (ns).
    pub latency: Histogram,
    /// Cycles whose latency exceeded a period.
    pub overruns: u64,
    /// Feedback frames never processed (a newer one was taken instead).
    pub skipped_frames: u64,
}

impl LoopStats {
    /// Empty statistics for a loop of `period_ns`.
    #[must_use]
    pub fn new(period_ns: u64) -> Self {
        Self {
            period_ns,
            jitter: Histogram::new(),
            compute: Histogram::new(),
            latency: Histogram::new(),
            overruns: 0,
            skipped_frames: 0,
        }
    }

    /// The report printed on exit.
    #[must_use]
    pub fn report(&self) -> String {
        let us = |ns: u64| ns as f64 / 1000.0;
        let line = |name: &str, h: &Histogram| {
            let [p50, p99, max] = h.summary();
            format!(
                "{name:<10} p50 {:8.1} µs  p99 {:8.1} µs  max {:8.1} µs  mean {:8.1} µs  (n = {})\n",
                us(p50),
                us(p99),
                us(max),
                h.mean() / 1000.0,
                h.count()
            )
        };
        let mut s = format!(
            "loop statistics (nominal period {:.1} µs)\n",
            us(self.period_ns)
        );
        s += &line("jitter", &self.jitter);
        s += &line("compute", &self.compute);
        s += &line("latency", &self.latency);
        s += &format!(
            "overruns {} (latency > 1 period), skipped feedback frames {}\n",
            self.overruns, self.skipped_frames
        );
        let edges = [
            0, 1_000, 2_000, 5_000, 10_000, 20_000, 50_000, 100_000, 200_000, 500_000,
        ];
        let counts = self.jitter.binned(&edges);
        s += "jitter histogram:\n";
        let total = self.jitter.count().max(1) as f64;
        for (i, c) in counts.iter().enumerate() {
            let label = match edges.get(i + 1) {
                Some(hi) => format!("{:>5}–{:<5} µs", edges[i] / 1000, hi / 1000),
                None => format!("   ≥ {:<6} µs", edges[i] / 1000),
            };
            let bar = "#".repeat(((*c as f64 / total) * 50.0).ceil() as usize);
            s += &format!("  {label} {c:>9} {bar}\n");
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_tile_the_line() {
        let mut next = 0;
        for i in 0..BUCKETS {
            let (lower, width) = edges(i);
            assert_eq!(lower, next, "bucket {i}");
            assert_eq!(bucket(lower), i);
            assert_eq!(bucket(lower + (width - 1)), i);
            next = lower.wrapping_add(width);
        }
        assert_eq!(next, 0, "the last bucket ends at 2^64");
    }

    #[test]
    fn quantiles_are_within_the_resolution() {
        let mut h = Histogram::new();
        for v in 1..=1000 {
            h.record(v * 1000);
        }
        assert_eq!(h.count(), 1000);
        assert_eq!(h.max(), 1_000_000);
        let p50 = h.quantile(0.5) as f64;
        assert!((p50 / 500_000.0 - 1.0).abs() < 1.0 / 32.0, "{p50}");
        let p99 = h.quantile(0.99) as f64;
        assert!((p99 / 990_000.0 - 1.0).abs() < 1.0 / 32.0, "{p99}");
        assert_eq!(h.quantile(1.0), 1_000_000);
        // 2¹⁹ ns is a bucket edge, so the bins are exact there.
        assert_eq!(h.binned(&[0, 1 << 19]), vec![524, 476]);
    }

    #[test]
    fn small_values_are_exact() {
        let mut h = Histogram::new();
        h.record(7);
        h.record(7);
        h.record(9);
        assert_eq!(h.summary(), [7, 9, 9]);
    }
}
