//! The replay engine against rosbag2 recordings written by the PyPI
//! `rosbags` package (tools/write_bag.py, from specs built here) and the
//! committed demo: frame drop accounting (not newest / stale), ground-truth
//! alignment, the CAN frames the node would have sent, metrics against numpy
//! (tools/check_replay_metrics.py), determinism and the regression
//! references of the demo (tests/data/demo/expected, updated on purpose by
//! scripts/update-replay-refs.sh).
//!
//! Needs Python with `rosbags`, numpy and opencv: set E2E_STEER_PYTHON
//! (e.g. .venv/bin/python, from scripts/setup-venv.sh).

mod bag_common;

use bag_common::{python, root, write_bag};
use e2e_steer::bag::BagReader;
use e2e_steer::can::CanFrame;
use e2e_steer::config::Params;
use e2e_steer::pacmod::{
    Codec, DbcVersion, EncodeStats, GlobalRpt, Message, SteeringRpt, VehicleSpeedRpt,
};
use e2e_steer::replay::outputs::write_outputs;
use e2e_steer::replay::{
    replay_bag, EngineOptions, FrameStatus, PerceptionHalves, ReplayOutput, ReplaySlice, Topics,
};
use serde_json::{json, Value};
use std::path::Path;
use std::process::Command;
use std::sync::OnceLock;

const MS: u64 = 1_000_000;
const T0: u64 = 1_700_000_100_000_000_000;
const CAM: &str = "/interfacea/link2/image/compressed";
const CAN: &str = "/pacmod/can_rx";
const POSE: &str = "/current_pose";
const FRAME_PERIOD_NS: u64 = 33_333_333;
const N_FRAMES: u64 = 36;
/// Frames whose header stamp is 250 ms older than their arrival.
const OLD_STAMPS: std::ops::Range<u64> = 20..24;
const CAMERA_DELAY_NS: u64 = 5 * MS;
const CAN_DELAY_NS: u64 = 300_000;

fn run_python(args: &[&Path]) -> String {
    let out = Command::new(python())
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("running {:?}: {e}", python()));
    assert!(
        out.status.success(),
        "{:?} {:?} failed:\n{}",
        python(),
        args,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn can_msg(frame: CanFrame, stamp_ns: u64) -> Value {
    json!({"topic": CAN, "type": "can_msgs/msg/Frame", "log_ns": stamp_ns + CAN_DELAY_NS,
           "stamp_ns": stamp_ns, "id": frame.id, "dlc": frame.len, "data": frame.data.to_vec()})
}

/// The human's wheel angle in the synthetic recording, rad.
fn wheel_rad(t_ns: u64) -> f64 {
    let t = t_ns.saturating_sub(T0) as f64 * 1e-9;
    0.3 * (2.0 * std::f64::consts::PI * 0.5 * t).sin()
}

struct Synthetic {
    dir: tempfile::TempDir,
    /// (stamp, log) per camera frame.
    frames: Vec<(u64, u64)>,
    /// (log time, decoded MANUAL_INPUT) of the recorded STEERING_RPT.
    truth: Vec<(u64, f64)>,
}

/// 36 camera frames at 30 Hz (sample JPEGs, cycled), four of them with
/// header stamps 250 ms old; PACMod reports (disabled) at 50 Hz from 60 ms
/// before the first frame to 250 ms after the last; poses at 10 Hz.
fn synthetic() -> &'static Synthetic {
    static S: OnceLock<Synthetic> = OnceLock::new();
    S.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let jpgs = ["straight.jpg", "left_curve.jpg", "right_curve.jpg", "shadows.jpg"];
        for j in jpgs {
            std::fs::copy(root().join("tests/data/frames").join(j), dir.path().join(j)).unwrap();
        }
        let codec = Codec::new(DbcVersion::V3_4);
        let mut st = EncodeStats::default();
        let mut msgs = Vec::new();
        let mut frames = Vec::new();
        let mut truth = Vec::new();
        for i in 0..N_FRAMES {
            let log = T0 + i * FRAME_PERIOD_NS + CAMERA_DELAY_NS;
            let stamp = if OLD_STAMPS.contains(&i) {
                log - 250 * MS
            } else {
                log - CAMERA_DELAY_NS
            };
            frames.push((stamp, log));
            msgs.push(json!({"topic": CAM, "type": "sensor_msgs/msg/CompressedImage",
                "log_ns": log, "stamp_ns": stamp, "format": "jpeg", "file": jpgs[(i % 4) as usize]}));
        }
        let last_frame_log = frames.last().unwrap().1;
        let mut t = T0 - 60 * MS;
        while t <= last_frame_log + 250 * MS {
            let g = codec.encode(&Message::GlobalRpt(GlobalRpt::default()), &mut st);
            let s = codec.encode(
                &Message::SteeringRpt(SteeringRpt {
                    manual_input_rad: wheel_rad(t),
                    output_value_rad: wheel_rad(t),
                    ..Default::default()
                }),
                &mut st,
            );
            let v = codec.encode(
                &Message::VehicleSpeedRpt(VehicleSpeedRpt {
                    speed_m_s: 5.0,
                    valid: true,
                }),
                &mut st,
            );
            let Ok(Message::SteeringRpt(decoded)) = codec.decode(&s) else {
                panic!("STEERING_RPT does not decode")
            };
            truth.push((t + CAN_DELAY_NS, decoded.manual_input_rad));
            for f in [g, s, v] {
                msgs.push(can_msg(f, t));
            }
            if (t - (T0 - 60 * MS)) % (100 * MS) == 0 {
                msgs.push(json!({"topic": POSE, "type": "geometry_msgs/msg/PoseStamped",
                    "log_ns": t + MS, "stamp_ns": t, "x": 1.0, "y": 2.0, "yaw": 0.5}));
            }
            t += 20 * MS;
        }
        write_bag(
            &json!({"storage": "mcap", "messages": msgs}),
            &dir.path().join("bag"),
        );
        Synthetic {
            dir,
            frames,
            truth,
        }
    })
}

fn params(name: &str) -> Params {
    Params::from_file(
        &root()
            .join("tests/data/replay")
            .join(format!("{name}.yaml")),
    )
    .unwrap()
}

fn replay_threads(
    bag: &Path,
    params: &Params,
    opts: &EngineOptions,
    slice: ReplaySlice,
    threads: usize,
) -> ReplayOutput {
    let reader = BagReader::open(bag).unwrap();
    let perception = PerceptionHalves::from_params(params, threads).unwrap();
    replay_bag(&reader, perception, params, opts, slice, &|| 0, |_, _| {}).unwrap()
}

/// Replays on the timeline thread and with two perception threads, checks
/// that both give the same records and CAN frames, returns one.
fn replay(bag: &Path, params: &Params, opts: &EngineOptions, slice: ReplaySlice) -> ReplayOutput {
    let a = replay_threads(bag, params, opts, slice, 0);
    let b = replay_threads(bag, params, opts, slice, 2);
    assert_eq!(
        a.frames, b.frames,
        "records depend on the perception threads"
    );
    assert_eq!(
        a.can_tx, b.can_tx,
        "CAN frames depend on the perception threads"
    );
    assert_eq!(a.perception, b.perception);
    a
}

fn replay_synthetic() -> &'static ReplayOutput {
    static OUT: OnceLock<ReplayOutput> = OnceLock::new();
    OUT.get_or_init(|| {
        let s = synthetic();
        replay(
            &s.dir.path().join("bag"),
            &params("regression"),
            &EngineOptions::default(),
            ReplaySlice::default(),
        )
    })
}

/// The expected status of every frame, computed in batch from the times
/// alone, by the rule of `node::rate` as documented: the first frame is
/// taken; after a frame is taken, the next is due one period later and a
/// frame is taken on arrival from `period / 8` before that (the schedule
/// then moves on by a period, or to the frame taken if that is later); a
/// taken frame older than the maximum age is stale; a frame not taken is
/// overwritten by the next (not newest), or is still waiting at the end.
fn expected_status(frames: &[(u64, u64)], period: u64, max_age: u64) -> Vec<FrameStatus> {
    let mut due: Option<u64> = None;
    let mut out = Vec::with_capacity(frames.len());
    for &(stamp, log) in frames {
        let taken = due.is_none_or(|d| log + period / 8 >= d);
        if !taken {
            out.push(FrameStatus::NotNewest);
            continue;
        }
        due = Some(due.map_or(log + period, |d| (d + period).max(log)));
        out.push(if log - stamp.min(log) > max_age {
            FrameStatus::Stale
        } else {
            FrameStatus::Used
        });
    }
    if out.last() == Some(&FrameStatus::NotNewest) {
        *out.last_mut().unwrap() = FrameStatus::EndOfReplay;
    }
    out
}

#[test]
fn frames_are_dropped_as_on_the_car_not_newest_and_stale() {
    let s = synthetic();
    let out = replay_synthetic();
    let p = params("regression");
    assert_eq!(out.frames.len() as u64, N_FRAMES);
    let want = expected_status(
        &s.frames,
        p.node.inference_period_ns(),
        p.node.max_frame_age_ns(),
    );
    let got: Vec<FrameStatus> = out.frames.iter().map(|f| f.status).collect();
    assert_eq!(got, want);
    let count = |st: FrameStatus| got.iter().filter(|&&g| g == st).count();
    // 36 frames at 30 Hz over 1.2 s at 12 Hz: 15 ticks take a frame.
    assert_eq!(count(FrameStatus::Used) + count(FrameStatus::Stale), 15);
    assert!(count(FrameStatus::Stale) >= 1, "{got:?}");
    assert_eq!(count(FrameStatus::NotNewest), 21);
    assert!(OLD_STAMPS
        .clone()
        .all(|i| got[i as usize] != FrameStatus::Used));
    assert_eq!(out.slot.received, N_FRAMES);
    assert_eq!(out.slot.not_newest, 21);
    assert_eq!(
        out.perception.dropped_stale as usize,
        count(FrameStatus::Stale)
    );
    assert_eq!(out.perception.estimates as usize, count(FrameStatus::Used));
    for f in &out.frames {
        match f.status {
            FrameStatus::Used => {
                assert!(f.model_angle_rad.is_some_and(f64::is_finite));
                assert!(f.setpoint_rad.is_some(), "a used frame becomes a setpoint");
                assert!(f.age_ns.unwrap() <= p.node.max_frame_age_ns());
            }
            _ => assert!(f.model_angle_rad.is_none() && f.setpoint_rad.is_none()),
        }
    }
}

#[test]
fn ground_truth_is_the_recorded_manual_input_interpolated_at_the_stamp() {
    let s = synthetic();
    let out = replay_synthetic();
    for f in &out.frames {
        // independent: the bracketing samples by linear search
        let after = s.truth.iter().position(|&(t, _)| t > f.stamp_ns);
        let want = match after {
            Some(0) => None,
            Some(j) => {
                let ((t0, v0), (t1, v1)) = (s.truth[j - 1], s.truth[j]);
                Some(v0 + (v1 - v0) * (f.stamp_ns - t0) as f64 / (t1 - t0) as f64)
            }
            None => s.truth.last().map(|t| t.1),
        };
        match (f.ground_truth_rad, want) {
            (Some(g), Some(w)) => assert!((g - w).abs() < 1e-9, "{g} vs {w}"),
            (g, w) => assert_eq!(g, w),
        }
        assert_eq!(f.recorded_engaged, Some(false));
        assert!((f.speed_m_s.unwrap() - 5.0).abs() < 0.01);
    }
}

#[test]
fn the_node_sends_steering_cmd_with_enable_0_while_the_pacmod_is_disabled() {
    let out = replay_synthetic();
    let codec = Codec::new(DbcVersion::V3_4);
    assert!(!out.can_tx.is_empty());
    let span = out.span_ns();
    // re-sent every 33 ms whatever the model does, plus one per estimate
    let min_frames = (span / (33 * MS)) as usize;
    assert!(
        out.can_tx.len() >= min_frames,
        "{} < {min_frames}",
        out.can_tx.len()
    );
    let mut prev: Option<u64> = None;
    for tx in &out.can_tx {
        match codec.decode(&tx.frame) {
            Ok(Message::SteeringCmd(c)) => {
                assert!(!c.flags.enable, "ENABLE=1 at {}", tx.t_ns);
                assert!(c.position_rad.is_finite());
            }
            other => panic!("unexpected frame {:?} -> {other:?}", tx.frame),
        }
        if let Some(p) = prev {
            assert!(tx.t_ns >= p + MS, "frames closer than 1 ms");
            assert!(tx.t_ns - p <= 34 * MS, "gap of {} ns", tx.t_ns - p);
        }
        prev = Some(tx.t_ns);
    }
    assert!(out
        .can_tx
        .iter()
        .all(|t| t.t_ns >= out.start_ns && t.t_ns <= out.end_ns));
    assert_eq!(out.pacmod.interventions, 0);
}

#[test]
fn metrics_match_numpy_on_the_same_frames_csv() {
    let out = replay_synthetic();
    let dir = tempfile::tempdir().unwrap();
    let written = write_outputs(
        dir.path(),
        out,
        None,
        false,
        params("regression").model.grid(),
        "t",
    )
    .unwrap();
    let np: Value = serde_json::from_str(&run_python(&[
        &root().join("tools/check_replay_metrics.py"),
        dir.path(),
    ]))
    .unwrap();
    let m = &written.metrics;
    let close = |what: &str, ours: Option<f64>, theirs: &Value, tol: f64| {
        let theirs = theirs
            .as_f64()
            .unwrap_or_else(|| panic!("numpy gave no {what}"));
        let ours = ours.unwrap_or_else(|| panic!("no {what} in metrics"));
        assert!(
            (ours - theirs).abs() <= tol * theirs.abs().max(1.0),
            "{what}: ours {ours}, numpy {theirs}"
        );
    };
    assert_eq!(np["frames_total"], json!(m.frames_total));
    assert_eq!(np["frames_used"], json!(m.frames_used));
    for (k, v) in &m.frames_dropped {
        assert_eq!(np["dropped"][k], json!(v), "{k}");
    }
    // frames.csv holds 6 decimals: MAE within 1e-6 rad, whiteness within 1e-4 relative
    close(
        "model MAE",
        m.model_error.mae_rad,
        &np["model_mae_rad"],
        2e-6,
    );
    close(
        "model RMSE",
        m.model_error.rmse_rad,
        &np["model_rmse_rad"],
        2e-6,
    );
    close(
        "commanded MAE",
        m.commanded_error.mae_rad,
        &np["commanded_mae_rad"],
        2e-6,
    );
    close(
        "W_cmd",
        m.whiteness_cmd_deg_s,
        &np["whiteness_cmd_deg_s"],
        1e-4,
    );
    close(
        "W model",
        m.whiteness_model_deg_s,
        &np["whiteness_model_deg_s"],
        1e-4,
    );
    close(
        "W truth",
        m.whiteness_truth_deg_s,
        &np["whiteness_truth_deg_s"],
        1e-4,
    );
    assert!(
        m.whiteness_truth_deg_s.unwrap() > 1.0,
        "the recorded wheel moves"
    );
}

#[test]
fn raw_image_frames_in_sqlite3_give_the_angles_of_the_jpeg_frames() {
    // The same four sample frames as CompressedImage (MCAP) and as OpenCV-decoded
    // bgr8 Image (sqlite3): the pre-processing is bit-exact, so the angles agree.
    let dir = tempfile::tempdir().unwrap();
    let jpgs = [
        "straight.jpg",
        "left_curve.jpg",
        "right_curve.jpg",
        "shadows.jpg",
    ];
    let mut jpeg_msgs = Vec::new();
    let mut raw_msgs = Vec::new();
    for (i, j) in jpgs.iter().enumerate() {
        std::fs::copy(root().join("tests/data/frames").join(j), dir.path().join(j)).unwrap();
        // 100 ms apart: every frame is taken at 12 Hz
        let t = T0 + i as u64 * 100 * MS;
        jpeg_msgs.push(
            json!({"topic": "/cam", "type": "sensor_msgs/msg/CompressedImage",
            "log_ns": t, "stamp_ns": t, "format": "jpeg", "file": j}),
        );
        raw_msgs.push(json!({"topic": "/cam", "type": "sensor_msgs/msg/Image",
            "log_ns": t, "stamp_ns": t, "width": 1920, "height": 1208, "encoding": "bgr8", "file": j}));
    }
    // a pose after the last frame, so that a tick takes it before the recording ends
    let pose = json!({"topic": POSE, "type": "geometry_msgs/msg/PoseStamped",
        "log_ns": T0 + 400 * MS, "stamp_ns": T0 + 400 * MS, "x": 0.0, "y": 0.0, "yaw": 0.0});
    jpeg_msgs.push(pose.clone());
    raw_msgs.push(pose);
    let mut bags = Vec::new();
    for (name, storage, msgs) in [("jpeg", "mcap", jpeg_msgs), ("raw", "sqlite3", raw_msgs)] {
        let bag = dir.path().join(name);
        write_bag(&json!({"storage": storage, "messages": msgs}), &bag);
        bags.push(bag);
    }
    let opts = EngineOptions {
        topics: Topics {
            camera: "/cam".into(),
            ..Topics::default()
        },
        ..EngineOptions::default()
    };
    let p = params("regression");
    let a = replay(&bags[0], &p, &opts, ReplaySlice::default());
    let b = replay(&bags[1], &p, &opts, ReplaySlice::default());
    let angles = |o: &ReplayOutput| {
        o.frames
            .iter()
            .map(|f| f.model_angle_rad)
            .collect::<Vec<_>>()
    };
    assert_eq!(angles(&a).len(), 4);
    assert!(angles(&a).iter().all(Option::is_some), "{:?}", a.frames);
    assert_eq!(angles(&a), angles(&b));
    assert!(
        b.frames.iter().all(|f| f.ground_truth_rad.is_none()),
        "no CAN: no ground truth"
    );
}

fn demo_files(params_name: &str, slice: ReplaySlice) -> Vec<(String, Vec<u8>)> {
    let out = replay(
        &root().join("tests/data/demo"),
        &params(params_name),
        &EngineOptions::default(),
        slice,
    );
    let dir = tempfile::tempdir().unwrap();
    write_outputs(
        dir.path(),
        &out,
        None,
        false,
        params(params_name).model.grid(),
        "demo",
    )
    .unwrap();
    ["frames.csv", "metrics.json", "can_tx.log"]
        .iter()
        .map(|f| (f.to_string(), std::fs::read(dir.path().join(f)).unwrap()))
        .collect()
}

#[test]
fn two_replays_of_the_demo_are_byte_identical() {
    let a = demo_files("regression", ReplaySlice::default());
    let b = demo_files("regression", ReplaySlice::default());
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!(!x.is_empty());
        assert!(x == y, "{name} differs between two replays");
    }
}

/// Numbers agree when within `abs + rel * |want|`: tract picks its matrix
/// kernels by CPU (AVX-512 or AVX2 FMA tiles), so the model's float sums
/// differ across machines in the last bits and the 6-decimal CSV in its
/// last digit. Everything that is not a number must match exactly. (Two
/// replays on one machine are byte-identical: the test above.)
fn numbers_agree(got: f64, want: f64, abs: f64, rel: f64) -> bool {
    (got - want).abs() <= abs + rel * want.abs()
}

fn csv_field_agrees(got: &str, want: &str) -> bool {
    match (got.parse::<f64>(), want.parse::<f64>()) {
        // integers (stamps, sequence numbers, flags) exactly
        _ if !got.contains('.') || !want.contains('.') => got == want,
        (Ok(g), Ok(w)) => numbers_agree(g, w, 2e-6, 1e-6),
        _ => got == want,
    }
}

fn json_agrees(got: &Value, want: &Value) -> bool {
    match (got, want) {
        (Value::Number(g), Value::Number(w)) => match (g.as_f64(), w.as_f64()) {
            (Some(g), Some(w)) => numbers_agree(g, w, 1e-6, 1e-5),
            _ => g == w,
        },
        (Value::Array(g), Value::Array(w)) => {
            g.len() == w.len() && g.iter().zip(w).all(|(a, b)| json_agrees(a, b))
        }
        (Value::Object(g), Value::Object(w)) => {
            g.len() == w.len()
                && g.iter()
                    .all(|(k, a)| w.get(k).is_some_and(|b| json_agrees(a, b)))
        }
        _ => got == want,
    }
}

#[test]
fn the_reference_comparison_tolerates_only_last_digit_float_differences() {
    assert!(csv_field_agrees("0.473442", "0.473441"));
    assert!(!csv_field_agrees("0.473452", "0.473441"));
    assert!(!csv_field_agrees(
        "1700000000166666667",
        "1700000000166666666"
    ));
    assert!(!csv_field_agrees("1", "0"));
    assert!(!csv_field_agrees("", "0.1"));
    assert!(json_agrees(
        &json!({"a": [1.0, 2.000001]}),
        &json!({"a": [1.0, 2.0]})
    ));
    assert!(!json_agrees(
        &json!({"a": [1.0, 2.1]}),
        &json!({"a": [1.0, 2.0]})
    ));
    assert!(!json_agrees(&json!({"a": 1, "b": 2}), &json!({"a": 1})));
    assert!(!json_agrees(&json!({"a": "x"}), &json!({"a": "y"})));
}

#[test]
fn demo_matches_the_committed_references() {
    let got = demo_files("regression", ReplaySlice::default());
    let refs = root().join("tests/data/demo/expected");
    let hint = "If the change is intended, run scripts/update-replay-refs.sh and commit the new references.";
    for (name, bytes) in got
        .iter()
        .filter(|(n, _)| n == "frames.csv" || n == "metrics.json")
    {
        let want = std::fs::read(refs.join(name))
            .unwrap_or_else(|e| panic!("{}: {e}", refs.join(name).display()));
        let (g, w) = (
            String::from_utf8_lossy(bytes),
            String::from_utf8_lossy(&want),
        );
        if name == "metrics.json" {
            let (gv, wv): (Value, Value) = (
                serde_json::from_str(&g).expect("metrics.json"),
                serde_json::from_str(&w).expect("expected metrics.json"),
            );
            assert!(
                json_agrees(&gv, &wv),
                "metrics.json differs from tests/data/demo/expected/metrics.json beyond float noise:\n  got:      {g}\n  expected: {w}\n{hint}"
            );
            continue;
        }
        let (gl, wl): (Vec<&str>, Vec<&str>) = (g.lines().collect(), w.lines().collect());
        assert_eq!(gl.len(), wl.len(), "{name}: line count differs. {hint}");
        for (i, (a, b)) in gl.iter().zip(&wl).enumerate() {
            let (fa, fb): (Vec<&str>, Vec<&str>) = (a.split(',').collect(), b.split(',').collect());
            let ok =
                fa.len() == fb.len() && fa.iter().zip(&fb).all(|(x, y)| csv_field_agrees(x, y));
            assert!(
                ok,
                "{name} differs from tests/data/demo/expected/{name} at line {} beyond float noise:\n  got:      {a}\n  expected: {b}\n{hint}",
                i + 1
            );
        }
    }
}

#[test]
fn a_slice_replays_only_its_window() {
    let out = replay(
        &root().join("tests/data/demo"),
        &params("regression"),
        &EngineOptions::default(),
        ReplaySlice {
            start_offset_ns: 1_000 * MS,
            duration_ns: Some(1_000 * MS),
        },
    );
    let reader = BagReader::open(root().join("tests/data/demo")).unwrap();
    let start = reader.start_time_ns() + 1_000 * MS;
    assert_eq!(out.start_ns, start);
    assert_eq!(out.end_ns, start + 1_000 * MS - 1);
    assert!(
        (29..=31).contains(&out.frames.len()),
        "{}",
        out.frames.len()
    );
    assert!(out
        .frames
        .iter()
        .all(|f| f.log_ns >= start && f.log_ns < start + 1_000 * MS));
}
