//! `--sim-pacmod`: the simulated PACMod on an in-process bus, driven by the
//! same [`drive`] loop as the node, on a tokio task. The live node and the
//! node bench start it through here.

use crate::can::clock::{Clock, MonotonicClock};
use crate::can::driver::{drive, DriveIo, DriveReport};
use crate::can::{InProcBus, InProcHub};
use crate::pacmod::endpoints::SimInput;
use crate::pacmod::{PacmodSim, SimParams};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

/// The node's end of the bus, the simulator's inputs (driver torque,
/// faults) and its task (which gives the simulator back when `stop`
/// completes).
pub struct SimPacmod {
    pub node_bus: InProcBus,
    pub inputs: mpsc::Sender<SimInput>,
    pub task: JoinHandle<(DriveReport, PacmodSim)>,
}

/// Starts the simulator on `rt` with its default parameters, until `stop`.
pub fn spawn(
    rt: &tokio::runtime::Runtime,
    clock: MonotonicClock,
    stop: impl std::future::Future<Output = ()> + Send + 'static,
) -> SimPacmod {
    let hub = InProcHub::new(clock);
    let node_bus = hub.endpoint(1024);
    let mut sim_bus = hub.endpoint(1024);
    let mut sim = PacmodSim::new(SimParams::default(), clock.now_ns());
    let (inputs, rx) = mpsc::channel::<SimInput>(16);
    let task = rt.spawn(async move {
        let io = DriveIo {
            inputs: Some(rx),
            outputs: None,
        };
        let report = drive(&mut sim_bus, &mut sim, &clock, io, stop).await;
        (report, sim)
    });
    SimPacmod {
        node_bus,
        inputs,
        task,
    }
}
