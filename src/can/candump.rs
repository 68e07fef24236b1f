//! candump log files (`candump -l`, can-utils' log format):
//!
//! ```text
//! (1436509052.249713) vcan0 12C#01FC180BB8000000
//! ```
//!
//! `(seconds.micros) interface id#data`: 3 hex digits = standard id, 8 =
//! extended (an error frame has `CAN_ERR_FLAG` 0x20000000 in it); `id#R` is
//! a remote frame, `id##F...` CAN FD. Data may contain `.` separators. A
//! trailing direction token (`R` / `T`, newer can-utils) is accepted.
//! Parsing is robust: a bad line is an error for that line only;
//! [`CandumpReader`] counts bad lines and goes on.

use super::error_frame::{ErrorFrame, CAN_ERR_FLAG};
use super::frame::CanFrame;
use std::io::BufRead;

/// What one log line holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LogKind {
    Data(CanFrame),
    Error(ErrorFrame),
    /// A remote frame (id, dlc); carries no data.
    Remote {
        id: u32,
        extended: bool,
    },
    /// A CAN FD frame (not used by PACMod 3; skipped).
    Fd {
        id: u32,
    },
}

/// One parsed line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LogLine<'a> {
    /// Timestamp in nanoseconds since the Unix epoch (as logged).
    pub t_ns: u64,
    pub iface: &'a str,
    pub kind: LogKind,
}

/// Why a line did not parse.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CandumpError {
    #[error("expected 3 fields `(time) iface frame`, got {0}")]
    Fields(usize),
    #[error("bad timestamp {0:?} (expected `(seconds.fraction)`)")]
    Timestamp(String),
    #[error("bad frame {0:?} (expected `ID#DATA`)")]
    Frame(String),
    #[error("bad CAN id {0:?} (3 hex digits standard, 8 extended)")]
    Id(String),
    #[error("line is not UTF-8 text")]
    Utf8,
    #[error("bad data {0:?} (even number of hex digits, at most 8 bytes)")]
    Data(String),
}

/// Parses one `candump -l` line.
pub fn parse_line(line: &str) -> Result<LogLine<'_>, CandumpError> {
    let fields: Vec<&str> = line.split_whitespace().collect();
    let (ts, iface, frame) = match fields.as_slice() {
        [ts, iface, frame] => (*ts, *iface, *frame),
        [ts, iface, frame, dir] if matches!(*dir, "R" | "T") => (*ts, *iface, *frame),
        other => return Err(CandumpError::Fields(other.len())),
    };
    let t_ns = parse_time(ts).ok_or_else(|| CandumpError::Timestamp(ts.to_string()))?;
    let kind = parse_frame(frame)?;
    Ok(LogLine { t_ns, iface, kind })
}

fn parse_time(ts: &str) -> Option<u64> {
    let inner = ts.strip_prefix('(')?.strip_suffix(')')?;
    let (secs, frac) = inner.split_once('.').unwrap_or((inner, ""));
    if secs.is_empty()
        || !secs.bytes().all(|b| b.is_ascii_digit())
        || !frac.bytes().all(|b| b.is_ascii_digit())
    {
        return None;
    }
    if frac.len() > 9 {
        return None;
    }
    let s: u64 = secs.parse().ok()?;
    let mut ns: u64 = if frac.is_empty() {
        0
    } else {
        frac.parse().ok()?
    };
    for _ in frac.len()..9 {
        ns *= 10;
    }
    s.checked_mul(1_000_000_000)?.checked_add(ns)
}

fn parse_frame(s: &str) -> Result<LogKind, CandumpError> {
    let (id_s, rest) = s
        .split_once('#')
        .ok_or_else(|| CandumpError::Frame(s.to_string()))?;
    let (raw_id, extended) = match id_s.len() {
        3 => (
            u32::from_str_radix(id_s, 16).map_err(|_| CandumpError::Id(id_s.to_string()))?,
            false,
        ),
        8 => (
            u32::from_str_radix(id_s, 16).map_err(|_| CandumpError::Id(id_s.to_string()))?,
            true,
        ),
        _ => return Err(CandumpError::Id(id_s.to_string())),
    };
    if !id_s.bytes().all(|b| b.is_ascii_hexdigit()) || (!extended && raw_id > 0x7FF) {
        return Err(CandumpError::Id(id_s.to_string()));
    }
    if rest.starts_with('#') {
        return Ok(LogKind::Fd {
            id: raw_id & 0x1FFF_FFFF,
        });
    }
    if let Some(dlc) = rest.strip_prefix('R').or_else(|| rest.strip_prefix('r')) {
        if !dlc.is_empty() && (dlc.len() != 1 || !dlc.bytes().all(|b| b.is_ascii_digit())) {
            return Err(CandumpError::Data(rest.to_string()));
        }
        return Ok(LogKind::Remote {
            id: raw_id & 0x1FFF_FFFF,
            extended,
        });
    }
    let mut data = [0u8; 8];
    let mut len = 0usize;
    let digits: Vec<u8> = rest.bytes().filter(|&b| b != b'.').collect();
    if digits.len() % 2 != 0 || digits.len() > 16 || !digits.iter().all(|b| b.is_ascii_hexdigit()) {
        return Err(CandumpError::Data(rest.to_string()));
    }
    for pair in digits.chunks(2) {
        let hi = hex_val(pair[0]);
        let lo = hex_val(pair[1]);
        data[len] = (hi << 4) | lo;
        len += 1;
    }
    if extended && raw_id & CAN_ERR_FLAG != 0 {
        return Ok(LogKind::Error(ErrorFrame::from_raw(raw_id, &data[..len])));
    }
    if extended && raw_id > 0x1FFF_FFFF {
        return Err(CandumpError::Id(id_s.to_string()));
    }
    Ok(LogKind::Data(CanFrame {
        id: raw_id,
        extended,
        len: len as u8,
        data,
    }))
}

fn hex_val(b: u8) -> u8 {
    match b {
        b'0'..=b'9' => b - b'0',
        b'a'..=b'f' => b - b'a' + 10,
        b'A'..=b'F' => b - b'A' + 10,
        _ => 0,
    }
}

/// Formats a data frame as a `candump -l` line (no newline).
pub fn format_line(t_ns: u64, iface: &str, frame: &CanFrame) -> String {
    use std::fmt::Write;
    let mut s = format!(
        "({}.{:06}) {} ",
        t_ns / 1_000_000_000,
        (t_ns % 1_000_000_000) / 1000,
        iface
    );
    if frame.extended {
        let _ = write!(s, "{:08X}#", frame.id);
    } else {
        let _ = write!(s, "{:03X}#", frame.id);
    }
    for b in frame.payload() {
        let _ = write!(s, "{b:02X}");
    }
    s
}

/// An owned parsed line with its line number (1-based).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LogRecord {
    pub line_no: usize,
    pub t_ns: u64,
    pub iface: String,
    pub kind: LogKind,
}

/// Reads a candump log line by line; bad lines are counted (and the first
/// few kept for reporting), never fatal. Blank lines and `#` comments are
/// skipped.
pub struct CandumpReader<R> {
    input: R,
    line: String,
    line_no: usize,
    /// Lines that did not parse.
    pub bad_lines: usize,
    /// The first [`Self::KEEP_ERRORS`] bad lines: (line number, error).
    pub first_errors: Vec<(usize, CandumpError)>,
    /// Read errors (I/O, invalid UTF-8) end the iteration; kept here.
    pub io_error: Option<std::io::Error>,
}

impl<R: BufRead> CandumpReader<R> {
    pub const KEEP_ERRORS: usize = 10;

    pub fn new(input: R) -> Self {
        Self {
            input,
            line: String::new(),
            line_no: 0,
            bad_lines: 0,
            first_errors: Vec::new(),
            io_error: None,
        }
    }
}

impl<R: BufRead> Iterator for CandumpReader<R> {
    type Item = LogRecord;

    fn next(&mut self) -> Option<LogRecord> {
        loop {
            self.line.clear();
            match self.input.read_line(&mut self.line) {
                Ok(0) => return None,
                Ok(_) => {}
                Err(e) if e.kind() == std::io::ErrorKind::InvalidData => {
                    // not UTF-8: read_line consumed the line; count it as bad
                    self.line_no += 1;
                    self.bad_lines += 1;
                    if self.first_errors.len() < Self::KEEP_ERRORS {
                        self.first_errors.push((self.line_no, CandumpError::Utf8));
                    }
                    continue;
                }
                Err(e) => {
                    self.io_error = Some(e);
                    return None;
                }
            }
            self.line_no += 1;
            let t = self.line.trim();
            if t.is_empty() || t.starts_with('#') {
                continue;
            }
            match parse_line(t) {
                Ok(l) => {
                    return Some(LogRecord {
                        line_no: self.line_no,
                        t_ns: l.t_ns,
                        iface: l.iface.to_string(),
                        kind: l.kind,
                    })
                }
                Err(e) => {
                    self.bad_lines += 1;
                    if self.first_errors.len() < Self::KEEP_ERRORS {
                        self.first_errors.push((self.line_no, e));
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_documented_example() {
        let l = parse_line("(1436509052.249713) vcan0 12C#01FC180BB8000000").unwrap();
        assert_eq!(l.t_ns, 1_436_509_052_249_713_000);
        assert_eq!(l.iface, "vcan0");
        assert_eq!(
            l.kind,
            LogKind::Data(CanFrame::new(
                0x12C,
                [0x01, 0xFC, 0x18, 0x0B, 0xB8, 0, 0, 0]
            ))
        );
    }

    #[test]
    fn extended_remote_fd_error_short_and_dotted() {
        let l = parse_line("(1.5) can0 1ABCDEF0#0102").unwrap();
        assert_eq!(l.t_ns, 1_500_000_000);
        match l.kind {
            LogKind::Data(f) => {
                assert!(f.extended);
                assert_eq!(f.id, 0x1ABC_DEF0);
                assert_eq!(f.payload(), &[1, 2]);
            }
            k => panic!("{k:?}"),
        }
        assert_eq!(
            parse_line("(2.0) can0 123#R").unwrap().kind,
            LogKind::Remote {
                id: 0x123,
                extended: false
            }
        );
        assert_eq!(
            parse_line("(2.0) can0 123##1112233").unwrap().kind,
            LogKind::Fd { id: 0x123 }
        );
        match parse_line("(2.0) can0 20000040#0000000000000000")
            .unwrap()
            .kind
        {
            LogKind::Error(e) => assert!(e.is_bus_off()),
            k => panic!("{k:?}"),
        }
        match parse_line("(2.0) can0 010#").unwrap().kind {
            LogKind::Data(f) => assert_eq!(f.len, 0),
            k => panic!("{k:?}"),
        }
        match parse_line("(3.000001) can0 22C#01.02.03 R").unwrap().kind {
            LogKind::Data(f) => assert_eq!(f.payload(), &[1, 2, 3]),
            k => panic!("{k:?}"),
        }
    }

    #[test]
    fn rejects_bad_lines_with_reasons() {
        assert_eq!(parse_line("vcan0 12C#00"), Err(CandumpError::Fields(2)));
        assert!(matches!(
            parse_line("(12x.3) vcan0 12C#00"),
            Err(CandumpError::Timestamp(_))
        ));
        assert!(matches!(
            parse_line("1.3 vcan0 12C#00"),
            Err(CandumpError::Timestamp(_))
        ));
        assert!(matches!(
            parse_line("(1.3) vcan0 12C00"),
            Err(CandumpError::Frame(_))
        ));
        assert!(matches!(
            parse_line("(1.3) vcan0 12#00"),
            Err(CandumpError::Id(_))
        ));
        assert!(matches!(
            parse_line("(1.3) vcan0 800#00"),
            Err(CandumpError::Id(_))
        ));
        assert!(matches!(
            parse_line("(1.3) vcan0 12G#00"),
            Err(CandumpError::Id(_))
        ));
        assert!(matches!(
            parse_line("(1.3) vcan0 12C#0"),
            Err(CandumpError::Data(_))
        ));
        assert!(matches!(
            parse_line("(1.3) vcan0 12C#000000000000000000"),
            Err(CandumpError::Data(_))
        ));
        assert!(matches!(
            parse_line("(1.3) vcan0 12C#ZZ"),
            Err(CandumpError::Data(_))
        ));
    }

    #[test]
    fn format_round_trips() {
        let f = CanFrame::new(0x12C, [0x01, 0xFC, 0x18, 0x0B, 0xB8, 0, 0, 0]);
        let s = format_line(1_436_509_052_249_713_000, "vcan0", &f);
        assert_eq!(s, "(1436509052.249713) vcan0 12C#01FC180BB8000000");
        let e = CanFrame {
            id: 0x1234_5678,
            extended: true,
            len: 2,
            data: [0xAB, 0xCD, 0, 0, 0, 0, 0, 0],
        };
        let s = format_line(5, "can1", &e);
        assert_eq!(s, "(0.000000) can1 12345678#ABCD");
        assert_eq!(parse_line(&s).unwrap().kind, LogKind::Data(e));
    }

    #[test]
    fn reader_counts_bad_lines_and_continues() {
        let text = b"# comment\n(1.0) vcan0 010#01\ngarbage here\n\n(2.0) vcan0 22C#\xff\xfe\n(3.0) vcan0 22C#0102\n";
        let mut r = CandumpReader::new(&text[..]);
        let recs: Vec<LogRecord> = r.by_ref().collect();
        assert_eq!(recs.len(), 2);
        assert_eq!(recs[0].line_no, 2);
        assert_eq!(recs[1].line_no, 6);
        assert_eq!(r.bad_lines, 2);
        assert_eq!(r.first_errors.len(), 2);
        assert_eq!(r.first_errors[0], (3, CandumpError::Fields(2)));
        assert_eq!(r.first_errors[1], (5, CandumpError::Utf8));
        assert!(r.io_error.is_none());
    }
}
