//! CAN: the core's frame type, plus the adapters that move frames
//! (SocketCAN, an in-process bus for core tests, candump logs) and the
//! driver loop that runs a sans-IO endpoint on any bus.

pub mod bus;
pub mod candump;
pub mod clock;
pub mod driver;
pub mod endpoints;
pub mod error_frame;
pub mod frame;
pub mod inproc;
pub mod socketcan;
pub mod timer;
pub mod traffic;

pub use bus::{BusEvent, BusStatsSnapshot, CanBus, DownCause, SendError};
pub use clock::{Clock, MonotonicClock, TokioClock};
pub use error_frame::{CanBusError, ErrorFrame};
pub use frame::{CanFrame, TimedFrame};
pub use inproc::{InProcBus, InProcHub};
pub use socketcan::{SocketCanBus, SocketCanConfig, SocketCanError};
