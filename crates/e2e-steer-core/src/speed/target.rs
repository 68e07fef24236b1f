//! Target speed: `clip(scale x expert, min, max)`, then shaped so that the
//! target itself never rises or falls faster than the acceleration limits
//! and its acceleration never changes faster than the jerk limit. A jump in
//! the lookup (a new match, the off-route ramp) thus becomes a smooth
//! S-curve instead of a jolt.

/// Parameters of the target (see [`super::params::TargetParams`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetLimits {
    pub scale: f64,
    pub min_speed_m_s: f64,
    pub max_speed_m_s: f64,
    pub accel_max_m_s2: f64,
    pub decel_max_m_s2: f64,
    pub jerk_max_m_s3: f64,
}

impl TargetLimits {
    /// `clip(scale x expert, min, max)`.
    pub fn clipped(&self, expert_speed_m_s: f64) -> f64 {
        (self.scale * expert_speed_m_s).clamp(self.min_speed_m_s, self.max_speed_m_s)
    }
}

/// The shaped target: speed and its rate of change.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShapedTarget {
    pub speed_m_s: f64,
    pub accel_m_s2: f64,
}

/// Acceleration- and jerk-limited follower of a raw target speed.
#[derive(Clone, Debug)]
pub struct TargetShaper {
    limits: TargetLimits,
    speed_m_s: f64,
    accel_m_s2: f64,
    last_ns: Option<u64>,
}

impl TargetShaper {
    pub fn new(limits: TargetLimits) -> Self {
        Self {
            limits,
            speed_m_s: 0.0,
            accel_m_s2: 0.0,
            last_ns: None,
        }
    }

    pub fn limits(&self) -> &TargetLimits {
        &self.limits
    }

    /// Restart from `speed_m_s` with zero acceleration (e.g. the measured
    /// speed at engagement, so the target starts where the car is).
    pub fn reset(&mut self, speed_m_s: f64) {
        self.speed_m_s = speed_m_s.max(0.0);
        self.accel_m_s2 = 0.0;
        self.last_ns = None;
    }

    /// The current shaped target without advancing time.
    pub fn current(&self) -> ShapedTarget {
        ShapedTarget {
            speed_m_s: self.speed_m_s,
            accel_m_s2: self.accel_m_s2,
        }
    }

    /// Advance to `now_ns` towards `raw_m_s` (already clipped by the caller).
    pub fn update(&mut self, raw_m_s: f64, now_ns: u64) -> ShapedTarget {
        let dt_s = match self.last_ns {
            Some(last) if now_ns > last => (now_ns - last) as f64 * 1e-9,
            Some(_) => 0.0,
            None => 0.0,
        };
        self.last_ns = Some(now_ns);
        if !raw_m_s.is_finite() || dt_s <= 0.0 {
            return self.current();
        }
        // Sub-step so that a late tick does not integrate one huge step.
        let steps = (dt_s / 0.01).ceil().clamp(1.0, 1000.0) as u32;
        let h = dt_s / f64::from(steps);
        for _ in 0..steps {
            self.step(raw_m_s, h);
        }
        self.current()
    }

    fn step(&mut self, raw_m_s: f64, h: f64) {
        let l = &self.limits;
        let j = l.jerk_max_m_s3;
        let err = raw_m_s - self.speed_m_s;
        // Acceleration from which the target can still stop at `raw`
        // under the jerk limit: a^2 / (2 j) = |err|; planned with 70 % of
        // the limit so that discrete steps arrive with ~zero acceleration.
        let a_des = (err.signum() * (2.0 * 0.7 * j * err.abs()).sqrt())
            .clamp(-l.decel_max_m_s2, l.accel_max_m_s2);
        let da = (a_des - self.accel_m_s2).clamp(-j * h, j * h);
        self.accel_m_s2 += da;
        let next = self.speed_m_s + self.accel_m_s2 * h;
        // Arrived (or crossed): settle on the raw target.
        if (raw_m_s - next) * err <= 0.0 {
            self.speed_m_s = raw_m_s;
            self.accel_m_s2 = 0.0;
        } else {
            self.speed_m_s = next.max(0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> TargetLimits {
        TargetLimits {
            scale: 0.8,
            min_speed_m_s: 0.0,
            max_speed_m_s: 11.1,
            accel_max_m_s2: 1.0,
            decel_max_m_s2: 1.5,
            jerk_max_m_s3: 1.0,
        }
    }

    #[test]
    fn clip_scales_and_limits() {
        let l = limits();
        assert!((l.clipped(10.0) - 8.0).abs() < 1e-12);
        assert_eq!(l.clipped(20.0), 11.1);
        assert_eq!(l.clipped(0.0), 0.0);
    }

    #[test]
    fn step_change_respects_accel_and_jerk_limits_and_settles() {
        let mut s = TargetShaper::new(limits());
        s.reset(0.0);
        let dt_ns = 33_333_333u64;
        let (mut prev_v, mut prev_a) = (0.0, 0.0);
        let mut t = 0;
        s.update(8.0, t);
        for _ in 0..600 {
            t += dt_ns;
            let st = s.update(8.0, t);
            let dt = dt_ns as f64 * 1e-9;
            let a = (st.speed_m_s - prev_v) / dt;
            assert!((-1.5 - 1e-6..=1.0 + 1e-6).contains(&a), "accel {a}");
            assert!(st.accel_m_s2 <= 1.0 + 1e-9);
            assert!(
                (st.accel_m_s2 - prev_a).abs() <= 1.0 * dt + 1e-9,
                "jerk {} {} {}",
                st.speed_m_s,
                st.accel_m_s2,
                prev_a
            );
            assert!(st.speed_m_s <= 8.0 + 1e-9, "overshoot {}", st.speed_m_s);
            prev_v = st.speed_m_s;
            prev_a = st.accel_m_s2;
        }
        assert_eq!(s.current().speed_m_s, 8.0);
        // And down again to zero, bounded by the decel limit.
        for _ in 0..600 {
            t += dt_ns;
            let st = s.update(0.0, t);
            assert!(st.accel_m_s2 >= -1.5 - 1e-9 && st.speed_m_s >= 0.0);
        }
        assert_eq!(s.current().speed_m_s, 0.0);
    }
}
