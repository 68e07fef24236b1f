//! CAN: the core's frame type, plus the adapters that move frames
//! (SocketCAN, an in-process bus for core tests, candump logs).

pub mod frame;

pub use frame::{CanFrame, TimedFrame};
