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
