//! `e2e-steer trajectory extract` on rosbag2 recordings written by the PyPI
//! `rosbags` package (tools/write_bag.py; MCAP and sqlite3): poses plus
//! VEHICLE_SPEED_RPT frames encoded by `cantools` from the PACMod DBC, or a
//! Float64 speed topic. Compared with the analytic drive the recording was
//! made from. Needs Python with rosbags and cantools: env E2E_STEER_PYTHON.

mod bag_common;

use bag_common::{root, write_bag, Rng};
use e2e_steer::speed::Trajectory;
use serde_json::{json, Value};
use std::collections::HashMap;
use std::f64::consts::PI;
use std::path::Path;
use std::process::Command;

const T0_NS: u64 = 1_700_000_000_000_000_000;
const DURATION_S: f64 = 40.0;
const MS: u64 = 1_000_000;
const POSE: &str = "/current_pose";
const CAN: &str = "/pacmod/can_rx";
const SPEED: &str = "/vehicle/speed";

/// True speed (m/s): from rest up to a varying cruise.
fn speed(t: f64) -> f64 {
    t.clamp(0.0, 6.0) / 6.0 * (7.0 + 3.0 * (2.0 * PI * t / 15.0).sin())
}

fn yaw(t: f64) -> f64 {
    0.6 * (2.0 * PI * t / 25.0).sin()
}

/// Pose (x, y, yaw) every 1 ms, by integrating speed and yaw.
fn integrate() -> Vec<(f64, f64, f64)> {
    let dt = 0.001;
    let (mut x, mut y) = (0.0, 0.0);
    (0..=(DURATION_S / dt).round() as usize)
        .map(|k| {
            let t = k as f64 * dt;
            let pose = (x, y, yaw(t));
            x += speed(t) * yaw(t).cos() * dt;
            y += speed(t) * yaw(t).sin() * dt;
            pose
        })
        .collect()
}

/// Writes the same 40 s drive into `dir/bags/mcap` and `dir/bags/sqlite3`:
/// `/current_pose` (PoseStamped, 20 Hz, map frame), `/pacmod/can_rx`
/// (can_msgs/Frame at 30 Hz per id: VEHICLE_SPEED_RPT encoded by cantools
/// from the DBC, VALID = 1 except for 0.3 s, GLOBAL_RPT and STEERING_RPT
/// frames, and one remote frame the extractor must skip) and, in the MCAP
/// bag only, `/vehicle/speed` (Float64, 10 Hz, the same speed). Header
/// stamps are the sample times; log times are stamp + 1..5 ms. Returns per
/// pose stamp the true (x, y, yaw, speed).
fn write_bags(dir: &Path) -> HashMap<u64, [f64; 4]> {
    let mut rng = Rng::new(5);
    let poses = integrate();
    let mut msgs: Vec<Value> = Vec::new();
    let mut expected = HashMap::new();
    for i in 0..(DURATION_S * 20.0) as u64 {
        let stamp = T0_NS + i * 50 * MS;
        let t = i as f64 * 0.05;
        let (x, y, th) = poses[(t * 1000.0).round() as usize];
        msgs.push(
            json!({"topic": POSE, "type": "geometry_msgs/msg/PoseStamped",
            "log_ns": stamp + rng.range(MS, 5 * MS), "stamp_ns": stamp, "x": x, "y": y, "yaw": th}),
        );
        expected.insert(stamp, [x, y, th, speed(t)]);
    }
    let can = |stamp: u64, log: u64, frame: Value| {
        let mut m =
            json!({"topic": CAN, "type": "can_msgs/msg/Frame", "log_ns": log, "stamp_ns": stamp});
        m.as_object_mut()
            .unwrap()
            .extend(frame.as_object().unwrap().clone());
        m
    };
    for i in 0..(DURATION_S * 30.0) as u64 {
        let stamp = T0_NS + i * 33_333_333 + 7 * MS;
        let t = (stamp - T0_NS) as f64 * 1e-9;
        let valid = !(20.0..20.3).contains(&t);
        let v = if valid { speed(t) } else { 99.0 }; // an invalid report carries garbage
        let signals = json!({"VEHICLE_SPEED": (v * 100.0).round() / 100.0,
                             "VEHICLE_SPEED_VALID": u8::from(valid)});
        let log = stamp + rng.range(MS, 5 * MS);
        msgs.push(can(
            stamp,
            log,
            json!({"dbc": {"message": "VEHICLE_SPEED_RPT", "signals": signals}}),
        ));
        msgs.push(can(
            stamp,
            stamp + 2 * MS,
            json!({"dbc": {"message": "GLOBAL_RPT"}}),
        ));
        msgs.push(can(
            stamp,
            stamp + 3 * MS,
            json!({"dbc": {"message": "STEERING_RPT"}}),
        ));
    }
    let rtr = T0_NS + 10_500 * MS;
    msgs.push(can(
        rtr,
        rtr,
        json!({"id": 0x400, "rtr": true, "data": [0, 0, 0, 0, 0, 0, 0, 0]}),
    ));
    for i in 0..(DURATION_S * 10.0) as u64 {
        let stamp = T0_NS + i * 100 * MS + 11 * MS;
        msgs.push(
            json!({"topic": SPEED, "type": "std_msgs/msg/Float64", "log_ns": stamp,
            "data": speed((stamp - T0_NS) as f64 * 1e-9)}),
        );
    }
    let spec = json!({
        "version": 8,
        "dbc": root().join("tests/data/as_pacmod_v3.4.0.dbc"),
        "order": "log_time",
        "messages": msgs,
        "bags": {"mcap": {"storage": "mcap"},
                 "sqlite3": {"storage": "sqlite3", "exclude_topics": [SPEED]}},
    });
    let report = write_bag(&spec, &dir.join("bags"));
    assert_eq!(
        report.bags["sqlite3"].file_messages[0].len(),
        800 + 3 * 1200 + 1
    );
    expected
}

fn extract(bag: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let res = Command::new(env!("CARGO_BIN_EXE_e2e-steer"))
        .args(["trajectory", "extract"])
        .arg(bag)
        .arg("-o")
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    assert!(
        res.status.success(),
        "extract failed: {}",
        String::from_utf8_lossy(&res.stderr)
    );
    serde_json::from_slice(&res.stdout).unwrap()
}

fn compare(traj: &Trajectory, exp: &HashMap<u64, [f64; 4]>, speed_tol: f64) -> f64 {
    let mut max_err = 0.0f64;
    for p in traj.points() {
        let t = p.t_ns.expect("extracted point without time");
        let e = exp
            .get(&t)
            .unwrap_or_else(|| panic!("no pose at {t} in the drive"));
        assert!(
            (p.x_m - e[0]).abs() < 2e-4 && (p.y_m - e[1]).abs() < 2e-4,
            "{p:?} vs {e:?}"
        );
        assert!((p.yaw_rad - e[2]).abs() < 2e-6, "{p:?} vs {e:?}");
        max_err = max_err.max((p.speed_m_s - e[3]).abs());
    }
    assert!(
        max_err <= speed_tol,
        "speed error {max_err} m/s > {speed_tol}"
    );
    max_err
}

#[test]
fn extracts_from_mcap_and_sqlite3_can_frames_and_from_a_speed_topic() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let exp = write_bags(dir);
    let mut first: Option<Vec<_>> = None;
    for storage in ["mcap", "sqlite3"] {
        let out = dir.join(format!("{storage}.csv"));
        let report = extract(&dir.join("bags").join(storage), &out, &[]);
        assert_eq!(report["poses"], 800);
        assert_eq!(report["invalid_speed_reports"], 9, "{report}");
        let traj = Trajectory::from_csv_path(&out, 10).unwrap();
        // All poses but the first (before the first speed report) are kept.
        assert_eq!(traj.len(), 799, "{report}");
        // 0.01 m/s quantisation + linear interpolation over 33 ms.
        let err = compare(&traj, &exp, 0.02);
        eprintln!(
            "{storage}: max speed error {err:.4} m/s over {} points",
            traj.len()
        );
        match &first {
            None => first = Some(traj.points().to_vec()),
            Some(f) => assert_eq!(f.as_slice(), traj.points(), "MCAP and sqlite3 differ"),
        }
    }
    let out = dir.join("topic.csv");
    let report = extract(
        &dir.join("bags/mcap"),
        &out,
        &["--speed-topic", "/vehicle/speed"],
    );
    let traj = Trajectory::from_csv_path(&out, 10).unwrap();
    assert!(traj.len() >= 797, "{report}");
    let err = compare(&traj, &exp, 0.02);
    eprintln!("speed topic: max speed error {err:.4} m/s");
    // A tight gap limit drops the poses inside the 0.3 s of invalid reports.
    let out = dir.join("gap.csv");
    let report = extract(&dir.join("bags/sqlite3"), &out, &["--max-gap-s", "0.1"]);
    let dropped = report["dropped_no_speed"].as_u64().unwrap();
    assert!((6..=9).contains(&dropped), "{report}");
}

#[test]
fn extract_names_a_missing_topic() {
    let tmp = tempfile::tempdir().unwrap();
    write_bags(tmp.path());
    let res = Command::new(env!("CARGO_BIN_EXE_e2e-steer"))
        .args(["trajectory", "extract"])
        .arg(tmp.path().join("bags/mcap"))
        .args(["-o", "/dev/null", "--can-topic", "/can/missing"])
        .output()
        .unwrap();
    assert!(!res.status.success());
    let err = String::from_utf8_lossy(&res.stderr);
    assert!(
        err.contains("/can/missing") && err.contains("/pacmod/can_rx"),
        "{err}"
    );
}
