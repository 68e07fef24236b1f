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
    pub speed_report_timeout_s: f64,
    pub controller: ControllerParams,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LookupParams {
    /// Heading look-ahead `L` of the 4-D embedding (m).
    pub lookahead_m: f64,
    /// A match farther than this in the 4-D embedding is rejected (m).
    pub max_match_distance_m: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TargetParams {
    pub scale: f64,
    pub min_speed_m_s: f64,
    pub max_speed_m_s: f64,
    pub accel_max_m_s2: f64,
    pub decel_max_m_s2: f64,
    pub jerk_max_m_s3: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OffRouteParams {
    /// How long the last target is held after the route is lost (s).
    pub hold_s: f64,
    /// Deceleration of the ramp to a stop (m/s^2).
    pub ramp_decel_m_s2: f64,
    /// No pose for this long counts as off the route (s).
    pub pose_timeout_s: f64,
    /// The car counts as stopped below this speed (m/s).
    pub standstill_m_s: f64,
    /// Disengage anyway this long after the ramp reached zero (s).
    pub stop_timeout_s: f64,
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
            speed_report_timeout_s: 0.2,
            controller: ControllerParams::default(),
        }
    }
}

impl Default for LookupParams {
    fn default() -> Self {
        Self {
            lookahead_m: DEFAULT_LOOKAHEAD_M,
            max_match_distance_m: 10.0,
        }
    }
}

impl Default for TargetParams {
    fn default() -> Self {
        Self {
            scale: 0.8,
            min_speed_m_s: 0.0,
            max_speed_m_s: 40.0 / 3.6,
            accel_max_m_s2: 1.0,
            decel_max_m_s2: 1.5,
            jerk_max_m_s3: 1.0,
        }
    }
}

impl Default for OffRouteParams {
    fn default() -> Self {
        Self {
            hold_s: 2.0,
            ramp_decel_m_s2: 1.0,
            pose_timeout_s: 0.5,
            standstill_m_s: 0.2,
            stop_timeout_s: 10.0,
        }
    }
}

/// A parameter outside its allowed range.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("parameter {key} = {value}: expected {expected}")]
pub struct ParamError {
    pub key: &'static str,
    pub value: f64,
    pub expected: &'static str,
}

fn check(
    key: &'static str,
    value: f64,
    ok: bool,
    expected: &'static str,
) -> Result<(), ParamError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(ParamError {
            key,
            value,
            expected,
        })
    }
}

fn s_to_ns(s: f64) -> u64 {
    (s * 1e9).round().clamp(0.0, 1e18) as u64
}

impl SpeedParams {
    /// Check every value; the error names the first bad key.
    pub fn validate(&self) -> Result<(), ParamError> {
        let l = &self.lookup;
        check(
            "speed.lookup.lookahead_m",
            l.lookahead_m,
            l.lookahead_m >= 0.0,
            ">= 0",
        )?;
        let d = l.max_match_distance_m;
        check("speed.lookup.max_match_distance_m", d, d > 0.0, "> 0")?;
        let t = &self.target;
        check(
            "speed.target.scale",
            t.scale,
            t.scale > 0.0 && t.scale <= 1.5,
            "in (0, 1.5]",
        )?;
        check(
            "speed.target.min_speed_m_s",
            t.min_speed_m_s,
            t.min_speed_m_s >= 0.0,
            ">= 0",
        )?;
        check(
            "speed.target.max_speed_m_s",
            t.max_speed_m_s,
            t.max_speed_m_s >= t.min_speed_m_s && t.max_speed_m_s <= 40.0,
            ">= min_speed_m_s and <= 40",
        )?;
        check(
            "speed.target.accel_max_m_s2",
            t.accel_max_m_s2,
            t.accel_max_m_s2 > 0.0,
            "> 0",
        )?;
        check(
            "speed.target.decel_max_m_s2",
            t.decel_max_m_s2,
            t.decel_max_m_s2 > 0.0,
            "> 0",
        )?;
        check(
            "speed.target.jerk_max_m_s3",
            t.jerk_max_m_s3,
            t.jerk_max_m_s3 > 0.0,
            "> 0",
        )?;
        let o = &self.off_route;
        check("speed.off_route.hold_s", o.hold_s, o.hold_s >= 0.0, ">= 0")?;
        check(
            "speed.off_route.ramp_decel_m_s2",
            o.ramp_decel_m_s2,
            o.ramp_decel_m_s2 > 0.0,
            "> 0",
        )?;
        check(
            "speed.off_route.pose_timeout_s",
            o.pose_timeout_s,
            o.pose_timeout_s > 0.0,
            "> 0",
        )?;
        check(
            "speed.off_route.standstill_m_s",
            o.standstill_m_s,
            o.standstill_m_s >= 0.0,
            ">= 0",
        )?;
        check(
            "speed.off_route.stop_timeout_s",
            o.stop_timeout_s,
            o.stop_timeout_s >= 0.0,
            ">= 0",
        )?;
        let r = self.speed_report_timeout_s;
        check("speed.speed_report_timeout_s", r, r > 0.0, "> 0")?;
        let c = &self.controller;
        let nonneg = [
            ("speed.controller.kp_1_s", c.kp_1_s),
            ("speed.controller.ki_1_s2", c.ki_1_s2),
            (
                "speed.controller.integral_limit_m_s2",
                c.integral_limit_m_s2,
            ),
            ("speed.controller.rolling_m_s2", c.rolling_m_s2),
            ("speed.controller.aero_1_m", c.aero_1_m),
            ("speed.controller.coast_band_m_s2", c.coast_band_m_s2),
            ("speed.controller.standstill_m_s", c.standstill_m_s),
        ];
        for (key, v) in nonneg {
            check(key, v, v >= 0.0, ">= 0")?;
        }
        let positive = [
            ("speed.controller.accel_gain_m_s2", c.accel_gain_m_s2),
            ("speed.controller.brake_gain_m_s2", c.brake_gain_m_s2),
            ("speed.controller.accel_rise_1_s", c.accel_rise_1_s),
            ("speed.controller.accel_release_1_s", c.accel_release_1_s),
            ("speed.controller.brake_rise_1_s", c.brake_rise_1_s),
            ("speed.controller.brake_release_1_s", c.brake_release_1_s),
        ];
        for (key, v) in positive {
            check(key, v, v > 0.0, "> 0")?;
        }
        let ratios = [
            ("speed.controller.accel_max_ratio", c.accel_max_ratio),
            ("speed.controller.brake_max_ratio", c.brake_max_ratio),
            (
                "speed.controller.standstill_brake_ratio",
                c.standstill_brake_ratio,
            ),
        ];
        for (key, v) in ratios {
            check(key, v, (0.0..=1.0).contains(&v), "a pedal ratio in [0, 1]")?;
        }
        check(
            "speed.controller.standstill_brake_ratio",
            c.standstill_brake_ratio,
            c.standstill_brake_ratio <= c.brake_max_ratio,
            "<= brake_max_ratio",
        )?;
        Ok(())
    }

    pub fn target_limits(&self) -> TargetLimits {
        let t = &self.target;
        TargetLimits {
            scale: t.scale,
            min_speed_m_s: t.min_speed_m_s,
            max_speed_m_s: t.max_speed_m_s,
            accel_max_m_s2: t.accel_max_m_s2,
            decel_max_m_s2: t.decel_max_m_s2,
            jerk_max_m_s3: t.jerk_max_m_s3,
        }
    }

    pub fn off_route_limits(&self) -> OffRouteLimits {
        let o = &self.off_route;
        OffRouteLimits {
            hold_ns: s_to_ns(o.hold_s),
            ramp_decel_m_s2: o.ramp_decel_m_s2,
            pose_timeout_ns: s_to_ns(o.pose_timeout_s),
            standstill_m_s: o.standstill_m_s,
            stop_timeout_ns: s_to_ns(o.stop_timeout_s),
        }
    }

    pub fn speed_report_timeout_ns(&self) -> u64 {
        s_to_ns(self.speed_report_timeout_s)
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
        assert_eq!(p.controller.kp_1_s, 0.9);
        assert_eq!(p.trajectory_file.as_deref(), Some("/data/expert.csv"));
        p.validate().unwrap();
        let bad: Result<SpeedParams, _> = serde_yaml_ng::from_str("target:\n  scael: 0.7\n");
        assert!(bad.unwrap_err().to_string().contains("scael"));
    }

    #[test]
    fn validate_names_the_bad_key() {
        let mut p = SpeedParams::default();
        p.controller.brake_max_ratio = 1.5;
        let e = p.validate().unwrap_err();
        assert_eq!(e.key, "speed.controller.brake_max_ratio");
        let mut p = SpeedParams::default();
        p.target.max_speed_m_s = f64::NAN;
        assert_eq!(p.validate().unwrap_err().key, "speed.target.max_speed_m_s");
        let mut p = SpeedParams::default();
        p.lookup.max_match_distance_m = 0.0;
        let msg = p.validate().unwrap_err().to_string();
        assert!(
            msg.contains("speed.lookup.max_match_distance_m") && msg.contains("> 0"),
            "{msg}"
        );
    }
}
