//! The speed core in closed loop through PACMod frames: SpeedCore ->
//! PacmodController (30 Hz scheduler, engagement) -> ACCEL_CMD / BRAKE_CMD
//! frames -> simulated PACMod with the longitudinal plant -> VEHICLE_SPEED_RPT
//! frames -> SpeedCore. The plant is deliberately unlike the controller's
//! feed-forward model.

mod speed_common;

use e2e_steer::can::CanFrame;
use e2e_steer::pacmod::controller::PacmodController;
use e2e_steer::pacmod::engagement::{
    DisengageRequest, EngagementState, PacmodEvent, TransitionCause,
};
use e2e_steer::pacmod::params::PacmodParams;
use e2e_steer::pacmod::sim::{PacmodSim, SimParams};
use e2e_steer::pacmod::{Codec, DbcVersion, Message, TxCheck, TxCheckParams};
use e2e_steer::speed::{
    LongitudinalPlant, PlantParams, SpeedCore, SpeedDisengageCause, SpeedParams,
};
use speed_common::Route;

const MS: u64 = 1_000_000;

fn route() -> Route {
    let pts: Vec<_> = (0..3000)
        .map(|i| {
            let s = i as f64;
            let v = 10.0 + 2.5 * (s / 300.0 * std::f64::consts::TAU).sin()
                - 3.0 * (-((s - 900.0) / 100.0).powi(2)).exp();
            (s, 30.0 * (s / 350.0).sin(), v, 0)
        })
        .collect();
    Route::from_xy(&pts)
}

fn mismatched_plant() -> PlantParams {
    PlantParams {
        accel_gain_m_s2: 2.6,
        brake_gain_m_s2: 6.5,
        accel_lag_s: 0.45,
        brake_lag_s: 0.3,
        rolling_m_s2: 0.2,
        aero_1_m: 0.0003,
        grade_rad: 0.0,
    }
}

#[derive(Default)]
struct Log {
    /// (t, measured speed, clipped target, shaped target)
    samples: Vec<(f64, f64, f64, f64)>,
    both_pedals_frames: usize,
    max_accel_sent: f64,
    max_brake_sent: f64,
    speed_disengage: Vec<(f64, SpeedDisengageCause)>,
    transitions: Vec<(f64, EngagementState, TransitionCause)>,
    enabled_pedal_frames_after_disengage: usize,
}

/// Runs `seconds`; `pose_offset(t)` shifts the pose sideways (m).
fn run(seconds: f64, pose_offset: impl Fn(f64) -> f64) -> Log {
    let route = route();
    let params = SpeedParams::default();
    let limits = params.target_limits();
    let mut core = SpeedCore::new(params, &route.trajectory()).unwrap();
    let plant = LongitudinalPlant::new(mismatched_plant(), 0.0);
    let mut sim = PacmodSim::with_plant(SimParams::default(), plant, 0);
    let mut ctrl = PacmodController::new(PacmodParams::default(), 0);
    let codec = Codec::new(DbcVersion::V3_4);
    // the transmit check, as the node core applies it (pedals in use)
    let mut check = TxCheck::new(TxCheckParams::new(&PacmodParams::default(), 4.5, true));
    let mut log = Log::default();
    let (mut last_accel, mut last_brake) = (0.0f64, 0.0f64);
    let mut next_tick = 0u64;
    let mut disengaged_by_speed = false;
    let mut engage_requested = false;
    let end = (seconds * 1e9) as u64;
    let mut t = 0u64;
    while t < end {
        while let Some(f) = sim.poll_transmit(t) {
            if let Ok(Message::VehicleSpeedRpt(r)) = codec.decode(&f) {
                core.on_speed_report(r.speed_m_s, r.valid, t);
            }
            check.on_rx(&f, t);
            ctrl.handle_frame(&f, t);
        }
        if t >= next_tick {
            next_tick += 33_333_333;
            let t_s = t as f64 * 1e-9;
            let d = sim.plant().distance_m();
            let (x, y, yaw, expert) = route.at(d);
            let off = pose_offset(t_s);
            core.on_pose(x - off * yaw.sin(), y + off * yaw.cos(), yaw, t);
            ctrl.set_position_m(x, y);
            ctrl.set_steering_setpoint(0.0, t);
            let engaged = ctrl.state() == EngagementState::Engaged;
            let out = core.tick(t, engaged);
            ctrl.set_longitudinal(out.pedals.accel_ratio, out.pedals.brake_ratio, t);
            if let Some(cause) = out.disengage {
                log.speed_disengage.push((t_s, cause));
                ctrl.request_disengage(DisengageRequest::SpeedControl, t);
                disengaged_by_speed = true;
            }
            // The operator engages once reports flow.
            if t_s >= 0.5 && !engage_requested {
                engage_requested = true;
                check.engage_requested();
                ctrl.request_engage(t);
            }
            let v = sim.plant().speed_m_s();
            log.samples
                .push((t_s, v, limits.clipped(expert), out.target.speed_m_s));
        }
        if !ctrl.state().is_armed() {
            check.disarmed();
        }
        while let Some(f) = ctrl.poll_transmit(t) {
            assert_eq!(
                check.check(&f, ctrl.state().is_armed(), t),
                Ok(()),
                "the transmit check refused the real speed controller's frame {f:?} at {t}"
            );
            check_pedal_frame(
                &codec,
                &f,
                &mut last_accel,
                &mut last_brake,
                &mut log,
                disengaged_by_speed,
            );
            sim.handle_frame(&f, t);
        }
        while let Some(ev) = ctrl.poll_event() {
            if let PacmodEvent::Transition {
                t_ns, to, cause, ..
            } = ev
            {
                log.transitions.push((t_ns as f64 * 1e-9, to, cause));
            }
        }
        t += MS;
    }
    log
}

fn check_pedal_frame(
    codec: &Codec,
    f: &CanFrame,
    last_accel: &mut f64,
    last_brake: &mut f64,
    log: &mut Log,
    after_disengage: bool,
) {
    match codec.decode(f) {
        Ok(Message::AccelCmd(c)) => {
            *last_accel = if c.flags.enable { c.pedal } else { 0.0 };
            log.max_accel_sent = log.max_accel_sent.max(c.pedal);
            if after_disengage && c.flags.enable {
                log.enabled_pedal_frames_after_disengage += 1;
            }
        }
        Ok(Message::BrakeCmd(c)) => {
            *last_brake = if c.flags.enable { c.pedal } else { 0.0 };
            log.max_brake_sent = log.max_brake_sent.max(c.pedal);
            if after_disengage && c.flags.enable {
                log.enabled_pedal_frames_after_disengage += 1;
            }
        }
        _ => return,
    }
    if *last_accel > 0.0 && *last_brake > 0.0 {
        log.both_pedals_frames += 1;
    }
}

#[test]
fn tracks_80_percent_of_the_expert_through_pacmod_frames() {
    let log = run(150.0, |_| 0.0);
    let engaged_at = log
        .transitions
        .iter()
        .find(|(_, to, _)| *to == EngagementState::Engaged)
        .map(|(t, _, _)| *t)
        .expect("never engaged");
    assert!(engaged_at < 1.0, "engaged at {engaged_at} s");
    assert!(
        log.transitions
            .iter()
            .all(|(_, to, _)| *to != EngagementState::Disengaged
                && *to != EngagementState::Faulted
                && *to != EngagementState::Overridden),
        "{:?}",
        log.transitions
    );
    let after: Vec<_> = log.samples.iter().filter(|s| s.0 >= 10.0).collect();
    let rms = (after.iter().map(|s| (s.1 - s.2).powi(2)).sum::<f64>() / after.len() as f64).sqrt();
    let over = log
        .samples
        .iter()
        .map(|s| s.1 - s.2)
        .fold(f64::MIN, f64::max);
    let dist_m: f64 = log
        .samples
        .windows(2)
        .map(|w| 0.5 * (w[0].1 + w[1].1) * (w[1].0 - w[0].0))
        .sum();
    eprintln!(
        "through PACMod: rms after 10 s {rms:.3} m/s, max over clipped target {over:.3} m/s, \
         max accel {:.3}, max brake {:.3}, {dist_m:.0} m",
        log.max_accel_sent, log.max_brake_sent
    );
    assert!(rms <= 0.5, "RMS {rms}");
    assert!(over <= 0.5, "over target by {over}");
    assert_eq!(
        log.both_pedals_frames, 0,
        "ACCEL_CMD and BRAKE_CMD pressed together"
    );
    assert!(
        log.max_brake_sent > 0.0,
        "the profile never needed the brake: test too weak"
    );
    assert!(log.speed_disengage.is_empty(), "{:?}", log.speed_disengage);
}

#[test]
fn off_route_through_pacmod_ramps_down_and_disengages_with_cause() {
    // GNSS jump 80 m to the side at 30 s.
    let log = run(60.0, |t| if t >= 30.0 { 80.0 } else { 0.0 });
    assert_eq!(log.speed_disengage.len(), 1, "{:?}", log.speed_disengage);
    let (t_s, cause) = log.speed_disengage[0];
    assert!(
        matches!(cause, SpeedDisengageCause::OffRoute(_)),
        "{cause:?}"
    );
    let v_at = log
        .samples
        .iter()
        .find(|s| s.0 >= t_s)
        .map(|s| s.1)
        .unwrap();
    assert!(v_at <= 0.2, "still moving at {v_at} m/s");
    // The target ramped down at the configured 1 m/s^2 after a 2 s hold.
    let shaped_at = |t: f64| log.samples.iter().find(|s| s.0 >= t).map(|s| s.3).unwrap();
    assert!((shaped_at(31.9) - shaped_at(29.9)).abs() < 0.3, "not held");
    assert!(shaped_at(36.0) < shaped_at(32.5) - 2.0, "not ramping");
    let (_, to, why) = *log
        .transitions
        .iter()
        .find(|(t, _, _)| *t >= t_s)
        .expect("the PACMod layer did not disengage");
    assert_eq!(to, EngagementState::Disengaged);
    assert_eq!(
        why,
        TransitionCause::Requested(DisengageRequest::SpeedControl)
    );
    assert_eq!(
        log.enabled_pedal_frames_after_disengage, 0,
        "pedals still enabled"
    );
    assert_eq!(log.both_pedals_frames, 0);
}
