//! `e2e-steer infer`: one JSON line per image, and the restart-marker band
//! decode seen from the command line. A sample frame rewritten losslessly
//! with restart markers (same DCT coefficients, so the same pixels) gives
//! the same angle, and reports the band of rows it decoded.

use std::path::Path;
use std::process::Command;

use e2e_steer::camera::restart::with_restart_rows;

#[test]
fn infer_reports_the_angle_and_the_restart_band() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let plain = root.join("tests/data/frames/left_curve.jpg");
    let rst = dir.path().join("left_curve_rst.jpg");
    let bytes = std::fs::read(&plain).unwrap();
    std::fs::write(&rst, with_restart_rows(&bytes, 1).unwrap()).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_e2e-steer"))
        .arg("infer")
        .arg("--params")
        .arg(root.join("launch-configs/infer-ebm.yaml"))
        .arg(&plain)
        .arg(&rst)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0]["jpeg_restart_band"], serde_json::Value::Null);
    assert_eq!(lines[1]["jpeg_restart_band"], serde_json::json!([496, 880]));
    let angle = |l: &serde_json::Value| l["angle_rad"].as_f64().unwrap();
    assert!(angle(&lines[0]).is_finite());
    assert_eq!(angle(&lines[0]), angle(&lines[1]), "{lines:?}");
}
