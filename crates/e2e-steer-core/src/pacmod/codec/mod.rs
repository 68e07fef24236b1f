//! PACMod 3 codec: typed [`Message`]s <-> [`CanFrame`]s for a given
//! [`DbcVersion`].
//!
//! **Hand-written bit packing, not a DBC-driven crate.** The node needs 13
//! messages whose fields are byte-aligned big-endian integers and single
//! bits. A small table of `start|len@0±` signal descriptions per DBC
//! version (copied from the DBC, DBC notation kept so a reader can compare
//! line by line) plus one generic Motorola bit walker is about 300 lines,
//! allocation-free, panic-free and `const`. A DBC-parsing crate would add a
//! dependency (and a rebuild) for everyone, parse text at start-up (an error
//! path and allocations on a safety-relevant component), and generated code
//! would hide the layout in `build.rs` output. The price, trusting our own
//! tables, is paid by checking them against an independent decoder:
//! `tests/cantools_codec.rs` has Python `cantools` (loading the DBC shipped
//! in `tests/data/`) decode what we encode and encode what we decode.
//!
//! **DBC version is a parameter**: [`Codec::new`] takes a [`DbcVersion`];
//! each version is its own module with its own identifiers and layouts
//! (`v3_4`). DBC 11 (GLOBAL_CMD 0x80, GLOBAL_RPT_2, counters) adds a
//! variant and a module `v11`, not a redesign.
//!
//! **Range handling**: out-of-range physical values (including NaN and
//! infinities) are clamped to the intersection of the DBC's `[min|max]` and
//! the field's raw range, and counted in [`EncodeStats::clamped`]; they are
//! never wrapped. Decoding checks the identifier, the frame format and the
//! DLC and returns a typed [`DecodeError`].

mod v3_4;

use super::messages::{Message, MessageKind};
use crate::can::CanFrame;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// The PACMod DBC API version spoken on the bus.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum DbcVersion {
    /// DBC 3.4.0 (Lexus RX-450h MY 2016+ per AutonomouStuff).
    #[default]
    #[serde(rename = "3.4")]
    V3_4,
}

impl DbcVersion {
    pub const ALL: [DbcVersion; 1] = [DbcVersion::V3_4];

    pub const fn as_str(self) -> &'static str {
        match self {
            DbcVersion::V3_4 => "3.4",
        }
    }
}

impl fmt::Display for DbcVersion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A DBC version string this build does not implement.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unsupported PACMod DBC version {got:?} (supported: 3.4)")]
pub struct UnsupportedDbcVersion {
    pub got: String,
}

impl FromStr for DbcVersion {
    type Err = UnsupportedDbcVersion;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim() {
            "3.4" | "3.4.0" | "v3.4" => Ok(DbcVersion::V3_4),
            other => Err(UnsupportedDbcVersion {
                got: other.to_string(),
            }),
        }
    }
}

/// A frame the codec cannot turn into a [`Message`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("CAN id 0x{id:X} is not a PACMod message handled by DBC {version}")]
    UnknownId { id: u32, version: DbcVersion },
    #[error("CAN id 0x{id:X} is an extended (29-bit) id; PACMod 3 uses 11-bit ids")]
    ExtendedId { id: u32 },
    #[error("{name} (0x{id:X}): DLC {got}, expected {expected}")]
    WrongDlc {
        name: &'static str,
        id: u32,
        expected: u8,
        got: u8,
    },
    #[error("{name}.{signal}: raw value {raw} is not a known enumeration value")]
    InvalidEnum {
        name: &'static str,
        signal: &'static str,
        raw: u8,
    },
}

/// Counters of what encoding had to correct.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct EncodeStats {
    /// Signals whose physical value was outside the encodable range (or
    /// not finite) and was clamped.
    pub clamped: u64,
}

/// The codec for one DBC version. Cheap to copy.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Codec {
    version: DbcVersion,
}

impl Codec {
    pub const fn new(version: DbcVersion) -> Self {
        Self { version }
    }

    pub const fn version(&self) -> DbcVersion {
        self.version
    }

    /// The 11-bit identifier of `kind` in this DBC version.
    pub const fn id(&self, kind: MessageKind) -> u32 {
        match self.version {
            DbcVersion::V3_4 => v3_4::id(kind),
        }
    }

    /// The DLC of `kind` in this DBC version.
    pub const fn dlc(&self, kind: MessageKind) -> u8 {
        match self.version {
            DbcVersion::V3_4 => v3_4::dlc(kind),
        }
    }

    /// Every signal the codec packs, per message, under the DBC's signal
    /// names (what `tests/dbc_layout.rs` compares with the DBC file).
    pub const fn layout(&self) -> &'static [(MessageKind, &'static [(&'static str, Sig)])] {
        match self.version {
            DbcVersion::V3_4 => v3_4::LAYOUT,
        }
    }

    /// The message kind carried by a standard identifier, if any.
    pub fn kind_of(&self, id: u32) -> Option<MessageKind> {
        MessageKind::ALL.iter().copied().find(|k| self.id(*k) == id)
    }

    /// Encodes `msg`; clamps (and counts in `stats`) out-of-range values.
    pub fn encode(&self, msg: &Message, stats: &mut EncodeStats) -> CanFrame {
        match self.version {
            DbcVersion::V3_4 => v3_4::encode(msg, stats),
        }
    }

    /// Decodes one frame, checking id, frame format and DLC.
    pub fn decode(&self, frame: &CanFrame) -> Result<Message, DecodeError> {
        if frame.extended {
            return Err(DecodeError::ExtendedId { id: frame.id });
        }
        let kind = self.kind_of(frame.id).ok_or(DecodeError::UnknownId {
            id: frame.id,
            version: self.version,
        })?;
        let expected = self.dlc(kind);
        if frame.len != expected {
            return Err(DecodeError::WrongDlc {
                name: kind.name(),
                id: frame.id,
                expected,
                got: frame.len,
            });
        }
        match self.version {
            DbcVersion::V3_4 => v3_4::decode(kind, &frame.data),
        }
    }
}

/// One signal as the DBC writes it: `SG_ NAME : start|len@0± (scale,0) [min|max]`.
/// Only Motorola (`@0`) signals with zero offset occur in the messages we use.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sig {
    pub start: u8,
    pub len: u8,
    pub signed: bool,
    pub scale: f64,
    pub min: f64,
    pub max: f64,
}

impl Sig {
    /// A one-bit flag at DBC start bit `start`.
    pub const fn bit(start: u8) -> Self {
        Self {
            start,
            len: 1,
            signed: false,
            scale: 1.0,
            min: 0.0,
            max: 1.0,
        }
    }

    /// Raw integer range of the field.
    fn raw_range(&self) -> (i64, i64) {
        let len = u32::from(self.len.clamp(1, 63));
        if self.signed {
            (-(1i64 << (len - 1)), (1i64 << (len - 1)) - 1)
        } else {
            (0, (1i64 << len) - 1)
        }
    }

    /// Raw range intersected with the DBC's physical `[min|max]`.
    fn encodable_raw_range(&self) -> (i64, i64) {
        let (rmin, rmax) = self.raw_range();
        let pmin = (self.min / self.scale).round();
        let pmax = (self.max / self.scale).round();
        let lo = if pmin.is_finite() {
            (pmin as i64).max(rmin)
        } else {
            rmin
        };
        let hi = if pmax.is_finite() {
            (pmax as i64).min(rmax)
        } else {
            rmax
        };
        if lo <= hi {
            (lo, hi)
        } else {
            (rmin, rmax)
        }
    }

    /// Writes a physical value, clamping into range (counted).
    pub fn put(&self, data: &mut [u8; 8], value: f64, stats: &mut EncodeStats) {
        let (lo, hi) = self.encodable_raw_range();
        let scaled = value / self.scale;
        let raw = if !scaled.is_finite() {
            stats.clamped += 1;
            if scaled.is_nan() {
                0i64.clamp(lo, hi)
            } else if scaled > 0.0 {
                hi
            } else {
                lo
            }
        } else {
            let r = scaled.round();
            if r < lo as f64 {
                stats.clamped += 1;
                lo
            } else if r > hi as f64 {
                stats.clamped += 1;
                hi
            } else {
                r as i64
            }
        };
        self.put_raw(data, raw as u64);
    }

    /// Writes an integer value, clamping into range (counted).
    pub fn put_int(&self, data: &mut [u8; 8], value: i64, stats: &mut EncodeStats) {
        let (lo, hi) = self.encodable_raw_range();
        let raw = if value < lo {
            stats.clamped += 1;
            lo
        } else if value > hi {
            stats.clamped += 1;
            hi
        } else {
            value
        };
        self.put_raw(data, raw as u64);
    }

    pub fn put_bool(&self, data: &mut [u8; 8], value: bool) {
        self.put_raw(data, u64::from(value));
    }

    /// The physical value.
    pub fn get(&self, data: &[u8; 8]) -> f64 {
        self.get_int(data) as f64 * self.scale
    }

    /// The raw value, sign-extended for signed signals.
    pub fn get_int(&self, data: &[u8; 8]) -> i64 {
        let raw = self.get_raw(data);
        let len = u32::from(self.len.clamp(1, 63));
        if self.signed && (raw >> (len - 1)) & 1 == 1 {
            (raw as i64) - (1i64 << len)
        } else {
            raw as i64
        }
    }

    pub fn get_bool(&self, data: &[u8; 8]) -> bool {
        self.get_raw(data) != 0
    }

    /// Motorola bit order: `start` is the MSB; walking towards the LSB goes
    /// down within a byte and then to bit 7 of the next byte.
    fn walk(&self) -> impl Iterator<Item = usize> {
        let mut pos = usize::from(self.start);
        (0..self.len).map(move |_| {
            let here = pos;
            pos = if pos % 8 == 0 { pos + 15 } else { pos - 1 };
            here
        })
    }

    fn get_raw(&self, data: &[u8; 8]) -> u64 {
        self.walk().fold(0u64, |acc, pos| {
            let bit = data.get(pos / 8).map_or(0, |b| (b >> (pos % 8)) & 1);
            (acc << 1) | u64::from(bit)
        })
    }

    fn put_raw(&self, data: &mut [u8; 8], raw: u64) {
        let len = u32::from(self.len);
        for (i, pos) in self.walk().enumerate() {
            let bit = (raw >> (len - 1 - i as u32)) & 1;
            if let Some(byte) = data.get_mut(pos / 8) {
                let mask = 1u8 << (pos % 8);
                if bit == 1 {
                    *byte |= mask;
                } else {
                    *byte &= !mask;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pacmod::messages::*;

    fn codec() -> Codec {
        Codec::new(DbcVersion::V3_4)
    }

    #[test]
    fn golden_vector_from_facts() {
        let mut stats = EncodeStats::default();
        let msg = Message::SteeringCmd(SteeringCmd {
            flags: CommandFlags {
                enable: true,
                ..Default::default()
            },
            position_rad: -1.0,
            rotation_rate_rad_s: 3.0,
        });
        let f = codec().encode(&msg, &mut stats);
        assert_eq!(f.id, 0x12C);
        assert_eq!(f.len, 8);
        assert_eq!(f.data, [0x01, 0xFC, 0x18, 0x0B, 0xB8, 0, 0, 0]);
        assert_eq!(stats.clamped, 0);
        assert_eq!(codec().decode(&f), Ok(msg));
    }

    #[test]
    fn out_of_range_clamps_and_counts_never_wraps() {
        let mut stats = EncodeStats::default();
        let c = codec();
        let f = c.encode(
            &Message::SteeringCmd(SteeringCmd {
                flags: CommandFlags::default(),
                position_rad: 40.0,
                rotation_rate_rad_s: -1.0,
            }),
            &mut stats,
        );
        assert_eq!(stats.clamped, 2);
        let Ok(Message::SteeringCmd(d)) = c.decode(&f) else {
            panic!("decode")
        };
        assert!((d.position_rad - 32.767).abs() < 1e-9);
        assert_eq!(d.rotation_rate_rad_s, 0.0);
        for (v, want) in [
            (f64::NAN, 0.0),
            (f64::INFINITY, 1.0),
            (-0.5, 0.0),
            (1.5, 1.0),
        ] {
            let f = c.encode(
                &Message::AccelCmd(PedalCmd {
                    flags: CommandFlags::default(),
                    pedal: v,
                }),
                &mut stats,
            );
            let Ok(Message::AccelCmd(d)) = c.decode(&f) else {
                panic!("decode")
            };
            assert_eq!(d.pedal, want, "pedal {v}");
        }
        assert_eq!(stats.clamped, 6);
    }

    #[test]
    fn decode_checks_id_format_and_dlc() {
        let c = codec();
        assert_eq!(
            c.decode(&CanFrame::new(0x7FF, [0; 8])),
            Err(DecodeError::UnknownId {
                id: 0x7FF,
                version: DbcVersion::V3_4
            })
        );
        let mut ext = CanFrame::new(0x12C, [0; 8]);
        ext.extended = true;
        assert_eq!(c.decode(&ext), Err(DecodeError::ExtendedId { id: 0x12C }));
        let short = CanFrame::from_slice(0x22C, &[0; 7]).unwrap();
        assert!(matches!(
            c.decode(&short),
            Err(DecodeError::WrongDlc {
                expected: 8,
                got: 7,
                ..
            })
        ));
        let comp = CanFrame::from_slice(0x20, &[1, 2, 0xA5, 1]).unwrap();
        let Ok(Message::ComponentRpt(r)) = c.decode(&comp) else {
            panic!("component")
        };
        assert_eq!((r.counter, r.complement, r.config_fault), (5, 0xA, true));
        let bad_gear = CanFrame::new(0x128, [0, 5, 0, 0, 0, 0, 0, 0]);
        assert!(matches!(
            c.decode(&bad_gear),
            Err(DecodeError::InvalidEnum { raw: 5, .. })
        ));
    }

    #[test]
    fn every_kind_roundtrips_and_ids_are_unique() {
        let c = codec();
        for k in MessageKind::ALL {
            assert_eq!(c.kind_of(c.id(k)), Some(k));
        }
        let wheel = Message::WheelSpeedRpt(WheelSpeedRpt {
            front_left_rad_s: -12.34,
            front_right_rad_s: 5.0,
            rear_left_rad_s: -327.68,
            rear_right_rad_s: 327.67,
        });
        let mut stats = EncodeStats::default();
        let f = c.encode(&wheel, &mut stats);
        assert_eq!(stats.clamped, 0);
        let Ok(Message::WheelSpeedRpt(w)) = c.decode(&f) else {
            panic!("wheel")
        };
        assert!((w.front_left_rad_s + 12.34).abs() < 1e-9);
        assert!((w.rear_left_rad_s + 327.68).abs() < 1e-9);
    }

    #[test]
    fn version_parses() {
        assert_eq!("3.4".parse::<DbcVersion>(), Ok(DbcVersion::V3_4));
        assert!("11".parse::<DbcVersion>().is_err());
    }
}
