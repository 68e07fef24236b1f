//! The node's parameters file (ROS 2 params format). Parameter errors are
//! [`crate::param::ParamError`] (re-exported here).

mod io;
mod params;

pub use crate::param::ParamError;
pub use io::{CameraType, DdsDiscovery, IoParams, MAX_CPU_DMA_LATENCY_US};
pub use params::{ConfigError, Params};
