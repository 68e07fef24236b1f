//! The node core's control half (ControlCore) against the simulated PACMod
//! in simulated time, through the same Endpoint calls the live node's
//! driver loop and replay make: engagement, steering that follows the
//! estimates, and the watchdogs (camera silence, inference stall, bad
//! angles) dropping ENABLE on the next command.

use e2e_steer::can::Endpoint;
use e2e_steer::can::{CanFrame, TimedFrame};
use e2e_steer::node::{
    CanBusFault, ControlCore, ControlCoreParams, ControlInput, Estimate, NodeDisengageCause,
    NodeOutput,
};
use e2e_steer::pacmod::{Codec, DbcVersion, EngagementState, Message, PacmodSim, SimParams};
use e2e_steer::time::{MonoTime, RosTime};

const fn mono(ns: u64) -> MonoTime {
    MonoTime::from_ns(ns)
}

const MS: u64 = 1_000_000;
const STEP_NS: u64 = 500_000;

struct Bench {
    core: ControlCore,
    sim: PacmodSim,
    codec: Codec,
    t: u64,
    /// (time, enable, position) of every STEERING_CMD
    steering: Vec<(u64, bool, f64)>,
    outputs: Vec<NodeOutput>,
    seq: u64,
}

impl Drop for Bench {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            self.assert_no_tx_violation();
        }
    }
}

impl Bench {
    fn new() -> Self {
        Self::with_params(&ControlCoreParams::default())
    }

    fn with_params(params: &ControlCoreParams) -> Self {
        Self {
            core: ControlCore::new(params, None, 0),
            sim: PacmodSim::new(SimParams::default(), 0),
            codec: Codec::new(DbcVersion::V3_4),
            t: 0,
            steering: Vec::new(),
            outputs: Vec::new(),
            seq: 0,
        }
    }

    /// Advances simulated time, exchanging frames both ways.
    fn run_for(&mut self, dur_ns: u64, mut each_step: impl FnMut(&mut Self)) {
        let end = self.t + dur_ns;
        while self.t < end {
            self.t += STEP_NS;
            let now = self.t;
            each_step(self);
            if self.core.next_deadline().is_some_and(|d| d <= now) {
                self.core.handle_timeout(now);
            }
            while let Some(f) = self.core.poll_transmit(now) {
                self.record(&f, now);
                self.sim.handle_frame(&f, now);
            }
            while let Some(f) = self.sim.poll_transmit(now) {
                self.core.handle_frame(
                    &TimedFrame {
                        t_ns: now,
                        frame: f,
                    },
                    now,
                );
            }
            while let Some(o) = self.core.poll_output() {
                self.outputs.push(o);
            }
        }
    }

    /// The transmit check refuses nothing the real upstream code sends.
    fn assert_no_tx_violation(&self) {
        assert_eq!(
            self.core.tx_check().violations(),
            0,
            "{:?}",
            self.core.tx_check().last_violation()
        );
        assert!(self.core.tx_check().checked() > 0);
    }

    fn record(&mut self, f: &CanFrame, now: u64) {
        if let Ok(Message::SteeringCmd(c)) = self.codec.decode(f) {
            self.steering.push((now, c.flags.enable, c.position_rad));
        }
    }

    fn estimate(&mut self, angle_rad: f64) {
        self.seq += 1;
        let now = self.t;
        let e = Estimate {
            frame_seq: self.seq,
            frame_stamp_ns: RosTime::from_ns(now.saturating_sub(20 * MS)),
            frame_recv_ns: mono(now.saturating_sub(15 * MS)),
            preprocessed_ns: mono(now.saturating_sub(5 * MS)),
            inferred_ns: mono(now.saturating_sub(MS)),
            model_angle_rad: angle_rad,
            frame_id: e2e_steer::node::FrameId::new("interfacea_link2"),
        };
        self.core.handle_input(ControlInput::Estimate(e), now);
    }

    fn frame_seen(&mut self) {
        let now = self.t;
        self.core
            .handle_input(ControlInput::FrameSeen { recv_ns: mono(now) }, now);
    }

    /// Camera at 30 Hz and estimates at 12 Hz of `angle`.
    fn drive_with(&mut self, dur_ns: u64, angle: f64) {
        let start = self.t;
        let (mut next_frame, mut next_est) = (start, start);
        self.run_for(dur_ns, |b| {
            if b.t >= next_frame {
                b.frame_seen();
                next_frame += 33 * MS;
            }
            if b.t >= next_est {
                b.estimate(angle);
                next_est += 83 * MS;
            }
        });
    }

    fn engage(&mut self) {
        let now = self.t;
        self.core.handle_input(ControlInput::Engage(true), now);
    }

    fn disengaged_causes(&self) -> Vec<NodeDisengageCause> {
        self.outputs
            .iter()
            .filter_map(|o| match o {
                NodeOutput::Disengaged { cause, .. } => Some(*cause),
                _ => None,
            })
            .collect()
    }

    /// The latest 1 Hz diagnostics snapshot.
    fn last_diagnostics(&self) -> Option<&e2e_steer::node::Diagnostics> {
        self.outputs.iter().rev().find_map(|o| match o {
            NodeOutput::Diagnostics(d) => Some(&**d),
            _ => None,
        })
    }

    fn first_disabled_cmd_after(&self, t: u64) -> Option<u64> {
        self.steering
            .iter()
            .find(|(ts, en, _)| *ts >= t && !*en)
            .map(|(ts, _, _)| *ts)
    }
}

fn engaged_bench(angle: f64) -> Bench {
    let mut b = Bench::new();
    b.drive_with(300 * MS, angle);
    b.engage();
    b.drive_with(2000 * MS, angle);
    assert_eq!(
        b.core.state(),
        EngagementState::Engaged,
        "outputs: {:?}",
        b.outputs
    );
    b
}

#[test]
fn engaged_steering_follows_the_estimates_within_the_rate_limit() {
    let mut b = engaged_bench(0.0);
    let t0 = b.t;
    b.drive_with(3000 * MS, 1.0);
    // STEERING_CMD goes out at least every command period while engaged
    let cmds: Vec<_> = b.steering.iter().filter(|(t, _, _)| *t >= t0).collect();
    for w in cmds.windows(2) {
        assert!(
            w[1].0 - w[0].0 <= 34 * MS,
            "gap {} ms",
            (w[1].0 - w[0].0) / MS
        );
    }
    // slewed towards 1.0 at <= 3 rad/s and then holding it
    let last = cmds.last().unwrap();
    assert!(last.1, "enabled");
    assert!((last.2 - 1.0).abs() < 1e-3, "position {}", last.2);
    for w in cmds.windows(2) {
        let dt = (w[1].0 - w[0].0) as f64 * 1e-9;
        assert!((w[1].2 - w[0].2).abs() <= 3.0 * dt.min(2.0 * 0.033) + 1e-3);
    }
    // a fresh setpoint is sent at once, not at the next cycle
    let e2e = b.core.latency().end_to_end.quantile_ns(0.99).unwrap();
    assert!(
        e2e <= 16 * MS,
        "frame received -> CAN written p99 {} ms",
        e2e / MS
    );
    let n_cmds = b
        .outputs
        .iter()
        .filter(|o| matches!(o, NodeOutput::SteeringCommand(_)))
        .count();
    assert!(n_cmds > 50, "{n_cmds}");
}

#[test]
fn camera_silence_disengages_with_enable_zero_on_the_next_command() {
    let mut b = engaged_bench(0.2);
    let t_stop = b.t;
    // estimates keep coming (e.g. from an old frame), but no camera frames
    let mut next_est = b.t;
    b.run_for(1000 * MS, |b| {
        if b.t >= next_est {
            b.estimate(0.2);
            next_est += 83 * MS;
        }
    });
    assert!(
        b.disengaged_causes()
            .contains(&NodeDisengageCause::CameraTimeout),
        "{:?}",
        b.outputs
    );
    let off = b.first_disabled_cmd_after(t_stop).expect("ENABLE=0 sent");
    // camera timeout 250 ms + at most one command cycle
    assert!(
        off - t_stop <= (250 + 34) * MS,
        "{} ms",
        (off - t_stop) / MS
    );
    assert_ne!(b.core.state(), EngagementState::Engaged);
}

#[test]
fn inference_stall_and_non_finite_angles_disengage() {
    let mut b = engaged_bench(0.1);
    let t_stop = b.t;
    b.run_for(1000 * MS, |b| {
        if b.t % (33 * MS) < STEP_NS {
            b.frame_seen();
        }
    });
    let off = b.first_disabled_cmd_after(t_stop).expect("ENABLE=0 sent");
    assert!(
        off - t_stop <= (300 + 34) * MS,
        "{} ms",
        (off - t_stop) / MS
    );
    assert_ne!(b.core.state(), EngagementState::Engaged);

    let mut b = engaged_bench(0.1);
    let t_nan = b.t;
    b.estimate(f64::NAN);
    b.run_for(100 * MS, |_| {});
    assert!(b
        .disengaged_causes()
        .contains(&NodeDisengageCause::NonFiniteAngle));
    let off = b.first_disabled_cmd_after(t_nan).expect("ENABLE=0 sent");
    assert!(off - t_nan <= 34 * MS, "{} ms", (off - t_nan) / MS);
}

#[test]
fn can_bus_faults_disengage_at_once_and_other_error_frames_do_not() {
    use e2e_steer::can::error_frame::{class, ctrl, CAN_ERR_FLAG};
    use e2e_steer::can::{BusEvent, CanBusError, DownCause, ErrorFrame, SendError};
    let error_frame = |classes: u32, data: [u8; 8]| BusEvent::Error {
        t_ns: 0,
        error: CanBusError::ErrorFrame(ErrorFrame::from_raw(CAN_ERR_FLAG | classes, &data)),
    };
    let bus_off = error_frame(class::BUS_OFF, [0; 8]);
    let passive = error_frame(class::CONTROLLER, [0, ctrl::TX_PASSIVE, 0, 0, 0, 0, 0, 0]);
    let lost = error_frame(class::LOST_ARBITRATION, [0; 8]);
    let tx_failed = BusEvent::Error {
        t_ns: 0,
        error: CanBusError::TxFailed {
            id: 0x12C,
            errno: 105,
        },
    };
    let down = BusEvent::InterfaceDown {
        t_ns: 0,
        cause: DownCause::AdminDown,
    };
    type Inject = Box<dyn Fn(&mut Bench)>;
    let event = |e: BusEvent| -> Inject {
        Box::new(move |b: &mut Bench| {
            let now = b.t;
            b.core.handle_bus_event(&e, now);
        })
    };
    let send_error = |e: SendError| -> Inject {
        Box::new(move |b: &mut Bench| {
            let now = b.t;
            b.core.handle_send_error(e, now);
        })
    };
    let cases: Vec<(&str, Inject, Option<CanBusFault>)> = vec![
        ("bus-off", event(bus_off), Some(CanBusFault::BusOff)),
        (
            "transmit refused",
            event(tx_failed),
            Some(CanBusFault::TxFailed {
                id: 0x12C,
                errno: 105,
            }),
        ),
        (
            "interface down",
            event(down),
            Some(CanBusFault::InterfaceDown),
        ),
        (
            "adapter queue full",
            send_error(SendError::QueueFull {
                id: 0x12C,
                capacity: 64,
            }),
            Some(CanBusFault::TxQueueFull { id: 0x12C }),
        ),
        (
            "send on a down interface",
            send_error(SendError::InterfaceDown { id: 0x12C }),
            Some(CanBusFault::InterfaceDown),
        ),
        ("error-passive", event(passive), None),
        ("lost arbitration", event(lost), None),
    ];
    for (name, inject, expect) in cases {
        let mut b = engaged_bench(0.1);
        let t_fault = b.t;
        inject(&mut b);
        b.drive_with(200 * MS, 0.1);
        let causes = b.disengaged_causes();
        match expect {
            Some(fault) => {
                assert_eq!(causes, vec![NodeDisengageCause::CanBus(fault)], "{name}");
                // ENABLE=0 with the very next frame the core sends
                let next = b.steering.iter().find(|s| s.0 >= t_fault).expect(name);
                assert!(!next.1, "{name}: ENABLE=1 after the fault");
                assert!(
                    next.0 - t_fault <= MS,
                    "{name}: {} ms",
                    (next.0 - t_fault) / MS
                );
                assert_ne!(b.core.state(), EngagementState::Engaged, "{name}");
                // and it stays off until an explicit re-engage
                b.drive_with(500 * MS, 0.1);
                assert!(
                    b.steering.iter().filter(|s| s.0 >= t_fault).all(|s| !s.1),
                    "{name}"
                );
                b.engage();
                b.drive_with(1000 * MS, 0.1);
                assert_eq!(
                    b.core.state(),
                    EngagementState::Engaged,
                    "{name}: re-engaged"
                );
            }
            None => {
                assert!(causes.is_empty(), "{name}: {causes:?}");
                assert_eq!(b.core.state(), EngagementState::Engaged, "{name}");
            }
        }
        // counted either way (the 1 Hz diagnostics after the fault)
        b.drive_with(1100 * MS, 0.1);
        let d = b.last_diagnostics().expect("diagnostics");
        assert_eq!(d.can_bus_errors + d.can_send_errors, 1, "{name}: {d:?}");
    }
}

#[test]
fn driver_torque_is_one_intervention_and_never_re_engages_by_itself() {
    let mut b = engaged_bench(0.3);
    let now = b.t;
    b.sim.apply_driver_torque(5.0, 300 * MS, now);
    b.drive_with(2000 * MS, 0.3);
    let n = b
        .outputs
        .iter()
        .filter(|o| {
            matches!(
                o,
                NodeOutput::Pacmod(e2e_steer::pacmod::PacmodEvent::Intervention(_))
            )
        })
        .count();
    assert_eq!(n, 1, "{:?}", b.outputs);
    assert_ne!(b.core.state(), EngagementState::Engaged);
    let off = b.first_disabled_cmd_after(now).unwrap();
    assert!(off - now <= 100 * MS, "{} ms", (off - now) / MS);
    assert!(b.steering.iter().rev().take(10).all(|(_, en, _)| !en));
}

/// Camera frames every 33.5 ms (drifting against the 33 ms re-send period),
/// inference at every frame, each estimate 7.0 or 7.5 ms after its frame.
/// With the bus cleared for the expected setpoint (the default), every
/// fresh STEERING_CMD goes out in the step its estimate arrives, also those
/// of the slow frames (one in 25 here takes 11 ms instead of 7); without it
/// (`clear_margin_us: 0`), the periodic re-send just before holds most of
/// them back by the spacing.
#[test]
fn fresh_setpoints_do_not_wait_behind_periodic_re_sends() {
    for (margin_us, slow_every) in [(3000, 0), (3000, 25), (0, 0)] {
        let mut params = ControlCoreParams::default();
        params.node.inference_rate_hz = 30.0;
        params.pacmod.clear_margin_us = margin_us;
        let mut b = Bench::with_params(&params);
        let (mut next_frame, mut due, mut frames) = (10 * MS, Vec::new(), 0u64);
        let mut estimates = Vec::new();
        b.run_for(10_000 * MS, |b| {
            if b.t >= next_frame {
                b.frame_seen();
                frames += 1;
                let latency = if slow_every > 0 && frames % slow_every == 12 {
                    11 * MS
                } else if (b.t / MS) % 2 == 0 {
                    7 * MS
                } else {
                    7 * MS + STEP_NS
                };
                due.push((b.t + latency, b.t));
                next_frame += 33 * MS + STEP_NS;
            }
            if let Some(&(at, recv)) = due.first() {
                if b.t >= at {
                    due.remove(0);
                    b.seq += 1;
                    let e = Estimate {
                        frame_seq: b.seq,
                        frame_stamp_ns: RosTime::from_ns(recv),
                        frame_recv_ns: mono(recv),
                        preprocessed_ns: mono(recv + 4 * MS),
                        inferred_ns: mono(at),
                        model_angle_rad: 0.1,
                        frame_id: e2e_steer::node::FrameId::new("cam"),
                    };
                    let now = b.t;
                    b.core.handle_input(ControlInput::Estimate(e), now);
                    estimates.push(now);
                }
            }
        });
        let waited = estimates
            .iter()
            .skip(2)
            .filter(|&&te| !b.steering.iter().any(|s| s.0 == te))
            .count();
        let n = estimates.len() - 2;
        if margin_us > 0 {
            assert_eq!(waited, 0, "slow 1/{slow_every}: {waited} of {n} waited");
            // No STEERING_CMD is ever later than the re-send period.
            for w in b.steering.windows(2) {
                assert!(w[1].0 - w[0].0 <= 33 * MS, "gap {}", w[1].0 - w[0].0);
            }
        } else {
            assert!(waited >= n / 3, "only {waited} of {n} waited without it");
        }
    }
}

/// Issue 17, defect 1: a camera stall at the default 12 Hz inference. The
/// estimates follow the frames that the inference loop's rate gate takes
/// (every second and third one of the 30 Hz camera), 10 ms after each. The
/// last steered frame is then older than the last received one, so the
/// setpoint timeout (250 ms from the last estimate) comes before the camera
/// timeout (250 ms from the last frame). The stall must still be reported
/// as a camera loss (`CameraTimeout`), counted as a watchdog trip, whatever
/// the inference rate; a stall with frames coming (only no estimates) is an
/// inference stall.
#[test]
fn a_camera_stall_is_a_camera_timeout_at_every_inference_rate() {
    use e2e_steer::node::FrameRateGate;
    for (rate_hz, camera_stops, phase_ms) in [12.0, 15.0, 20.0, 30.0]
        .into_iter()
        .flat_map(|r| [true, false].map(move |c| (r, c)))
        .flat_map(|(r, c)| (0..6u64).map(move |p| (r, c, p * 17)))
    {
        {
            let mut params = ControlCoreParams::default();
            params.node.inference_rate_hz = rate_hz;
            let mut b = Bench::with_params(&params);
            let mut gate = FrameRateGate::new(params.node.inference_period_ns());
            let mut next_frame = 0u64;
            let mut due: Vec<(u64, u64)> = Vec::new();
            let mut stop_at = u64::MAX;
            let mut last_frame = 0u64;
            let mut engaged_at = None;
            b.run_for(6000 * MS, |b| {
                if b.t >= next_frame {
                    next_frame += 33 * MS + STEP_NS;
                    // frames go on when only the inference stalls
                    if b.t < stop_at || !camera_stops {
                        b.frame_seen();
                        last_frame = b.t;
                        if gate.offer(mono(b.t)) && b.t < stop_at {
                            due.push((b.t + 10 * MS, b.t));
                        }
                    }
                }
                if let Some(&(at, recv)) = due.first() {
                    if b.t >= at {
                        due.remove(0);
                        b.seq += 1;
                        let e = Estimate {
                            frame_seq: b.seq,
                            frame_stamp_ns: RosTime::from_ns(recv),
                            frame_recv_ns: mono(recv),
                            preprocessed_ns: mono(recv + 4 * MS),
                            inferred_ns: mono(at),
                            model_angle_rad: 0.1,
                            frame_id: e2e_steer::node::FrameId::new("cam"),
                        };
                        let now = b.t;
                        b.core.handle_input(ControlInput::Estimate(e), now);
                    }
                }
                if b.t == 1000 * MS {
                    b.engage();
                }
                if engaged_at.is_none() && b.core.state() == EngagementState::Engaged {
                    engaged_at = Some(b.t);
                    // stop in different phases of the rate gate
                    stop_at = b.t + 2000 * MS + phase_ms * MS;
                }
            });
            assert!(engaged_at.is_some(), "{rate_hz} Hz: {:?}", b.outputs);
            let expected = if camera_stops {
                NodeDisengageCause::CameraTimeout
            } else {
                NodeDisengageCause::InferenceStall
            };
            let transitions: Vec<_> = b
                .outputs
                .iter()
                .filter_map(|o| match o {
                    NodeOutput::Pacmod(e2e_steer::pacmod::PacmodEvent::Transition {
                        cause,
                        ..
                    }) => Some(*cause),
                    _ => None,
                })
                .collect();
            assert_eq!(
                b.disengaged_causes(),
                vec![expected],
                "{rate_hz} Hz, camera stops: {camera_stops}, phase {phase_ms} ms: {transitions:?}",
            );
            let last_diag = b
                .outputs
                .iter()
                .rev()
                .find_map(|o| match o {
                    NodeOutput::Diagnostics(d) => Some(d.clone()),
                    _ => None,
                })
                .expect("diagnostics");
            assert_eq!(last_diag.watchdog_trips, 1, "{rate_hz} Hz");
            let level = e2e_steer::live::outputs::diagnostics_msg(&last_diag).status[0].level;
            assert_eq!(level, 2, "{rate_hz} Hz: /diagnostics ERROR");
            // ENABLE=0 within one command period of the detection, and at
            // most a camera timeout (+ one period) after the last frame
            let last = if camera_stops { last_frame } else { stop_at };
            let off = b.first_disabled_cmd_after(last).expect("ENABLE=0 sent");
            assert!(
                off - last <= (250 + 34) * MS,
                "{rate_hz} Hz: {} ms",
                (off - last) / MS
            );
        }
    }
}

/// Issue 17, defect 4: `/diagnostics` carries the latency of a recent
/// window (the last 60 s) beside the totals since the start, so that
/// recent trouble is not hidden by hours of good frames (and the other way
/// round). Here 90 s of 30 ms frame-in -> pre-processed latency, then 90 s
/// of 4 ms: the totals keep the 30 ms p99, the recent window shows 4 ms.
#[test]
fn diagnostics_publish_a_recent_latency_window_beside_the_totals() {
    let mut b = Bench::new();
    let mut next_est = 0u64;
    let mut pre_ms = 30u64;
    b.run_for(180_000 * MS, |b| {
        if b.t >= 90_000 * MS {
            pre_ms = 4;
        }
        if b.t >= next_est {
            next_est += 83 * MS;
            b.seq += 1;
            let now = b.t;
            let recv = now.saturating_sub(pre_ms * MS + 2 * MS);
            let e = Estimate {
                frame_seq: b.seq,
                frame_stamp_ns: RosTime::from_ns(recv),
                frame_recv_ns: mono(recv),
                preprocessed_ns: mono(recv + pre_ms * MS),
                inferred_ns: mono(now),
                model_angle_rad: 0.0,
                frame_id: e2e_steer::node::FrameId::new("cam"),
            };
            b.core.handle_input(ControlInput::Estimate(e), now);
        }
    });
    let d = b
        .outputs
        .iter()
        .rev()
        .find_map(|o| match o {
            NodeOutput::Diagnostics(d) => Some(d.clone()),
            _ => None,
        })
        .expect("diagnostics");
    let ms = |us: f64| us / 1e3;
    assert!((ms(d.preprocess.p99_us) - 30.0).abs() < 0.1, "{d:?}");
    assert!((ms(d.preprocess_recent.p99_us) - 4.0).abs() < 0.1, "{d:?}");
    assert!((ms(d.preprocess_recent.max_us) - 4.0).abs() < 0.1, "{d:?}");
    // the window holds about 60 s of 12 Hz estimates, the totals all
    let n = d.preprocess_recent.count;
    assert!((50 * 12..=61 * 12 + 1).contains(&n), "{n}");
    assert!(d.preprocess.count > 2000, "{}", d.preprocess.count);
    assert_eq!(d.recent_window_s, 60.0);
    let msg = e2e_steer::live::outputs::diagnostics_msg(&d);
    let value = |k: &str| {
        msg.status[0]
            .values
            .iter()
            .find(|kv| kv.key == k)
            .map(|kv| kv.value.clone())
            .unwrap_or_else(|| panic!("no {k} in /diagnostics"))
    };
    let num = |k: &str| value(k).parse::<f64>().unwrap();
    assert!((num("preprocess_latency_p99_ms_60s") - 4.0).abs() < 0.1);
    assert!((num("preprocess_latency_p99_ms") - 30.0).abs() < 0.1);
    let _ = value("end_to_end_latency_p99_ms_60s");
    let _ = value("inference_latency_p99_ms_60s");
}

/// Issue 17, who may engage: with `engage_auth: token`, a plain
/// `std_msgs/Bool true` and a request with a wrong token are refused (an
/// `EngageRefused` output, logged by the output thread), ENABLE=1 never
/// goes out for them; the right token engages; requests closer than the
/// minimum interval are refused; a plain disengage always works.
#[test]
fn an_engage_without_the_token_is_refused_and_a_disengage_always_works() {
    use e2e_steer::node::{EngageAuth, EngageParams, EngageRefused, EngageVia};
    let params = ControlCoreParams {
        engage: EngageParams {
            auth: EngageAuth::Token,
            min_interval_ns: 1000 * MS,
        },
        ..ControlCoreParams::default()
    };
    let mut b = Bench::with_params(&params);
    b.drive_with(500 * MS, 0.1);
    let refused = |b: &Bench| -> Vec<(EngageRefused, EngageVia)> {
        b.outputs
            .iter()
            .filter_map(|o| match o {
                NodeOutput::EngageRefused { why, via, .. } => Some((*why, *via)),
                _ => None,
            })
            .collect()
    };
    let t0 = b.t;
    b.engage(); // std_msgs/Bool true
    b.drive_with(1500 * MS, 0.1);
    let now = b.t;
    b.core.handle_input(
        ControlInput::EngageRequest {
            engage: true,
            token_valid: false,
        },
        now,
    );
    b.drive_with(1500 * MS, 0.1);
    assert_eq!(
        refused(&b),
        vec![
            (EngageRefused::NotAuthorized, EngageVia::Plain),
            (
                EngageRefused::NotAuthorized,
                EngageVia::Token { valid: false }
            )
        ]
    );
    assert_eq!(b.core.state(), EngagementState::Disengaged);
    assert!(b.steering.iter().filter(|s| s.0 >= t0).all(|s| !s.1));
    // the right token engages
    let now = b.t;
    b.core.handle_input(
        ControlInput::EngageRequest {
            engage: true,
            token_valid: true,
        },
        now,
    );
    b.drive_with(500 * MS, 0.1);
    assert_eq!(b.core.state(), EngagementState::Engaged);
    // a plain disengage always works
    b.core.handle_input(ControlInput::Engage(false), b.t);
    b.drive_with(100 * MS, 0.1);
    assert_eq!(b.core.state(), EngagementState::Disengaged);
    // two valid requests 300 ms apart (the first > 1 s after the last one):
    // the first engages, the second is refused
    b.drive_with(1000 * MS, 0.1);
    let valid = ControlInput::EngageRequest {
        engage: true,
        token_valid: true,
    };
    let now = b.t;
    b.core.handle_input(valid, now);
    b.drive_with(300 * MS, 0.1);
    assert_eq!(b.core.state(), EngagementState::Engaged);
    b.core.handle_input(ControlInput::Engage(false), b.t);
    let now = b.t;
    b.core.handle_input(valid, now);
    b.drive_with(300 * MS, 0.1);
    assert_eq!(
        refused(&b).last(),
        Some(&(EngageRefused::RateLimited, EngageVia::Token { valid: true }))
    );
    assert_eq!(refused(&b).len(), 3);
    assert_eq!(b.core.state(), EngagementState::Disengaged);
    assert_eq!(b.core.engage_gate().refused(), 3);
    // and /diagnostics counts them (published once a second)
    b.drive_with(1100 * MS, 0.1);
    let d = b.last_diagnostics().expect("a diagnostics snapshot");
    assert_eq!(d.engage_refused, 3);
}
