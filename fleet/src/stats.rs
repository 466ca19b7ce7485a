//! Rolling latency statistics (capture to estimate published), for the state queryables and the
//! latency benchmark. Times in nanoseconds.

use std::collections::VecDeque;

use schemas::messages::LatencyStats;

/// How many recent samples the percentiles are taken over (a few seconds at 30 Hz × 4 cameras).
pub const LATENCY_WINDOW: usize = 1024;

/// The most recent latency samples.
#[derive(Debug, Clone, Default)]
pub struct LatencyWindow {
    samples: VecDeque<u64>,
    total: u64,
}

impl LatencyWindow {
    pub fn record(&mut self, latency_ns: u64) {
        if self.samples.len() == LATENCY_WINDOW {
            self.samples.pop_front();
        }
        self.samples.push_back(latency_ns);
        self.total += 1;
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
    fn forgets_samples_older_than_the_window() {
        let mut w = LatencyWindow::default();
        w.record(1_000_000_000);
        for _ in 0..LATENCY_WINDOW {
            w.record(5);
        }
        assert_eq!(w.stats().unwrap().max_ns, 5);
    }
}
