//! Which camera frames the inference loop takes at `node.inference_rate_hz`
//! (sans-IO; the live loop and replay share it).
//!
//! A frame is taken as soon as it arrives, at most one per period on
//! average: after a frame is taken, the next one is admitted from one
//! period later (less `period / 8` for arrival jitter). With a 30 Hz camera
//! and 12 Hz inference that takes every second and third frame in turn, each
//! the moment it arrives. Sampling the slot on a fixed 12 Hz tick instead
//! took frames that had waited in the slot for up to a camera period (16 ms
//! on average) before decode even started.

use crate::time::MonoTime;

/// The rate gate, on frame receive times (the node's clock).
#[derive(Clone, Copy, Debug)]
pub struct FrameRateGate {
    period_ns: u64,
    tolerance_ns: u64,
    /// When the next frame is due (before the tolerance); `None` until a
    /// frame was taken.
    next_ns: Option<MonoTime>,
}

impl FrameRateGate {
    pub fn new(period_ns: u64) -> Self {
        let period_ns = period_ns.max(1);
        Self {
            period_ns,
            tolerance_ns: period_ns / 8,
            next_ns: None,
        }
    }

    /// Frames received at or after this instant may be taken.
    pub fn earliest_recv_ns(&self) -> MonoTime {
        self.next_ns
            .map_or(MonoTime::from_ns(0), |n| n.minus_ns(self.tolerance_ns))
    }

    pub fn admits(&self, recv_ns: MonoTime) -> bool {
        recv_ns >= self.earliest_recv_ns()
    }

    /// A frame received at `recv_ns` arrived: whether it is taken (and if so
    /// the schedule advances). The control core replays the inference
    /// loop's gate with it, on its own thread, to know which frames will
    /// come back as setpoints.
    pub fn offer(&mut self, recv_ns: MonoTime) -> bool {
        let admitted = self.admits(recv_ns);
        if admitted {
            self.taken(recv_ns);
        }
        admitted
    }

    /// The frame received at `recv_ns` was taken. The schedule advances by a
    /// period, but never stays behind the frame just taken: after a pause
    /// at most one frame comes early, and the average rate never exceeds
    /// the configured one by more than that.
    pub fn taken(&mut self, recv_ns: MonoTime) {
        let next = match self.next_ns {
            Some(n) => n.plus_ns(self.period_ns).max(recv_ns),
            None => recv_ns.plus_ns(self.period_ns),
        };
        self.next_ns = Some(next);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    /// Feeds camera frames at `camera_ns` intervals (plus `jitter(i)`) for
    /// 60 s and returns the receive times of the frames taken.
    fn run(rate_hz: f64, camera_ns: u64, jitter: impl Fn(u64) -> u64) -> Vec<u64> {
        let mut gate = FrameRateGate::new((1e9 / rate_hz).round() as u64);
        let mut taken = Vec::new();
        for i in 0..60_000 * MS / camera_ns {
            let t = 1000 * MS + i * camera_ns + jitter(i);
            if gate.offer(MonoTime::from_ns(t)) {
                taken.push(t);
            }
        }
        taken
    }

    #[test]
    fn twelve_hz_takes_every_second_and_third_frame_on_arrival() {
        let taken = run(12.0, 33_333_333, |_| 0);
        assert!((719..=721).contains(&taken.len()), "{}", taken.len());
        for w in taken.windows(2) {
            let gap = w[1] - w[0];
            let near = |v: u64| gap.abs_diff(v) <= 1;
            assert!(near(66_666_666) || near(100_000_000), "gap {gap}");
        }
    }

    #[test]
    fn thirty_hz_takes_every_frame_despite_jitter() {
        // +-2 ms of arrival jitter, within the tolerance of 4.2 ms.
        let taken = run(30.0, 33_333_333, |i| (i * 7919 % 5) * MS);
        assert_eq!(taken.len(), 1800);
    }

    #[test]
    fn rates_between_frames_average_out() {
        // 20 Hz from a 30 Hz camera: two frames of every three.
        let taken = run(20.0, 33_333_333, |_| 0);
        assert!((1199..=1201).contains(&taken.len()), "{}", taken.len());
        // A camera slower than the rate: every frame.
        assert_eq!(run(12.0, 100 * MS, |_| 0).len(), 600);
    }

    #[test]
    fn after_a_pause_at_most_one_frame_comes_early() {
        let ms = |v: u64| MonoTime::from_ns(v * MS);
        let mut gate = FrameRateGate::new(83 * MS);
        assert!(gate.admits(ms(0)));
        gate.taken(ms(0));
        assert!(!gate.admits(ms(33)));
        assert_eq!(gate.earliest_recv_ns().ns(), 83 * MS - 83 * MS / 8);
        // No frame for 5 s, then 30 Hz again: the first two are taken (one
        // early), then the rate holds.
        let t = 5000;
        for (dt, admitted) in [
            (0, true),
            (33, true),
            (66, false),
            (100, true),
            (133, false),
            (166, true),
        ] {
            let at = ms(t + dt);
            assert_eq!(gate.admits(at), admitted, "at +{dt} ms");
            if admitted {
                gate.taken(at);
            }
        }
    }
}
