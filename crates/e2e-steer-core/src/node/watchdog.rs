//! Watchdogs of the node core: camera silence and inference stall. (Missing
//! PACMod reports and stale setpoints are the PACMod controller's own.)

/// Why the watchdog wants the car disengaged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WatchdogTrip {
    /// No camera frame for longer than the camera timeout.
    CameraSilent { since_ns: u64 },
    /// No fresh steering estimate for longer than the stall timeout.
    InferenceStalled { since_ns: u64 },
}

/// Tracks the last camera frame and the last estimate.
#[derive(Clone, Copy, Debug)]
pub struct Watchdog {
    camera_timeout_ns: u64,
    stall_timeout_ns: u64,
    last_frame_ns: Option<u64>,
    last_estimate_ns: Option<u64>,
    armed_ns: Option<u64>,
}

impl Watchdog {
    pub fn new(camera_timeout_ns: u64, stall_timeout_ns: u64) -> Self {
        Self {
            camera_timeout_ns,
            stall_timeout_ns,
            last_frame_ns: None,
            last_estimate_ns: None,
            armed_ns: None,
        }
    }

    /// Starts watching (on engagement): silence counts from `now_ns` at the latest.
    pub fn arm(&mut self, now_ns: u64) {
        self.armed_ns = Some(now_ns);
    }
    pub fn disarm(&mut self) {
        self.armed_ns = None;
    }
    pub fn frame_seen(&mut self, recv_ns: u64) {
        self.last_frame_ns = Some(self.last_frame_ns.map_or(recv_ns, |t| t.max(recv_ns)));
    }
    pub fn estimate_seen(&mut self, now_ns: u64) {
        self.last_estimate_ns = Some(self.last_estimate_ns.map_or(now_ns, |t| t.max(now_ns)));
    }

    /// The trip, if any, at `now_ns` (only while armed).
    pub fn check(&self, now_ns: u64) -> Option<WatchdogTrip> {
        let armed = self.armed_ns?;
        let frame_ref = self.last_frame_ns.map_or(armed, |t| t.max(armed));
        if now_ns.saturating_sub(frame_ref) > self.camera_timeout_ns {
            return Some(WatchdogTrip::CameraSilent {
                since_ns: frame_ref,
            });
        }
        let est_ref = self.last_estimate_ns.map_or(armed, |t| t.max(armed));
        if now_ns.saturating_sub(est_ref) > self.stall_timeout_ns {
            return Some(WatchdogTrip::InferenceStalled { since_ns: est_ref });
        }
        None
    }

    /// When the watchdog would trip next if nothing arrives (for timers).
    pub fn next_deadline_ns(&self) -> Option<u64> {
        let armed = self.armed_ns?;
        let f = self.last_frame_ns.map_or(armed, |t| t.max(armed)) + self.camera_timeout_ns + 1;
        let e = self.last_estimate_ns.map_or(armed, |t| t.max(armed)) + self.stall_timeout_ns + 1;
        Some(f.min(e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn trips_only_when_armed_and_silent() {
        let mut w = Watchdog::new(250 * MS, 300 * MS);
        assert_eq!(w.check(10_000 * MS), None, "disarmed");
        w.arm(1000 * MS);
        w.frame_seen(1000 * MS);
        w.estimate_seen(1000 * MS);
        assert_eq!(w.check(1200 * MS), None);
        assert_eq!(
            w.check(1251 * MS),
            Some(WatchdogTrip::CameraSilent {
                since_ns: 1000 * MS
            })
        );
        w.frame_seen(1250 * MS);
        assert_eq!(
            w.check(1301 * MS),
            Some(WatchdogTrip::InferenceStalled {
                since_ns: 1000 * MS
            })
        );
        assert_eq!(w.next_deadline_ns(), Some(1300 * MS + 1));
        w.disarm();
        assert_eq!(w.check(5000 * MS), None);
    }
}
