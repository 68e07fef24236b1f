//! The one error type for a bad parameter: it names the key (dotted path as
//! in the ROS 2 parameters file) and says what is allowed.

/// A parameter outside its allowed range or of the wrong form.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("parameter `{key}`: {message}")]
pub struct ParamError {
    /// Dotted parameter name, e.g. `control.gate.max_angle_rad`.
    pub key: String,
    /// What is allowed, and what was found.
    pub message: String,
}

impl ParamError {
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            message: message.into(),
        }
    }
}
