//! The node's parameters (a ROS 2 parameters file) and their validation.

mod param_error;

pub use param_error::ParamError;
