//! A bus wrapper that copies every frame sent and received to a bounded
//! channel (for publishing the raw CAN traffic as `can_msgs/Frame`, so a
//! recording holds everything replay needs). A full channel drops the copy,
//! never the frame.

use crate::can::clock::monotonic_ns;
use crate::can::{BusEvent, BusStatsSnapshot, CanBus, CanFrame, SendError, TimedFrame};
use std::sync::mpsc::SyncSender;

/// Direction of a tapped frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TapDir {
    Rx,
    Tx,
}

pub struct TapBus<B> {
    inner: B,
    tap: Option<SyncSender<(TapDir, TimedFrame)>>,
}

impl<B: CanBus> TapBus<B> {
    pub fn new(inner: B, tap: Option<SyncSender<(TapDir, TimedFrame)>>) -> Self {
        Self { inner, tap }
    }
}

impl<B: CanBus> CanBus for TapBus<B> {
    fn send(&self, frame: CanFrame) -> Result<(), SendError> {
        let r = self.inner.send(frame);
        if let (Ok(()), Some(tap)) = (&r, &self.tap) {
            let _ = tap.try_send((
                TapDir::Tx,
                TimedFrame {
                    t_ns: monotonic_ns(),
                    frame,
                },
            ));
        }
        r
    }

    async fn recv(&mut self) -> Option<BusEvent> {
        let ev = self.inner.recv().await;
        if let (Some(BusEvent::Frame(tf)), Some(tap)) = (&ev, &self.tap) {
            let _ = tap.try_send((TapDir::Rx, *tf));
        }
        ev
    }

    fn stats(&self) -> BusStatsSnapshot {
        self.inner.stats()
    }
}
