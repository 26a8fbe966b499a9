//! Statistics of samples: a histogram of durations with percentiles, which
//! the localizer and the mapper keep of their update times (sans-IO: the
//! durations come in as values), and the nearest-rank percentile of a
//! sorted sample.

use serde::{Deserialize, Serialize};

/// Width of a histogram bin, microseconds.
pub const BIN_US: u64 = 10;
/// Bins; the last one holds everything slower.
pub const BINS: usize = 2000;

/// A histogram of durations in 10 µs bins up to 20 ms.
#[derive(Clone, Debug, PartialEq)]
pub struct Histogram {
    bins: Vec<u64>,
    count: u64,
    sum_us: u64,
    max_us: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self {
            bins: vec![0; BINS],
            count: 0,
            sum_us: 0,
            max_us: 0,
        }
    }
}

/// A summary of a histogram, as the service saves it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TimingSummary {
    /// Durations recorded.
    pub count: u64,
    /// Mean, microseconds.
    pub mean_us: f64,
    /// Median, microseconds (upper edge of its bin).
    pub p50_us: u64,
    /// 99th percentile, microseconds (upper edge of its bin).
    pub p99_us: u64,
    /// Slowest, microseconds.
    pub max_us: u64,
}

impl Histogram {
    /// Records one duration.
    pub fn record(&mut self, us: u64) {
        let i = ((us / BIN_US) as usize).min(BINS - 1);
        self.bins[i] += 1;
        self.count += 1;
        self.sum_us = self.sum_us.saturating_add(us);
        self.max_us = self.max_us.max(us);
    }

    /// The duration under which a fraction `q` of the records fall: the
    /// upper edge of the bin that holds it (0 when empty).
    pub fn quantile(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (i, &n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= rank {
                return if i == BINS - 1 {
                    self.max_us
                } else {
                    ((i as u64 + 1) * BIN_US).min(self.max_us.max(BIN_US))
                };
            }
        }
        self.max_us
    }

    /// Count, mean, median, 99th percentile and maximum.
    pub fn summary(&self) -> TimingSummary {
        TimingSummary {
            count: self.count,
            mean_us: if self.count == 0 {
                0.0
            } else {
                self.sum_us as f64 / self.count as f64
            },
            p50_us: self.quantile(0.5),
            p99_us: self.quantile(0.99),
            max_us: self.max_us,
        }
    }
}

/// The `p`th percentile (nearest rank, `p` in percent) of the ascending
/// `sorted`: the smallest value that at least `p` % of the sample is not
/// above; 0 for an empty sample, the minimum for `p` 0, the maximum for
/// `p` 100 and over.
pub fn percentile(sorted: &[u64], p: usize) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    let rank = (p * sorted.len()).div_ceil(100).clamp(1, sorted.len());
    sorted[rank - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_known_distribution() {
        let mut h = Histogram::default();
        assert_eq!(h.summary(), TimingSummary::default());
        for us in 1..=1000 {
            h.record(us);
        }
        let s = h.summary();
        assert_eq!(s.count, 1000);
        assert!((s.mean_us - 500.5).abs() < 1e-9);
        // Upper bin edges: conservative by at most one bin.
        assert_eq!(s.p50_us, 510);
        assert_eq!(s.p99_us, 1000);
        assert_eq!(s.max_us, 1000);
        h.record(1_000_000);
        assert_eq!(h.quantile(1.0), 1_000_000);
    }

    #[test]
    fn nearest_rank_percentiles_of_known_data() {
        assert_eq!(percentile(&[], 50), 0);
        assert_eq!(percentile(&[7], 0), 7);
        assert_eq!(percentile(&[7], 99), 7);
        let v: Vec<u64> = (1..=100).collect();
        assert_eq!(percentile(&v, 0), 1);
        assert_eq!(percentile(&v, 50), 50);
        assert_eq!(percentile(&v, 99), 99);
        assert_eq!(percentile(&v, 100), 100);
        assert_eq!(percentile(&v, 150), 100);
        // Ten samples: the median is the 5th, the 99th percentile the 10th.
        let v = [3, 5, 8, 13, 21, 34, 55, 89, 144, 233];
        assert_eq!(percentile(&v, 50), 21);
        assert_eq!(percentile(&v, 51), 34);
        assert_eq!(percentile(&v, 99), 233);
    }

    #[test]
    fn an_empty_histogram_and_the_overflow_bin() {
        let mut h = Histogram::default();
        assert_eq!(h.quantile(0.5), 0);
        // Below one bin: the median is the bin's upper edge.
        h.record(3);
        assert_eq!(h.quantile(0.5), BIN_US);
        // Beyond the last bin: the overflow bin answers the maximum.
        h.record(BIN_US * BINS as u64 * 3);
        assert_eq!(h.quantile(1.0), BIN_US * BINS as u64 * 3);
        assert_eq!(h.summary().count, 2);
    }
}
