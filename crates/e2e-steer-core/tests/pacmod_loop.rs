//! Controller + simulated PACMod exchanging frames in-process with simulated
//! time: engage, hold, driver torque -> intervention and ENABLE=0 within one
//! command cycle, re-engage through the clear-override sequence; faults,
//! missing reports and stale setpoints disengage; turning with the model is
//! not an intervention.

mod common;
use common::pacmod_loop::*;
use e2e_steer_core::pacmod::*;

const PERIOD: u64 = 33 * MS;

fn engage_and_wait(l: &mut Loop, setpoint: impl Fn(u64) -> f64 + Copy, within_ns: u64) -> u64 {
    l.ctl.request_engage(l.t_ns);
    let start = l.t_ns;
    l.run_until(start + within_ns, |l| model_at_12hz(l, setpoint));
    assert_eq!(
        l.ctl.state(),
        EngagementState::Engaged,
        "events: {:?}",
        l.events
    );
    start
}

#[test]
fn ten_seconds_engage_hold_intervene_reengage() {
    let sim_params = SimParams {
        override_delay_ms: 0,
        ..Default::default()
    };
    let mut l = Loop::new(PacmodParams::default(), sim_params);
    l.sim.set_wheel_angle_rad(0.3);
    let sweep = |t: u64| 1.0 * (2.0 * std::f64::consts::PI * 0.2 * (t as f64 * 1e-9)).sin();

    // 0..1 s disengaged: ENABLE=0, position follows the measured wheel.
    l.run_until(1000 * MS, |l| model_at_12hz(l, |_| 0.0));
    let steer = l.steering_sent();
    assert!(
        steer.len() >= 29,
        "30 Hz re-send while disengaged: {}",
        steer.len()
    );
    for (t, c, _) in &steer {
        assert!(!c.flags.enable && !c.flags.clear_override && !c.flags.ignore_overrides);
        if *t > 100 * MS {
            assert!(
                (c.position_rad - 0.3).abs() < 1e-3,
                "disengaged command = measured: {c:?}"
            );
        }
    }

    // Engage: clear-override frame, then enable frame one cycle later.
    let n0 = l.sent.len();
    let t_engage = engage_and_wait(&mut l, sweep, 200 * MS);
    let seq: Vec<_> = l.sent[n0..]
        .iter()
        .filter_map(|s| s.steering().map(|c| (s.t_ns, c.flags)))
        .collect();
    assert!(seq[0].1.clear_override && !seq[0].1.enable, "{seq:?}");
    assert!(!seq[1].1.clear_override && seq[1].1.enable, "{seq:?}");
    assert!(
        seq[1].0 - seq[0].0 >= PERIOD - MS,
        "two separate frames one cycle apart"
    );
    assert!(seq[0].0 - t_engage <= 2 * MS, "engaging starts at once");

    // Turning with the model (a 1 rad sweep) is not an intervention.
    l.run_until(4000 * MS, |l| model_at_12hz(l, sweep));
    assert!(l.interventions().is_empty(), "{:?}", l.interventions());
    assert_eq!(l.ctl.state(), EngagementState::Engaged);
    // Hold 0.5 rad: the wheel settles there.
    l.run_until(5000 * MS, |l| model_at_12hz(l, |_| 0.5));
    assert!(
        (l.sim.wheel_angle_rad() - 0.5).abs() < 0.02,
        "wheel {}",
        l.sim.wheel_angle_rad()
    );

    // Driver torque.
    let t_torque = l.t_ns;
    l.sim.apply_driver_torque(5.0, 500 * MS, t_torque);
    let n1 = l.sent.len();
    l.run_until(5200 * MS, |l| model_at_12hz(l, |_| 0.5));
    let iv = l.interventions();
    assert_eq!(iv.len(), 1, "{iv:?}");
    let rec = iv[0];
    assert!(
        rec.t_ns - t_torque <= 34 * MS,
        "detected at the first report: {} ms",
        (rec.t_ns - t_torque) / MS
    );
    // The simulated PACMod sends GLOBAL_RPT (SYSTEM_OVERRIDE_ACTIVE) before
    // STEERING_RPT in each burst: the record still names the steering.
    assert_eq!(rec.cause, InterventionCause::SteeringOverride, "{rec:?}");
    assert!((rec.speed_m_s.unwrap() - 10.0).abs() < 0.1);
    assert!((rec.measured_angle_rad - 0.5).abs() < 0.05);
    assert!(rec.engaged_for_ns > 3_000 * MS);
    let first_after = l.sent[n1..]
        .iter()
        .find(|s| s.t_ns >= rec.t_ns && s.steering().is_some())
        .unwrap();
    assert!(!first_after.flags().enable);
    assert!(
        first_after.t_ns - rec.t_ns <= PERIOD,
        "ENABLE=0 within one command cycle"
    );
    eprintln!(
        "torque -> intervention ({:?}) {:.2} ms, intervention -> ENABLE=0 frame {:.2} ms",
        rec.cause,
        (rec.t_ns - t_torque) as f64 / 1e6,
        (first_after.t_ns - rec.t_ns) as f64 / 1e6
    );
    for s in l.sent[n1..].iter().filter(|s| s.t_ns >= rec.t_ns) {
        assert!(
            !s.flags().enable,
            "no ENABLE=1 after the intervention: {s:?}"
        );
    }
    assert!(
        l.sim.steering_override_latched(),
        "the simulated PACMod latched the override"
    );
    assert_eq!(l.ctl.state(), EngagementState::Overridden);

    // Engage requests are refused while overridden; no automatic re-engage.
    l.ctl.request_engage(l.t_ns);
    l.run_until(6500 * MS, |l| model_at_12hz(l, |_| 0.0));
    assert_eq!(
        l.ctl.state(),
        EngagementState::Disengaged,
        "released after the driver let go"
    );
    assert!(l
        .events
        .iter()
        .any(|e| matches!(e, PacmodEvent::EngageRejected { .. })));

    // Re-engage through the clear-override sequence.
    let n2 = l.sent.len();
    engage_and_wait(&mut l, |_| 0.0, 200 * MS);
    assert!(!l.sim.steering_override_latched() && l.sim.steering_enabled());
    assert!(l.sent[n2..]
        .iter()
        .any(|s| s.flags().clear_override && !s.flags().enable));
    l.run_until(10_000 * MS, |l| model_at_12hz(l, |_| 0.0));
    assert_eq!(l.ctl.state(), EngagementState::Engaged);
    assert!(l.sim.wheel_angle_rad().abs() < 0.02);

    // Timing over the whole run: 30 Hz steering, frames >= 0.5 ms apart.
    let steer = l.steering_sent();
    for w in steer.windows(2) {
        let dt = w[1].0 - w[0].0;
        assert!(dt <= PERIOD + TICK_NS, "steering gap {dt} ns");
    }
    for w in l.sent.windows(2) {
        assert!(w[1].t_ns - w[0].t_ns >= 500_000, "frames too close");
    }
    let c = l.ctl.counters();
    assert_eq!(c.interventions, 1);
    assert_eq!(c.rx_malformed, 0);
    assert_eq!(c.tx_clamped, 0);
    eprintln!(
        "10 s loop: {} frames sent, {} reports, counters {c:?}",
        l.sent.len(),
        l.reports.len()
    );
}

#[test]
fn a_system_override_that_names_no_subsystem_is_recorded_after_the_cause_window() {
    let mut l = Loop::new(PacmodParams::default(), SimParams::default());
    l.run_until(300 * MS, |l| model_at_12hz(l, |_| 0.0));
    engage_and_wait(&mut l, |_| 0.0, 200 * MS);
    // A GLOBAL_RPT like the simulator's, with SYSTEM_OVERRIDE_ACTIVE only.
    let last_global = l
        .reports
        .iter()
        .rev()
        .find_map(|(_, f)| match l.codec.decode(f) {
            Ok(Message::GlobalRpt(g)) => Some(g),
            _ => None,
        })
        .unwrap();
    let g = GlobalRpt {
        system_override_active: true,
        ..last_global
    };
    let t0 = l.t_ns;
    let frame = l
        .codec
        .encode(&Message::GlobalRpt(g), &mut EncodeStats::default());
    l.ctl.handle_frame(&frame, t0);
    assert_eq!(
        l.ctl.state(),
        EngagementState::Overridden,
        "disengages at once"
    );
    l.run_until(t0 + 40 * MS, |l| model_at_12hz(l, |_| 0.0));
    assert!(
        l.interventions().is_empty(),
        "waits for a subsystem to name itself"
    );
    l.run_until(t0 + 100 * MS, |l| model_at_12hz(l, |_| 0.0));
    let iv = l.interventions();
    assert_eq!(iv.len(), 1, "{iv:?}");
    assert_eq!(iv[0].cause, InterventionCause::SystemOverride);
    assert_eq!(iv[0].t_ns, t0, "stamped when it was detected");
    assert_eq!(l.ctl.counters().interventions, 1);

    // At shutdown a record still being completed is published at once.
    l.run_until(l.t_ns + 2000 * MS, |l| model_at_12hz(l, |_| 0.0));
    engage_and_wait(&mut l, |_| 0.0, 200 * MS);
    let t1 = l.t_ns;
    l.ctl.handle_frame(&frame, t1);
    l.ctl.finish_intervention();
    while let Some(e) = l.ctl.poll_event() {
        l.events.push(e);
    }
    let iv = l.interventions();
    assert_eq!(iv.len(), 2, "{iv:?}");
    assert_eq!(
        (iv[1].t_ns, iv[1].cause),
        (t1, InterventionCause::SystemOverride)
    );
}

#[test]
fn sustained_torque_alone_is_an_intervention_short_or_light_torque_is_not() {
    let params = PacmodParams {
        intervention_on_user_interaction: false,
        ..Default::default()
    };
    let sim_params = SimParams {
        override_torque_raw: 100.0,
        ..Default::default()
    };
    let mut l = Loop::new(params, sim_params);
    l.run_until(300 * MS, |l| model_at_12hz(l, |_| 0.0));
    engage_and_wait(&mut l, |_| 0.0, 200 * MS);
    // Light hands on the wheel while it turns with the model.
    let sweep = |t: u64| 2.0 * (t as f64 * 1e-9).sin();
    l.sim.apply_driver_torque(1.5, 2000 * MS, l.t_ns);
    l.run_until(l.t_ns + 2000 * MS, |l| model_at_12hz(l, sweep));
    // A short strong spike (< 100 ms).
    l.sim.apply_driver_torque(-4.0, 60 * MS, l.t_ns);
    l.run_until(l.t_ns + 500 * MS, |l| model_at_12hz(l, sweep));
    assert!(l.interventions().is_empty(), "{:?}", l.interventions());
    assert_eq!(l.ctl.state(), EngagementState::Engaged);
    // Sustained torque over the threshold.
    let t0 = l.t_ns;
    l.sim.apply_driver_torque(-2.5, 1000 * MS, t0);
    let n = l.sent.len();
    l.run_until(t0 + 400 * MS, |l| model_at_12hz(l, sweep));
    let iv = l.interventions();
    assert_eq!(iv.len(), 1);
    assert_eq!(iv[0].cause, InterventionCause::Torque);
    assert_eq!(iv[0].raw_torque, -2.5);
    let dt = iv[0].t_ns - t0;
    // The timer runs from the first AUX sample over threshold (<= one report
    // period after the torque starts) and fires at the first sample >= 100 ms
    // after it.
    assert!(
        (100 * MS..=100 * MS + 2 * 34 * MS).contains(&dt),
        "after the configured 100 ms: {} ms",
        dt / MS
    );
    let first = l.sent[n..].iter().find(|s| s.t_ns >= iv[0].t_ns).unwrap();
    assert!(!first.flags().enable && first.t_ns - iv[0].t_ns <= PERIOD);
}

#[test]
fn fault_missing_reports_and_stale_setpoint_disengage_with_cause() {
    let mut l = Loop::new(PacmodParams::default(), SimParams::default());
    l.run_until(300 * MS, |l| model_at_12hz(l, |_| 0.0));

    // Fault bit.
    engage_and_wait(&mut l, |_| 0.2, 200 * MS);
    l.sim.inject_fault(SimFault::SteeringPacmodFault, l.t_ns);
    let n = l.sent.len();
    l.run_until(l.t_ns + 100 * MS, |l| model_at_12hz(l, |_| 0.2));
    let last = *l.transitions().last().unwrap();
    assert_eq!(last.2, EngagementState::Faulted);
    assert!(matches!(last.3, TransitionCause::Fault(_)), "{last:?}");
    assert!(l.sent[n..]
        .iter()
        .filter(|s| s.t_ns >= last.0)
        .all(|s| !s.flags().enable));
    l.ctl.request_engage(l.t_ns);
    assert!(matches!(
        l.ctl.poll_event(),
        Some(PacmodEvent::EngageRejected { .. })
    ));
    l.sim.clear_fault(SimFault::SteeringPacmodFault, l.t_ns);
    l.run_until(l.t_ns + 100 * MS, |l| model_at_12hz(l, |_| 0.2));
    assert_eq!(l.ctl.state(), EngagementState::Disengaged);

    // STEERING_RPT stops arriving.
    engage_and_wait(&mut l, |_| 0.2, 200 * MS);
    let t0 = l.t_ns;
    l.sim.inject_fault(SimFault::SilenceSteeringReport, t0);
    l.run_until(t0 + 200 * MS, |l| model_at_12hz(l, |_| 0.2));
    let last = *l.transitions().last().unwrap();
    assert_eq!(
        last.3,
        TransitionCause::ReportTimeout(ReportSource::Steering)
    );
    assert!(
        last.0 - t0 <= 100 * MS + 34 * MS,
        "within the 100 ms bound (+ one report period)"
    );
    l.sim.clear_fault(SimFault::SilenceSteeringReport, l.t_ns);
    l.run_until(l.t_ns + 100 * MS, |l| model_at_12hz(l, |_| 0.2));

    // The model stops publishing.
    engage_and_wait(&mut l, |_| 0.2, 200 * MS);
    let t0 = l.t_ns;
    let n = l.sent.len();
    l.run_until(t0 + 500 * MS, |_| {});
    let last = *l.transitions().last().unwrap();
    assert_eq!(
        (last.2, last.3),
        (EngagementState::Disengaged, TransitionCause::SetpointStale)
    );
    let first = l.sent[n..].iter().find(|s| s.t_ns >= last.0).unwrap();
    assert!(!first.flags().enable && first.t_ns - last.0 <= 2 * MS);
    assert_eq!(l.interventions().len(), 0);
}
