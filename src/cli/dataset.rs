//! `e2e-steer dataset export BAG... --out DIR`: rosbag2 recordings -> the
//! training dataset of `docs/dataset-format.md`, through the node's own
//! pre-processing (`e2e_steer::dataset`).

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use e2e_steer::config::Params;
use e2e_steer::dataset::{export, ExportOptions, DEFAULT_SHARD_ROWS};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Subcommand, Debug)]
pub enum DatasetCommand {
    /// Write a training dataset from rosbag2 recordings.
    Export(ExportArgs),
}

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// Recordings: rosbag2 folders (metadata.yaml) or single .mcap / .db3 files.
    #[arg(required = true)]
    bags: Vec<PathBuf>,
    /// Output folder (must not exist).
    #[arg(long)]
    out: PathBuf,
    /// The node's parameters file: its `preprocess:` section (crop, resize,
    /// JPEG decoder) and `io.camera_topic`. Default: the node's defaults.
    #[arg(long)]
    params: Option<PathBuf>,
    /// The camera topic, for recordings that do not name their cameras.
    #[arg(long)]
    camera_topic: Option<String>,
    /// The PACMod CAN topic (`can_msgs/Frame`): STEERING_RPT labels, VEHICLE_SPEED_RPT speed.
    #[arg(long, default_value = e2e_steer::replay::engine::DEFAULT_CAN_TOPIC)]
    can_topic: String,
    /// A `std_msgs/Float64` steering-wheel angle topic (rad) as the label
    /// instead of STEERING_RPT.MANUAL_INPUT.
    #[arg(long)]
    steering_topic: Option<String>,
    /// Put every recording in this split (train, val or test).
    #[arg(long)]
    split: Option<String>,
    /// The dataset's name in meta.json.
    #[arg(long, default_value = "e2e-steer-dataset")]
    name: String,
    /// Rows per images-NNNNN.npy shard.
    #[arg(long, default_value_t = DEFAULT_SHARD_ROWS)]
    shard_rows: usize,
    /// Pre-processing threads (default: the CPUs).
    #[arg(long)]
    threads: Option<usize>,
}

pub fn run(cmd: DatasetCommand) -> Result<()> {
    match cmd {
        DatasetCommand::Export(a) => export_cmd(a),
    }
}

fn export_cmd(a: ExportArgs) -> Result<()> {
    let params = match &a.params {
        Some(p) => Params::from_file(p).with_context(|| format!("reading {}", p.display()))?,
        None => Params::default(),
    };
    let mut opts = ExportOptions::new(&params);
    if let Some(t) = a.camera_topic {
        opts.camera_topic = t;
    }
    opts.can_topic = a.can_topic;
    opts.steering_topic = a.steering_topic;
    if let Some(s) = &a.split {
        anyhow::ensure!(
            ["train", "val", "test"].contains(&s.as_str()),
            "--split must be train, val or test, got {s:?}"
        );
    }
    opts.split = a.split;
    opts.name = a.name;
    opts.shard_rows = a.shard_rows;
    opts.threads = a.threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    let bar = ProgressBar::new_spinner();
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    let started = Instant::now();
    let report = export(&a.bags, &a.out, &opts, |name, frames| {
        bar.set_message(format!("{name}: {frames} frames"));
        bar.tick();
    })
    .with_context(|| format!("exporting to {}", a.out.display()))?;
    bar.finish_and_clear();
    let secs = started.elapsed().as_secs_f64();
    println!(
        "{:<28} {:>8} {:>8} {:>6} {:>8} {:>7} {:>7} {:>7}",
        "recording", "frames", "samples", "seqs", "no label", "no spd", "decode", "other"
    );
    for r in &report.recordings {
        let d = &r.dropped;
        println!(
            "{:<28} {:>8} {:>8} {:>6} {:>8} {:>7} {:>7} {:>7}",
            r.name,
            r.frames,
            r.samples,
            r.sequences,
            d.no_label,
            d.no_speed,
            d.decode_error,
            d.bad_message + d.unsupported
        );
    }
    let frames: u64 = report.recordings.iter().map(|r| r.frames).sum();
    println!(
        "{} samples in {} shard(s) -> {}; {:.1} s for {:.1} s of recording ({:.1}x real time, {:.0} frames/s, {} threads)",
        report.samples,
        report.shards,
        a.out.display(),
        secs,
        report.recorded_s,
        report.recorded_s / secs.max(1e-9),
        frames as f64 / secs.max(1e-9),
        opts.threads
    );
    let summary = serde_json::to_string_pretty(&report)?;
    std::fs::write(a.out.join("export.json"), summary + "\n")
        .with_context(|| format!("writing {}", a.out.join("export.json").display()))?;
    Ok(())
}
