//! The PACMod codec checked against an independent decoder: Python
//! `cantools` loading the DBC shipped in `tests/data/`.
//!
//! - forward: random and edge values (out of range, NaN, infinities, exact
//!   bounds) are encoded by our codec and decoded by cantools; every DBC
//!   signal is compared with the value the DBC's own range and scale
//!   (reported by cantools, not taken from our tables) say it must have;
//!   clamps are counted exactly;
//! - reverse: cantools encodes random raw values, our codec decodes, field by
//!   field;
//! - the golden vector of the facts file.
//!
//! The field <-> DBC-signal mapping below is written here, independently of
//! the codec's tables. Needs env `E2E_STEER_PYTHON` (a Python with cantools).

use e2e_steer::can::CanFrame;
use e2e_steer::pacmod::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

const CASES: usize = 250;

struct Cantools {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

impl Cantools {
    fn start() -> Self {
        let python = std::env::var("E2E_STEER_PYTHON").unwrap_or_else(|_| {
            panic!("E2E_STEER_PYTHON is not set: point it at a Python with cantools (e.g. .venv/bin/python)")
        });
        let root = env!("CARGO_MANIFEST_DIR");
        let mut child = Command::new(&python)
            .arg(format!("{root}/tools/cantools_check.py"))
            .arg(format!("{root}/tests/data/as_pacmod_v3.4.0.dbc"))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {python}: {e}"));
        let stdin = child.stdin.take().unwrap();
        let stdout = BufReader::new(child.stdout.take().unwrap());
        Self {
            child,
            stdin,
            stdout,
        }
    }

    fn ask(&mut self, req: Value) -> Value {
        writeln!(self.stdin, "{req}").unwrap();
        self.stdin.flush().unwrap();
        let mut line = String::new();
        self.stdout.read_line(&mut line).unwrap();
        let resp: Value = serde_json::from_str(&line)
            .unwrap_or_else(|e| panic!("cantools_check.py answered {line:?} to {req}: {e}"));
        assert_eq!(resp["ok"], json!(true), "cantools failed on {req}: {resp}");
        resp
    }
}

impl Drop for Cantools {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A DBC signal as cantools reports it.
#[derive(Debug, Clone)]
struct Meta {
    scale: f64,
    min: f64,
    max: f64,
    len: u32,
    signed: bool,
}

impl Meta {
    fn from_json(v: &Value) -> Self {
        assert_eq!(v["offset"].as_f64(), Some(0.0));
        assert_eq!(v["byte_order"], json!("big_endian"));
        Self {
            scale: v["scale"].as_f64().unwrap(),
            min: v["min"].as_f64().unwrap(),
            max: v["max"].as_f64().unwrap(),
            len: v["length"].as_u64().unwrap() as u32,
            signed: v["signed"].as_bool().unwrap(),
        }
    }

    /// Raw range: the field's bits intersected with the DBC's [min|max].
    fn raw_range(&self) -> (i64, i64) {
        let (rmin, rmax) = if self.signed {
            (-(1i64 << (self.len - 1)), (1i64 << (self.len - 1)) - 1)
        } else {
            (0, (1i64 << self.len) - 1)
        };
        let lo = ((self.min / self.scale).round() as i64).max(rmin);
        let hi = ((self.max / self.scale).round() as i64).min(rmax);
        (lo, hi)
    }

    /// What an encoder that clamps (never wraps) must put on the wire, and
    /// whether it had to clamp.
    fn expect(&self, v: f64) -> (f64, bool) {
        let (lo, hi) = self.raw_range();
        let s = v / self.scale;
        let (raw, clamped) = if s.is_nan() {
            (0i64.clamp(lo, hi), true)
        } else if s.is_infinite() {
            (if s > 0.0 { hi } else { lo }, true)
        } else {
            let r = s.round();
            if r < lo as f64 {
                (lo, true)
            } else if r > hi as f64 {
                (hi, true)
            } else {
                (r as i64, false)
            }
        };
        (raw as f64 * self.scale, clamped)
    }
}

type Metas = BTreeMap<String, Meta>;

/// DBC 3.4 marks WHEEL_SPD_FRONT_LEFT unsigned with a signed range: a known
/// DBC defect (facts file). Our codec treats it as signed like the other
/// three wheels; cantools reads the same 16 bits as unsigned. SHIFT_CMD's
/// DBC range [0|4] lacks NONE = 7, which the vendor driver sends (facts).
fn fix_dbc_defects(name: &str, metas: &mut Metas) {
    if name == "SHIFT_CMD" {
        if let Some(m) = metas.get_mut("SHIFT_CMD") {
            m.max = m.max.max(7.0);
        }
    }
    if name == "WHEEL_SPEED_RPT" {
        if let Some(m) = metas.get_mut("WHEEL_SPD_FRONT_LEFT") {
            assert!(!m.signed, "DBC defect fixed upstream? FL is now signed");
            m.signed = true;
        }
    }
}

fn cantools_value_as_ours(msg: &str, sig: &str, v: f64) -> f64 {
    if msg == "WHEEL_SPEED_RPT" && sig == "WHEEL_SPD_FRONT_LEFT" && v > 327.675 {
        v - 655.36
    } else {
        v
    }
}

fn b(x: bool) -> f64 {
    f64::from(u8::from(x))
}

fn flags_signals(f: &CommandFlags, out: &mut Vec<(&'static str, f64)>) {
    out.push(("ENABLE", b(f.enable)));
    out.push(("IGNORE_OVERRIDES", b(f.ignore_overrides)));
    out.push(("CLEAR_OVERRIDE", b(f.clear_override)));
    out.push(("CLEAR_FAULTS", b(f.clear_faults)));
}

fn status_signals(s: &SystemStatus, out: &mut Vec<(&'static str, f64)>) {
    out.push(("ENABLED", b(s.enabled)));
    out.push(("OVERRIDE_ACTIVE", b(s.override_active)));
    out.push(("COMMAND_OUTPUT_FAULT", b(s.command_output_fault)));
    out.push(("INPUT_OUTPUT_FAULT", b(s.input_output_fault)));
    out.push(("OUTPUT_REPORTED_FAULT", b(s.output_reported_fault)));
    out.push(("PACMOD_FAULT", b(s.pacmod_fault)));
    out.push(("VEHICLE_FAULT", b(s.vehicle_fault)));
}

/// Our typed fields under their DBC signal names (written from the DBC).
fn to_signals(m: &Message) -> Vec<(&'static str, f64)> {
    let mut o = Vec::new();
    match m {
        Message::SteeringCmd(c) => {
            flags_signals(&c.flags, &mut o);
            o.push(("POSITION", c.position_rad));
            o.push(("ROTATION_RATE", c.rotation_rate_rad_s));
        }
        Message::AccelCmd(c) => {
            flags_signals(&c.flags, &mut o);
            o.push(("ACCEL_CMD", c.pedal));
        }
        Message::BrakeCmd(c) => {
            flags_signals(&c.flags, &mut o);
            o.push(("BRAKE_CMD", c.pedal));
        }
        Message::ShiftCmd(c) => {
            flags_signals(&c.flags, &mut o);
            o.push(("SHIFT_CMD", f64::from(c.gear.raw())));
        }
        Message::TurnCmd(c) => {
            flags_signals(&c.flags, &mut o);
            o.push(("TURN_SIGNAL_CMD", f64::from(c.signal.raw())));
        }
        Message::GlobalRpt(r) => {
            o.push(("PACMOD_SYSTEM_ENABLED", b(r.system_enabled)));
            o.push(("PACMOD_SYSTEM_OVERRIDE_ACTIVE", b(r.system_override_active)));
            o.push(("USR_CAN_TIMEOUT", b(r.usr_can_timeout)));
            o.push(("STR_CAN_TIMEOUT", b(r.str_can_timeout)));
            o.push(("BRK_CAN_TIMEOUT", b(r.brk_can_timeout)));
            o.push(("PACMOD_SUBSYSTEM_TIMEOUT", b(r.subsystem_timeout)));
            o.push(("VEH_CAN_TIMEOUT", b(r.veh_can_timeout)));
            o.push(("PACMOD_SYSTEM_FAULT_ACTIVE", b(r.system_fault_active)));
            o.push(("CONFIG_FAULT_ACTIVE", b(r.config_fault_active)));
            o.push(("USR_CAN_READ_ERRORS", f64::from(r.usr_can_read_errors)));
        }
        Message::SteeringRpt(r) => {
            status_signals(&r.status, &mut o);
            o.push(("MANUAL_INPUT", r.manual_input_rad));
            o.push(("COMMANDED_VALUE", r.commanded_value_rad));
            o.push(("OUTPUT_VALUE", r.output_value_rad));
        }
        Message::AccelRpt(r) | Message::BrakeRpt(r) => {
            status_signals(&r.status, &mut o);
            o.push(("MANUAL_INPUT", r.manual_input));
            o.push(("COMMANDED_VALUE", r.commanded_value));
            o.push(("OUTPUT_VALUE", r.output_value));
        }
        Message::SteeringAuxRpt(r) => {
            o.push(("RAW_POSITION", r.raw_position));
            o.push(("RAW_TORQUE", r.raw_torque));
            o.push(("ROTATION_RATE", r.rotation_rate_rad_s));
            o.push(("USER_INTERACTION", b(r.user_interaction)));
            o.push(("RAW_POSITION_IS_VALID", b(r.raw_position_valid)));
            o.push(("RAW_TORQUE_IS_VALID", b(r.raw_torque_valid)));
            o.push(("ROTATION_RATE_IS_VALID", b(r.rotation_rate_valid)));
            o.push(("USER_INTERACTION_IS_VALID", b(r.user_interaction_valid)));
        }
        Message::VehicleSpeedRpt(r) => {
            o.push(("VEHICLE_SPEED", r.speed_m_s));
            o.push(("VEHICLE_SPEED_VALID", b(r.valid)));
        }
        Message::WheelSpeedRpt(r) => {
            o.push(("WHEEL_SPD_FRONT_LEFT", r.front_left_rad_s));
            o.push(("WHEEL_SPD_FRONT_RIGHT", r.front_right_rad_s));
            o.push(("WHEEL_SPD_REAR_LEFT", r.rear_left_rad_s));
            o.push(("WHEEL_SPD_REAR_RIGHT", r.rear_right_rad_s));
        }
        Message::ComponentRpt(r) => {
            o.push(("COMPONENT_TYPE", f64::from(r.component_type)));
            o.push(("COMPONENT_FUNC", f64::from(r.component_func)));
            o.push(("COUNTER", f64::from(r.counter)));
            o.push(("COMPLEMENT", f64::from(r.complement)));
            o.push(("CONFIG_FAULT", b(r.config_fault)));
        }
    }
    o
}

/// A physical value around `[lo, hi]`: mostly inside, sometimes beyond,
/// sometimes exactly on a bound, sometimes not finite.
fn value(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    let span = hi - lo;
    match rng.random_range(0..100) {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3..=5 => lo,
        6..=8 => hi,
        9 => 0.0,
        10..=24 => rng.random_range(lo - 0.3 * span..hi + 0.3 * span),
        _ => rng.random_range(lo..=hi),
    }
}

fn flags(rng: &mut ChaCha8Rng) -> CommandFlags {
    CommandFlags {
        enable: rng.random(),
        ignore_overrides: rng.random(),
        clear_override: rng.random(),
        clear_faults: rng.random(),
    }
}

fn status(rng: &mut ChaCha8Rng) -> SystemStatus {
    SystemStatus {
        enabled: rng.random(),
        override_active: rng.random(),
        command_output_fault: rng.random(),
        input_output_fault: rng.random(),
        output_reported_fault: rng.random(),
        pacmod_fault: rng.random(),
        vehicle_fault: rng.random(),
    }
}

fn pedal_rpt(rng: &mut ChaCha8Rng) -> PedalRpt {
    PedalRpt {
        status: status(rng),
        manual_input: value(rng, 0.0, 1.0),
        commanded_value: value(rng, 0.0, 1.0),
        output_value: value(rng, 0.0, 1.0),
    }
}

fn random_message(kind: MessageKind, rng: &mut ChaCha8Rng) -> Message {
    const GEARS: [Gear; 6] = [
        Gear::Park,
        Gear::Reverse,
        Gear::Neutral,
        Gear::Forward,
        Gear::Low,
        Gear::None,
    ];
    const TURNS: [TurnSignal; 4] = [
        TurnSignal::Right,
        TurnSignal::None,
        TurnSignal::Left,
        TurnSignal::Hazard,
    ];
    let ang = 32.767;
    match kind {
        MessageKind::SteeringCmd => Message::SteeringCmd(SteeringCmd {
            flags: flags(rng),
            position_rad: value(rng, -ang, ang),
            rotation_rate_rad_s: value(rng, 0.0, 65.535),
        }),
        MessageKind::AccelCmd => Message::AccelCmd(PedalCmd {
            flags: flags(rng),
            pedal: value(rng, 0.0, 1.0),
        }),
        MessageKind::BrakeCmd => Message::BrakeCmd(PedalCmd {
            flags: flags(rng),
            pedal: value(rng, 0.0, 1.0),
        }),
        MessageKind::ShiftCmd => Message::ShiftCmd(ShiftCmd {
            flags: flags(rng),
            gear: GEARS[rng.random_range(0..6)],
        }),
        MessageKind::TurnCmd => Message::TurnCmd(TurnCmd {
            flags: flags(rng),
            signal: TURNS[rng.random_range(0..4)],
        }),
        MessageKind::GlobalRpt => Message::GlobalRpt(GlobalRpt {
            system_enabled: rng.random(),
            system_override_active: rng.random(),
            usr_can_timeout: rng.random(),
            str_can_timeout: rng.random(),
            brk_can_timeout: rng.random(),
            subsystem_timeout: rng.random(),
            veh_can_timeout: rng.random(),
            system_fault_active: rng.random(),
            config_fault_active: rng.random(),
            usr_can_read_errors: rng.random(),
        }),
        MessageKind::SteeringRpt => Message::SteeringRpt(SteeringRpt {
            status: status(rng),
            manual_input_rad: value(rng, -ang, ang),
            commanded_value_rad: value(rng, -ang, ang),
            output_value_rad: value(rng, -ang, ang),
        }),
        MessageKind::AccelRpt => Message::AccelRpt(pedal_rpt(rng)),
        MessageKind::BrakeRpt => Message::BrakeRpt(pedal_rpt(rng)),
        MessageKind::SteeringAuxRpt => Message::SteeringAuxRpt(SteeringAuxRpt {
            raw_position: value(rng, -ang, ang),
            raw_torque: value(rng, -ang, ang),
            rotation_rate_rad_s: value(rng, 0.0, 65.535),
            user_interaction: rng.random(),
            raw_position_valid: rng.random(),
            raw_torque_valid: rng.random(),
            rotation_rate_valid: rng.random(),
            user_interaction_valid: rng.random(),
        }),
        MessageKind::VehicleSpeedRpt => Message::VehicleSpeedRpt(VehicleSpeedRpt {
            speed_m_s: value(rng, -327.68, 327.67),
            valid: rng.random(),
        }),
        MessageKind::WheelSpeedRpt => Message::WheelSpeedRpt(WheelSpeedRpt {
            front_left_rad_s: value(rng, -327.68, 327.67),
            front_right_rad_s: value(rng, -327.68, 327.67),
            rear_left_rad_s: value(rng, -327.68, 327.67),
            rear_right_rad_s: value(rng, -327.68, 327.67),
        }),
        MessageKind::ComponentRpt => Message::ComponentRpt(ComponentRpt {
            component_type: rng.random(),
            component_func: rng.random(),
            counter: rng.random_range(0..16),
            complement: rng.random_range(0..16),
            config_fault: rng.random(),
        }),
    }
}

fn metas(py: &mut Cantools, codec: &Codec, kind: MessageKind) -> Metas {
    let resp = py.ask(json!({"op": "meta", "name": kind.name()}));
    assert_eq!(
        resp["id"].as_u64(),
        Some(u64::from(codec.id(kind))),
        "{} id",
        kind.name()
    );
    assert_eq!(
        resp["dlc"].as_u64(),
        Some(u64::from(codec.dlc(kind))),
        "{} dlc",
        kind.name()
    );
    let mut m: Metas = resp["signals"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), Meta::from_json(v)))
        .collect();
    fix_dbc_defects(kind.name(), &mut m);
    m
}

fn hex(f: &CanFrame) -> String {
    f.payload().iter().map(|x| format!("{x:02x}")).collect()
}

#[test]
fn cantools_decodes_what_we_encode() {
    let mut py = Cantools::start();
    let codec = Codec::new(DbcVersion::V3_4);
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0001);
    let mut total_clamps = 0u64;
    for kind in MessageKind::ALL {
        let metas = metas(&mut py, &codec, kind);
        for case in 0..CASES {
            let msg = random_message(kind, &mut rng);
            let sigs = to_signals(&msg);
            let names: Vec<&str> = sigs.iter().map(|(n, _)| *n).collect();
            let dbc_names: Vec<&str> = metas.keys().map(String::as_str).collect();
            let mut sorted = names.clone();
            sorted.sort_unstable();
            assert_eq!(
                sorted,
                dbc_names,
                "{}: our fields must cover every DBC signal",
                kind.name()
            );

            let mut stats = EncodeStats::default();
            let frame = codec.encode(&msg, &mut stats);
            assert_eq!(frame.id, codec.id(kind));
            let resp = py.ask(
                json!({"op": "decode", "name": kind.name(), "id": frame.id, "data": hex(&frame)}),
            );
            let mut want_clamps = 0u64;
            for (name, v) in &sigs {
                let meta = &metas[*name];
                let (want, clamped) = meta.expect(*v);
                want_clamps += u64::from(clamped);
                let got = resp["signals"][*name].as_f64().unwrap();
                let got = cantools_value_as_ours(kind.name(), name, got);
                assert!(
                    (got - want).abs() <= 1e-9 + meta.scale * 1e-6,
                    "{} case {case} {name}: input {v}, cantools read {got}, expected {want} (frame {})",
                    kind.name(),
                    hex(&frame)
                );
                if !clamped {
                    assert!(
                        (got - v).abs() <= meta.scale / 2.0 + 1e-9,
                        "{} {name}: {v} -> {got}",
                        kind.name()
                    );
                }
            }
            assert_eq!(
                stats.clamped,
                want_clamps,
                "{} case {case}: clamp count for {msg:?}",
                kind.name()
            );
            total_clamps += want_clamps;
        }
    }
    assert!(
        total_clamps > 100,
        "the generator must exercise clamping (got {total_clamps})"
    );
}

#[test]
fn we_decode_what_cantools_encodes() {
    let mut py = Cantools::start();
    let codec = Codec::new(DbcVersion::V3_4);
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0002);
    for kind in MessageKind::ALL {
        let mut metas = metas(&mut py, &codec, kind);
        // cantools encodes FL as unsigned: only non-negative values survive.
        if let Some(m) = metas.get_mut("WHEEL_SPD_FRONT_LEFT") {
            m.signed = false;
        }
        for case in 0..CASES {
            let mut sigs = BTreeMap::new();
            for (name, meta) in &metas {
                let (lo, hi) = meta.raw_range();
                let raw = match name.as_str() {
                    "SHIFT_CMD" => [0, 1, 2, 3, 4, 7][rng.random_range(0..6)],
                    _ => match rng.random_range(0..10) {
                        0 => lo,
                        1 => hi,
                        _ => rng.random_range(lo..=hi),
                    },
                };
                sigs.insert(name.clone(), raw as f64 * meta.scale);
            }
            let resp = py.ask(json!({"op": "encode", "name": kind.name(), "signals": sigs}));
            let bytes: Vec<u8> = (0..resp["data"].as_str().unwrap().len() / 2)
                .map(|i| {
                    u8::from_str_radix(&resp["data"].as_str().unwrap()[2 * i..2 * i + 2], 16)
                        .unwrap()
                })
                .collect();
            let frame = CanFrame::from_slice(codec.id(kind), &bytes).unwrap();
            let msg = codec.decode(&frame).unwrap_or_else(|e| {
                panic!(
                    "{} case {case}: cannot decode {bytes:02x?}: {e}",
                    kind.name()
                )
            });
            assert_eq!(msg.kind(), kind);
            for (name, got) in to_signals(&msg) {
                let want = sigs[name];
                assert!(
                    (got - want).abs() <= 1e-9,
                    "{} case {case} {name}: cantools encoded {want}, we decoded {got} ({bytes:02x?})",
                    kind.name()
                );
            }
        }
    }
}

#[test]
fn golden_vector_agrees_with_cantools() {
    let mut py = Cantools::start();
    let resp = py.ask(json!({"op": "encode", "name": "STEERING_CMD", "signals": {
        "ENABLE": 1, "IGNORE_OVERRIDES": 0, "CLEAR_OVERRIDE": 0, "CLEAR_FAULTS": 0,
        "POSITION": -1.0, "ROTATION_RATE": 3.0}}));
    assert_eq!(resp["data"], json!("01fc180bb8000000"));
    let codec = Codec::new(DbcVersion::V3_4);
    let mut stats = EncodeStats::default();
    let f = codec.encode(
        &Message::SteeringCmd(SteeringCmd {
            flags: CommandFlags {
                enable: true,
                ..Default::default()
            },
            position_rad: -1.0,
            rotation_rate_rad_s: 3.0,
        }),
        &mut stats,
    );
    assert_eq!(hex(&f), "01fc180bb8000000");
}
