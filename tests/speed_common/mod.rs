//! Shared route generators for the speed integration tests.
#![allow(dead_code)]

use e2e_steer::speed::{Trajectory, TrajectoryPoint};

/// A route: a polyline with arc length, heading and expert speed per point.
pub struct Route {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub yaw: Vec<f64>,
    pub speed: Vec<f64>,
    pub s: Vec<f64>,
    /// Which pass (segment label) each point belongs to.
    pub pass: Vec<u8>,
}

impl Route {
    /// From points (x, y, speed, pass); yaw from the direction of travel.
    pub fn from_xy(pts: &[(f64, f64, f64, u8)]) -> Self {
        let n = pts.len();
        let mut r = Route {
            x: pts.iter().map(|p| p.0).collect(),
            y: pts.iter().map(|p| p.1).collect(),
            yaw: vec![0.0; n],
            speed: pts.iter().map(|p| p.2).collect(),
            s: vec![0.0; n],
            pass: pts.iter().map(|p| p.3).collect(),
        };
        for i in 0..n {
            let (a, b) = if i + 1 < n { (i, i + 1) } else { (i - 1, i) };
            r.yaw[i] = (r.y[b] - r.y[a]).atan2(r.x[b] - r.x[a]);
            if i > 0 {
                r.s[i] = r.s[i - 1] + (r.x[i] - r.x[i - 1]).hypot(r.y[i] - r.y[i - 1]);
            }
        }
        r
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn length_m(&self) -> f64 {
        *self.s.last().unwrap()
    }

    pub fn trajectory(&self) -> Trajectory {
        let pts = (0..self.len())
            .map(|i| TrajectoryPoint {
                t_ns: None,
                x_m: self.x[i],
                y_m: self.y[i],
                yaw_rad: self.yaw[i],
                speed_m_s: self.speed[i],
                steering_angle_rad: None,
            })
            .collect();
        Trajectory::from_points(pts, "route", 10).unwrap()
    }

    /// Pose and expert speed at arc length `d` (clamped to the route).
    pub fn at(&self, d: f64) -> (f64, f64, f64, f64) {
        let d = d.clamp(0.0, self.length_m());
        let i = self.s.partition_point(|&s| s <= d).clamp(1, self.len() - 1);
        let (a, b) = (i - 1, i);
        let f = if self.s[b] > self.s[a] {
            (d - self.s[a]) / (self.s[b] - self.s[a])
        } else {
            0.0
        };
        (
            self.x[a] + f * (self.x[b] - self.x[a]),
            self.y[a] + f * (self.y[b] - self.y[a]),
            self.yaw[a],
            self.speed[a] + f * (self.speed[b] - self.speed[a]),
        )
    }
}

/// Lemniscate of Gerono, x = A sin t, y = A sin t cos t: two lobes whose
/// passes cross at the origin at right angles. Pass 0 = right lobe, 1 = left.
/// Expert speed differs per lobe so a wrong match shows in the speed too.
pub fn figure_eight(a_m: f64, n: usize) -> Route {
    let pts: Vec<_> = (0..n)
        .map(|k| {
            let t = k as f64 / n as f64 * std::f64::consts::TAU;
            let pass = if t < std::f64::consts::PI { 0 } else { 1 };
            let v = if pass == 0 {
                9.0 + 2.0 * (3.0 * t).sin()
            } else {
                5.0 + (2.0 * t).cos()
            };
            (a_m * t.sin(), a_m * t.sin() * t.cos(), v, pass)
        })
        .collect();
    Route::from_xy(&pts)
}

/// Out along y = 0, a tight turnaround, back along y = `lane_m`.
/// Pass 0 = out (12 m/s), 1 = turnaround (3 m/s), 2 = back (7 m/s).
pub fn out_and_back(length_m: f64, lane_m: f64) -> Route {
    let mut pts = Vec::new();
    let n = length_m as usize;
    for i in 0..=n {
        pts.push((i as f64, 0.0, 12.0, 0));
    }
    let r = lane_m / 2.0;
    for k in 1..12 {
        let th = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * k as f64 / 12.0;
        pts.push((length_m + r * th.cos(), r + r * th.sin(), 3.0, 1));
    }
    for i in (0..=n).rev() {
        pts.push((i as f64, lane_m, 7.0, 2));
    }
    Route::from_xy(&pts)
}

/// Smallest absolute angle between two headings.
pub fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}
