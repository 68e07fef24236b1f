//! Longitudinal controller: speed error -> accelerator / brake pedal ratios.
//!
//! `a_cmd = a_target (feed-forward) + kp e + I`, `e = v_target - v`, with a
//! road-load feed-forward (rolling + aero at the measured speed) so that
//! the PI part only corrects model error. The net pedal demand
//! `f = a_cmd + road_load` goes to the accelerator if positive, to the brake
//! if below `-coast_band` and to neither in between. Anti-windup: the
//! integrator is frozen while the demand saturates a pedal in the direction
//! of the error, and clamped to `+-integral_limit`. Pedal ratios are limited
//! in value and rate, and the two are never pressed together: a pedal only
//! rises once the other is fully released. At a standstill with a zero
//! target the brake holds the car.

use super::target::ShapedTarget;
use crate::bounded_const;
use crate::param::{NonNegative, Positive, Ratio};

/// Parameters (the `speed.controller` section, see [`super::params`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerParams {
    /// Proportional gain ((m/s^2) per (m/s)).
    pub kp_1_s: NonNegative,
    /// Integral gain ((m/s^2) per (m/s * s)).
    pub ki_1_s2: NonNegative,
    /// Bound of the integral term (m/s^2).
    pub integral_limit_m_s2: NonNegative,
    /// Feed-forward model: acceleration at full accelerator (m/s^2).
    pub accel_gain_m_s2: Positive,
    /// Feed-forward model: deceleration at full brake (m/s^2).
    pub brake_gain_m_s2: Positive,
    /// Feed-forward model: rolling resistance (m/s^2).
    pub rolling_m_s2: NonNegative,
    /// Feed-forward model: aero drag `0.5 rho Cd A / m` (1/m).
    pub aero_1_m: NonNegative,
    /// Band of negative demand in which neither pedal is pressed (m/s^2).
    pub coast_band_m_s2: NonNegative,
    /// Largest accelerator pedal ratio commanded.
    pub accel_max_ratio: Ratio,
    /// Largest brake pedal ratio commanded.
    pub brake_max_ratio: Ratio,
    /// Accelerator rise / release rate limits (ratio per second).
    pub accel_rise_1_s: Positive,
    pub accel_release_1_s: Positive,
    /// Brake rise / release rate limits (ratio per second).
    pub brake_rise_1_s: Positive,
    pub brake_release_1_s: Positive,
    /// Below this speed (and target) the car counts as stopped (m/s).
    pub standstill_m_s: NonNegative,
    /// Brake ratio that holds the car at a standstill.
    pub standstill_brake_ratio: Ratio,
}

impl Default for ControllerParams {
    fn default() -> Self {
        Self {
            kp_1_s: bounded_const!(NonNegative, 0.6),
            ki_1_s2: bounded_const!(NonNegative, 0.1),
            integral_limit_m_s2: bounded_const!(NonNegative, 1.0),
            accel_gain_m_s2: bounded_const!(Positive, 3.0),
            brake_gain_m_s2: bounded_const!(Positive, 8.0),
            rolling_m_s2: bounded_const!(NonNegative, 0.15),
            aero_1_m: bounded_const!(NonNegative, 0.000245),
            coast_band_m_s2: bounded_const!(NonNegative, 0.1),
            accel_max_ratio: bounded_const!(Ratio, 0.6),
            brake_max_ratio: bounded_const!(Ratio, 0.6),
            accel_rise_1_s: bounded_const!(Positive, 0.5),
            accel_release_1_s: bounded_const!(Positive, 1.0),
            brake_rise_1_s: bounded_const!(Positive, 1.0),
            brake_release_1_s: bounded_const!(Positive, 1.0),
            standstill_m_s: bounded_const!(NonNegative, 0.2),
            standstill_brake_ratio: bounded_const!(Ratio, 0.3),
        }
    }
}

/// The pedal command: at most one of the two is non-zero.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PedalCommand {
    pub accel_ratio: f64,
    pub brake_ratio: f64,
}

/// The PI + feed-forward longitudinal controller.
#[derive(Clone, Debug)]
pub struct LongitudinalController {
    p: ControllerParams,
    integral_m_s2: f64,
    out: PedalCommand,
    last_ns: Option<u64>,
}

/// Longest step integrated at once (s): after a gap the controller does not
/// make one huge integral or rate step.
const MAX_DT_S: f64 = 0.1;

impl LongitudinalController {
    pub fn new(params: ControllerParams) -> Self {
        Self {
            p: params,
            integral_m_s2: 0.0,
            out: PedalCommand::default(),
            last_ns: None,
        }
    }

    pub fn params(&self) -> &ControllerParams {
        &self.p
    }

    /// Forget the integral and release both pedals (e.g. on disengage).
    pub fn reset(&mut self) {
        self.integral_m_s2 = 0.0;
        self.out = PedalCommand::default();
        self.last_ns = None;
    }

    /// The last command.
    pub fn output(&self) -> PedalCommand {
        self.out
    }

    /// The integral term (m/s^2), for diagnostics.
    pub fn integral_m_s2(&self) -> f64 {
        self.integral_m_s2
    }

    /// One control step at `now_ns`.
    pub fn update(&mut self, target: ShapedTarget, measured_m_s: f64, now_ns: u64) -> PedalCommand {
        let p = self.p;
        let dt_s = match self.last_ns {
            Some(last) if now_ns > last => ((now_ns - last) as f64 * 1e-9).min(MAX_DT_S),
            _ => 0.0,
        };
        self.last_ns = Some(now_ns);
        if !measured_m_s.is_finite() || !target.speed_m_s.is_finite() {
            // No usable measurement: release the accelerator, keep the brake.
            self.out = self.rate_limit(0.0, self.out.brake_ratio, dt_s);
            return self.out;
        }
        let v = measured_m_s.max(0.0);
        let (accel_d, brake_d) = if target.speed_m_s <= p.standstill_m_s.get()
            && v <= p.standstill_m_s.get()
            && target.accel_m_s2 <= 0.0
        {
            self.integral_m_s2 = 0.0;
            (
                0.0,
                p.standstill_brake_ratio.get().min(p.brake_max_ratio.get()),
            )
        } else {
            let e = target.speed_m_s - v;
            let a_cmd = target.accel_m_s2 + p.kp_1_s.get() * e + self.integral_m_s2;
            let demand = a_cmd + p.rolling_m_s2.get() + p.aero_1_m.get() * v * v;
            let (accel_d, brake_d) = if demand > 0.0 {
                (demand / p.accel_gain_m_s2.get(), 0.0)
            } else if demand < -p.coast_band_m_s2.get() {
                (
                    0.0,
                    (-demand - p.coast_band_m_s2.get()) / p.brake_gain_m_s2.get(),
                )
            } else {
                (0.0, 0.0)
            };
            let sat_high = accel_d >= p.accel_max_ratio.get() && e > 0.0;
            let sat_low = brake_d >= p.brake_max_ratio.get() && e < 0.0;
            if !(sat_high || sat_low) {
                self.integral_m_s2 = (self.integral_m_s2 + p.ki_1_s2.get() * e * dt_s)
                    .clamp(-p.integral_limit_m_s2.get(), p.integral_limit_m_s2.get());
            }
            (
                accel_d.min(p.accel_max_ratio.get()),
                brake_d.min(p.brake_max_ratio.get()),
            )
        };
        self.out = self.rate_limit(accel_d, brake_d, dt_s);
        self.out
    }

    fn rate_limit(&self, accel_d: f64, brake_d: f64, dt_s: f64) -> PedalCommand {
        let p = self.p;
        let slew = |from: f64, to: f64, rise: f64, release: f64| {
            (from + (to - from).clamp(-release * dt_s, rise * dt_s)).clamp(0.0, 1.0)
        };
        let prev = self.out;
        // A pedal may only rise once the other one is fully released.
        let accel_to = if prev.brake_ratio > 0.0 { 0.0 } else { accel_d };
        let brake_to = if prev.accel_ratio > 0.0 { 0.0 } else { brake_d };
        let accel = slew(
            prev.accel_ratio,
            accel_to,
            p.accel_rise_1_s.get(),
            p.accel_release_1_s.get(),
        )
        .min(p.accel_max_ratio.get());
        let brake = slew(
            prev.brake_ratio,
            brake_to,
            p.brake_rise_1_s.get(),
            p.brake_release_1_s.get(),
        )
        .min(p.brake_max_ratio.get());
        PedalCommand {
            accel_ratio: accel,
            brake_ratio: brake,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn target(v: f64) -> ShapedTarget {
        ShapedTarget {
            speed_m_s: v,
            accel_m_s2: 0.0,
        }
    }

    #[test]
    fn never_both_pedals_and_rates_are_limited() {
        let mut c = LongitudinalController::new(ControllerParams::default());
        let dt = 33_333_333u64;
        let mut t = 0;
        let mut prev = PedalCommand::default();
        // Alternate hard demands in both directions.
        for i in 0..600 {
            t += dt;
            let (tv, v) = if (i / 50) % 2 == 0 {
                (15.0, 5.0)
            } else {
                (0.5, 12.0)
            };
            let out = c.update(target(tv), v, t);
            assert!(
                out.accel_ratio == 0.0 || out.brake_ratio == 0.0,
                "both at {i}: {out:?}"
            );
            assert!(out.accel_ratio <= 0.6 && out.brake_ratio <= 0.6);
            let dts = dt as f64 * 1e-9;
            assert!(out.accel_ratio - prev.accel_ratio <= 0.5 * dts + 1e-12);
            assert!(prev.accel_ratio - out.accel_ratio <= 1.0 * dts + 1e-12);
            assert!((out.brake_ratio - prev.brake_ratio).abs() <= 1.0 * dts + 1e-12);
            prev = out;
        }
    }

    #[test]
    fn integrator_is_bounded_and_frozen_in_saturation() {
        let mut c = LongitudinalController::new(ControllerParams::default());
        let mut t = 0;
        // A large positive error saturates the accelerator: no wind-up.
        for _ in 0..3000 {
            t += 33_333_333;
            c.update(target(30.0), 1.0, t);
        }
        assert!(
            c.integral_m_s2().abs() < 0.2,
            "wound up: {}",
            c.integral_m_s2()
        );
        // A small persistent error integrates, up to the limit.
        let mut c = LongitudinalController::new(ControllerParams {
            kp_1_s: bounded_const!(NonNegative, 0.0),
            ..Default::default()
        });
        for _ in 0..30_000 {
            t += 33_333_333;
            c.update(target(5.5), 5.0, t);
        }
        assert!(
            (c.integral_m_s2() - 1.0).abs() < 1e-9,
            "{}",
            c.integral_m_s2()
        );
    }

    #[test]
    fn standstill_holds_the_brake() {
        let mut c = LongitudinalController::new(ControllerParams::default());
        let mut t = 0;
        let mut out = PedalCommand::default();
        for _ in 0..100 {
            t += 33_333_333;
            out = c.update(target(0.0), 0.0, t);
        }
        assert_eq!(
            out,
            PedalCommand {
                accel_ratio: 0.0,
                brake_ratio: 0.3
            }
        );
    }
}
