//! Command-line interface: one file per subcommand.

use clap::{Parser, Subcommand};

mod infer;
mod params;
mod run;
use std::process::ExitCode;

mod bag_spec;
mod can;
mod dataset;
mod hil;
mod pacmod_sim;
mod replay;
mod synth;
mod synth_drive;
mod trajectory;

#[derive(Parser, Debug)]
#[command(name = "e2e-steer", version, about = "End-to-end neural steering over PACMod 3", long_about = None)]
struct Cli {
    /// Log filter (tracing EnvFilter syntax), e.g. `info` or `e2e_steer=debug`
    /// [default: info,rustdds=warn,ros2_client=warn; `hil`: error (the run's
    /// events are in its events.json)].
    #[arg(long, global = true, env = "E2E_STEER_LOG")]
    log: Option<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print what this build supports (ROS 2 distribution, DBC versions, formulations).
    Info,
    /// CAN tools for the car: decode PACMod frames, check which reports arrive.
    Can(can::CanArgs),
    /// Run the simulated PACMod on a CAN interface (HIL, bench tests).
    PacmodSim(pacmod_sim::PacmodSimArgs),
    /// Expert trajectories: extract one from a rosbag2 recording, check a file.
    #[command(subcommand)]
    Trajectory(trajectory::TrajectoryCommand),
    /// Run a model on JPEG/PNG frames; one JSON line per image.
    Infer(infer::InferArgs),
    /// The live node: camera -> model -> PACMod over SocketCAN (systemd runs this).
    Run(run::RunArgs),
    /// Parameters files: print the defaults, or check a file.
    #[command(subcommand)]
    Params(params::ParamsCommand),
    /// Synthetic camera frames from the procedural road renderer.
    #[command(subcommand)]
    Synth(synth::SynthCommand),
    /// Replay a rosbag2 recording through the node core (simulated time) and report.
    Replay(Box<replay::ReplayArgs>),
    /// Training datasets: export rosbag2 recordings through the node's pre-processing.
    #[command(subcommand)]
    Dataset(dataset::DatasetCommand),
    /// Hardware-in-the-loop: the node steers a simulated Lexus on a track, scored as in the paper.
    Hil(Box<hil::HilArgs>),
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let default_log = match cli.command {
        Command::Hil(_) => "error",
        _ => "info,rustdds=warn,ros2_client=warn",
    };
    init_tracing(cli.log.as_deref().unwrap_or(default_log));
    let result: anyhow::Result<()> = match cli.command {
        Command::Info => info(),
        Command::Can(args) => can::run(args),
        Command::PacmodSim(args) => pacmod_sim::run(args),
        Command::Trajectory(cmd) => trajectory::run(cmd),
        Command::Infer(args) => infer::run(&args),
        Command::Run(args) => run::run(args),
        Command::Params(cmd) => params::run(cmd),
        Command::Synth(cmd) => synth::run(cmd),
        Command::Replay(args) => replay::run(*args),
        Command::Dataset(cmd) => dataset::run(cmd),
        Command::Hil(args) => hil::run(*args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}

fn init_tracing(filter: &str) {
    let filter = tracing_subscriber::EnvFilter::try_new(filter)
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

fn info() -> anyhow::Result<()> {
    let distro = if cfg!(feature = "humble") {
        "humble"
    } else {
        "jazzy"
    };
    println!(
        "{}",
        serde_json::json!({
            "version": env!("CARGO_PKG_VERSION"),
            "ros2_distribution": distro,
            "pacmod_dbc_versions": ["3.4"],
            "model_formulations": ["steering", "regression", "classification", "mdn", "ebm"],
            "jpeg_decoders": ["turbojpeg_crop", "turbojpeg", "turbojpeg_crop_half", "turbojpeg_crop_quarter", "zune"],
        })
    );
    Ok(())
}
