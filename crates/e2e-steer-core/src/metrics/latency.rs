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
        Self::with_digits(3)
    }

    /// With `digits` significant digits (1..=5; 2 is a tenth of the size
    /// of 3, for histograms that are merged often).
    fn with_digits(digits: u8) -> Self {
        // Bounds are constants within HdrHistogram's limits, so this cannot fail.
        let h = match Histogram::new_with_bounds(LOW_NS, HIGH_NS, digits.clamp(1, 5)) {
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

    /// Adds every value of `other` (same bounds: never allocates).
    pub fn add(&mut self, other: &LatencyHistogram) {
        // Same bounds and precision, so the add cannot fail.
        let _ = self.h.add(&other.h);
        self.overflow += other.overflow;
    }
}

/// Latencies of a recent window: the last `window` of recordings, in
/// [`RecentLatency::BUCKETS`] buckets (the window slides by one bucket, so
/// it spans from `window - window / BUCKETS` to `window`). Two significant
/// digits (1 %), so that merging the buckets once a second stays cheap on
/// the control loop. Allocated once; recording and reading never allocate.
#[derive(Clone, Debug)]
pub struct RecentLatency {
    buckets: [LatencyHistogram; Self::BUCKETS],
    bucket_ns: u64,
    /// Index of the bucket that records now, and the start of its span.
    current: usize,
    current_start_ns: u64,
    merged: LatencyHistogram,
}

impl RecentLatency {
    pub const BUCKETS: usize = 6;

    pub fn new(window_ns: u64, now_ns: u64) -> Self {
        Self {
            buckets: std::array::from_fn(|_| LatencyHistogram::with_digits(2)),
            bucket_ns: (window_ns / Self::BUCKETS as u64).max(1),
            current: 0,
            current_start_ns: now_ns,
            merged: LatencyHistogram::with_digits(2),
        }
    }

    /// The window's length.
    pub fn window_ns(&self) -> u64 {
        self.bucket_ns * Self::BUCKETS as u64
    }

    /// Moves the window to `now_ns`, dropping the buckets it left.
    fn rotate(&mut self, now_ns: u64) {
        let behind = now_ns.saturating_sub(self.current_start_ns) / self.bucket_ns;
        if behind == 0 {
            return;
        }
        for _ in 0..behind.min(Self::BUCKETS as u64) {
            self.current = (self.current + 1) % Self::BUCKETS;
            self.buckets[self.current].reset();
        }
        self.current_start_ns += behind * self.bucket_ns;
    }

    /// Records a latency that ended at `now_ns`.
    pub fn record_ns(&mut self, now_ns: u64, ns: u64) {
        self.rotate(now_ns);
        self.buckets[self.current].record_ns(ns);
    }

    /// The window ending at `now_ns`.
    pub fn window(&mut self, now_ns: u64) -> &LatencyHistogram {
        self.rotate(now_ns);
        self.merged.reset();
        for b in &self.buckets {
            self.merged.add(b);
        }
        &self.merged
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

    #[test]
    fn the_recent_window_forgets_what_is_older_than_the_window() {
        const S: u64 = 1_000_000_000;
        let mut w = RecentLatency::new(60 * S, 0);
        assert_eq!(w.window_ns(), 60 * S);
        for t in 0..30 {
            w.record_ns(t * S, 50_000_000);
        }
        for t in 30..90 {
            w.record_ns(t * S, 1_000_000);
        }
        // at 90 s: the buckets from 30 s on (60 s of 1 ms)
        let h = w.window(90 * S - 1);
        assert_eq!(h.count(), 60);
        let max = h.max_ns().unwrap_or(0) as f64;
        assert!((max - 1e6).abs() < 1e4, "{max}");
        // at 100 s a new bucket starts: the window is 50..100 s, which
        // holds the values of 50..90 s
        assert_eq!(w.window(100 * S).count(), 40);
        // after a long silence nothing is left
        assert_eq!(w.window(1000 * S).count(), 0);
        w.record_ns(1000 * S, 2_000_000);
        assert_eq!(w.window(1000 * S).count(), 1);
    }
}
