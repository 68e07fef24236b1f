//! The expert's training drive on a HIL [`Track`] (pure: no I/O, no clock;
//! the drive's time is its own counter). `e2e-steer synth drive` renders
//! its camera frames and writes the recording; this module decides where
//! the car is and what the human steers.
//!
//! - **The expert** drives the kinematic bicycle ([`Bicycle`]) along the
//!   track at the track's expert speed with a pure-pursuit controller, made
//!   human-like: it aims at a lane position that wanders slowly (an
//!   Ornstein-Uhlenbeck process, `wander_m` standard deviation, `wander_tau_s`
//!   correlation time), its hands follow the aim through a first-order lag
//!   (`lag_s`), and each 10 ms it adds a little white noise (`noise_rad`). The
//!   label of the front camera is the wheel angle it actually applied, as
//!   STEERING_RPT records it on the car.
//! - **Recovery cameras** ([`RecoveryCamera`]), like PilotNet's shifted
//!   cameras: the same instant seen from the car displaced `offset_m` to the
//!   left (negative: right) and turned `heading_rad` (positive: to the left),
//!   labelled with the corrective steering a pure pursuit on the expert line
//!   would apply from there (no wander, no noise).

use crate::sim::line::wrap_pi;
use crate::sim::oracle::Gaussian;
use crate::sim::track::{wheel_for_curvature, Track};
use crate::sim::vehicle::{Bicycle, Pose};
use serde::{Deserialize, Serialize};

/// The human expert's settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExpertParams {
    /// Look-ahead `lookahead_min_m + lookahead_s * speed`, m.
    pub lookahead_min_m: f64,
    pub lookahead_s: f64,
    /// Time constant of the hands following the aim, s.
    pub lag_s: f64,
    /// Standard deviation of the wandering lane position, m.
    pub wander_m: f64,
    /// Correlation time of the wander, s.
    pub wander_tau_s: f64,
    /// White noise on the wheel per 10 ms tick, rad.
    pub noise_rad: f64,
    /// Seed of the wander and the noise.
    pub seed: u64,
}

impl Default for ExpertParams {
    fn default() -> Self {
        Self {
            lookahead_min_m: 4.0,
            lookahead_s: 0.6,
            lag_s: 0.15,
            wander_m: 0.15,
            wander_tau_s: 4.0,
            noise_rad: 0.002,
            seed: 1,
        }
    }
}

/// A displaced view of the same instant, labelled with the recovery.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecoveryCamera {
    /// Short name (topic suffix).
    pub name: String,
    /// Displacement to the left of the car, m (negative: right).
    pub offset_m: f64,
    /// Turn relative to the car, rad, positive = left.
    pub heading_rad: f64,
}

/// Step of the drive (the PACMod report period), ns.
pub const TICK_NS: u64 = 10_000_000;

/// One 10 ms tick of the expert's drive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tick {
    /// Time since the drive's start, ns.
    pub t_ns: u64,
    pub pose: Pose,
    /// Foot point on the expert line, m.
    pub s_m: f64,
    /// Left of the expert line, m.
    pub offset_m: f64,
    pub speed_m_s: f64,
    /// The steering-wheel angle the expert holds, rad, positive = left.
    pub wheel_rad: f64,
}

/// Why a drive cannot start.
#[derive(Debug, thiserror::Error)]
pub enum TrainingDriveError {
    #[error("expert: {0}")]
    Params(String),
}

/// The steering-wheel angle that puts the car (rear axle at `pose`) on the
/// circle through the point `lookahead_m` ahead of `s_m` on the expert line,
/// shifted `left_m` to its left.
pub fn pursuit_wheel(track: &Track, pose: &Pose, s_m: f64, lookahead_m: f64, left_m: f64) -> f64 {
    let p = track.expert().at(s_m + lookahead_m.max(1.0));
    let (hs, hc) = p.heading_rad.sin_cos();
    let (tx, ty) = (p.x_m - left_m * hs, p.y_m + left_m * hc);
    let (sn, cs) = pose.yaw_rad.sin_cos();
    let (dx, dy) = (tx - pose.x_m, ty - pose.y_m);
    let (fwd, left) = (dx * cs + dy * sn, -dx * sn + dy * cs);
    wheel_for_curvature(2.0 * left / (fwd * fwd + left * left).max(1e-6))
}

/// The expert driving one track from its start to its end.
#[derive(Clone, Debug)]
pub struct ExpertDrive<'a> {
    track: &'a Track,
    p: ExpertParams,
    car: Bicycle,
    gauss: Gaussian,
    tick: Tick,
    wander_m: f64,
}

impl<'a> ExpertDrive<'a> {
    /// On the expert line at the track's start, at the expert speed.
    pub fn new(track: &'a Track, p: ExpertParams) -> Result<Self, TrainingDriveError> {
        let ok = |v: f64, lo: f64, hi: f64| v.is_finite() && (lo..=hi).contains(&v);
        if !(ok(p.lookahead_min_m, 1.0, 50.0)
            && ok(p.lookahead_s, 0.0, 5.0)
            && ok(p.lag_s, 0.0, 2.0)
            && ok(p.wander_m, 0.0, 1.0)
            && ok(p.wander_tau_s, 0.1, 60.0)
            && ok(p.noise_rad, 0.0, 0.1))
        {
            return Err(TrainingDriveError::Params(format!(
                "out of range: {p:?} (lookahead_min_m 1..50, lookahead_s 0..5, lag_s 0..2, \
                 wander_m 0..1, wander_tau_s 0.1..60, noise_rad 0..0.1)"
            )));
        }
        let s0 = track.start_s_m();
        let a = track.expert().at(s0);
        let pose = Pose {
            x_m: a.x_m,
            y_m: a.y_m,
            yaw_rad: a.heading_rad,
        };
        let wheel = wheel_for_curvature(a.curvature_1_m);
        Ok(Self {
            track,
            p,
            car: Bicycle::new(pose),
            gauss: Gaussian::new(p.seed),
            tick: Tick {
                t_ns: 0,
                pose,
                s_m: s0,
                offset_m: 0.0,
                speed_m_s: track.expert_speed_m_s(s0),
                wheel_rad: wheel,
            },
            wander_m: 0.0,
        })
    }

    /// The current tick.
    pub fn tick(&self) -> &Tick {
        &self.tick
    }

    /// Advances 10 ms; `None` once the car is past the track's end.
    pub fn step(&mut self) -> Option<&Tick> {
        if self.tick.s_m >= self.track.end_s_m() {
            return None;
        }
        let dt = TICK_NS as f64 * 1e-9;
        let p = &self.p;
        // the wandering aim (exact OU discretisation)
        let a = (-dt / p.wander_tau_s).exp();
        self.wander_m = a * self.wander_m + p.wander_m * (1.0 - a * a).sqrt() * self.gauss.next();
        let ld = p.lookahead_min_m + p.lookahead_s * self.tick.speed_m_s;
        let aim = pursuit_wheel(
            self.track,
            &self.tick.pose,
            self.tick.s_m,
            ld,
            self.wander_m,
        );
        let follow = dt / (p.lag_s + dt);
        let noise = p.noise_rad * self.gauss.next();
        let wheel = self.tick.wheel_rad + (aim - self.tick.wheel_rad) * follow + noise;
        self.car.step(wheel, self.tick.speed_m_s, dt);
        let pose = self.car.pose;
        let pr = self
            .track
            .expert()
            .project(pose.x_m, pose.y_m, Some((self.tick.s_m, 10.0)));
        self.tick = Tick {
            t_ns: self.tick.t_ns + TICK_NS,
            pose,
            s_m: pr.s_m,
            offset_m: pr.offset_m,
            speed_m_s: self.track.expert_speed_m_s(pr.s_m),
            wheel_rad: wheel,
        };
        Some(&self.tick)
    }

    /// The pose of a recovery camera's car at this tick, and its label:
    /// the corrective wheel angle (rad) of a pure pursuit from there.
    pub fn recovery(&self, cam: &RecoveryCamera) -> (Pose, f64) {
        let t = &self.tick;
        let (x_m, y_m) = t.pose.point(0.0, cam.offset_m);
        let pose = Pose {
            x_m,
            y_m,
            yaw_rad: wrap_pi(t.pose.yaw_rad + cam.heading_rad),
        };
        let pr = self.track.expert().project(x_m, y_m, Some((t.s_m, 10.0)));
        let ld = self.p.lookahead_min_m + self.p.lookahead_s * t.speed_m_s;
        (pose, pursuit_wheel(self.track, &pose, pr.s_m, ld, 0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::generator::{generate, GeneratorOptions};
    use crate::sim::track::Direction;

    fn track(seed: u64) -> Track {
        let road = generate(&GeneratorOptions {
            seed,
            length_m: 400.0,
            ..GeneratorOptions::default()
        })
        .unwrap();
        road.track(Direction::Forward).unwrap()
    }

    fn drive(t: &Track, p: ExpertParams) -> Vec<Tick> {
        let mut d = ExpertDrive::new(t, p).unwrap();
        let mut v = Vec::new();
        while let Some(k) = d.step() {
            v.push(*k);
            assert!(v.len() < 100_000, "never ends");
        }
        v
    }

    #[test]
    fn the_expert_stays_near_the_line_and_reaches_the_end() {
        let t = track(3);
        let ticks = drive(&t, ExpertParams::default());
        let max_off = ticks.iter().fold(0.0f64, |m, k| m.max(k.offset_m.abs()));
        assert!(max_off < 0.6, "max offset {max_off}");
        assert!(ticks.last().unwrap().s_m >= t.end_s_m());
        // not a perfect line follower: it wanders
        let rms =
            (ticks.iter().map(|k| k.offset_m.powi(2)).sum::<f64>() / ticks.len() as f64).sqrt();
        assert!(rms > 0.03, "rms offset {rms}");
        // the wheel is smooth: no jump above 2 deg per 10 ms
        let jump = ticks.windows(2).fold(0.0f64, |m, w| {
            m.max((w[1].wheel_rad - w[0].wheel_rad).abs())
        });
        assert!(jump < 2f64.to_radians(), "wheel jump {jump}");
    }

    #[test]
    fn a_lazy_expert_leaves_the_road() {
        // the check above can fail: hands much too slow lose the line
        let t = track(3);
        let ticks = drive(
            &t,
            ExpertParams {
                lag_s: 2.0,
                ..ExpertParams::default()
            },
        );
        let max_off = ticks.iter().fold(0.0f64, |m, k| m.max(k.offset_m.abs()));
        assert!(max_off > 0.6, "max offset {max_off}");
    }

    #[test]
    fn recovery_labels_steer_back() {
        let t = track(5);
        let mut d = ExpertDrive::new(&t, ExpertParams::default()).unwrap();
        for _ in 0..500 {
            d.step();
        }
        let base = d.tick().wheel_rad;
        let left = RecoveryCamera {
            name: "left".into(),
            offset_m: 0.8,
            heading_rad: 0.0,
        };
        let (pose, label) = d.recovery(&left);
        let (x, y) = d.tick().pose.point(0.0, 0.8);
        assert!((pose.x_m - x).abs() < 1e-9 && (pose.y_m - y).abs() < 1e-9);
        // displaced left -> steer right of the expert's wheel
        assert!(label < base - 0.1, "label {label} base {base}");
        let turned = RecoveryCamera {
            name: "turned_right".into(),
            offset_m: 0.0,
            heading_rad: -0.05,
        };
        let (_, label) = d.recovery(&turned);
        assert!(label > base + 0.1, "label {label} base {base}");
    }

    #[test]
    fn the_same_seed_drives_the_same_and_another_does_not() {
        let t = track(4);
        let a = drive(&t, ExpertParams::default());
        let b = drive(&t, ExpertParams::default());
        assert_eq!(a, b);
        let c = drive(
            &t,
            ExpertParams {
                seed: 2,
                ..ExpertParams::default()
            },
        );
        assert_ne!(a, c);
    }

    #[test]
    fn bad_params_are_refused() {
        let t = track(4);
        let e = ExpertDrive::new(
            &t,
            ExpertParams {
                lag_s: f64::NAN,
                ..ExpertParams::default()
            },
        );
        assert!(e.is_err());
    }
}
