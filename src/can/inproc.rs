//! An in-process CAN bus for core tests, replay and simulations: every
//! frame one endpoint sends is delivered to every other endpoint (like a
//! real bus; the sender does not hear itself, like a raw socket without
//! `CAN_RAW_RECV_OWN_MSGS`). Each endpoint has a bounded receive queue;
//! overflow is counted, never blocks the sender. Interface loss can be
//! injected per endpoint.
//!
//! Never the only test of the SocketCAN adapter: see `tests/socketcan_vm.rs`.

use super::bus::{BusStats, BusStatsSnapshot, CanBus};
use super::clock::Clock;
use super::frame::{CanFrame, TimedFrame};
use super::{BusEvent, DownCause, SendError};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use tokio::sync::mpsc;

type NowFn = Arc<dyn Fn() -> u64 + Send + Sync>;

struct Member {
    id: usize,
    tx: mpsc::Sender<BusEvent>,
    stats: Arc<BusStats>,
    down: Arc<AtomicBool>,
}

struct HubInner {
    now: NowFn,
    next_id: AtomicUsize,
    members: Mutex<Vec<Member>>,
}

/// The shared medium; clone it to hand out to tasks.
#[derive(Clone)]
pub struct InProcHub {
    inner: Arc<HubInner>,
}

impl InProcHub {
    /// A hub stamping frames with `clock`.
    pub fn new<C: Clock>(clock: C) -> Self {
        Self {
            inner: Arc::new(HubInner {
                now: Arc::new(move || clock.now_ns()),
                next_id: AtomicUsize::new(0),
                members: Mutex::new(Vec::new()),
            }),
        }
    }

    /// A new endpoint with a receive queue of `rx_capacity` events.
    pub fn endpoint(&self, rx_capacity: usize) -> InProcBus {
        let (tx, rx) = mpsc::channel(rx_capacity.max(1));
        let id = self.inner.next_id.fetch_add(1, Ordering::Relaxed);
        let stats = Arc::new(BusStats::default());
        let down = Arc::new(AtomicBool::new(false));
        if let Ok(mut m) = self.inner.members.lock() {
            m.push(Member {
                id,
                tx,
                stats: Arc::clone(&stats),
                down: Arc::clone(&down),
            });
        }
        InProcBus {
            id,
            hub: Arc::clone(&self.inner),
            rx,
            stats,
            down,
        }
    }
}

/// One endpoint of an [`InProcHub`].
pub struct InProcBus {
    id: usize,
    hub: Arc<HubInner>,
    rx: mpsc::Receiver<BusEvent>,
    stats: Arc<BusStats>,
    down: Arc<AtomicBool>,
}

impl InProcBus {
    /// Takes this endpoint's interface down (`true`) or brings it back up
    /// (`false`); the endpoint receives `InterfaceDown` / `InterfaceUp`.
    pub fn inject_down(&self, down: bool) {
        let was = self.down.swap(down, Ordering::SeqCst);
        if was == down {
            return;
        }
        let t_ns = (self.hub.now)();
        let ev = if down {
            BusStats::inc(&self.stats.interface_down);
            BusEvent::InterfaceDown {
                t_ns,
                cause: DownCause::Injected,
            }
        } else {
            BusEvent::InterfaceUp { t_ns, attempts: 1 }
        };
        if let Ok(m) = self.hub.members.lock() {
            if let Some(me) = m.iter().find(|m| m.id == self.id) {
                if me.tx.try_send(ev).is_err() {
                    BusStats::inc(&me.stats.rx_dropped);
                }
            }
        }
    }
}

impl CanBus for InProcBus {
    fn send(&self, frame: CanFrame) -> Result<(), SendError> {
        if self.down.load(Ordering::SeqCst) {
            BusStats::inc(&self.stats.tx_dropped_down);
            return Err(SendError::InterfaceDown { id: frame.id });
        }
        let t_ns = (self.hub.now)();
        let ev = BusEvent::Frame(TimedFrame { t_ns, frame });
        let members = self
            .hub
            .members
            .lock()
            .map_err(|_| SendError::Closed { id: frame.id })?;
        for m in members.iter().filter(|m| m.id != self.id) {
            if m.down.load(Ordering::SeqCst) {
                continue;
            }
            match m.tx.try_send(ev) {
                Ok(()) => BusStats::inc(&m.stats.rx_frames),
                Err(_) => BusStats::inc(&m.stats.rx_dropped),
            }
        }
        BusStats::inc(&self.stats.tx_frames);
        Ok(())
    }

    async fn recv(&mut self) -> Option<BusEvent> {
        self.rx.recv().await
    }

    fn stats(&self) -> BusStatsSnapshot {
        self.stats.snapshot()
    }
}

impl Drop for InProcBus {
    fn drop(&mut self) {
        if let Ok(mut m) = self.hub.members.lock() {
            m.retain(|m| m.id != self.id);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::clock::MonotonicClock;

    #[tokio::test]
    async fn frames_reach_others_not_sender() {
        let hub = InProcHub::new(MonotonicClock);
        let mut a = hub.endpoint(8);
        let mut b = hub.endpoint(8);
        let mut c = hub.endpoint(8);
        let f = CanFrame::new(0x12C, [1, 2, 3, 4, 5, 6, 7, 8]);
        a.send(f).unwrap();
        for bus in [&mut b, &mut c] {
            match bus.recv().await {
                Some(BusEvent::Frame(tf)) => {
                    assert_eq!(tf.frame, f);
                    assert!(tf.t_ns > 0);
                }
                other => panic!("unexpected {other:?}"),
            }
        }
        assert!(
            tokio::time::timeout(std::time::Duration::from_millis(10), a.recv())
                .await
                .is_err()
        );
        assert_eq!(a.stats().tx_frames, 1);
        assert_eq!(b.stats().rx_frames, 1);
    }

    #[tokio::test]
    async fn overflow_is_counted_and_down_drops_sends() {
        let hub = InProcHub::new(MonotonicClock);
        let a = hub.endpoint(4);
        let mut b = hub.endpoint(2);
        for i in 0..5u8 {
            a.send(CanFrame::new(0x10, [i; 8])).unwrap();
        }
        assert_eq!(b.stats().rx_frames, 2);
        assert_eq!(b.stats().rx_dropped, 3);
        b.recv().await.unwrap();
        b.recv().await.unwrap();

        a.inject_down(true);
        assert_eq!(
            a.send(CanFrame::new(0x10, [0; 8])),
            Err(SendError::InterfaceDown { id: 0x10 })
        );
        assert_eq!(a.stats().tx_dropped_down, 1);
        a.inject_down(false);
        a.send(CanFrame::new(0x10, [9; 8])).unwrap();
        match b.recv().await {
            Some(BusEvent::Frame(tf)) => assert_eq!(tf.frame.data, [9; 8]),
            other => panic!("unexpected {other:?}"),
        }
    }

    #[tokio::test]
    async fn injected_down_up_events() {
        let hub = InProcHub::new(MonotonicClock);
        let mut a = hub.endpoint(4);
        a.inject_down(true);
        a.inject_down(true); // no duplicate event
        a.inject_down(false);
        assert!(matches!(
            a.recv().await,
            Some(BusEvent::InterfaceDown {
                cause: DownCause::Injected,
                ..
            })
        ));
        assert!(matches!(a.recv().await, Some(BusEvent::InterfaceUp { .. })));
        assert_eq!(a.stats().interface_down, 1);
    }
}
