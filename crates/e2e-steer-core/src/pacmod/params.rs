//! Parameters of the PACMod controller (the `pacmod:` section of the node's
//! parameter file). Durations in ms in the file, ns inside the core.

use super::codec::DbcVersion;
use crate::param::{check, ParamError};
use serde::{Deserialize, Serialize};

/// The car's mechanical steering-wheel limit (Autoware's Lexus conversion).
pub const CAR_MAX_STEERING_WHEEL_RAD: f64 = 11.0;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PacmodParams {
    /// PACMod DBC API version on the bus ("3.4").
    pub dbc_version: DbcVersion,
    /// Clamp on the commanded steering-wheel angle, rad (car: ~11 rad).
    pub max_steering_wheel_angle_rad: f64,
    /// Slew limit of the commanded position, rad/s; also sent as
    /// STEERING_CMD.ROTATION_RATE. Default 3.0: the low end of Autoware's
    /// rate-controlled 3.0..5.0 range, gentle enough for a safety driver.
    pub rotation_rate_rad_s: f64,
    /// Re-send period of every command in use (watchdog), ms.
    pub command_period_ms: u64,
    /// Minimum spacing between two frames the node sends, us (>= 500).
    pub frame_spacing_us: u64,
    /// Half-width of the window cleared around an expected fresh steering
    /// setpoint, us: periodic re-sends due in it go out early instead, so
    /// the fresh STEERING_CMD never waits for the spacing (0: off).
    pub clear_margin_us: u64,
    /// GLOBAL_RPT / STEERING_RPT older than this disengages, ms.
    pub report_timeout_ms: u64,
    /// A steering setpoint older than this disengages, ms.
    pub setpoint_timeout_ms: u64,
    /// Engaging gives up if the reports do not show ENABLED within this, ms.
    pub engage_timeout_ms: u64,
    /// Overridden -> disengaged once the driver's hands have been off (no
    /// torque over threshold, no USER_INTERACTION) for this long, ms.
    pub override_release_ms: u64,
    /// |STEERING_AUX_RPT.RAW_TORQUE| at or above this (DBC-scaled raw value,
    /// scaling uncertain on the real car) counts as driver torque.
    pub intervention_torque_threshold_raw: f64,
    /// ... when it lasts this long, ms.
    pub intervention_torque_duration_ms: u64,
    /// Whether a USER_INTERACTION rising edge is an intervention.
    pub intervention_on_user_interaction: bool,
}

impl Default for PacmodParams {
    fn default() -> Self {
        Self {
            dbc_version: DbcVersion::V3_4,
            max_steering_wheel_angle_rad: 8.0,
            rotation_rate_rad_s: 3.0,
            command_period_ms: 33,
            frame_spacing_us: 1000,
            clear_margin_us: 3000,
            report_timeout_ms: 100,
            setpoint_timeout_ms: 250,
            engage_timeout_ms: 1000,
            override_release_ms: 500,
            intervention_torque_threshold_raw: 2.0,
            intervention_torque_duration_ms: 100,
            intervention_on_user_interaction: true,
        }
    }
}

impl PacmodParams {
    pub fn validate(&self) -> Result<(), ParamError> {
        let a = self.max_steering_wheel_angle_rad;
        check(
            a.is_finite() && a > 0.0 && a <= CAR_MAX_STEERING_WHEEL_RAD,
            "max_steering_wheel_angle_rad",
            "0 < x <= 11.0 (the car's limit)",
            a,
        )?;
        let r = self.rotation_rate_rad_s;
        check(
            r.is_finite() && r > 0.0 && r <= 5.0,
            "rotation_rate_rad_s",
            "0 < x <= 5.0 (Autoware's upper clamp)",
            r,
        )?;
        check(
            (10..=50).contains(&self.command_period_ms),
            "command_period_ms",
            "10..=50 (30 Hz = 33; well inside the 100 ms watchdog)",
            self.command_period_ms,
        )?;
        let min_spacing_us = 500;
        let max_spacing_us = self.command_period_ms * 1000 / 8;
        check(
            self.frame_spacing_us >= min_spacing_us && self.frame_spacing_us <= max_spacing_us,
            "frame_spacing_us",
            "500 <= x <= command_period/8 (five commands must fit in one period)",
            self.frame_spacing_us,
        )?;
        check(
            self.clear_margin_us <= self.command_period_ms * 1000 / 8,
            "clear_margin_us",
            "0 (off) <= x <= command_period/8",
            self.clear_margin_us,
        )?;
        check(
            self.report_timeout_ms >= 20 && self.report_timeout_ms <= 1000,
            "report_timeout_ms",
            "20..=1000 (vendor drivers use 1000; tighter is better)",
            self.report_timeout_ms,
        )?;
        check(
            self.setpoint_timeout_ms >= 50 && self.setpoint_timeout_ms <= 2000,
            "setpoint_timeout_ms",
            "50..=2000",
            self.setpoint_timeout_ms,
        )?;
        check(
            self.engage_timeout_ms > 2 * self.command_period_ms && self.engage_timeout_ms <= 10_000,
            "engage_timeout_ms",
            "2 command periods < x <= 10000 (the clear-override sequence takes two periods)",
            self.engage_timeout_ms,
        )?;
        check(
            self.override_release_ms <= 10_000,
            "override_release_ms",
            "<= 10000",
            self.override_release_ms,
        )?;
        let t = self.intervention_torque_threshold_raw;
        check(
            t.is_finite() && t > 0.0,
            "intervention_torque_threshold_raw",
            "finite and > 0",
            t,
        )?;
        check(
            self.intervention_torque_duration_ms <= 2000,
            "intervention_torque_duration_ms",
            "<= 2000",
            self.intervention_torque_duration_ms,
        )?;
        Ok(())
    }

    pub(crate) const fn ms(ms: u64) -> u64 {
        ms.saturating_mul(1_000_000)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_name_the_key() {
        PacmodParams::default().validate().unwrap();
        let p = PacmodParams {
            max_steering_wheel_angle_rad: 12.0,
            ..Default::default()
        };
        assert_eq!(
            p.validate().unwrap_err().key,
            "max_steering_wheel_angle_rad"
        );
        let p = PacmodParams {
            rotation_rate_rad_s: f64::NAN,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().key, "rotation_rate_rad_s");
        let p = PacmodParams {
            frame_spacing_us: 100,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().key, "frame_spacing_us");
        let p = PacmodParams {
            clear_margin_us: 5000,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().key, "clear_margin_us");
    }

    #[test]
    fn yaml_with_defaults_and_unknown_keys_rejected() {
        let p: PacmodParams =
            serde_yaml_ng::from_str("dbc_version: \"3.4\"\nrotation_rate_rad_s: 4.0\n").unwrap();
        assert_eq!(p.rotation_rate_rad_s, 4.0);
        assert_eq!(p.report_timeout_ms, 100);
        assert!(serde_yaml_ng::from_str::<PacmodParams>("rotation_rate: 4.0\n").is_err());
        assert!(serde_yaml_ng::from_str::<PacmodParams>("dbc_version: \"11\"\n").is_err());
    }
}
