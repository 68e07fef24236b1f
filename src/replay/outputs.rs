//! A [`ReplayOutput`] into the output folder: `frames.csv`, `metrics.json`,
//! `timing.json` (through [`super::report`]), `can_tx.log` (every CAN frame
//! the node would have sent, candump format at simulated time),
//! `outputs.mcap` (steering commands and CAN frames for Foxglove, through
//! [`super::mcap_out`]) and the PNG plots (through [`super::plots`]).

use super::engine::{CapturedDistribution, ReplayOutput, TxFrame};
use super::mcap_out::{McapOut, McapOutError, SteeringCommand};
use super::plots::{self, GridValue, PlotError};
use super::report::{self, FrameRecord, Metrics, ReportError, Timing};
use crate::can::candump::format_line;
use crate::model::{Grid, GridKind};
use crate::msgs::{Header, Time};
use crate::node::NodeOutput;
use crate::time::RosTime;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The candump interface name of simulated transmissions.
pub const CAN_TX_IFACE: &str = "replay";

/// Failure to write an output.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error(transparent)]
    Report(#[from] ReportError),
    #[error(transparent)]
    Plot(#[from] PlotError),
    #[error(transparent)]
    Mcap(#[from] McapOutError),
    #[error("writing {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// The report's per-frame records (commanded angle = the gated setpoint).
pub fn frame_records(out: &ReplayOutput) -> Vec<FrameRecord> {
    out.frames
        .iter()
        .map(|f| FrameRecord {
            stamp_ns: f.stamp_ns,
            used: f.status.drop_reason().is_none(),
            drop_reason: f.status.drop_reason(),
            model_angle_rad: f.model_angle_rad,
            commanded_angle_rad: f.setpoint_rad,
            ground_truth_rad: f.ground_truth_rad,
            speed_m_s: f.speed_m_s,
            engaged: f.recorded_engaged,
            compute_ns: f.compute_ns,
        })
        .collect()
}

/// Writes the sent frames as a candump log (`(s.us) replay 12C#...`).
pub fn write_can_log(path: &Path, frames: &[TxFrame]) -> Result<(), OutputError> {
    let io = |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::create(path).map_err(io)?;
    let mut w = std::io::BufWriter::new(file);
    // The node's codec only makes valid 11-bit ids; anything else is skipped.
    for line in frames
        .iter()
        .filter_map(|f| format_line(f.t_ns, CAN_TX_IFACE, &f.frame))
    {
        writeln!(w, "{line}").map_err(io)?;
    }
    w.flush().map_err(io)
}

/// Writes the node's outputs (steering commands, CAN frames sent) as an
/// MCAP at simulated time, in time order (commands before the frames of
/// the same instant).
pub fn write_outputs_mcap(path: &Path, out: &ReplayOutput) -> Result<(), OutputError> {
    let mut m = McapOut::create(path)?;
    let mut seq = 0u64;
    let cmds = out.outputs.iter().filter_map(|o| match &o.output {
        NodeOutput::SteeringCommand(c) => Some((o.t_ns, c)),
        _ => None,
    });
    let mut cmds = cmds.peekable();
    for tx in &out.can_tx {
        while let Some((t, c)) = cmds.next_if(|(t, _)| *t <= tx.t_ns) {
            m.write_command(t, &command_msg(t, c, seq))?;
            seq += 1;
        }
        m.write_can_tx(tx.t_ns, &tx.frame)?;
    }
    for (t, c) in cmds {
        m.write_command(t, &command_msg(t, c, seq))?;
        seq += 1;
    }
    m.finish()?;
    Ok(())
}

fn command_msg(t_ns: u64, c: &crate::node::SteeringCommandOut, sequence: u64) -> SteeringCommand {
    SteeringCommand {
        header: Header {
            stamp: Time::from_ros(c.stamp_ns),
            frame_id: c.frame_id.as_str().into(),
        },
        commanded_angle_rad: c.setpoint_rad,
        model_angle_rad: c.model_angle_rad,
        engaged: c.engaged,
        limited: c.limited,
        // replay's clock is the recording's log time, itself ROS time
        frame_age_s: c.stamp_ns.age_at(RosTime::from_ns(t_ns)) as f64 * 1e-9,
        sequence,
    }
}

/// The per-frame values over the candidate grid, for the heat map.
#[derive(Clone, Debug, PartialEq)]
pub struct GridSeries {
    /// (frame stamp, one value per grid point).
    pub series: Vec<(u64, Vec<f32>)>,
    pub grid: Grid,
    pub kind: GridValue,
}

/// Probabilities / energies as the model gave them; an MDN's mixture
/// density evaluated on `grid`. `None` for models without a distribution.
pub fn grid_series(out: &ReplayOutput, grid: Grid) -> Option<GridSeries> {
    let first = out.distributions.first()?;
    let (grid, kind) = match &first.distribution {
        CapturedDistribution::Grid { grid, kind, .. } => (
            *grid,
            match kind {
                GridKind::Probabilities => GridValue::Probability,
                GridKind::Energies => GridValue::Energy,
            },
        ),
        CapturedDistribution::Mixture { .. } => (grid, GridValue::Probability),
    };
    let series = out
        .distributions
        .iter()
        .map(|d| {
            let values = match &d.distribution {
                CapturedDistribution::Grid { values, .. } => values.clone(),
                CapturedDistribution::Mixture {
                    weights,
                    means_rad,
                    sigmas_rad,
                } => (0..grid.n)
                    .map(|i| mixture_density(weights, means_rad, sigmas_rad, grid.value(i)))
                    .collect(),
            };
            (d.stamp_ns, values)
        })
        .collect();
    Some(GridSeries { series, grid, kind })
}

/// Density of a Gaussian mixture at `x` (weights as the model gave them).
fn mixture_density(weights: &[f32], means: &[f32], sigmas: &[f32], x: f32) -> f32 {
    let mut p = 0.0f64;
    for ((&w, &m), &s) in weights.iter().zip(means).zip(sigmas) {
        let s = f64::from(s).max(1e-6);
        let z = (f64::from(x) - f64::from(m)) / s;
        p += f64::from(w) * (-0.5 * z * z).exp() / (s * (2.0 * std::f64::consts::PI).sqrt());
    }
    p as f32
}

/// What was written.
#[derive(Clone, Debug)]
pub struct Written {
    pub metrics: Metrics,
    pub timing: Timing,
    pub files: Vec<PathBuf>,
}

/// Writes every output into `dir`. `wall_ns`: wall time of the replay
/// (timing.json only). `grid`: the model's candidate grid (for MDN heat maps).
pub fn write_outputs(
    dir: &Path,
    out: &ReplayOutput,
    wall_ns: Option<u64>,
    plots_wanted: bool,
    grid: Grid,
    title: &str,
) -> Result<Written, OutputError> {
    let records = frame_records(out);
    let (metrics, timing) = report::write_reports(dir, &records, wall_ns, Some(out.span_ns()))?;
    let mut files: Vec<PathBuf> = ["frames.csv", "metrics.json", "timing.json"]
        .iter()
        .map(|f| dir.join(f))
        .collect();
    let can = dir.join("can_tx.log");
    write_can_log(&can, &out.can_tx)?;
    files.push(can);
    let mcap = dir.join("outputs.mcap");
    write_outputs_mcap(&mcap, out)?;
    files.push(mcap);
    if plots_wanted {
        let p = dir.join("angles.png");
        plots::angles_png(&p, &records, title)?;
        files.push(p);
        if let Some(GridSeries { series, grid, kind }) = grid_series(out, grid) {
            let p = dir.join("grid_heatmap.png");
            plots::grid_heatmap_png(
                &p,
                &series,
                (grid.min, grid.max),
                kind,
                (-1.5, 1.5),
                &out.ground_truth,
                title,
            )?;
            files.push(p);
        }
        let compute: Vec<u64> = records.iter().filter_map(|r| r.compute_ns).collect();
        if !compute.is_empty() {
            let p = dir.join("latency.png");
            plots::latency_histogram_png(&p, &compute, title)?;
            files.push(p);
        }
    }
    Ok(Written {
        metrics,
        timing,
        files,
    })
}
