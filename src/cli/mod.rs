//! Command-line interface: one file per subcommand.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod replay;
mod synth;

#[derive(Parser, Debug)]
#[command(name = "e2e-steer", version, about = "End-to-end neural steering over PACMod 3", long_about = None)]
struct Cli {
    /// Log filter (tracing EnvFilter syntax), e.g. `info` or `e2e_steer=debug`.
    #[arg(long, global = true, env = "E2E_STEER_LOG", default_value = "info")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print what this build supports (ROS 2 distribution, DBC versions, formulations).
    Info,
    /// Synthetic camera frames from the procedural road renderer.
    #[command(subcommand)]
    Synth(synth::SynthCommand),
    /// Replay a rosbag2 recording through the node core (simulated time) and report.
    Replay(Box<replay::ReplayArgs>),
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    init_tracing(&cli.log);
    let result: anyhow::Result<()> = match cli.command {
        Command::Info => info(),
        Command::Synth(cmd) => synth::run(cmd),
        Command::Replay(args) => replay::run(*args),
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
        })
    );
    Ok(())
}
