//! The road and the tracks driven on it.
//!
//! A [`Road`] is the road's centre line (with a margin past both ends, so
//! the camera sees road ahead at the ends), its look (gravel or asphalt),
//! its side roads and the expert's speed. A [`Track`] is one direction of
//! it: the *expert line* the human drove (the centre of the lane driven:
//! the road centre for a single-lane gravel road, the centre of the right
//! lane for a two-lane asphalt road), the stretch driven on it, the expert's
//! speed and steering-wheel angle at each place, and the side roads as seen
//! in that direction. Both directions are built the same way
//! ([`Road::track`]); the lateral offsets and metrics of a run are measured
//! against its expert line.

use super::line::{wrap_pi, Line, LineError};
use crate::speed::{Trajectory, TrajectoryPoint};
use serde::{Deserialize, Serialize};

/// Lexus RX 450h wheelbase, m (VISTA's `curvature = tan(wheel / 14.7) / 2.79`).
pub const WHEELBASE_M: f64 = 2.79;
/// Steering-wheel angle / front-wheel angle.
pub const STEERING_RATIO: f64 = 14.7;
/// Sample step of the lines, m.
pub const LINE_STEP_M: f64 = 0.25;
/// Road past each end of the driven stretch (the camera looks ahead), m.
pub const END_MARGIN_M: f64 = 150.0;

/// Road surface and layout.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RoadStyle {
    /// One gravel lane (a rally stage, as in the paper): the expert drives
    /// the road centre.
    #[default]
    Gravel,
    /// Two asphalt lanes with lane markings: the expert drives the centre
    /// of the right lane.
    Asphalt,
}

/// Which side of the direction of travel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    Left,
    Right,
}

impl Side {
    /// +1 for left, -1 for right (REP 103: y left).
    pub fn sign(self) -> f64 {
        match self {
            Side::Left => 1.0,
            Side::Right => -1.0,
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
        }
    }
}

/// A direction of travel along the road.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    Forward,
    Reverse,
}

impl Direction {
    pub fn as_str(self) -> &'static str {
        match self {
            Direction::Forward => "forward",
            Direction::Reverse => "reverse",
        }
    }
}

/// A side road in world coordinates: it leaves the road centre at
/// `(x_m, y_m)` heading `heading_rad` (world), straight, `width_m` wide,
/// for `length_m`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SideRoadWorld {
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
    pub width_m: f64,
    pub length_m: f64,
}

/// A side road as seen from one direction of travel.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SideRoad {
    /// Index among the road's side roads (the same in both directions).
    pub index: usize,
    /// Arc length of its mouth on the expert line of this direction, m.
    pub s_m: f64,
    pub side: Side,
    /// Angle between the direction of travel and the side road, rad (0..pi).
    pub angle_rad: f64,
    pub world: SideRoadWorld,
}

/// Expert speed shaping of a generated road.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpeedProfile {
    /// The expert's top speed, m/s.
    pub max_speed_m_s: f64,
    /// Lateral acceleration the expert accepts in curves, m/s^2.
    pub lateral_accel_m_s2: f64,
    /// Longitudinal acceleration / deceleration limits, m/s^2.
    pub accel_m_s2: f64,
    pub decel_m_s2: f64,
}

impl Default for SpeedProfile {
    fn default() -> Self {
        Self {
            max_speed_m_s: 12.5,
            lateral_accel_m_s2: 2.0,
            accel_m_s2: 1.0,
            decel_m_s2: 1.5,
        }
    }
}

/// Why a road could not be built.
#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    #[error("track geometry: {0}")]
    Line(#[from] LineError),
    #[error("track: {0}")]
    Invalid(String),
}

/// The road: centre line (with margins), look, side roads, expert speeds.
#[derive(Clone, Debug)]
pub struct Road {
    pub name: String,
    pub style: RoadStyle,
    /// Asphalt: width of one lane; gravel: width of the road, m.
    pub lane_width_m: f64,
    /// The road's centre line, including `END_MARGIN_M` past both ends.
    centre: Line,
    /// The driven stretch on `centre`: [start, end] arc length, m.
    driven: (f64, f64),
    side_roads: Vec<SideRoadWorld>,
    /// Expert speed per direction, as a function of road-centre arc length
    /// (sampled at the centre's step), m/s.
    speed_fwd: Vec<f64>,
    speed_rev: Vec<f64>,
    /// Recorded steering-wheel angle of the forward expert, if known (CSV).
    steer_fwd: Option<Vec<f64>>,
}

/// One direction of a road: what a run drives and is scored against.
#[derive(Clone, Debug)]
pub struct Track {
    pub name: String,
    pub direction: Direction,
    pub style: RoadStyle,
    pub lane_width_m: f64,
    /// The expert line (lane centre) of this direction, with margins.
    expert: Line,
    /// Driven stretch on `expert`: [start, end], m.
    start_s_m: f64,
    end_s_m: f64,
    /// Per expert sample: expert speed (m/s) and steering-wheel angle (rad).
    speed_m_s: Vec<f64>,
    steer_rad: Vec<f64>,
    side_roads: Vec<SideRoad>,
    /// Lateral position of the road's centre relative to the expert line
    /// (positive = left), m.
    road_centre_left_m: f64,
}

/// Expert speed with lateral and longitudinal limits along a curvature
/// series sampled every `step_m`.
fn speed_profile(curv: &[f64], step_m: f64, p: &SpeedProfile) -> Vec<f64> {
    let n = curv.len();
    // curvature seen over +-10 m: the expert slows before the curve
    let half = (10.0 / step_m).round() as usize;
    let mut v: Vec<f64> = (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(half), (i + half + 1).min(n));
            let k = curv[a..b].iter().fold(0.0f64, |m, k| m.max(k.abs()));
            let lat = if k > 1e-6 {
                (p.lateral_accel_m_s2 / k).sqrt()
            } else {
                f64::INFINITY
            };
            lat.min(p.max_speed_m_s)
        })
        .collect();
    for i in 1..n {
        let lim = (v[i - 1] * v[i - 1] + 2.0 * p.accel_m_s2 * step_m).sqrt();
        v[i] = v[i].min(lim);
    }
    for i in (0..n.saturating_sub(1)).rev() {
        let lim = (v[i + 1] * v[i + 1] + 2.0 * p.decel_m_s2 * step_m).sqrt();
        v[i] = v[i].min(lim);
    }
    v
}

/// The kinematic bicycle's steering-wheel angle for a path curvature.
pub fn wheel_for_curvature(k_1_m: f64) -> f64 {
    (WHEELBASE_M * k_1_m).atan() * STEERING_RATIO
}

/// The path curvature a steering-wheel angle gives.
pub fn curvature_for_wheel(wheel_rad: f64) -> f64 {
    (wheel_rad / STEERING_RATIO).tan() / WHEELBASE_M
}

impl Road {
    /// A road from its centre line (which already has the margins) and the
    /// driven stretch on it.
    pub(crate) fn from_centre(
        name: String,
        style: RoadStyle,
        lane_width_m: f64,
        centre: Line,
        driven: (f64, f64),
        side_roads: Vec<SideRoadWorld>,
        profile: &SpeedProfile,
    ) -> Result<Self, TrackError> {
        if !(lane_width_m.is_finite() && lane_width_m > 1.0) {
            return Err(TrackError::Invalid(format!(
                "lane width {lane_width_m} m must be > 1 m"
            )));
        }
        let curv: Vec<f64> = centre.points().iter().map(|p| p.curvature_1_m).collect();
        let speed_fwd = speed_profile(&curv, centre.step_m(), profile);
        let rev_curv: Vec<f64> = curv.iter().rev().map(|k| -k).collect();
        let mut speed_rev = speed_profile(&rev_curv, centre.step_m(), profile);
        speed_rev.reverse();
        Ok(Self {
            name,
            style,
            lane_width_m,
            centre,
            driven,
            side_roads,
            speed_fwd,
            speed_rev,
            steer_fwd: None,
        })
    }

    /// A road from an expert trajectory (`trajectory extract`): the CSV's
    /// path is the expert line of the forward direction, its speed the
    /// forward expert's speed (the reverse direction uses the speed at the
    /// same place), its `steering_angle` (if present) the forward expert's
    /// steering. The path is smoothed over `smooth_m` (GNSS noise). Straight
    /// margins of `END_MARGIN_M` are added past both ends.
    pub fn from_trajectory(
        name: &str,
        traj: &Trajectory,
        style: RoadStyle,
        lane_width_m: f64,
        smooth_m: f64,
    ) -> Result<Self, TrackError> {
        let pts = traj.points();
        let xy: Vec<(f64, f64)> = pts.iter().map(|p| (p.x_m, p.y_m)).collect();
        let raw = Line::from_points(&xy, LINE_STEP_M, 0.0)?;
        let smoothed = smooth_xy(&raw, smooth_m);
        let expert = Line::from_points(&smoothed, LINE_STEP_M, 1.0)?;
        if expert.length_m() < 20.0 {
            return Err(TrackError::Invalid(format!(
                "the trajectory is {:.1} m long: too short for a track",
                expert.length_m()
            )));
        }
        let expert = with_margins(&expert)?;
        let lane_left = lane_offset(style, lane_width_m);
        let centre = expert.offset(lane_left, 1.0)?;
        let driven_len = expert.length_m() - 2.0 * END_MARGIN_M;
        // the same stretch on the centre line (offsetting changes lengths in curves)
        let a = centre.project(
            expert.at(END_MARGIN_M).x_m,
            expert.at(END_MARGIN_M).y_m,
            None,
        );
        let e = expert.at(END_MARGIN_M + driven_len);
        let b = centre.project(e.x_m, e.y_m, None);
        let mut road = Self::from_centre(
            name.to_string(),
            style,
            lane_width_m,
            centre,
            (a.s_m, b.s_m),
            Vec::new(),
            &SpeedProfile::default(),
        )?;
        // recorded speed and steering, by chord length along the CSV
        let (speed, steer) = sample_recorded(pts, &road.centre, a.s_m);
        road.speed_fwd = speed.clone();
        road.speed_rev = speed;
        road.steer_fwd = steer;
        Ok(road)
    }

    pub fn centre(&self) -> &Line {
        &self.centre
    }
    pub fn side_roads(&self) -> &[SideRoadWorld] {
        &self.side_roads
    }
    /// Length of the driven stretch (road centre), m.
    pub fn driven_length_m(&self) -> f64 {
        self.driven.1 - self.driven.0
    }

    /// One direction of the road.
    pub fn track(&self, direction: Direction) -> Result<Track, TrackError> {
        let lane_left = lane_offset(self.style, self.lane_width_m);
        let (centre_dir, speed_c, driven) = match direction {
            Direction::Forward => (self.centre.clone(), self.speed_fwd.clone(), self.driven),
            Direction::Reverse => {
                let l = self.centre.length_m();
                let mut sp = self.speed_rev.clone();
                sp.reverse();
                (
                    self.centre.reversed(),
                    sp,
                    (l - self.driven.1, l - self.driven.0),
                )
            }
        };
        // the lane centre is right of the road centre
        let expert = centre_dir.offset(-lane_left, 0.0)?;
        let map = |s_c: f64| {
            let p = centre_dir.at(s_c);
            let (sn, cs) = p.heading_rad.sin_cos();
            let (x, y) = (p.x_m + lane_left * sn, p.y_m - lane_left * cs);
            expert.project(x, y, Some((s_c, 40.0))).s_m
        };
        let (start_s_m, end_s_m) = (map(driven.0), map(driven.1));
        let n = expert.points().len();
        let mut speed_m_s = Vec::with_capacity(n);
        let mut steer_rad = Vec::with_capacity(n);
        let recorded = match (direction, &self.steer_fwd) {
            (Direction::Forward, Some(s)) => Some(s),
            _ => None,
        };
        for p in expert.points() {
            // the centre sample beside this expert sample
            let c = centre_dir.project(p.x_m, p.y_m, Some((p.s_m, 40.0)));
            let idx = ((c.s_m / centre_dir.step_m()).round() as usize).min(speed_c.len() - 1);
            speed_m_s.push(speed_c[idx]);
            steer_rad.push(match recorded {
                Some(r) => r[idx.min(r.len() - 1)],
                None => wheel_for_curvature(p.curvature_1_m),
            });
        }
        let mut side_roads = Vec::new();
        for (index, w) in self.side_roads.iter().enumerate() {
            let pr = expert.project(w.x_m, w.y_m, None);
            let rel = wrap_pi(w.heading_rad - pr.heading_rad);
            let side = if rel >= 0.0 { Side::Left } else { Side::Right };
            side_roads.push(SideRoad {
                index,
                s_m: pr.s_m,
                side,
                angle_rad: rel.abs(),
                world: *w,
            });
        }
        side_roads.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
        Ok(Track {
            name: self.name.clone(),
            direction,
            style: self.style,
            lane_width_m: self.lane_width_m,
            expert,
            start_s_m,
            end_s_m,
            speed_m_s,
            steer_rad,
            side_roads,
            road_centre_left_m: lane_left,
        })
    }
}

/// Where the road centre lies left of the expert line.
fn lane_offset(style: RoadStyle, lane_width_m: f64) -> f64 {
    match style {
        RoadStyle::Gravel => 0.0,
        RoadStyle::Asphalt => 0.5 * lane_width_m,
    }
}

/// Moving average of positions over +-`smooth_m` (ends kept).
fn smooth_xy(line: &Line, smooth_m: f64) -> Vec<(f64, f64)> {
    let pts = line.points();
    let half = (smooth_m / line.step_m()).round() as usize;
    let n = pts.len();
    (0..n)
        .map(|i| {
            let h = half.min(i).min(n - 1 - i);
            let (a, b) = (i - h, i + h + 1);
            let k = (b - a) as f64;
            let (sx, sy) = pts[a..b]
                .iter()
                .fold((0.0, 0.0), |(x, y), p| (x + p.x_m, y + p.y_m));
            (sx / k, sy / k)
        })
        .collect()
}

/// `line` extended straight by `END_MARGIN_M` at both ends.
fn with_margins(line: &Line) -> Result<Line, LineError> {
    let pts = line.points();
    let (a, b) = (pts[0], pts[pts.len() - 1]);
    let mut xy = Vec::with_capacity(pts.len() + 2);
    let (sa, ca) = a.heading_rad.sin_cos();
    xy.push((a.x_m - END_MARGIN_M * ca, a.y_m - END_MARGIN_M * sa));
    xy.extend(pts.iter().map(|p| (p.x_m, p.y_m)));
    let (sb, cb) = b.heading_rad.sin_cos();
    xy.push((b.x_m + END_MARGIN_M * cb, b.y_m + END_MARGIN_M * sb));
    Line::from_points(&xy, line.step_m(), 1.0)
}

/// Recorded speed and steering per centre sample, from the CSV points by
/// their projection onto the centre (nearest point; margins take the end values).
fn sample_recorded(
    pts: &[TrajectoryPoint],
    centre: &Line,
    _start_s: f64,
) -> (Vec<f64>, Option<Vec<f64>>) {
    let mut proj: Vec<(f64, f64, Option<f64>)> = Vec::with_capacity(pts.len());
    let mut hint = None;
    for p in pts {
        let pr = centre.project(p.x_m, p.y_m, hint);
        hint = Some((pr.s_m, 30.0));
        proj.push((pr.s_m, p.speed_m_s, p.steering_angle_rad));
    }
    proj.sort_by(|a, b| a.0.total_cmp(&b.0));
    let with_steer = proj.iter().all(|p| p.2.is_some());
    let n = centre.points().len();
    let mut speed = Vec::with_capacity(n);
    let mut steer = Vec::with_capacity(n);
    let mut j = 0;
    for i in 0..n {
        let s = i as f64 * centre.step_m();
        while j + 1 < proj.len() && proj[j + 1].0 <= s {
            j += 1;
        }
        let (a, b) = (proj[j], proj[(j + 1).min(proj.len() - 1)]);
        let t = if b.0 > a.0 {
            ((s - a.0) / (b.0 - a.0)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        speed.push(a.1 + (b.1 - a.1) * t);
        if with_steer {
            let (sa, sb) = (a.2.unwrap_or(0.0), b.2.unwrap_or(0.0));
            steer.push(sa + (sb - sa) * t);
        }
    }
    (speed, with_steer.then_some(steer))
}

impl Track {
    pub fn expert(&self) -> &Line {
        &self.expert
    }
    /// Arc length on the expert line where the drive starts / ends, m.
    pub fn start_s_m(&self) -> f64 {
        self.start_s_m
    }
    pub fn end_s_m(&self) -> f64 {
        self.end_s_m
    }
    pub fn driven_length_m(&self) -> f64 {
        self.end_s_m - self.start_s_m
    }
    pub fn side_roads(&self) -> &[SideRoad] {
        &self.side_roads
    }
    /// Lateral position of the road centre, left of the expert line, m.
    pub fn road_centre_left_m(&self) -> f64 {
        self.road_centre_left_m
    }
    /// Half the drivable surface's width measured from the expert line on
    /// each side: (right, left), m.
    pub fn road_edges_m(&self) -> (f64, f64) {
        match self.style {
            RoadStyle::Gravel => (0.5 * self.lane_width_m, 0.5 * self.lane_width_m),
            RoadStyle::Asphalt => (0.5 * self.lane_width_m, 1.5 * self.lane_width_m),
        }
    }

    fn sample(&self, v: &[f64], s_m: f64) -> f64 {
        let f = (s_m / self.expert.step_m()).clamp(0.0, (v.len() - 1) as f64);
        let i = (f.floor() as usize).min(v.len().saturating_sub(2));
        let t = f - i as f64;
        v[i] + (v[(i + 1).min(v.len() - 1)] - v[i]) * t
    }

    /// The expert's speed at arc length `s_m`, m/s.
    pub fn expert_speed_m_s(&self, s_m: f64) -> f64 {
        self.sample(&self.speed_m_s, s_m)
    }

    /// The expert's steering-wheel angle at arc length `s_m`, rad.
    pub fn expert_steer_rad(&self, s_m: f64) -> f64 {
        self.sample(&self.steer_rad, s_m)
    }

    /// The expert trajectory of this direction's driven stretch (plus 30 m
    /// either side), in the CSV format of `trajectory extract`, for the
    /// node's speed control: points every `step_m`, speed = the expert's.
    pub fn expert_trajectory(&self, step_m: f64) -> Result<Trajectory, TrackError> {
        let step = step_m.max(self.expert.step_m());
        let (a, b) = (
            (self.start_s_m - 30.0).max(0.0),
            (self.end_s_m + 30.0).min(self.expert.length_m()),
        );
        let mut pts = Vec::new();
        let mut s = a;
        while s <= b {
            let p = self.expert.at(s);
            pts.push(TrajectoryPoint {
                t_ns: None,
                x_m: p.x_m,
                y_m: p.y_m,
                yaw_rad: wrap_pi(p.heading_rad),
                speed_m_s: self.expert_speed_m_s(s),
                steering_angle_rad: Some(self.expert_steer_rad(s)),
            });
            s += step;
        }
        Trajectory::from_points(pts, &self.name, 2).map_err(|e| TrackError::Invalid(e.to_string()))
    }
}

/// The expert trajectory of both directions in one file: the node's
/// direction-aware lookup tells them apart (`speed::lookup`).
pub fn both_directions_trajectory(
    tracks: &[&Track],
    step_m: f64,
) -> Result<Trajectory, TrackError> {
    let mut pts = Vec::new();
    for t in tracks {
        pts.extend_from_slice(t.expert_trajectory(step_m)?.points());
    }
    Trajectory::from_points(pts, "hil-expert", 2).map_err(|e| TrackError::Invalid(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight_road(style: RoadStyle) -> Road {
        let centre = Line::from_points(
            &[(0.0, 0.0), (500.0 + 2.0 * END_MARGIN_M, 0.0)],
            LINE_STEP_M,
            0.0,
        )
        .unwrap();
        let side = SideRoadWorld {
            x_m: END_MARGIN_M + 200.0,
            y_m: 0.0,
            heading_rad: 1.2,
            width_m: 4.0,
            length_m: 100.0,
        };
        Road::from_centre(
            "t".into(),
            style,
            3.5,
            centre,
            (END_MARGIN_M, END_MARGIN_M + 500.0),
            vec![side],
            &SpeedProfile::default(),
        )
        .unwrap()
    }

    #[test]
    fn directions_mirror_lanes_and_side_roads() {
        let road = straight_road(RoadStyle::Asphalt);
        let f = road.track(Direction::Forward).unwrap();
        let r = road.track(Direction::Reverse).unwrap();
        // right lane: forward drives at y = -1.75, reverse at y = +1.75
        assert!((f.expert().at(f.start_s_m()).y_m + 1.75).abs() < 1e-6);
        assert!((r.expert().at(r.start_s_m()).y_m - 1.75).abs() < 1e-6);
        assert!((f.driven_length_m() - 500.0).abs() < 0.3);
        assert!((r.driven_length_m() - 500.0).abs() < 0.3);
        let (sf, sr) = (f.side_roads()[0], r.side_roads()[0]);
        assert_eq!((sf.side, sr.side), (Side::Left, Side::Right));
        assert!((sf.s_m - f.start_s_m() - 200.0).abs() < 0.3, "{sf:?}");
        assert!((sr.s_m - r.start_s_m() - 300.0).abs() < 0.3, "{sr:?}");
        assert!((sf.angle_rad - 1.2).abs() < 1e-6);
        assert!((sr.angle_rad - (std::f64::consts::PI - 1.2)).abs() < 1e-6);
        // straight road: expert at top speed, no steering
        assert!((f.expert_speed_m_s(300.0) - 12.5).abs() < 1e-9);
        assert!(f.expert_steer_rad(300.0).abs() < 1e-9);
        let traj = f.expert_trajectory(1.0).unwrap();
        assert!(traj.len() > 500);
    }

    #[test]
    fn csv_round_trip_keeps_speed_and_steering() {
        let road = straight_road(RoadStyle::Gravel);
        let f = road.track(Direction::Forward).unwrap();
        let traj = f.expert_trajectory(1.0).unwrap();
        let again = Road::from_trajectory("csv", &traj, RoadStyle::Gravel, 4.0, 2.0).unwrap();
        let g = again.track(Direction::Forward).unwrap();
        assert!((g.driven_length_m() - traj_len(&traj)).abs() < 1.0);
        assert!((g.expert_speed_m_s(g.start_s_m() + 100.0) - 12.5).abs() < 1e-6);
        let r = again.track(Direction::Reverse).unwrap();
        assert!((r.driven_length_m() - g.driven_length_m()).abs() < 0.5);
    }

    fn traj_len(t: &Trajectory) -> f64 {
        t.points()
            .windows(2)
            .map(|w| (w[1].x_m - w[0].x_m).hypot(w[1].y_m - w[0].y_m))
            .sum()
    }

    #[test]
    fn speed_respects_curves_and_limits() {
        let p = SpeedProfile::default();
        let mut curv = vec![0.0; 2000];
        for k in curv.iter_mut().skip(1000).take(200) {
            *k = 1.0 / 25.0;
        }
        let v = speed_profile(&curv, 0.25, &p);
        assert!((v[1100] - (2.0f64 * 25.0).sqrt()).abs() < 1e-9);
        assert!((v[0] - 12.5).abs() < 1e-9);
        // braking before the curve is within the deceleration limit
        for w in v.windows(2) {
            assert!(w[0] * w[0] - w[1] * w[1] <= 2.0 * 1.5 * 0.25 + 1e-9);
        }
    }
}
