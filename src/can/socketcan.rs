//! The SocketCAN adapter: a raw CAN socket (crate `socketcan` 4, tokio
//! feature) behind the [`CanBus`] trait.
//!
//! * Open by interface name; a missing or down interface at open is an
//!   error ([`SocketCanError`]).
//! * One background task owns the socket: it writes frames from a bounded
//!   send queue (full = [`SendError::QueueFull`], counted, never blocks the
//!   caller) and forwards received frames and events into a bounded event
//!   queue (overflow counted in `rx_dropped`).
//! * Error frames are enabled (`CAN_RAW_ERR_FILTER`, all classes) and
//!   decoded into [`BusEvent::Error`].
//! * Receive times: the kernel's `SO_TIMESTAMPNS` stamp (taken when the
//!   frame entered the socket layer, on `CLOCK_REALTIME`) mapped onto
//!   `CLOCK_MONOTONIC` by subtracting its age at read time; when a frame
//!   arrives without a stamp, the monotonic read time (counted in
//!   `rx_no_kernel_ts`).
//! * Interface loss (ENETDOWN / ENODEV / ENXIO or any other read error, or
//!   the interface found administratively down): [`BusEvent::InterfaceDown`],
//!   queued frames dropped (never sent late), reopen with exponential
//!   backoff, [`BusEvent::InterfaceUp`] once it is open and up again.

use super::bus::{BusStats, BusStatsSnapshot, CanBus};
use super::clock::{monotonic_ns, realtime_ns};
use super::error_frame::{class, CanBusError, ErrorFrame};
use super::frame::{CanFrame, TimedFrame};
use super::{BusEvent, DownCause, SendError};
use socketcan::{
    CanDataFrame, CanFrame as ScFrame, EmbeddedFrame, ExtendedId, Id, Socket, SocketOptions,
    StandardId,
};
use std::io;
use std::sync::Arc;
use std::time::{Duration, UNIX_EPOCH};
use tokio::io::unix::AsyncFd;
use tokio::io::Interest;
use tokio::sync::mpsc;
use tracing::{debug, info, warn};

/// The crate's raw socket registered with tokio directly (not through
/// `socketcan::tokio`, whose reads wait for READABLE only: a socket error
/// such as ENETDOWN after `ip link set down` raises only EPOLLERR and would
/// never wake them).
type AsyncSocket = AsyncFd<socketcan::CanSocket>;

/// Settings for [`SocketCanBus::open`].
#[derive(Clone, Debug)]
pub struct SocketCanConfig {
    /// Interface name, e.g. `can0`, `vcan0`.
    pub iface: String,
    /// Frames the send queue holds before `send` reports `QueueFull`.
    pub tx_queue: usize,
    /// Events the receive queue holds before the oldest-unread are dropped.
    pub rx_queue: usize,
    /// First reopen delay after an interface loss.
    pub backoff_initial: Duration,
    /// Largest reopen delay.
    pub backoff_max: Duration,
    /// Error classes to receive (`error_frame::class::*`); 0 disables.
    pub error_mask: u32,
}

impl SocketCanConfig {
    pub fn new(iface: impl Into<String>) -> Self {
        Self {
            iface: iface.into(),
            tx_queue: 64,
            rx_queue: 1024,
            backoff_initial: Duration::from_millis(10),
            backoff_max: Duration::from_secs(1),
            error_mask: class::ALL,
        }
    }
}

/// Why the bus could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum SocketCanError {
    #[error(
        "cannot open CAN interface {iface:?}: {source} (does it exist? `ip link show {iface}`)"
    )]
    Open { iface: String, source: io::Error },
    #[error("CAN interface {iface:?} is down (`ip link set {iface} up`)")]
    Down { iface: String },
    #[error("cannot configure CAN socket on {iface:?} ({what}): {source}")]
    Configure {
        iface: String,
        what: &'static str,
        source: io::Error,
    },
    #[error("SocketCanBus::open must be called inside a tokio runtime")]
    NoRuntime,
}

/// A SocketCAN interface as a [`CanBus`].
pub struct SocketCanBus {
    iface: String,
    tx: mpsc::Sender<CanFrame>,
    rx: mpsc::Receiver<BusEvent>,
    stats: Arc<BusStats>,
    tx_capacity: usize,
    task: tokio::task::JoinHandle<()>,
}

impl SocketCanBus {
    /// Opens `cfg.iface` and starts the socket task on the current tokio
    /// runtime.
    pub fn open(cfg: SocketCanConfig) -> Result<Self, SocketCanError> {
        let handle =
            tokio::runtime::Handle::try_current().map_err(|_| SocketCanError::NoRuntime)?;
        // AsyncFd registration needs the runtime context.
        let _guard = handle.enter();
        let sock = open_socket(&cfg)?;
        if !iface_is_up(&cfg.iface) {
            return Err(SocketCanError::Down {
                iface: cfg.iface.clone(),
            });
        }
        let stats = Arc::new(BusStats::default());
        let tx_capacity = cfg.tx_queue.max(1);
        let (tx, tx_rx) = mpsc::channel(tx_capacity);
        let (ev_tx, rx) = mpsc::channel(cfg.rx_queue.max(1));
        let iface = cfg.iface.clone();
        let task = handle.spawn(run(cfg, sock, tx_rx, ev_tx, Arc::clone(&stats)));
        Ok(Self {
            iface,
            tx,
            rx,
            stats,
            tx_capacity,
            task,
        })
    }

    /// The interface name.
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// How receive times are obtained (for logs and reports).
    pub const TIMESTAMP_SOURCE: &'static str =
        "kernel SO_TIMESTAMPNS (CLOCK_REALTIME) mapped to CLOCK_MONOTONIC by its age at read";
}

impl CanBus for SocketCanBus {
    fn send(&self, frame: CanFrame) -> Result<(), SendError> {
        match self.tx.try_send(frame) {
            Ok(()) => Ok(()),
            Err(mpsc::error::TrySendError::Full(_)) => {
                BusStats::inc(&self.stats.tx_queue_full);
                Err(SendError::QueueFull {
                    id: frame.id,
                    capacity: self.tx_capacity,
                })
            }
            Err(mpsc::error::TrySendError::Closed(_)) => Err(SendError::Closed { id: frame.id }),
        }
    }

    async fn recv(&mut self) -> Option<BusEvent> {
        self.rx.recv().await
    }

    fn stats(&self) -> BusStatsSnapshot {
        self.stats.snapshot()
    }
}

impl Drop for SocketCanBus {
    fn drop(&mut self) {
        self.task.abort();
    }
}

fn open_socket(cfg: &SocketCanConfig) -> Result<AsyncSocket, SocketCanError> {
    let iface = &cfg.iface;
    let sock = socketcan::CanSocket::open(iface).map_err(|source| SocketCanError::Open {
        iface: iface.clone(),
        source,
    })?;
    let conf = |what: &'static str| {
        move |source| SocketCanError::Configure {
            iface: iface.clone(),
            what,
            source,
        }
    };
    sock.set_error_filter(cfg.error_mask & class::ALL)
        .map_err(conf("CAN_RAW_ERR_FILTER"))?;
    sock.set_recv_timestamp(true)
        .map_err(conf("SO_TIMESTAMPNS"))?;
    sock.set_nonblocking(true).map_err(conf("O_NONBLOCK"))?;
    // SAFETY: the CanSocket owns its fd; it is moved into the AsyncFd, which
    // deregisters it before the socket (and its fd) is dropped, and nothing
    // else closes or replaces that fd meanwhile.
    unsafe {
        AsyncFd::register_with_interest(
            sock,
            Interest::READABLE | Interest::WRITABLE | Interest::ERROR,
        )
    }
    .map_err(|e| SocketCanError::Configure {
        iface: iface.clone(),
        what: "tokio registration",
        source: e.into_parts().1,
    })
}

/// Whether `iface` exists and has IFF_UP set (`/sys/class/net/IFACE/flags`).
pub fn iface_is_up(iface: &str) -> bool {
    if iface.is_empty() || iface.contains('/') {
        return false;
    }
    let path = format!("/sys/class/net/{iface}/flags");
    match std::fs::read_to_string(path) {
        Ok(s) => {
            let s = s.trim().trim_start_matches("0x");
            u32::from_str_radix(s, 16)
                .map(|f| f & 1 != 0)
                .unwrap_or(false)
        }
        Err(_) => false,
    }
}

/// Our frame to the crate's frame; `None` for an invalid id or length.
pub fn to_socketcan(frame: &CanFrame) -> Option<CanDataFrame> {
    let id = if frame.extended {
        Id::Extended(ExtendedId::new(frame.id)?)
    } else {
        Id::Standard(StandardId::new(u16::try_from(frame.id).ok()?)?)
    };
    CanDataFrame::new(id, frame.payload())
}

enum Rx {
    Data(CanFrame),
    Error(ErrorFrame),
    Other,
}

fn from_socketcan(frame: &ScFrame) -> Rx {
    let raw: &libc::can_frame = frame.as_ref();
    let len = usize::from(raw.can_dlc.min(8));
    match frame {
        ScFrame::Error(_) => Rx::Error(ErrorFrame::from_raw(raw.can_id, &raw.data[..len])),
        ScFrame::Remote(_) => Rx::Other,
        ScFrame::Data(_) => {
            let extended = raw.can_id & libc::CAN_EFF_FLAG != 0;
            let id = if extended {
                raw.can_id & libc::CAN_EFF_MASK
            } else {
                raw.can_id & libc::CAN_SFF_MASK
            };
            let mut data = [0u8; 8];
            data[..len].copy_from_slice(&raw.data[..len]);
            Rx::Data(CanFrame {
                id,
                extended,
                len: len as u8,
                data,
            })
        }
    }
}

/// Kernel receive time (realtime) to monotonic: subtract the stamp's age.
fn mono_from_kernel(ts_real_ns: Option<u64>, stats: &BusStats) -> u64 {
    let mono = monotonic_ns();
    match ts_real_ns {
        Some(ts) => {
            let age = realtime_ns().saturating_sub(ts).min(10_000_000_000);
            mono.saturating_sub(age)
        }
        None => {
            BusStats::inc(&stats.rx_no_kernel_ts);
            mono
        }
    }
}

fn is_interface_gone(e: &io::Error) -> bool {
    matches!(
        e.raw_os_error(),
        Some(libc::ENETDOWN)
            | Some(libc::ENODEV)
            | Some(libc::ENXIO)
            | Some(libc::EADDRNOTAVAIL)
            | Some(libc::EBADF)
    )
}

fn errno(e: &io::Error) -> i32 {
    e.raw_os_error().unwrap_or(-1)
}

fn push(ev_tx: &mpsc::Sender<BusEvent>, stats: &BusStats, ev: BusEvent) {
    if ev_tx.try_send(ev).is_err() {
        BusStats::inc(&stats.rx_dropped);
    }
}

/// The socket task: owns the socket, reopens it after a loss.
async fn run(
    cfg: SocketCanConfig,
    sock: AsyncSocket,
    mut tx_rx: mpsc::Receiver<CanFrame>,
    ev_tx: mpsc::Sender<BusEvent>,
    stats: Arc<BusStats>,
) {
    let mut sock = sock;
    loop {
        let cause = match serve(&sock, &mut tx_rx, &ev_tx, &stats).await {
            Served::Closed => return,
            Served::Down(cause) => cause,
        };
        // close the lost socket before reopening
        drop(sock);
        BusStats::inc(&stats.interface_down);
        warn!(iface = %cfg.iface, ?cause, "CAN interface lost; reopening with backoff");
        push(
            &ev_tx,
            &stats,
            BusEvent::InterfaceDown {
                t_ns: monotonic_ns(),
                cause,
            },
        );
        match reopen(&cfg, &mut tx_rx, &stats).await {
            Some((s, attempts)) => {
                info!(iface = %cfg.iface, attempts, "CAN interface back");
                push(
                    &ev_tx,
                    &stats,
                    BusEvent::InterfaceUp {
                        t_ns: monotonic_ns(),
                        attempts,
                    },
                );
                sock = s;
            }
            None => return,
        }
    }
}

enum Served {
    Closed,
    Down(DownCause),
}

async fn serve(
    sock: &AsyncSocket,
    tx_rx: &mut mpsc::Receiver<CanFrame>,
    ev_tx: &mpsc::Sender<BusEvent>,
    stats: &BusStats,
) -> Served {
    loop {
        tokio::select! {
            biased;
            r = sock.async_io(Interest::READABLE | Interest::ERROR, |s| s.read_frame_with_timestamps()) => match r {
                Ok((frame, ts)) => {
                    let ts_ns = ts.socket.and_then(|t| t.duration_since(UNIX_EPOCH).ok())
                        .map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX));
                    let t_ns = mono_from_kernel(ts_ns, stats);
                    match from_socketcan(&frame) {
                        Rx::Data(f) => {
                            BusStats::inc(&stats.rx_frames);
                            push(ev_tx, stats, BusEvent::Frame(TimedFrame { t_ns, frame: f }));
                        }
                        Rx::Error(e) => {
                            BusStats::inc(&stats.rx_error_frames);
                            debug!(error = %e, "CAN error frame");
                            push(ev_tx, stats, BusEvent::Error { t_ns, error: CanBusError::ErrorFrame(e) });
                        }
                        Rx::Other => BusStats::inc(&stats.rx_non_data),
                    }
                }
                Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted) => {}
                Err(e) => return Served::Down(DownCause::Os { errno: errno(&e) }),
            },
            f = tx_rx.recv() => {
                let Some(f) = f else { return Served::Closed };
                if let Some(cause) = write(sock, &f, ev_tx, stats).await {
                    BusStats::inc(&stats.tx_dropped_down);
                    return Served::Down(cause);
                }
            }
        }
    }
}

/// Writes one frame; `Some(cause)` when the interface is gone.
async fn write(
    sock: &AsyncSocket,
    f: &CanFrame,
    ev_tx: &mpsc::Sender<BusEvent>,
    stats: &BusStats,
) -> Option<DownCause> {
    let Some(sf) = to_socketcan(f) else {
        BusStats::inc(&stats.tx_errors);
        let error = CanBusError::TxFailed {
            id: f.id,
            errno: libc::EINVAL,
        };
        push(
            ev_tx,
            stats,
            BusEvent::Error {
                t_ns: monotonic_ns(),
                error,
            },
        );
        return None;
    };
    let mut r = sock.get_ref().write_frame(&sf);
    if matches!(&r, Err(e) if e.kind() == io::ErrorKind::WouldBlock) {
        // socket buffer full: wait briefly for room, a late command is useless
        let wait = sock.async_io(Interest::WRITABLE, |s| s.write_frame(&sf));
        r = match tokio::time::timeout(Duration::from_millis(5), wait).await {
            Ok(r) => r,
            Err(_) => Err(io::Error::from_raw_os_error(libc::EAGAIN)),
        };
    }
    match r {
        Ok(()) => {
            BusStats::inc(&stats.tx_frames);
            None
        }
        Err(e) if is_interface_gone(&e) => Some(DownCause::Os { errno: errno(&e) }),
        Err(e) => {
            BusStats::inc(&stats.tx_errors);
            let error = CanBusError::TxFailed {
                id: f.id,
                errno: errno(&e),
            };
            push(
                ev_tx,
                stats,
                BusEvent::Error {
                    t_ns: monotonic_ns(),
                    error,
                },
            );
            None
        }
    }
}

/// Reopens with exponential backoff, dropping (and counting) frames queued
/// meanwhile. `None` when the bus handle was dropped.
async fn reopen(
    cfg: &SocketCanConfig,
    tx_rx: &mut mpsc::Receiver<CanFrame>,
    stats: &BusStats,
) -> Option<(AsyncSocket, u32)> {
    let mut delay = cfg.backoff_initial.max(Duration::from_millis(1));
    let mut attempts = 0u32;
    loop {
        let sleep = tokio::time::sleep(delay);
        tokio::pin!(sleep);
        loop {
            tokio::select! {
                _ = &mut sleep => break,
                f = tx_rx.recv() => match f {
                    Some(_) => BusStats::inc(&stats.tx_dropped_down),
                    None => return None,
                },
            }
        }
        attempts = attempts.saturating_add(1);
        BusStats::inc(&stats.reopen_attempts);
        if iface_is_up(&cfg.iface) {
            match open_socket(cfg) {
                Ok(s) => return Some((s, attempts)),
                Err(e) => debug!(error = %e, attempts, "CAN reopen failed"),
            }
        }
        delay = (delay * 2).min(cfg.backoff_max.max(cfg.backoff_initial));
    }
}
