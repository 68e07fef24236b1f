use super::*;
use std::process::Command;

/// The Python with numpy (and rosbags) the cross-checks run; a missing
/// interpreter fails the test, it never passes silently.
pub(crate) fn python() -> String {
    match std::env::var("E2E_STEER_PYTHON") {
        Ok(p) if !p.is_empty() => p,
        _ => panic!(
            "E2E_STEER_PYTHON is not set: this test checks against numpy/rosbags; \
             set it to a Python with tools/requirements.txt (e.g. .venv/bin/python)"
        ),
    }
}

pub(crate) fn run_python(script: &str, args: &[&str]) -> String {
    let out = Command::new(python())
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("running {}: {e}", python()));
    assert!(
        out.status.success(),
        "python failed: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn rec(stamp_ns: u64) -> FrameRecord {
    FrameRecord {
        stamp_ns,
        ..Default::default()
    }
}

/// A deterministic series: 30 Hz frames, every third dropped as not newest,
/// one decode error, a jittery model, a rate-limited command, a smooth truth,
/// engagement with two autonomous -> manual transitions.
fn series() -> Vec<FrameRecord> {
    (0..200u64)
        .map(|i| {
            let t = 1_700_000_000_000_000_000 + i * 33_333_333 + (i * 7919 % 1000) * 1000;
            let x = i as f64 * 0.05;
            let jitter = ((i * 2_654_435_761) % 1000) as f64 / 1000.0 - 0.5;
            let mut r = rec(t);
            r.ground_truth_rad = Some(0.8 * x.sin());
            r.speed_m_s = Some(9.0 + 0.1 * x);
            r.engaged = Some(!(60..90).contains(&i) && !(150..160).contains(&i));
            if i == 17 {
                r.drop_reason = Some("decode_error");
            } else if i % 3 == 2 {
                r.drop_reason = Some("not_newest");
            } else {
                r.used = true;
                r.model_angle_rad = Some(0.8 * x.sin() + 0.05 * jitter);
                r.commanded_angle_rad = Some(0.8 * (x - 0.1).sin() + 0.01 * jitter);
                r.compute_ns = Some(5_000_000 + (i % 10) * 100_000);
            }
            r
        })
        .collect()
}

#[test]
fn frames_csv_layout_and_determinism() {
    let mut a = rec(5);
    a.used = true;
    a.model_angle_rad = Some(0.123_456_789);
    a.commanded_angle_rad = Some(-0.000_000_1);
    a.ground_truth_rad = Some(-1.5);
    a.engaged = Some(false);
    a.compute_ns = Some(99);
    let mut b = rec(6);
    b.drop_reason = Some("stale");
    let mut out = Vec::new();
    write_frames_csv(&[a.clone(), b.clone()], &mut out).unwrap();
    let text = String::from_utf8(out.clone()).unwrap();
    assert_eq!(
        text,
        "stamp_ns,used,drop_reason,model_angle_rad,commanded_angle_rad,ground_truth_rad,speed_m_s,engaged\n\
         5,1,,0.123457,0.000000,-1.500000,,0\n\
         6,0,stale,,,,,\n"
    );
    // compute time does not reach frames.csv
    a.compute_ns = Some(12345);
    let mut again = Vec::new();
    write_frames_csv(&[a, b], &mut again).unwrap();
    assert_eq!(out, again);
}

#[test]
fn metrics_counts_and_interventions() {
    let s = series();
    let m = Metrics::from_records(&s);
    assert_eq!(m.frames_total, 200);
    let dropped: u64 = m.frames_dropped.values().sum();
    assert_eq!(m.frames_used + dropped, 200);
    assert_eq!(m.frames_dropped.get("decode_error"), Some(&1));
    assert_eq!(m.frames_dropped.get("not_newest"), Some(&65));
    assert_eq!(m.recorded_interventions, Some(2));
    assert_eq!(m.model_error.n, m.frames_used);
    // no engagement data: null, not zero
    let none: Vec<_> = s
        .iter()
        .cloned()
        .map(|mut r| {
            r.engaged = None;
            r
        })
        .collect();
    assert_eq!(Metrics::from_records(&none).recorded_interventions, None);
    assert!(Metrics::from_records(&none)
        .to_json()
        .contains("\"recorded_interventions\": null"));
    // deterministic text, no compute times inside
    let mut s2 = s.clone();
    for r in &mut s2 {
        r.compute_ns = r.compute_ns.map(|c| c * 3);
    }
    assert_eq!(m.to_json(), Metrics::from_records(&s2).to_json());
    let v: serde_json::Value = serde_json::from_str(&m.to_json()).unwrap();
    assert_eq!(v["frames_dropped"], 66);
}

#[test]
fn timing_percentiles() {
    let t = Timing::from_records(&series(), Some(1_000_000_000), Some(6_600_000_000));
    assert_eq!(t.frames_timed, 134);
    let p50 = t.p50_ns.unwrap();
    assert!((5_000_000..=5_900_000).contains(&p50), "{p50}");
    assert!(t.max_ns.unwrap() >= 5_890_000);
    assert!((t.speedup().unwrap() - 6.6).abs() < 1e-12);
    let v: serde_json::Value = serde_json::from_str(&t.to_json()).unwrap();
    assert_eq!(v["frames_timed"], 134);
}

#[test]
fn mae_and_whiteness_match_numpy() {
    let s = series();
    let m = Metrics::from_records(&s);
    // the same series at full precision for an independent computation
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("series.csv");
    let mut text = String::from("t_ns,model,cmd,truth\n");
    let f = |v: Option<f64>| {
        v.map(|x| format!("{x:.17e}"))
            .unwrap_or_else(|| "nan".into())
    };
    for r in &s {
        text += &format!(
            "{},{},{},{}\n",
            r.stamp_ns,
            f(r.model_angle_rad),
            f(r.commanded_angle_rad),
            f(r.ground_truth_rad)
        );
    }
    std::fs::write(&path, text).unwrap();
    let script = r#"
import sys, numpy as np
d = np.genfromtxt(sys.argv[1], delimiter=",", names=True, dtype=None, encoding=None)
t = d["t_ns"].astype(np.int64)
def white(mask, y):
    tt = (t[mask] - t[mask][0]).astype(np.float64) * 1e-9
    return float(np.sqrt(np.mean((np.diff(np.degrees(y[mask])) / np.diff(tt)) ** 2)))
used = ~np.isnan(d["model"])
err = d["model"][used] - d["truth"][used]
print(float(np.mean(np.abs(err))), float(np.sqrt(np.mean(err ** 2))),
      white(~np.isnan(d["cmd"]), d["cmd"]), white(~np.isnan(d["truth"]), d["truth"]),
      white(used, d["model"]))
"#;
    let out = run_python(script, &[path.to_str().unwrap()]);
    let v: Vec<f64> = out.split_whitespace().map(|x| x.parse().unwrap()).collect();
    let close = |a: f64, b: f64, what: &str| {
        assert!(
            (a - b).abs() <= 1e-9 * b.abs().max(1.0),
            "{what}: rust {a} numpy {b}"
        );
    };
    close(m.model_error.mae_rad.unwrap(), v[0], "MAE");
    close(m.model_error.rmse_rad.unwrap(), v[1], "RMSE");
    close(m.whiteness_cmd_deg_s.unwrap(), v[2], "W_cmd");
    close(m.whiteness_truth_deg_s.unwrap(), v[3], "W_truth");
    close(m.whiteness_model_deg_s.unwrap(), v[4], "W_model");
    // and metrics.json carries them at 6 decimals
    let j: serde_json::Value = serde_json::from_str(&m.to_json()).unwrap();
    assert!((j["whiteness_cmd_deg_s"].as_f64().unwrap() - v[2]).abs() < 1e-6);
    assert!((j["model_vs_truth"]["mae_deg"].as_f64().unwrap() - v[0].to_degrees()).abs() < 1e-6);
}

#[test]
fn write_reports_twice_is_byte_identical() {
    let s = series();
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    write_reports(a.path(), &s, Some(10), Some(20)).unwrap();
    let mut s2 = s.clone();
    for r in &mut s2 {
        r.compute_ns = r.compute_ns.map(|c| c + 777);
    }
    write_reports(b.path(), &s2, Some(11), Some(20)).unwrap();
    for f in ["frames.csv", "metrics.json"] {
        assert_eq!(
            std::fs::read(a.path().join(f)).unwrap(),
            std::fs::read(b.path().join(f)).unwrap(),
            "{f}"
        );
    }
    assert_ne!(
        std::fs::read(a.path().join("timing.json")).unwrap(),
        std::fs::read(b.path().join("timing.json")).unwrap()
    );
}
