//! A bus wrapper that copies every frame sent and received to a bounded
//! channel (for publishing the raw CAN traffic as `can_msgs/Frame`, so a
//! recording holds everything replay needs). A full channel drops the copy,
//! never the frame.

use crate::can::clock::monotonic_ns;
use crate::can::{BusEvent, BusStatsSnapshot, CanBus, CanFrame, SendError, TimedFrame};
use crate::msgs::{CanFrameMsg, Header, Time};
use crate::ros::{wall_clock_ns, RosPublisher};
use std::sync::mpsc::{Receiver, SyncSender};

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

/// Capacity of the tap's channel.
pub const TAP_CAPACITY: usize = 1024;

fn to_msg(dir: TapDir, tf: &TimedFrame) -> CanFrameMsg {
    let wall = wall_clock_ns().saturating_sub(monotonic_ns().saturating_sub(tf.t_ns));
    CanFrameMsg {
        header: Header {
            stamp: Time::from_ns(wall),
            frame_id: match dir {
                TapDir::Tx => "tx".into(),
                TapDir::Rx => "rx".into(),
            },
        },
        id: tf.frame.id,
        is_rtr: false,
        is_extended: tf.frame.extended,
        is_error: false,
        dlc: tf.frame.len,
        data: tf.frame.data,
    }
}

/// The `e2e-can-tap` thread: publishes every tapped frame until the tap's
/// senders are gone.
pub fn run_publisher(
    rx: Receiver<(TapDir, TimedFrame)>,
    rx_pub: RosPublisher<CanFrameMsg>,
    tx_pub: RosPublisher<CanFrameMsg>,
) {
    while let Ok((dir, tf)) = rx.recv() {
        let msg = to_msg(dir, &tf);
        let _ = match dir {
            TapDir::Rx => rx_pub.publish(msg),
            TapDir::Tx => tx_pub.publish(msg),
        };
    }
}
