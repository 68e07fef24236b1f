//! The codec's hand-written signal tables (`pacmod/codec/v3_4.rs`) against
//! the DBC file itself, parsed by an independent parser (the `can-dbc`
//! crate): every message's identifier and DLC, and every signal's start
//! bit, length, byte order, sign, scale, offset and range. Plain `cargo
//! test`, no Python; `tests/cantools_codec.rs` checks the bytes with
//! cantools as well.

use can_dbc::{ByteOrder, Dbc, NumericValue, ValueType};
use e2e_steer::pacmod::{Codec, DbcVersion, MessageKind, Sig};

/// Where the codec departs from the DBC on purpose, each with its reason.
/// `(message, signal, what)`.
const DBC_DEFECTS: [(&str, &str, &str); 3] = [
    // The DBC marks FRONT_LEFT `7|16@0+` with the range [-327.68|327.67]
    // that only a signed field has; the other three wheels are signed. The
    // codec reads all four as signed (tests/cantools_codec.rs).
    ("WHEEL_SPEED_RPT", "WHEEL_SPD_FRONT_LEFT", "sign"),
    // Enumerations: the codec takes the whole 8-bit field and rejects the
    // values it does not know itself (SHIFT_CMD NONE = 7 is valid on the
    // car; the DBC's [0|4] leaves it out).
    ("SHIFT_CMD", "SHIFT_CMD", "range"),
    ("TURN_CMD", "TURN_SIGNAL_CMD", "range"),
];

fn defect(message: &str, signal: &str, what: &str) -> bool {
    DBC_DEFECTS.contains(&(message, signal, what))
}

fn value(v: NumericValue) -> f64 {
    match v {
        NumericValue::Uint(u) => u as f64,
        NumericValue::Int(i) => i as f64,
        NumericValue::Double(d) => d,
    }
}

fn dbc() -> Dbc {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/as_pacmod_v3.4.0.dbc"
    );
    let text = std::fs::read_to_string(path).expect("the DBC file");
    Dbc::try_from(text.as_str()).expect("the DBC parses")
}

type Layout<'a> = Vec<(MessageKind, Vec<(&'a str, Sig)>)>;

fn layout_of(codec: Codec) -> Layout<'static> {
    codec
        .layout()
        .iter()
        .map(|(k, s)| (*k, s.to_vec()))
        .collect()
}

/// Every difference between `layout` (the codec's tables) and the DBC.
fn differences(dbc: &Dbc, codec: Codec, layout: &Layout<'_>) -> Vec<String> {
    let mut out = Vec::new();
    for kind in MessageKind::ALL {
        if !layout.iter().any(|(k, _)| *k == kind) {
            out.push(format!("{kind:?}: not in the codec's layout table"));
        }
    }
    for (kind, signals) in layout {
        let name = kind.name();
        let Some(m) = dbc.messages.iter().find(|m| m.name == name) else {
            out.push(format!("{name}: not in the DBC"));
            continue;
        };
        if m.id.raw() != codec.id(*kind) {
            out.push(format!(
                "{name}: id {:#x}, DBC {:#x}",
                codec.id(*kind),
                m.id.raw()
            ));
        }
        if m.size != u64::from(codec.dlc(*kind)) {
            out.push(format!("{name}: DLC {}, DBC {}", codec.dlc(*kind), m.size));
        }
        for s in &m.signals {
            if !signals.iter().any(|(n, _)| *n == s.name) {
                out.push(format!("{name}.{}: in the DBC, not in the codec", s.name));
            }
        }
        for &(
            sig_name,
            Sig {
                start,
                len,
                signed,
                scale,
                min,
                max,
            },
        ) in signals
        {
            let Some(s) = m.signals.iter().find(|s| s.name == sig_name) else {
                out.push(format!("{name}.{sig_name}: not in the DBC"));
                continue;
            };
            let mut check = |what: &str, ok: bool, ours: String, theirs: String| {
                if !ok && !defect(name, sig_name, what) {
                    out.push(format!("{name}.{sig_name} {what}: {ours}, DBC {theirs}"));
                }
            };
            check(
                "start bit",
                s.start_bit == u64::from(start),
                start.to_string(),
                s.start_bit.to_string(),
            );
            check(
                "length",
                s.size == u64::from(len),
                len.to_string(),
                s.size.to_string(),
            );
            check(
                "byte order",
                s.byte_order == ByteOrder::BigEndian,
                "big-endian".into(),
                format!("{:?}", s.byte_order),
            );
            let dbc_signed = s.value_type == ValueType::Signed;
            check(
                "sign",
                dbc_signed == signed,
                signed.to_string(),
                dbc_signed.to_string(),
            );
            check(
                "scale",
                s.factor == scale,
                scale.to_string(),
                s.factor.to_string(),
            );
            check("offset", s.offset == 0.0, "0".into(), s.offset.to_string());
            let (lo, hi) = (value(s.min), value(s.max));
            check(
                "range",
                lo == min && hi == max,
                format!("[{min}|{max}]"),
                format!("[{lo}|{hi}]"),
            );
        }
    }
    out
}

#[test]
fn every_message_and_signal_of_the_codec_is_the_dbc_s() {
    let dbc = dbc();
    for version in DbcVersion::ALL {
        let codec = Codec::new(version);
        let diff = differences(&dbc, codec, &layout_of(codec));
        assert!(diff.is_empty(), "DBC {version}:\n{}", diff.join("\n"));
    }
}

/// The check can fail: the documented defects are real differences (each
/// exception is needed), and a wrong table entry would be reported.
#[test]
fn the_exceptions_are_needed_and_a_wrong_entry_is_caught() {
    let dbc = dbc();
    for (message, signal, what) in DBC_DEFECTS {
        let m = dbc.messages.iter().find(|m| m.name == message).unwrap();
        let s = m.signals.iter().find(|s| s.name == signal).unwrap();
        let differs = match what {
            "sign" => s.value_type != ValueType::Signed,
            "range" => value(s.max) != 255.0,
            other => panic!("{other}"),
        };
        assert!(
            differs,
            "{message}.{signal}: the DBC agrees ({what}); drop the exception"
        );
    }
    // Wrong entries are named: POSITION one bit off, a flag missing.
    let codec = Codec::new(DbcVersion::V3_4);
    let mut wrong = layout_of(codec);
    let (_, steering) = wrong
        .iter_mut()
        .find(|(k, _)| *k == MessageKind::SteeringCmd)
        .unwrap();
    steering
        .iter_mut()
        .find(|(n, _)| *n == "POSITION")
        .unwrap()
        .1
        .start = 14;
    steering.retain(|(n, _)| *n != "CLEAR_FAULTS");
    let diff = differences(&dbc, codec, &wrong);
    assert_eq!(
        diff,
        [
            "STEERING_CMD.CLEAR_FAULTS: in the DBC, not in the codec",
            "STEERING_CMD.POSITION start bit: 14, DBC 15",
        ],
        "{diff:?}"
    );
}
