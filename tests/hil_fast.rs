//! `e2e-steer hil --fast`: the harness must be able to fail (issue 15).
//!
//! - the oracle (pure pursuit on the true geometry) drives the bundled
//!   scenario both ways without an intervention, W_cmd close to the expert's;
//! - a constant-zero model intervenes exactly where a straight line from
//!   each engage leaves the takeover band (computed here from the geometry
//!   and the actuator's constants);
//! - white noise on the oracle raises W_cmd as the noise predicts and W_eff
//!   as the PACMod actuator (rate limit, first-order lag) predicts;
//! - a driver torque at a time is exactly one intervention, detected and
//!   reported by the node (its cause: steering);
//! - VISTA: a crash is counted when |offset| first exceeds 2 m, and the car
//!   restarts on the line 2 s of expert driving further on;
//! - the bundled (seeded random, untrained) network is scored badly, each
//!   of the safety driver's takeovers is an intervention the node reported,
//!   and two runs of the binary write byte-identical outputs;
//! - `camera.payload: raw` hands the node the rendered frame through its
//!   raw-image path: the same picture as the JPEG (to within the JPEG's
//!   error), and a corrupt raw frame is a counted decode error;
//! - a camera of the model's size (384x242, `node_crop: fit`) steers the
//!   trained regression model as the full-size camera does, the fitted crop
//!   is what the node runs and writes down, and a node crop outside what
//!   the camera renders is refused; every shipped scenario prepares.
//!
//! The oracle runs render nothing (fast in the dev profile); the network
//! runs use a 960x604 camera on a 2 x 200 m road.

use e2e_steer::config::{CameraType, Params};
use e2e_steer::hil::fast::{corrupt, FastOutput, FastRun, T0_NS};
use e2e_steer::hil::frames::{FrameStatus, HilFrame};
use e2e_steer::hil::setup::{prepare, Prepared};
use e2e_steer::preprocess::Preprocessor;
use e2e_steer::sim::record::RunEvent;
use e2e_steer::sim::score::{score, Metrics};
use e2e_steer::sim::RunRecord;
use e2e_steer::sim::{
    CameraParams, CameraPayload, Direction, NodeCrop, Pose, RenderMode, SimCamera,
};
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The bundled scenario's road with `extra` YAML appended.
fn scenario(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let params = repo().join("launch-configs/hil.yaml");
    let text = format!(
        "name: {name}\n\
         track:\n  generator: {{seed: 11, length_m: 600, style: gravel, lane_width_m: 4.0, side_roads: 2}}\n\
         directions: [forward, reverse]\n\
         node_params: {}\n\
         outputs: {{plots: false, mcap_camera_hz: 0}}\n{extra}",
        params.display()
    );
    let path = dir.join(format!("{name}.yaml"));
    std::fs::write(&path, text).expect("write scenario");
    path
}

fn run(path: &Path, out: &Path) -> (Prepared, FastOutput) {
    let prep = prepare(path, None, out).expect("prepare");
    let o = {
        let run = FastRun::new(&prep, Box::new(|| 0)).expect("run");
        run.run(&mut |_| {}).expect("run")
    };
    (prep, o)
}

fn metrics(prep: &Prepared, rec: &RunRecord) -> Metrics {
    score(rec, &prep.scenario.scoring).total
}

fn interventions(rec: &RunRecord) -> Vec<(u64, String)> {
    rec.events
        .iter()
        .filter_map(|e| match e {
            RunEvent::Intervention { t_ns, coarse, .. } => Some((*t_ns, coarse.clone())),
            _ => None,
        })
        .collect()
}

#[test]
fn the_oracle_drives_both_ways_without_an_intervention() {
    let dir = tempfile::tempdir().expect("tempdir");
    let s = scenario(dir.path(), "oracle", "model: {oracle: {gain: 1.0}}\n");
    let (prep, o) = run(&s, &dir.path().join("out"));
    let sc = score(&o.record, &prep.scenario.scoring);
    assert_eq!(sc.by_direction.len(), 2, "both directions scored");
    for (dir_name, m) in &sc.by_direction {
        assert_eq!(m.interventions, 0, "{dir_name}: {m:?}");
        assert_eq!(m.takeovers, 0, "{dir_name}");
        assert_eq!(m.disengagements, 0, "{dir_name}");
        assert!(m.distance_m > 590.0, "{dir_name}: drove {} m", m.distance_m);
        assert!(m.autonomous_share.unwrap_or(0.0) > 0.95, "{dir_name}");
        assert!(m.lateral.max_m.unwrap_or(9.0) < 0.5, "{dir_name}");
        let (w, we) = (
            m.w_cmd_deg_s.unwrap_or(0.0),
            m.w_expert_deg_s.unwrap_or(0.0),
        );
        assert!(we > 5.0, "{dir_name}: the road has curves (W_expert {we})");
        assert!(
            (w / we - 1.0).abs() < 0.3,
            "{dir_name}: W_cmd {w} vs W_expert {we}"
        );
        assert!(m.commands > 500, "{dir_name}: {} commands", m.commands);
    }
}

/// Where a car whose steering wheel is brought to 0 from `wheel_rad` (at
/// the PACMod's rate `rate_rad_s`, then its first-order lag `lag_s`) and
/// held there, at `speed_m_s`, first leaves the band |offset| <= `band_m`
/// around the expert line before `end_s_m`: its arc length on the line.
/// A kinematic bicycle, wheelbase 2.79 m, steering ratio 14.7.
#[allow(clippy::too_many_arguments)]
fn zero_steer_exit(
    track: &e2e_steer::sim::Track,
    (mut x, mut y, mut yaw): (f64, f64, f64),
    (wheel_rad, speed_m_s): (f64, f64),
    (rate_rad_s, lag_s): (f64, f64),
    s0: f64,
    end_s_m: f64,
    band_m: f64,
) -> Option<f64> {
    let h = 1e-3;
    let alpha = 1.0 - (-h / lag_s).exp();
    let (mut reff, mut wheel) = (wheel_rad, wheel_rad);
    let mut s_hint = s0;
    let mut d = 0.0;
    while d < 600.0 {
        reff -= reff.clamp(-rate_rad_s * h, rate_rad_s * h);
        wheel += (reff - wheel) * alpha;
        let k = (wheel / 14.7).tan() / 2.79;
        let ds = speed_m_s.max(0.5) * h;
        x += ds * yaw.cos();
        y += ds * yaw.sin();
        yaw += k * ds;
        d += ds;
        let p = track.expert().project(x, y, Some((s_hint, 8.0)));
        s_hint = p.s_m;
        if p.s_m >= end_s_m {
            return None;
        }
        if p.offset_m.abs() > band_m {
            return Some(p.s_m);
        }
    }
    None
}

#[test]
fn a_constant_zero_model_intervenes_where_the_geometry_says() {
    let dir = tempfile::tempdir().expect("tempdir");
    let s = scenario(dir.path(), "zero", "model: {oracle: {gain: 0.0}}\n");
    let (prep, o) = run(&s, &dir.path().join("out"));
    let rec = &o.record;
    let band = prep.scenario.driver.takeover_offset_m;
    let sim = e2e_steer::pacmod::SimParams::default();
    let rate = prep
        .params
        .pacmod
        .rotation_rate_rad_s
        .min(sim.actuator_max_rate_rad_s);
    // every autonomous stretch starts at an enable edge: predict its end
    let mut predicted = Vec::new();
    for e in &rec.events {
        if let RunEvent::SteeringEnabled {
            t_ns,
            leg,
            enabled: true,
            ..
        } = e
        {
            let Some(x) = rec.samples.iter().find(|x| x.t_ns >= *t_ns) else {
                continue;
            };
            let track = &prep.legs[*leg].0;
            let exit = zero_steer_exit(
                track,
                (x.x_m, x.y_m, x.yaw_rad),
                (x.wheel_rad, x.speed_m_s),
                (rate, sim.actuator_lag_s),
                x.s_m,
                track.end_s_m(),
                band,
            );
            if let Some(s_exit) = exit {
                predicted.push((*leg, s_exit, x.s_m));
            }
        }
    }
    let takeovers: Vec<(usize, f64)> = rec
        .events
        .iter()
        .filter_map(|e| match e {
            RunEvent::Takeover { leg, s_m, .. } => Some((*leg, *s_m)),
            _ => None,
        })
        .collect();
    assert!(predicted.len() >= 4, "the road has curves: {predicted:?}");
    assert_eq!(
        takeovers.len(),
        predicted.len(),
        "takeovers {takeovers:?} vs predicted {predicted:?}"
    );
    for ((leg, s), (pleg, ps, from)) in takeovers.iter().zip(&predicted) {
        assert_eq!(
            leg, pleg,
            "takeovers {takeovers:?} vs predicted {predicted:?}"
        );
        // the driver looks every 10 ms and the engage pose is the next
        // camera sample's; a long, grazing exit magnifies a small heading
        // difference: 4 m or a fifth of the distance from the engage
        let tol = (0.2 * (ps - from)).max(4.0);
        assert!(
            (s - ps).abs() < tol,
            "takeover at {s} m, predicted {ps} m (engaged at {from} m)"
        );
    }
    let m = metrics(&prep, rec);
    assert_eq!(m.interventions as usize, predicted.len(), "{m:?}");
    assert_eq!(m.disengagements as usize, predicted.len());
    for (_, cause) in interventions(rec) {
        assert_eq!(cause, "steering");
    }
}

/// The PACMod's steering actuator as SimParams documents it: toward the
/// command at `rate_rad_s`, then a first-order lag `lag_s`; sampled every
/// 33 ms while engaged; the whiteness of that, deg/s.
fn predicted_w_eff(rec: &RunRecord, rate_rad_s: f64, lag_s: f64) -> f64 {
    let cmds = &rec.commands;
    let (mut sum, mut n) = (0.0, 0u64);
    let mut i = 0;
    while i < cmds.len() {
        // one engaged stretch
        if !cmds[i].engaged {
            i += 1;
            continue;
        }
        let mut j = i;
        while j + 1 < cmds.len()
            && cmds[j + 1].engaged
            && cmds[j + 1].t_ns - cmds[j].t_ns < 500_000_000
        {
            j += 1;
        }
        let (t0, t1) = (cmds[i].t_ns, cmds[j].t_ns);
        let (mut reff, mut wheel) = (cmds[i].setpoint_rad, cmds[i].setpoint_rad);
        let mut k = i;
        let mut last: Option<f64> = None;
        let h = 1e-3;
        let alpha = 1.0 - (-h / lag_s).exp();
        let mut t = t0;
        let mut next_sample = t0;
        while t <= t1 {
            while k < j && cmds[k + 1].t_ns <= t {
                k += 1;
            }
            let target = cmds[k].setpoint_rad;
            let step = rate_rad_s * h;
            reff += (target - reff).clamp(-step, step);
            wheel += (reff - wheel) * alpha;
            if t >= next_sample {
                if let Some(prev) = last {
                    let d = (wheel - prev).to_degrees() / 0.033;
                    sum += d * d;
                    n += 1;
                }
                last = Some(wheel);
                next_sample += 33_000_000;
            }
            t += 1_000_000;
        }
        i = j + 1;
    }
    (sum / n.max(1) as f64).sqrt()
}

#[test]
fn white_noise_raises_w_cmd_and_w_eff_as_the_actuator_predicts() {
    let dir = tempfile::tempdir().expect("tempdir");
    let sigma = 0.05;
    let clean = scenario(dir.path(), "clean", "model: {oracle: {gain: 1.0}}\n");
    let noisy = scenario(
        dir.path(),
        "noisy",
        &format!("model: {{oracle: {{gain: 1.0, noise_rad: {sigma}, noise_seed: 5}}}}\n"),
    );
    let (pc, oc) = run(&clean, &dir.path().join("clean"));
    let (pn, on) = run(&noisy, &dir.path().join("noisy"));
    let mc = metrics(&pc, &oc.record);
    let mn = metrics(&pn, &on.record);
    let (wc, wn) = (mc.w_cmd_deg_s.unwrap_or(0.0), mn.w_cmd_deg_s.unwrap_or(0.0));
    // independent noise on consecutive estimates: differences of variance
    // 2 sigma^2, one per inference period
    let rate_hz = pn.params.node.inference_rate_hz;
    let w_noise = (2f64.sqrt() * sigma * rate_hz).to_degrees();
    let want = (wc * wc + w_noise * w_noise).sqrt();
    assert!(
        (wn / want - 1.0).abs() < 0.15,
        "W_cmd noisy {wn}, clean {wc}, predicted {want}"
    );
    // W_eff: the commands through the actuator model
    let sim = e2e_steer::pacmod::SimParams::default();
    let rate = pn
        .params
        .pacmod
        .rotation_rate_rad_s
        .min(sim.actuator_max_rate_rad_s);
    for (m, rec, name) in [(&mc, &oc.record, "clean"), (&mn, &on.record, "noisy")] {
        let got = m.w_eff_deg_s.unwrap_or(0.0);
        let pred = predicted_w_eff(rec, rate, sim.actuator_lag_s);
        assert!(
            (got / pred - 1.0).abs() < 0.15,
            "{name}: W_eff {got}, actuator model {pred}"
        );
    }
    let weff_ratio = mn.w_eff_deg_s.unwrap_or(0.0) / mc.w_eff_deg_s.unwrap_or(1.0);
    assert!(weff_ratio > 1.3, "noise reaches the wheels: x{weff_ratio}");
    assert!(
        weff_ratio < wn / wc,
        "the actuator filters: W_eff x{weff_ratio}, W_cmd x{}",
        wn / wc
    );
    assert_eq!(mn.interventions, 0, "{mn:?}");
}

#[test]
fn a_driver_torque_is_one_intervention_the_node_detects() {
    let dir = tempfile::tempdir().expect("tempdir");
    let at_s = 20.0;
    let s = scenario(
        dir.path(),
        "torque",
        &format!(
            "model: {{oracle: {{gain: 1.0}}}}\n\
             faults:\n  - {{at_s: {at_s}, kind: driver_torque, raw: 4.0, duration_s: 0.4}}\n"
        ),
    );
    let (prep, o) = run(&s, &dir.path().join("out"));
    let rec = &o.record;
    let iv = interventions(rec);
    assert_eq!(iv.len(), 1, "{iv:?}");
    let (t, cause) = &iv[0];
    assert_eq!(cause, "steering");
    let at_ns = T0_NS + (at_s * 1e9) as u64;
    assert!(
        *t >= at_ns && *t < at_ns + 300_000_000,
        "intervention {} ms after the torque",
        (*t as f64 - at_ns as f64) * 1e-6
    );
    let m = metrics(&prep, rec);
    assert_eq!(m.interventions, 1);
    assert_eq!(m.disengagements, 1);
    assert_eq!(m.takeovers, 0, "the driver model itself saw no need");
    // and the car was given back: autonomous again after the re-engage
    assert!(m.autonomous_share.unwrap_or(0.0) > 0.9, "{m:?}");
}

#[test]
fn a_torque_that_waits_for_the_engaged_node_starts_after_its_hold_and_is_detected() {
    // the torque is due at 15.5 s, while a camera stall (15 s, 1 s) has the
    // node disengaged: it waits until the node has been engaged again for
    // 2 s, then it is one intervention as before
    let dir = tempfile::tempdir().expect("tempdir");
    let s = scenario(
        dir.path(),
        "torque-wait",
        "model: {oracle: {gain: 1.0}}\n\
         faults:\n  - {at_s: 15.0, kind: camera_stall, duration_s: 1.0}\n  \
         - {at_s: 15.5, after_engaged_s: 2.0, kind: driver_torque, raw: 4.0, duration_s: 0.4}\n",
    );
    let (prep, o) = run(&s, &dir.path().join("out"));
    let rec = &o.record;
    let torque: Vec<(u64, bool)> = rec
        .events
        .iter()
        .filter_map(|e| match e {
            RunEvent::Fault {
                t_ns, what, active, ..
            } if what.starts_with("driver_torque") => Some((*t_ns, *active)),
            _ => None,
        })
        .collect();
    assert_eq!(torque.len(), 2, "start and end: {torque:?}");
    let (start, end) = (torque[0].0, torque[1].0);
    assert!(torque[0].1 && !torque[1].1);
    assert_eq!(end - start, 400_000_000, "the duration runs from the start");
    // the last enable edge before the start, and none off in between
    let mut enabled_at = None;
    for e in &rec.events {
        if let RunEvent::SteeringEnabled { t_ns, enabled, .. } = e {
            if *t_ns <= start {
                enabled_at = enabled.then_some(*t_ns);
            }
        }
    }
    let enabled_at = enabled_at.expect("engaged when the torque started");
    let due = T0_NS + 15_500_000_000;
    assert!(enabled_at > due, "re-engaged after the stall, {enabled_at}");
    assert_eq!(start, enabled_at + 2_000_000_000, "2 s after the re-engage");
    let iv = interventions(rec);
    assert_eq!(iv.len(), 1, "{iv:?}");
    let (t, cause) = &iv[0];
    assert_eq!(cause, "steering");
    assert!(
        *t >= start && *t < start + 300_000_000,
        "intervention {} ms after the torque",
        (*t as f64 - start as f64) * 1e-6
    );
    let m = metrics(&prep, rec);
    assert_eq!(m.interventions, 1, "{m:?}");
    assert_eq!(m.disengagements, 2, "the stall and the torque: {m:?}");
}

#[test]
fn vista_counts_a_crash_when_the_offset_first_exceeds_2_m_and_restarts_2_s_on() {
    let dir = tempfile::tempdir().expect("tempdir");
    let s = scenario(
        dir.path(),
        "vista",
        "protocol: vista\nmodel: {oracle: {gain: 0.0}}\n",
    );
    let (prep, o) = run(&s, &dir.path().join("out"));
    let rec = &o.record;
    let lim = prep.scenario.vista.crash_offset_m;
    let skip_s = prep.scenario.vista.skip_s;
    let mut crashes = 0;
    let mut stretch_from = 0u64;
    let mut last_leg = usize::MAX;
    for e in &rec.events {
        match e {
            RunEvent::LegStart { t_ns, leg, .. } => {
                stretch_from = *t_ns;
                last_leg = *leg;
            }
            RunEvent::Crash {
                t_ns,
                leg,
                offset_m,
                ..
            } => {
                crashes += 1;
                assert_eq!(*leg, last_leg);
                // the first excess: just over the limit, and no sample of
                // the stretch before it over
                assert!(
                    offset_m.abs() > lim && offset_m.abs() < lim + 0.02,
                    "{offset_m}"
                );
                for x in rec
                    .samples
                    .iter()
                    .filter(|x| x.t_ns >= stretch_from && x.t_ns < *t_ns)
                {
                    assert!(x.offset_m.abs() <= lim, "{x:?} before the crash at {t_ns}");
                }
            }
            RunEvent::Restart {
                t_ns,
                leg,
                from_s_m,
                to_s_m,
            } => {
                // 2 s of the expert's driving from the crash
                let track = &prep.legs[*leg].0;
                let mut s = *from_s_m;
                let h = 1e-3;
                for _ in 0..(skip_s / h).round() as usize {
                    s += track.expert_speed_m_s(s) * h;
                }
                let s = s.min(track.end_s_m());
                assert!(
                    (to_s_m - s).abs() < 0.5,
                    "restart at {to_s_m}, expected {s}"
                );
                assert!(
                    to_s_m - from_s_m > 5.0 || *to_s_m >= track.end_s_m(),
                    "restart {from_s_m} -> {to_s_m}"
                );
                // the next world sample is there, on the line
                let next = rec.samples.iter().find(|x| x.t_ns > *t_ns);
                if let Some(x) = next.filter(|x| x.leg == *leg && *to_s_m < track.end_s_m()) {
                    assert!(x.offset_m.abs() < 0.3, "{x:?}");
                    assert!(
                        x.s_m >= *to_s_m && x.s_m < to_s_m + 1.0,
                        "{} after a restart to {to_s_m}",
                        x.s_m
                    );
                }
                stretch_from = *t_ns;
            }
            _ => {}
        }
    }
    assert!(crashes >= 4, "a car that never steers crashes: {crashes}");
    let m = metrics(&prep, rec);
    assert_eq!(m.crashes, crashes);
    assert_eq!(m.interventions, 0, "no driver in VISTA: {m:?}");
}

/// The network scenario: 2 x 200 m, 960x604 camera, the bundled
/// seeded-random regression model.
fn network_scenario(dir: &Path) -> PathBuf {
    let params = repo().join("tests/data/hil/small-camera.yaml");
    let text = format!(
        "name: network\n\
         track:\n  generator: {{seed: 4, length_m: 200, style: gravel, lane_width_m: 4.0, side_roads: 1}}\n\
         directions: [forward, reverse]\n\
         node_params: {}\n\
         camera: {{width_px: 960, height_px: 604, render: half}}\n\
         outputs: {{plots: true, mcap_camera_hz: 1.0}}\n",
        params.display()
    );
    let path = dir.join("network.yaml");
    std::fs::write(&path, text).expect("write scenario");
    path
}

fn run_binary(scenario: &Path, out: &Path) -> String {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_e2e-steer"))
        .args(["hil", "--fast", "--quiet", "--scenario"])
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .output()
        .expect("run e2e-steer hil");
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "hil failed: {stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    stdout
}

#[test]
fn the_bundled_network_is_scored_badly_and_runs_are_byte_identical() {
    let dir = tempfile::tempdir().expect("tempdir");
    let s = network_scenario(dir.path());
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let out = run_binary(&s, &a);
    assert!(out.contains("interventions"), "summary table: {out}");
    run_binary(&s, &b);
    // every output but the wall-clock timing, byte for byte
    let mut names: Vec<String> = std::fs::read_dir(&a)
        .expect("out dir")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    for want in [
        "metrics.json",
        "events.json",
        "frames.csv",
        "can_tx.log",
        "outputs.mcap",
        "track_map.png",
        "offset.png",
        "steering.png",
    ] {
        assert!(names.iter().any(|n| n == want), "{want} missing: {names:?}");
    }
    for n in names.iter().filter(|n| *n != "timing.json") {
        let (x, y) = (
            std::fs::read(a.join(n)).expect("read a"),
            std::fs::read(b.join(n)).expect("read b"),
        );
        assert!(x == y, "{n} differs between two runs");
    }
    // scored badly: the safety driver had to take over, and every takeover
    // is an intervention the node itself reported
    let ev: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("events.json")).expect("events"))
            .expect("events.json");
    let ev = ev.as_array().expect("array");
    let times = |kind: &str| -> Vec<u64> {
        ev.iter()
            .filter(|e| e["event"] == kind)
            .filter_map(|e| e["t_ns"].as_u64())
            .collect()
    };
    let (takeovers, ivs) = (times("takeover"), times("intervention"));
    assert!(takeovers.len() >= 2, "an untrained network: {takeovers:?}");
    assert_eq!(takeovers.len(), ivs.len(), "{takeovers:?} vs {ivs:?}");
    for (t, i) in takeovers.iter().zip(&ivs) {
        assert!(
            *i >= *t && *i - *t < 200_000_000,
            "takeover {t}, intervention {i}"
        );
    }
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("metrics.json")).expect("metrics"))
            .expect("metrics.json");
    let share = m["total"]["autonomous_share"].as_f64().unwrap_or(1.0);
    assert!(share < 0.8, "autonomous share {share}");
    assert_eq!(m["total"]["interventions"].as_u64(), Some(ivs.len() as u64));
}

#[test]
fn compare_scores_each_parameters_file_under_both_protocols() {
    let dir = tempfile::tempdir().expect("tempdir");
    let s = scenario(dir.path(), "cmp", "model: {oracle: {gain: 1.0}}\n");
    let params = repo().join("launch-configs/hil.yaml");
    let out = dir.path().join("cmp-out");
    let rows =
        e2e_steer::hil::compare::run_compare(&s, &[params.clone(), params], true, &out, true)
            .expect("compare");
    assert_eq!(rows.len(), 2);
    assert_ne!(rows[0].model, rows[1].model, "two columns of one name");
    for r in &rows {
        let (d, v) = (
            r.driver.as_ref().expect("driver"),
            r.vista.as_ref().expect("vista"),
        );
        assert_eq!((d.interventions, v.crashes), (0, 0), "{}", r.model);
        assert!(d.w_cmd_deg_s.is_some() && v.w_cmd_deg_s.is_some());
    }
    let table = std::fs::read_to_string(out.join("compare.md")).expect("compare.md");
    assert_eq!(table.lines().count(), 4, "{table}");
    assert!(out.join(&rows[1].model).join("vista/metrics.json").exists());
}

#[test]
fn a_camera_stall_is_a_disengagement_of_the_node_not_an_intervention() {
    let dir = tempfile::tempdir().expect("tempdir");
    let at_s = 15.0;
    let s = scenario(
        dir.path(),
        "stall",
        &format!(
            "model: {{oracle: {{gain: 1.0}}}}\n\
             faults:\n  - {{at_s: {at_s}, kind: camera_stall, duration_s: 1.0}}\n"
        ),
    );
    let (prep, o) = run(&s, &dir.path().join("out"));
    let rec = &o.record;
    let at_ns = T0_NS + (at_s * 1e9) as u64;
    let node_off: Vec<u64> = rec
        .events
        .iter()
        .filter_map(|e| match e {
            RunEvent::NodeDisengage { t_ns, cause } if !cause.contains("Operator") => Some(*t_ns),
            _ => None,
        })
        .collect();
    assert_eq!(node_off.len(), 1, "{:?}", rec.events);
    assert!(
        rec.events.iter().any(|e| matches!(e, RunEvent::NodeDisengage { cause, .. } if cause.contains("CameraTimeout"))),
        "{:?}",
        rec.events
    );
    // the node's camera timeout (camera_timeout_ms after the last frame)
    let timeout_ns = (prep.params.node.camera_timeout_ms * 1e6) as u64;
    let after = node_off[0] - at_ns;
    assert!(
        after >= timeout_ns - 40_000_000 && after <= timeout_ns + 40_000_000,
        "disengaged {} ms into the stall",
        after as f64 * 1e-6
    );
    let m = metrics(&prep, rec);
    assert_eq!(m.interventions, 0, "{m:?}");
    assert_eq!(m.disengagements, 1);
    assert!(rec.drops.stalled >= 29, "{:?}", rec.drops);
    assert!(m.autonomous_share.unwrap_or(0.0) > 0.9, "re-engaged: {m:?}");
}

#[test]
fn a_recorded_drive_csv_is_a_track_driven_both_ways() {
    use e2e_steer::sim::{generate, Direction, GeneratorOptions};
    let dir = tempfile::tempdir().expect("tempdir");
    // a "recorded" drive: a generated road's forward expert, as
    // `trajectory extract` writes it
    let road = generate(&GeneratorOptions {
        seed: 5,
        length_m: 400.0,
        ..Default::default()
    })
    .expect("road");
    let traj = road
        .track(Direction::Forward)
        .expect("track")
        .expert_trajectory(1.0)
        .expect("trajectory");
    let csv = dir.path().join("drive.csv");
    let f = std::fs::File::create(&csv).expect("csv");
    traj.write_csv(std::io::BufWriter::new(f), &csv)
        .expect("write csv");
    let params = repo().join("launch-configs/hil.yaml");
    let text = format!(
        "track: {{csv: {{path: drive.csv, style: gravel, lane_width_m: 4.0, smooth_m: 1.0}}}}\n\
         node_params: {}\n\
         model: {{oracle: {{gain: 1.0}}}}\n\
         outputs: {{plots: false, mcap_camera_hz: 0}}\n",
        params.display()
    );
    let s = dir.path().join("csv.yaml");
    std::fs::write(&s, text).expect("scenario");
    let (prep, o) = run(&s, &dir.path().join("out"));
    let sc = score(&o.record, &prep.scenario.scoring);
    assert_eq!(sc.by_direction.len(), 2);
    for (d, m) in &sc.by_direction {
        // the recording's length (its 30 m lead-in and -out included)
        assert!(m.distance_m > 400.0, "{d}: {} m", m.distance_m);
        assert_eq!(m.interventions, 0, "{d}: {m:?}");
        assert!(m.lateral.max_m.unwrap_or(9.0) < 0.5, "{d}");
        // the node drove at the fraction of the recording's speed
        let v = m.distance_m / m.time_s;
        assert!(v > 5.0 && v < 0.8 * 12.5 + 0.5, "{d}: {v} m/s");
    }
}

fn mean_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f32>() / b.len().max(1) as f32
}

/// The raw payload is the JPEG's picture: the node's raw-image path and its
/// JPEG path give the same tensor to within the JPEG's error (channel order,
/// orientation, crop and resize all the same), and a damaged raw frame is
/// refused.
#[test]
fn a_raw_frame_gives_the_node_the_jpegs_picture() {
    let params =
        Params::from_file(&repo().join("tests/data/hil/small-camera.yaml")).expect("params");
    let road = e2e_steer::sim::generate(&e2e_steer::sim::GeneratorOptions {
        seed: 4,
        length_m: 200.0,
        ..Default::default()
    })
    .expect("road");
    let track = road.track(Direction::Forward).expect("track");
    let cam_params = CameraParams {
        width_px: 960,
        height_px: 604,
        render: RenderMode::Crop,
        ..CameraParams::default()
    };
    let mut cam = SimCamera::new(&cam_params).expect("camera");
    let mut pre = Preprocessor::new(&params.preprocess).expect("preprocessor");
    let (w, h) = (cam_params.width_px, cam_params.height_px);
    for s_m in [20.0, 90.0, 150.0] {
        let s = track.start_s_m() + s_m;
        let p = track.expert().at(s);
        let pose = Pose {
            x_m: p.x_m,
            y_m: p.y_m,
            yaw_rad: p.heading_rad + 0.05,
        };
        cam.render(&track, &pose, s, 3);
        let jpeg = cam.encode_last().expect("jpeg").to_vec();
        let from_jpeg = pre
            .process_compressed("jpeg", &jpeg)
            .expect("jpeg path")
            .to_vec();
        let rgb = cam.rgb().to_vec();
        let from_raw = pre
            .process_raw(w, h, 3 * w, "rgb8", &rgb)
            .expect("raw path")
            .to_vec();
        assert_eq!(from_jpeg.len(), from_raw.len());
        // the JPEG's error (quality 90, 4:2:0): measured 0.004 here, about
        // one level (the tensor is level / 255); the bound is 2.5 levels
        let mad = mean_abs_diff(&from_jpeg, &from_raw);
        assert!(mad < 0.01, "s {s_m}: mean |jpeg - raw| {mad}");
        // the same frame with red and blue swapped is a different picture
        let bgr_as_rgb = pre
            .process_raw(w, h, 3 * w, "bgr8", &rgb)
            .expect("bgr")
            .to_vec();
        let mad_bgr = mean_abs_diff(&bgr_as_rgb, &from_raw);
        assert!(
            mad_bgr > 5.0 * mad,
            "s {s_m}: swapped channels {mad_bgr} vs {mad}"
        );
        // a damaged raw frame (as the corrupt_frames fault sends it) is refused
        assert!(pre
            .process_raw(w, h, 3 * w, "rgb8", &corrupt(&rgb))
            .is_err());
    }
}

/// `payload: raw` in a run: the node is told its camera is raw, takes the
/// frames through its raw-image path, and counts the corrupt ones.
#[test]
fn a_raw_payload_run_uses_the_raw_path_and_counts_corrupt_frames() {
    let dir = tempfile::tempdir().expect("tempdir");
    let params = repo().join("tests/data/hil/small-camera.yaml");
    let text = format!(
        "name: raw\n\
         track:\n  generator: {{seed: 4, length_m: 200, style: gravel, lane_width_m: 4.0, side_roads: 1}}\n\
         directions: [forward]\n\
         node_params: {}\n\
         camera: {{width_px: 960, height_px: 604, render: crop_low, payload: raw}}\n\
         outputs: {{plots: false, mcap_camera_hz: 1.0}}\n\
         faults:\n  - {{at_s: 6.0, kind: corrupt_frames, count: 8}}\n",
        params.display()
    );
    let s = dir.path().join("raw.yaml");
    std::fs::write(&s, text).expect("scenario");
    let (prep, o) = run(&s, &dir.path().join("out"));
    assert_eq!(prep.scenario.camera.payload, CameraPayload::Raw);
    assert_eq!(prep.params.io.camera_type, CameraType::Raw);
    let p = o.perception;
    // 8 corrupt camera frames: the node takes about one in 2.5 (12 of 30 Hz)
    // and refuses exactly those; every other frame it takes gives an angle
    let corrupt_n = o.frames.iter().filter(|f| f.corrupt).count();
    let refused: Vec<&HilFrame> = o
        .frames
        .iter()
        .filter(|f| f.status == FrameStatus::DecodeError)
        .collect();
    assert_eq!(corrupt_n, 8);
    assert!((2..=4).contains(&refused.len()), "{p:?}");
    assert!(refused.iter().all(|f| f.corrupt));
    assert_eq!(p.decode_errors, refused.len() as u64, "{p:?}");
    assert!(p.estimates > 100, "{p:?}");
    assert!(
        o.rendered >= p.estimates + p.decode_errors,
        "{} {p:?}",
        o.rendered
    );
    // the frames kept for outputs.mcap are still the camera's JPEGs
    assert!(!o.camera.is_empty());
    assert!(o
        .camera
        .iter()
        .all(|(_, _, j)| j.starts_with(&[0xFF, 0xD8])));
    // the real-time harness publishes JPEGs only: refused, before any DDS or CAN
    let rt = e2e_steer::hil::realtime::run_realtime(
        &e2e_steer::hil::realtime::RealtimeOptions {
            scenario: s.clone(),
            params: None,
            out: dir.path().join("rt"),
            can: Some("vcan0".into()),
            node_bin: None,
            external_node: false,
            quiet: true,
        },
        &mut |_| {},
    );
    let err = format!("{:#}", rt.err().expect("raw refused in real time"));
    assert!(
        err.contains("camera.payload: raw is for --fast only"),
        "{err}"
    );
}

/// A camera of the model's own size (384x242 with the fitted crop, which is
/// the model's input, so the node's resize is a copy) steers the trained
/// regression model as the full-size camera's crop and resize do: over
/// poses across the lane, the angles of the two differ far less than the
/// model's answer to the car being 0.4 m further left.
#[test]
fn a_model_size_camera_steers_the_trained_model_as_the_full_camera_does() {
    use e2e_steer::model::SteeringModel;
    use e2e_steer::preprocess::PreprocessParams;
    let road = e2e_steer::sim::generate(&e2e_steer::sim::GeneratorOptions {
        seed: 301,
        length_m: 300.0,
        ..Default::default()
    })
    .expect("road");
    let track = road.track(Direction::Forward).expect("track");
    let full = CameraParams {
        render: RenderMode::Crop,
        ..CameraParams::default()
    };
    let small = CameraParams {
        width_px: 384,
        height_px: 242,
        ..full.clone()
    };
    let paper = PreprocessParams::default();
    // the harness's own fit (camera.node_crop: fit)
    let mut small_pre = paper.clone();
    e2e_steer::hil::setup::fit_node_crop(&small, &mut small_pre).expect("fits");
    assert_eq!(
        (
            small_pre.frame_width,
            small_pre.crop_right - small_pre.crop_left,
            small_pre.crop_bottom - small_pre.crop_top
        ),
        (384, 264, 68)
    );
    let params = Params::from_file(&repo().join("launch-configs/trained/regression.yaml"))
        .expect("trained params");
    let mut model = SteeringModel::load(&params.model).expect("trained regression model");
    let mut cams = [&full, &small].map(|p| SimCamera::new(p).expect("camera"));
    let mut pres = [paper, small_pre].map(|p| Preprocessor::new(&p).expect("preprocessor"));
    let mut angle = |i: usize, s: f64, left_m: f64| {
        let p = track.expert().at(s);
        let (sn, cs) = p.heading_rad.sin_cos();
        let pose = Pose {
            x_m: p.x_m - left_m * sn,
            y_m: p.y_m + left_m * cs,
            yaw_rad: p.heading_rad,
        };
        cams[i].render(&track, &pose, s, 3);
        let (w, h) = (cams[i].params().width_px, cams[i].params().height_px);
        let rgb = cams[i].rgb().to_vec();
        let x = pres[i]
            .process_raw(w, h, 3 * w, "rgb8", &rgb)
            .expect("raw path")
            .to_vec();
        f64::from(model.infer(&x).expect("infer").angle_rad)
    };
    let (mut cam_diff, mut offset_diff, mut n) = (0.0, 0.0, 0.0);
    for s_m in [30.0, 80.0, 130.0, 180.0, 230.0] {
        let s = track.start_s_m() + s_m;
        for left_m in [-0.8, -0.4, 0.0, 0.4] {
            let a_full = angle(0, s, left_m);
            let a_small = angle(1, s, left_m);
            let a_left = angle(0, s, left_m + 0.4);
            cam_diff += (a_small - a_full).abs();
            offset_diff += (a_left - a_full).abs();
            n += 1.0;
        }
    }
    let (cam_diff, offset_diff) = (cam_diff / n, offset_diff / n);
    eprintln!(
        "trained regression: mean |small - full| {:.2} deg of wheel, mean |0.4 m left - full| {:.2} deg",
        cam_diff.to_degrees(),
        offset_diff.to_degrees()
    );
    assert!(
        cam_diff < 0.25 * offset_diff,
        "{cam_diff} rad vs {offset_diff} rad"
    );
}

/// `camera.node_crop: fit`: the node's full-size parameters drive a camera
/// of the model's scale; the harness maps the crop onto it (the model's
/// input, so the resize is a copy) and writes what it ran. Without `fit`
/// the size mismatch is refused, and so is a node crop outside the window
/// the camera renders.
#[test]
fn a_fitted_node_crop_runs_the_full_size_params_on_a_model_size_camera() {
    let dir = tempfile::tempdir().expect("tempdir");
    let params = repo().join("launch-configs/hil.yaml");
    let write = |name: &str, camera: &str| {
        let text = format!(
            "name: {name}\n\
             track:\n  generator: {{seed: 4, length_m: 200, style: gravel, lane_width_m: 4.0, side_roads: 1}}\n\
             directions: [forward]\n\
             node_params: {}\n\
             camera: {camera}\n\
             outputs: {{plots: false, mcap_camera_hz: 0}}\n",
            params.display()
        );
        let s = dir.path().join(format!("{name}.yaml"));
        std::fs::write(&s, text).expect("scenario");
        s
    };
    let fit = write(
        "fit",
        "{width_px: 384, height_px: 242, render: crop, payload: raw, node_crop: fit}",
    );
    let (prep, o) = run(&fit, &dir.path().join("out"));
    assert_eq!(prep.scenario.camera.node_crop, NodeCrop::Fit);
    let pre = &prep.params.preprocess;
    assert_eq!(
        (pre.frame_width, pre.frame_height),
        (384, 242),
        "the node's frame is the camera's"
    );
    assert_eq!(
        (pre.crop_top, pre.crop_bottom, pre.crop_left, pre.crop_right),
        (104, 172, 60, 324)
    );
    // what ran is written down: the binary's effective parameters have the
    // fitted crop
    run_binary(&fit, &dir.path().join("out-bin"));
    let written = Params::from_file(&dir.path().join("out-bin/node-params.yaml")).expect("written");
    assert_eq!(written.preprocess.crop_bottom, 172);
    assert_eq!(written.preprocess.frame_width, 384);
    // and the node steered from those frames
    assert!(o.perception.estimates > 100, "{:?}", o.perception);
    assert_eq!(o.perception.decode_errors, 0);
    // without fit: the sizes differ, refused with the keys to change
    let keep = write("keep", "{width_px: 384, height_px: 242, render: crop}");
    let err = format!(
        "{:#}",
        prepare(&keep, None, &dir.path().join("out-keep"))
            .err()
            .expect("size mismatch refused")
    );
    assert!(err.contains("preprocess.frame_width/height"), "{err}");
    // a crop the camera does not render (its window is camera.crop_rows/cols)
    let elsewhere = write(
        "elsewhere",
        "{render: crop, crop_rows: [100, 444], crop_cols: [300, 1620]}",
    );
    let err = format!(
        "{:#}",
        prepare(&elsewhere, None, &dir.path().join("out-else"))
            .err()
            .expect("crop outside the rendered window refused")
    );
    assert!(
        err.contains("not inside the window the camera renders"),
        "{err}"
    );
    // the same with render: full is fine (every pixel is rendered)
    let full = write(
        "full",
        "{render: full, crop_rows: [100, 444], crop_cols: [300, 1620]}",
    );
    assert!(prepare(&full, None, &dir.path().join("out-full")).is_ok());
}

/// Every shipped scenario prepares with its own node parameters and with
/// each of the trained models' (what `hil compare` runs them with): the
/// sizes agree and the node's crop lies inside what the camera renders.
#[test]
fn every_shipped_scenario_prepares_with_the_shipped_params() {
    let dir = tempfile::tempdir().expect("tempdir");
    let list = |d: &str| -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(repo().join(d))
            .expect("dir")
            .map(|e| e.expect("entry").path())
            .filter(|p| p.extension().is_some_and(|x| x == "yaml"))
            .collect();
        v.sort();
        v
    };
    let scenarios = list("scenarios");
    let trained = list("launch-configs/trained");
    assert!(scenarios.len() >= 8 && trained.len() >= 6);
    for (i, s) in scenarios.iter().enumerate() {
        let out = dir.path().join(format!("s{i}"));
        if let Err(e) = prepare(s, None, &out) {
            panic!("{}: {e:#}", s.display());
        }
        for (j, p) in trained.iter().enumerate() {
            let out = dir.path().join(format!("s{i}-p{j}"));
            if let Err(e) = prepare(s, Some(p), &out) {
                panic!("{} with {}: {e:#}", s.display(), p.display());
            }
        }
    }
}

/// `faults: wall_clock_step`: the wall clock the camera and the node share
/// steps an hour forward, later an hour back. The node runs on the
/// monotonic clock and the camera's stamps step with the clock, so only a
/// frame in flight across a step (captured before it, received after) looks
/// an hour old or an hour ahead: it is never steered on. Every other frame
/// is as without the steps, the node stays engaged, and each command is
/// tied to its frame across the steps.
#[test]
fn a_wall_clock_step_drops_only_the_frame_in_flight_and_the_node_stays_engaged() {
    let dir = tempfile::tempdir().expect("tempdir");
    // a camera transport longer than its period (a frame is always in
    // flight), and an inference of 60 ms (a frame taken before a step is
    // often commanded after it)
    let base = "model: {oracle: {gain: 1.0}}\ntransport: {camera_ms: 40.0}\n\
                latency: {mode: fixed, preprocess_ms: 4.0, inference_ms: 60.0}\n";
    let steps_at_s = [20.0, 21.0, 40.0, 41.0, 60.0, 61.0];
    let faults: String = steps_at_s
        .iter()
        .enumerate()
        .map(|(i, at)| {
            let step = if i % 2 == 0 { 3600 } else { -3600 };
            format!("  - {{at_s: {at}, kind: wall_clock_step, step_s: {step}}}\n")
        })
        .collect();
    let plain = scenario(dir.path(), "plain", base);
    let stepped = scenario(dir.path(), "stepped", &format!("{base}faults:\n{faults}"));
    let (prep, a) = run(&plain, &dir.path().join("a"));
    let (_, b) = run(&stepped, &dir.path().join("b"));
    let steps: Vec<u64> = b
        .record
        .events
        .iter()
        .filter_map(|e| match e {
            RunEvent::Fault { t_ns, what, .. } if what.starts_with("wall_clock_step") => {
                Some(*t_ns)
            }
            _ => None,
        })
        .collect();
    assert_eq!(steps.len(), steps_at_s.len(), "{:?}", b.record.events);
    let in_flight = |f: &HilFrame| steps.iter().any(|&s| f.capture_ns < s && f.recv_ns >= s);
    let flying: Vec<&HilFrame> = b.frames.iter().filter(|f| in_flight(f)).collect();
    assert!(
        flying.len() >= steps.len(),
        "{} frames in flight",
        flying.len()
    );
    // the frame in flight is never steered on; every other frame is
    assert!(
        flying
            .iter()
            .all(|f| matches!(f.status, FrameStatus::Stale | FrameStatus::NotNewest)),
        "{:?}",
        flying.iter().map(|f| f.status).collect::<Vec<_>>()
    );
    assert!(
        flying.iter().any(|f| f.status == FrameStatus::Stale),
        "a frame in flight was taken, and refused as stale"
    );
    assert!(b
        .frames
        .iter()
        .filter(|f| !in_flight(f))
        .all(|f| f.status != FrameStatus::Stale));
    assert!(a.frames.iter().all(|f| f.status != FrameStatus::Stale));
    // engaged throughout, as without the steps
    let (ma, mb) = (metrics(&prep, &a.record), metrics(&prep, &b.record));
    assert_eq!((mb.interventions, mb.disengagements), (0, 0), "{mb:?}");
    assert_eq!((ma.interventions, ma.disengagements), (0, 0), "{ma:?}");
    assert!(mb.autonomous_share.unwrap_or(0.0) > 0.95, "{mb:?}");
    // each command tied to its frame, on either side of a step
    let tied = |o: &FastOutput| o.record.commands.iter().all(|c| c.frame.is_some());
    assert!(tied(&a) && tied(&b));
    assert!(b.record.commands.len() > 1000);
    let mut across = 0;
    for c in &b.record.commands {
        let f = b
            .frames
            .iter()
            .find(|f| Some(f.frame) == c.frame)
            .expect("its frame");
        assert_eq!(f.capture_ns, c.capture_ns, "the stamp mapped back");
        across += usize::from(steps.iter().any(|&s| c.capture_ns < s && c.t_ns >= s));
    }
    assert!(
        across > 0,
        "no command came after a step for a frame before it"
    );
}
