//! Watchdogs of the node core: camera silence and inference stall. (Missing
//! PACMod reports are the PACMod controller's own.)
//!
//! The PACMod controller also drops a steering setpoint older than
//! `pacmod.setpoint_timeout_ms` (`SetpointStale`). That timeout counts from
//! the last *steered* frame, which at an inference rate below the camera's
//! is older than the last *received* one, so it can come before the camera
//! timeout. The watchdog therefore watches the setpoint's age too and, when
//! it reaches the setpoint timeout, says why: no frame arrived since the
//! last estimate that the inference loop would have taken (the camera is
//! silent), or such frames came and gave no estimate (inference stalled,
//! or only stale frames). The node core checks the watchdog before the
//! PACMod controller, so a camera loss is reported as a camera loss at
//! every inference rate.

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
    /// The PACMod controller's setpoint timeout (`u64::MAX`: not watched).
    setpoint_timeout_ns: u64,
    last_frame_ns: Option<u64>,
    last_estimate_ns: Option<u64>,
    /// Receive time of the frame behind the last estimate.
    last_estimate_frame_ns: Option<u64>,
    /// Receive time of the last frame the inference loop takes.
    last_admitted_ns: Option<u64>,
    armed_ns: Option<u64>,
}

impl Watchdog {
    pub fn new(camera_timeout_ns: u64, stall_timeout_ns: u64) -> Self {
        Self {
            camera_timeout_ns,
            stall_timeout_ns,
            setpoint_timeout_ns: u64::MAX,
            last_frame_ns: None,
            last_estimate_ns: None,
            last_estimate_frame_ns: None,
            last_admitted_ns: None,
            armed_ns: None,
        }
    }

    /// Also watches the setpoint's age (the PACMod controller's
    /// `setpoint_timeout`), see the module doc.
    pub fn with_setpoint_timeout(mut self, setpoint_timeout_ns: u64) -> Self {
        self.setpoint_timeout_ns = setpoint_timeout_ns;
        self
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
    /// A frame received at `recv_ns` that the inference loop takes (its
    /// rate gate admits it): an estimate, or a failure, should follow.
    pub fn frame_admitted(&mut self, recv_ns: u64) {
        self.last_admitted_ns = Some(self.last_admitted_ns.map_or(recv_ns, |t| t.max(recv_ns)));
    }
    /// An estimate at `now_ns` of the frame received at `frame_recv_ns`.
    pub fn estimate_seen(&mut self, now_ns: u64, frame_recv_ns: u64) {
        self.last_estimate_ns = Some(self.last_estimate_ns.map_or(now_ns, |t| t.max(now_ns)));
        self.last_estimate_frame_ns = Some(
            self.last_estimate_frame_ns
                .map_or(frame_recv_ns, |t| t.max(frame_recv_ns)),
        );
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
        // The setpoint's age counts from the last estimate itself (the
        // PACMod controller's clock), not from the arming.
        let setpoint_ref = self.last_estimate_ns.unwrap_or(armed);
        if now_ns.saturating_sub(setpoint_ref) > self.setpoint_timeout_ns {
            let frame_taken_since = self
                .last_admitted_ns
                .is_some_and(|a| self.last_estimate_frame_ns.is_none_or(|e| a > e));
            return Some(if frame_taken_since {
                WatchdogTrip::InferenceStalled {
                    since_ns: setpoint_ref,
                }
            } else {
                WatchdogTrip::CameraSilent {
                    since_ns: frame_ref,
                }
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
        let s = self
            .last_estimate_ns
            .unwrap_or(armed)
            .saturating_add(self.setpoint_timeout_ns)
            .saturating_add(1);
        Some(f.min(e).min(s))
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
        w.estimate_seen(1000 * MS, 990 * MS);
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

    /// Each timeout trips one nanosecond after it has fully elapsed, never
    /// at it, and `next_deadline_ns` is that instant for whichever comes
    /// first.
    #[test]
    fn each_timeout_trips_just_after_it_and_the_deadline_says_when() {
        // camera first: 100 ms after the last frame
        let mut w = Watchdog::new(100 * MS, 300 * MS).with_setpoint_timeout(200 * MS);
        w.arm(1000 * MS);
        w.frame_seen(1010 * MS);
        w.estimate_seen(1020 * MS, 1010 * MS);
        assert_eq!(w.next_deadline_ns(), Some(1110 * MS + 1));
        assert_eq!(w.check(1110 * MS), None);
        assert_eq!(
            w.check(1110 * MS + 1),
            Some(WatchdogTrip::CameraSilent {
                since_ns: 1010 * MS
            })
        );
        // setpoint first: 200 ms after the last estimate, frames coming
        let mut w = Watchdog::new(500 * MS, 300 * MS).with_setpoint_timeout(200 * MS);
        w.arm(1000 * MS);
        w.estimate_seen(1020 * MS, 1010 * MS);
        w.frame_seen(1150 * MS);
        w.frame_admitted(1150 * MS);
        assert_eq!(w.next_deadline_ns(), Some(1220 * MS + 1));
        assert_eq!(w.check(1220 * MS), None);
        assert_eq!(
            w.check(1220 * MS + 1),
            Some(WatchdogTrip::InferenceStalled {
                since_ns: 1020 * MS
            })
        );
        // stall first (no setpoint timeout): 300 ms after the last estimate
        let mut w = Watchdog::new(500 * MS, 300 * MS);
        w.arm(1000 * MS);
        w.estimate_seen(1020 * MS, 1010 * MS);
        w.frame_seen(1300 * MS);
        assert_eq!(w.next_deadline_ns(), Some(1320 * MS + 1));
        assert_eq!(w.check(1320 * MS), None);
        assert_eq!(
            w.check(1320 * MS + 1),
            Some(WatchdogTrip::InferenceStalled {
                since_ns: 1020 * MS
            })
        );
        // nothing seen since arming: every timeout counts from the arming
        let mut w = Watchdog::new(100 * MS, 50 * MS).with_setpoint_timeout(80 * MS);
        assert_eq!(w.next_deadline_ns(), None, "disarmed");
        w.arm(2000 * MS);
        assert_eq!(w.next_deadline_ns(), Some(2050 * MS + 1));
        assert_eq!(w.check(2050 * MS), None);
        assert_eq!(
            w.check(2050 * MS + 1),
            Some(WatchdogTrip::InferenceStalled {
                since_ns: 2000 * MS
            })
        );
        // frames and estimates from before the arming do not count
        let mut w = Watchdog::new(100 * MS, 300 * MS);
        w.frame_seen(500 * MS);
        w.estimate_seen(500 * MS, 490 * MS);
        w.arm(2000 * MS);
        assert_eq!(w.next_deadline_ns(), Some(2100 * MS + 1));
        assert_eq!(w.check(2100 * MS), None);
        assert_eq!(
            w.check(2100 * MS + 1),
            Some(WatchdogTrip::CameraSilent {
                since_ns: 2000 * MS
            })
        );
    }

    /// Out-of-order reports keep the latest instant.
    #[test]
    fn the_latest_frame_and_estimate_count() {
        let mut w = Watchdog::new(100 * MS, 300 * MS).with_setpoint_timeout(200 * MS);
        w.arm(1000 * MS);
        w.frame_seen(1050 * MS);
        w.frame_seen(1040 * MS);
        w.frame_admitted(1050 * MS);
        w.frame_admitted(1040 * MS);
        w.estimate_seen(1060 * MS, 1050 * MS);
        w.estimate_seen(1055 * MS, 1040 * MS);
        assert_eq!(w.check(1150 * MS), None);
        assert_eq!(
            w.check(1150 * MS + 1),
            Some(WatchdogTrip::CameraSilent {
                since_ns: 1050 * MS
            })
        );
        // the admitted frame (1050) has its estimate: silence, not a stall
        w.frame_seen(1255 * MS);
        assert_eq!(w.check(1260 * MS), None);
        assert_eq!(
            w.check(1260 * MS + 1),
            Some(WatchdogTrip::CameraSilent {
                since_ns: 1255 * MS
            })
        );
    }

    /// The setpoint's age (250 ms) reached before the camera timeout: a
    /// camera that sent nothing the inference loop would take is silent;
    /// one whose taken frames gave no estimate is an inference stall.
    #[test]
    fn a_stale_setpoint_is_blamed_on_the_camera_or_on_inference() {
        let mut w = Watchdog::new(250 * MS, 300 * MS).with_setpoint_timeout(250 * MS);
        w.arm(900 * MS);
        w.frame_seen(1000 * MS);
        w.frame_admitted(1000 * MS);
        w.estimate_seen(1010 * MS, 1000 * MS);
        // a frame the rate gate skips, then nothing
        w.frame_seen(1033 * MS);
        assert_eq!(w.next_deadline_ns(), Some(1260 * MS + 1));
        assert_eq!(w.check(1260 * MS), None);
        assert_eq!(
            w.check(1260 * MS + 1),
            Some(WatchdogTrip::CameraSilent {
                since_ns: 1033 * MS
            })
        );
        // a taken frame without its estimate
        w.frame_seen(1066 * MS);
        w.frame_admitted(1066 * MS);
        assert_eq!(
            w.check(1260 * MS + 1),
            Some(WatchdogTrip::InferenceStalled {
                since_ns: 1010 * MS
            })
        );
        // its estimate comes: nothing stale
        w.estimate_seen(1076 * MS, 1066 * MS);
        assert_eq!(w.check(1260 * MS + 1), None);
    }
}
