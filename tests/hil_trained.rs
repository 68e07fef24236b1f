//! The shipped trained regression model in the HIL harness (issue 16,
//! item 6): on the short CI scenario (`scenarios/ci-trained.yaml`, a road
//! the model was never trained on, both directions, 80 % of the expert's
//! speed, the safety-driver protocol) it drives without an intervention;
//! the same model with its steering sign flipped (a mis-calibrated install,
//! `control.calibration.sign: -1`) is caught by the same check.

use e2e_steer::hil::fast::FastRun;
use e2e_steer::hil::setup::prepare;
use e2e_steer::sim::score::{score, Scores};
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The trained regression model's parameters for the harness, with the
/// calibration sign given.
fn params(dir: &Path, sign: f64) -> PathBuf {
    let model = repo().join("models/trained/regression.onnx");
    let text = format!(
        "e2e_steer:\n  ros__parameters:\n    preprocess:\n      jpeg_decoder: turbojpeg_crop\n\
         \x20   model:\n      path: {}\n      formulation: steering\n      output: steering\n\
         \x20   node:\n      inference_rate_hz: 12.0\n\
         \x20   control:\n      calibration: {{sign: {sign:.1}, offset_rad: 0.0}}\n\
         \x20   pacmod:\n      rotation_rate_rad_s: 3.0\n\
         \x20   speed:\n      enabled: true\n      trajectory_file: expert.csv\n",
        model.display()
    );
    let p = dir.join(format!("regression-sign{sign}.yaml"));
    std::fs::write(&p, text).expect("write params");
    p
}

fn drive(sign: f64) -> Scores {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = params(dir.path(), sign);
    let prep = prepare(
        &repo().join("scenarios/ci-trained.yaml"),
        Some(&p),
        &dir.path().join("out"),
    )
    .expect("prepare");
    let run = FastRun::new(&prep, Box::new(|| 0)).expect("run");
    let out = run.run(&mut |_| {}).expect("run");
    score(&out.record, &prep.scenario.scoring)
}

#[test]
fn the_trained_regression_model_drives_the_ci_road_both_ways() {
    let s = drive(1.0);
    assert_eq!(s.by_direction.len(), 2, "both directions");
    for (d, m) in &s.by_direction {
        assert_eq!(m.interventions, 0, "{d}: {m:?}");
        assert_eq!(m.takeovers, 0, "{d}: {m:?}");
        let max_m = m.lateral.max_m.unwrap_or(f64::INFINITY);
        assert!(max_m < 1.0, "{d}: lateral max {max_m}");
        let auto = m.autonomous_share.unwrap_or(0.0);
        // each leg is about 25 s, of which the first 2-3 s pass before the
        // operator's engage is through
        assert!(auto > 0.8, "{d}: autonomous share {auto}");
    }
}

#[test]
fn the_same_model_with_its_sign_flipped_is_caught() {
    let s = drive(-1.0);
    for (d, m) in &s.by_direction {
        assert!(m.interventions >= 1, "{d}: {m:?}");
        assert_eq!(
            m.interventions, m.takeovers,
            "{d}: the node saw each takeover"
        );
    }
}
