//! The control loop of the live node (and of the node bench): the node's
//! control core on the CAN bus, driven by [`drive`] until the stop future
//! completes, then, after `ControlInput::Shutdown`, by the same loop on the
//! same clock until the disengage is on the wire
//! ([`Endpoint::is_finished`]), or [`SHUTDOWN_LIMIT`] passed. What the
//! shutdown itself produces (the final transition, an intervention record
//! completed early) goes to the output thread like everything before it.

use crate::can::clock::Clock;
use crate::can::driver::{drive, DriveEnd, DriveIo, DriveReport};
use crate::can::{CanBus, Endpoint};
use crate::node::{ControlInput, NodeOutput};
use std::future::Future;
use std::time::Duration;
use tokio::sync::mpsc;

/// The longest the shutdown waits for the disengage to be on the wire:
/// ENABLE=0 on every command in use takes a few frame spacings (1 ms
/// each); this bound only matters on a bus that refuses every frame.
pub const SHUTDOWN_LIMIT: Duration = Duration::from_millis(100);

/// The two phases of one control loop.
#[derive(Clone, Copy, Debug)]
pub struct ControlLoopReport {
    /// Until the stop.
    pub run: DriveReport,
    /// From the shutdown until the disengage was on the wire.
    pub shutdown: DriveReport,
}

impl ControlLoopReport {
    /// Whether the disengage was on the wire before the shutdown ended.
    pub fn disengaged_cleanly(&self) -> bool {
        self.shutdown.end == DriveEnd::Finished
    }
}

/// Runs `core` on `bus` until `stop`, calls `on_stopping` (systemd's
/// `STOPPING=1`), shuts the core down and drives it until the disengage is
/// on the wire.
pub async fn control_loop<B, E, C, S>(
    bus: &mut B,
    core: &mut E,
    clock: &C,
    inputs: mpsc::Receiver<ControlInput>,
    outputs: mpsc::Sender<NodeOutput>,
    stop: S,
    on_stopping: impl FnOnce(),
) -> ControlLoopReport
where
    B: CanBus,
    E: Endpoint<Input = ControlInput, Output = NodeOutput>,
    C: Clock,
    S: Future<Output = ()>,
{
    let io = DriveIo {
        inputs: Some(inputs),
        outputs: Some(outputs.clone()),
    };
    let run = drive(bus, core, clock, io, stop).await;
    on_stopping();
    // ENABLE=0 on every command before anything else stops.
    core.handle_input(ControlInput::Shutdown, clock.now_ns());
    let io = DriveIo {
        inputs: None,
        outputs: Some(outputs),
    };
    let shutdown = drive(bus, core, clock, io, tokio::time::sleep(SHUTDOWN_LIMIT)).await;
    let report = ControlLoopReport { run, shutdown };
    if !report.disengaged_cleanly() {
        tracing::error!(
            ?shutdown,
            "shutdown: the disengage was not on the wire within {SHUTDOWN_LIMIT:?} \
             (the PACMod disables itself when the commands stop)"
        );
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::clock::MonotonicClock;
    use crate::can::inproc::InProcHub;
    use crate::config::Params;
    use crate::node::ControlCore;
    use crate::pacmod::{Codec, DbcVersion, Message};

    /// After the stop, the loop keeps going until STEERING_CMD with
    /// ENABLE=0 is on the wire, and no longer.
    #[tokio::test]
    async fn the_shutdown_ends_once_the_disengage_is_on_the_wire() {
        let clock = MonotonicClock;
        let hub = InProcHub::new(clock);
        let mut bus = hub.endpoint(64);
        let mut listener = hub.endpoint(64);
        let mut core = ControlCore::new(&Params::default().control_core(), None, clock.now_ns());
        let (_in_tx, in_rx) = mpsc::channel(4);
        let (out_tx, _out_rx) = mpsc::channel(64);
        let mut stopping = false;
        let r = control_loop(
            &mut bus,
            &mut core,
            &clock,
            in_rx,
            out_tx,
            tokio::time::sleep(Duration::from_millis(50)),
            || stopping = true,
        )
        .await;
        assert!(stopping);
        assert!(r.disengaged_cleanly(), "{r:?}");
        // one STEERING_CMD with ENABLE=0, not a period of re-sends
        assert_eq!(r.shutdown.frames_out, 1, "{r:?}");
        let codec = Codec::new(DbcVersion::V3_4);
        let mut last = None;
        while let Ok(Some(ev)) =
            tokio::time::timeout(Duration::from_millis(5), listener.recv()).await
        {
            if let crate::can::BusEvent::Frame(f) = ev {
                if let Ok(Message::SteeringCmd(c)) = codec.decode(&f.frame) {
                    last = Some(c);
                }
            }
        }
        assert!(last.is_some_and(|c| !c.flags.enable), "{last:?}");
    }
}
