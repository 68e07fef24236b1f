//! candump log files (`candump -l`, can-utils' log format):
//!
//! ```text
//! (1436509052.249713) vcan0 12C#01FC180BB8000000
//! ```
//!
//! Lines are parsed and written by the `socketcan` crate's candump module
//! (`socketcan::dump`, the grammar of can-utils' `lib.h`: six fractional
//! digits, 3 hex digits = standard id, 8 = extended, `CAN_ERR_FLAG` for
//! error frames, `#R` remote, `##` CAN FD, a trailing `R` / `T`
//! direction). What it does not do, and [`CandumpReader`] adds: blank
//! lines and `#` comments are skipped, a bad line (or one that is not
//! UTF-8) is counted with its line number and the reading goes on, and the
//! frames come out as the core's [`CanFrame`] / [`ErrorFrame`].

use super::socketcan::to_socketcan;
use super::{CanFrame, ErrorFrame};
use socketcan::dump::{CanDumpRecord, Reader};
use socketcan::{CanAnyFrame, EmbeddedFrame, Frame};
use std::io::BufRead;

/// What one log line holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LogKind {
    Data(CanFrame),
    Error(ErrorFrame),
    /// A remote frame; carries no data.
    Remote {
        id: u32,
        extended: bool,
    },
    /// A CAN FD frame (not used by PACMod 3; skipped).
    Fd {
        id: u32,
    },
}

/// Why a line did not parse.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CandumpError {
    #[error("line is not UTF-8 text")]
    Utf8,
    /// `socketcan::dump`'s reason.
    #[error("{0} (expected `(seconds.micros) iface ID#DATA` as candump -l writes it)")]
    Parse(String),
}

/// Parses one `candump -l` line: (timestamp ns, interface, frame).
pub fn parse_line(line: &str) -> Result<(u64, String, LogKind), CandumpError> {
    let record = Reader::from_reader(line.as_bytes())
        .next_record()
        .map_err(|e| CandumpError::Parse(e.to_string()))?
        .ok_or_else(|| CandumpError::Parse("empty line".into()))?;
    let kind = match &record.frame {
        CanAnyFrame::Normal(f) => {
            let mut data = [0u8; 8];
            let payload = f.data();
            data[..payload.len()].copy_from_slice(payload);
            LogKind::Data(CanFrame {
                id: f.raw_id(),
                extended: f.is_extended(),
                len: payload.len() as u8,
                data,
            })
        }
        CanAnyFrame::Error(e) => LogKind::Error(ErrorFrame::from_raw(e.error_bits(), e.data())),
        CanAnyFrame::Remote(f) => LogKind::Remote {
            id: f.raw_id(),
            extended: f.is_extended(),
        },
        CanAnyFrame::Fd(f) => LogKind::Fd { id: f.raw_id() },
    };
    Ok((record.t_us.saturating_mul(1000), record.device, kind))
}

/// Formats a data frame as a `candump -l` line (no newline); `None` for a
/// frame no CAN bus can carry (an id out of range).
pub fn format_line(t_ns: u64, iface: &str, frame: &CanFrame) -> Option<String> {
    let record = CanDumpRecord {
        t_us: t_ns / 1000,
        device: iface.to_string(),
        frame: CanAnyFrame::Normal(to_socketcan(frame)?),
        direction: None,
    };
    Some(record.to_string())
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
                Ok((t_ns, iface, kind)) => {
                    return Some(LogRecord {
                        line_no: self.line_no,
                        t_ns,
                        iface,
                        kind,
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

    fn kind(line: &str) -> LogKind {
        parse_line(line).unwrap().2
    }

    #[test]
    fn parses_the_documented_example() {
        let (t_ns, iface, k) =
            parse_line("(1436509052.249713) vcan0 12C#01FC180BB8000000").unwrap();
        assert_eq!(t_ns, 1_436_509_052_249_713_000);
        assert_eq!(iface, "vcan0");
        assert_eq!(
            k,
            LogKind::Data(CanFrame::new(
                0x12C,
                [0x01, 0xFC, 0x18, 0x0B, 0xB8, 0, 0, 0]
            ))
        );
    }

    #[test]
    fn extended_remote_fd_error_short_and_directed() {
        match kind("(1.500000) can0 1ABCDEF0#0102") {
            LogKind::Data(f) => {
                assert!(f.extended);
                assert_eq!(f.id, 0x1ABC_DEF0);
                assert_eq!(f.payload(), &[1, 2]);
            }
            k => panic!("{k:?}"),
        }
        assert_eq!(
            kind("(2.000000) can0 123#R"),
            LogKind::Remote {
                id: 0x123,
                extended: false
            }
        );
        assert_eq!(
            kind("(2.000000) can0 123##1112233"),
            LogKind::Fd { id: 0x123 }
        );
        match kind("(2.000000) can0 20000040#0000000000000000") {
            LogKind::Error(e) => assert!(e.is_bus_off()),
            k => panic!("{k:?}"),
        }
        match kind("(2.000000) can0 010#") {
            LogKind::Data(f) => assert_eq!(f.len, 0),
            k => panic!("{k:?}"),
        }
        match kind("(3.000001) can0 22C#010203 R") {
            LogKind::Data(f) => assert_eq!(f.payload(), &[1, 2, 3]),
            k => panic!("{k:?}"),
        }
    }

    #[test]
    fn rejects_bad_lines_with_reasons() {
        for bad in [
            "vcan0 12C#00",
            "(12x.300000) vcan0 12C#00",
            "(1.3) vcan0 12C#00",
            "(1.300000) vcan0 12C00",
            "(1.300000) vcan0 12#00",
            "(1.300000) vcan0 800#00",
            "(1.300000) vcan0 12G#00",
            "(1.300000) vcan0 12C#0",
            "(1.300000) vcan0 12C#000000000000000000",
            "(1.300000) vcan0 12C#ZZ",
        ] {
            let e = parse_line(bad).unwrap_err();
            assert!(
                matches!(&e, CandumpError::Parse(r) if !r.is_empty()),
                "{bad:?}: {e:?}"
            );
            assert!(e.to_string().contains("candump -l"), "{e}");
        }
    }

    #[test]
    fn format_round_trips() {
        let f = CanFrame::new(0x12C, [0x01, 0xFC, 0x18, 0x0B, 0xB8, 0, 0, 0]);
        let s = format_line(1_436_509_052_249_713_000, "vcan0", &f).unwrap();
        assert_eq!(s, "(1436509052.249713) vcan0 12C#01FC180BB8000000");
        let e = CanFrame {
            id: 0x1234_5678,
            extended: true,
            len: 2,
            data: [0xAB, 0xCD, 0, 0, 0, 0, 0, 0],
        };
        let s = format_line(5, "can1", &e).unwrap();
        assert_eq!(s, "(0.000000) can1 12345678#ABCD");
        assert_eq!(kind(&s), LogKind::Data(e));
        let bad = CanFrame::new(0x800, [0; 8]);
        assert_eq!(format_line(0, "can0", &bad), None);
    }

    #[test]
    fn reader_counts_bad_lines_and_continues() {
        let text = b"# comment\n(1.000000) vcan0 010#01\ngarbage here\n\n(2.000000) vcan0 22C#\xff\xfe\n(3.000000) vcan0 22C#0102\n";
        let mut r = CandumpReader::new(&text[..]);
        let recs: Vec<LogRecord> = r.by_ref().collect();
        assert_eq!(recs.len(), 2);
        assert_eq!(recs[0].line_no, 2);
        assert_eq!(recs[1].line_no, 6);
        assert_eq!(r.bad_lines, 2);
        assert_eq!(r.first_errors.len(), 2);
        assert_eq!(r.first_errors[0].0, 3);
        assert!(matches!(r.first_errors[0].1, CandumpError::Parse(_)));
        assert_eq!(r.first_errors[1], (5, CandumpError::Utf8));
        assert!(r.io_error.is_none());
    }
}
