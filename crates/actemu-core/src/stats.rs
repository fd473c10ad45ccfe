//! Allocation-free timing histograms (log-linear buckets, ≤ 1/32 relative
//! error, exact below 64 ns) for wake latency and task execution time.

const LINEAR: usize = 64;
const SUB_BITS: u32 = 5;
const SUB: usize = 1 << SUB_BITS;
const BUCKETS: usize = LINEAR + (64 - 6) * SUB;

fn bucket(v: u64) -> usize {
    if v < LINEAR as u64 {
        return v as usize;
    }
    let msb = 63 - v.leading_zeros();
    let top = (v >> (msb - SUB_BITS)) as usize; // in [32, 63]
    LINEAR + (msb as usize - 6) * SUB + (top - SUB)
}

fn bucket_upper(i: usize) -> u64 {
    if i < LINEAR {
        return i as u64;
    }
    let j = i - LINEAR;
    let msb = (j / SUB) as u32 + 6;
    let top = (j % SUB + SUB) as u64;
    let up = ((top as u128 + 1) << (msb - SUB_BITS)) - 1;
    up.min(u64::MAX as u128) as u64
}

/// A histogram of non-negative nanosecond values.
///
/// # Real-time
/// [`Histogram::record`] is allocation-free and O(1); the bucket array is
/// allocated once by [`Histogram::new`].
#[derive(Clone)]
pub struct Histogram {
    counts: Box<[u64; BUCKETS]>,
    count: u64,
    min: u64,
    max: u64,
    sum: u128,
}

impl core::fmt::Debug for Histogram {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Histogram")
            .field("summary", &self.summary())
            .finish()
    }
}

impl Default for Histogram {
    fn default() -> Self {
        Histogram::new()
    }
}

/// Percentiles of a [`Histogram`], ns (each percentile is the upper edge of
/// its bucket, never above `max`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Summary {
    /// Number of values.
    pub count: u64,
    /// Smallest value.
    pub min: u64,
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// 99.9th percentile.
    pub p999: u64,
    /// Largest value.
    pub max: u64,
    /// Mean.
    pub mean: u64,
}

impl Histogram {
    /// An empty histogram.
    pub fn new() -> Histogram {
        Histogram {
            counts: Box::new([0; BUCKETS]),
            count: 0,
            min: u64::MAX,
            max: 0,
            sum: 0,
        }
    }
    /// Adds one value.
    pub fn record(&mut self, v: u64) {
        self.counts[bucket(v)] += 1;
        self.count += 1;
        self.min = self.min.min(v);
        self.max = self.max.max(v);
        self.sum += v as u128;
    }
    /// The value at quantile `q` in [0, 1] (0 if empty).
    pub fn quantile(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let rank = ((q * self.count as f64).ceil() as u64).clamp(1, self.count);
        let mut seen = 0;
        for (i, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return bucket_upper(i).min(self.max).max(self.min);
            }
        }
        self.max
    }
    /// Number of values.
    pub fn count(&self) -> u64 {
        self.count
    }
    /// p50, p99, p99.9, min, max, mean.
    pub fn summary(&self) -> Summary {
        if self.count == 0 {
            return Summary::default();
        }
        Summary {
            count: self.count,
            min: self.min,
            p50: self.quantile(0.50),
            p99: self.quantile(0.99),
            p999: self.quantile(0.999),
            max: self.max,
            mean: (self.sum / self.count as u128) as u64,
        }
    }
    /// Empties the histogram without allocating.
    pub fn clear(&mut self) {
        self.counts.fill(0);
        self.count = 0;
        self.min = u64::MAX;
        self.max = 0;
        self.sum = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_are_contiguous_and_within_one_32nd() {
        let mut prev = 0;
        for v in (0..200_000u64).chain([1 << 40, u64::MAX]) {
            let b = bucket(v);
            assert!(b >= prev || v >= 1 << 40);
            prev = b;
            let up = bucket_upper(b);
            assert!(up >= v, "v {v} b {b} up {up}");
            assert!((up - v) as f64 <= v as f64 / 32.0 + 1.0, "v {v} up {up}");
        }
        assert_eq!(bucket(u64::MAX), BUCKETS - 1);
    }

    #[test]
    fn quantiles_of_a_uniform_ramp() {
        let mut h = Histogram::new();
        for v in 1..=10_000 {
            h.record(v);
        }
        let s = h.summary();
        assert_eq!((s.count, s.min, s.max), (10_000, 1, 10_000));
        for (got, want) in [(s.p50, 5000.0), (s.p99, 9900.0), (s.p999, 9990.0)] {
            assert!(
                (got as f64 - want).abs() <= want / 32.0 + 1.0,
                "{got} vs {want}"
            );
        }
        h.clear();
        assert_eq!(h.summary(), Summary::default());
    }
}
