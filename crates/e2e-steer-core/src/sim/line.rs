//! A planar curve sampled at a uniform arc-length step: position, heading
//! and curvature per sample, with lookup by arc length and projection of a
//! point onto the curve (arc length, signed lateral offset). Pure geometry.

use std::f64::consts::{PI, TAU};

/// One sample of a [`Line`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinePoint {
    /// Arc length from the first sample, m.
    pub s_m: f64,
    pub x_m: f64,
    pub y_m: f64,
    /// Direction of travel, rad, counter-clockwise from +x (unwrapped
    /// along the line: continuous, may leave -pi..pi).
    pub heading_rad: f64,
    /// Signed curvature, 1/m, positive = bends left.
    pub curvature_1_m: f64,
}

/// Where a point lies relative to a [`Line`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projection {
    /// Arc length of the foot point, m (clamped to the line's ends).
    pub s_m: f64,
    /// Signed distance from the line, m, positive = left of the direction of travel.
    pub offset_m: f64,
    /// Heading of the line at the foot point, rad (wrapped to -pi..pi).
    pub heading_rad: f64,
    /// Whether the foot point is strictly inside the line (not past an end).
    pub inside: bool,
}

/// A uniformly sampled curve (at least two samples).
#[derive(Clone, Debug, PartialEq)]
pub struct Line {
    step_m: f64,
    pts: Vec<LinePoint>,
}

/// Why a line could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LineError {
    #[error("a line needs at least 2 distinct points, got {0}")]
    TooShort(usize),
    #[error("point {index} is not finite")]
    NotFinite { index: usize },
    #[error("sample step must be finite and > 0, got {0}")]
    BadStep(f64),
}

/// Wraps an angle to -pi..pi.
pub fn wrap_pi(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

impl Line {
    /// Resamples the polyline through `xy` at `step_m` of arc length, then
    /// derives heading (central differences) and curvature (heading change
    /// per metre, smoothed over `smooth_m` either side; 0 = none).
    /// Consecutive duplicate points are skipped.
    pub fn from_points(xy: &[(f64, f64)], step_m: f64, smooth_m: f64) -> Result<Self, LineError> {
        if !(step_m.is_finite() && step_m > 0.0) {
            return Err(LineError::BadStep(step_m));
        }
        let mut clean: Vec<(f64, f64)> = Vec::with_capacity(xy.len());
        for (i, &(x, y)) in xy.iter().enumerate() {
            if !(x.is_finite() && y.is_finite()) {
                return Err(LineError::NotFinite { index: i });
            }
            if clean
                .last()
                .is_none_or(|&(px, py)| (x - px).hypot(y - py) > 1e-9)
            {
                clean.push((x, y));
            }
        }
        if clean.len() < 2 {
            return Err(LineError::TooShort(clean.len()));
        }
        // cumulative chord length
        let mut cum = Vec::with_capacity(clean.len());
        let mut acc = 0.0;
        cum.push(0.0);
        for w in clean.windows(2) {
            acc += (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1);
            cum.push(acc);
        }
        let total = acc;
        let n = ((total / step_m).floor() as usize + 1).max(2);
        let mut pos = Vec::with_capacity(n);
        let mut j = 0;
        for i in 0..n {
            let s = (i as f64 * step_m).min(total);
            while j + 2 < cum.len() && cum[j + 1] < s {
                j += 1;
            }
            let seg = (cum[j + 1] - cum[j]).max(1e-12);
            let t = ((s - cum[j]) / seg).clamp(0.0, 1.0);
            let (a, b) = (clean[j], clean[j + 1]);
            pos.push((a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t));
        }
        Ok(Self::from_uniform(&pos, step_m, smooth_m))
    }

    /// Builds from points already `step_m` apart along the curve.
    fn from_uniform(pos: &[(f64, f64)], step_m: f64, smooth_m: f64) -> Self {
        let n = pos.len();
        let mut heading = Vec::with_capacity(n);
        for i in 0..n {
            let (a, b) = (pos[i.saturating_sub(1)], pos[(i + 1).min(n - 1)]);
            heading.push((b.1 - a.1).atan2(b.0 - a.0));
        }
        // unwrap
        for i in 1..n {
            let d = wrap_pi(heading[i] - heading[i - 1]);
            heading[i] = heading[i - 1] + d;
        }
        let mut curv = Vec::with_capacity(n);
        for i in 0..n {
            let (i0, i1) = (i.saturating_sub(1), (i + 1).min(n - 1));
            let ds = (i1 - i0) as f64 * step_m;
            curv.push(if ds > 0.0 {
                (heading[i1] - heading[i0]) / ds
            } else {
                0.0
            });
        }
        let half = (smooth_m / step_m).round() as usize;
        if half > 0 {
            curv = box_smooth(&curv, half);
        }
        let pts = (0..n)
            .map(|i| LinePoint {
                s_m: i as f64 * step_m,
                x_m: pos[i].0,
                y_m: pos[i].1,
                heading_rad: heading[i],
                curvature_1_m: curv[i],
            })
            .collect();
        Self { step_m, pts }
    }

    /// Integrates a curvature profile `k(s)` from a start pose, sampled at
    /// `step_m` (midpoint rule per step: exact for piecewise-constant and
    /// second-order for smooth curvature). Heading and curvature are the
    /// integrated ones, not re-derived.
    pub fn from_curvature(
        start: (f64, f64, f64),
        length_m: f64,
        step_m: f64,
        k: impl Fn(f64) -> f64,
    ) -> Result<Self, LineError> {
        if !(step_m.is_finite() && step_m > 0.0) {
            return Err(LineError::BadStep(step_m));
        }
        let n = ((length_m / step_m).floor() as usize + 1).max(2);
        let (mut x, mut y, mut th) = start;
        let mut pts = Vec::with_capacity(n);
        for i in 0..n {
            let s = i as f64 * step_m;
            pts.push(LinePoint {
                s_m: s,
                x_m: x,
                y_m: y,
                heading_rad: th,
                curvature_1_m: k(s),
            });
            let km = k(s + 0.5 * step_m);
            let thm = th + 0.5 * km * step_m;
            // chord of a circular arc: length 2 sin(k ds / 2) / k at the mid heading
            let chord = if (km * step_m).abs() > 1e-9 {
                2.0 * (0.5 * km * step_m).sin() / km
            } else {
                step_m
            };
            x += chord * thm.cos();
            y += chord * thm.sin();
            th += km * step_m;
        }
        if pts
            .iter()
            .any(|p| !(p.x_m.is_finite() && p.y_m.is_finite()))
        {
            return Err(LineError::NotFinite { index: 0 });
        }
        Ok(Self { step_m, pts })
    }

    /// The same line offset sideways by `left_m` (positive = left of the
    /// direction of travel), resampled.
    pub fn offset(&self, left_m: f64, smooth_m: f64) -> Result<Self, LineError> {
        let xy: Vec<(f64, f64)> = self
            .pts
            .iter()
            .map(|p| {
                let (s, c) = p.heading_rad.sin_cos();
                (p.x_m - left_m * s, p.y_m + left_m * c)
            })
            .collect();
        Self::from_points(&xy, self.step_m, smooth_m)
    }

    /// The same curve driven the other way.
    pub fn reversed(&self) -> Self {
        let total = self.length_m();
        let pts = self
            .pts
            .iter()
            .rev()
            .map(|p| LinePoint {
                s_m: total - p.s_m,
                x_m: p.x_m,
                y_m: p.y_m,
                heading_rad: p.heading_rad + PI,
                curvature_1_m: -p.curvature_1_m,
            })
            .collect();
        Self {
            step_m: self.step_m,
            pts,
        }
    }

    pub fn step_m(&self) -> f64 {
        self.step_m
    }
    pub fn points(&self) -> &[LinePoint] {
        &self.pts
    }
    pub fn length_m(&self) -> f64 {
        self.pts.last().map_or(0.0, |p| p.s_m)
    }

    fn index_at(&self, s_m: f64) -> (usize, f64) {
        let f = (s_m / self.step_m).clamp(0.0, (self.pts.len() - 1) as f64);
        let i = (f.floor() as usize).min(self.pts.len() - 2);
        (i, (f - i as f64).clamp(0.0, 1.0))
    }

    /// The interpolated sample at arc length `s_m` (clamped to the ends).
    pub fn at(&self, s_m: f64) -> LinePoint {
        let (i, t) = self.index_at(s_m);
        let (a, b) = (self.pts[i], self.pts[i + 1]);
        let lerp = |u: f64, v: f64| u + (v - u) * t;
        LinePoint {
            s_m: lerp(a.s_m, b.s_m),
            x_m: lerp(a.x_m, b.x_m),
            y_m: lerp(a.y_m, b.y_m),
            heading_rad: lerp(a.heading_rad, b.heading_rad),
            curvature_1_m: lerp(a.curvature_1_m, b.curvature_1_m),
        }
    }

    /// Projects `(x, y)` onto the segments within `window_m` of `hint_s_m`
    /// (the whole line with `None`): the nearest foot point.
    pub fn project(&self, x_m: f64, y_m: f64, hint: Option<(f64, f64)>) -> Projection {
        let last = self.pts.len() - 2;
        let (lo, hi) = match hint {
            Some((s, w)) => {
                let lo = ((s - w) / self.step_m).floor().max(0.0) as usize;
                let hi = (((s + w) / self.step_m).ceil().max(0.0) as usize).min(last);
                (lo.min(hi), hi)
            }
            None => (0, last),
        };
        let mut best = (f64::INFINITY, lo, 0.0);
        for i in lo..=hi {
            let (a, b) = (self.pts[i], self.pts[i + 1]);
            let (dx, dy) = (b.x_m - a.x_m, b.y_m - a.y_m);
            let len2 = dx * dx + dy * dy;
            let t = if len2 > 0.0 {
                (((x_m - a.x_m) * dx + (y_m - a.y_m) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let (px, py) = (a.x_m + dx * t, a.y_m + dy * t);
            let d2 = (x_m - px).powi(2) + (y_m - py).powi(2);
            if d2 < best.0 {
                best = (d2, i, t);
            }
        }
        let (_, i, t) = best;
        let (a, b) = (self.pts[i], self.pts[i + 1]);
        let s = a.s_m + (b.s_m - a.s_m) * t;
        let (dx, dy) = (b.x_m - a.x_m, b.y_m - a.y_m);
        let len = dx.hypot(dy).max(1e-12);
        let (px, py) = (a.x_m + dx * t, a.y_m + dy * t);
        // left normal of the segment is (-dy, dx)
        let offset = ((x_m - px) * -dy + (y_m - py) * dx) / len;
        let inside = !((i == 0 && t <= 0.0) || (i == last && t >= 1.0));
        Projection {
            s_m: s,
            offset_m: offset,
            heading_rad: wrap_pi(a.heading_rad + (b.heading_rad - a.heading_rad) * t),
            inside,
        }
    }
}

fn box_smooth(v: &[f64], half: usize) -> Vec<f64> {
    let n = v.len();
    let mut prefix = Vec::with_capacity(n + 1);
    prefix.push(0.0);
    for x in v {
        prefix.push(prefix.last().copied().unwrap_or(0.0) + x);
    }
    (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(half), (i + half + 1).min(n));
            (prefix[b] - prefix[a]) / (b - a) as f64
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_from_curvature_closes_and_projects() {
        let r = 50.0;
        let line = Line::from_curvature((0.0, 0.0, 0.0), TAU * r, 0.25, |_| 1.0 / r).unwrap();
        let last = line.points().last().unwrap();
        assert!(last.x_m.hypot(last.y_m) < 0.3, "{last:?}");
        // centre of the circle is (0, r): a point there is r to the left
        let p = line.project(0.0, 10.0, Some((0.0, 30.0)));
        assert!((p.offset_m - 10.0).abs() < 1e-3, "{p:?}");
        // resampled from points, the curvature is recovered
        let xy: Vec<_> = line.points().iter().map(|p| (p.x_m, p.y_m)).collect();
        let again = Line::from_points(&xy, 0.5, 1.0).unwrap();
        let mid = again.at(again.length_m() / 2.0);
        assert!((mid.curvature_1_m - 1.0 / r).abs() < 1e-4, "{mid:?}");
    }

    #[test]
    fn offset_and_reverse() {
        let line = Line::from_points(&[(0.0, 0.0), (100.0, 0.0)], 0.5, 0.0).unwrap();
        let left = line.offset(2.0, 0.0).unwrap();
        assert!((left.at(10.0).y_m - 2.0).abs() < 1e-9);
        let rev = line.reversed();
        assert!((rev.at(0.0).x_m - 100.0).abs() < 1e-9);
        // a point left of the forward line is right of the reversed one
        let p = rev.project(30.0, 1.0, None);
        assert!((p.offset_m + 1.0).abs() < 1e-9 && (p.s_m - 70.0).abs() < 1e-9);
        assert!((wrap_pi(p.heading_rad) - PI).abs() < 1e-9 || (p.heading_rad + PI).abs() < 1e-9);
    }
}
