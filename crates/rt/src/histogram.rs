//! Fixed-size histograms of durations in ns, for wake-up latency and compute time.
//!
//! Linear bins of `bin_ns` (default 1 µs) up to `bins × bin_ns` (default 2048 bins, ≈ 2 ms), plus
//! an overflow count; the exact minimum, maximum and sum are kept beside the bins. The bins are
//! allocated once by [`Histogram::new`]; [`record`](Histogram::record),
//! [`stats`](Histogram::stats) and [`reset`](Histogram::reset) never allocate.
//!
//! A percentile is reported as the lower edge of the bin that holds the sample of that rank,
//! clamped to `[min, max]`: exact for data on the bin grid, otherwise low by less than one bin.
//! A rank that falls in the overflow is reported as the maximum.

/// Default bin width: 1 µs.
pub const DEFAULT_BIN_NS: u64 = 1_000;
/// Default number of bins: 2048 (≈ 2 ms at 1 µs).
pub const DEFAULT_BINS: usize = 2048;

/// Summary of a histogram, ns. All zero when `count == 0`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Stats {
    /// Number of samples.
    pub count: u64,
    /// Smallest sample (exact).
    pub min: u64,
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// 99.9th percentile.
    pub p999: u64,
    /// Largest sample (exact).
    pub max: u64,
    /// Mean (exact, rounded down).
    pub mean: u64,
}

/// A histogram of durations in ns (see the module docs for its resolution).
#[derive(Debug, Clone)]
pub struct Histogram {
    bin_ns: u64,
    bins: Box<[u64]>,
    overflow: u64,
    count: u64,
    min: u64,
    max: u64,
    sum: u128,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new(DEFAULT_BIN_NS, DEFAULT_BINS)
    }
}

impl Histogram {
    /// A histogram of `bins` bins of `bin_ns` each (both at least 1).
    pub fn new(bin_ns: u64, bins: usize) -> Self {
        Self {
            bin_ns: bin_ns.max(1),
            bins: vec![0; bins.max(1)].into_boxed_slice(),
            overflow: 0,
            count: 0,
            min: u64::MAX,
            max: 0,
            sum: 0,
        }
    }

    /// Adds one sample.
    pub fn record(&mut self, value_ns: u64) {
        let bin = value_ns / self.bin_ns;
        match usize::try_from(bin).ok().and_then(|i| self.bins.get_mut(i)) {
            Some(slot) => *slot += 1,
            None => self.overflow += 1,
        }
        self.count += 1;
        self.min = self.min.min(value_ns);
        self.max = self.max.max(value_ns);
        self.sum += u128::from(value_ns);
    }

    /// Number of samples.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Number of samples beyond the last bin.
    pub fn overflow(&self) -> u64 {
        self.overflow
    }

    /// Empties the histogram (keeps its bins).
    pub fn reset(&mut self) {
        self.bins.fill(0);
        self.overflow = 0;
        self.count = 0;
        self.min = u64::MAX;
        self.max = 0;
        self.sum = 0;
    }

    /// The value at quantile `per_million / 1e6` (e.g. 990_000 for p99); see the module docs.
    pub fn quantile(&self, per_million: u32) -> u64 {
        if self.count == 0 {
            return 0;
        }
        // Rank (1-based) of the sample at that quantile: ceil(q · count), at least 1.
        let q = u128::from(per_million.min(1_000_000));
        let rank = (q * u128::from(self.count)).div_ceil(1_000_000).max(1);
        let mut seen: u128 = 0;
        for (i, &n) in self.bins.iter().enumerate() {
            seen += u128::from(n);
            if seen >= rank {
                let lower = (i as u64).saturating_mul(self.bin_ns);
                return lower.clamp(self.min, self.max);
            }
        }
        self.max
    }

    /// Min, p50, p99, p99.9, max, mean and count.
    pub fn stats(&self) -> Stats {
        if self.count == 0 {
            return Stats::default();
        }
        Stats {
            count: self.count,
            min: self.min,
            p50: self.quantile(500_000),
            p99: self.quantile(990_000),
            p999: self.quantile(999_000),
            max: self.max,
            mean: (self.sum / u128::from(self.count)) as u64,
        }
    }

    /// Adds all samples of `other` (which must have the same bin layout; otherwise its samples
    /// are re-binned by their bin's lower edge).
    pub fn merge(&mut self, other: &Histogram) {
        if other.count == 0 {
            return;
        }
        if other.bin_ns == self.bin_ns && other.bins.len() == self.bins.len() {
            for (a, b) in self.bins.iter_mut().zip(other.bins.iter()) {
                *a += *b;
            }
            self.overflow += other.overflow;
        } else {
            for (i, &n) in other.bins.iter().enumerate() {
                let v = (i as u64).saturating_mul(other.bin_ns);
                let bin = v / self.bin_ns;
                match usize::try_from(bin).ok().and_then(|j| self.bins.get_mut(j)) {
                    Some(slot) => *slot += n,
                    None => self.overflow += n,
                }
            }
            self.overflow += other.overflow;
        }
        self.count += other.count;
        self.min = self.min.min(other.min);
        self.max = self.max.max(other.max);
        self.sum += other.sum;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_one_to_thousand_microseconds() {
        let mut h = Histogram::default();
        // Shuffled order must not matter.
        for k in (1..=1000u64).rev() {
            h.record(k * 1_000);
        }
        let s = h.stats();
        assert_eq!(s.count, 1000);
        assert_eq!(s.min, 1_000);
        assert_eq!(s.p50, 500_000);
        assert_eq!(s.p99, 990_000);
        assert_eq!(s.p999, 999_000);
        assert_eq!(s.max, 1_000_000);
        assert_eq!(s.mean, 500_500);
    }

    #[test]
    fn off_grid_values_are_reported_by_bin_lower_edge_within_min_max() {
        let mut h = Histogram::new(1_000, 10);
        for v in [1_500, 1_700, 2_900] {
            h.record(v);
        }
        let s = h.stats();
        // p50 is the 2nd sample (1_700) in bin 1 → 1_000, clamped up to min = 1_500.
        assert_eq!(s.p50, 1_500);
        assert_eq!(s.p99, 2_000);
        assert_eq!(s.max, 2_900);
    }

    #[test]
    fn overflow_ranks_report_the_exact_max() {
        let mut h = Histogram::new(1_000, 4);
        for v in [100, 200, 300, 50_000_000] {
            h.record(v);
        }
        assert_eq!(h.overflow(), 1);
        let s = h.stats();
        assert_eq!(s.p50, 100);
        assert_eq!(s.p99, 50_000_000);
        assert_eq!(s.max, 50_000_000);
    }

    #[test]
    fn empty_and_reset_give_zero_stats() {
        let mut h = Histogram::default();
        assert_eq!(h.stats(), Stats::default());
        h.record(7);
        h.reset();
        assert_eq!(h.stats(), Stats::default());
        assert_eq!(h.quantile(500_000), 0);
    }

    #[test]
    fn merge_equals_recording_everything_in_one() {
        let mut a = Histogram::default();
        let mut b = Histogram::default();
        let mut all = Histogram::default();
        for v in 0..500u64 {
            a.record(v * 3_000);
            all.record(v * 3_000);
            b.record(v * 7_000 + 11);
            all.record(v * 7_000 + 11);
        }
        a.merge(&b);
        assert_eq!(a.stats(), all.stats());
        assert_eq!(a.overflow(), all.overflow());
    }
}
