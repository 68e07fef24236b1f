//! A longitudinal vehicle model for simulation and tuning (pure).
//!
//! Pedal ratios act through first-order lags (powertrain and brake
//! hydraulics); the road load is rolling resistance plus aerodynamic drag
//! plus grade. The car never rolls backwards (no reverse gear is modelled):
//! at a standstill resistances and brakes hold it, they do not push it back.
//!
//! `dv/dt = accel_gain * a_lag - brake_gain * b_lag - rr - aero * v^2 - g sin(grade)`

/// Physical parameters. Defaults are for a ~2100 kg SUV (Lexus RX 450h).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantParams {
    /// Acceleration at full accelerator pedal (m/s^2).
    pub accel_gain_m_s2: f64,
    /// Deceleration at full brake pedal (m/s^2).
    pub brake_gain_m_s2: f64,
    /// Time constant of the accelerator -> acceleration lag (s).
    pub accel_lag_s: f64,
    /// Time constant of the brake -> deceleration lag (s).
    pub brake_lag_s: f64,
    /// Rolling resistance as a deceleration (c_rr * g, m/s^2).
    pub rolling_m_s2: f64,
    /// Aerodynamic drag coefficient `0.5 rho Cd A / m` (1/m).
    pub aero_1_m: f64,
    /// Road grade (rad, positive uphill).
    pub grade_rad: f64,
}

impl Default for PlantParams {
    fn default() -> Self {
        Self {
            accel_gain_m_s2: 3.0,
            brake_gain_m_s2: 8.0,
            accel_lag_s: 0.35,
            brake_lag_s: 0.2,
            rolling_m_s2: 0.15,
            aero_1_m: 0.5 * 1.2 * 0.33 * 2.6 / 2100.0,
            grade_rad: 0.0,
        }
    }
}

/// The simulated vehicle's longitudinal state.
#[derive(Clone, Debug)]
pub struct LongitudinalPlant {
    pub params: PlantParams,
    speed_m_s: f64,
    accel_state: f64,
    brake_state: f64,
    accel_m_s2: f64,
    distance_m: f64,
}

const G_M_S2: f64 = 9.80665;

impl LongitudinalPlant {
    pub fn new(params: PlantParams, speed_m_s: f64) -> Self {
        Self {
            params,
            speed_m_s: speed_m_s.max(0.0),
            accel_state: 0.0,
            brake_state: 0.0,
            accel_m_s2: 0.0,
            distance_m: 0.0,
        }
    }

    /// Advance by `dt_s` with constant pedal ratios (clamped to 0..1).
    pub fn step(&mut self, accel_ratio: f64, brake_ratio: f64, dt_s: f64) {
        if dt_s.is_nan() || dt_s <= 0.0 {
            return;
        }
        let a_in = if accel_ratio.is_finite() {
            accel_ratio.clamp(0.0, 1.0)
        } else {
            0.0
        };
        let b_in = if brake_ratio.is_finite() {
            brake_ratio.clamp(0.0, 1.0)
        } else {
            1.0
        };
        let p = self.params;
        let steps = (dt_s / 0.002).ceil().clamp(1.0, 100_000.0) as u32;
        let h = dt_s / f64::from(steps);
        for _ in 0..steps {
            self.accel_state += (a_in - self.accel_state) * (h / (p.accel_lag_s + h));
            self.brake_state += (b_in - self.brake_state) * (h / (p.brake_lag_s + h));
            let v = self.speed_m_s;
            let propulsion = p.accel_gain_m_s2 * self.accel_state - G_M_S2 * p.grade_rad.sin();
            let resist = p.brake_gain_m_s2 * self.brake_state + p.rolling_m_s2 + p.aero_1_m * v * v;
            let a = if v > 0.0 {
                propulsion - resist
            } else if propulsion > resist {
                // Static friction: move off only if propulsion wins.
                propulsion - resist
            } else {
                0.0
            };
            let v_next = (v + a * h).max(0.0);
            self.accel_m_s2 = (v_next - v) / h;
            self.distance_m += 0.5 * (v + v_next) * h;
            self.speed_m_s = v_next;
        }
    }

    pub fn speed_m_s(&self) -> f64 {
        self.speed_m_s
    }

    /// Acceleration over the last sub-step (m/s^2).
    pub fn accel_m_s2(&self) -> f64 {
        self.accel_m_s2
    }

    /// Distance travelled since construction (m).
    pub fn distance_m(&self) -> f64 {
        self.distance_m
    }
}

/// The simulated PACMod's plant hook: a pedal is `Some` while the PACMod
/// drives it; `None` (the human's foot) is modelled as released, so a
/// disengaged car coasts.
impl crate::pacmod::sim::LongitudinalPlant for LongitudinalPlant {
    fn step(&mut self, accel_pedal: Option<f64>, brake_pedal: Option<f64>, dt_s: f64) {
        Self::step(
            self,
            accel_pedal.unwrap_or(0.0),
            brake_pedal.unwrap_or(0.0),
            dt_s,
        );
    }

    fn speed_m_s(&self) -> f64 {
        self.speed_m_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_throttle_reaches_drag_limited_speed_and_brakes_stop_without_reverse() {
        let mut p = LongitudinalPlant::new(PlantParams::default(), 0.0);
        for _ in 0..(120 * 100) {
            p.step(1.0, 0.0, 0.01);
        }
        // Terminal speed: 3.0 = 0.15 + aero v^2.
        let pp = PlantParams::default();
        let v_term = ((pp.accel_gain_m_s2 - pp.rolling_m_s2) / pp.aero_1_m).sqrt();
        assert!(
            (p.speed_m_s() - v_term).abs() < 0.5,
            "{} vs {v_term}",
            p.speed_m_s()
        );
        for _ in 0..(30 * 100) {
            p.step(0.0, 1.0, 0.01);
        }
        assert_eq!(p.speed_m_s(), 0.0);
        // Brake and resistances at standstill never make it roll back.
        p.step(0.0, 0.5, 1.0);
        assert_eq!(p.speed_m_s(), 0.0);
    }

    #[test]
    fn pedal_acts_through_a_first_order_lag() {
        let mut p = LongitudinalPlant::new(
            PlantParams {
                rolling_m_s2: 0.0,
                aero_1_m: 0.0,
                ..PlantParams::default()
            },
            5.0,
        );
        // After one time constant the lagged acceleration is ~63 % of the step.
        p.step(0.5, 0.0, 0.35);
        let expect = 1.5 * (1.0 - (-1.0f64).exp());
        assert!((p.accel_m_s2() - expect).abs() < 0.02, "{}", p.accel_m_s2());
    }
}
