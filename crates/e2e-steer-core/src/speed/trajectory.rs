//! The expert trajectory: where a human drove, in which direction and how
//! fast, loaded from a CSV file at start (never on the hot path).
//!
//! # File format
//! A CSV file with a header row. Columns are found by name, in any order;
//! other columns are ignored (so a CSV export of the reference's parquet
//! file loads as is). Names are matched case-sensitively after trimming.
//!
//! | column | alternative name | unit | required |
//! |---|---|---|---|
//! | `x` | `position_x` | m, map frame | yes |
//! | `y` | `position_y` | m, map frame | yes |
//! | `yaw` | | rad, counter-clockwise from +x (REP 103) | yes |
//! | `speed` | `vehicle_speed` | m/s, >= 0 | yes |
//! | `t` | | s (any epoch), strictly increasing | no |
//! | `t_ns` | | ns (any epoch), strictly increasing | no |
//! | `steering_angle` | | rad, steering-wheel angle, positive = left | no |
//!
//! Every value must be finite, `speed` must be non-negative and, when a
//! time column is present, time must strictly increase from row to row.
//! A file needs at least [`MIN_POINTS`] rows (or the caller's minimum).
//! Errors name the file, the line and the column. See `docs/trajectory.md`.

use std::path::{Path, PathBuf};

/// The fewest points a trajectory may have by default.
pub const MIN_POINTS: usize = 10;

/// One recorded sample of the expert drive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrajectoryPoint {
    /// Time of the sample, if the file has one (ns on the file's epoch).
    pub t_ns: Option<u64>,
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    pub speed_m_s: f64,
    pub steering_angle_rad: Option<f64>,
}

/// A validated expert trajectory (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    points: Vec<TrajectoryPoint>,
}

/// Why a trajectory could not be loaded or built.
#[derive(Debug, thiserror::Error)]
pub enum TrajectoryError {
    #[error("trajectory {path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("trajectory {path}: line {line}: malformed CSV: {source}")]
    Csv {
        path: PathBuf,
        line: u64,
        source: csv::Error,
    },
    #[error("trajectory {path}: no column {column:?} (found columns: {found})")]
    MissingColumn {
        path: PathBuf,
        column: &'static str,
        found: String,
    },
    #[error(
        "trajectory {path}: line {line}, column {column:?}: cannot parse {value:?} as a number"
    )]
    Parse {
        path: PathBuf,
        line: u64,
        column: &'static str,
        value: String,
    },
    #[error("trajectory {path}: line {line}, column {column:?}: value {value} is not finite")]
    NotFinite {
        path: PathBuf,
        line: u64,
        column: &'static str,
        value: f64,
    },
    #[error("trajectory {path}: line {line}, column {column:?}: speed {value} m/s is negative")]
    NegativeSpeed {
        path: PathBuf,
        line: u64,
        column: &'static str,
        value: f64,
    },
    #[error(
        "trajectory {path}: line {line}, column {column:?}: time {got_ns} ns does not increase \
         (previous row {prev_ns} ns)"
    )]
    TimeNotIncreasing {
        path: PathBuf,
        line: u64,
        column: &'static str,
        prev_ns: u64,
        got_ns: u64,
    },
    #[error(
        "trajectory {path}: line {line}, column {column:?}: time {value} is negative or too large"
    )]
    TimeOutOfRange {
        path: PathBuf,
        line: u64,
        column: &'static str,
        value: f64,
    },
    #[error("trajectory {path}: {got} points, need at least {min}")]
    TooFewPoints {
        path: PathBuf,
        got: usize,
        min: usize,
    },
    #[error("trajectory {path}: cannot write: {source}")]
    Write { path: PathBuf, source: csv::Error },
}

/// Column indices found in the header.
struct Columns {
    x: (usize, &'static str),
    y: (usize, &'static str),
    yaw: (usize, &'static str),
    speed: (usize, &'static str),
    t: Option<(usize, &'static str)>,
    t_ns: Option<(usize, &'static str)>,
    steering: Option<(usize, &'static str)>,
}

impl Columns {
    fn find(header: &csv::StringRecord, path: &Path) -> Result<Self, TrajectoryError> {
        let find_any = |names: &[&'static str]| -> Option<(usize, &'static str)> {
            names
                .iter()
                .find_map(|n| header.iter().position(|h| h.trim() == *n).map(|i| (i, *n)))
        };
        let require = |names: &[&'static str]| {
            find_any(names).ok_or_else(|| TrajectoryError::MissingColumn {
                path: path.to_path_buf(),
                column: names[0],
                found: header.iter().collect::<Vec<_>>().join(","),
            })
        };
        Ok(Self {
            x: require(&["x", "position_x"])?,
            y: require(&["y", "position_y"])?,
            yaw: require(&["yaw"])?,
            speed: require(&["speed", "vehicle_speed"])?,
            t: find_any(&["t"]),
            t_ns: find_any(&["t_ns"]),
            steering: find_any(&["steering_angle"]),
        })
    }
}

fn field(
    rec: &csv::StringRecord,
    (idx, column): (usize, &'static str),
    path: &Path,
    line: u64,
) -> Result<f64, TrajectoryError> {
    let raw = rec.get(idx).unwrap_or("").trim();
    let value: f64 = raw.parse().map_err(|_| TrajectoryError::Parse {
        path: path.to_path_buf(),
        line,
        column,
        value: raw.to_string(),
    })?;
    if !value.is_finite() {
        return Err(TrajectoryError::NotFinite {
            path: path.to_path_buf(),
            line,
            column,
            value,
        });
    }
    Ok(value)
}

impl Trajectory {
    /// Load and validate a trajectory CSV file with at least `min_points` rows.
    pub fn from_csv_path(path: &Path, min_points: usize) -> Result<Self, TrajectoryError> {
        let file = std::fs::File::open(path).map_err(|source| TrajectoryError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_csv_reader(file, path, min_points)
    }

    /// Load from any reader; `path` names the source in errors.
    pub fn from_csv_reader<R: std::io::Read>(
        reader: R,
        path: &Path,
        min_points: usize,
    ) -> Result<Self, TrajectoryError> {
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .trim(csv::Trim::All)
            .from_reader(reader);
        let header = rdr
            .headers()
            .map_err(|source| TrajectoryError::Csv {
                path: path.to_path_buf(),
                line: 1,
                source,
            })?
            .clone();
        let cols = Columns::find(&header, path)?;
        let mut points = Vec::new();
        let mut prev_t_ns: Option<u64> = None;
        for (i, rec) in rdr.records().enumerate() {
            let fallback_line = i as u64 + 2;
            let rec = rec.map_err(|source| TrajectoryError::Csv {
                path: path.to_path_buf(),
                line: source.position().map_or(fallback_line, |p| p.line()),
                source,
            })?;
            let line = rec.position().map_or(fallback_line, |p| p.line());
            let x_m = field(&rec, cols.x, path, line)?;
            let y_m = field(&rec, cols.y, path, line)?;
            let yaw_rad = field(&rec, cols.yaw, path, line)?;
            let speed_m_s = field(&rec, cols.speed, path, line)?;
            if speed_m_s < 0.0 {
                return Err(TrajectoryError::NegativeSpeed {
                    path: path.to_path_buf(),
                    line,
                    column: cols.speed.1,
                    value: speed_m_s,
                });
            }
            let steering_angle_rad = cols
                .steering
                .map(|c| field(&rec, c, path, line))
                .transpose()?;
            // Integer nanoseconds are taken exactly; anything else via f64.
            let exact_ns = cols
                .t_ns
                .and_then(|(i, _)| rec.get(i).and_then(|r| r.trim().parse::<u64>().ok()));
            let time = match (cols.t_ns, cols.t) {
                (Some(c), _) => Some((c.1, field(&rec, c, path, line)?)),
                (None, Some(c)) => Some((c.1, field(&rec, c, path, line)? * 1e9)),
                (None, None) => None,
            };
            let t_ns = match time {
                None => None,
                Some((column, ns)) => {
                    if exact_ns.is_none() && !(0.0..1.8e19).contains(&ns) {
                        return Err(TrajectoryError::TimeOutOfRange {
                            path: path.to_path_buf(),
                            line,
                            column,
                            value: ns,
                        });
                    }
                    let t_ns = exact_ns.unwrap_or(ns.round() as u64);
                    if let Some(prev_ns) = prev_t_ns {
                        if t_ns <= prev_ns {
                            return Err(TrajectoryError::TimeNotIncreasing {
                                path: path.to_path_buf(),
                                line,
                                column,
                                prev_ns,
                                got_ns: t_ns,
                            });
                        }
                    }
                    prev_t_ns = Some(t_ns);
                    Some(t_ns)
                }
            };
            points.push(TrajectoryPoint {
                t_ns,
                x_m,
                y_m,
                yaw_rad,
                speed_m_s,
                steering_angle_rad,
            });
        }
        if points.len() < min_points.max(1) {
            return Err(TrajectoryError::TooFewPoints {
                path: path.to_path_buf(),
                got: points.len(),
                min: min_points.max(1),
            });
        }
        Ok(Self { points })
    }

    /// Build from points already in memory, with the same validation as a
    /// file (`name` stands in for the path in errors; lines count from 2).
    pub fn from_points(
        points: Vec<TrajectoryPoint>,
        name: &str,
        min_points: usize,
    ) -> Result<Self, TrajectoryError> {
        let path = PathBuf::from(name);
        let mut prev_t_ns: Option<u64> = None;
        for (i, p) in points.iter().enumerate() {
            let line = i as u64 + 2;
            let checks = [
                ("x", p.x_m),
                ("y", p.y_m),
                ("yaw", p.yaw_rad),
                ("speed", p.speed_m_s),
                ("steering_angle", p.steering_angle_rad.unwrap_or(0.0)),
            ];
            for (column, value) in checks {
                if !value.is_finite() {
                    return Err(TrajectoryError::NotFinite {
                        path,
                        line,
                        column,
                        value,
                    });
                }
            }
            if p.speed_m_s < 0.0 {
                return Err(TrajectoryError::NegativeSpeed {
                    path,
                    line,
                    column: "speed",
                    value: p.speed_m_s,
                });
            }
            if let Some(t_ns) = p.t_ns {
                if let Some(prev_ns) = prev_t_ns {
                    if t_ns <= prev_ns {
                        return Err(TrajectoryError::TimeNotIncreasing {
                            path,
                            line,
                            column: "t",
                            prev_ns,
                            got_ns: t_ns,
                        });
                    }
                }
                prev_t_ns = Some(t_ns);
            }
        }
        if points.len() < min_points.max(1) {
            return Err(TrajectoryError::TooFewPoints {
                path,
                got: points.len(),
                min: min_points.max(1),
            });
        }
        Ok(Self { points })
    }

    /// Write in the documented format: `t_ns,x,y,yaw,speed[,steering_angle]`
    /// (`t_ns` only when every point has a time; exact integer nanoseconds).
    pub fn write_csv<W: std::io::Write>(
        &self,
        writer: W,
        path: &Path,
    ) -> Result<(), TrajectoryError> {
        let werr = |source: csv::Error| TrajectoryError::Write {
            path: path.to_path_buf(),
            source,
        };
        let with_steering = self.points.iter().all(|p| p.steering_angle_rad.is_some());
        let with_time = self.points.iter().all(|p| p.t_ns.is_some());
        let mut w = csv::Writer::from_writer(writer);
        let mut header = if with_time { vec!["t_ns"] } else { vec![] };
        header.extend(["x", "y", "yaw", "speed"]);
        if with_steering {
            header.push("steering_angle");
        }
        w.write_record(&header).map_err(werr)?;
        for p in &self.points {
            let mut row = if with_time {
                vec![p.t_ns.map_or(String::new(), |t| t.to_string())]
            } else {
                vec![]
            };
            row.extend([
                format!("{:.4}", p.x_m),
                format!("{:.4}", p.y_m),
                format!("{:.6}", p.yaw_rad),
                format!("{:.4}", p.speed_m_s),
            ]);
            if with_steering {
                row.push(
                    p.steering_angle_rad
                        .map_or(String::new(), |s| format!("{s:.6}")),
                );
            }
            w.write_record(&row).map_err(werr)?;
        }
        w.flush().map_err(|e| werr(e.into()))?;
        Ok(())
    }

    /// The points, in file order.
    pub fn points(&self) -> &[TrajectoryPoint] {
        &self.points
    }

    /// Number of points (never zero).
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Always false: a validated trajectory has at least one point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str, min: usize) -> Result<Trajectory, TrajectoryError> {
        Trajectory::from_csv_reader(text.as_bytes(), Path::new("test.csv"), min)
    }

    #[test]
    fn loads_own_and_reference_column_names() {
        let own = load("x,y,yaw,speed,t\n0,0,0,1,0.0\n1,0,0,2,0.5\n", 2).unwrap();
        assert_eq!(own.len(), 2);
        assert_eq!(own.points()[1].t_ns, Some(500_000_000));
        assert_eq!(own.points()[1].speed_m_s, 2.0);
        let reference = load(
            "index,position_x,position_y,position_z,yaw,vehicle_speed,steering_angle\n\
             0, 10.5, -3.0, 0, 1.57, 4.2, -0.1\n1, 11.0, -3.0, 0, 1.57, 4.3, -0.2\n",
            2,
        )
        .unwrap();
        let p = reference.points()[0];
        assert_eq!(
            (p.x_m, p.y_m, p.yaw_rad, p.speed_m_s),
            (10.5, -3.0, 1.57, 4.2)
        );
        assert_eq!(p.steering_angle_rad, Some(-0.1));
        assert_eq!(p.t_ns, None);
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let e = load("x,y,yaw,speed\n0,0,0,1\n0,0,nan,1\n", 1)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("test.csv") && e.contains("line 3") && e.contains("\"yaw\""),
            "{e}"
        );
        let e = load("x,y,yaw,speed\n0,0,0,abc\n", 1)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 2") && e.contains("\"speed\"") && e.contains("abc"),
            "{e}"
        );
        let e = load("x,y,yaw,vehicle_speed\n0,0,0,-1\n", 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("negative") && e.contains("vehicle_speed"), "{e}");
        let e = load("x,y,yaw\n0,0,0\n", 1).unwrap_err().to_string();
        assert!(
            e.contains("no column \"speed\"") && e.contains("x,y,yaw"),
            "{e}"
        );
        let e = load("x,y,yaw,speed,t\n0,0,0,1,1.0\n0,0,0,1,1.0\n", 1)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 3") && e.contains("does not increase"),
            "{e}"
        );
        let e = load("x,y,yaw,speed\n0,0,0,1\n", 3).unwrap_err().to_string();
        assert!(e.contains("1 points, need at least 3"), "{e}");
        let e = load("x,y,yaw,speed\n0,0,0\n", 1).unwrap_err().to_string();
        assert!(e.contains("malformed CSV") && e.contains("line 2"), "{e}");
    }

    #[test]
    fn write_then_read_round_trips() {
        let pts: Vec<_> = (0..12)
            .map(|i| TrajectoryPoint {
                t_ns: Some(1_700_000_000_000_000_000 + i * 50_000_000),
                x_m: i as f64 * 0.5,
                y_m: -2.0,
                yaw_rad: 0.25,
                speed_m_s: 3.0 + i as f64 * 0.1,
                steering_angle_rad: Some(0.01 * i as f64),
            })
            .collect();
        let traj = Trajectory::from_points(pts, "mem", MIN_POINTS).unwrap();
        let mut buf = Vec::new();
        traj.write_csv(&mut buf, Path::new("mem")).unwrap();
        let back = load(std::str::from_utf8(&buf).unwrap(), MIN_POINTS).unwrap();
        assert_eq!(back.len(), 12);
        for (a, b) in traj.points().iter().zip(back.points()) {
            assert!((a.x_m - b.x_m).abs() < 1e-6 && (a.speed_m_s - b.speed_m_s).abs() < 1e-6);
            assert_eq!(a.t_ns, b.t_ns);
            let (sa, sb) = (a.steering_angle_rad.unwrap(), b.steering_angle_rad.unwrap());
            assert!((sa - sb).abs() < 1e-6);
        }
    }
}
