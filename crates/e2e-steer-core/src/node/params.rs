//! `node:` parameters: inference rate, frame staleness, watchdogs.

use crate::param::ParamError;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NodeParams {
    /// Inference loop rate; 12 Hz as on the reference car, up to every frame (30 Hz).
    pub inference_rate_hz: f64,
    /// A frame older than this (by header stamp or by receive time) is dropped.
    pub max_frame_age_ms: f64,
    /// No camera frame for this long disengages.
    pub camera_timeout_ms: f64,
    /// No fresh steering estimate for this long disengages (inference stall).
    pub stall_timeout_ms: f64,
    /// A camera message whose image data is larger than this is rejected
    /// (counted and logged) before it is copied into the frame slot.
    pub max_camera_message_mib: f64,
}

impl Default for NodeParams {
    fn default() -> Self {
        Self {
            inference_rate_hz: 12.0,
            max_frame_age_ms: 100.0,
            camera_timeout_ms: 250.0,
            stall_timeout_ms: 300.0,
            max_camera_message_mib: 16.0,
        }
    }
}

fn range(key: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), ParamError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ParamError::new(
            key,
            format!("must be within [{lo}, {hi}] {unit}, got {v}"),
        ))
    }
}

impl NodeParams {
    pub fn validate(&self) -> Result<(), ParamError> {
        range("inference_rate_hz", self.inference_rate_hz, 1.0, 30.0, "Hz")?;
        range(
            "max_frame_age_ms",
            self.max_frame_age_ms,
            10.0,
            1000.0,
            "ms",
        )?;
        range(
            "camera_timeout_ms",
            self.camera_timeout_ms,
            50.0,
            5000.0,
            "ms",
        )?;
        range(
            "stall_timeout_ms",
            self.stall_timeout_ms,
            50.0,
            5000.0,
            "ms",
        )?;
        range(
            "max_camera_message_mib",
            self.max_camera_message_mib,
            1.0,
            256.0,
            "MiB",
        )?;
        Ok(())
    }

    pub fn inference_period_ns(&self) -> u64 {
        (1e9 / self.inference_rate_hz).round() as u64
    }
    pub fn max_frame_age_ns(&self) -> u64 {
        ms_to_ns(self.max_frame_age_ms)
    }
    pub fn camera_timeout_ns(&self) -> u64 {
        ms_to_ns(self.camera_timeout_ms)
    }
    pub fn stall_timeout_ns(&self) -> u64 {
        ms_to_ns(self.stall_timeout_ms)
    }
    pub fn max_camera_message_bytes(&self) -> usize {
        (self.max_camera_message_mib * 1024.0 * 1024.0) as usize
    }
}

fn ms_to_ns(ms: f64) -> u64 {
    (ms * 1e6).round() as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_name_their_key() {
        NodeParams::default().validate().unwrap();
        let p = NodeParams {
            inference_rate_hz: 100.0,
            ..NodeParams::default()
        };
        let e = p.validate().unwrap_err();
        assert_eq!(e.key, "inference_rate_hz");
        assert_eq!(NodeParams::default().inference_period_ns(), 83_333_333);
    }
}
