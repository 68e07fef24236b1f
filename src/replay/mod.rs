//! Offline replay of rosbag2 recordings through the node core.
//!
//! - [`engine`]: the discrete-event engine (recording clock -> slot,
//!   inference loop, control core -> CAN frames), sans-IO;
//! - [`series`]: recorded series (ground truth, speed, engagement) aligned to frames;
//! - [`run`]: a bag through the engine (the file adapter), with slicing and progress.

pub mod engine;
pub mod run;
pub mod series;

pub use engine::{
    EngineOptions, FrameStatus, ReplayEngine, ReplayFrame, ReplayOutput, Topics, TxFrame,
};
pub use run::{replay_bag, ReplayError, ReplaySlice};
