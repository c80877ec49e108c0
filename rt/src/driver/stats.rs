//! Allocation-free timing statistics of the real-time loop: wake-up lateness and compute time.

use shm_schema::ExecutorStatus;

/// Linear sub-buckets per power of two: 16 gives a relative error below 1/16 (6 %), plenty for
/// p50/p99/p99.9 of latencies.
const SUB_BITS: u32 = 4;
const SUB_BUCKETS: usize = 1 << SUB_BITS;
/// Largest exactly bucketed magnitude: values up to 2^41 ns (≈ 36 min) keep their precision;
/// larger ones land in the last bucket.
const MAX_MSB: u32 = 40;
/// Number of buckets.
pub const HISTOGRAM_BUCKETS: usize = SUB_BUCKETS + (MAX_MSB - SUB_BITS + 1) as usize * SUB_BUCKETS;

/// Fixed-size log-linear histogram of non-negative nanosecond values (an HDR histogram with
/// 16 sub-buckets per octave). 4.9 KB, no heap.
#[derive(Clone)]
pub struct Histogram {
    counts: [u64; HISTOGRAM_BUCKETS],
    total: u64,
    max_ns: u64,
}

impl core::fmt::Debug for Histogram {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Histogram")
            .field("total", &self.total)
            .field("max_ns", &self.max_ns)
            .finish_non_exhaustive()
    }
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl Histogram {
    /// Empty.
    pub const fn new() -> Self {
        Histogram {
            counts: [0; HISTOGRAM_BUCKETS],
            total: 0,
            max_ns: 0,
        }
    }

    fn index(value: u64) -> usize {
        if value < SUB_BUCKETS as u64 {
            return value as usize;
        }
        let msb = 63 - value.leading_zeros();
        if msb > MAX_MSB {
            return HISTOGRAM_BUCKETS - 1;
        }
        let shift = msb - SUB_BITS;
        let sub = ((value >> shift) as usize) - SUB_BUCKETS;
        SUB_BUCKETS + shift as usize * SUB_BUCKETS + sub
    }

    /// Largest value that falls in bucket `index`.
    fn upper_bound(index: usize) -> u64 {
        if index < SUB_BUCKETS {
            return index as u64;
        }
        let shift = ((index - SUB_BUCKETS) / SUB_BUCKETS) as u32;
        let sub = ((index - SUB_BUCKETS) % SUB_BUCKETS) as u64;
        let lower = (SUB_BUCKETS as u64 + sub) << shift;
        lower + (1u64 << shift) - 1
    }

    /// Count one value (negative values count as 0).
    pub fn record(&mut self, value_ns: i64) {
        let value = value_ns.max(0) as u64;
        self.counts[Self::index(value)] += 1;
        self.total += 1;
        self.max_ns = self.max_ns.max(value);
    }

    /// Number of values recorded.
    pub fn total(&self) -> u64 {
        self.total
    }

    /// The value below or at which a fraction `q` (0..=1) of the recorded values lie, as the
    /// upper edge of its bucket (so an estimate never reads better than the truth by more than a
    /// bucket), capped at the largest value seen. None when empty.
    pub fn quantile_ns(&self, q: f64) -> Option<u64> {
        if self.total == 0 {
            return None;
        }
        let q = if q.is_finite() {
            q.clamp(0.0, 1.0)
        } else {
            1.0
        };
        let rank = ((q * self.total as f64).ceil() as u64).clamp(1, self.total);
        let mut seen = 0u64;
        for (index, &count) in self.counts.iter().enumerate() {
            seen += count;
            if seen >= rank {
                return Some(Self::upper_bound(index).min(self.max_ns));
            }
        }
        Some(self.max_ns)
    }

    /// Forget everything.
    pub fn clear(&mut self) {
        *self = Self::new();
    }
}

/// Running statistics of one quantity: count, last, worst, mean and a histogram.
#[derive(Debug, Clone, Default)]
pub struct RunningStats {
    count: u64,
    last_ns: i64,
    worst_ns: i64,
    sum_ns: i128,
    histogram: Histogram,
}

impl RunningStats {
    /// Empty.
    pub const fn new() -> Self {
        RunningStats {
            count: 0,
            last_ns: 0,
            worst_ns: 0,
            sum_ns: 0,
            histogram: Histogram::new(),
        }
    }

    /// Add one value.
    pub fn record(&mut self, value_ns: i64) {
        self.worst_ns = if self.count == 0 {
            value_ns
        } else {
            self.worst_ns.max(value_ns)
        };
        self.count += 1;
        self.last_ns = value_ns;
        self.sum_ns += i128::from(value_ns);
        self.histogram.record(value_ns);
    }

    /// Values recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Last value, ns (0 when empty).
    pub fn last_ns(&self) -> i64 {
        self.last_ns
    }

    /// Largest value, ns (0 when empty).
    pub fn worst_ns(&self) -> i64 {
        self.worst_ns
    }

    /// Mean, ns (0 when empty).
    pub fn mean_ns(&self) -> i64 {
        if self.count == 0 {
            0
        } else {
            (self.sum_ns / i128::from(self.count)) as i64
        }
    }

    /// Quantile estimate, ns (see [`Histogram::quantile_ns`]).
    pub fn quantile_ns(&self, q: f64) -> Option<i64> {
        self.histogram.quantile_ns(q).map(|v| v as i64)
    }

    /// The histogram.
    pub fn histogram(&self) -> &Histogram {
        &self.histogram
    }
}

/// Timing of the loop: lateness of each wake-up past its deadline, deadline misses (skipped
/// periods) and compute time per cycle. Fills the timing fields of [`ExecutorStatus`].
#[derive(Debug, Clone, Default)]
pub struct LatenessStats {
    lateness: RunningStats,
    compute: RunningStats,
    misses: u64,
}

/// Copyable digest of [`LatenessStats`] for a report after the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TimingSummary {
    /// Wake-ups recorded.
    pub wakes: u64,
    /// Deadlines skipped because a wake-up came a period or more late.
    pub deadline_misses: u64,
    /// Worst lateness, ns.
    pub worst_lateness_ns: i64,
    /// Mean lateness, ns.
    pub mean_lateness_ns: i64,
    /// Median lateness estimate, ns.
    pub p50_lateness_ns: i64,
    /// 99th percentile lateness estimate, ns.
    pub p99_lateness_ns: i64,
    /// 99.9th percentile lateness estimate, ns.
    pub p999_lateness_ns: i64,
    /// Cycles whose compute time was recorded.
    pub cycles: u64,
    /// Worst compute time of one cycle, ns.
    pub worst_compute_ns: i64,
    /// 99th percentile compute time estimate, ns.
    pub p99_compute_ns: i64,
}

impl LatenessStats {
    /// Empty.
    pub const fn new() -> Self {
        LatenessStats {
            lateness: RunningStats::new(),
            compute: RunningStats::new(),
            misses: 0,
        }
    }

    /// Record a wake-up of the periodic timer.
    pub fn record_wake(&mut self, wake: &bdg_model::timing::Wake) {
        self.record_lateness(wake.lateness_ns, wake.missed_periods);
    }

    /// Record one wake-up `lateness_ns` past its deadline, with `missed_periods` deadlines
    /// skipped after it.
    pub fn record_lateness(&mut self, lateness_ns: i64, missed_periods: u64) {
        self.lateness.record(lateness_ns);
        self.misses += missed_periods;
    }

    /// Record the compute time of one cycle (wake-up to last publish).
    pub fn record_compute(&mut self, compute_ns: i64) {
        self.compute.record(compute_ns);
    }

    /// Deadline misses so far (skipped periods).
    pub fn deadline_misses(&self) -> u64 {
        self.misses
    }

    /// Lateness statistics.
    pub fn lateness(&self) -> &RunningStats {
        &self.lateness
    }

    /// Compute-time statistics.
    pub fn compute(&self) -> &RunningStats {
        &self.compute
    }

    /// Write the timing fields of the status.
    pub fn fill_status(&self, status: &mut ExecutorStatus) {
        status.deadline_misses = self.misses;
        status.last_lateness_ns = self.lateness.last_ns();
        status.worst_lateness_ns = self.lateness.worst_ns();
        status.mean_lateness_ns = self.lateness.mean_ns();
        status.worst_cycle_compute_ns = self.compute.worst_ns();
    }

    /// Digest for a report.
    pub fn summary(&self) -> TimingSummary {
        let q = |stats: &RunningStats, q: f64| stats.quantile_ns(q).unwrap_or(0);
        TimingSummary {
            wakes: self.lateness.count(),
            deadline_misses: self.misses,
            worst_lateness_ns: self.lateness.worst_ns(),
            mean_lateness_ns: self.lateness.mean_ns(),
            p50_lateness_ns: q(&self.lateness, 0.5),
            p99_lateness_ns: q(&self.lateness, 0.99),
            p999_lateness_ns: q(&self.lateness, 0.999),
            cycles: self.compute.count(),
            worst_compute_ns: self.compute.worst_ns(),
            p99_compute_ns: q(&self.compute, 0.99),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_cover_values_in_order_without_gaps() {
        let mut previous_upper = None;
        for index in 0..HISTOGRAM_BUCKETS {
            let upper = Histogram::upper_bound(index);
            if let Some(previous) = previous_upper {
                assert!(upper > previous, "bucket {index}");
                assert_eq!(
                    Histogram::index(previous + 1),
                    index,
                    "first value of {index}"
                );
            }
            assert_eq!(Histogram::index(upper), index.min(HISTOGRAM_BUCKETS - 1));
            previous_upper = Some(upper);
        }
        assert_eq!(Histogram::index(u64::MAX), HISTOGRAM_BUCKETS - 1);
    }
}
