//! [`InterventionLog`]: the durable intervention log, one JSON object per
//! line, each `write` + `fsync`'d before `append` returns so that no record
//! is lost if the process dies right after. **An adapter (file I/O)**: call
//! it off the hot path (e.g. from the task that drains controller events);
//! an intervention happens at most a few times per drive.

use crate::pacmod::InterventionRecord;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum InterventionLogError {
    #[error("cannot open intervention log {path}: {source}")]
    Open {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot append to intervention log {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot serialise intervention record: {0}")]
    Serialise(#[from] serde_json::Error),
}

#[derive(Debug)]
pub struct InterventionLog {
    path: PathBuf,
    file: File,
    appended: u64,
    line: Vec<u8>,
}

impl InterventionLog {
    /// Opens (creating if needed) `path` for appending; the parent directory
    /// is fsync'd on creation so the file itself survives a crash.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, InterventionLogError> {
        let path = path.as_ref().to_path_buf();
        let existed = path.exists();
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|source| InterventionLogError::Open {
                path: path.clone(),
                source,
            })?;
        let mut file = file;
        if existed {
            end_torn_line(&mut file, &path)?;
        }
        if !existed {
            let parent = path
                .parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(Path::new("."));
            if let Ok(dir) = File::open(parent) {
                let _ = dir.sync_all();
            }
        }
        Ok(Self {
            path,
            file,
            appended: 0,
            line: Vec::with_capacity(512),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Records appended through this handle.
    pub fn appended(&self) -> u64 {
        self.appended
    }

    /// Appends one record as a JSON line and fsyncs (data) before returning.
    pub fn append(&mut self, rec: &InterventionRecord) -> Result<(), InterventionLogError> {
        self.line.clear();
        serde_json::to_writer(&mut self.line, rec)?;
        self.line.push(b'\n');
        let werr = |source| InterventionLogError::Write {
            path: self.path.clone(),
            source,
        };
        self.file.write_all(&self.line).map_err(werr)?;
        self.file
            .sync_data()
            .map_err(|source| InterventionLogError::Write {
                path: self.path.clone(),
                source,
            })?;
        self.appended += 1;
        Ok(())
    }
}

/// A log whose last line has no newline (the computer lost power during a
/// write; a single `write` of one line is not torn by SIGKILL) gets one
/// before anything is appended, so the next record is a line of its own
/// and the torn fragment stays a single unparsable line (warned about).
fn end_torn_line(file: &mut File, path: &Path) -> Result<(), InterventionLogError> {
    use std::io::{Read, Seek, SeekFrom};
    let werr = |source| InterventionLogError::Write {
        path: path.to_path_buf(),
        source,
    };
    let len = file.metadata().map_err(werr)?.len();
    if len == 0 {
        return Ok(());
    }
    let mut last = [0u8; 1];
    let mut reader = File::open(path).map_err(werr)?;
    reader.seek(SeekFrom::Start(len - 1)).map_err(werr)?;
    reader.read_exact(&mut last).map_err(werr)?;
    if last[0] != b'\n' {
        tracing::warn!(
            file = %path.display(),
            "the intervention log ends in a torn line (power loss during a write?): \
             it is kept as is and closed with a newline"
        );
        file.write_all(b"\n").map_err(werr)?;
        file.sync_data().map_err(werr)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pacmod::intervention::InterventionCause;

    fn rec(t_ns: u64) -> InterventionRecord {
        InterventionRecord {
            t_ns,
            cause: InterventionCause::Torque,
            raw_torque: -3.5,
            commanded_angle_rad: 0.25,
            measured_angle_rad: 0.2,
            setpoint_angle_rad: 0.3,
            speed_m_s: Some(12.5),
            position_x_m: None,
            position_y_m: None,
            engaged_for_ns: 5_000_000_000,
        }
    }

    #[test]
    fn a_torn_last_line_does_not_swallow_the_next_record() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("interventions.jsonl");
        std::fs::write(&path, "{\"t_ns\":1}\n{\"t_ns\":2,\"cau").unwrap();
        let mut log = InterventionLog::open(&path).unwrap();
        log.append(&rec(3)).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3, "{text:?}");
        assert_eq!(lines[1], "{\"t_ns\":2,\"cau");
        let v: serde_json::Value = serde_json::from_str(lines[2]).unwrap();
        assert_eq!(v["t_ns"], 3);
        // a clean file gets nothing extra
        drop(log);
        let mut log = InterventionLog::open(&path).unwrap();
        log.append(&rec(4)).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap().lines().count(), 4);
    }

    #[test]
    fn appends_json_lines_across_reopen() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("interventions.jsonl");
        let mut log = InterventionLog::open(&path).unwrap();
        log.append(&rec(1)).unwrap();
        log.append(&rec(2)).unwrap();
        drop(log);
        let mut log = InterventionLog::open(&path).unwrap();
        log.append(&rec(3)).unwrap();
        assert_eq!(log.appended(), 1);
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 3);
        assert_eq!(lines[2]["t_ns"], 3);
        assert_eq!(lines[0]["cause"], "torque");
        assert_eq!(lines[0]["raw_torque"], -3.5);
        assert_eq!(lines[0]["speed_m_s"], 12.5);
        assert!(lines[0]["position_x_m"].is_null());
    }

    #[test]
    fn open_error_names_the_path() {
        let err = InterventionLog::open("/nonexistent-dir/x.jsonl").unwrap_err();
        assert!(
            err.to_string().contains("/nonexistent-dir/x.jsonl"),
            "{err}"
        );
    }
}
