//! `e2e-steer replay`: a rosbag2 recording through the node core in
//! simulated time, with its reports.
//!
//! - `replay --params FILE BAG --out DIR [--start S] [--duration S] [topics] [--no-plots]`:
//!   writes frames.csv, metrics.json, timing.json, can_tx.log and plots;
//!   prints a summary table and the throughput (x real time).
//! - `replay compare --params A.yaml --params B.yaml ... BAG --out DIR`:
//!   replays each model into `DIR/<params file stem>/` and prints their
//!   metrics side by side.

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use e2e_steer::bag::BagReader;
use e2e_steer::config::Params;
use e2e_steer::replay::engine::{DEFAULT_CAMERA_TOPIC, DEFAULT_CAN_TOPIC, DEFAULT_POSE_TOPIC};
use e2e_steer::replay::outputs::{write_outputs, Written};
use e2e_steer::replay::{
    drops_by_reason, replay_bag, EngineOptions, FrameStatus, PerceptionHalves, ReplayOutput,
    ReplaySlice, Topics,
};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct ReplayArgs {
    #[command(subcommand)]
    command: Option<ReplayCommand>,
    /// The node's ROS 2 parameters file (model, pre-processing, node, control, pacmod).
    #[arg(long)]
    params: Option<PathBuf>,
    /// The recording: a rosbag2 folder (metadata.yaml) or one .mcap / .db3 file.
    bag: Option<PathBuf>,
    #[command(flatten)]
    common: CommonArgs,
}

#[derive(Subcommand, Debug)]
enum ReplayCommand {
    /// Replay several models over one recording and print their metrics side by side.
    Compare(CompareArgs),
}

#[derive(Args, Debug)]
struct CompareArgs {
    /// A parameters file per model (repeat: --params A.yaml --params B.yaml).
    #[arg(long, required = true)]
    params: Vec<PathBuf>,
    bag: PathBuf,
    #[command(flatten)]
    common: CommonArgs,
}

#[derive(Args, Debug)]
struct CommonArgs {
    /// Output folder (created).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Start this many seconds after the recording's first message.
    #[arg(long, default_value_t = 0.0)]
    start: f64,
    /// Replay only this many seconds.
    #[arg(long)]
    duration: Option<f64>,
    /// Camera topic (sensor_msgs/CompressedImage or sensor_msgs/Image).
    #[arg(long, default_value = DEFAULT_CAMERA_TOPIC)]
    camera_topic: String,
    /// Pose topic (geometry_msgs/PoseStamped).
    #[arg(long, default_value = DEFAULT_POSE_TOPIC)]
    pose_topic: String,
    /// Recorded CAN topic (can_msgs/Frame) with the PACMod reports.
    #[arg(long, default_value = DEFAULT_CAN_TOPIC)]
    can_topic: String,
    /// Ground truth from this std_msgs/Float64 topic (steering-wheel angle,
    /// rad, positive = left) instead of STEERING_RPT.MANUAL_INPUT.
    #[arg(long)]
    steering_topic: Option<String>,
    /// Do not draw the PNG plots.
    #[arg(long)]
    no_plots: bool,
    /// Perception threads computing ahead of the timeline (each loads the
    /// model); 0 = everything on the timeline thread. The outputs are the
    /// same for any value. Default: the number of CPUs.
    #[arg(long)]
    threads: Option<usize>,
}

impl CommonArgs {
    fn options(&self, capture: bool) -> EngineOptions {
        EngineOptions {
            topics: Topics {
                camera: self.camera_topic.clone(),
                pose: self.pose_topic.clone(),
                can: self.can_topic.clone(),
                steering: self.steering_topic.clone(),
            },
            capture_distributions: capture,
            ..EngineOptions::default()
        }
    }

    fn slice(&self) -> Result<ReplaySlice> {
        let ns = |s: f64, what: &str| -> Result<u64> {
            if !(s.is_finite() && s >= 0.0) {
                bail!("--{what} must be a non-negative number of seconds, got {s}");
            }
            Ok((s * 1e9).round() as u64)
        };
        Ok(ReplaySlice {
            start_offset_ns: ns(self.start, "start")?,
            duration_ns: self.duration.map(|d| ns(d, "duration")).transpose()?,
        })
    }

    fn out(&self) -> Result<&Path> {
        self.out.as_deref().context("--out DIR is required")
    }
}

pub fn run(args: ReplayArgs) -> Result<()> {
    match args.command {
        Some(ReplayCommand::Compare(c)) => compare(c),
        None => {
            let params = args.params.context("--params FILE is required")?;
            let bag = args.bag.context("the BAG argument is required")?;
            let out = args.common.out()?.to_path_buf();
            let r = replay_one(&params, &bag, &out, &args.common)?;
            print_summary(&r);
            Ok(())
        }
    }
}

/// One finished replay.
struct Done {
    name: String,
    bag: PathBuf,
    out_dir: PathBuf,
    output: ReplayOutput,
    written: Written,
    /// Replay alone (model loading excluded).
    wall: Duration,
    /// CPU time of the replay, all threads.
    cpu: Duration,
    load: Duration,
}

/// CPU time of the process so far (all threads, user + system), ns.
fn cpu_ns() -> u64 {
    // SAFETY: getrusage writes into the zeroed struct we own; no other effect.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } != 0 {
        return 0;
    }
    let tv = |t: libc::timeval| t.tv_sec as u64 * 1_000_000_000 + t.tv_usec as u64 * 1000;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

fn monotonic_ns() -> impl Fn() -> u64 + Sync {
    let t0 = Instant::now();
    move || t0.elapsed().as_nanos() as u64
}

fn replay_one(params_path: &Path, bag: &Path, out: &Path, common: &CommonArgs) -> Result<Done> {
    let params = Params::from_file(params_path)
        .with_context(|| format!("reading parameters {}", params_path.display()))?;
    let reader = BagReader::open(bag).with_context(|| format!("opening {}", bag.display()))?;
    let name = params_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "model".into());
    let load = Instant::now();
    let threads = common.threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    let perception = PerceptionHalves::from_params(&params, threads)
        .with_context(|| format!("loading the model of {}", params_path.display()))?;
    let load = load.elapsed();
    let bar = ProgressBar::new(1000);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{elapsed_precise}] {wide_bar} {msg} ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_prefix(name.clone());
    let started = Instant::now();
    let cpu0 = cpu_ns();
    let clock = monotonic_ns();
    let output = replay_bag(
        &reader,
        perception,
        &params,
        &common.options(!common.no_plots),
        common.slice()?,
        &clock,
        |done_ns, total_ns| {
            let frac = if total_ns == 0 {
                1.0
            } else {
                done_ns as f64 / total_ns as f64
            };
            bar.set_position((frac * 1000.0) as u64);
            let wall = started.elapsed().as_secs_f64();
            let rate = if wall > 0.0 {
                done_ns as f64 * 1e-9 / wall
            } else {
                0.0
            };
            bar.set_message(format!(
                "{:.1}/{:.1} s, {rate:.1}x real time",
                done_ns as f64 * 1e-9,
                total_ns as f64 * 1e-9
            ));
        },
    )
    .with_context(|| format!("replaying {}", bag.display()))?;
    let wall = started.elapsed();
    let cpu = Duration::from_nanos(cpu_ns().saturating_sub(cpu0));
    bar.finish_and_clear();
    let title = format!(
        "{} on {}",
        name,
        bag.file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    );
    let written = write_outputs(
        out,
        &output,
        Some(wall.as_nanos() as u64),
        !common.no_plots,
        params.model.grid(),
        &title,
    )
    .with_context(|| format!("writing outputs to {}", out.display()))?;
    Ok(Done {
        name,
        bag: bag.to_path_buf(),
        out_dir: out.to_path_buf(),
        output,
        written,
        wall,
        cpu,
        load,
    })
}

fn compare(c: CompareArgs) -> Result<()> {
    let out = c.common.out()?;
    let mut names = std::collections::BTreeSet::new();
    let mut done = Vec::new();
    for p in &c.params {
        let stem = p
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "model".into());
        if !names.insert(stem.clone()) {
            bail!(
                "two parameter files named {stem:?}: their outputs would share {}/{stem}",
                out.display()
            );
        }
        done.push(replay_one(p, &c.bag, &out.join(&stem), &c.common)?);
    }
    print_table(&done);
    Ok(())
}

fn deg(v: Option<f64>) -> String {
    v.map(|r| format!("{:.3}", r.to_degrees()))
        .unwrap_or_else(|| "-".into())
}

fn num(v: Option<f64>, decimals: usize) -> String {
    v.map(|x| format!("{x:.decimals$}"))
        .unwrap_or_else(|| "-".into())
}

fn ms(v: Option<u64>) -> String {
    v.map(|ns| format!("{:.2}", ns as f64 * 1e-6))
        .unwrap_or_else(|| "-".into())
}

/// Rows of the summary: (label, value per replay).
fn rows(d: &[Done]) -> Vec<(String, Vec<String>)> {
    let col = |f: &dyn Fn(&Done) -> String| d.iter().map(f).collect::<Vec<_>>();
    let mut rows: Vec<(String, Vec<String>)> = vec![
        (
            "recording [s]".into(),
            col(&|d| format!("{:.3}", d.output.span_ns() as f64 * 1e-9)),
        ),
        (
            "camera frames".into(),
            col(&|d| d.written.metrics.frames_total.to_string()),
        ),
        (
            "frames used".into(),
            col(&|d| d.written.metrics.frames_used.to_string()),
        ),
    ];
    // one line per reason (decode errors, unsupported encodings and the
    // frame still waiting at the end are different things)
    let drops: Vec<_> = d
        .iter()
        .map(|d| drops_by_reason(&d.output.frames))
        .collect();
    for (i, status) in FrameStatus::DROPS.iter().enumerate() {
        rows.push((
            format!("dropped: {}", status.label()),
            drops.iter().map(|r| r[i].count.to_string()).collect(),
        ));
    }
    let rest: Vec<(&'static str, Vec<String>)> = vec![
        (
            "MAE model [deg]",
            col(&|d| deg(d.written.metrics.model_error.mae_rad)),
        ),
        (
            "RMSE model [deg]",
            col(&|d| deg(d.written.metrics.model_error.rmse_rad)),
        ),
        (
            "MAE commanded [deg]",
            col(&|d| deg(d.written.metrics.commanded_error.mae_rad)),
        ),
        (
            "W_cmd [deg/s]",
            col(&|d| num(d.written.metrics.whiteness_cmd_deg_s, 2)),
        ),
        (
            "W model [deg/s]",
            col(&|d| num(d.written.metrics.whiteness_model_deg_s, 2)),
        ),
        (
            "W truth [deg/s]",
            col(&|d| num(d.written.metrics.whiteness_truth_deg_s, 2)),
        ),
        (
            "recorded interventions",
            col(&|d| {
                d.written
                    .metrics
                    .recorded_interventions
                    .map(|n| n.to_string())
                    .unwrap_or_else(|| "-".into())
            }),
        ),
        (
            "CAN frames sent",
            col(&|d| d.output.can_tx.len().to_string()),
        ),
        ("compute p50 [ms]", col(&|d| ms(d.written.timing.p50_ns))),
        ("compute p99 [ms]", col(&|d| ms(d.written.timing.p99_ns))),
        ("compute max [ms]", col(&|d| ms(d.written.timing.max_ns))),
        (
            "  decode+preprocess p50 [ms]",
            col(&|d| ms(stage_p50(d, 0))),
        ),
        ("  inference p50 [ms]", col(&|d| ms(stage_p50(d, 1)))),
        (
            "steps computed ahead",
            col(&|d| d.output.counters.precomputed_steps.to_string()),
        ),
        ("wall [s]", col(&|d| format!("{:.3}", d.wall.as_secs_f64()))),
        (
            "throughput [x real time]",
            col(&|d| num(d.written.timing.speedup(), 1)),
        ),
    ];
    rows.extend(rest.into_iter().map(|(l, v)| (l.to_string(), v)));
    rows
}

/// Median of one stage of the perception step (0: decode + pre-process, 1: inference).
fn stage_p50(d: &Done, stage: usize) -> Option<u64> {
    let mut v: Vec<u64> = d
        .output
        .frames
        .iter()
        .filter_map(|f| f.stage_ns)
        .map(|(a, b)| if stage == 0 { a } else { b })
        .collect();
    v.sort_unstable();
    v.get(v.len() / 2).copied()
}

fn print_table(d: &[Done]) {
    let rows = rows(d);
    let label_w = rows.iter().map(|(l, _)| l.len()).max().unwrap_or(0);
    let widths: Vec<usize> = (0..d.len())
        .map(|i| {
            rows.iter()
                .map(|(_, v)| v[i].len())
                .chain(std::iter::once(d[i].name.len()))
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut header = format!("{:label_w$}", "");
    for (i, done) in d.iter().enumerate() {
        header.push_str(&format!("  {:>w$}", done.name, w = widths[i]));
    }
    println!("{header}");
    for (label, values) in &rows {
        let mut line = format!("{label:label_w$}");
        for (i, v) in values.iter().enumerate() {
            line.push_str(&format!("  {:>w$}", v, w = widths[i]));
        }
        println!("{line}");
    }
    for done in d {
        for c in drops_by_reason(&done.output.frames) {
            let first = c.first_stamp_ns.filter(|_| {
                matches!(
                    c.status,
                    FrameStatus::DecodeError
                        | FrameStatus::InferenceError
                        | FrameStatus::Unsupported
                )
            });
            if let Some(stamp) = first {
                println!(
                    "{}: first {} at frame stamp {}.{:09} s ({} in all)",
                    done.name,
                    c.status.label(),
                    stamp / 1_000_000_000,
                    stamp % 1_000_000_000,
                    c.count
                );
            }
        }
        println!("{}: outputs in {}", done.name, done.out_dir.display());
    }
}

fn print_summary(d: &Done) {
    println!("replay of {} with {}", d.bag.display(), d.name);
    print_table(std::slice::from_ref(d));
    if d.output.counters.bad_messages > 0 {
        println!(
            "warning: {} messages did not decode (first: {})",
            d.output.counters.bad_messages,
            d.output.first_bad_message.as_deref().unwrap_or("?")
        );
    }
    if let Some(x) = d.written.timing.speedup() {
        println!(
            "throughput: {x:.1}x real time ({:.3} s of recording in {:.3} s wall, {:.3} s CPU = {:.1}x real time per CPU second; models loaded in {:.3} s before)",
            d.output.span_ns() as f64 * 1e-9,
            d.wall.as_secs_f64(),
            d.cpu.as_secs_f64(),
            d.output.span_ns() as f64 * 1e-9 / d.cpu.as_secs_f64().max(1e-9),
            d.load.as_secs_f64()
        );
    }
    for f in &d.written.files {
        println!("  {}", f.display());
    }
}
