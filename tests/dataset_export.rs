//! `e2e-steer dataset export` on a recording written by an independent
//! writer (`tools/write_bag.py`, the PyPI `rosbags` package), checked by an
//! independent reader (`tools/train/e2e_dataset.py check`, numpy) and
//! against OpenCV's pre-processing (`tools/cv2_preprocess.py`):
//! - the images are exactly the model input the node computes, as uint8;
//! - labels are the human's wheel angle (STEERING_RPT, or a stream's own
//!   Float64 label topic) at the frame stamp, speed from VEHICLE_SPEED_RPT;
//! - a missing frame, a corrupt frame and a frame without a label each end
//!   a sequence; a recovery camera's frames are sequences of their own with
//!   their offset and heading;
//! - the recording's self-description (custom_data) reaches meta.json.

mod bag_common;

use bag_common::{python, root, write_bag};
use serde_json::{json, Value};
use std::path::Path;
use std::process::Command;

const T0_NS: u64 = 1_700_000_000_000_000_000;
const MS: u64 = 1_000_000;
const FRAME_NS: u64 = 33_333_333;
const FRAMES: [&str; 4] = ["straight", "left_curve", "right_curve", "shadows"];

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_e2e-steer"))
}

/// The human's wheel angle at `t_ns` (what STEERING_RPT carries, at 1 mrad).
fn wheel(t_ns: u64) -> f64 {
    let t = (t_ns - T0_NS) as f64 * 1e-9;
    (0.4 * (1.3 * t).sin() * 1000.0).round() / 1000.0
}

fn frame_file(i: u64) -> String {
    format!("{}.jpg", FRAMES[i as usize % FRAMES.len()])
}

/// 40 main camera frames at 30 Hz (frame 20 never recorded, frame 30
/// corrupt), 10 recovery frames at 10 Hz with a Float64 label, PACMod
/// reports at 100 Hz from 5 ms in (so the first frame, at 0, has none).
fn recording(dir: &Path) -> std::path::PathBuf {
    let frames = root().join("tests/data/frames");
    for name in FRAMES {
        std::fs::copy(
            frames.join(format!("{name}.jpg")),
            dir.join(format!("{name}.jpg")),
        )
        .unwrap();
    }
    let mut msgs: Vec<Value> = Vec::new();
    for i in 0..40u64 {
        let t = T0_NS + i * FRAME_NS;
        match i {
            20 => {}
            30 => msgs.push(
                json!({"topic": "/cam", "type": "sensor_msgs/msg/CompressedImage",
                                   "log_ns": t + 3 * MS, "stamp_ns": t, "format": "jpeg",
                                   "hex": "ffd8ffe000104a4649460001"}),
            ),
            _ => msgs.push(
                json!({"topic": "/cam", "type": "sensor_msgs/msg/CompressedImage",
                                  "log_ns": t + 3 * MS, "stamp_ns": t, "format": "jpeg",
                                  "file": frame_file(i)}),
            ),
        }
    }
    for i in 0..10u64 {
        let t = T0_NS + 40 * MS + i * 100 * MS;
        msgs.push(
            json!({"topic": "/cam_r", "type": "sensor_msgs/msg/CompressedImage",
                         "log_ns": t + 3 * MS, "stamp_ns": t, "format": "jpeg",
                         "file": frame_file(i + 1)}),
        );
        msgs.push(
            json!({"topic": "/cam_r/steer", "type": "std_msgs/msg/Float64",
                         "log_ns": t - 10 * MS, "data": -0.25 - 0.01 * i as f64}),
        );
        msgs.push(
            json!({"topic": "/cam_r/steer", "type": "std_msgs/msg/Float64",
                         "log_ns": t + 10 * MS, "data": -0.25 - 0.01 * i as f64}),
        );
    }
    for i in 0..140u64 {
        let t = T0_NS + 5 * MS + i * 10 * MS;
        msgs.push(json!({"topic": "/pacmod/can_rx", "type": "can_msgs/msg/Frame", "log_ns": t,
                         "dbc": {"message": "STEERING_RPT", "signals": {"MANUAL_INPUT": wheel(t)}}}));
        msgs.push(
            json!({"topic": "/pacmod/can_rx", "type": "can_msgs/msg/Frame", "log_ns": t + MS,
                         "dbc": {"message": "VEHICLE_SPEED_RPT",
                                 "signals": {"VEHICLE_SPEED": 7.5, "VEHICLE_SPEED_VALID": 1}}}),
        );
    }
    let info = json!({
        "track_id": "t07", "style": "gravel", "direction": "backward", "split": "val",
        "cameras": [
            {"topic": "/cam"},
            {"topic": "/cam_r", "label_topic": "/cam_r/steer", "offset_m": 0.6, "heading_rad": -0.05}
        ]
    });
    let spec = json!({
        "dbc": root().join("tests/data/as_pacmod_v3.4.0.dbc"),
        "order": "log_time",
        "custom_data": {"e2e_steer.dataset": info.to_string()},
        "messages": msgs,
    });
    let bag = dir.join("track07-backward");
    write_bag(&spec, &bag);
    bag
}

fn run_export(bag: &Path, out: &Path) {
    let res = bin()
        .args(["dataset", "export"])
        .arg(bag)
        .arg("--out")
        .arg(out)
        .args(["--shard-rows", "16", "--threads", "2"])
        .output()
        .unwrap();
    assert!(
        res.status.success(),
        "export failed: {}\n{}",
        String::from_utf8_lossy(&res.stdout),
        String::from_utf8_lossy(&res.stderr)
    );
}

fn index(out: &Path) -> Vec<csv::StringRecord> {
    let mut r = csv::Reader::from_path(out.join("index.csv")).unwrap();
    r.records().map(Result::unwrap).collect()
}

/// Row `sample` of the shards (header 128 bytes, 16 rows per shard).
fn pixels(out: &Path, shard: usize, row: usize) -> Vec<u8> {
    let bytes = std::fs::read(out.join(format!("images-{shard:05}.npy"))).unwrap();
    let n = 68 * 264 * 3;
    bytes[128 + row * n..128 + (row + 1) * n].to_vec()
}

#[test]
fn export_gives_the_node_s_input_labels_and_sequences() {
    let tmp = tempfile::tempdir().unwrap();
    let bag = recording(tmp.path());
    let out = tmp.path().join("ds");
    run_export(&bag, &out);

    // The independent reader accepts it.
    let check = Command::new(python())
        .arg(root().join("tools/train/e2e_dataset.py"))
        .arg("check")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        check.status.success(),
        "{}{}",
        String::from_utf8_lossy(&check.stdout),
        String::from_utf8_lossy(&check.stderr)
    );
    let summary: Value = serde_json::from_slice(&check.stdout).unwrap();
    assert_eq!(summary["ok"], true);

    let rows = index(&out);
    // main: 40 frames - 1 never recorded - 1 corrupt - 1 without a label; recovery: 10
    assert_eq!(rows.len(), 37 + 10);
    let col = |r: &csv::StringRecord, i: usize| r.get(i).unwrap().to_string();
    let main: Vec<&csv::StringRecord> = rows.iter().filter(|r| col(r, 9).is_empty()).collect();
    let recovery: Vec<&csv::StringRecord> = rows.iter().filter(|r| !col(r, 9).is_empty()).collect();
    assert_eq!((main.len(), recovery.len()), (37, 10));
    // Sequences of the main camera: 1..=19, 21..=29, 31..=39.
    let frame_of = |r: &csv::StringRecord| (col(r, 6).parse::<u64>().unwrap() - T0_NS) / FRAME_NS;
    let mut runs: Vec<Vec<u64>> = Vec::new();
    let mut last_seq = None;
    for r in &main {
        let seq = col(r, 4);
        if last_seq.as_ref() != Some(&seq) {
            runs.push(Vec::new());
            assert_eq!(col(r, 5), "0");
        }
        runs.last_mut().unwrap().push(frame_of(r));
        last_seq = Some(seq);
    }
    let want: Vec<Vec<u64>> = vec![(1..=19).collect(), (21..=29).collect(), (31..=39).collect()];
    assert_eq!(runs, want);
    // Labels: STEERING_RPT at the stamp (interpolated between 100 Hz reports).
    for r in &main {
        let stamp: u64 = col(r, 6).parse().unwrap();
        let label: f64 = col(r, 7).parse().unwrap();
        assert!(
            (label - wheel(stamp)).abs() < 0.003,
            "{stamp}: {label} vs {}",
            wheel(stamp)
        );
        assert_eq!(col(r, 8).parse::<f64>().unwrap(), 7.5);
    }
    // The recovery stream: its own label topic, offset, heading, one sequence.
    for (k, r) in recovery.iter().enumerate() {
        let label: f64 = col(r, 7).parse().unwrap();
        assert!((label - (-0.25 - 0.01 * k as f64)).abs() < 1e-12, "{label}");
        assert_eq!(col(r, 9).parse::<f64>().unwrap(), 0.6);
        assert_eq!(col(r, 10).parse::<f64>().unwrap(), -0.05);
        assert_eq!(col(r, 4), col(recovery[0], 4));
        assert_ne!(col(r, 4), col(main[0], 4));
    }
    // meta.json: the recording's description, the shards.
    let meta: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta.json")).unwrap()).unwrap();
    let rec = &meta["recordings"][0];
    assert_eq!(rec["name"], "track07-backward");
    assert_eq!(
        (rec["track_id"].as_str(), rec["style"].as_str()),
        (Some("t07"), Some("gravel"))
    );
    assert_eq!(
        (rec["direction"].as_str(), rec["split"].as_str()),
        (Some("backward"), Some("val"))
    );
    assert_eq!(meta["samples"], 47);
    assert_eq!(meta["shards"].as_array().unwrap().len(), 3);

    // Pixels: OpenCV's pre-processing of the same JPEGs, as uint8.
    let files: Vec<String> = main
        .iter()
        .take(4)
        .map(|r| frame_file(frame_of(r)))
        .collect();
    let reference = tmp.path().join("ref.f32");
    let mut cmd = Command::new(python());
    cmd.arg(root().join("tools/cv2_preprocess.py"))
        .arg("--out")
        .arg(&reference);
    for f in &files {
        cmd.arg(tmp.path().join(f));
    }
    let res = cmd.output().unwrap();
    assert!(
        res.status.success(),
        "{}",
        String::from_utf8_lossy(&res.stderr)
    );
    let floats: Vec<f32> = std::fs::read(&reference)
        .unwrap()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    let plane = 68 * 264;
    for (k, r) in main.iter().take(4).enumerate() {
        let shard: usize = col(r, 1).parse().unwrap();
        let row: usize = col(r, 2).parse().unwrap();
        let ours = pixels(&out, shard, row);
        let nchw = &floats[k * 3 * plane..(k + 1) * 3 * plane];
        let mut differ = 0;
        for i in 0..plane {
            for c in 0..3 {
                let want = (nchw[c * plane + i] * 255.0).round() as u8;
                differ += usize::from(ours[i * 3 + c] != want);
            }
        }
        assert_eq!(
            differ, 0,
            "{}: {differ} values differ from OpenCV",
            files[k]
        );
    }
}

#[test]
fn bad_input_is_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    // no such recording
    let res = bin()
        .args(["dataset", "export", "no-such-bag", "--out"])
        .arg(tmp.path().join("x"))
        .output()
        .unwrap();
    assert!(!res.status.success());
    assert!(String::from_utf8_lossy(&res.stderr).contains("no-such-bag"));
    // an existing output folder is never overwritten
    let res = bin()
        .args(["dataset", "export"])
        .arg(root().join("tests/data/demo"))
        .arg("--out")
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(!res.status.success());
    assert!(
        String::from_utf8_lossy(&res.stderr).contains("exists"),
        "{}",
        String::from_utf8_lossy(&res.stderr)
    );
    // a camera topic the recording does not have
    let res = bin()
        .args(["dataset", "export"])
        .arg(root().join("tests/data/demo"))
        .args(["--camera-topic", "/nope", "--out"])
        .arg(tmp.path().join("y"))
        .output()
        .unwrap();
    assert!(!res.status.success());
    assert!(String::from_utf8_lossy(&res.stderr).contains("no camera topic /nope"));
}
