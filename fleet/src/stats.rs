//! Rolling latency statistics (capture to estimate published), for the state queryables and the
//! latency benchmark. Times in nanoseconds.

use std::collections::VecDeque;

use schemas::messages::{LatencyHistogram, LatencyStats};

/// How many recent samples the percentiles are taken over (a few seconds at 30 Hz × 4 cameras).
pub const LATENCY_WINDOW: usize = 1024;

/// The histogram's bucket bounds, ns: 1 ms to 1 s, finest where the fleet's target lies
/// (p99 under 10 ms).
pub const LATENCY_BUCKETS_NS: [u64; 14] = [
    1_000_000,
    2_000_000,
    3_000_000,
    5_000_000,
    7_500_000,
    10_000_000,
    15_000_000,
    20_000_000,
    30_000_000,
    50_000_000,
    100_000_000,
    250_000_000,
    500_000_000,
    1_000_000_000,
];

/// The most recent latency samples, and every sample since the start in buckets.
#[derive(Debug, Clone, Default)]
pub struct LatencyWindow {
    samples: VecDeque<u64>,
    total: u64,
    /// Samples in each bucket of [`LATENCY_BUCKETS_NS`] (not cumulative), and their sum.
    buckets: [u64; LATENCY_BUCKETS_NS.len()],
    sum_ns: u64,
}

impl LatencyWindow {
    pub fn record(&mut self, latency_ns: u64) {
        if self.samples.len() == LATENCY_WINDOW {
            self.samples.pop_front();
        }
        self.samples.push_back(latency_ns);
        self.total += 1;
        self.sum_ns = self.sum_ns.saturating_add(latency_ns);
        if let Some(i) = LATENCY_BUCKETS_NS.iter().position(|&le| latency_ns <= le) {
            self.buckets[i] += 1;
        }
    }

    /// Every sample since the start, in cumulative buckets; `None` before the first.
    pub fn histogram(&self) -> Option<LatencyHistogram> {
        if self.total == 0 {
            return None;
        }
        let counts = self
            .buckets
            .iter()
            .scan(0, |sum, &n| {
                *sum += n;
                Some(*sum)
            })
            .collect();
        Some(LatencyHistogram {
            le_ns: LATENCY_BUCKETS_NS.to_vec(),
            counts,
            count: self.total,
            sum_ns: self.sum_ns,
        })
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// p50, p99 and max over the window (nearest-rank percentiles), and the count of all samples.
    pub fn stats(&self) -> Option<LatencyStats> {
        if self.samples.is_empty() {
            return None;
        }
        let mut v: Vec<u64> = self.samples.iter().copied().collect();
        v.sort_unstable();
        let rank = |p: f64| v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Some(LatencyStats {
            p50_ns: rank(0.50),
            p99_ns: rank(0.99),
            max_ns: v[v.len() - 1],
            samples: self.total,
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn gives_nearest_rank_percentiles() {
        let mut w = LatencyWindow::default();
        for i in 1..=100 {
            w.record(i);
        }
        let s = w.stats().unwrap();
        assert_eq!(
            (s.p50_ns, s.p99_ns, s.max_ns, s.samples),
            (50, 99, 100, 100)
        );
    }

    #[test]
    fn the_histogram_counts_every_sample_since_the_start_cumulatively() {
        let mut w = LatencyWindow::default();
        assert!(w.histogram().is_none());
        // 0.5, 1 (on the first bound), 4 and 12 ms, 2 s (past the last bound), and a window's
        // worth more at 2 ms: the window forgets, the histogram does not.
        for ms in [0.5, 1.0, 4.0, 12.0, 2000.0] {
            w.record((ms * 1e6) as u64);
        }
        for _ in 0..LATENCY_WINDOW {
            w.record(2_000_000);
        }
        let h = w.histogram().unwrap();
        h.validate().unwrap();
        let n = LATENCY_WINDOW as u64;
        assert_eq!(h.count, 5 + n);
        assert_eq!(
            &h.counts[..7],
            &[2, 2 + n, 2 + n, 3 + n, 3 + n, 3 + n, 4 + n]
        );
        assert_eq!(*h.counts.last().unwrap(), 4 + n, "2 s is past every bound");
        assert_eq!(h.sum_ns, 2_017_500_000 + 2_000_000 * n);
    }

    #[test]
    fn forgets_samples_older_than_the_window() {
        let mut w = LatencyWindow::default();
        w.record(1_000_000_000);
        for _ in 0..LATENCY_WINDOW {
            w.record(5);
        }
        assert_eq!(w.stats().unwrap().max_ns, 5);
    }
}
