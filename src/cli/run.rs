//! `e2e-steer run`: the live node on the car (or against the simulated
//! PACMod with `--sim-pacmod`).

use anyhow::Context;
use clap::Args;
use e2e_steer::config::Params;
use e2e_steer::live::{run as run_live, RunOptions};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Args, Debug)]
pub struct RunArgs {
    /// ROS 2 parameters file (`e2e_steer: ros__parameters: ...`).
    #[arg(long)]
    params: PathBuf,
    /// Override `io.can_interface` (e.g. `can0`, `vcan0`).
    #[arg(long)]
    can: Option<String>,
    /// Run against the simulated PACMod on an in-process bus (no CAN needed).
    #[arg(long)]
    sim_pacmod: bool,
    /// Stop after this many seconds (default: until SIGINT / SIGTERM).
    #[arg(long)]
    seconds: Option<f64>,
}

pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let mut params = Params::from_file(&args.params)
        .with_context(|| format!("loading parameters {}", args.params.display()))?;
    if let Some(c) = args.can {
        params.io.can_interface = c;
        params.validate().context("--can")?;
    }
    let duration = match args.seconds {
        Some(s) if s.is_finite() && s > 0.0 => Some(Duration::from_secs_f64(s)),
        Some(s) => anyhow::bail!("--seconds must be positive, got {s}"),
        None => None,
    };
    let opts = RunOptions {
        sim_pacmod: args.sim_pacmod,
        duration,
    };
    let report = run_live(&params, &opts).context("e2e_steer failed to start")?;
    println!("{}", serde_json::to_string(&report)?);
    if report.wall_clock_steps_back > 0 && params.io.exit_on_wall_clock_step_back {
        // a failure exit: systemd's Restart=on-failure starts a new process,
        // whose DDS subscriptions receive again
        anyhow::bail!(
            "stopped: the wall clock stepped back, which silences the DDS library's \
             best-effort subscriptions (the camera's) in this process; restart the node \
             (systemd does; io.exit_on_wall_clock_step_back, systemd/README.md)"
        );
    }
    Ok(())
}
