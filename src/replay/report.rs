//! Replay outputs that a person reads: `frames.csv` (one row per camera
//! frame), `metrics.json` (errors against ground truth, whiteness, frames
//! used and dropped, recorded interventions) and `timing.json` (compute
//! latency). `frames.csv` and `metrics.json` depend only on the recording
//! and the model, never on the machine: floats are written with a fixed
//! number of decimals and keys in a fixed order, so two replays give
//! byte-identical files (the regression references). Compute times vary
//! from run to run and live in `timing.json` alone.

use crate::metrics::{whiteness_deg_s, ErrorStats, LatencyHistogram};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};

/// What happened to one camera frame in the replay.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameRecord {
    /// Header stamp of the camera image, ns.
    pub stamp_ns: u64,
    /// Whether the frame went through inference.
    pub used: bool,
    /// Why it was not used: "stale", "not_newest", "decode_error", "inference_error", ...
    pub drop_reason: Option<&'static str>,
    /// The model's decoded steering-wheel angle, rad (positive = left).
    pub model_angle_rad: Option<f64>,
    /// The angle the node latched for PACMod after smoothing and the gate, rad.
    pub commanded_angle_rad: Option<f64>,
    /// The recorded human steering-wheel angle aligned to the frame, rad.
    pub ground_truth_rad: Option<f64>,
    pub speed_m_s: Option<f64>,
    /// Recorded engagement (PACMod enabled) at the frame, if the recording has it.
    pub engaged: Option<bool>,
    /// Compute time of this frame (decode + pre-process + inference), ns;
    /// reported in timing.json only.
    pub compute_ns: Option<u64>,
}

/// Failure to write a replay output.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("writing {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("writing CSV {path}: {source}")]
    Csv { path: PathBuf, source: csv::Error },
}

/// Decimals of every float in frames.csv and metrics.json.
pub const DECIMALS: usize = 6;

fn fmt_f(v: f64) -> String {
    if v.is_finite() {
        let s = format!("{v:.DECIMALS$}");
        // no "-0.000000"
        if s.trim_start_matches('-')
            .trim_matches(|c| c == '0' || c == '.')
            .is_empty()
        {
            return format!("{:.DECIMALS$}", 0.0);
        }
        s
    } else {
        "nan".into()
    }
}

fn opt_f(v: Option<f64>) -> String {
    v.map(fmt_f).unwrap_or_default()
}

/// Column names of frames.csv.
pub const FRAMES_CSV_HEADER: [&str; 8] = [
    "stamp_ns",
    "used",
    "drop_reason",
    "model_angle_rad",
    "commanded_angle_rad",
    "ground_truth_rad",
    "speed_m_s",
    "engaged",
];

/// Writes frames.csv (no compute times: they vary between runs).
pub fn write_frames_csv<W: Write>(records: &[FrameRecord], out: W) -> Result<(), csv::Error> {
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(out);
    w.write_record(FRAMES_CSV_HEADER)?;
    for r in records {
        w.write_record([
            r.stamp_ns.to_string(),
            u8::from(r.used).to_string(),
            r.drop_reason.unwrap_or("").to_string(),
            opt_f(r.model_angle_rad),
            opt_f(r.commanded_angle_rad),
            opt_f(r.ground_truth_rad),
            opt_f(r.speed_m_s),
            r.engaged
                .map(|e| u8::from(e).to_string())
                .unwrap_or_default(),
        ])?;
    }
    w.flush()?;
    Ok(())
}

/// Error of one series against ground truth.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ErrorSummary {
    pub n: u64,
    pub mae_rad: Option<f64>,
    pub rmse_rad: Option<f64>,
    pub max_abs_rad: Option<f64>,
}

impl From<ErrorStats> for ErrorSummary {
    fn from(s: ErrorStats) -> Self {
        Self {
            n: s.count(),
            mae_rad: s.mae(),
            rmse_rad: s.rmse(),
            max_abs_rad: s.max_abs(),
        }
    }
}

/// The deterministic metrics of a replay.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Metrics {
    pub frames_total: u64,
    pub frames_used: u64,
    /// Dropped frames per reason (sorted by reason).
    pub frames_dropped: BTreeMap<String, u64>,
    /// Model angle against ground truth (the off-policy error of the paper).
    pub model_error: ErrorSummary,
    /// Commanded angle against ground truth.
    pub commanded_error: ErrorSummary,
    /// W_cmd: whiteness of the commanded angles at their frame stamps, deg/s.
    pub whiteness_cmd_deg_s: Option<f64>,
    /// Whiteness of the model's raw output, deg/s.
    pub whiteness_model_deg_s: Option<f64>,
    /// Whiteness of the recorded ground truth at the frame stamps, deg/s.
    pub whiteness_truth_deg_s: Option<f64>,
    /// Recorded autonomous -> manual transitions; `None` without engagement data.
    pub recorded_interventions: Option<u64>,
    pub duration_s: f64,
}

impl Metrics {
    /// Computes the metrics from the per-frame records (in stamp order).
    pub fn from_records(records: &[FrameRecord]) -> Self {
        let mut m = Metrics {
            frames_total: records.len() as u64,
            ..Default::default()
        };
        let (mut em, mut ec) = (ErrorStats::default(), ErrorStats::default());
        let mut prev_engaged: Option<bool> = None;
        let mut interventions: Option<u64> = None;
        for r in records {
            if r.used {
                m.frames_used += 1;
            } else {
                *m.frames_dropped
                    .entry(r.drop_reason.unwrap_or("unknown").to_string())
                    .or_insert(0) += 1;
            }
            if let Some(gt) = r.ground_truth_rad {
                if let Some(p) = r.model_angle_rad {
                    em.push(p, gt);
                }
                if let Some(c) = r.commanded_angle_rad {
                    ec.push(c, gt);
                }
            }
            if let Some(e) = r.engaged {
                let n = interventions.get_or_insert(0);
                if prev_engaged == Some(true) && !e {
                    *n += 1;
                }
                prev_engaged = Some(e);
            }
        }
        m.model_error = em.into();
        m.commanded_error = ec.into();
        m.recorded_interventions = interventions;
        let series = |f: fn(&FrameRecord) -> Option<f64>| {
            whiteness_deg_s(
                records
                    .iter()
                    .filter_map(move |r| f(r).map(|a| (r.stamp_ns, a))),
            )
        };
        m.whiteness_cmd_deg_s = series(|r| r.commanded_angle_rad);
        m.whiteness_model_deg_s = series(|r| r.model_angle_rad);
        m.whiteness_truth_deg_s = series(|r| r.ground_truth_rad);
        if let (Some(a), Some(b)) = (records.first(), records.last()) {
            m.duration_s = b.stamp_ns.saturating_sub(a.stamp_ns) as f64 * 1e-9;
        }
        m
    }

    /// metrics.json: fixed key order, fixed decimals, `null` for missing values.
    pub fn to_json(&self) -> String {
        let num = |v: Option<f64>| {
            v.filter(|x| x.is_finite())
                .map(fmt_f)
                .unwrap_or_else(|| "null".into())
        };
        let deg = |v: Option<f64>| num(v.map(f64::to_degrees));
        let err = |e: &ErrorSummary| {
            format!(
                "{{\"n\": {}, \"mae_rad\": {}, \"rmse_rad\": {}, \"max_abs_rad\": {}, \"mae_deg\": {}, \"rmse_deg\": {}}}",
                e.n,
                num(e.mae_rad),
                num(e.rmse_rad),
                num(e.max_abs_rad),
                deg(e.mae_rad),
                deg(e.rmse_rad)
            )
        };
        let mut dropped = String::from("{");
        for (i, (k, v)) in self.frames_dropped.iter().enumerate() {
            let sep = if i == 0 { "" } else { ", " };
            let _ = write!(dropped, "{sep}{}: {v}", json_str(k));
        }
        dropped.push('}');
        let n_dropped: u64 = self.frames_dropped.values().sum();
        let interventions = self
            .recorded_interventions
            .map(|n| n.to_string())
            .unwrap_or_else(|| "null".into());
        format!(
            "{{\n  \"duration_s\": {},\n  \"frames_total\": {},\n  \"frames_used\": {},\n  \"frames_dropped\": {},\n  \"frames_dropped_by_reason\": {},\n  \"model_vs_truth\": {},\n  \"commanded_vs_truth\": {},\n  \"whiteness_cmd_deg_s\": {},\n  \"whiteness_model_deg_s\": {},\n  \"whiteness_truth_deg_s\": {},\n  \"recorded_interventions\": {}\n}}\n",
            fmt_f(self.duration_s),
            self.frames_total,
            self.frames_used,
            n_dropped,
            dropped,
            err(&self.model_error),
            err(&self.commanded_error),
            num(self.whiteness_cmd_deg_s),
            num(self.whiteness_model_deg_s),
            num(self.whiteness_truth_deg_s),
            interventions
        )
    }
}

fn json_str(s: &str) -> String {
    serde_json::Value::String(s.to_string()).to_string()
}

/// Compute latency of a replay (varies between runs: timing.json only).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timing {
    pub frames_timed: u64,
    pub p50_ns: Option<u64>,
    pub p99_ns: Option<u64>,
    pub max_ns: Option<u64>,
    /// Wall time of the whole replay and the recording time it covered, ns.
    pub wall_ns: Option<u64>,
    pub recording_ns: Option<u64>,
}

impl Timing {
    pub fn from_records(
        records: &[FrameRecord],
        wall_ns: Option<u64>,
        recording_ns: Option<u64>,
    ) -> Self {
        let mut h = LatencyHistogram::new();
        for ns in records.iter().filter_map(|r| r.compute_ns) {
            h.record_ns(ns);
        }
        Self {
            frames_timed: h.count() + h.overflow(),
            p50_ns: h.quantile_ns(0.5),
            p99_ns: h.quantile_ns(0.99),
            max_ns: h.max_ns(),
            wall_ns,
            recording_ns,
        }
    }

    /// Recording time / wall time (how much faster than real time).
    pub fn speedup(&self) -> Option<f64> {
        match (self.wall_ns, self.recording_ns) {
            (Some(w), Some(r)) if w > 0 => Some(r as f64 / w as f64),
            _ => None,
        }
    }

    pub fn to_json(&self) -> String {
        let ms = |v: Option<u64>| {
            v.map(|ns| format!("{:.3}", ns as f64 * 1e-6))
                .unwrap_or_else(|| "null".into())
        };
        let speed = self
            .speedup()
            .map(|s| format!("{s:.2}"))
            .unwrap_or_else(|| "null".into());
        format!(
            "{{\n  \"frames_timed\": {},\n  \"compute_p50_ms\": {},\n  \"compute_p99_ms\": {},\n  \"compute_max_ms\": {},\n  \"wall_ms\": {},\n  \"recording_ms\": {},\n  \"speedup_x_real_time\": {}\n}}\n",
            self.frames_timed,
            ms(self.p50_ns),
            ms(self.p99_ns),
            ms(self.max_ns),
            ms(self.wall_ns),
            ms(self.recording_ns),
            speed
        )
    }
}

/// Writes frames.csv, metrics.json and timing.json into `dir` (created).
/// Returns the metrics and timing.
pub fn write_reports(
    dir: &Path,
    records: &[FrameRecord],
    wall_ns: Option<u64>,
    recording_ns: Option<u64>,
) -> Result<(Metrics, Timing), ReportError> {
    let io = |path: PathBuf| move |source| ReportError::Io { path, source };
    std::fs::create_dir_all(dir).map_err(io(dir.to_path_buf()))?;
    let path = dir.join("frames.csv");
    let file = std::fs::File::create(&path).map_err(io(path.clone()))?;
    write_frames_csv(records, std::io::BufWriter::new(file)).map_err(|source| {
        ReportError::Csv {
            path: path.clone(),
            source,
        }
    })?;
    let metrics = Metrics::from_records(records);
    let path = dir.join("metrics.json");
    std::fs::write(&path, metrics.to_json()).map_err(io(path.clone()))?;
    let timing = Timing::from_records(records, wall_ns, recording_ns);
    let path = dir.join("timing.json");
    std::fs::write(&path, timing.to_json()).map_err(io(path.clone()))?;
    Ok((metrics, timing))
}

#[cfg(test)]
pub(crate) mod tests;
