//! A fixed-size latency histogram (HdrHistogram, 3 significant digits,
//! 1 us .. 10 s), allocated once; recording never allocates.

use hdrhistogram::Histogram;

/// Latency in nanoseconds with percentiles.
#[derive(Clone, Debug)]
pub struct LatencyHistogram {
    h: Histogram<u64>,
    overflow: u64,
}

const LOW_NS: u64 = 1_000;
const HIGH_NS: u64 = 10_000_000_000;

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyHistogram {
    pub fn new() -> Self {
        // Bounds are constants within HdrHistogram's limits, so this cannot fail.
        let h = match Histogram::new_with_bounds(LOW_NS, HIGH_NS, 3) {
            Ok(h) => h,
            Err(_) => unreachable!("constant histogram bounds are valid"),
        };
        Self { h, overflow: 0 }
    }

    /// Records one latency; values beyond 10 s are counted as overflow.
    pub fn record_ns(&mut self, ns: u64) {
        if self.h.record(ns.max(LOW_NS)).is_err() {
            self.overflow += 1;
        }
    }

    pub fn count(&self) -> u64 {
        self.h.len()
    }
    pub fn overflow(&self) -> u64 {
        self.overflow
    }
    /// Quantile in ns (`q` in 0..=1); `None` when empty.
    pub fn quantile_ns(&self, q: f64) -> Option<u64> {
        (!self.h.is_empty()).then(|| self.h.value_at_quantile(q))
    }
    pub fn max_ns(&self) -> Option<u64> {
        (!self.h.is_empty()).then(|| self.h.max())
    }
    pub fn reset(&mut self) {
        self.h.reset();
        self.overflow = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_within_precision() {
        let mut h = LatencyHistogram::new();
        for us in 1..=1000u64 {
            h.record_ns(us * 1000);
        }
        let p50 = h.quantile_ns(0.5).unwrap() as f64;
        let p99 = h.quantile_ns(0.99).unwrap() as f64;
        assert!((p50 - 500_000.0).abs() / 500_000.0 < 0.002, "{p50}");
        assert!((p99 - 990_000.0).abs() / 990_000.0 < 0.002, "{p99}");
        h.record_ns(u64::MAX);
        assert_eq!(h.overflow(), 1);
    }
}
