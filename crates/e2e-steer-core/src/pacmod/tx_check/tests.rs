//! One test per rule: a frame that breaks it is refused with that
//! violation, the frame next to it that keeps it passes. Frames are built
//! with the codec (the check reads the bytes itself).

use super::*;
use crate::pacmod::{
    Codec, CommandFlags, DbcVersion, EncodeStats, GlobalRpt, Message, PacmodParams, PedalCmd,
    PedalRpt, SteeringCmd, SteeringRpt, SystemStatus,
};

const MS: u64 = 1_000_000;

fn codec() -> Codec {
    Codec::new(DbcVersion::V3_4)
}

fn enc(m: Message) -> CanFrame {
    codec().encode(&m, &mut EncodeStats::default())
}

fn steer(enable: bool, clear: bool, pos: f64) -> CanFrame {
    enc(Message::SteeringCmd(SteeringCmd {
        flags: CommandFlags {
            enable,
            clear_override: clear,
            ..Default::default()
        },
        position_rad: pos,
        rotation_rate_rad_s: 3.0,
    }))
}

fn pedal(brake: bool, enable: bool, clear: bool, ratio: f64) -> CanFrame {
    let m = PedalCmd {
        flags: CommandFlags {
            enable,
            clear_override: clear,
            ..Default::default()
        },
        pedal: ratio,
    };
    enc(if brake {
        Message::BrakeCmd(m)
    } else {
        Message::AccelCmd(m)
    })
}

fn check(longitudinal: bool) -> TxCheck {
    TxCheck::new(TxCheckParams::new(
        &PacmodParams::default(),
        4.5,
        longitudinal,
    ))
}

/// Engaged on steering at `t`: request, handshake, one enabled frame at 0.
fn engaged(c: &mut TxCheck, t: u64) {
    c.engage_requested();
    assert_eq!(c.check(&steer(false, true, 0.0), true, t), Ok(()));
    assert_eq!(c.check(&steer(true, false, 0.0), true, t + MS), Ok(()));
}

#[test]
fn only_the_commands_in_use_go_out_as_standard_8_byte_frames() {
    let mut c = check(false);
    assert_eq!(c.check(&steer(false, false, 0.0), false, 0), Ok(()));
    let f = pedal(false, false, false, 0.0);
    assert_eq!(
        c.check(&f, false, MS),
        Err(TxViolation::ForeignId {
            id: 0x100,
            extended: false
        })
    );
    let mut ext = steer(false, false, 0.0);
    ext.extended = true;
    assert!(matches!(
        c.check(&ext, false, 2 * MS),
        Err(TxViolation::ForeignId { extended: true, .. })
    ));
    for id in [0x128, 0x130, 0x10, 0x7FF, 0] {
        let f = CanFrame::new(id, [0; 8]);
        assert!(
            matches!(
                c.check(&f, false, 3 * MS),
                Err(TxViolation::ForeignId { .. })
            ),
            "{id:#x}"
        );
    }
    let mut short = steer(false, false, 0.0);
    short.len = 7;
    assert_eq!(
        c.check(&short, false, 4 * MS),
        Err(TxViolation::BadFormat { id: 0x12C, len: 7 })
    );
    // with speed control the pedals may go out
    let mut c = check(true);
    assert_eq!(c.check(&f, false, MS), Ok(()));
    assert_eq!(c.checked(), 1);
}

#[test]
fn bits_the_node_never_sets_are_refused() {
    let mut c = check(true);
    for bit in [1u8, 3, 4, 5, 6, 7] {
        let mut f = steer(false, false, 0.0);
        f.data[0] |= 1 << bit;
        assert_eq!(
            c.check(&f, false, 0),
            Err(TxViolation::ForbiddenBits { id: 0x12C }),
            "bit {bit}"
        );
    }
    for byte in 5..8 {
        let mut f = steer(false, false, 0.0);
        f.data[byte] = 1;
        assert!(c.check(&f, false, 0).is_err(), "byte {byte}");
    }
    for byte in 3..8 {
        let mut f = pedal(true, false, false, 0.0);
        f.data[byte] = 0x80;
        assert!(c.check(&f, false, 0).is_err(), "pedal byte {byte}");
    }
    assert_eq!(c.violations(), 14);
}

#[test]
fn enable_needs_a_request_the_armed_state_and_the_handshake() {
    let mut c = check(false);
    // no request
    assert_eq!(
        c.check(&steer(true, false, 0.0), true, 0),
        Err(TxViolation::EnableNotEngaged { id: 0x12C })
    );
    // a request, but the node is not armed
    c.engage_requested();
    assert_eq!(
        c.check(&steer(true, false, 0.0), false, 0),
        Err(TxViolation::EnableNotEngaged { id: 0x12C })
    );
    // (the violation cleared the latch)
    c.engage_requested();
    assert_eq!(
        c.check(&steer(true, false, 0.0), true, 0),
        Err(TxViolation::EnableBeforeHandshake { id: 0x12C })
    );
    c.engage_requested();
    // CLEAR_OVERRIDE together with ENABLE
    assert_eq!(
        c.check(&steer(true, true, 0.0), true, 0),
        Err(TxViolation::ClearOverride { id: 0x12C })
    );
    c.engage_requested();
    engaged(&mut c, 10 * MS);
    assert_eq!(c.check(&steer(true, false, 0.0), true, 40 * MS), Ok(()));
    // a repeated request while engaged changes nothing
    c.engage_requested();
    assert_eq!(c.check(&steer(true, false, 0.0), true, 70 * MS), Ok(()));
    // CLEAR_OVERRIDE while not engaging
    c.disarmed();
    assert_eq!(
        c.check(&steer(false, true, 0.0), false, 80 * MS),
        Err(TxViolation::ClearOverride { id: 0x12C })
    );
    assert_eq!(
        c.check(&steer(true, false, 0.0), true, 90 * MS),
        Err(TxViolation::EnableNotEngaged { id: 0x12C })
    );
}

#[test]
fn a_disengage_on_the_wire_needs_a_new_request_to_enable_again() {
    let mut c = check(false);
    engaged(&mut c, 0);
    // the disengage goes out (e.g. an override)
    assert_eq!(c.check(&steer(false, false, 0.0), true, 33 * MS), Ok(()));
    // upstream re-enables by itself, claiming to be armed
    assert_eq!(
        c.check(&steer(true, false, 0.0), true, 66 * MS),
        Err(TxViolation::EnableNotEngaged { id: 0x12C })
    );
}

#[test]
fn position_range_step_and_rotation_rate() {
    let mut c = check(false);
    // disengaged: any position within the range (it follows the wheel)
    assert_eq!(c.check(&steer(false, false, -7.99), false, 0), Ok(()));
    assert_eq!(c.check(&steer(false, false, 7.99), false, MS), Ok(()));
    assert!(matches!(
        c.check(&steer(false, false, 8.1), false, 2 * MS),
        Err(TxViolation::PositionOutOfRange { .. })
    ));
    let mut fast = steer(false, false, 0.0);
    fast.data[3..5].copy_from_slice(&3100u16.to_be_bytes());
    assert!(matches!(
        c.check(&fast, false, 3 * MS),
        Err(TxViolation::RotationRate { .. })
    ));
    let mut c = check(false);
    engaged(&mut c, 0);
    // 33 ms at 3 rad/s: 0.099 rad
    assert_eq!(c.check(&steer(true, false, 0.099), true, 34 * MS), Ok(()));
    assert!(matches!(
        c.check(&steer(true, false, 0.25), true, 67 * MS),
        Err(TxViolation::PositionStep { .. })
    ));
    // dt counts at most two periods, however long the gap
    let mut c = check(false);
    engaged(&mut c, 0);
    assert!(matches!(
        c.check(&steer(true, false, 0.5), true, 1000 * MS),
        Err(TxViolation::PositionStep { .. })
    ));
    // ... and two periods it does count: 0.19 of 0.198 rad after 1 s
    let mut c = check(false);
    engaged(&mut c, 0);
    assert_eq!(c.check(&steer(true, false, 0.19), true, 1000 * MS), Ok(()));
    // within two periods, the whole gap: 50 ms, 0.15 rad
    let mut c = check(false);
    engaged(&mut c, 0);
    assert_eq!(c.check(&steer(true, false, 0.145), true, 51 * MS), Ok(()));
    // enabled: within the gate's clamp (4.5 rad)
    let mut c = check(false);
    engaged(&mut c, 0);
    let mut t = MS;
    let mut pos = 0.0;
    while pos < 4.5 {
        t += 33 * MS;
        pos = (pos + 0.099f64).min(4.5);
        assert_eq!(c.check(&steer(true, false, pos), true, t), Ok(()), "{pos}");
    }
    assert!(matches!(
        c.check(&steer(true, false, 4.55), true, t + 33 * MS),
        Err(TxViolation::PositionOutOfRange { .. })
    ));
    // the measured wheel angle itself is always allowed (engaging follows it)
    let mut c = check(false);
    engaged(&mut c, 0);
    let rpt = enc(Message::SteeringRpt(SteeringRpt {
        output_value_rad: 1.2,
        ..Default::default()
    }));
    c.on_rx(&rpt, 10 * MS);
    assert_eq!(c.check(&steer(true, false, 1.2), true, 12 * MS), Ok(()));
}

#[test]
fn overrides_and_faults_allow_only_the_disengage() {
    let status = |override_active, fault| SystemStatus {
        enabled: true,
        override_active,
        pacmod_fault: fault,
        ..Default::default()
    };
    for (global, steering, expect) in [
        (
            GlobalRpt {
                system_override_active: true,
                ..Default::default()
            },
            status(false, false),
            Some(TxReport::Global),
        ),
        (
            GlobalRpt::default(),
            status(true, false),
            Some(TxReport::Steering),
        ),
        (
            GlobalRpt::default(),
            status(false, true),
            Some(TxReport::Steering),
        ),
        (
            GlobalRpt {
                str_can_timeout: true,
                ..Default::default()
            },
            status(false, false),
            Some(TxReport::Global),
        ),
        (GlobalRpt::default(), status(false, false), None),
    ] {
        let mut c = check(false);
        engaged(&mut c, 0);
        c.on_rx(&enc(Message::GlobalRpt(global)), 100 * MS);
        c.on_rx(
            &enc(Message::SteeringRpt(SteeringRpt {
                status: steering,
                ..Default::default()
            })),
            100 * MS,
        );
        let r = c.check(&steer(true, false, 0.0), true, 101 * MS);
        match expect {
            None => assert_eq!(r, Ok(())),
            Some(report) => {
                assert!(
                    matches!(r, Err(TxViolation::EnableDuringOverride { report: rr, .. }
                        | TxViolation::EnableDuringFault { report: rr, .. }) if rr == report),
                    "{r:?}"
                );
                // the disengage itself always goes out
                assert_eq!(c.check(&steer(false, false, 0.0), true, 102 * MS), Ok(()));
            }
        }
    }
}

#[test]
fn a_latched_override_is_what_the_handshake_clears() {
    let latched = enc(Message::SteeringRpt(SteeringRpt {
        status: SystemStatus {
            override_active: true,
            ..Default::default()
        },
        ..Default::default()
    }));
    let mut c = check(false);
    // latched from the last intervention, reported before the clear
    c.on_rx(&latched, 0);
    c.engage_requested();
    assert_eq!(c.check(&steer(false, true, 0.0), true, 10 * MS), Ok(()));
    c.on_rx(&latched, 20 * MS);
    assert_eq!(c.check(&steer(true, false, 0.0), true, 21 * MS), Ok(()));
    // still reported well after the clear: the driver holds on
    c.on_rx(&latched, 10 * MS + OVERRIDE_GRACE_NS + 1);
    assert!(matches!(
        c.check(&steer(true, false, 0.0), true, 70 * MS),
        Err(TxViolation::EnableDuringOverride {
            report: TxReport::Steering,
            ..
        })
    ));
}

#[test]
fn pedals_stay_in_range_zero_when_disabled_and_never_both() {
    let mut c = check(true);
    assert_eq!(c.check(&pedal(false, false, false, 0.0), false, 0), Ok(()));
    assert!(matches!(
        c.check(&pedal(false, false, false, 0.2), false, MS),
        Err(TxViolation::Pedal { id: 0x100, .. })
    ));
    let mut big = pedal(true, false, false, 0.0);
    big.data[1..3].copy_from_slice(&1500u16.to_be_bytes());
    assert!(matches!(
        c.check(&big, false, MS),
        Err(TxViolation::Pedal { id: 0x104, .. })
    ));
    c.engage_requested();
    for brake in [false, true] {
        assert_eq!(
            c.check(&pedal(brake, false, true, 0.0), true, 2 * MS),
            Ok(())
        );
    }
    assert_eq!(
        c.check(&pedal(false, true, false, 0.3), true, 3 * MS),
        Ok(())
    );
    assert_eq!(
        c.check(&pedal(true, true, false, 0.2), true, 4 * MS),
        Err(TxViolation::BothPedals)
    );
}

#[test]
fn the_replacement_is_the_disengage_and_passes() {
    let mut c = check(true);
    engaged(&mut c, 0);
    assert_eq!(c.check(&steer(true, false, 0.05), true, 20 * MS), Ok(()));
    for refused in [
        steer(true, false, 5.0),
        pedal(false, true, false, 0.5),
        CanFrame::new(0x128, [1; 8]),
    ] {
        let r = c.replacement(&refused);
        assert_eq!(r.data[0] & ENABLE, 0);
        assert_eq!(c.check(&r, true, 30 * MS), Ok(()), "{r:?}");
        if refused.id == 0x12C || refused.id == 0x128 {
            assert_eq!(r.id, 0x12C);
            let Ok(Message::SteeringCmd(cmd)) = codec().decode(&r) else {
                panic!("{r:?}")
            };
            assert!((cmd.position_rad - 0.05).abs() < 1e-9, "{cmd:?}");
            assert!((cmd.rotation_rate_rad_s - 3.0).abs() < 1e-9);
        } else {
            assert_eq!(r, CanFrame::new(0x100, [0; 8]));
        }
    }
}

/// An accel or brake report's override or fault stops enabled frames of
/// that pedal's command; a clean one lets them and the steering go on.
#[test]
fn pedal_reports_stop_their_own_command() {
    for brake in [false, true] {
        for (override_active, fault) in [(true, false), (false, true), (false, false)] {
            let mut c = check(true);
            engaged(&mut c, 0);
            assert_eq!(
                c.check(&pedal(brake, false, true, 0.0), true, 2 * MS),
                Ok(())
            );
            assert_eq!(
                c.check(&pedal(brake, true, false, 0.1), true, 3 * MS),
                Ok(())
            );
            let rpt = PedalRpt {
                status: SystemStatus {
                    enabled: true,
                    override_active,
                    pacmod_fault: fault,
                    ..Default::default()
                },
                ..Default::default()
            };
            c.on_rx(
                &enc(if brake {
                    Message::BrakeRpt(rpt)
                } else {
                    Message::AccelRpt(rpt)
                }),
                100 * MS,
            );
            let r = c.check(&pedal(brake, true, false, 0.1), true, 101 * MS);
            let report = if brake {
                TxReport::Brake
            } else {
                TxReport::Accel
            };
            let what = format!("brake {brake}, override {override_active}, fault {fault}");
            match (override_active, fault) {
                (true, _) => assert_eq!(
                    r,
                    Err(TxViolation::EnableDuringOverride {
                        id: if brake { 0x104 } else { 0x100 },
                        report
                    }),
                    "{what}"
                ),
                (_, true) => assert_eq!(
                    r,
                    Err(TxViolation::EnableDuringFault {
                        id: if brake { 0x104 } else { 0x100 },
                        report
                    }),
                    "{what}"
                ),
                _ => {
                    assert_eq!(r, Ok(()), "{what}");
                    assert_eq!(c.check(&steer(true, false, 0.0), true, 102 * MS), Ok(()));
                    // a pedal ratio over 1 (the codec clamps, so by hand)
                    let mut over = pedal(brake, true, false, 0.1);
                    over.data[1..3].copy_from_slice(&1500u16.to_be_bytes());
                    assert!(matches!(
                        c.check(&over, true, 103 * MS),
                        Err(TxViolation::Pedal { .. })
                    ));
                }
            }
        }
    }
}

/// A STEERING_CMD with raw position `pos_q` and rotation rate `rate_q`
/// (in quanta), ENABLE=0.
fn steer_raw(pos_q: i16, rate_q: u16) -> CanFrame {
    let p = pos_q.to_be_bytes();
    let r = rate_q.to_be_bytes();
    CanFrame::new(STEERING_CMD, [0, p[0], p[1], r[0], r[1], 0, 0, 0])
}

/// The same with ENABLE=1.
fn steer_raw_enabled(pos_q: i16, rate_q: u16) -> CanFrame {
    let mut f = steer_raw(pos_q, rate_q);
    f.data[0] = ENABLE;
    f
}

/// A limit `m` such that `m + TOLERANCE` is exactly the value of `q`
/// quanta, and that `q`: the frame at the bound itself.
fn exact_bound(from_q: u16) -> (f64, u16) {
    (from_q..from_q + 1000)
        .find_map(|q| {
            let v = f64::from(q) * QUANTUM;
            let m = v - TOLERANCE;
            (m + TOLERANCE == v).then_some((m, q))
        })
        .expect("a limit with an exact bound")
}

/// The rules' boundaries (each bound itself passes, one quantum beyond it
/// does not) and what the check reads from the reports (mutation testing,
/// docs/reliability.md section 5).
#[test]
fn bounds_are_inclusive_and_reports_are_read_as_the_dbc_says() {
    let base = TxCheckParams::new(&PacmodParams::default(), 4.5, true);
    // the last violation is kept
    let mut c = check(false);
    assert_eq!(c.last_violation(), None);
    let r = c.check(&steer(true, false, 0.0), true, 0);
    assert_eq!(r, Err(TxViolation::EnableNotEngaged { id: 0x12C }));
    assert_eq!(c.last_violation(), r.err());

    // CLEAR_OVERRIDE needs both the armed node and the request
    let mut c = check(false);
    assert_eq!(
        c.check(&steer(false, true, 0.0), true, 0),
        Err(TxViolation::ClearOverride { id: 0x12C }),
        "armed, no request"
    );
    c.engage_requested();
    assert_eq!(
        c.check(&steer(false, true, 0.0), false, MS),
        Err(TxViolation::ClearOverride { id: 0x12C }),
        "a request, not armed"
    );

    // position: the bound passes, a quantum beyond it does not
    let (m, q) = exact_bound(3000);
    let mut c = TxCheck::new(TxCheckParams {
        max_steering_wheel_angle_rad: m,
        ..base
    });
    assert_eq!(c.check(&steer_raw(q as i16, 3000), false, 0), Ok(()));
    assert_eq!(c.check(&steer_raw(-(q as i16), 3000), false, MS), Ok(()));
    assert!(matches!(
        c.check(&steer_raw(q as i16 + 1, 3000), false, 2 * MS),
        Err(TxViolation::PositionOutOfRange { .. })
    ));
    // while enabled, the clamp the same way (one step from 0)
    let (m, q) = exact_bound(50);
    for (extra, refused) in [(0, false), (1, true)] {
        let mut c = TxCheck::new(TxCheckParams {
            max_enabled_angle_rad: m,
            ..base
        });
        engaged(&mut c, 0);
        let r = c.check(&steer_raw_enabled((q + extra) as i16, 0), true, 34 * MS);
        assert_eq!(r.is_err(), refused, "{q} + {extra} quanta: {r:?}");
        if refused {
            assert!(matches!(r, Err(TxViolation::PositionOutOfRange { .. })));
        }
    }
    // the tolerance is on top of the default limit (8 rad): 2 quanta more pass
    let mut c = check(false);
    let max_q = (base.max_steering_wheel_angle_rad / QUANTUM).round() as i16;
    assert_eq!(c.check(&steer_raw(max_q + 2, 3000), false, 0), Ok(()));
    assert!(c.check(&steer_raw(max_q + 3, 3000), false, MS).is_err());

    // rotation rate: the same
    let (r_max, rq) = exact_bound(2000);
    let mut c = TxCheck::new(TxCheckParams {
        rotation_rate_rad_s: r_max,
        ..base
    });
    assert_eq!(c.check(&steer_raw(0, rq), false, 0), Ok(()));
    assert!(matches!(
        c.check(&steer_raw(0, rq + 1), false, MS),
        Err(TxViolation::RotationRate { .. })
    ));

    // a step of exactly rate x dt (+ the tolerance) passes: find a rate
    // for which that sum is exactly a wire position
    let dt_ns = 33 * MS;
    let (r, q) = (100u16..1000)
        .find_map(|q| {
            let v = f64::from(q) * QUANTUM;
            let r = (v - TOLERANCE) / (dt_ns as f64 * 1e-9);
            (r >= 3.0 && r * dt_ns as f64 * 1e-9 + TOLERANCE == v).then_some((r, q))
        })
        .expect("an exact step");
    for (extra, refused) in [(0, false), (1, true)] {
        let mut c = TxCheck::new(TxCheckParams {
            rotation_rate_rad_s: r,
            ..base
        });
        engaged(&mut c, 0);
        let f = steer_raw_enabled((q + extra) as i16, 0);
        let res = c.check(&f, true, MS + dt_ns);
        assert_eq!(res.is_err(), refused, "step {q} + {extra} quanta: {res:?}");
    }

    // disarmed clears the request: an upstream that enables again, claiming
    // to be armed, is refused
    let mut c = check(false);
    engaged(&mut c, 0);
    c.disarmed();
    assert_eq!(
        c.check(&steer(true, false, 0.0), true, 33 * MS),
        Err(TxViolation::EnableNotEngaged { id: 0x12C })
    );

    // a plain disabled frame between the request and the handshake (the
    // periodic re-send) is no disengage: the latch holds
    let mut c = check(false);
    c.engage_requested();
    assert_eq!(c.check(&steer(false, false, 0.0), true, 0), Ok(()));
    assert_eq!(c.check(&steer(false, true, 0.0), true, MS), Ok(()));
    assert_eq!(c.check(&steer(true, false, 0.0), true, 2 * MS), Ok(()));

    // a full pedal (ratio 1.0) is allowed
    let mut c = check(true);
    c.engage_requested();
    assert_eq!(c.check(&pedal(false, false, true, 0.0), true, 0), Ok(()));
    assert_eq!(c.check(&pedal(false, true, false, 1.0), true, MS), Ok(()));

    // reports: a 2-byte GLOBAL_RPT is read (fault bits in byte 0), an
    // extended frame with its id is not
    let mut short = CanFrame::new(GLOBAL_RPT, [0x04, 0, 0, 0, 0, 0, 0, 0]);
    short.len = 2;
    let mut ext = CanFrame::new(GLOBAL_RPT, [0x04, 0, 0, 0, 0, 0, 0, 0]);
    ext.extended = true;
    let mut one = short;
    one.len = 1;
    for (f, refused) in [(short, true), (ext, false), (one, false)] {
        let mut c = check(false);
        engaged(&mut c, 0);
        c.on_rx(&f, 10 * MS);
        let r = c.check(&steer(true, false, 0.0), true, 11 * MS);
        assert_eq!(r.is_err(), refused, "{f:?}: {r:?}");
    }

    // an override reported exactly at the end of the grace after the clear
    // is still the latched one; a nanosecond later it is the driver's
    let latched = enc(Message::SteeringRpt(SteeringRpt {
        status: SystemStatus {
            override_active: true,
            ..Default::default()
        },
        ..Default::default()
    }));
    for (late_ns, refused) in [(0, false), (1, true)] {
        let mut c = check(false);
        c.engage_requested();
        assert_eq!(c.check(&steer(false, true, 0.0), true, 10 * MS), Ok(()));
        c.on_rx(&latched, 10 * MS + OVERRIDE_GRACE_NS + late_ns);
        let r = c.check(&steer(true, false, 0.0), true, 70 * MS);
        assert_eq!(r.is_err(), refused, "+{late_ns} ns: {r:?}");
    }
}
