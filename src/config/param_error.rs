//! The one error type for a bad parameter: it names the key (dotted path as
//! in the ROS 2 parameters file) and says what is allowed.

/// A parameter outside its allowed range or of the wrong form.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("parameter `{key}`: {reason}")]
pub struct ParamError {
    /// Dotted parameter name, e.g. `control.gate.max_angle_rad`.
    pub key: String,
    /// What is allowed, and what was found.
    pub reason: String,
}

impl ParamError {
    pub fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            reason: reason.into(),
        }
    }
}

impl From<crate::pacmod::params::InvalidParam> for ParamError {
    fn from(e: crate::pacmod::params::InvalidParam) -> Self {
        Self::new(
            format!("pacmod.{}", e.key),
            format!("must be {}, got {}", e.expected, e.got),
        )
    }
}

impl From<crate::speed::params::ParamError> for ParamError {
    fn from(e: crate::speed::params::ParamError) -> Self {
        let key = if e.key.starts_with("speed.") {
            e.key.to_string()
        } else {
            format!("speed.{}", e.key)
        };
        Self::new(key, format!("must be {}, got {}", e.expected, e.value))
    }
}
