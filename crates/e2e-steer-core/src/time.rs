//! The node's two clocks as two types, so that a camera's header stamp can
//! never be compared with, or subtracted from, a time on the node's clock:
//! that does not compile.
//!
//! - [`RosTime`]: a ROS time stamp, ns since the Unix epoch on the sender's
//!   clock (image header stamps, stamps of published messages). The
//!   camera's clock and the node computer's wall clock agree only as far as
//!   NTP / PTP makes them.
//! - [`MonoTime`]: an instant on the node's clock: `CLOCK_MONOTONIC` on the
//!   car, the recording's log time in replay, the simulated clock in the
//!   HIL harness. Everything the core decides on (ages, deadlines,
//!   latencies) is measured on it.
//!
//! The one place where the two meet is the frame's arrival: its stamp's
//! age in ROS time maps the stamp onto the node's clock
//! ([`MonoTime::minus_ns`], `node::FrameSlot::put`).
//!
//! They do not mix, nor does a stamp with a bare number of ns:
//!
//! ```compile_fail
//! use e2e_steer_core::time::{MonoTime, RosTime};
//! let _ = RosTime::from_ns(1) < MonoTime::from_ns(2);
//! ```
//!
//! ```compile_fail
//! use e2e_steer_core::time::RosTime;
//! let now_ns: u64 = 2;
//! let _ = RosTime::from_ns(1) < now_ns;
//! ```
//!
//! ```
//! use e2e_steer_core::time::{MonoTime, RosTime};
//! let (recv, stamp) = (MonoTime::from_ns(9_000), RosTime::from_ns(1_000));
//! let age_ns = stamp.age_at(RosTime::from_ns(1_400));
//! assert_eq!(recv.minus_ns(age_ns), MonoTime::from_ns(8_600));
//! ```

use serde::Serialize;
use std::fmt;

/// A ROS time stamp (ns since the Unix epoch).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(transparent)]
pub struct RosTime(u64);

impl RosTime {
    pub const fn from_ns(ns: u64) -> Self {
        Self(ns)
    }

    pub const fn ns(self) -> u64 {
        self.0
    }

    /// How much older this stamp is than `later` (0 if it is not older).
    pub const fn age_at(self, later: RosTime) -> u64 {
        later.0.saturating_sub(self.0)
    }
}

/// An instant on the node's clock (ns).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(transparent)]
pub struct MonoTime(u64);

impl MonoTime {
    pub const fn from_ns(ns: u64) -> Self {
        Self(ns)
    }

    pub const fn ns(self) -> u64 {
        self.0
    }

    /// Nanoseconds from `earlier` to this instant (0 if `earlier` is later).
    pub const fn since(self, earlier: MonoTime) -> u64 {
        self.0.saturating_sub(earlier.0)
    }

    /// This instant `d_ns` earlier (saturating at 0).
    pub const fn minus_ns(self, d_ns: u64) -> Self {
        Self(self.0.saturating_sub(d_ns))
    }

    /// This instant `d_ns` later (saturating).
    pub const fn plus_ns(self, d_ns: u64) -> Self {
        Self(self.0.saturating_add(d_ns))
    }
}

impl fmt::Display for RosTime {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ns (ROS time)", self.0)
    }
}

impl fmt::Display for MonoTime {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ns (node clock)", self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_saturate_and_instants_move() {
        let (a, b) = (MonoTime::from_ns(5), MonoTime::from_ns(9));
        assert_eq!((b.since(a), a.since(b)), (4, 0));
        assert_eq!(a.minus_ns(10), MonoTime::from_ns(0));
        assert_eq!(a.plus_ns(u64::MAX).ns(), u64::MAX);
        let (s, r) = (RosTime::from_ns(100), RosTime::from_ns(160));
        assert_eq!((s.age_at(r), r.age_at(s)), (60, 0));
    }
}
