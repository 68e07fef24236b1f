//! The road seen from the car: where the lane centre lies ahead in the car's
//! frame, given the car's offset and heading error against the lane and the
//! curvature of the road ahead. Pure geometry; the renderer samples it per
//! image row.

/// What the camera sees at one instant.
#[derive(Clone, Debug, PartialEq)]
pub struct RoadScene {
    /// Lateral offset of the camera from the centre of its lane, m,
    /// positive = car left of the centre (REP 103: y left).
    pub offset_m: f64,
    /// Car heading minus road heading, rad, positive = car turned left.
    pub heading_err_rad: f64,
    /// Road curvature at the car, 1/m, positive = road bends left.
    pub curvature_1_m: f64,
    /// Curvature changes ahead: (distance ahead along the road m, new
    /// curvature 1/m), sorted by distance; empty for constant curvature.
    pub curvature_changes: Vec<(f64, f64)>,
    /// Width of one lane, m (the car drives in the right one of two).
    pub lane_width_m: f64,
    /// Distance travelled along the road, m: moves dashes and textures.
    pub odometer_m: f64,
    /// Heading of the car in the world, rad: turns the sky and tree line.
    pub yaw_rad: f64,
    /// Sensor-noise seed of this frame (e.g. the frame index).
    pub frame_seed: u64,
}

impl Default for RoadScene {
    fn default() -> Self {
        Self {
            offset_m: 0.0,
            heading_err_rad: 0.0,
            curvature_1_m: 0.0,
            curvature_changes: Vec::new(),
            lane_width_m: 3.5,
            odometer_m: 0.0,
            yaw_rad: 0.0,
            frame_seed: 0,
        }
    }
}

impl RoadScene {
    /// Road curvature at `s_m` ahead of the car.
    pub fn curvature_at(&self, s_m: f64) -> f64 {
        let mut k = self.curvature_1_m;
        for &(at, kk) in &self.curvature_changes {
            if s_m >= at {
                k = kk;
            } else {
                break;
            }
        }
        k
    }
}

/// The lane centre sampled by forward distance in the car frame.
#[derive(Clone, Debug, Default)]
pub struct CentreLine {
    step_m: f64,
    /// Per forward-distance sample: (left m, road heading vs car rad, arc length m).
    samples: Vec<(f64, f64, f64)>,
}

/// One lookup of the centre line at a forward distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CentreAt {
    /// Lateral position of the lane centre, m, positive = left of the car.
    pub left_m: f64,
    /// Road direction relative to the car's axis, rad.
    pub heading_rad: f64,
    /// Arc length along the road from the car's foot point, m.
    pub arc_m: f64,
}

impl CentreLine {
    /// Integrates the lane centre up to `max_forward_m` with arc steps of
    /// `step_m`, then resamples it on a regular forward-distance grid. The
    /// line ends where the road turns back towards the car (|heading| >= 89 deg).
    pub fn build(scene: &RoadScene, max_forward_m: f64, step_m: f64, out: &mut Self) {
        out.step_m = step_m;
        out.samples.clear();
        let (sh, ch) = (-scene.heading_err_rad).sin_cos();
        // road frame at the car's foot point: centre at (0, 0) heading 0;
        // the car sits at (0, offset) turned by heading_err. Car frame point
        // = R(-heading_err) * (p - (0, offset)).
        let to_car = |x: f64, y: f64| {
            let (dx, dy) = (x, y - scene.offset_m);
            (ch * dx - sh * dy, sh * dx + ch * dy)
        };
        let (mut x, mut y, mut th, mut s) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        let (mut px, mut py) = to_car(x, y);
        let mut prev = (px, py, th - scene.heading_err_rad, s);
        // The foot point may be slightly ahead of/behind the car: start the
        // table at forward 0 by extrapolating the first segment backwards.
        let mut next_f = 0.0;
        let ds = step_m * 0.5;
        let mut guard = 0usize;
        while next_f <= max_forward_m && guard < 1_000_000 {
            guard += 1;
            let k = scene.curvature_at(s);
            // midpoint integration of a constant-curvature step
            let thm = th + 0.5 * k * ds;
            x += ds * thm.cos();
            y += ds * thm.sin();
            th += k * ds;
            s += ds;
            let (cx, cy) = to_car(x, y);
            let rel = th - scene.heading_err_rad;
            if rel.abs() >= 89f64.to_radians() || cx <= px {
                break;
            }
            while next_f <= cx && next_f <= max_forward_m {
                let t = ((next_f - px) / (cx - px)).clamp(-10.0, 1.0);
                out.samples.push((
                    prev.1 + (cy - prev.1) * t,
                    prev.2 + (rel - prev.2) * t,
                    prev.3 + (s - prev.3) * t,
                ));
                next_f += step_m;
            }
            (px, py) = (cx, cy);
            prev = (cx, cy, rel, s);
        }
        let _ = py;
    }

    /// Resamples a centre line given as points in the camera's ground frame
    /// (forward m, left m, road heading relative to the car rad, arc length
    /// m), in order along the road from about the car's foot point, onto the
    /// forward-distance grid of `step_m` up to `max_forward_m`. As in
    /// [`Self::build`], the line ends where the road turns back towards the
    /// car (|heading| >= 89 deg) or stops moving away.
    pub fn from_path(
        points: impl IntoIterator<Item = (f64, f64, f64, f64)>,
        max_forward_m: f64,
        step_m: f64,
        out: &mut Self,
    ) {
        out.step_m = step_m;
        out.samples.clear();
        let mut it = points.into_iter();
        let Some(mut prev) = it.next() else {
            return;
        };
        let mut next_f = 0.0;
        for cur in it {
            let (cf, cl, ch, ca) = cur;
            if ch.abs() >= 89f64.to_radians() || cf <= prev.0 {
                break;
            }
            while next_f <= cf && next_f <= max_forward_m {
                let t = ((next_f - prev.0) / (cf - prev.0)).clamp(-10.0, 1.0);
                out.samples.push((
                    prev.1 + (cl - prev.1) * t,
                    prev.2 + (ch - prev.2) * t,
                    prev.3 + (ca - prev.3) * t,
                ));
                next_f += step_m;
            }
            if next_f > max_forward_m {
                break;
            }
            prev = cur;
        }
    }

    /// Farthest forward distance covered, m.
    pub fn max_forward_m(&self) -> f64 {
        self.samples.len().saturating_sub(1) as f64 * self.step_m
    }

    /// Linear interpolation at `forward_m`; `None` beyond the table.
    pub fn at(&self, forward_m: f64) -> Option<CentreAt> {
        if forward_m < 0.0 || self.samples.len() < 2 {
            return None;
        }
        let f = forward_m / self.step_m;
        let i = f.floor() as usize;
        if i + 1 >= self.samples.len() {
            return None;
        }
        let t = f - i as f64;
        let (a, b) = (self.samples[i], self.samples[i + 1]);
        Some(CentreAt {
            left_m: a.0 + (b.0 - a.0) * t,
            heading_rad: a.1 + (b.1 - a.1) * t,
            arc_m: a.2 + (b.2 - a.2) * t,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(scene: &RoadScene) -> CentreLine {
        let mut c = CentreLine::default();
        CentreLine::build(scene, 200.0, 0.25, &mut c);
        c
    }

    #[test]
    fn straight_road_offset_and_heading() {
        let s = RoadScene {
            offset_m: 0.5,
            ..Default::default()
        };
        let c = line(&s);
        let a = c.at(50.0).unwrap();
        assert!((a.left_m + 0.5).abs() < 1e-9 && a.heading_rad.abs() < 1e-12);
        let s = RoadScene {
            heading_err_rad: 0.1,
            ..Default::default()
        };
        let a = line(&s).at(50.0).unwrap();
        // car turned left: the road runs off to the right
        assert!((a.left_m + 50.0 * 0.1f64.tan()).abs() < 0.01, "{a:?}");
    }

    #[test]
    fn circle_matches_closed_form() {
        let r = 100.0;
        let s = RoadScene {
            curvature_1_m: 1.0 / r,
            ..Default::default()
        };
        let c = line(&s);
        for f in [10.0, 40.0, 80.0] {
            let a = c.at(f).unwrap();
            let exact = r - (r * r - f * f).sqrt();
            assert!(
                (a.left_m - exact).abs() < 1e-3,
                "{f}: {} vs {exact}",
                a.left_m
            );
            assert!((a.heading_rad - (f / r).asin()).abs() < 1e-3);
        }
        // ends before the road turns back past 89 deg
        assert!(c.max_forward_m() < r);
    }

    #[test]
    fn curvature_changes_apply_ahead() {
        let s = RoadScene {
            curvature_changes: vec![(30.0, -0.02)],
            ..Default::default()
        };
        let c = line(&s);
        assert!(c.at(29.0).unwrap().left_m.abs() < 1e-9);
        assert!(c.at(60.0).unwrap().left_m < -5.0);
    }
}
