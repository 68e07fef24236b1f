//! Property tests of the PACMod core:
//! - whatever the setpoints (and their timing), the commanded position never
//!   steps more than `rotation_rate x dt` and never exceeds the clamp;
//! - after any fault or override the next frame has ENABLE=0;
//! - random frames, times and calls never panic the controller or the sim.

mod common;
use common::pacmod_loop::*;
use e2e_steer_core::can::CanFrame;
use e2e_steer_core::pacmod::*;
use proptest::prelude::*;

const PERIOD: u64 = 33 * MS;
static CHECKED: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);

fn setpoint() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -20.0f64..20.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => prop::sample::select(vec![-8.0, 8.0, 0.0, 11.0, -11.0]),
    ]
}

#[derive(Clone, Debug)]
enum Disturbance {
    Torque { raw: f64, ms: u64 },
    Fault(SimFault),
    ClearFaults,
    Engage,
    Disengage,
    Nothing,
}

fn disturbance() -> impl Strategy<Value = Disturbance> {
    prop_oneof![
        2 => (-8.0f64..8.0, 10u64..400).prop_map(|(raw, ms)| Disturbance::Torque { raw, ms }),
        1 => prop::sample::select(vec![
            SimFault::SteeringPacmodFault,
            SimFault::SteeringVehicleFault,
            SimFault::SystemFault,
            SimFault::SilenceSteeringReport,
            SimFault::SilenceAllReports,
        ])
        .prop_map(Disturbance::Fault),
        2 => Just(Disturbance::ClearFaults),
        4 => Just(Disturbance::Engage),
        1 => Just(Disturbance::Disengage),
        4 => Just(Disturbance::Nothing),
    ]
}

fn has_fault_or_override(msg: &Message) -> bool {
    match msg {
        Message::GlobalRpt(g) => g.any_fault() || g.system_override_active,
        Message::SteeringRpt(s) => s.status.any_fault() || s.status.override_active,
        _ => false,
    }
}

proptest! {
    #![proptest_config(common::proptest_config(
        48,
        "tests/pacmod_props.proptest-regressions"
    ))]

    #[test]
    fn slew_and_clamp_hold_whatever_the_setpoints(
        setpoints in prop::collection::vec((setpoint(), 1u64..200), 5..60),
        rate in 0.5f64..5.0,
        max in 1.0f64..11.0,
    ) {
        let params = PacmodParams { rotation_rate_rad_s: rate, max_steering_wheel_angle_rad: max, ..Default::default() };
        let mut l = Loop::new(params, SimParams::default());
        l.sim.set_wheel_angle_rad(0.0);
        l.run_until(200 * MS, |l| l.ctl.set_steering_setpoint(0.0, l.t_ns));
        l.ctl.request_engage(l.t_ns);
        l.run_until(l.t_ns + 150 * MS, |l| l.ctl.set_steering_setpoint(0.0, l.t_ns));
        prop_assert_eq!(l.ctl.state(), EngagementState::Engaged);
        for (sp, hold_ms) in setpoints {
            let until = l.t_ns + hold_ms * MS;
            // Refresh at ~12 Hz so the setpoint stays fresh (NaN is refused, so it may age).
            l.run_until(until, |l| if l.t_ns % (80 * MS) < TICK_NS { l.ctl.set_steering_setpoint(sp, l.t_ns) });
        }
        let steer = l.steering_sent();
        let mut engaged_pairs = 0;
        for w in steer.windows(2) {
            let ((t0, c0, _), (t1, c1, s1)) = (w[0], w[1]);
            prop_assert!(c1.position_rad.abs() <= max + 0.0005, "clamp: {} > {}", c1.position_rad, max);
            if s1 == EngagementState::Engaged {
                engaged_pairs += 1;
                let dt_s = (t1 - t0).min(2 * PERIOD) as f64 * 1e-9;
                let step = (c1.position_rad - c0.position_rad).abs();
                // + one LSB (0.001 rad) of quantisation on the wire.
                prop_assert!(step <= rate * dt_s + 0.001 + 1e-9, "step {} > {} x {}", step, rate, dt_s);
            }
        }
        prop_assert!(engaged_pairs > 0);
    }

    #[test]
    fn after_any_fault_or_override_the_next_frame_has_enable_0(
        script in prop::collection::vec((disturbance(), 5u64..300), 5..40),
        use_longitudinal in any::<bool>(),
    ) {
        let mut l = Loop::new(PacmodParams::default(), SimParams::default());
        let mut expect_disable = false;
        let mut checked = 0u32;
        for (d, after_ms) in script {
            match d {
                Disturbance::Torque { raw, ms } => l.sim.apply_driver_torque(raw, ms * MS, l.t_ns),
                Disturbance::Fault(f) => l.sim.inject_fault(f, l.t_ns),
                Disturbance::ClearFaults => {
                    for f in [SimFault::SteeringPacmodFault, SimFault::SteeringVehicleFault, SimFault::SystemFault,
                              SimFault::SilenceSteeringReport, SimFault::SilenceAllReports] {
                        l.sim.clear_fault(f, l.t_ns);
                    }
                }
                Disturbance::Engage => l.ctl.request_engage(l.t_ns),
                Disturbance::Disengage => l.ctl.request_disengage(DisengageRequest::Operator, l.t_ns),
                Disturbance::Nothing => {}
            }
            let until = l.t_ns + after_ms * MS;
            while l.t_ns < until {
                l.t_ns += TICK_NS;
                let now = l.t_ns;
                if now % (80 * MS) < TICK_NS {
                    l.ctl.set_steering_setpoint(0.1, now);
                    if use_longitudinal {
                        l.ctl.set_longitudinal(0.1, 0.0, now);
                    }
                }
                while let Some(f) = l.sim.poll_transmit(now) {
                    let msg = l.codec.decode(&f).unwrap();
                    if has_fault_or_override(&msg) {
                        expect_disable = true;
                    }
                    l.ctl.handle_frame(&f, now);
                }
                while let Some(f) = l.ctl.poll_transmit(now) {
                    let msg = l.codec.decode(&f).unwrap();
                    let enable = match msg {
                        Message::SteeringCmd(c) => c.flags.enable,
                        Message::AccelCmd(c) | Message::BrakeCmd(c) => c.flags.enable,
                        _ => false,
                    };
                    if expect_disable {
                        prop_assert!(!enable, "frame after a fault/override report has ENABLE=1: {:?}", msg);
                        checked += 1;
                        expect_disable = false;
                    }
                    if !l.ctl.state().is_armed() {
                        prop_assert!(!enable, "ENABLE=1 while {:?}", l.ctl.state());
                    }
                    l.sim.handle_frame(&f, now);
                }
                while l.ctl.poll_event().is_some() {}
            }
        }
        CHECKED.fetch_add(checked, std::sync::atomic::Ordering::Relaxed);
        eprintln!("fault/override reports followed by a checked frame so far: {}", CHECKED.load(std::sync::atomic::Ordering::Relaxed));
    }

    #[test]
    fn random_frames_times_and_calls_never_panic(
        ops in prop::collection::vec(
            (0u8..8, any::<u64>(), prop::sample::select(vec![0x10u32, 0x20, 0x12C, 0x22C, 0x32C, 0x400, 0x407, 0x200, 0x204, 0x100, 0x104, 0x128, 0x130, 0x7FF]),
             0u8..=8, any::<[u8; 8]>(), any::<f64>()),
            1..200),
    ) {
        let mut ctl = PacmodController::new(PacmodParams::default(), 0);
        let mut sim = PacmodSim::new(SimParams::default(), 0);
        let mut t = 0u64;
        for (op, dt, id, len, data, x) in ops {
            t = match op % 3 { 0 => t.saturating_add(dt % 50_000_000), 1 => t, _ => dt };
            let mut frame = CanFrame::new(id, data);
            frame.len = len;
            for b in frame.data.iter_mut().skip(usize::from(len)) { *b = 0; }
            match op {
                0 => { ctl.handle_frame(&frame, t); sim.handle_frame(&frame, t); }
                1 => ctl.set_steering_setpoint(x, t),
                2 => ctl.request_engage(t),
                3 => ctl.set_longitudinal(x, -x, t),
                4 => ctl.request_disengage(DisengageRequest::Shutdown, t),
                5 => sim.apply_driver_torque(x, dt % 1_000_000_000, t),
                _ => {
                    while let Some(f) = ctl.poll_transmit(t) { sim.handle_frame(&f, t); }
                    while let Some(f) = sim.poll_transmit(t) { ctl.handle_frame(&f, t); }
                }
            }
            let _ = ctl.next_deadline_ns();
            let _ = sim.next_deadline_ns();
            while ctl.poll_event().is_some() {}
            prop_assert!(ctl.commanded_position_rad().abs() <= ctl.params().max_steering_wheel_angle_rad);
        }
    }
}
