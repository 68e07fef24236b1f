//! `sd_notify` for `Type=notify` services: READY=1, WATCHDOG=1, STATUS=...,
//! STOPPING=1. A no-op when `NOTIFY_SOCKET` is unset (not started by
//! systemd), so the node calls it unconditionally.
//!
//! The socket is connected once at start-up; a watchdog ping is one
//! non-blocking `send` of a static buffer (no allocation), so the control loop
//! can ping it. [`WatchdogPacer`] decides when a ping is due (pure, `now_ns`
//! as input): every half of `WatchdogSec`, as `sd_watchdog_enabled(3)`
//! recommends.

use std::ffi::OsStr;
use std::io;
use std::os::unix::net::UnixDatagram;
use std::time::Duration;

/// A connection to systemd's notification socket, or nothing.
#[derive(Debug)]
pub struct SdNotifier {
    sock: Option<UnixDatagram>,
}

impl SdNotifier {
    /// From the process environment (`NOTIFY_SOCKET`).
    pub fn from_env() -> io::Result<Self> {
        Self::from_socket_path(std::env::var_os("NOTIFY_SOCKET").as_deref())
    }

    /// A notifier that does nothing.
    pub fn disabled() -> Self {
        Self { sock: None }
    }

    /// From a `NOTIFY_SOCKET` value: a path, or `@name` for an abstract
    /// socket. `None` or empty: disabled.
    pub fn from_socket_path(path: Option<&OsStr>) -> io::Result<Self> {
        let Some(path) = path.filter(|p| !p.is_empty()) else {
            return Ok(Self::disabled());
        };
        let sock = UnixDatagram::unbound()?;
        let bytes = std::os::unix::ffi::OsStrExt::as_bytes(path);
        if let Some(name) = bytes.strip_prefix(b"@") {
            use std::os::linux::net::SocketAddrExt;
            let addr = std::os::unix::net::SocketAddr::from_abstract_name(name)?;
            sock.connect_addr(&addr)?;
        } else {
            sock.connect(path)?;
        }
        sock.set_nonblocking(true)?;
        Ok(Self { sock: Some(sock) })
    }

    /// True if connected to a notification socket.
    pub fn is_enabled(&self) -> bool {
        self.sock.is_some()
    }

    fn send(&self, msg: &[u8]) -> io::Result<()> {
        match &self.sock {
            None => Ok(()),
            Some(s) => {
                let n = s.send(msg)?;
                if n == msg.len() {
                    Ok(())
                } else {
                    Err(io::Error::new(
                        io::ErrorKind::WriteZero,
                        "short sd_notify datagram",
                    ))
                }
            }
        }
    }

    /// `READY=1`: start-up finished (call after the camera subscription,
    /// the model and the CAN interface are up).
    pub fn ready(&self) -> io::Result<()> {
        self.send(b"READY=1\n")
    }

    /// `WATCHDOG=1`. Allocation-free.
    pub fn watchdog(&self) -> io::Result<()> {
        self.send(b"WATCHDOG=1\n")
    }

    /// `STOPPING=1`.
    pub fn stopping(&self) -> io::Result<()> {
        self.send(b"STOPPING=1\n")
    }

    /// `STATUS=<text>` (newlines replaced by spaces). Allocates; not for the
    /// hot path.
    pub fn status(&self, text: &str) -> io::Result<()> {
        if self.sock.is_none() {
            return Ok(());
        }
        let msg = format!("STATUS={}\n", text.replace('\n', " "));
        self.send(msg.as_bytes())
    }
}

/// The watchdog interval systemd asked for (`WATCHDOG_USEC`, for this PID),
/// or `None` when the watchdog is off.
pub fn watchdog_interval() -> Option<Duration> {
    sd_notify::watchdog_enabled()
}

/// Decides when the next `WATCHDOG=1` is due: every `interval / 2`.
#[derive(Clone, Copy, Debug)]
pub struct WatchdogPacer {
    period_ns: u64,
    next_ns: u64,
}

impl WatchdogPacer {
    /// A pacer for systemd's watchdog interval; `None` gives a pacer that is
    /// never due.
    pub fn new(interval: Option<Duration>) -> Self {
        let period_ns = interval.map_or(u64::MAX, |d| {
            (d.as_nanos() / 2).min(u128::from(u64::MAX)) as u64
        });
        Self {
            period_ns: period_ns.max(1),
            next_ns: 0,
        }
    }

    /// True (and re-armed) if a ping is due at `now_ns`. The first call with a
    /// watchdog configured is always due.
    pub fn due(&mut self, now_ns: u64) -> bool {
        if self.period_ns == u64::MAX || now_ns < self.next_ns {
            return false;
        }
        self.next_ns = now_ns.saturating_add(self.period_ns);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::OsString;

    fn receiver() -> (tempfile::TempDir, OsString, UnixDatagram) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("notify.sock");
        let rx = UnixDatagram::bind(&path).unwrap();
        rx.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        (dir, path.into_os_string(), rx)
    }

    fn recv(rx: &UnixDatagram) -> String {
        let mut buf = [0u8; 256];
        let n = rx.recv(&mut buf).unwrap();
        String::from_utf8(buf[..n].to_vec()).unwrap()
    }

    #[test]
    fn sends_ready_watchdog_status_stopping_to_a_real_socket() {
        let (_dir, path, rx) = receiver();
        let n = SdNotifier::from_socket_path(Some(&path)).unwrap();
        assert!(n.is_enabled());
        n.ready().unwrap();
        assert_eq!(recv(&rx), "READY=1\n");
        n.watchdog().unwrap();
        assert_eq!(recv(&rx), "WATCHDOG=1\n");
        n.status("camera 30 Hz\nengaged").unwrap();
        assert_eq!(recv(&rx), "STATUS=camera 30 Hz engaged\n");
        n.stopping().unwrap();
        assert_eq!(recv(&rx), "STOPPING=1\n");
    }

    #[test]
    fn abstract_socket_is_supported() {
        let name = format!("e2e-steer-test-{}", std::process::id());
        use std::os::linux::net::SocketAddrExt;
        let addr = std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes()).unwrap();
        let rx = UnixDatagram::bind_addr(&addr).unwrap();
        rx.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        let n = SdNotifier::from_socket_path(Some(OsStr::new(&format!("@{name}")))).unwrap();
        n.ready().unwrap();
        assert_eq!(recv(&rx), "READY=1\n");
    }

    #[test]
    fn unset_socket_is_a_no_op_and_missing_socket_an_error() {
        let n = SdNotifier::from_socket_path(None).unwrap();
        assert!(!n.is_enabled());
        n.ready().unwrap();
        n.watchdog().unwrap();
        n.status("x").unwrap();
        assert!(!SdNotifier::from_socket_path(Some(OsStr::new("")))
            .unwrap()
            .is_enabled());
        assert!(SdNotifier::from_socket_path(Some(OsStr::new("/nonexistent/e2e/notify"))).is_err());
    }

    #[test]
    fn pacer_pings_every_half_interval() {
        let mut p = WatchdogPacer::new(Some(Duration::from_millis(200)));
        assert!(p.due(1_000));
        assert!(!p.due(1_000 + 99_999_999));
        assert!(p.due(1_000 + 100_000_000));
        assert!(!p.due(1_000 + 150_000_000));
        let mut off = WatchdogPacer::new(None);
        assert!(!off.due(0));
        assert!(!off.due(u64::MAX));
    }
}
