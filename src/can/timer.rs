//! A `CLOCK_MONOTONIC` timerfd awaited through tokio, for the driver loop's
//! deadlines.
//!
//! tokio's timer wheel has millisecond resolution and rounds a sleep up to
//! the next tick, so a frame held back by the 1 ms PACMod frame spacing went
//! out up to ~2.5 ms late (measured: the node bench's "latched -> handed"
//! p99). A timerfd armed at the absolute deadline wakes within tens of
//! microseconds. It only applies to clocks that read `CLOCK_MONOTONIC`
//! ([`super::Clock::is_monotonic`]); tests on tokio's paused clock keep
//! tokio's sleep.

use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};

use tokio::io::unix::AsyncFd;

/// One timerfd, re-armed only when the deadline changes.
#[derive(Debug)]
pub struct FineTimer {
    fd: AsyncFd<OwnedFd>,
    armed_ns: Option<u64>,
}

impl FineTimer {
    /// Fails if the kernel refuses a timerfd (the caller then falls back to
    /// tokio's sleep). Must be called inside a tokio runtime with IO
    /// enabled (as `AsyncFd::new`, it panics otherwise): every runtime
    /// that drives a SocketCAN bus has IO enabled anyway.
    pub fn new() -> io::Result<Self> {
        // SAFETY: plain syscall; the result is checked before use.
        let raw = unsafe {
            libc::timerfd_create(
                libc::CLOCK_MONOTONIC,
                libc::TFD_NONBLOCK | libc::TFD_CLOEXEC,
            )
        };
        if raw < 0 {
            return Err(io::Error::last_os_error());
        }
        // SAFETY: `raw` is a fresh descriptor we own.
        let owned = unsafe { OwnedFd::from_raw_fd(raw) };
        // SAFETY: the `OwnedFd` keeps the descriptor open, and refers to the
        // same timerfd, for as long as the `AsyncFd` owns it.
        let fd = unsafe { AsyncFd::register(owned) }?;
        Ok(Self { fd, armed_ns: None })
    }

    fn arm(&mut self, at_ns: u64) -> io::Result<()> {
        if self.armed_ns == Some(at_ns) {
            return Ok(());
        }
        // An all-zero value disarms a timerfd: a deadline at 0 means "now".
        let at = at_ns.max(1);
        let spec = libc::itimerspec {
            it_interval: libc::timespec {
                tv_sec: 0,
                tv_nsec: 0,
            },
            it_value: libc::timespec {
                tv_sec: (at / 1_000_000_000) as libc::time_t,
                tv_nsec: (at % 1_000_000_000) as libc::c_long,
            },
        };
        // SAFETY: valid descriptor and itimerspec; the old value is not asked for.
        let rc = unsafe {
            libc::timerfd_settime(
                self.fd.as_raw_fd(),
                libc::TFD_TIMER_ABSTIME,
                &spec,
                std::ptr::null_mut(),
            )
        };
        if rc != 0 {
            self.armed_ns = None;
            return Err(io::Error::last_os_error());
        }
        self.armed_ns = Some(at_ns);
        Ok(())
    }

    /// Completes once `CLOCK_MONOTONIC` has reached `at_ns` (at once if it
    /// already has). Cancel-safe: dropping it leaves the timer armed, and
    /// the next call re-arms only if the deadline moved.
    pub async fn sleep_until(&mut self, at_ns: u64, now_ns: impl Fn() -> u64) -> io::Result<()> {
        self.arm(at_ns)?;
        loop {
            if now_ns() >= at_ns {
                return Ok(());
            }
            let mut guard = self.fd.readable().await?;
            let mut expirations = [0u8; 8];
            // SAFETY: reads at most 8 bytes into a live 8-byte buffer.
            let n = unsafe {
                libc::read(
                    guard.get_inner().as_raw_fd(),
                    expirations.as_mut_ptr().cast(),
                    expirations.len(),
                )
            };
            if n < 0 {
                let e = io::Error::last_os_error();
                if e.kind() == io::ErrorKind::WouldBlock {
                    guard.clear_ready();
                    continue;
                }
                return Err(e);
            }
            // Expired (or a stale expiration of an earlier deadline: the
            // clock check above decides). A read disarms a one-shot timer.
            self.armed_ns = None;
            if now_ns() < at_ns {
                self.arm(at_ns)?;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::clock::monotonic_ns;

    #[tokio::test]
    async fn never_wakes_before_the_deadline() {
        // How late it wakes is measured by the node bench, not asserted.
        let mut t = FineTimer::new().unwrap();
        for i in 0..20u64 {
            let at = monotonic_ns() + 300_000 + i * 10_000;
            t.sleep_until(at, monotonic_ns).await.unwrap();
            let now = monotonic_ns();
            assert!(now >= at, "woke {} ns early", at - now);
        }
    }

    #[tokio::test]
    async fn past_deadline_returns_at_once_and_cancel_then_rearm_works() {
        let mut t = FineTimer::new().unwrap();
        t.sleep_until(0, monotonic_ns).await.unwrap();
        t.sleep_until(monotonic_ns() - 1, monotonic_ns)
            .await
            .unwrap();
        // Cancelled by a shorter tokio sleep, then awaited to completion.
        let at = monotonic_ns() + 20_000_000;
        tokio::select! {
            _ = t.sleep_until(at, monotonic_ns) => panic!("woke before the deadline"),
            _ = tokio::time::sleep(std::time::Duration::from_millis(2)) => {}
        }
        t.sleep_until(at, monotonic_ns).await.unwrap();
        assert!(monotonic_ns() >= at);
    }
}
