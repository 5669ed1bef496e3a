//! `LatencyHistogram`: a preallocated latency histogram with 1 us buckets, as cyclictest keeps
//! one per thread (`-h US`): samples at or above the bound are counted as overflows and the
//! cycle numbers of the first few are kept; min/avg/max over all samples; percentiles; and
//! output in cyclictest's `-h` format. Recording never allocates.

use std::fmt;

use serde::Serialize;

/// Nanoseconds per microsecond.
const NS_PER_US: u64 = 1000;

/// Most buckets accepted by [`LatencyHistogram::new`] (1 s at 1 us resolution).
pub const MAX_BUCKETS: usize = 1_000_000;

/// Errors building a histogram.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HistogramError {
    /// The bucket count is zero or above [`MAX_BUCKETS`].
    #[error("histogram size {0} us must be between 1 and {MAX_BUCKETS}")]
    InvalidSize(usize),
}

/// A latency histogram: bucket `i` counts samples with `i <= latency_us < i + 1`
/// (latency in whole microseconds, truncated, as cyclictest computes it).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LatencyHistogram {
    /// Count per 1 us bucket; `bucket_counts.len()` is the bound (cyclictest's `-h`), us.
    bucket_counts: Box<[u64]>,
    /// Samples at or above the bound.
    overflow_count: u64,
    /// Cycle numbers of the first overflows (the first `overflow_cycles.len()` of them are
    /// valid once `overflow_count` reaches it).
    overflow_cycles: Box<[u64]>,
    /// All samples recorded, in the buckets or not.
    sample_count: u64,
    /// Sum of all samples, ns (for the average).
    sum_ns: u64,
    /// Smallest sample, ns (`u64::MAX` when empty).
    min_ns: u64,
    /// Largest sample, ns.
    max_ns: u64,
}

/// A histogram's figures in microseconds, for logs and JSON (`--stats-json`, pneuma-latency).
/// Percentiles falling among the overflows are reported as the histogram bound (a lower bound).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LatencySummary {
    /// Samples recorded.
    pub samples: u64,
    /// Smallest latency, us.
    pub min_us: f64,
    /// Mean latency, us.
    pub avg_us: f64,
    /// Median, us (bucket lower edge).
    pub p50_us: u64,
    /// 99th percentile, us (bucket lower edge).
    pub p99_us: u64,
    /// 99.9th percentile, us (bucket lower edge).
    pub p999_us: u64,
    /// Largest latency, us.
    pub max_us: f64,
    /// Samples at or above the histogram bound.
    pub overflows: u64,
    /// The histogram bound (number of 1 us buckets), us.
    pub histogram_max_us: u64,
}

impl LatencyHistogram {
    /// A histogram of `max_us` 1 us buckets (cyclictest `-h max_us`) that remembers the cycle
    /// numbers of the first `overflow_cycles_kept` overflows. All memory is allocated here.
    pub fn new(max_us: usize, overflow_cycles_kept: usize) -> Result<Self, HistogramError> {
        if max_us == 0 || max_us > MAX_BUCKETS {
            return Err(HistogramError::InvalidSize(max_us));
        }
        Ok(LatencyHistogram {
            bucket_counts: vec![0; max_us].into_boxed_slice(),
            overflow_count: 0,
            overflow_cycles: vec![0; overflow_cycles_kept].into_boxed_slice(),
            sample_count: 0,
            sum_ns: 0,
            min_ns: u64::MAX,
            max_ns: 0,
        })
    }

    /// Records one latency sample of cycle number `cycle`. Never allocates.
    pub fn record(&mut self, cycle: u64, latency_ns: u64) {
        let latency_us = latency_ns / NS_PER_US;
        let bucket = usize::try_from(latency_us).ok();
        match bucket.and_then(|index| self.bucket_counts.get_mut(index)) {
            Some(count) => *count += 1,
            None => {
                if let Some(slot) = self.overflow_cycles.get_mut(self.overflow_count as usize) {
                    *slot = cycle;
                }
                self.overflow_count += 1;
            }
        }
        self.sample_count += 1;
        self.sum_ns = self.sum_ns.saturating_add(latency_ns);
        self.min_ns = self.min_ns.min(latency_ns);
        self.max_ns = self.max_ns.max(latency_ns);
    }

    /// Forgets all samples (keeps the memory).
    pub fn reset(&mut self) {
        self.bucket_counts.fill(0);
        self.overflow_cycles.fill(0);
        self.overflow_count = 0;
        self.sample_count = 0;
        self.sum_ns = 0;
        self.min_ns = u64::MAX;
        self.max_ns = 0;
    }

    /// The bound: number of 1 us buckets, us.
    pub fn max_us(&self) -> usize {
        self.bucket_counts.len()
    }
    /// Count per bucket (index = latency in us).
    pub fn bucket_counts(&self) -> &[u64] {
        &self.bucket_counts
    }
    /// Samples inside the buckets (cyclictest's `# Total:`).
    pub fn bucketed_count(&self) -> u64 {
        self.sample_count - self.overflow_count
    }
    /// All samples recorded.
    pub fn sample_count(&self) -> u64 {
        self.sample_count
    }
    /// Samples at or above the bound.
    pub fn overflow_count(&self) -> u64 {
        self.overflow_count
    }
    /// Cycle numbers of the first overflows, in order (at most the `overflow_cycles_kept` of
    /// [`LatencyHistogram::new`]).
    pub fn overflow_cycles(&self) -> &[u64] {
        let kept = (self.overflow_count as usize).min(self.overflow_cycles.len());
        &self.overflow_cycles[..kept]
    }
    /// Smallest sample, ns.
    pub fn min_ns(&self) -> Option<u64> {
        (self.sample_count > 0).then_some(self.min_ns)
    }
    /// Largest sample, ns.
    pub fn max_ns(&self) -> Option<u64> {
        (self.sample_count > 0).then_some(self.max_ns)
    }
    /// Mean sample, ns.
    pub fn avg_ns(&self) -> Option<f64> {
        (self.sample_count > 0).then(|| self.sum_ns as f64 / self.sample_count as f64)
    }

    /// The `fraction` quantile (0.99 for p99) in us: the lower edge of the bucket holding the
    /// sample of rank ceil(fraction * n) (nearest-rank method, rank at least 1). A rank among
    /// the overflows gives the bound [`LatencyHistogram::max_us`] (a lower bound).
    /// `None` when empty. Never allocates.
    pub fn percentile_us(&self, fraction: f64) -> Option<u64> {
        if self.sample_count == 0 {
            return None;
        }
        let fraction = fraction.clamp(0.0, 1.0);
        let rank =
            ((fraction * self.sample_count as f64).ceil() as u64).clamp(1, self.sample_count);
        let mut cumulative = 0u64;
        for (bucket_us, &count) in self.bucket_counts.iter().enumerate() {
            cumulative += count;
            if cumulative >= rank {
                return Some(bucket_us as u64);
            }
        }
        Some(self.bucket_counts.len() as u64)
    }

    /// The figures in microseconds (zeros when empty).
    pub fn summary(&self) -> LatencySummary {
        let to_us = |ns: u64| ns as f64 / NS_PER_US as f64;
        LatencySummary {
            samples: self.sample_count,
            min_us: self.min_ns().map_or(0.0, to_us),
            avg_us: self.avg_ns().map_or(0.0, |ns| ns / NS_PER_US as f64),
            p50_us: self.percentile_us(0.50).unwrap_or(0),
            p99_us: self.percentile_us(0.99).unwrap_or(0),
            p999_us: self.percentile_us(0.999).unwrap_or(0),
            max_us: self.max_ns().map_or(0.0, to_us),
            overflows: self.overflow_count,
            histogram_max_us: self.bucket_counts.len() as u64,
        }
    }

    /// Rebuilds a histogram from its parts (used by the cyclictest output parser).
    /// `sum_ns` is the sum of all samples; `overflow_cycles` are those cyclictest printed.
    pub(crate) fn from_parts(
        bucket_counts: Vec<u64>,
        overflow_count: u64,
        overflow_cycles: Vec<u64>,
        min_ns: u64,
        max_ns: u64,
        sum_ns: u64,
    ) -> Self {
        let sample_count = bucket_counts.iter().sum::<u64>() + overflow_count;
        LatencyHistogram {
            bucket_counts: bucket_counts.into_boxed_slice(),
            overflow_count,
            overflow_cycles: overflow_cycles.into_boxed_slice(),
            sample_count,
            sum_ns,
            min_ns: if sample_count == 0 { u64::MAX } else { min_ns },
            max_ns,
        }
    }

    /// Writes the histogram exactly as `cyclictest -q -h MAX` prints one thread's: every
    /// bucket as `%06d %06lu`, then `# Total:` (bucketed samples), `# Min/Avg/Max Latencies:`
    /// (whole us, over all samples), `# Histogram Overflows:` and the overflow cycle numbers
    /// (`# Thread 0: ...`, with `# NNNNN others` when more overflowed than were kept).
    pub fn write_cyclictest<W: fmt::Write>(&self, out: &mut W) -> fmt::Result {
        writeln!(out, "# Histogram")?;
        for (bucket_us, count) in self.bucket_counts.iter().enumerate() {
            writeln!(out, "{bucket_us:06} {count:06}")?;
        }
        let min_us = self.min_ns().unwrap_or(0) / NS_PER_US;
        let avg_us = self.sum_ns.checked_div(self.sample_count).unwrap_or(0) / NS_PER_US;
        let max_us = self.max_ns / NS_PER_US;
        writeln!(out, "# Total: {:09}", self.bucketed_count())?;
        writeln!(out, "# Min Latencies: {min_us:05}")?;
        writeln!(out, "# Avg Latencies: {avg_us:05}")?;
        writeln!(out, "# Max Latencies: {max_us:05}")?;
        writeln!(out, "# Histogram Overflows: {:05}", self.overflow_count)?;
        writeln!(out, "# Histogram Overflow at cycle number:")?;
        write!(out, "# Thread 0:")?;
        let kept = self.overflow_cycles();
        for cycle in kept {
            write!(out, " {cycle:05}")?;
        }
        if (kept.len() as u64) < self.overflow_count {
            write!(
                out,
                " # {:05} others",
                self.overflow_count - kept.len() as u64
            )?;
        }
        writeln!(out)?;
        writeln!(out)
    }

    /// [`LatencyHistogram::write_cyclictest`] into a new `String`.
    pub fn to_cyclictest_string(&self) -> String {
        let mut text = String::new();
        // Writing into a String cannot fail.
        let _ = self.write_cyclictest(&mut text);
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn filled(max_us: usize, kept: usize, latencies_us: &[u64]) -> LatencyHistogram {
        let mut histogram = LatencyHistogram::new(max_us, kept).unwrap();
        for (cycle, &us) in latencies_us.iter().enumerate() {
            histogram.record(cycle as u64, us * 1000 + 999);
        }
        histogram
    }

    #[test]
    fn samples_land_in_the_bucket_of_their_truncated_microseconds() {
        let mut histogram = LatencyHistogram::new(10, 4).unwrap();
        histogram.record(0, 999); // 0.999 us -> bucket 0
        histogram.record(1, 1000); // 1.000 us -> bucket 1
        histogram.record(2, 9_999); // 9.999 us -> bucket 9, the last
        histogram.record(3, 10_000); // 10 us -> overflow (bound is exclusive, as cyclictest)
        assert_eq!(histogram.bucket_counts()[0], 1);
        assert_eq!(histogram.bucket_counts()[1], 1);
        assert_eq!(histogram.bucket_counts()[9], 1);
        assert_eq!(histogram.overflow_count(), 1);
        assert_eq!(histogram.overflow_cycles(), &[3]);
        assert_eq!(histogram.bucketed_count(), 3);
        assert_eq!(histogram.sample_count(), 4);
        assert_eq!(histogram.min_ns(), Some(999));
        assert_eq!(histogram.max_ns(), Some(10_000));
        assert_eq!(
            histogram.avg_ns(),
            Some((999.0 + 1000.0 + 9999.0 + 10000.0) / 4.0)
        );
    }

    #[test]
    fn only_the_first_overflow_cycles_are_kept_but_all_are_counted() {
        let latencies: Vec<u64> = (0..20).map(|i| if i % 2 == 0 { 50 } else { 1 }).collect();
        let histogram = filled(10, 3, &latencies);
        assert_eq!(histogram.overflow_count(), 10);
        assert_eq!(histogram.overflow_cycles(), &[0, 2, 4]);
    }

    #[test]
    fn percentiles_use_the_nearest_rank() {
        // 100 samples: 1 us x90, 5 us x9, 7 us x1
        let mut latencies = vec![1; 90];
        latencies.extend([5; 9]);
        latencies.push(7);
        let histogram = filled(100, 0, &latencies);
        assert_eq!(histogram.percentile_us(0.5), Some(1));
        assert_eq!(histogram.percentile_us(0.90), Some(1)); // rank 90 is the last 1 us
        assert_eq!(histogram.percentile_us(0.91), Some(5));
        assert_eq!(histogram.percentile_us(0.99), Some(5)); // rank 99
        assert_eq!(histogram.percentile_us(0.999), Some(7)); // rank 100
        assert_eq!(histogram.percentile_us(0.0), Some(1)); // rank clamped to 1
    }

    #[test]
    fn percentiles_among_the_overflows_report_the_bound() {
        let histogram = filled(10, 0, &[1, 2, 500, 600]);
        assert_eq!(histogram.percentile_us(0.5), Some(2));
        assert_eq!(histogram.percentile_us(0.99), Some(10));
        let summary = histogram.summary();
        assert_eq!(summary.p99_us, 10);
        assert_eq!(summary.overflows, 2);
        assert!((summary.max_us - 600.999).abs() < 1e-9);
    }

    #[test]
    fn an_empty_histogram_has_no_figures() {
        let histogram = LatencyHistogram::new(5, 2).unwrap();
        assert_eq!(histogram.percentile_us(0.5), None);
        assert_eq!(histogram.min_ns(), None);
        assert_eq!(histogram.summary().samples, 0);
    }

    #[test]
    fn reset_forgets_everything() {
        let mut histogram = filled(10, 2, &[3, 40, 5]);
        histogram.reset();
        assert_eq!(histogram, LatencyHistogram::new(10, 2).unwrap());
    }

    #[test]
    fn invalid_sizes_are_rejected() {
        assert_eq!(
            LatencyHistogram::new(0, 1),
            Err(HistogramError::InvalidSize(0))
        );
        assert!(LatencyHistogram::new(MAX_BUCKETS + 1, 1).is_err());
    }

    #[test]
    fn cyclictest_format_matches_rt_tests() {
        // 3 samples in range (2, 2, 4 us) and 3 overflows (cycles 1, 3, 5), 2 of them kept.
        let histogram = filled(5, 2, &[2, 30, 2, 31, 4, 32]);
        let text = histogram.to_cyclictest_string();
        let expected = "\
# Histogram
000000 000000
000001 000000
000002 000002
000003 000000
000004 000001
# Total: 000000003
# Min Latencies: 00002
# Avg Latencies: 00017
# Max Latencies: 00032
# Histogram Overflows: 00003
# Histogram Overflow at cycle number:
# Thread 0: 00001 00003 # 00001 others

";
        assert_eq!(text, expected);
    }
}
