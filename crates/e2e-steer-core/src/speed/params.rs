//! The `speed:` section of the node's parameters file.
//!
//! ```yaml
//! speed:
//!   enabled: true
//!   trajectory_file: /data/expert.csv
//!   min_points: 10
//!   lookup: { lookahead_m: 30.0, max_match_distance_m: 10.0 }
//!   target: { scale: 0.8, min_speed_m_s: 0.0, max_speed_m_s: 11.1,
//!             accel_max_m_s2: 1.0, decel_max_m_s2: 1.5, jerk_max_m_s3: 1.0 }
//!   off_route: { hold_s: 2.0, ramp_decel_m_s2: 1.0, pose_timeout_s: 0.5,
//!                standstill_m_s: 0.2, stop_timeout_s: 10.0 }
//!   speed_report_timeout_s: 0.2
//!   controller: { kp_1_s: 0.6, ki_1_s2: 0.1, ... }   # see ControllerParams
//! ```
//! Every key is optional (defaults shown); unknown keys are an error.

use serde::{Deserialize, Serialize};

use crate::bounded_const;
use crate::param::{check, NonNegative, ParamError, Positive};

use super::controller::ControllerParams;
use super::lookup::DEFAULT_LOOKAHEAD_M;
use super::offroute::OffRouteLimits;
use super::target::TargetLimits;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpeedParams {
    /// Whether the node controls speed at all (accelerator and brake).
    pub enabled: bool,
    /// The expert trajectory CSV (see [`super::trajectory`]).
    pub trajectory_file: Option<String>,
    /// Fewest points the trajectory must have.
    pub min_points: usize,
    pub lookup: LookupParams,
    pub target: TargetParams,
    pub off_route: OffRouteParams,
    /// A VEHICLE_SPEED_RPT older than this stops speed control (s).
    pub speed_report_timeout_s: Positive,
    pub controller: ControllerParams,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LookupParams {
    /// Heading look-ahead `L` of the 4-D embedding (m).
    pub lookahead_m: NonNegative,
    /// A match farther than this in the 4-D embedding is rejected (m).
    pub max_match_distance_m: Positive,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TargetParams {
    pub scale: f64,
    pub min_speed_m_s: NonNegative,
    pub max_speed_m_s: f64,
    pub accel_max_m_s2: Positive,
    pub decel_max_m_s2: Positive,
    pub jerk_max_m_s3: Positive,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OffRouteParams {
    /// How long the last target is held after the route is lost (s).
    pub hold_s: NonNegative,
    /// Deceleration of the ramp to a stop (m/s^2).
    pub ramp_decel_m_s2: Positive,
    /// No pose for this long counts as off the route (s).
    pub pose_timeout_s: Positive,
    /// The car counts as stopped below this speed (m/s).
    pub standstill_m_s: NonNegative,
    /// Disengage anyway this long after the ramp reached zero (s).
    pub stop_timeout_s: NonNegative,
}

impl Default for SpeedParams {
    fn default() -> Self {
        Self {
            enabled: false,
            trajectory_file: None,
            min_points: super::trajectory::MIN_POINTS,
            lookup: LookupParams::default(),
            target: TargetParams::default(),
            off_route: OffRouteParams::default(),
            speed_report_timeout_s: bounded_const!(Positive, 0.2),
            controller: ControllerParams::default(),
        }
    }
}

impl Default for LookupParams {
    fn default() -> Self {
        Self {
            lookahead_m: bounded_const!(NonNegative, DEFAULT_LOOKAHEAD_M),
            max_match_distance_m: bounded_const!(Positive, 10.0),
        }
    }
}

impl Default for TargetParams {
    fn default() -> Self {
        Self {
            scale: 0.8,
            min_speed_m_s: bounded_const!(NonNegative, 0.0),
            max_speed_m_s: 40.0 / 3.6,
            accel_max_m_s2: bounded_const!(Positive, 1.0),
            decel_max_m_s2: bounded_const!(Positive, 1.5),
            jerk_max_m_s3: bounded_const!(Positive, 1.0),
        }
    }
}

impl Default for OffRouteParams {
    fn default() -> Self {
        Self {
            hold_s: bounded_const!(NonNegative, 2.0),
            ramp_decel_m_s2: bounded_const!(Positive, 1.0),
            pose_timeout_s: bounded_const!(Positive, 0.5),
            standstill_m_s: bounded_const!(NonNegative, 0.2),
            stop_timeout_s: bounded_const!(NonNegative, 10.0),
        }
    }
}

fn s_to_ns(s: f64) -> u64 {
    (s * 1e9).round().clamp(0.0, 1e18) as u64
}

impl SpeedParams {
    /// Checks what the types of the fields do not (signs and pedal ratios
    /// are checked as the file is read); keys are relative to `speed`.
    pub fn validate(&self) -> Result<(), ParamError> {
        let t = &self.target;
        check(
            t.scale.is_finite() && t.scale > 0.0 && t.scale <= 1.5,
            "target.scale",
            "in (0, 1.5]",
            t.scale,
        )?;
        let (lo, hi) = (t.min_speed_m_s.get(), t.max_speed_m_s);
        // its own bound first, so that a bad minimum is named as such
        check(lo <= 40.0, "target.min_speed_m_s", "<= 40", lo)?;
        check(
            hi.is_finite() && hi >= lo && hi <= 40.0,
            "target.max_speed_m_s",
            "finite, >= min_speed_m_s and <= 40",
            hi,
        )?;
        let c = &self.controller;
        check(
            c.standstill_brake_ratio <= c.brake_max_ratio,
            "controller.standstill_brake_ratio",
            "<= brake_max_ratio",
            c.standstill_brake_ratio,
        )?;
        Ok(())
    }

    pub fn target_limits(&self) -> TargetLimits {
        let t = &self.target;
        TargetLimits {
            scale: t.scale,
            min_speed_m_s: t.min_speed_m_s.get(),
            max_speed_m_s: t.max_speed_m_s,
            accel_max_m_s2: t.accel_max_m_s2.get(),
            decel_max_m_s2: t.decel_max_m_s2.get(),
            jerk_max_m_s3: t.jerk_max_m_s3.get(),
        }
    }

    pub fn off_route_limits(&self) -> OffRouteLimits {
        let o = &self.off_route;
        OffRouteLimits {
            hold_ns: s_to_ns(o.hold_s.get()),
            ramp_decel_m_s2: o.ramp_decel_m_s2.get(),
            pose_timeout_ns: s_to_ns(o.pose_timeout_s.get()),
            standstill_m_s: o.standstill_m_s.get(),
            stop_timeout_ns: s_to_ns(o.stop_timeout_s.get()),
        }
    }

    pub fn speed_report_timeout_ns(&self) -> u64 {
        s_to_ns(self.speed_report_timeout_s.get())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_yaml_section_parses() {
        SpeedParams::default().validate().unwrap();
        let yaml = "enabled: true\ntrajectory_file: /data/expert.csv\ntarget:\n  scale: 0.7\n\
                    controller:\n  kp_1_s: 0.9\n";
        let p: SpeedParams = serde_yaml_ng::from_str(yaml).unwrap();
        assert_eq!(p.target.scale, 0.7);
        assert_eq!(
            p.target.max_speed_m_s,
            TargetParams::default().max_speed_m_s
        );
        assert_eq!(p.controller.kp_1_s.get(), 0.9);
        assert_eq!(p.trajectory_file.as_deref(), Some("/data/expert.csv"));
        p.validate().unwrap();
        let bad: Result<SpeedParams, _> = serde_yaml_ng::from_str("target:\n  scael: 0.7\n");
        assert!(bad.unwrap_err().to_string().contains("scael"));
    }

    #[test]
    fn validate_names_the_bad_key() {
        let mut p = SpeedParams::default();
        p.controller.standstill_brake_ratio = crate::param::Ratio::new(0.9).unwrap();
        let e = p.validate().unwrap_err();
        assert_eq!(e.key, "controller.standstill_brake_ratio");
        let mut p = SpeedParams::default();
        p.target.max_speed_m_s = f64::NAN;
        assert_eq!(p.validate().unwrap_err().key, "target.max_speed_m_s");
        let mut p = SpeedParams::default();
        p.target.scale = 0.0;
        let msg = p.validate().unwrap_err().to_string();
        assert!(
            msg.contains("target.scale") && msg.contains("(0, 1.5]"),
            "{msg}"
        );
    }

    #[test]
    fn signs_and_ratios_are_checked_as_the_section_is_read() {
        for (yaml, what) in [
            (
                "lookup:\n  max_match_distance_m: 0\n",
                "finite and > 0, got 0",
            ),
            (
                "controller:\n  brake_max_ratio: 1.5\n",
                "a ratio in [0, 1], got 1.5",
            ),
            ("off_route:\n  hold_s: -1\n", "finite and >= 0, got -1"),
            ("speed_report_timeout_s: .nan\n", "finite and > 0, got NaN"),
        ] {
            let e = serde_yaml_ng::from_str::<SpeedParams>(yaml)
                .unwrap_err()
                .to_string();
            assert!(e.contains(what), "{yaml:?}: {e}");
        }
    }
}
