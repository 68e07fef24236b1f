//! CAN adapters: the SocketCAN bus, an in-process bus for core tests,
//! candump logs, clocks, and the driver loop that runs a sans-IO
//! [`Endpoint`] on any bus. The frame and event types they move are the
//! core's (`e2e_steer_core::can`), re-exported here.

pub mod bus;
pub mod candump;
pub mod clock;
pub mod driver;
pub mod inproc;
pub mod socketcan;
pub mod timer;

pub use bus::{BusStatsSnapshot, CanBus};
pub use clock::{Clock, MonotonicClock, TokioClock};
pub use e2e_steer_core::can::{
    endpoint, error_frame, event, frame, BusEvent, CanBusError, CanFrame, DownCause, Endpoint,
    ErrorFrame, SendError, TimedFrame,
};
pub use inproc::{InProcBus, InProcHub};
pub use socketcan::{SocketCanBus, SocketCanConfig, SocketCanError};
