//! The safety gate: the last check between the model and the scheduler.
//! Rejects non-finite angles (counted), clamps to a maximum steering-wheel
//! angle and limits the rate of change of the setpoint. The PACMod scheduler
//! slews and clamps again at 30 Hz; this gate bounds what the model may ask.

use serde::{Deserialize, Serialize};

/// `control.gate` parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GateParams {
    /// Largest steering-wheel angle the model may command, either side.
    pub max_angle_rad: f64,
    /// Largest rate of change of the setpoint.
    pub max_rate_rad_s: f64,
}

impl Default for GateParams {
    fn default() -> Self {
        // 4.5 rad is the edge of the models' own output grid (about 258 deg);
        // 5.5 rad/s is the top of the SSC speed map the reference car used.
        Self {
            max_angle_rad: 4.5,
            max_rate_rad_s: 5.5,
        }
    }
}

impl GateParams {
    pub fn validate(&self) -> Result<(), crate::param::ParamError> {
        if !(self.max_angle_rad.is_finite()
            && self.max_angle_rad > 0.0
            && self.max_angle_rad <= 11.0)
        {
            return Err(crate::param::ParamError::new(
                "max_angle_rad",
                format!(
                    "must be within (0, 11] rad (the car's wheel limit), got {}",
                    self.max_angle_rad
                ),
            ));
        }
        if !(self.max_rate_rad_s.is_finite()
            && self.max_rate_rad_s > 0.0
            && self.max_rate_rad_s <= 10.0)
        {
            return Err(crate::param::ParamError::new(
                "max_rate_rad_s",
                format!("must be within (0, 10] rad/s, got {}", self.max_rate_rad_s),
            ));
        }
        Ok(())
    }
}

/// What the gate did with one angle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GateOutcome {
    /// Use `setpoint_rad`; `limited` says whether clamp or rate limit changed it.
    Accepted { setpoint_rad: f64, limited: bool },
    /// Do not latch anything new: the previous setpoint ages out on its own.
    Rejected { reason: RejectReason },
}

/// Why an angle was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RejectReason {
    NonFinite,
}

/// Gate state: the last accepted setpoint and counters.
#[derive(Clone, Copy, Debug)]
pub struct SafetyGate {
    params: GateParams,
    last: Option<(f64, u64)>,
    clamped: u64,
    rate_limited: u64,
    rejected_non_finite: u64,
    #[cfg(feature = "fault-injection")]
    pub(crate) no_clamp: bool,
}

impl SafetyGate {
    pub fn new(params: GateParams) -> Self {
        Self {
            params,
            last: None,
            clamped: 0,
            rate_limited: 0,
            rejected_non_finite: 0,
            #[cfg(feature = "fault-injection")]
            no_clamp: false,
        }
    }

    /// Restart rate limiting from the measured angle.
    pub fn reset(&mut self, measured_rad: f64, now_ns: u64) {
        self.last = measured_rad.is_finite().then_some((measured_rad, now_ns));
    }

    pub fn reject_non_finite(&mut self) -> GateOutcome {
        self.rejected_non_finite += 1;
        GateOutcome::Rejected {
            reason: RejectReason::NonFinite,
        }
    }

    pub fn step(&mut self, angle_rad: f64, now_ns: u64) -> GateOutcome {
        if !angle_rad.is_finite() {
            return self.reject_non_finite();
        }
        let max = self.params.max_angle_rad;
        #[cfg(feature = "fault-injection")]
        let max = if self.no_clamp { f64::MAX } else { max };
        let mut out = angle_rad.clamp(-max, max);
        let mut limited = false;
        if out != angle_rad {
            self.clamped += 1;
            limited = true;
        }
        if let Some((prev, t)) = self.last {
            let dt_s = now_ns.saturating_sub(t) as f64 * 1e-9;
            let step = self.params.max_rate_rad_s * dt_s;
            let bounded = prev + (out - prev).clamp(-step, step);
            if bounded != out {
                self.rate_limited += 1;
                limited = true;
                out = bounded;
            }
        }
        self.last = Some((out, now_ns));
        GateOutcome::Accepted {
            setpoint_rad: out,
            limited,
        }
    }

    pub fn clamped(&self) -> u64 {
        self.clamped
    }
    pub fn rate_limited(&self) -> u64 {
        self.rate_limited
    }
    pub fn rejected_non_finite(&self) -> u64 {
        self.rejected_non_finite
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const MS: u64 = 1_000_000;

    fn accepted(o: GateOutcome) -> f64 {
        match o {
            GateOutcome::Accepted { setpoint_rad, .. } => setpoint_rad,
            GateOutcome::Rejected { .. } => panic!("rejected"),
        }
    }

    #[test]
    fn clamps_and_counts() {
        let mut g = SafetyGate::new(GateParams {
            max_angle_rad: 1.0,
            max_rate_rad_s: 100.0,
        });
        assert_eq!(accepted(g.step(3.0, 0)), 1.0);
        assert_eq!(g.clamped(), 1);
    }

    #[test]
    fn rate_limits_from_reset_point() {
        let mut g = SafetyGate::new(GateParams {
            max_angle_rad: 4.0,
            max_rate_rad_s: 2.0,
        });
        g.reset(0.5, 0);
        let y = accepted(g.step(-3.0, 100 * MS));
        assert!((y - 0.3).abs() < 1e-12, "{y}");
        assert_eq!(g.rate_limited(), 1);
    }

    #[test]
    fn validate_takes_the_bounds_and_names_the_key() {
        let ok = |a: f64, r: f64| {
            GateParams {
                max_angle_rad: a,
                max_rate_rad_s: r,
            }
            .validate()
            .map_err(|e| e.to_string())
        };
        assert_eq!(ok(11.0, 10.0), Ok(()));
        assert_eq!(ok(1e-3, 1e-3), Ok(()));
        assert!(GateParams::default().validate().is_ok());
        for a in [0.0, -1.0, 11.001, f64::NAN, f64::INFINITY] {
            let e = ok(a, 5.0).expect_err("angle out of range");
            assert!(e.contains("max_angle_rad"), "{a}: {e}");
        }
        for r in [0.0, -1.0, 10.001, f64::NAN, f64::INFINITY] {
            let e = ok(4.5, r).expect_err("rate out of range");
            assert!(e.contains("max_rate_rad_s"), "{r}: {e}");
        }
    }

    /// An angle within both limits passes unchanged and counts nothing;
    /// each limit counts only when it changed the angle.
    #[test]
    fn counts_only_what_it_changed() {
        let mut g = SafetyGate::new(GateParams {
            max_angle_rad: 1.0,
            max_rate_rad_s: 1.0,
        });
        assert_eq!(
            g.step(0.5, 0),
            GateOutcome::Accepted {
                setpoint_rad: 0.5,
                limited: false
            }
        );
        // 0.1 s later: 0.1 rad of room, 0.05 asked
        assert_eq!(
            g.step(0.55, 100 * MS),
            GateOutcome::Accepted {
                setpoint_rad: 0.55,
                limited: false
            }
        );
        assert_eq!((g.clamped(), g.rate_limited()), (0, 0));
        // clamped to 1.0, then rate-limited to 0.65
        let y = accepted(g.step(5.0, 200 * MS));
        assert!((y - 0.65).abs() < 1e-12, "{y}");
        assert_eq!((g.clamped(), g.rate_limited()), (1, 1));
        // within the rate again: not limited
        let y = accepted(g.step(0.7, 300 * MS));
        assert!((y - 0.7).abs() < 1e-12, "{y}");
        assert_eq!((g.clamped(), g.rate_limited()), (1, 1));
        assert_eq!(g.rejected_non_finite(), 0);
        assert_eq!(
            g.step(f64::NAN, 400 * MS),
            GateOutcome::Rejected {
                reason: RejectReason::NonFinite
            }
        );
        assert_eq!(g.rejected_non_finite(), 1);
        // a non-finite measured angle restarts without rate limiting
        g.reset(f64::NAN, 500 * MS);
        assert_eq!(accepted(g.step(-1.0, 500 * MS)), -1.0);
        assert_eq!(g.rate_limited(), 1);
    }

    proptest! {
        #[test]
        fn never_exceeds_clamp_or_rate(
            steps in proptest::collection::vec((-20.0f64..20.0, 1u64..200), 1..100)
        ) {
            let p = GateParams { max_angle_rad: 2.0, max_rate_rad_s: 3.0 };
            let mut g = SafetyGate::new(p);
            let mut t = 0u64;
            let mut prev: Option<f64> = None;
            for (a, dt_ms) in steps {
                t += dt_ms * MS;
                let y = accepted(g.step(a, t));
                prop_assert!(y.abs() <= p.max_angle_rad + 1e-12);
                if let Some(pv) = prev {
                    prop_assert!((y - pv).abs() <= p.max_rate_rad_s * dt_ms as f64 * 1e-3 + 1e-9);
                }
                prev = Some(y);
            }
        }
    }
}
