//! The node's parameters file (ROS 2 params format) and parameter errors.

mod param_error;
mod params;

pub use param_error::ParamError;
pub use params::{ConfigError, Params};

/// The same error under the name the perception modules use.
pub type InvalidParam = ParamError;
