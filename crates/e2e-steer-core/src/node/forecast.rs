//! When the setpoint of a frame the inference loop takes will arrive
//! (sans-IO): between the fastest and the slowest of the last [`RECENT`]
//! frames' latencies, frame received -> estimate latched. The slow frames
//! are rare (about one in a hundred in the node bench) and come without
//! warning, so a running mean and deviation, which forget them within a few
//! frames, would not reach them; the recent extremes do.

/// How many recent latencies the window is taken over: 4 s at 30 Hz, 11 s
/// at 12 Hz.
pub const RECENT: usize = 128;

/// The forecast; latencies in ns.
#[derive(Clone, Debug)]
pub struct SetpointForecast {
    recent_ns: [u64; RECENT],
    /// Where the next latency goes in `recent_ns`.
    next: usize,
    /// How many latencies `recent_ns` holds (0: nothing forecast yet).
    len: usize,
    min_ns: u64,
    max_ns: u64,
}

impl Default for SetpointForecast {
    fn default() -> Self {
        Self {
            recent_ns: [0; RECENT],
            next: 0,
            len: 0,
            min_ns: u64::MAX,
            max_ns: 0,
        }
    }
}

impl SetpointForecast {
    /// One more frame's received -> latched latency.
    pub fn observe(&mut self, latency_ns: u64) {
        let evicted = (self.len == RECENT).then_some(self.recent_ns[self.next]);
        self.recent_ns[self.next] = latency_ns;
        self.next = (self.next + 1) % RECENT;
        self.len = (self.len + 1).min(RECENT);
        let held = &self.recent_ns[..self.len];
        if latency_ns <= self.min_ns {
            self.min_ns = latency_ns;
        } else if evicted == Some(self.min_ns) {
            self.min_ns = held.iter().copied().min().unwrap_or(u64::MAX);
        }
        if latency_ns >= self.max_ns {
            self.max_ns = latency_ns;
        } else if evicted == Some(self.max_ns) {
            self.max_ns = held.iter().copied().max().unwrap_or(0);
        }
    }

    /// For a frame received at `recv_ns`: the earliest and the latest
    /// instant its setpoint is expected; `None` before the first frame.
    pub fn window(&self, recv_ns: u64) -> Option<(u64, u64)> {
        (self.len > 0).then(|| {
            (
                recv_ns.saturating_add(self.min_ns),
                recv_ns.saturating_add(self.max_ns),
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn nothing_is_forecast_before_the_first_frame() {
        assert_eq!(SetpointForecast::default().window(5 * MS), None);
    }

    #[test]
    fn a_steady_latency_gives_a_narrow_window() {
        let mut f = SetpointForecast::default();
        for _ in 0..300 {
            f.observe(6 * MS);
        }
        assert_eq!(f.window(100 * MS), Some((106 * MS, 106 * MS)));
    }

    /// Latencies 5.0..6.0 ms with one frame in 100 at 9 ms: the window
    /// always reaches the slow frames, and starts at the fastest.
    #[test]
    fn a_spread_latency_reaches_the_slow_frames() {
        let mut f = SetpointForecast::default();
        for i in 0..3000u64 {
            let slow = i % 100 == 7;
            let x = if slow {
                9 * MS
            } else {
                5 * MS + (i * 7919 % 101) * 10_000
            };
            if i > 200 {
                let (earliest, latest) = f.window(0).unwrap();
                let fast = (5 * MS..5 * MS + MS / 10).contains(&earliest);
                assert!(fast, "frame {i}: earliest {earliest}");
                assert!(latest >= x, "frame {i}: latest {latest} < {x}");
            }
            f.observe(x);
        }
    }

    /// A slow frame widens the window for the next `RECENT` frames only; so
    /// does a fast one.
    #[test]
    fn extremes_are_forgotten_after_recent_frames() {
        let mut f = SetpointForecast::default();
        f.observe(20 * MS);
        f.observe(2 * MS);
        for i in 2..=RECENT {
            assert_eq!(f.window(0), Some((2 * MS, 20 * MS)), "frame {i}");
            f.observe(6 * MS + (i as u64 % 3) * 100_000);
        }
        assert_eq!(f.window(0), Some((2 * MS, 6 * MS + 200_000)));
        f.observe(6 * MS);
        assert_eq!(f.window(0), Some((6 * MS, 6 * MS + 200_000)));
    }
}
