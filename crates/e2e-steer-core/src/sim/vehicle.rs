//! The simulated Lexus's lateral motion: a kinematic bicycle model.
//!
//! The reference point is the centre of the rear axle (the pose the world
//! publishes and the point whose offset from the expert line is scored).
//! Front-wheel angle = steering-wheel angle / [`STEERING_RATIO`]; path
//! curvature = tan(front-wheel angle) / [`WHEELBASE_M`] (VISTA's vehicle
//! model). The steering-wheel angle itself comes from the simulated
//! PACMod's actuator (rate limit and lag, `pacmod::sim`), the speed from
//! the longitudinal plant (`speed::plant`). Over one step the speed and the
//! curvature are held, and the pose moves exactly along that circular arc.
//!
//! Not modelled (documented in docs/hil.md): tyre slip, so the model is
//! meant for the moderate lateral accelerations of the expert's speeds
//! (<= ~2-3 m/s^2); roll, pitch, road grade in the lateral motion.

use super::line::wrap_pi;
pub use super::track::{curvature_for_wheel, STEERING_RATIO, WHEELBASE_M};

/// Pose of the rear-axle centre in the map frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub x_m: f64,
    pub y_m: f64,
    /// rad, counter-clockwise from +x, wrapped to -pi..pi.
    pub yaw_rad: f64,
}

impl Pose {
    /// The point `forward_m` ahead and `left_m` left of this pose.
    pub fn point(&self, forward_m: f64, left_m: f64) -> (f64, f64) {
        let (s, c) = self.yaw_rad.sin_cos();
        (
            self.x_m + forward_m * c - left_m * s,
            self.y_m + forward_m * s + left_m * c,
        )
    }
}

/// The kinematic bicycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bicycle {
    pub pose: Pose,
    /// Distance travelled, m.
    pub odometer_m: f64,
    /// Path curvature of the last step, 1/m.
    pub curvature_1_m: f64,
}

impl Bicycle {
    pub fn new(pose: Pose) -> Self {
        Self {
            pose,
            odometer_m: 0.0,
            curvature_1_m: 0.0,
        }
    }

    /// Moves by `speed_m_s * dt_s` along the arc of the steering-wheel
    /// angle `wheel_rad`. Non-finite inputs or `dt_s <= 0` leave it alone.
    pub fn step(&mut self, wheel_rad: f64, speed_m_s: f64, dt_s: f64) {
        if !(wheel_rad.is_finite() && speed_m_s.is_finite() && dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        let k = curvature_for_wheel(wheel_rad);
        let d = speed_m_s.max(0.0) * dt_s;
        let th = self.pose.yaw_rad;
        let dth = k * d;
        let (dx, dy) = if dth.abs() > 1e-9 {
            (
                ((th + dth).sin() - th.sin()) / k,
                (th.cos() - (th + dth).cos()) / k,
            )
        } else {
            (d * th.cos(), d * th.sin())
        };
        self.pose.x_m += dx;
        self.pose.y_m += dy;
        self.pose.yaw_rad = wrap_pi(th + dth);
        self.odometer_m += d;
        self.curvature_1_m = k;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_wheel_drives_the_circle_of_its_curvature() {
        let wheel = 2.0; // rad at the steering wheel
        let k = (wheel / STEERING_RATIO).tan() / WHEELBASE_M;
        let mut b = Bicycle::new(Pose {
            x_m: 0.0,
            y_m: 0.0,
            yaw_rad: 0.0,
        });
        // a quarter turn in many small steps ends at (R, R)
        let r = 1.0 / k;
        let quarter = std::f64::consts::FRAC_PI_2 * r;
        let n = 1000;
        for _ in 0..n {
            b.step(wheel, 10.0, quarter / 10.0 / n as f64);
        }
        assert!(
            (b.pose.x_m - r).abs() < 1e-6 && (b.pose.y_m - r).abs() < 1e-6,
            "{:?} r {r}",
            b.pose
        );
        assert!((b.pose.yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        // positive wheel = left
        assert!(b.pose.y_m > 0.0);
    }
}
