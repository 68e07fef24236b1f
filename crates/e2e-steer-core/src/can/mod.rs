//! The core's CAN types: the classic CAN frame every adapter converts to
//! and from, what a bus reports ([`BusEvent`], decoded error frames), why a
//! send was refused, and the sans-IO [`Endpoint`] trait that every driver
//! loop runs. No I/O here: the buses and the loops are adapters in the
//! `e2e-steer` crate.

pub mod endpoint;
pub mod error_frame;
pub mod event;
pub mod frame;

pub use endpoint::Endpoint;
pub use error_frame::{CanBusError, ErrorFrame};
pub use event::{BusEvent, DownCause, SendError};
pub use frame::{CanFrame, TimedFrame};
