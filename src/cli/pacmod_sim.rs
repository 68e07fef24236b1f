//! `e2e-steer pacmod-sim --can IFACE`: the simulated PACMod on a real
//! interface until Ctrl-C / SIGTERM (or `--seconds`), with scripted driver
//! torque and fault injection for HIL runs:
//!
//! ```text
//! e2e-steer pacmod-sim --can vcan0 --torque 5:4.0:0.5 --fault 12:system_fault --clear-fault 14:system_fault
//! ```
//!
//! `--torque AT_S:RAW:DURATION_S` applies driver torque `RAW` (STEERING_AUX_RPT
//! units) at `AT_S` seconds after start; `--fault AT_S:NAME` /
//! `--clear-fault AT_S:NAME` with NAME one of steering_pacmod_fault,
//! steering_vehicle_fault, system_fault, silence_steering_report,
//! silence_all_reports. On exit a JSON summary goes to stdout.

use anyhow::{bail, Context};
use clap::Args;
use e2e_steer::can::clock::{Clock, MonotonicClock};
use e2e_steer::can::driver::{drive, DriveIo};
use e2e_steer::can::{CanBus, SocketCanBus, SocketCanConfig};
use e2e_steer::pacmod::endpoints::SimInput;
use e2e_steer::pacmod::{DbcVersion, PacmodSim, SimFault, SimParams};
use std::path::PathBuf;
use std::time::Duration;
use tokio::sync::mpsc;

#[derive(Args, Debug)]
pub struct PacmodSimArgs {
    /// SocketCAN interface, e.g. vcan0.
    #[arg(long)]
    can: String,
    /// Simulator parameters (YAML with SimParams fields; defaults otherwise).
    #[arg(long)]
    params: Option<PathBuf>,
    /// PACMod DBC version to speak (overrides the params file).
    #[arg(long)]
    dbc: Option<DbcVersion>,
    /// Initial steering-wheel angle in rad.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    wheel_rad: f64,
    /// Driver torque: AT_S:RAW:DURATION_S (repeatable).
    #[arg(long, value_name = "AT_S:RAW:DURATION_S")]
    torque: Vec<String>,
    /// Inject a fault: AT_S:NAME (repeatable).
    #[arg(long, value_name = "AT_S:NAME")]
    fault: Vec<String>,
    /// Clear a fault: AT_S:NAME (repeatable).
    #[arg(long, value_name = "AT_S:NAME")]
    clear_fault: Vec<String>,
    /// Stop after this many seconds (default: until Ctrl-C / SIGTERM).
    #[arg(long)]
    seconds: Option<f64>,
}

fn secs(s: &str, what: &str) -> anyhow::Result<u64> {
    let v: f64 = s
        .trim()
        .parse()
        .with_context(|| format!("{what}: {s:?} is not a number of seconds"))?;
    if !(v.is_finite() && (0.0..1e7).contains(&v)) {
        bail!("{what}: {v} s is out of range (0..1e7)");
    }
    Ok((v * 1e9) as u64)
}

fn fault_name(s: &str) -> anyhow::Result<SimFault> {
    serde_json::from_value(serde_json::Value::String(s.trim().to_string())).map_err(|_| {
        anyhow::anyhow!(
            "unknown fault {s:?} (steering_pacmod_fault, steering_vehicle_fault, system_fault, \
             silence_steering_report, silence_all_reports)"
        )
    })
}

/// The scripted inputs, sorted by time offset (ns after start).
fn script(args: &PacmodSimArgs) -> anyhow::Result<Vec<(u64, SimInput)>> {
    let mut v = Vec::new();
    for t in &args.torque {
        let parts: Vec<&str> = t.split(':').collect();
        let [at, raw, dur] = parts.as_slice() else {
            bail!("--torque {t:?}: expected AT_S:RAW:DURATION_S");
        };
        let raw: f64 = raw
            .trim()
            .parse()
            .with_context(|| format!("--torque {t:?}: bad RAW"))?;
        if !raw.is_finite() {
            bail!("--torque {t:?}: RAW must be finite");
        }
        v.push((
            secs(at, "--torque")?,
            SimInput::DriverTorque {
                raw,
                duration_ns: secs(dur, "--torque duration")?,
            },
        ));
    }
    for (list, inject) in [(&args.fault, true), (&args.clear_fault, false)] {
        for f in list {
            let Some((at, name)) = f.split_once(':') else {
                bail!("{f:?}: expected AT_S:NAME");
            };
            let fault = fault_name(name)?;
            let input = if inject {
                SimInput::InjectFault(fault)
            } else {
                SimInput::ClearFault(fault)
            };
            v.push((secs(at, "--fault")?, input));
        }
    }
    v.sort_by_key(|(t, _)| *t);
    Ok(v)
}

pub fn run(args: PacmodSimArgs) -> anyhow::Result<()> {
    let mut params: SimParams = match &args.params {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read {}", p.display()))?;
            serde_yaml_ng::from_str(&text)
                .with_context(|| format!("bad simulator parameters in {}", p.display()))?
        }
        None => SimParams::default(),
    };
    if let Some(v) = args.dbc {
        params.dbc_version = v;
    }
    let plan = script(&args)?;
    let limit = args
        .seconds
        .map(|s| secs(&s.to_string(), "--seconds"))
        .transpose()?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the tokio runtime")?;
    rt.block_on(async move {
        let clock = MonotonicClock;
        let mut bus = SocketCanBus::open(SocketCanConfig::new(&args.can))?;
        let t0 = clock.now_ns();
        let mut sim = PacmodSim::new(params, t0);
        sim.set_wheel_angle_rad(args.wheel_rad);
        let (tx, rx) = mpsc::channel(plan.len().max(1));
        let feeder = tokio::spawn(async move {
            for (at, input) in plan {
                tokio::time::sleep_until(clock.instant_at(t0 + at)).await;
                tracing::info!(?input, "pacmod-sim: scripted input");
                if tx.send(input).await.is_err() {
                    break;
                }
            }
            // keep the channel open until the end
            std::future::pending::<()>().await;
        });
        tracing::info!(iface = %args.can, "pacmod-sim running");
        let stop = async move {
            let mut term =
                tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).ok();
            let term_fut = async {
                match term.as_mut() {
                    Some(t) => {
                        t.recv().await;
                    }
                    None => std::future::pending().await,
                }
            };
            let limit_fut = async {
                match limit {
                    Some(ns) => tokio::time::sleep(Duration::from_nanos(ns)).await,
                    None => std::future::pending().await,
                }
            };
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term_fut => {}
                _ = limit_fut => {}
            }
        };
        let report = drive(
            &mut bus,
            &mut sim,
            &clock,
            DriveIo {
                inputs: Some(rx),
                outputs: None,
            },
            stop,
        )
        .await;
        feeder.abort();
        println!(
            "{}",
            serde_json::json!({
                "iface": args.can,
                "seconds": (clock.now_ns() - t0) as f64 * 1e-9,
                "frames_in": report.frames_in,
                "frames_out": report.frames_out,
                "send_errors": report.send_errors,
                "bus_events": report.bus_events,
                "sim": sim.counters(),
                "steering_enabled": sim.steering_enabled(),
                "override_latched": sim.steering_override_latched(),
                "wheel_angle_rad": sim.wheel_angle_rad(),
                "bus": format!("{:?}", bus.stats()),
            })
        );
        anyhow::Ok(())
    })
}
