//! `e2e-steer hil`: the hardware-in-the-loop harness (docs/hil.md).
//!
//! - `hil --scenario FILE --fast [--out DIR] [--params P]`: in process, on a
//!   simulated clock (deterministic);
//! - `hil --scenario FILE --can IFACE [--out DIR] [--node-bin BIN | --external-node]`:
//!   real time, against an unmodified `e2e-steer run --can IFACE` process
//!   (docs/hil.md "Real-time mode": tested in the vcan VM, small scenario);
//! - `hil compare --scenario FILE --params A --params B ...`: several models;
//! - `hil frame --scenario FILE --at S [--offset M] [--heading RAD] --out F.png`:
//!   the camera frame at a place on the scenario's track.

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use e2e_steer::hil::outputs::print_summary;
use e2e_steer::hil::run::run_fast;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct HilArgs {
    #[command(subcommand)]
    command: Option<HilCommand>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Args, Debug)]
struct RunArgs {
    /// The scenario file (YAML, docs/hil.md).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// In process, on a simulated clock (without it: real time against a node process on --can).
    #[arg(long)]
    fast: bool,
    /// Output folder (default: out/hil/<scenario>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// The node's parameters file instead of the scenario's.
    #[arg(long)]
    params: Option<PathBuf>,
    /// Real time: the SocketCAN interface (vcan0, can0).
    #[arg(long)]
    can: Option<String>,
    /// Real time: the e2e-steer binary to start as the node (default: this one).
    #[arg(long)]
    node_bin: Option<PathBuf>,
    /// Real time: do not start a node; one is already running on the interface.
    #[arg(long)]
    external_node: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(Subcommand, Debug)]
enum HilCommand {
    /// Several models on one scenario, one table like the paper's Table 1.
    Compare(CompareArgs),
    /// Render the camera frame at a place of the scenario's track.
    Frame(FrameArgs),
}

#[derive(Args, Debug)]
struct CompareArgs {
    #[arg(long)]
    scenario: PathBuf,
    /// A node parameters file per model (repeat).
    #[arg(long, required = true)]
    params: Vec<PathBuf>,
    /// Also score each model with the VISTA protocol.
    #[arg(long)]
    vista: bool,
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    quiet: bool,
}

#[derive(Args, Debug)]
struct FrameArgs {
    #[arg(long)]
    scenario: PathBuf,
    /// Metres from the start of the driven stretch.
    #[arg(long, default_value_t = 0.0)]
    at: f64,
    /// Reverse direction.
    #[arg(long)]
    reverse: bool,
    /// Offset from the expert line (m, + = left) and heading error (rad).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    offset: f64,
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    heading: f64,
    /// .png or .jpg (the camera's JPEG).
    #[arg(long)]
    out: PathBuf,
}

pub fn run(args: HilArgs) -> Result<()> {
    match args.command {
        Some(HilCommand::Compare(c)) => compare(c),
        Some(HilCommand::Frame(f)) => frame(f),
        None => run_one(args.run),
    }
}

fn default_out(scenario: &Path, suffix: &str) -> PathBuf {
    let stem = scenario.file_stem().map_or_else(
        || "scenario".to_string(),
        |s| s.to_string_lossy().into_owned(),
    );
    PathBuf::from("out/hil").join(format!("{stem}{suffix}"))
}

fn bar(quiet: bool, prefix: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(1000);
    b.set_style(
        ProgressStyle::with_template(
            "{prefix} [{elapsed_precise}] {wide_bar} {percent}% ETA {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    b.set_prefix(prefix.to_string());
    b
}

fn run_one(a: RunArgs) -> Result<()> {
    let Some(scenario) = a.scenario else {
        bail!("--scenario FILE is required (or a subcommand: compare, frame)");
    };
    let out = a.out.unwrap_or_else(|| default_out(&scenario, ""));
    if !a.fast {
        let b = bar(a.quiet, "hil (real time)");
        let mut progress = |f: f64| b.set_position((f * 1000.0) as u64);
        let opts = e2e_steer::hil::realtime::RealtimeOptions {
            scenario: scenario.clone(),
            params: a.params,
            out: out.clone(),
            can: a.can,
            node_bin: a.node_bin,
            external_node: a.external_node,
            quiet: a.quiet,
        };
        let done = e2e_steer::hil::realtime::run_realtime(&opts, &mut progress)
            .with_context(|| format!("HIL scenario {} in real time", scenario.display()))?;
        b.finish_and_clear();
        print_summary(&done.info, &done.scores);
        let t = &done.timing;
        println!(
            "\n{:.1} s in real time ({:.1} s wall, node discovered in {:.1} s): {} frames published, \
             {} not sent (renderer busy); outputs in {}",
            t["run_s"].as_f64().unwrap_or(0.0),
            done.wall_s,
            t["discovery_s"].as_f64().unwrap_or(0.0),
            t["frames_rendered"],
            t["frames_not_sent"],
            out.display()
        );
        return Ok(());
    }
    let b = bar(a.quiet, "hil --fast");
    let mut progress = |f: f64| b.set_position((f * 1000.0) as u64);
    let done = run_fast(&scenario, a.params.as_deref(), &out, &mut progress)
        .with_context(|| format!("HIL scenario {}", scenario.display()))?;
    b.finish_and_clear();
    print_summary(&done.info, &done.scores);
    println!(
        "\n{:.1} s simulated in {:.2} s: {:.1}x real time ({} frames rendered); outputs in {}",
        done.sim_s,
        done.wall_s,
        done.x_real_time(),
        done.rendered,
        out.display()
    );
    Ok(())
}

fn compare(c: CompareArgs) -> Result<()> {
    let out = c
        .out
        .unwrap_or_else(|| default_out(&c.scenario, "-compare"));
    let rows =
        e2e_steer::hil::compare::run_compare(&c.scenario, &c.params, c.vista, &out, c.quiet)?;
    println!("\n{}", e2e_steer::hil::compare::table(&rows));
    Ok(())
}

fn frame(f: FrameArgs) -> Result<()> {
    let s = e2e_steer::hil::setup::load_scenario(&f.scenario)?;
    let base = f.scenario.parent().unwrap_or(Path::new("."));
    let road = e2e_steer::hil::setup::build_road(&s, base)?;
    let dir = if f.reverse {
        e2e_steer::sim::Direction::Reverse
    } else {
        e2e_steer::sim::Direction::Forward
    };
    let track = road.track(dir)?;
    let sm = track.start_s_m() + f.at;
    let p = track.expert().at(sm);
    let (sn, cs) = p.heading_rad.sin_cos();
    let pose = e2e_steer::sim::Pose {
        x_m: p.x_m - f.offset * sn,
        y_m: p.y_m + f.offset * cs,
        yaw_rad: p.heading_rad + f.heading,
    };
    let mut cam = e2e_steer::sim::SimCamera::new(&s.camera)?;
    let ext = f.out.extension().and_then(|e| e.to_str()).unwrap_or("");
    match ext {
        "jpg" | "jpeg" => {
            let jpeg = cam.capture_jpeg(&track, &pose, sm, 0)?;
            std::fs::write(&f.out, jpeg)
        }
        _ => {
            let rgb = cam.render(&track, &pose, sm, 0).to_vec();
            image::save_buffer(
                &f.out,
                &rgb,
                s.camera.width_px as u32,
                s.camera.height_px as u32,
                image::ExtendedColorType::Rgb8,
            )
            .map_err(std::io::Error::other)
        }
    }
    .with_context(|| format!("writing {}", f.out.display()))?;
    println!("{}", f.out.display());
    Ok(())
}
