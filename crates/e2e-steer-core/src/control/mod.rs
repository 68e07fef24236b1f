//! The lateral control path between the model and the PACMod scheduler:
//! calibration (sign and offset, applied in exactly one place), optional
//! output smoothing, and the safety gate (finite check, clamp, rate limit).
//!
//! model angle -> [`Calibration`] -> [`Smoother`] -> [`SafetyGate`] -> PACMod scheduler
//!
//! All of it is pure: time is an argument, nothing allocates.

pub mod gate;
pub mod smoothing;

pub use gate::{GateOutcome, GateParams, SafetyGate};
pub use smoothing::{Smoother, SmoothingParams};

use serde::{Deserialize, Serialize};

/// Maps the model's steering-wheel angle to the car's: `sign * angle + offset`.
/// The models and the car both use REP 103 (positive = left), so the default
/// is the identity; a car whose PACMod sign turned out inverted sets `sign: -1`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Calibration {
    /// +1 or -1.
    pub sign: f64,
    /// Added after the sign, in steering-wheel radians.
    pub offset_rad: f64,
}

impl Default for Calibration {
    fn default() -> Self {
        Self {
            sign: 1.0,
            offset_rad: 0.0,
        }
    }
}

impl Calibration {
    /// Checks `sign` is +-1 and the offset is small and finite.
    pub fn validate(&self) -> Result<(), crate::param::ParamError> {
        if self.sign != 1.0 && self.sign != -1.0 {
            return Err(crate::param::ParamError::new(
                "sign",
                format!("must be 1 or -1, got {}", self.sign),
            ));
        }
        if !self.offset_rad.is_finite() || self.offset_rad.abs() > 0.5 {
            return Err(crate::param::ParamError::new(
                "offset_rad",
                format!(
                    "must be finite and within [-0.5, 0.5] rad, got {}",
                    self.offset_rad
                ),
            ));
        }
        Ok(())
    }

    /// The car's steering-wheel angle for a model angle.
    pub fn apply(&self, model_angle_rad: f64) -> f64 {
        self.sign * model_angle_rad + self.offset_rad
    }
}

/// Parameters of the whole lateral control path (`control:` in the params file).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlParams {
    pub calibration: Calibration,
    pub smoothing: SmoothingParams,
    pub gate: GateParams,
}

impl ControlParams {
    pub fn validate(&self) -> Result<(), crate::param::ParamError> {
        use crate::param::Within;
        self.calibration.validate().within("calibration")?;
        self.smoothing.validate().within("smoothing")?;
        self.gate.validate().within("gate")
    }
}

/// The control path as one object: feed model angles, get gated setpoints.
#[derive(Clone, Debug)]
pub struct LateralControl {
    calibration: Calibration,
    smoother: Smoother,
    gate: SafetyGate,
}

impl LateralControl {
    pub fn new(params: &ControlParams) -> Self {
        Self {
            calibration: params.calibration,
            smoother: Smoother::new(params.smoothing),
            gate: SafetyGate::new(params.gate),
        }
    }

    /// One model output at `now_ns` -> the setpoint to latch, or a rejection.
    pub fn step(&mut self, model_angle_rad: f64, now_ns: u64) -> GateOutcome {
        if !model_angle_rad.is_finite() {
            return self.gate.reject_non_finite();
        }
        let car = self.calibration.apply(model_angle_rad);
        let smoothed = self.smoother.step(car, now_ns);
        self.gate.step(smoothed, now_ns)
    }

    /// Forget history (after a disengagement): the next output starts afresh
    /// from `measured_rad`, so nothing remembered from before the gap leaks in.
    /// Plants a bug (tests of the transmit check only).
    #[cfg(feature = "fault-injection")]
    pub fn inject_fault(&mut self, fault: crate::fault_injection::UpstreamFault) {
        use crate::fault_injection::UpstreamFault as F;
        self.gate.no_clamp = matches!(fault, F::GateNoClamp | F::NoPositionClamp);
    }

    pub fn reset(&mut self, measured_rad: f64, now_ns: u64) {
        self.smoother.reset();
        self.gate.reset(measured_rad, now_ns);
    }

    pub fn gate(&self) -> &SafetyGate {
        &self.gate
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calibration_is_applied_once_with_sign_and_offset() {
        let c = Calibration {
            sign: -1.0,
            offset_rad: 0.01,
        };
        assert!((c.apply(0.5) - (-0.49)).abs() < 1e-12);
        assert!(Calibration {
            sign: 0.5,
            offset_rad: 0.0
        }
        .validate()
        .is_err());
        assert!(Calibration {
            sign: 1.0,
            offset_rad: f64::NAN
        }
        .validate()
        .is_err());
    }

    #[test]
    fn non_finite_model_output_is_rejected_not_latched() {
        let mut lc = LateralControl::new(&ControlParams::default());
        assert!(matches!(lc.step(0.1, 0), GateOutcome::Accepted { .. }));
        assert!(matches!(
            lc.step(f64::NAN, 1_000_000),
            GateOutcome::Rejected { .. }
        ));
        assert!(matches!(
            lc.step(f64::INFINITY, 2_000_000),
            GateOutcome::Rejected { .. }
        ));
        assert_eq!(lc.gate().rejected_non_finite(), 2);
    }
}
