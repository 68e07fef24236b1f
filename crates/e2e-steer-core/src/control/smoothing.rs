//! Optional output smoothing of the model's angle (off by default). The
//! paper found command jitter (whiteness) matters; these filters trade it
//! against lag. Time-aware: the filter constant is in seconds, so the result
//! does not depend on the inference rate.

use serde::{Deserialize, Serialize};

/// Which filter, if any.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(
    rename_all = "snake_case",
    tag = "kind",
    deny_unknown_fields,
    from = "SmoothingParamsFile"
)]
pub enum SmoothingParams {
    /// Pass the model's angle through unchanged.
    #[default]
    Off,
    /// First-order low-pass: `y += (1 - exp(-dt / time_constant_s)) * (x - y)`.
    Exponential { time_constant_s: f64 },
    /// Limit the rate of change of the model's angle to `max_rate_rad_s`.
    Rate { max_rate_rad_s: f64 },
}

/// What the parameters file holds. serde ignores `deny_unknown_fields` for
/// the unit variant of an internally tagged enum (`kind: off` with a typo'd
/// key beside it loaded silently, issue 17 config row); an empty struct
/// variant keeps the check.
#[derive(Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
enum SmoothingParamsFile {
    Off {},
    Exponential { time_constant_s: f64 },
    Rate { max_rate_rad_s: f64 },
}

impl From<SmoothingParamsFile> for SmoothingParams {
    fn from(f: SmoothingParamsFile) -> Self {
        match f {
            SmoothingParamsFile::Off {} => Self::Off,
            SmoothingParamsFile::Exponential { time_constant_s } => {
                Self::Exponential { time_constant_s }
            }
            SmoothingParamsFile::Rate { max_rate_rad_s } => Self::Rate { max_rate_rad_s },
        }
    }
}

impl SmoothingParams {
    pub fn validate(&self) -> Result<(), crate::param::ParamError> {
        match *self {
            Self::Off => Ok(()),
            Self::Exponential { time_constant_s } => {
                if time_constant_s.is_finite() && (0.0..=2.0).contains(&time_constant_s) {
                    Ok(())
                } else {
                    Err(crate::param::ParamError::new(
                        "time_constant_s",
                        format!("must be within [0, 2] s, got {time_constant_s}"),
                    ))
                }
            }
            Self::Rate { max_rate_rad_s } => {
                if max_rate_rad_s.is_finite() && max_rate_rad_s > 0.0 && max_rate_rad_s <= 20.0 {
                    Ok(())
                } else {
                    Err(crate::param::ParamError::new(
                        "max_rate_rad_s",
                        format!("must be within (0, 20] rad/s, got {max_rate_rad_s}"),
                    ))
                }
            }
        }
    }
}

/// The filter state.
#[derive(Clone, Copy, Debug)]
pub struct Smoother {
    params: SmoothingParams,
    last: Option<(f64, u64)>,
}

impl Smoother {
    pub fn new(params: SmoothingParams) -> Self {
        Self { params, last: None }
    }

    pub fn reset(&mut self) {
        self.last = None;
    }

    /// Filters one sample taken at `now_ns`.
    pub fn step(&mut self, x: f64, now_ns: u64) -> f64 {
        let y = match (self.params, self.last) {
            (SmoothingParams::Off, _) | (_, None) => x,
            (SmoothingParams::Exponential { time_constant_s }, Some((y, t))) => {
                let dt = dt_s(t, now_ns);
                if time_constant_s <= 0.0 {
                    x
                } else {
                    y + (1.0 - (-dt / time_constant_s).exp()) * (x - y)
                }
            }
            (SmoothingParams::Rate { max_rate_rad_s }, Some((y, t))) => {
                let step = max_rate_rad_s * dt_s(t, now_ns);
                y + (x - y).clamp(-step, step)
            }
        };
        self.last = Some((y, now_ns));
        y
    }
}

fn dt_s(from_ns: u64, to_ns: u64) -> f64 {
    to_ns.saturating_sub(from_ns) as f64 * 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn unknown_keys_beside_kind_off_are_refused() {
        let p = |t: &str| serde_yaml_ng::from_str::<SmoothingParams>(t);
        assert_eq!(p("kind: off").ok(), Some(SmoothingParams::Off));
        let e = p("kind: off\ntime_constant: 0.1").unwrap_err().to_string();
        assert!(e.contains("time_constant"), "{e}");
        assert!(p("kind: rate\nmax_rate_rad_s: 1.0\nx: 1").is_err());
        assert_eq!(
            p("kind: exponential\ntime_constant_s: 0.2").ok(),
            Some(SmoothingParams::Exponential {
                time_constant_s: 0.2
            })
        );
        // what `params defaults` prints loads again
        let out = serde_yaml_ng::to_string(&SmoothingParams::Off).unwrap();
        assert_eq!(p(&out).ok(), Some(SmoothingParams::Off));
    }

    #[test]
    fn off_passes_through() {
        let mut s = Smoother::new(SmoothingParams::Off);
        assert_eq!(s.step(0.3, 0), 0.3);
        assert_eq!(s.step(-1.0, MS), -1.0);
    }

    #[test]
    fn exponential_reaches_63_percent_after_one_time_constant() {
        let mut s = Smoother::new(SmoothingParams::Exponential {
            time_constant_s: 0.1,
        });
        s.step(0.0, 0);
        let y = s.step(1.0, 100 * MS);
        assert!((y - (1.0 - (-1.0f64).exp())).abs() < 1e-12, "{y}");
    }

    #[test]
    fn exponential_is_rate_independent() {
        let mut fast = Smoother::new(SmoothingParams::Exponential {
            time_constant_s: 0.2,
        });
        let mut slow = fast;
        fast.step(0.0, 0);
        slow.step(0.0, 0);
        let mut yf = 0.0;
        for i in 1..=30 {
            yf = fast.step(1.0, i * 1000 * MS / 30);
        }
        let mut ys = 0.0;
        for i in 1..=10 {
            ys = slow.step(1.0, i * 100 * MS);
        }
        assert!((yf - ys).abs() < 1e-9, "{yf} vs {ys}");
    }

    #[test]
    fn rate_limit_bounds_each_step() {
        let mut s = Smoother::new(SmoothingParams::Rate {
            max_rate_rad_s: 1.0,
        });
        s.step(0.0, 0);
        assert!((s.step(5.0, 100 * MS) - 0.1).abs() < 1e-12);
        assert!((s.step(-5.0, 200 * MS) - 0.0).abs() < 1e-12);
    }

    #[test]
    fn validation_names_the_key() {
        let e = SmoothingParams::Exponential {
            time_constant_s: -1.0,
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("time_constant_s"), "{e}");
    }
}
