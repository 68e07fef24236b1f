//! Clocks for the adapters (the core never reads a clock: `now_ns` is an
//! argument). Everything live runs on `CLOCK_MONOTONIC`; tests that pause
//! tokio's time use [`TokioClock`], which follows the paused clock.

use std::time::Duration;

/// A source of `now_ns` for the driver loop and the buses.
pub trait Clock: Clone + Send + Sync + 'static {
    fn now_ns(&self) -> u64;

    /// `now_ns` reads `CLOCK_MONOTONIC` (so the driver may wait on a
    /// timerfd, see [`super::timer::FineTimer`], instead of tokio's sleep).
    fn is_monotonic(&self) -> bool {
        false
    }

    /// The tokio instant at which this clock will read `t_ns` (for sleeps).
    fn instant_at(&self, t_ns: u64) -> tokio::time::Instant {
        let now = self.now_ns();
        let base = tokio::time::Instant::now();
        if t_ns > now {
            base + Duration::from_nanos(t_ns - now)
        } else {
            base
        }
    }
}

/// `CLOCK_MONOTONIC` in nanoseconds (the same clock `std::time::Instant`
/// and tokio use on Linux).
#[derive(Clone, Copy, Debug, Default)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }

    fn is_monotonic(&self) -> bool {
        true
    }
}

/// `CLOCK_MONOTONIC` now, in nanoseconds.
pub fn monotonic_ns() -> u64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// `CLOCK_REALTIME` now, in nanoseconds since the Unix epoch.
pub fn realtime_ns() -> u64 {
    clock_ns(libc::CLOCK_REALTIME)
}

/// Steps `CLOCK_REALTIME` by `step_ns` (as NTP or an operator's `date -s`
/// would). Needs `CAP_SYS_TIME`: the HIL harness's `wall_clock_step` fault,
/// run as root (in the project's VM).
pub fn step_realtime(step_ns: i64) -> std::io::Result<()> {
    let now = i128::from(realtime_ns());
    let to = (now + i128::from(step_ns)).max(0);
    let ts = libc::timespec {
        tv_sec: (to / 1_000_000_000) as libc::time_t,
        tv_nsec: (to % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: `ts` is a valid timespec; clock_settime only reads it.
    let rc = unsafe { libc::clock_settime(libc::CLOCK_REALTIME, &ts) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

fn clock_ns(id: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; clock_gettime only writes it.
    let rc = unsafe { libc::clock_gettime(id, &mut ts) };
    if rc != 0 {
        return 0;
    }
    (ts.tv_sec.max(0) as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec.clamp(0, 999_999_999) as u64)
}

/// Nanoseconds since this clock's creation on tokio's clock (follows
/// `tokio::time::pause` / `advance` in tests). Clones share the epoch.
/// Reads start at 1 s so that `0` never means "now".
#[derive(Clone, Copy, Debug)]
pub struct TokioClock {
    epoch: tokio::time::Instant,
}

impl TokioClock {
    pub const START_NS: u64 = 1_000_000_000;

    pub fn new() -> Self {
        Self {
            epoch: tokio::time::Instant::now(),
        }
    }
}

impl Default for TokioClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for TokioClock {
    fn now_ns(&self) -> u64 {
        let d = tokio::time::Instant::now().saturating_duration_since(self.epoch);
        Self::START_NS.saturating_add(u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
    }

    fn instant_at(&self, t_ns: u64) -> tokio::time::Instant {
        self.epoch + Duration::from_nanos(t_ns.saturating_sub(Self::START_NS))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_matches_std_instant_rate() {
        let a = monotonic_ns();
        let i = std::time::Instant::now();
        std::thread::sleep(Duration::from_millis(5));
        let b = monotonic_ns();
        let d = i.elapsed().as_nanos() as u64;
        assert!(b > a);
        // both measure the same interval on the same clock (within 2 ms)
        assert!((b - a).abs_diff(d) < 2_000_000, "{} vs {}", b - a, d);
        assert!(realtime_ns() > 1_600_000_000_000_000_000);
    }

    #[tokio::test]
    async fn tokio_clock_starts_at_one_second_and_sleeps_to_instants() {
        let c = TokioClock::new();
        let t0 = c.now_ns();
        assert!((TokioClock::START_NS..TokioClock::START_NS + 5_000_000).contains(&t0));
        let target = t0 + 20_000_000;
        tokio::time::sleep_until(c.instant_at(target)).await;
        assert!(c.now_ns() >= target);
    }
}
