//! The bus abstraction every CAN adapter implements (SocketCAN, the
//! in-process bus).
//!
//! Sending never blocks the control loop: a frame goes into a bounded queue
//! and a full queue is a counted [`SendError::QueueFull`]. Receiving yields
//! [`BusEvent`]s: frames, decoded error frames, and interface loss /
//! recovery (the event types are the core's, `e2e_steer_core::can`).

use super::{BusEvent, CanFrame, SendError};
use std::future::Future;
use std::sync::atomic::{AtomicU64, Ordering};

/// A CAN bus endpoint.
///
/// `send` is synchronous and never blocks (bounded queue); `recv` waits for
/// the next event. `recv` returns `None` only when the bus is closed for
/// good (adapter task gone), never on a transient interface loss.
pub trait CanBus: Send {
    /// Queue a frame for transmission.
    fn send(&self, frame: CanFrame) -> Result<(), SendError>;
    /// The next event. Cancel-safe: dropping the future loses no event.
    fn recv(&mut self) -> impl Future<Output = Option<BusEvent>> + Send;
    /// Counters since the bus was opened.
    fn stats(&self) -> BusStatsSnapshot;
}

/// Counters shared between a bus handle and its background task.
#[derive(Debug, Default)]
pub struct BusStats {
    pub tx_frames: AtomicU64,
    pub tx_queue_full: AtomicU64,
    pub tx_dropped_down: AtomicU64,
    pub tx_errors: AtomicU64,
    pub rx_frames: AtomicU64,
    pub rx_error_frames: AtomicU64,
    pub rx_dropped: AtomicU64,
    pub rx_non_data: AtomicU64,
    pub rx_no_kernel_ts: AtomicU64,
    pub interface_down: AtomicU64,
    pub reopen_attempts: AtomicU64,
}

/// A copy of [`BusStats`] at one moment.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BusStatsSnapshot {
    /// Frames handed to the OS (SocketCAN) or delivered to the hub (in-process).
    pub tx_frames: u64,
    /// `send` calls refused because the queue was full.
    pub tx_queue_full: u64,
    /// Frames dropped because the interface was down.
    pub tx_dropped_down: u64,
    /// Frames the OS refused (e.g. ENOBUFS when the controller cannot send).
    pub tx_errors: u64,
    /// Data frames received.
    pub rx_frames: u64,
    /// Error frames received.
    pub rx_error_frames: u64,
    /// Received events dropped because the user did not keep up.
    pub rx_dropped: u64,
    /// Remote (RTR) frames and other non-data frames ignored.
    pub rx_non_data: u64,
    /// Frames received without a kernel timestamp (stamped at read time).
    pub rx_no_kernel_ts: u64,
    /// Times the interface was declared down.
    pub interface_down: u64,
    /// Reopen attempts made while down.
    pub reopen_attempts: u64,
}

impl BusStats {
    pub(crate) fn inc(counter: &AtomicU64) {
        counter.fetch_add(1, Ordering::Relaxed);
    }

    pub fn snapshot(&self) -> BusStatsSnapshot {
        let g = |c: &AtomicU64| c.load(Ordering::Relaxed);
        BusStatsSnapshot {
            tx_frames: g(&self.tx_frames),
            tx_queue_full: g(&self.tx_queue_full),
            tx_dropped_down: g(&self.tx_dropped_down),
            tx_errors: g(&self.tx_errors),
            rx_frames: g(&self.rx_frames),
            rx_error_frames: g(&self.rx_error_frames),
            rx_dropped: g(&self.rx_dropped),
            rx_non_data: g(&self.rx_non_data),
            rx_no_kernel_ts: g(&self.rx_no_kernel_ts),
            interface_down: g(&self.interface_down),
            reopen_attempts: g(&self.reopen_attempts),
        }
    }
}
