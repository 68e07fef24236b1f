//! Property tests of the independent transmit check (`pacmod::tx_check`):
//!
//! - random frames (any id, format, length, bytes), random states and
//!   random reports never panic it, and every frame it lets through is a
//!   well-formed command inside the envelope, judged by an oracle that
//!   decodes with the codec (not the check's own parser);
//! - the real node core (ControlCore against the simulated PACMod), under
//!   random setpoints (NaN, infinities, far past the clamp), random engage
//!   and disengage requests, driver torque, PACMod faults and camera
//!   pauses, is never refused: the check has no false positives on the
//!   code it guards, and what reaches the wire keeps the rules.
//!
//! The tests that deliberately wrong upstream code is caught are in the
//! core crate (`crates/e2e-steer-core/tests/tx_check_upstream.rs`, feature
//! `fault-injection`).

mod common;

use e2e_steer_core::can::{CanFrame, Endpoint, TimedFrame};
use e2e_steer_core::node::{ControlCore, ControlCoreParams, ControlInput, Estimate, FrameId};
use e2e_steer_core::pacmod::*;
use e2e_steer_core::time::{MonoTime, RosTime};
use proptest::prelude::*;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};

const MS: u64 = 1_000_000;
const STEP_NS: u64 = 500_000;
const CORE_CASES: u32 = 48;
/// Cases run, and those whose wire carried ENABLE=1 frames (so that the
/// property is about an engaged node, not only a disengaged one).
static CASES: AtomicU32 = AtomicU32::new(0);
static ENGAGED_CASES: AtomicU32 = AtomicU32::new(0);
static ENABLED_FRAMES: AtomicU64 = AtomicU64::new(0);

fn any_frame() -> impl Strategy<Value = CanFrame> {
    let id = prop_oneof![
        6 => prop::sample::select(vec![0x12Cu32, 0x100, 0x104]),
        1 => prop::sample::select(vec![0x128u32, 0x130, 0x10, 0x22C, 0x200, 0x204, 0x32C]),
        1 => 0u32..0x800,
        1 => 0u32..0x2000_0000,
    ];
    // mostly plausible bytes: low flag bits, small positions
    let data = prop_oneof![
        3 => (0u8..8, -9000i16..9000, 0u16..3500, 0u8..2).prop_map(|(flags, pos, rate, tail)| {
            let p = pos.to_be_bytes();
            let r = rate.to_be_bytes();
            [flags, p[0], p[1], r[0], r[1], 0, 0, tail]
        }),
        1 => any::<[u8; 8]>(),
    ];
    (
        id,
        any::<bool>(),
        prop_oneof![8 => Just(8u8), 1 => 0u8..=8],
        data,
    )
        .prop_map(|(id, ext, len, data)| CanFrame {
            id,
            extended: ext && id >= 0x800,
            len,
            data,
        })
}

#[derive(Clone, Debug)]
enum Step {
    Tx { frame: CanFrame, armed: bool },
    Rx(CanFrame),
    Engage,
    Disarm,
    Wait(u64),
}

fn step() -> impl Strategy<Value = Step> {
    prop_oneof![
        8 => (any_frame(), any::<bool>()).prop_map(|(frame, armed)| Step::Tx { frame, armed }),
        3 => any_frame().prop_map(Step::Rx),
        1 => Just(Step::Engage),
        1 => Just(Step::Disarm),
        2 => (0u64..80).prop_map(|ms| Step::Wait(ms * MS)),
    ]
}

proptest! {
    #![proptest_config(common::proptest_config(
        256,
        "tests/tx_check_props.proptest-regressions"
    ))]

    #[test]
    fn random_frames_pass_only_inside_the_envelope(
        longitudinal in any::<bool>(),
        steps in proptest::collection::vec(step(), 1..300),
    ) {
        let params = PacmodParams::default();
        let mut check = TxCheck::new(TxCheckParams::new(&params, 4.5, longitudinal));
        let codec = Codec::new(DbcVersion::V3_4);
        let mut t = 1_000 * MS;
        let mut last_steer: Option<(u64, f64)> = None;
        let mut measured: Option<f64> = None;
        for s in steps {
            t += STEP_NS;
            match s {
                Step::Wait(d) => t += d,
                Step::Engage => check.engage_requested(),
                Step::Disarm => check.disarmed(),
                Step::Rx(f) => {
                    check.on_rx(&f, t);
                    if let Ok(Message::SteeringRpt(r)) = codec.decode(&f) {
                        measured = Some(r.output_value_rad);
                    }
                }
                Step::Tx { frame, armed } => {
                    let before = check.violations();
                    let r = check.check(&frame, armed, t);
                    prop_assert_eq!(r.is_err(), check.violations() == before + 1);
                    let sent = match r {
                        Ok(()) => frame,
                        Err(_) => {
                            let rep = check.replacement(&frame);
                            prop_assert_eq!(check.check(&rep, armed, t), Ok(()), "{:?}", rep);
                            rep
                        }
                    };
                    // the oracle, on what goes out
                    let msg = codec.decode(&sent);
                    prop_assert!(msg.is_ok(), "{:?}: {:?}", sent, msg);
                    match msg.unwrap() {
                        Message::SteeringCmd(c) => {
                            prop_assert!(!c.flags.ignore_overrides && !c.flags.clear_faults);
                            prop_assert!(!(c.flags.enable && c.flags.clear_override));
                            prop_assert!(c.position_rad.abs() <= 8.0 + 3e-3);
                            prop_assert!(c.rotation_rate_rad_s <= 3.0 + 3e-3);
                            if c.flags.enable {
                                prop_assert!(armed);
                                let at_wheel = measured.is_some_and(|m| (m - c.position_rad).abs() <= 3e-3);
                                prop_assert!(c.position_rad.abs() <= 4.5 + 3e-3 || at_wheel);
                                if let Some((t0, p0)) = last_steer {
                                    let dt = ((t - t0) as f64 * 1e-9).min(0.066);
                                    prop_assert!((c.position_rad - p0).abs() <= 3.0 * dt + 3e-3 || at_wheel);
                                }
                            }
                            last_steer = Some((t, c.position_rad));
                        }
                        Message::AccelCmd(p) | Message::BrakeCmd(p) => {
                            prop_assert!(longitudinal);
                            prop_assert!(!p.flags.ignore_overrides && !p.flags.clear_faults);
                            prop_assert!((0.0..=1.0 + 3e-3).contains(&p.pedal));
                            prop_assert!(p.flags.enable || p.pedal == 0.0);
                            prop_assert!(!p.flags.enable || armed);
                        }
                        other => prop_assert!(false, "{:?} went out", other),
                    }
                }
            }
        }
    }
}

#[derive(Clone, Debug)]
enum Event {
    Setpoint(f64),
    Engage,
    Disengage,
    Torque { raw: f64, ms: u64 },
    Fault(SimFault),
    ClearFaults,
    CameraPause(u64),
    Nothing,
}

fn event() -> impl Strategy<Value = Event> {
    prop_oneof![
        6 => prop_oneof![
            8 => -12.0f64..12.0,
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => prop::sample::select(vec![-4.5, 4.5, 8.0, -11.0, 30.0]),
        ]
        .prop_map(Event::Setpoint),
        3 => Just(Event::Engage),
        1 => Just(Event::Disengage),
        1 => (-8.0f64..8.0, 10u64..600).prop_map(|(raw, ms)| Event::Torque { raw, ms }),
        1 => prop::sample::select(vec![
            SimFault::SteeringPacmodFault,
            SimFault::SystemFault,
            SimFault::SilenceSteeringReport,
            SimFault::SilenceAllReports,
        ])
        .prop_map(Event::Fault),
        2 => Just(Event::ClearFaults),
        1 => (50u64..500).prop_map(Event::CameraPause),
        2 => Just(Event::Nothing),
    ]
}

/// One run of the real node core against the simulated PACMod under
/// `events` (each followed by a gap in ms); checks what reached the wire
/// and returns it.
fn run_core_case(
    inference_hz: f64,
    events: Vec<(Event, u64)>,
) -> Result<Vec<(u64, CanFrame, bool)>, TestCaseError> {
    let mut params = ControlCoreParams::default();
    params.node.inference_rate_hz = inference_hz;
    let mut core = ControlCore::new(&params, None, 0);
    let mut sim = PacmodSim::new(SimParams::default(), 0);
    let codec = Codec::new(DbcVersion::V3_4);
    let period = (1e9 / inference_hz) as u64;
    let (mut t, mut seq, mut angle) = (0u64, 0u64, 0.0f64);
    let mut camera_until = 0u64;
    let mut wire = Vec::new();
    let mut next_event = 300 * MS;
    let mut events = events.into_iter();
    let mut pending: Option<(Event, u64)> = events.next();
    while let Some((ev, gap_ms)) = pending.clone() {
        t += STEP_NS;
        if t >= next_event {
            match ev {
                Event::Setpoint(a) => angle = a,
                Event::Engage => core.handle_input(ControlInput::Engage(true), t),
                Event::Disengage => core.handle_input(ControlInput::Engage(false), t),
                Event::Torque { raw, ms } => sim.apply_driver_torque(raw, ms * MS, t),
                Event::Fault(f) => sim.inject_fault(f, t),
                Event::ClearFaults => {
                    for f in [
                        SimFault::SteeringPacmodFault,
                        SimFault::SystemFault,
                        SimFault::SilenceSteeringReport,
                        SimFault::SilenceAllReports,
                    ] {
                        sim.clear_fault(f, t);
                    }
                }
                Event::CameraPause(ms) => camera_until = t + ms * MS,
                Event::Nothing => {}
            }
            next_event = t + gap_ms * MS;
            pending = events.next();
        }
        if t >= camera_until && t % (33 * MS) < STEP_NS {
            core.handle_input(
                ControlInput::FrameSeen {
                    recv_ns: MonoTime::from_ns(t),
                },
                t,
            );
        }
        if t >= camera_until && t % period < STEP_NS {
            seq += 1;
            let e = Estimate {
                frame_seq: seq,
                frame_stamp_ns: RosTime::from_ns(t - 9 * MS),
                frame_recv_ns: MonoTime::from_ns(t - 9 * MS),
                preprocessed_ns: MonoTime::from_ns(t - 5 * MS),
                inferred_ns: MonoTime::from_ns(t - MS),
                model_angle_rad: angle,
                frame_id: FrameId::new("cam"),
            };
            core.handle_input(ControlInput::Estimate(e), t);
        }
        if core.next_deadline().is_some_and(|d| d <= t) {
            core.handle_timeout(t);
        }
        while let Some(f) = core.poll_transmit(t) {
            wire.push((t, f, core.state().is_armed()));
            sim.handle_frame(&f, t);
        }
        while let Some(f) = sim.poll_transmit(t) {
            core.handle_frame(&TimedFrame { t_ns: t, frame: f }, t);
        }
        while core.poll_output().is_some() {}
    }
    prop_assert_eq!(
        core.tx_check().violations(),
        0,
        "refused: {:?}",
        core.tx_check().last_violation()
    );
    prop_assert_eq!(core.tx_check().checked(), wire.len() as u64);
    let mut last: Option<(u64, f64)> = None;
    for (t, f, _) in &wire {
        let Ok(Message::SteeringCmd(c)) = codec.decode(f) else {
            prop_assert!(false, "{:?}", f);
            unreachable!();
        };
        prop_assert!(c.position_rad.abs() <= 8.0 + 1e-3);
        if c.flags.enable {
            prop_assert!(c.position_rad.abs() <= 4.5 + 3e-3);
            if let Some((t0, p0)) = last {
                let dt = ((t - t0) as f64 * 1e-9).min(0.066);
                prop_assert!((c.position_rad - p0).abs() <= 3.0 * dt + 3e-3);
            }
        }
        last = Some((*t, c.position_rad));
    }
    Ok(wire)
}

proptest! {
    #![proptest_config(common::proptest_config(
        CORE_CASES,
        "tests/tx_check_props.proptest-regressions"
    ))]

    #[test]
    fn the_real_node_core_is_never_refused(
        inference_hz in prop::sample::select(vec![12.0, 30.0]),
        events in proptest::collection::vec((event(), 20u64..400), 5..40),
    ) {
        let wire = run_core_case(inference_hz, events)?;
        let enabled = wire.iter().filter(|(_, f, _)| f.data[0] & 1 == 1).count() as u64;
        ENABLED_FRAMES.fetch_add(enabled, Ordering::Relaxed);
        if enabled > 30 {
            ENGAGED_CASES.fetch_add(1, Ordering::Relaxed);
        }
        if CASES.fetch_add(1, Ordering::Relaxed) + 1 == CORE_CASES {
            let engaged = ENGAGED_CASES.load(Ordering::Relaxed);
            eprintln!(
                "{engaged} of {CORE_CASES} cases engaged, {} ENABLE=1 frames checked",
                ENABLED_FRAMES.load(Ordering::Relaxed)
            );
            // a check of the generator (the property must see engaged
            // cases), not of the node: 15-25 of 48 engage (30 runs); CI
            // once saw 10, below the quarter this asked for
            prop_assert!(engaged >= CORE_CASES / 8, "only {} cases engaged", engaged);
        }
    }
}

/// Found by the property above: the driver's torque left the wheel at
/// -4.506 rad, 6 mrad past the gate's clamp, and the node engaged there
/// (engaging starts where the wheel is). Engage is now refused with the
/// wheel beyond the clamp (`EngageRejected::WheelOutOfRange`).
#[test]
fn no_engage_with_the_wheel_just_past_the_clamp() {
    use Event::*;
    let events = vec![
        (Setpoint(0.0), 20),
        (Setpoint(-4.682638837507359), 20),
        (Engage, 181),
        (Setpoint(-11.0), 245),
        (ClearFaults, 343),
        (Engage, 226),
        (ClearFaults, 203),
        (Setpoint(-5.229472092887819), 277),
        (
            Torque {
                raw: -7.753614357715257,
                ms: 152,
            },
            80,
        ),
        (ClearFaults, 278),
        (Setpoint(-4.5), 307),
        (Engage, 20),
        (Setpoint(0.0), 30),
    ];
    if let Err(e) = run_core_case(12.0, events) {
        panic!("{e}");
    }
}

/// The wheel turned far (2 s of driver torque, to about -7.8 rad): before
/// the engage check, the node engaged there and its own slewing frames
/// were refused by the transmit check (`PositionOutOfRange`); now engage
/// is refused until the wheel is back within the clamp.
#[test]
fn no_engage_with_the_wheel_far_past_the_clamp() {
    use Event::*;
    for ms in [300u64, 1000, 2000] {
        let events = vec![
            (Setpoint(-4.5), 20),
            (Torque { raw: -7.9, ms }, ms + 3000),
            (Engage, 1500),
            (Nothing, 20),
        ];
        match run_core_case(30.0, events) {
            Ok(wire) => assert!(!wire.is_empty()),
            Err(e) => panic!("torque {ms} ms: {e}"),
        }
    }
}
