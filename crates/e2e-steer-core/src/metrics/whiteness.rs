//! Whiteness W = sqrt(mean((dP/dt)^2)) in degrees per second of
//! steering-wheel angle (the paper's jitter measure). W_cmd uses the
//! commanded angles at their timestamps; W_eff the measured angle while
//! autonomous. Each pair of consecutive samples gives one derivative.

/// Whiteness of a series of `(t_ns, angle_rad)` samples, in deg/s.
/// Pairs with a non-increasing time are skipped; `None` with fewer than one
/// usable pair.
pub fn whiteness_deg_s(samples: impl IntoIterator<Item = (u64, f64)>) -> Option<f64> {
    let mut acc = SumSq::default();
    let mut prev: Option<(u64, f64)> = None;
    for (t, a) in samples {
        if let Some((pt, pa)) = prev {
            acc.push(pt, pa, t, a);
        }
        prev = Some((t, a));
    }
    acc.value()
}

#[derive(Clone, Copy, Debug, Default)]
struct SumSq {
    sum: f64,
    n: u64,
}

impl SumSq {
    fn push(&mut self, t0: u64, a0: f64, t1: u64, a1: f64) {
        if t1 <= t0 || !a0.is_finite() || !a1.is_finite() {
            return;
        }
        let d = (a1 - a0).to_degrees() / ((t1 - t0) as f64 * 1e-9);
        self.sum += d * d;
        self.n += 1;
    }
    fn value(&self) -> Option<f64> {
        (self.n > 0).then(|| (self.sum / self.n as f64).sqrt())
    }
}

/// Whiteness over the last `window_ns` of samples, kept in a fixed ring
/// (no allocation after construction). Samples older than the window, or
/// beyond the ring's capacity, fall out.
#[derive(Clone, Debug)]
pub struct WindowedWhiteness {
    window_ns: u64,
    ring: Vec<(u64, f64)>,
    head: usize,
    len: usize,
}

impl WindowedWhiteness {
    /// `capacity` samples at most (e.g. 30 Hz x 60 s = 1800).
    pub fn new(window_ns: u64, capacity: usize) -> Self {
        Self {
            window_ns,
            ring: vec![(0, 0.0); capacity.max(2)],
            head: 0,
            len: 0,
        }
    }

    pub fn push(&mut self, t_ns: u64, angle_rad: f64) {
        let cap = self.ring.len();
        self.ring[(self.head + self.len) % cap] = (t_ns, angle_rad);
        if self.len == cap {
            self.head = (self.head + 1) % cap;
        } else {
            self.len += 1;
        }
    }

    /// Whiteness in deg/s of the samples within the window ending at `now_ns`.
    pub fn value(&self, now_ns: u64) -> Option<f64> {
        let cap = self.ring.len();
        let start = now_ns.saturating_sub(self.window_ns);
        whiteness_deg_s(
            (0..self.len)
                .map(|i| self.ring[(self.head + i) % cap])
                .filter(|&(t, _)| t >= start && t <= now_ns),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn constant_rate_gives_that_rate() {
        // 1 rad/s ramp sampled at 10 Hz: every derivative is 57.2958 deg/s.
        let s = (0..20).map(|i| (i * 100 * MS, i as f64 * 0.1));
        let w = whiteness_deg_s(s).unwrap();
        assert!((w - 1f64.to_degrees()).abs() < 1e-9, "{w}");
    }

    #[test]
    fn alternating_steps() {
        // +-0.1 rad every 50 ms: |d| = 0.2 rad / 0.05 s = 4 rad/s each pair.
        let s = (0..11).map(|i| (i * 50 * MS, if i % 2 == 0 { 0.1 } else { -0.1 }));
        let w = whiteness_deg_s(s).unwrap();
        assert!((w - 4f64.to_degrees()).abs() < 1e-9, "{w}");
    }

    #[test]
    fn too_few_or_bad_samples() {
        assert_eq!(whiteness_deg_s([(0, 0.0)]), None);
        assert_eq!(whiteness_deg_s([(5, 0.0), (5, 1.0)]), None);
    }

    #[test]
    fn window_forgets_old_samples() {
        let mut w = WindowedWhiteness::new(1000 * MS, 100);
        // a violent old segment, then a calm one
        for i in 0..10u64 {
            w.push(i * 10 * MS, if i % 2 == 0 { 1.0 } else { -1.0 });
        }
        for i in 0..50u64 {
            w.push(2000 * MS + i * 20 * MS, 0.0);
        }
        assert_eq!(w.value(3000 * MS), Some(0.0));
        assert!(w.value(100 * MS).unwrap() > 1000.0);
    }

    #[test]
    fn ring_capacity_bounds_memory() {
        let mut w = WindowedWhiteness::new(u64::MAX, 4);
        for i in 0..10u64 {
            w.push(i * MS, i as f64);
        }
        // only the last 4 remain: slope 1 rad per ms
        let v = w.value(10 * MS).unwrap();
        assert!((v - 1000f64.to_degrees()).abs() < 1e-6, "{v}");
    }
}
