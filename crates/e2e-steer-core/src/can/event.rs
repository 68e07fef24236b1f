//! What a CAN bus reports to the endpoint on it, and why a send was
//! refused: plain data, shared by every bus adapter (SocketCAN, the
//! in-process bus) and every endpoint (the node's control core, the
//! simulated PACMod, replay).

use super::error_frame::CanBusError;
use super::frame::TimedFrame;

/// What a bus reports to its user.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BusEvent {
    /// A data frame received from the bus.
    Frame(TimedFrame),
    /// An error condition: a decoded error frame, or a transmit failure.
    Error { t_ns: u64, error: CanBusError },
    /// The interface went away (down, deleted, I/O error). Queued frames are
    /// dropped (never sent late); the adapter reopens with backoff.
    InterfaceDown { t_ns: u64, cause: DownCause },
    /// The interface is back (reopened after `attempts` tries).
    InterfaceUp { t_ns: u64, attempts: u32 },
}

impl BusEvent {
    /// The event's time on the bus's clock.
    pub fn t_ns(&self) -> u64 {
        match *self {
            BusEvent::Frame(f) => f.t_ns,
            BusEvent::Error { t_ns, .. }
            | BusEvent::InterfaceDown { t_ns, .. }
            | BusEvent::InterfaceUp { t_ns, .. } => t_ns,
        }
    }
}

/// Why an interface was declared down.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DownCause {
    /// The OS reported an error on read or write (`errno`, e.g. ENETDOWN=100,
    /// ENODEV=19, ENXIO=6).
    Os { errno: i32 },
    /// The interface exists but is administratively down (IFF_UP clear).
    AdminDown,
    /// The in-process bus was told to take this endpoint down (tests).
    Injected,
}

/// Why `send` refused a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SendError {
    #[error("CAN send queue full (capacity {capacity}); frame {id:#x} dropped")]
    QueueFull { id: u32, capacity: usize },
    #[error("CAN interface down; frame {id:#x} dropped")]
    InterfaceDown { id: u32 },
    #[error("CAN bus closed; frame {id:#x} dropped")]
    Closed { id: u32 },
}
