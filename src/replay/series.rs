//! Recorded time series (ground-truth wheel angle, speed, engagement) and
//! their alignment to camera frames.
//!
//! Rule, for every series: samples are kept at their log time; a frame is
//! aligned at its header stamp (the exposure, what the image shows).
//! - [`Series::interpolate`]: linear interpolation between the two samples
//!   bracketing the stamp; at or after the last sample that sample is held;
//!   `None` before the first sample, or when the bracketing samples (or the
//!   held one) are more than `max_gap_ns` apart from each other / the stamp.
//! - [`Series::latest`]: the latest sample at or before the stamp (a step
//!   function, for booleans such as engagement), `None` when there is none
//!   within `max_gap_ns`.

/// Samples `(t_ns, value)` in non-decreasing time (appended in log order).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Series<T> {
    samples: Vec<(u64, T)>,
}

/// The largest distance between samples (or from a held sample) over which
/// a value is still used: 250 ms, several report periods (PACMod reports
/// at 30..100 Hz, a steering topic typically at 50..100 Hz).
pub const DEFAULT_MAX_GAP_NS: u64 = 250_000_000;

impl<T: Copy> Series<T> {
    pub fn new() -> Self {
        Self {
            samples: Vec::new(),
        }
    }

    /// Appends a sample; a sample older than the last one is dropped (the
    /// bag yields log-time order, so this only guards the invariant).
    pub fn push(&mut self, t_ns: u64, value: T) -> bool {
        if self.samples.last().is_some_and(|&(t, _)| t_ns < t) {
            return false;
        }
        self.samples.push((t_ns, value));
        true
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    pub fn samples(&self) -> &[(u64, T)] {
        &self.samples
    }

    /// Index of the last sample at or before `t_ns`.
    fn at_or_before(&self, t_ns: u64) -> Option<usize> {
        let n = self.samples.partition_point(|&(t, _)| t <= t_ns);
        n.checked_sub(1)
    }

    /// The latest sample at or before `t_ns`, if within `max_gap_ns`.
    pub fn latest(&self, t_ns: u64, max_gap_ns: u64) -> Option<T> {
        let i = self.at_or_before(t_ns)?;
        let (t, v) = self.samples[i];
        (t_ns - t <= max_gap_ns).then_some(v)
    }
}

impl Series<f64> {
    /// Linear interpolation at `t_ns` (see the module docs for the rule).
    pub fn interpolate(&self, t_ns: u64, max_gap_ns: u64) -> Option<f64> {
        let i = self.at_or_before(t_ns)?;
        let (t0, v0) = self.samples[i];
        match self.samples.get(i + 1) {
            Some(&(t1, v1)) => {
                if t1 - t0 > max_gap_ns {
                    return None;
                }
                if t1 == t0 {
                    return Some(v1);
                }
                let a = (t_ns - t0) as f64 / (t1 - t0) as f64;
                Some(v0 + a * (v1 - v0))
            }
            None => (t_ns - t0 <= max_gap_ns).then_some(v0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn interpolates_between_bracketing_samples() {
        let mut s = Series::new();
        s.push(10 * MS, 1.0);
        s.push(20 * MS, 3.0);
        s.push(30 * MS, -1.0);
        assert_eq!(s.interpolate(5 * MS, DEFAULT_MAX_GAP_NS), None);
        assert_eq!(s.interpolate(10 * MS, DEFAULT_MAX_GAP_NS), Some(1.0));
        assert_eq!(s.interpolate(15 * MS, DEFAULT_MAX_GAP_NS), Some(2.0));
        assert_eq!(s.interpolate(20 * MS, DEFAULT_MAX_GAP_NS), Some(3.0));
        assert_eq!(s.interpolate(27_500_000, DEFAULT_MAX_GAP_NS), Some(0.0));
        // held after the last sample, within the gap
        assert_eq!(s.interpolate(40 * MS, 10 * MS), Some(-1.0));
        assert_eq!(s.interpolate(41 * MS, 10 * MS), None);
    }

    #[test]
    fn gaps_and_steps() {
        let mut s = Series::new();
        s.push(0, 0.0);
        s.push(1000 * MS, 10.0);
        assert_eq!(s.interpolate(500 * MS, DEFAULT_MAX_GAP_NS), None);
        assert_eq!(s.interpolate(500 * MS, 1000 * MS), Some(5.0));
        let mut b = Series::new();
        b.push(10 * MS, true);
        b.push(20 * MS, false);
        assert_eq!(b.latest(9 * MS, DEFAULT_MAX_GAP_NS), None);
        assert_eq!(b.latest(19 * MS, DEFAULT_MAX_GAP_NS), Some(true));
        assert_eq!(b.latest(20 * MS, DEFAULT_MAX_GAP_NS), Some(false));
        assert_eq!(b.latest(300 * MS, DEFAULT_MAX_GAP_NS), None);
        assert!(!b.push(5 * MS, true), "out-of-order sample refused");
        assert_eq!(b.len(), 2);
    }

    #[test]
    fn equal_times_take_the_later_sample() {
        let mut s = Series::new();
        s.push(10, 1.0);
        s.push(10, 2.0);
        assert_eq!(s.interpolate(10, 100), Some(2.0));
        assert_eq!(s.latest(10, 100), Some(2.0));
    }
}
