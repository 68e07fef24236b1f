//! The node's parameters file (ROS 2 params format) and parameter errors.

mod params;

pub use params::{ConfigError, Params};

/// A parameter with a bad value: which key (dotted path) and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("parameter `{key}`: {reason}")]
pub struct InvalidParam {
    pub key: String,
    pub reason: String,
}

impl InvalidParam {
    pub fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            reason: reason.into(),
        }
    }
}
