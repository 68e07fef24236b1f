//! The demo drive: a few seconds on a two-lane road (a straight, a left
//! curve, a right curve), with what a recording of it would hold: camera
//! frames at 30 Hz (rendered from [`DemoDrive::scene_at`]), and every 10 ms
//! the pose in a map frame and the PACMod reports (the human's steering-wheel
//! angle, PACMod disabled, the vehicle speed). Pure: time is an argument.
//!
//! The car follows the lane centre with a small, smooth lateral wander
//! `e(s)` (s = arc length along the road). To first order its heading error
//! is `atan(e'(s))` and its path curvature is `k_road(s) + e''(s)`; the
//! human's steering-wheel angle is the bicycle model's
//! `atan(wheelbase * k_path) * steering_ratio` (positive = left).

use super::road::RoadScene;
use crate::can::CanFrame;
use crate::pacmod::{
    Codec, DbcVersion, EncodeStats, GlobalRpt, Message, SteeringRpt, VehicleSpeedRpt,
};
use std::f64::consts::TAU;

/// Lexus RX 450h wheelbase, m (as in VISTA's evaluation).
pub const WHEELBASE_M: f64 = 2.79;
/// Steering-wheel angle / front-wheel angle.
pub const STEERING_RATIO: f64 = 14.7;
/// Lane width of the demo road, m.
pub const LANE_WIDTH_M: f64 = 3.5;

/// Everything about the car at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriveState {
    pub t_ns: u64,
    /// Arc length along the lane centre since the start, m.
    pub s_m: f64,
    pub speed_m_s: f64,
    /// Car left of the lane centre, m.
    pub offset_m: f64,
    /// Car heading minus road heading, rad.
    pub heading_err_rad: f64,
    pub road_curvature_1_m: f64,
    pub path_curvature_1_m: f64,
    /// The human's steering-wheel angle, rad, positive = left.
    pub wheel_angle_rad: f64,
    /// Pose in the map frame.
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
}

/// The demo's road and driver.
#[derive(Clone, Debug)]
pub struct DemoDrive {
    /// Piecewise-linear road curvature: (s m, k 1/m), s increasing.
    knots: Vec<(f64, f64)>,
    /// Lane-centre pose every `TABLE_STEP_M`: (x, y, heading).
    table: Vec<(f64, f64, f64)>,
    start_ns: u64,
}

const TABLE_STEP_M: f64 = 0.05;
/// Start pose of the lane centre in the map frame.
const X0_M: f64 = 6541.0;
const Y0_M: f64 = 2210.0;
const YAW0_RAD: f64 = 0.6;

impl DemoDrive {
    /// The demo: straight for 8 m, a left curve (R 45 m), a right curve
    /// (R 50 m), then straight (about 4 s at ~9 m/s); road defined for `length_m` (at least 100 m).
    pub fn new(start_ns: u64, length_m: f64) -> Self {
        let knots = vec![
            (0.0, 0.0),
            (8.0, 0.0),
            (13.0, 1.0 / 45.0),
            (19.0, 1.0 / 45.0),
            (26.0, -1.0 / 50.0),
            (32.0, -1.0 / 50.0),
            (37.0, 0.0),
        ];
        let length_m = length_m.max(100.0) + 700.0; // the camera looks 600 m ahead
        let n = (length_m / TABLE_STEP_M) as usize + 2;
        let mut table = Vec::with_capacity(n);
        let (mut x, mut y, mut th) = (X0_M, Y0_M, YAW0_RAD);
        for i in 0..n {
            table.push((x, y, th));
            let s = i as f64 * TABLE_STEP_M;
            let k0 = curvature(&knots, s);
            let k1 = curvature(&knots, s + TABLE_STEP_M);
            let dth = 0.5 * (k0 + k1) * TABLE_STEP_M;
            let thm = th + 0.5 * dth;
            x += TABLE_STEP_M * thm.cos();
            y += TABLE_STEP_M * thm.sin();
            th += dth;
        }
        Self {
            knots,
            table,
            start_ns,
        }
    }

    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// Road curvature at arc length `s_m`.
    pub fn road_curvature(&self, s_m: f64) -> f64 {
        curvature(&self.knots, s_m)
    }

    /// The car at `t_ns` (clamped to the start).
    pub fn state_at(&self, t_ns: u64) -> DriveState {
        let t = t_ns.saturating_sub(self.start_ns) as f64 * 1e-9;
        let (s, speed) = distance_and_speed(t);
        let (e, de, dde) = wander(s);
        let k_road = self.road_curvature(s);
        let k_path = k_road + dde;
        let heading_err = de.atan();
        let (xr, yr, thr) = self.centre_pose(s);
        let (sn, cs) = thr.sin_cos();
        DriveState {
            t_ns,
            s_m: s,
            speed_m_s: speed,
            offset_m: e,
            heading_err_rad: heading_err,
            road_curvature_1_m: k_road,
            path_curvature_1_m: k_path,
            wheel_angle_rad: (WHEELBASE_M * k_path).atan() * STEERING_RATIO,
            // left normal of the road is (-sin, cos)
            x_m: xr - e * sn,
            y_m: yr + e * cs,
            yaw_rad: wrap_pi(thr + heading_err),
        }
    }

    /// What the camera sees in state `st` (curvature ahead sampled every metre).
    pub fn scene_at(&self, st: &DriveState, frame_seed: u64) -> RoadScene {
        let mut changes = Vec::new();
        let mut last = st.road_curvature_1_m;
        for d in 1..=600 {
            let k = self.road_curvature(st.s_m + d as f64);
            if (k - last).abs() > 1e-12 {
                changes.push((d as f64, k));
                last = k;
            }
        }
        RoadScene {
            offset_m: st.offset_m,
            heading_err_rad: st.heading_err_rad,
            curvature_1_m: st.road_curvature_1_m,
            curvature_changes: changes,
            lane_width_m: LANE_WIDTH_M,
            odometer_m: st.s_m,
            yaw_rad: st.yaw_rad,
            frame_seed,
        }
    }

    fn centre_pose(&self, s: f64) -> (f64, f64, f64) {
        let f = (s / TABLE_STEP_M).max(0.0);
        let i = (f.floor() as usize).min(self.table.len().saturating_sub(2));
        let t = (f - i as f64).clamp(0.0, 1.0);
        let (a, b) = (self.table[i], self.table[i + 1]);
        (
            a.0 + (b.0 - a.0) * t,
            a.1 + (b.1 - a.1) * t,
            a.2 + (b.2 - a.2) * t,
        )
    }
}

fn curvature(knots: &[(f64, f64)], s: f64) -> f64 {
    let Some(&(s_last, k_last)) = knots.last() else {
        return 0.0;
    };
    if s >= s_last {
        return k_last;
    }
    for w in knots.windows(2) {
        let ((s0, k0), (s1, k1)) = (w[0], w[1]);
        if s < s1 {
            if s <= s0 {
                return k0;
            }
            return k0 + (k1 - k0) * (s - s0) / (s1 - s0);
        }
    }
    k_last
}

/// Speed v(t) = 9 + 0.7 sin(2 pi t / 4.5) + 0.3 sin(2 pi t / 1.7) m/s, and
/// its closed-form integral s(t).
fn distance_and_speed(t: f64) -> (f64, f64) {
    let (a1, p1, a2, p2) = (0.7, 4.5, 0.3, 1.7);
    let v = 9.0 + a1 * (TAU * t / p1).sin() + a2 * (TAU * t / p2).sin();
    let s = 9.0 * t
        + a1 * p1 / TAU * (1.0 - (TAU * t / p1).cos())
        + a2 * p2 / TAU * (1.0 - (TAU * t / p2).cos());
    (s, v)
}

/// Lateral wander e(s) of the human driver and its first two derivatives.
fn wander(s: f64) -> (f64, f64, f64) {
    let terms = [(0.15, 40.0, 0.4), (0.01, 15.0, 1.3)];
    let (mut e, mut de, mut dde) = (0.0, 0.0, 0.0);
    for (a, p, ph) in terms {
        let w = TAU / p;
        let x = w * s + ph;
        e += a * x.sin();
        de += a * w * x.cos();
        dde -= a * w * w * x.sin();
    }
    (e, de, dde)
}

fn wrap_pi(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(TAU) - std::f64::consts::PI
}

/// The reports recorded at one tick, encoded by the node's codec (DBC
/// 3.4): its layout is checked against the DBC file itself
/// (`tests/dbc_layout.rs`) and against `cantools`, and the demo recording
/// is read back by `rosbags` in the tests.
fn encode(msg: Message) -> CanFrame {
    Codec::new(DbcVersion::V3_4).encode(&msg, &mut EncodeStats::default())
}

/// The reports recorded at one 10 ms tick of the demo (PACMod disabled:
/// the human drives; OUTPUT_VALUE = the measured wheel = the human's).
pub fn recorded_reports(st: &DriveState) -> [CanFrame; 3] {
    reports(st.wheel_angle_rad, st.speed_m_s)
}

/// The reports of a human drive at one 10 ms tick: GLOBAL_RPT (disabled),
/// STEERING_RPT (MANUAL_INPUT = OUTPUT_VALUE = the human's wheel, rad),
/// VEHICLE_SPEED_RPT.
pub fn reports(wheel_rad: f64, speed_m_s: f64) -> [CanFrame; 3] {
    [
        encode(Message::GlobalRpt(GlobalRpt::default())),
        encode(Message::SteeringRpt(SteeringRpt {
            manual_input_rad: wheel_rad,
            output_value_rad: wheel_rad,
            ..SteeringRpt::default()
        })),
        encode(Message::VehicleSpeedRpt(VehicleSpeedRpt {
            speed_m_s,
            valid: true,
        })),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn speed_integrates_to_distance() {
        let d = DemoDrive::new(0, 100.0);
        let (mut s, dt) = (0.0, 1e-4);
        for i in 0..60_000 {
            s += d.state_at((i as f64 * dt * 1e9) as u64).speed_m_s * dt;
        }
        let s6 = d.state_at(6 * S).s_m;
        assert!((s - s6).abs() < 0.01, "{s} vs {s6}");
        let v = d.state_at(3 * S).speed_m_s;
        assert!((8.0..=10.0).contains(&v), "{v}");
    }

    #[test]
    fn poses_follow_the_wheel_angle() {
        // the map-frame path's curvature (from finite differences of the
        // poses) matches the curvature implied by the recorded wheel angle
        let d = DemoDrive::new(0, 100.0);
        for t_ms in [500u64, 1700, 2500, 3200] {
            let a = d.state_at(t_ms * 1_000_000 - 20_000_000);
            let b = d.state_at(t_ms * 1_000_000 + 20_000_000);
            let ds = ((b.x_m - a.x_m).powi(2) + (b.y_m - a.y_m).powi(2)).sqrt();
            let k_poses = wrap_pi(b.yaw_rad - a.yaw_rad) / ds;
            let mid = d.state_at(t_ms * 1_000_000);
            let k_wheel = (mid.wheel_angle_rad / STEERING_RATIO).tan() / WHEELBASE_M;
            assert!(
                (k_poses - k_wheel).abs() < 2e-3,
                "t {t_ms}: {k_poses} vs {k_wheel}"
            );
        }
        // straight, then left (positive), then right (negative)
        assert!(d.state_at(S / 2).wheel_angle_rad.abs() < 0.2);
        assert!(d.state_at(1_800_000_000).wheel_angle_rad > 0.6);
        assert!(d.state_at(3_200_000_000).wheel_angle_rad < -0.5);
    }

    #[test]
    fn reports_carry_the_drive_as_the_car_would() {
        let st = DemoDrive::new(0, 100.0).state_at(1_800_000_000);
        let codec = Codec::new(DbcVersion::V3_4);
        let [g, steer, speed] = recorded_reports(&st).map(|f| codec.decode(&f).unwrap());
        assert_eq!(g, Message::GlobalRpt(GlobalRpt::default()));
        let Message::SteeringRpt(r) = steer else {
            panic!("{steer:?}")
        };
        assert!((r.manual_input_rad - st.wheel_angle_rad).abs() <= 0.0005);
        assert_eq!(r.manual_input_rad, r.output_value_rad);
        assert!(!r.status.enabled);
        let Message::VehicleSpeedRpt(v) = speed else {
            panic!("{speed:?}")
        };
        assert!((v.speed_m_s - st.speed_m_s).abs() <= 0.005 && v.valid);
    }
}
