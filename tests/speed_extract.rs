//! `e2e-steer trajectory extract` on rosbag2 recordings written by the PyPI
//! `rosbags` package (MCAP and sqlite3): poses plus VEHICLE_SPEED_RPT frames
//! encoded by `cantools` from the PACMod DBC, or a Float64 speed topic.
//! Compared with the analytic drive the generator wrote to expected.csv.
//! Needs Python with rosbags and cantools: env E2E_STEER_PYTHON.

use e2e_steer::speed::Trajectory;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn python() -> PathBuf {
    match std::env::var_os("E2E_STEER_PYTHON") {
        Some(p) => PathBuf::from(p),
        None => panic!(
            "E2E_STEER_PYTHON is not set: this test needs a Python with rosbags and cantools \
             (e.g. E2E_STEER_PYTHON=/work/venv/bin/python or .venv/bin/python)"
        ),
    }
}

fn write_bags(dir: &Path) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(python())
        .arg(root.join("tools/write_drive_bag.py"))
        .arg(dir)
        .arg(root.join("tests/data/as_pacmod_v3.4.0.dbc"))
        .output()
        .expect("cannot run E2E_STEER_PYTHON");
    assert!(
        out.status.success(),
        "write_drive_bag.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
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

/// t_ns -> (x, y, yaw, true speed).
fn expected(dir: &Path) -> HashMap<u64, [f64; 4]> {
    let mut rdr = csv::Reader::from_path(dir.join("expected.csv")).unwrap();
    rdr.records()
        .map(|r| {
            let r = r.unwrap();
            let f = |i: usize| r[i].parse::<f64>().unwrap();
            (r[0].parse::<u64>().unwrap(), [f(1), f(2), f(3), f(4)])
        })
        .collect()
}

fn compare(traj: &Trajectory, exp: &HashMap<u64, [f64; 4]>, speed_tol: f64) -> f64 {
    let mut max_err = 0.0f64;
    for p in traj.points() {
        let t = p.t_ns.expect("extracted point without time");
        let e = exp
            .get(&t)
            .unwrap_or_else(|| panic!("no pose at {t} in expected.csv"));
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
    write_bags(dir);
    let exp = expected(dir);
    let mut first: Option<Vec<_>> = None;
    for storage in ["mcap", "sqlite3"] {
        let out = dir.join(format!("{storage}.csv"));
        let report = extract(&dir.join(storage), &out, &[]);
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
        &dir.join("mcap"),
        &out,
        &["--speed-topic", "/vehicle/speed"],
    );
    let traj = Trajectory::from_csv_path(&out, 10).unwrap();
    assert!(traj.len() >= 797, "{report}");
    let err = compare(&traj, &exp, 0.02);
    eprintln!("speed topic: max speed error {err:.4} m/s");
    // A tight gap limit drops the poses inside the 0.3 s of invalid reports.
    let out = dir.join("gap.csv");
    let report = extract(&dir.join("sqlite3"), &out, &["--max-gap-s", "0.1"]);
    let dropped = report["dropped_no_speed"].as_u64().unwrap();
    assert!((6..=9).contains(&dropped), "{report}");
}

#[test]
fn extract_names_a_missing_topic() {
    let tmp = tempfile::tempdir().unwrap();
    write_bags(tmp.path());
    let res = Command::new(env!("CARGO_BIN_EXE_e2e-steer"))
        .args(["trajectory", "extract"])
        .arg(tmp.path().join("mcap"))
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
