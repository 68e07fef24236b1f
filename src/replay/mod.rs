//! Offline replay of rosbag2 recordings through the node core, and its
//! outputs. The engine (feeding a recording through the core with simulated
//! time) produces one [`report::FrameRecord`] per camera frame, the CAN
//! frames the node would have sent and, for grid models, the distribution
//! over the candidate grid; the modules here turn those into files:
//!
//! - [`report`]: `frames.csv`, `metrics.json` (deterministic), `timing.json`.
//! - [`plots`]: PNG plots (angles over time, grid heat map, latency histogram).
//! - [`mcap_out`]: an MCAP of the node's outputs that Foxglove Studio opens.

pub mod mcap_out;
pub mod plots;
pub mod report;

pub use report::{write_reports, FrameRecord, Metrics, Timing};
