//! The sans-IO endpoint: what the driver loop of an adapter (the live
//! node's `drive`, replay's discrete-event loop, the HIL harness) calls.
//! The endpoint never sees a socket or a clock: it is fed received frames,
//! bus events, inputs and the time, and asked for the frames it wants sent
//! and for its outputs.

use super::event::{BusEvent, SendError};
use super::frame::{CanFrame, TimedFrame};

/// A sans-IO protocol endpoint on a CAN bus.
pub trait Endpoint {
    /// Commands from the application (setpoints, engage requests, fault
    /// injections ...).
    type Input: Send;
    /// What the endpoint reports (transitions, interventions ...).
    type Output: Send;

    /// A data frame arrived (its `t_ns` is the receive time; `now_ns` the
    /// time it is handled).
    fn handle_frame(&mut self, frame: &TimedFrame, now_ns: u64);
    /// A non-frame bus event (error frame, interface down/up).
    fn handle_bus_event(&mut self, _event: &BusEvent, _now_ns: u64) {}
    /// An application input.
    fn handle_input(&mut self, _input: Self::Input, _now_ns: u64) {}
    /// Called whenever time may have passed a deadline.
    fn handle_timeout(&mut self, now_ns: u64);
    /// The next frame due at `now_ns`, if any; called until `None`.
    fn poll_transmit(&mut self, now_ns: u64) -> Option<CanFrame>;
    /// The bus refused a frame `poll_transmit` gave.
    fn handle_send_error(&mut self, _error: SendError, _now_ns: u64) {}
    /// The next output, if any; called until `None`.
    fn poll_output(&mut self) -> Option<Self::Output> {
        None
    }
    /// When `handle_timeout` should next be called (`None`: no timer).
    fn next_deadline(&self) -> Option<u64>;
    /// The endpoint has nothing left to do (e.g. the node's disengage is on
    /// the wire after a shutdown): the driver loop returns.
    fn is_finished(&self) -> bool {
        false
    }
}
