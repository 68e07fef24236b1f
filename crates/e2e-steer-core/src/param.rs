//! The one error type for a bad parameter, and the bounded number types
//! that reject a bad value while the parameters file is read.
//!
//! A leaf module (it uses nothing else of the crate), so every section can
//! report its errors with it. Each section names keys relative to itself
//! (`max_angle_rad`); whoever holds the section puts its name in front
//! ([`ParamError::within`]), so `Params::validate` reports the dotted path
//! of the parameters file (`control.gate.max_angle_rad`).

use serde::{Deserialize, Serialize};
use std::fmt;

/// A parameter outside its allowed range or of the wrong form.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("parameter `{key}`: {reason}")]
pub struct ParamError {
    /// Dotted parameter name, relative to whoever reports it.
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

    /// `reason` = "must be {expected}, got {got}".
    pub fn expected(key: impl Into<String>, expected: &str, got: impl fmt::Display) -> Self {
        Self::new(key, format!("must be {expected}, got {got}"))
    }

    /// The same error, its key inside `section` (`gate` + `max_angle_rad`
    /// = `gate.max_angle_rad`).
    pub fn within(mut self, section: &str) -> Self {
        self.key = if self.key.is_empty() {
            section.to_owned()
        } else {
            format!("{section}.{}", self.key)
        };
        self
    }
}

/// `Err(ParamError::expected(..))` unless `ok`.
pub fn check(
    ok: bool,
    key: &str,
    expected: &str,
    got: impl fmt::Display,
) -> Result<(), ParamError> {
    if ok {
        Ok(())
    } else {
        Err(ParamError::expected(key, expected, got))
    }
}

/// Puts `section` in front of the key of an error from inside it.
pub trait Within<T> {
    fn within(self, section: &str) -> Result<T, ParamError>;
}

impl<T> Within<T> for Result<T, ParamError> {
    fn within(self, section: &str) -> Result<T, ParamError> {
        self.map_err(|e| e.within(section))
    }
}

macro_rules! bounded {
    ($(#[$doc:meta])* $name:ident, $expected:literal, |$v:ident| $ok:expr) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, PartialOrd, Serialize, Deserialize)]
        #[serde(try_from = "f64", into = "f64")]
        pub struct $name(f64);

        impl $name {
            /// What the type admits, as error messages say it.
            pub const EXPECTED: &'static str = $expected;

            /// `None` unless `v` is in the type's range.
            pub fn new($v: f64) -> Option<Self> {
                ($ok).then_some(Self($v))
            }

            pub const fn get(self) -> f64 {
                self.0
            }
        }

        impl TryFrom<f64> for $name {
            type Error = String;
            fn try_from(v: f64) -> Result<Self, String> {
                Self::new(v).ok_or_else(|| format!("must be {}, got {v}", Self::EXPECTED))
            }
        }

        impl From<$name> for f64 {
            fn from(v: $name) -> f64 {
                v.0
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                self.0.fmt(f)
            }
        }
    };
}

bounded!(
    /// A finite number greater than 0.
    Positive,
    "finite and > 0",
    |v| v.is_finite() && v > 0.0
);
bounded!(
    /// A finite number at least 0.
    NonNegative,
    "finite and >= 0",
    |v| v.is_finite() && v >= 0.0
);
bounded!(
    /// A pedal ratio: a number in [0, 1].
    Ratio,
    "a ratio in [0, 1]",
    |v| (0.0..=1.0).contains(&v)
);

/// A bounded constant, checked when the crate is compiled:
/// `bounded_const!(Positive, 0.6)`. For defaults.
#[macro_export]
macro_rules! bounded_const {
    ($name:ident, $v:expr) => {
        const { $crate::param::$name::of($v) }
    };
}

impl Positive {
    /// For [`bounded_const!`]: out of range it fails the build there.
    pub const fn of(v: f64) -> Self {
        assert!(v.is_finite() && v > 0.0, "not a Positive");
        Self(v)
    }
}

impl NonNegative {
    /// For [`bounded_const!`]: out of range it fails the build there.
    pub const fn of(v: f64) -> Self {
        assert!(v.is_finite() && v >= 0.0, "not a NonNegative");
        Self(v)
    }
}

impl Ratio {
    /// For [`bounded_const!`]: out of range it fails the build there.
    pub const fn of(v: f64) -> Self {
        assert!(v >= 0.0 && v <= 1.0, "not a Ratio");
        Self(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_gain_their_sections_from_the_inside_out() {
        let e = ParamError::expected("max_angle_rad", "in (0, 11]", 12)
            .within("gate")
            .within("control");
        assert_eq!(e.key, "control.gate.max_angle_rad");
        assert_eq!(
            e.to_string(),
            "parameter `control.gate.max_angle_rad`: must be in (0, 11], got 12"
        );
        let r: Result<(), ParamError> = Err(ParamError::new("", "bad")).within("io");
        assert_eq!(r.unwrap_err().key, "io");
    }

    #[test]
    fn bounded_numbers_are_checked_when_read() {
        #[derive(Debug, Deserialize)]
        struct S {
            p: Positive,
            n: NonNegative,
            r: Ratio,
        }
        let s: S = serde_yaml_ng::from_str("p: 0.5\nn: 0\nr: 1\n").unwrap();
        assert_eq!((s.p.get(), s.n.get(), s.r.get()), (0.5, 0.0, 1.0));
        for (bad, what) in [
            ("p: 0\nn: 0\nr: 0\n", "finite and > 0, got 0"),
            ("p: 1\nn: -1\nr: 0\n", "finite and >= 0, got -1"),
            ("p: 1\nn: 0\nr: 1.5\n", "a ratio in [0, 1], got 1.5"),
            ("p: .nan\nn: 0\nr: 0\n", "finite and > 0, got NaN"),
        ] {
            let e = serde_yaml_ng::from_str::<S>(bad).unwrap_err().to_string();
            assert!(e.contains(what), "{bad:?}: {e}");
        }
        assert!(Ratio::new(f64::NAN).is_none());
        assert_eq!(
            serde_yaml_ng::to_string(&bounded_const!(Positive, 2.5))
                .unwrap()
                .trim(),
            "2.5"
        );
    }
}
