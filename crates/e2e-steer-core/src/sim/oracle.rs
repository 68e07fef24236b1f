//! Steering from the true road geometry: pure pursuit on the expert line.
//! The oracle "model" of the harness's tests (it sees the pose at the
//! camera frame's capture instead of the image), and the safety driver's
//! own controller.

use super::track::{wheel_for_curvature, Track, WHEELBASE_M};
use super::vehicle::Pose;
use serde::{Deserialize, Serialize};

/// Pure pursuit from the rear axle: the steering-wheel angle that puts the
/// car on the circle through the expert-line point `lookahead_m` ahead of
/// the foot point `s_m` (kinematic bicycle, [`WHEELBASE_M`]).
pub fn pure_pursuit_wheel(track: &Track, pose: &Pose, s_m: f64, lookahead_m: f64) -> f64 {
    let ld = lookahead_m.max(1.0);
    let target = track.expert().at(s_m + ld);
    let (sn, cs) = pose.yaw_rad.sin_cos();
    let (dx, dy) = (target.x_m - pose.x_m, target.y_m - pose.y_m);
    let (fwd, left) = (dx * cs + dy * sn, -dx * sn + dy * cs);
    let d2 = (fwd * fwd + left * left).max(1e-6);
    // curvature of the circle tangent to the heading through the target
    let k = 2.0 * left / d2;
    let _ = WHEELBASE_M;
    wheel_for_curvature(k)
}

/// The oracle's settings (the scenario's `model: {oracle: ...}`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OracleParams {
    /// Look-ahead `lookahead_min_m + lookahead_s * speed`, m.
    pub lookahead_min_m: f64,
    pub lookahead_s: f64,
    /// Multiplies the output (0: the constant-zero model).
    pub gain: f64,
    /// Standard deviation of white Gaussian noise added per estimate, rad.
    pub noise_rad: f64,
    /// Seed of the noise.
    pub noise_seed: u64,
}

impl Default for OracleParams {
    fn default() -> Self {
        Self {
            lookahead_min_m: 4.0,
            lookahead_s: 0.6,
            gain: 1.0,
            noise_rad: 0.0,
            noise_seed: 1,
        }
    }
}

/// A deterministic standard normal sequence (SplitMix64 + Box-Muller).
#[derive(Clone, Debug)]
pub struct Gaussian {
    state: u64,
    spare: Option<f64>,
}

impl Gaussian {
    pub fn new(seed: u64) -> Self {
        Self {
            state: crate::synth::noise::hash64(seed ^ 0x6A55_1A11),
            spare: None,
        }
    }

    fn uniform(&mut self) -> f64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let h = crate::synth::noise::hash64(self.state);
        ((h >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// The next sample (an endless sequence: not an `Iterator`).
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let th = std::f64::consts::TAU * u2;
        self.spare = Some(r * th.sin());
        r * th.cos()
    }
}

/// The oracle: pure pursuit, scaled, plus noise.
#[derive(Clone, Debug)]
pub struct Oracle {
    p: OracleParams,
    noise: Gaussian,
}

impl Oracle {
    pub fn new(p: OracleParams) -> Self {
        Self {
            noise: Gaussian::new(p.noise_seed),
            p,
        }
    }

    pub fn params(&self) -> &OracleParams {
        &self.p
    }

    /// The steering-wheel angle for the car at `pose` (foot point `s_m`,
    /// speed `speed_m_s`); draws one noise sample.
    pub fn steer(&mut self, track: &Track, pose: &Pose, s_m: f64, speed_m_s: f64) -> f64 {
        let ld = self.p.lookahead_min_m + self.p.lookahead_s * speed_m_s.max(0.0);
        let clean = self.p.gain * pure_pursuit_wheel(track, pose, s_m, ld);
        let n = self.noise.next();
        if self.p.noise_rad > 0.0 {
            clean + self.p.noise_rad * n
        } else {
            clean
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_has_unit_variance_and_is_seeded() {
        let mut g = Gaussian::new(3);
        let v: Vec<f64> = (0..20000).map(|_| g.next()).collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.04,
            "{mean} {var}"
        );
        let mut h = Gaussian::new(3);
        assert_eq!(h.next(), v[0]);
    }
}
