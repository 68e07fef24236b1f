//! Offline replay of rosbag2 recordings through the node core, and its
//! outputs. The engine (feeding a recording through the core with simulated
//! time) produces one [`report::FrameRecord`] per camera frame, the CAN
//! frames the node would have sent and, for grid models, the distribution
//! over the candidate grid; the modules here turn those into files:
//!
//! - [`engine`]: the discrete-event engine (recording clock -> slot,
//!   inference loop, control core -> CAN frames), sans-IO;
//! - [`series`]: recorded series (ground truth, speed, engagement) aligned to frames;
//! - [`run`]: a bag through the engine (the file adapter), with slicing and progress;
//! - [`outputs`]: a replay into its output folder (reports, can_tx.log, plots);
//! - [`report`]: `frames.csv`, `metrics.json` (deterministic), `timing.json`.
//! - [`plots`]: PNG plots (angles over time, grid heat map, latency histogram).
//! - [`mcap_out`]: an MCAP of the node's outputs that Foxglove Studio opens.

pub mod engine;
pub mod mcap_out;
pub mod outputs;
pub mod plots;
pub mod report;
pub mod run;
pub mod series;

pub use engine::{
    drops_by_reason, DropCount, EngineOptions, FrameStatus, ReplayEngine, ReplayFrame,
    ReplayOutput, Topics, TxFrame,
};
pub use report::{write_reports, FrameRecord, Metrics, Timing};
pub use run::{perception_from_params, replay_bag, PerceptionHalves, ReplayError, ReplaySlice};
