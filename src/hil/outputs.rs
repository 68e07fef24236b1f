//! A HIL run into its output folder: `metrics.json` (deterministic for a
//! `--fast` run with a fixed latency model), `events.json`, `frames.csv`,
//! `can_tx.log` (every frame the node sent, candump format), `outputs.mcap`
//! (poses, commands, camera frames at a reduced rate; Foxglove opens it),
//! the PNG plots, `timing.json` (wall time and throughput: not
//! deterministic), and the summary table on stdout.

use super::frames::{write_frames_csv, HilFrame};
use super::setup::Prepared;
use crate::can::candump::format_line;
use crate::can::CanFrame;
use crate::sim::score::{score, Metrics, Scores};
use crate::sim::RunRecord;
use anyhow::{Context, Result};
use serde::Serialize;
use std::io::Write;
use std::path::Path;

/// The candump interface name of the log.
pub const CAN_TX_IFACE: &str = "hil";

/// How the run ran (part of metrics.json).
#[derive(Clone, Debug, Serialize)]
pub struct RunInfo {
    pub mode: &'static str,
    pub scenario: String,
    pub model: String,
    pub latency_model: String,
    pub protocol: &'static str,
    pub track: TrackInfo,
    pub camera: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct TrackInfo {
    pub name: String,
    pub style: &'static str,
    pub driven_length_m: f64,
    pub side_roads: usize,
    pub legs: Vec<String>,
}

impl RunInfo {
    pub fn new(prep: &Prepared, mode: &'static str, latency_model: String) -> Self {
        let s = &prep.scenario;
        let model = match &s.model.oracle {
            Some(o) => format!(
                "oracle (pure pursuit, gain {}, noise {} rad)",
                o.gain, o.noise_rad
            ),
            None => prep
                .params
                .model
                .path
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
        };
        let name = if s.name.is_empty() {
            prep.scenario_path
                .file_stem()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
        } else {
            s.name.clone()
        };
        Self {
            mode,
            scenario: name,
            model,
            latency_model,
            protocol: match s.protocol {
                crate::sim::Protocol::Driver => "driver",
                crate::sim::Protocol::Vista => "vista",
            },
            track: TrackInfo {
                name: prep.road.name.clone(),
                style: match prep.road.style {
                    crate::sim::RoadStyle::Gravel => "gravel",
                    crate::sim::RoadStyle::Asphalt => "asphalt",
                },
                driven_length_m: prep.road.driven_length_m(),
                side_roads: prep.road.side_roads().len(),
                legs: prep
                    .legs
                    .iter()
                    .map(|(t, lap)| format!("{} lap {lap}", t.direction.as_str()))
                    .collect(),
            },
            camera: format!(
                "{}x{} @ {} Hz, JPEG q{} 4:2:0, render {:?}",
                s.camera.width_px,
                s.camera.height_px,
                s.camera.rate_hz,
                s.camera.jpeg_quality,
                s.camera.render
            ),
        }
    }
}

/// metrics.json.
#[derive(Serialize)]
struct MetricsFile<'a> {
    run: &'a RunInfo,
    total: &'a Metrics,
    by_direction: &'a std::collections::BTreeMap<&'static str, Metrics>,
    drops: &'a crate::sim::record::DropCounts,
    frames: usize,
    commands: usize,
}

/// Everything a run hands to the writers.
pub struct RunOutput<'a> {
    pub info: RunInfo,
    pub record: &'a RunRecord,
    pub frames: &'a [HilFrame],
    pub can_tx: &'a [(u64, CanFrame)],
    pub camera: &'a [(u64, u64, Vec<u8>)],
    /// Harness clock -> ROS time (ns) for stamps in logs and the MCAP.
    pub ros_offset_ns: u64,
    /// Non-deterministic figures (timing.json).
    pub timing: serde_json::Value,
}

/// Scores and writes everything into `out`; returns the scores.
pub fn write_all(prep: &Prepared, o: &RunOutput<'_>, out: &Path) -> Result<Scores> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let scores = score(o.record, &prep.scenario.scoring);
    let file = MetricsFile {
        run: &o.info,
        total: &scores.total,
        by_direction: &scores.by_direction,
        drops: &o.record.drops,
        frames: o.frames.len(),
        commands: o.record.commands.len(),
    };
    write(out, "metrics.json", |w| {
        serde_json::to_writer_pretty(&mut *w, &file)?;
        writeln!(w)?;
        Ok(())
    })?;
    write(out, "events.json", |w| {
        serde_json::to_writer_pretty(&mut *w, &o.record.events)?;
        writeln!(w)?;
        Ok(())
    })?;
    write(out, "timing.json", |w| {
        serde_json::to_writer_pretty(&mut *w, &o.timing)?;
        writeln!(w)?;
        Ok(())
    })?;
    let t0 = o.record.start_ns;
    write(out, "frames.csv", |w| {
        write_frames_csv(o.frames, o.record, t0, w)?;
        Ok(())
    })?;
    write(out, "can_tx.log", |w| {
        for (t, f) in o.can_tx {
            if let Some(line) = format_line(t + o.ros_offset_ns, CAN_TX_IFACE, f) {
                writeln!(w, "{line}")?;
            }
        }
        Ok(())
    })?;
    super::mcap::write_mcap(
        &out.join("outputs.mcap"),
        o,
        prep.scenario.outputs.mcap_pose_hz,
    )
    .with_context(|| format!("writing {}", out.join("outputs.mcap").display()))?;
    if prep.scenario.outputs.plots {
        super::plots::write_plots(out, prep, o.record, &o.info.model)
            .context("writing the plots")?;
    }
    Ok(scores)
}

fn write(
    dir: &Path,
    name: &str,
    f: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<()>,
) -> Result<()> {
    let path = dir.join(name);
    let file = std::fs::File::create(&path)
        .with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    f(&mut w).with_context(|| format!("writing {}", path.display()))?;
    w.flush()
        .with_context(|| format!("writing {}", path.display()))
}

fn num(v: Option<f64>, d: usize) -> String {
    v.map_or_else(|| "-".to_string(), |x| format!("{x:.d$}"))
}

/// The rows of the summary table: (label, value per column).
pub fn summary_rows(m: &Metrics) -> Vec<(&'static str, String)> {
    vec![
        ("distance km", format!("{:.3}", m.distance_m / 1000.0)),
        (
            "autonomous km",
            format!("{:.3}", m.autonomous_distance_m / 1000.0),
        ),
        (
            "autonomous %",
            num(m.autonomous_share.map(|v| v * 100.0), 1),
        ),
        ("interventions", m.interventions.to_string()),
        ("km / intervention", num(m.km_per_intervention, 3)),
        ("disengagements", m.disengagements.to_string()),
        ("crashes (VISTA)", m.crashes.to_string()),
        ("W_cmd deg/s", num(m.w_cmd_deg_s, 2)),
        ("W_eff deg/s", num(m.w_eff_deg_s, 2)),
        ("W_expert deg/s", num(m.w_expert_deg_s, 2)),
        ("lateral MAE m", num(m.lateral.mae_m, 3)),
        ("lateral RMSE m", num(m.lateral.rmse_m, 3)),
        ("lateral max m", num(m.lateral.max_m, 3)),
        (
            "over 1 m %",
            num(m.lateral.over_share.map(|v| v * 100.0), 2),
        ),
        ("cmd vs expert MAE deg", num(m.cmd_vs_expert_mae_deg, 2)),
        ("swerve rate %", num(m.swerve_rate.map(|v| v * 100.0), 1)),
        ("latency p50 ms", num(m.latency_ms.p50, 1)),
        ("latency p99 ms", num(m.latency_ms.p99, 1)),
    ]
}

/// Prints the summary table: one column per direction and the total.
pub fn print_summary(info: &RunInfo, scores: &Scores) {
    let mut cols: Vec<(&str, &Metrics)> =
        scores.by_direction.iter().map(|(k, m)| (*k, m)).collect();
    cols.push(("total", &scores.total));
    println!(
        "\nHIL {} ({}): {} on {} ({}), protocol {}",
        info.scenario, info.mode, info.model, info.track.name, info.track.style, info.protocol
    );
    print!("{:<24}", "");
    for (name, _) in &cols {
        print!("{name:>12}");
    }
    println!();
    let rows: Vec<Vec<(&str, String)>> = cols.iter().map(|(_, m)| summary_rows(m)).collect();
    for (i, (label, _)) in rows[0].iter().enumerate() {
        print!("{label:<24}");
        for r in &rows {
            print!("{:>12}", r[i].1);
        }
        println!();
    }
}
