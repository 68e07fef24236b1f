//! The transmit check catches deliberately wrong upstream code (feature
//! `fault-injection`: `cargo test -p e2e-steer-core --features
//! fault-injection --test tx_check_upstream`).
//!
//! Each case plants one bug upstream of the check (a safety gate without
//! its clamp, a controller without its slew limiter, ENABLE while
//! disengaged, no clear-override handshake, overrides ignored, a forbidden
//! bit, a foreign id, a doubled rotation rate, both pedals) and runs the
//! node core against the simulated PACMod in simulated time. Checked: the
//! check refuses the first bad frame with the rule it breaks, nothing it
//! refuses reaches the wire (every frame on the wire passes an oracle that
//! decodes with the codec, not the check's own parser), ENABLE=0 is on the
//! wire at the instant of the refusal, the node reports a disengage with
//! the check's cause, and no ENABLE=1 follows (no re-engage was asked for).
//! The same scenario without the bug gives no violation.

use e2e_steer_core::can::{CanFrame, Endpoint, TimedFrame};
use e2e_steer_core::fault_injection::UpstreamFault;
use e2e_steer_core::node::{
    ControlCore, ControlCoreParams, ControlInput, Estimate, FrameId, NodeDisengageCause, NodeOutput,
};
use e2e_steer_core::pacmod::{
    Codec, DbcVersion, EngagementState, Message, PacmodController, PacmodParams, PacmodSim,
    SimParams, TxCheck, TxCheckParams, TxViolation,
};
use e2e_steer_core::time::{MonoTime, RosTime};

const MS: u64 = 1_000_000;
const STEP_NS: u64 = 500_000;

struct Bench {
    core: ControlCore,
    sim: PacmodSim,
    codec: Codec,
    t: u64,
    /// Every frame the core handed to the bus: (time, frame).
    wire: Vec<(u64, CanFrame)>,
    outputs: Vec<NodeOutput>,
    seq: u64,
}

impl Bench {
    fn new() -> Self {
        Self {
            core: ControlCore::new(&ControlCoreParams::default(), None, 0),
            sim: PacmodSim::new(SimParams::default(), 0),
            codec: Codec::new(DbcVersion::V3_4),
            t: 0,
            wire: Vec::new(),
            outputs: Vec::new(),
            seq: 0,
        }
    }

    /// Camera at 30 Hz, estimates of `angle(t)` at 12 Hz, frames both ways.
    fn run(&mut self, dur_ns: u64, angle: impl Fn(u64) -> f64) {
        let end = self.t + dur_ns;
        while self.t < end {
            self.t += STEP_NS;
            let now = self.t;
            if now % (33 * MS) < STEP_NS {
                self.core.handle_input(
                    ControlInput::FrameSeen {
                        recv_ns: MonoTime::from_ns(now),
                    },
                    now,
                );
            }
            if now % (83 * MS) < STEP_NS {
                self.seq += 1;
                let e = Estimate {
                    frame_seq: self.seq,
                    frame_stamp_ns: RosTime::from_ns(now - 10 * MS),
                    frame_recv_ns: MonoTime::from_ns(now - 10 * MS),
                    preprocessed_ns: MonoTime::from_ns(now - 6 * MS),
                    inferred_ns: MonoTime::from_ns(now - MS),
                    model_angle_rad: angle(now),
                    frame_id: FrameId::new("cam"),
                };
                self.core.handle_input(ControlInput::Estimate(e), now);
            }
            if self.core.next_deadline().is_some_and(|d| d <= now) {
                self.core.handle_timeout(now);
            }
            while let Some(f) = self.core.poll_transmit(now) {
                self.wire.push((now, f));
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

    fn engage(&mut self) {
        let now = self.t;
        self.core.handle_input(ControlInput::Engage(true), now);
    }

    fn tx_causes(&self) -> Vec<TxViolation> {
        self.outputs
            .iter()
            .filter_map(|o| match o {
                NodeOutput::Disengaged {
                    cause: NodeDisengageCause::TxCheck(v),
                    ..
                } => Some(*v),
                _ => None,
            })
            .collect()
    }

    /// The oracle: what may be on the wire, judged with the codec.
    fn check_wire(&self, max_enabled_rad: f64) {
        let mut last_steer: Option<(u64, f64)> = None;
        for &(t, f) in &self.wire {
            let m = self
                .codec
                .decode(&f)
                .unwrap_or_else(|e| panic!("{e:?} on the wire: {f:?}"));
            match m {
                Message::SteeringCmd(c) => {
                    assert!(!c.flags.ignore_overrides && !c.flags.clear_faults, "{c:?}");
                    assert!(c.rotation_rate_rad_s <= 3.0 + 1e-3, "{c:?}");
                    if c.flags.enable {
                        assert!(c.position_rad.abs() <= max_enabled_rad + 3e-3, "{c:?}");
                        if let Some((t0, p0)) = last_steer {
                            let dt = ((t - t0) as f64 * 1e-9).min(0.066);
                            assert!(
                                (c.position_rad - p0).abs() <= 3.0 * dt + 3e-3,
                                "step {p0} -> {} in {dt} s",
                                c.position_rad
                            );
                        }
                    }
                    last_steer = Some((t, c.position_rad));
                }
                other => panic!("only STEERING_CMD may go out here: {other:?}"),
            }
        }
    }

    fn enabled_after(&self, t: u64) -> usize {
        self.wire
            .iter()
            .filter(|(tt, f)| *tt >= t && f.data[0] & 1 == 1)
            .count()
    }
}

/// One planted bug: how the scenario drives it, and what the check says.
struct Case {
    fault: UpstreamFault,
    engage: bool,
    angle: fn(u64) -> f64,
    driver_torque: bool,
    expect: fn(&TxViolation) -> bool,
}

fn run_case(case: &Case, planted: bool) -> Bench {
    let mut b = Bench::new();
    if planted {
        b.core.inject_upstream_fault(case.fault);
    }
    // before the engage: a steady straight estimate
    b.run(400 * MS, |_| 0.0);
    if case.engage {
        b.engage();
    }
    b.run(1000 * MS, |_| 0.0);
    if case.driver_torque {
        let now = b.t;
        b.sim.apply_driver_torque(5.0, 2000 * MS, now);
    }
    b.run(3000 * MS, case.angle);
    b
}

#[test]
fn every_planted_bug_is_refused_and_the_node_disengages() {
    let cases = [
        Case {
            fault: UpstreamFault::GateNoClamp,
            engage: true,
            angle: |_| 6.0,
            driver_torque: false,
            expect: |v| matches!(v, TxViolation::PositionOutOfRange { .. }),
        },
        Case {
            fault: UpstreamFault::NoPositionClamp,
            engage: true,
            angle: |_| 20.0,
            driver_torque: false,
            expect: |v| matches!(v, TxViolation::PositionOutOfRange { .. }),
        },
        Case {
            fault: UpstreamFault::NoSlew,
            engage: true,
            angle: |t| if (t / (500 * MS)) % 2 == 0 { 1.5 } else { -1.5 },
            driver_torque: false,
            expect: |v| matches!(v, TxViolation::PositionStep { .. }),
        },
        Case {
            fault: UpstreamFault::EnableWhileDisengaged,
            engage: false,
            angle: |_| 0.5,
            driver_torque: false,
            expect: |v| matches!(v, TxViolation::EnableNotEngaged { .. }),
        },
        Case {
            fault: UpstreamFault::SkipHandshake,
            engage: true,
            angle: |_| 0.2,
            driver_torque: false,
            expect: |v| matches!(v, TxViolation::EnableBeforeHandshake { .. }),
        },
        Case {
            fault: UpstreamFault::IgnoreOverride,
            engage: true,
            angle: |_| 0.2,
            driver_torque: true,
            expect: |v| matches!(v, TxViolation::EnableDuringOverride { .. }),
        },
        Case {
            fault: UpstreamFault::IgnoreOverridesBit,
            engage: true,
            angle: |_| 0.2,
            driver_torque: false,
            expect: |v| matches!(v, TxViolation::ForbiddenBits { .. }),
        },
        Case {
            fault: UpstreamFault::ForeignId,
            engage: false,
            angle: |_| 0.2,
            driver_torque: false,
            expect: |v| matches!(v, TxViolation::ForeignId { id: 0x128, .. }),
        },
        Case {
            fault: UpstreamFault::FastRotationRate,
            engage: false,
            angle: |_| 0.2,
            driver_torque: false,
            // twice the parameter's 3 rad/s
            expect: |v| matches!(v, TxViolation::RotationRate { rate_rad_s } if (rate_rad_s - 6.0).abs() < 0.002),
        },
    ];
    for case in &cases {
        // without the bug: no violation, and engaged where it engages
        let clean = run_case(case, false);
        assert_eq!(
            clean.core.tx_check().violations(),
            0,
            "{:?} not planted: {:?}",
            case.fault,
            clean.tx_causes()
        );
        if case.engage && !case.driver_torque {
            assert_eq!(
                clean.core.state(),
                EngagementState::Engaged,
                "{:?}",
                case.fault
            );
        }
        clean.check_wire(4.5);

        let b = run_case(case, true);
        let causes = b.tx_causes();
        assert!(!causes.is_empty(), "{:?} not caught", case.fault);
        assert!((case.expect)(&causes[0]), "{:?}: {causes:?}", case.fault);
        assert!(b.core.tx_check().violations() >= 1);
        b.check_wire(4.5);
        // the instant of the first refusal: the replacement is ENABLE=0
        let t_refused = b
            .outputs
            .iter()
            .find_map(|o| match o {
                NodeOutput::Disengaged {
                    t_ns,
                    cause: NodeDisengageCause::TxCheck(_),
                } => Some(*t_ns),
                _ => None,
            })
            .expect("refusal time");
        let at = b
            .wire
            .iter()
            .find(|(t, _)| *t >= t_refused)
            .expect("a frame at the refusal");
        assert_eq!(at.0, t_refused, "{:?}", case.fault);
        assert_eq!(at.1.data[0] & 1, 0, "{:?}: {:?}", case.fault, at.1);
        assert_eq!(
            b.enabled_after(t_refused),
            0,
            "{:?}: ENABLE=1 after the refusal without a new engage request",
            case.fault
        );
        assert_ne!(b.core.state(), EngagementState::Engaged, "{:?}", case.fault);
    }
}

/// Both pedals: the controller alone with speed commands, its frames
/// through the check as the node core passes them.
#[test]
fn both_pedals_non_zero_are_refused() {
    for planted in [false, true] {
        let params = PacmodParams::default();
        let mut ctl = PacmodController::new(params.clone(), 0);
        if planted {
            ctl.inject_fault(UpstreamFault::BothPedals);
        }
        let mut sim = PacmodSim::new(SimParams::default(), 0);
        let mut check = TxCheck::new(TxCheckParams::new(&params, 4.5, true));
        let mut refused = Vec::new();
        let mut t = 0;
        while t < 3000 * MS {
            t += STEP_NS;
            if t % (33 * MS) < STEP_NS {
                ctl.set_steering_setpoint(0.0, t);
                ctl.set_longitudinal(0.3, 0.0, t);
            }
            if t == 500 * MS {
                check.engage_requested();
                ctl.request_engage(t);
            }
            if !ctl.state().is_armed() {
                check.disarmed();
            }
            while let Some(f) = ctl.poll_transmit(t) {
                let f = match check.check(&f, ctl.state().is_armed(), t) {
                    Ok(()) => f,
                    Err(v) => {
                        refused.push(v);
                        ctl.request_disengage(e2e_steer_core::pacmod::DisengageRequest::TxCheck, t);
                        check.replacement(&f)
                    }
                };
                sim.handle_frame(&f, t);
            }
            while let Some(f) = sim.poll_transmit(t) {
                check.on_rx(&f, t);
                ctl.handle_frame(&f, t);
            }
        }
        if planted {
            assert_eq!(
                refused.first(),
                Some(&TxViolation::BothPedals),
                "{refused:?}"
            );
        } else {
            assert!(refused.is_empty(), "{refused:?}");
            assert_eq!(ctl.state(), EngagementState::Engaged);
        }
    }
}
