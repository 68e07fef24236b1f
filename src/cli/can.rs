//! `e2e-steer can decode` and `e2e-steer can check`: tools for people on
//! the car.
//!
//! * `can decode --file candump.log` / `--can IFACE`: one line per frame,
//!   the candump line followed by the decoded PACMod message as JSON.
//! * `can check --can IFACE [--seconds N]` (or `--file`): which PACMod
//!   messages arrive, at what rate, and whether they fit the DBC version;
//!   exits non-zero when no PACMod traffic is seen, a report never arrives
//!   (named), or the traffic does not fit the DBC version.

use anyhow::{bail, Context};
use clap::{Args, Subcommand};
use e2e_steer::can::candump::{format_line, CandumpReader, LogKind};
use e2e_steer::can::clock::{monotonic_ns, realtime_ns};
use e2e_steer::can::{BusEvent, CanBus, CanFrame, SocketCanBus, SocketCanConfig};
use e2e_steer::pacmod::traffic::{DbcVerdict, TrafficSurvey};
use e2e_steer::pacmod::{Codec, DbcVersion, MessageKind};
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Args, Debug)]
pub struct CanArgs {
    #[command(subcommand)]
    cmd: CanCmd,
}

/// Where frames come from.
#[derive(Args, Debug, Clone)]
#[group(required = true, multiple = false)]
struct Source {
    /// A `candump -l` log file (`-` for stdin).
    #[arg(long)]
    file: Option<PathBuf>,
    /// A live SocketCAN interface, e.g. can0.
    #[arg(long)]
    can: Option<String>,
}

#[derive(Subcommand, Debug)]
enum CanCmd {
    /// Print decoded PACMod messages from a candump log or a live interface.
    Decode {
        #[command(flatten)]
        source: Source,
        /// PACMod DBC version.
        #[arg(long, default_value = "3.4")]
        dbc: DbcVersion,
        /// Live: stop after this many seconds (default: until Ctrl-C).
        #[arg(long)]
        seconds: Option<f64>,
        /// Also print frames that are not PACMod messages.
        #[arg(long)]
        all: bool,
    },
    /// Say which PACMod reports arrive, at what rate, and whether the DBC version matches.
    Check {
        #[command(flatten)]
        source: Source,
        /// PACMod DBC version expected.
        #[arg(long, default_value = "3.4")]
        dbc: DbcVersion,
        /// Live: how long to listen.
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        /// Print the report as JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(args: CanArgs) -> anyhow::Result<()> {
    match args.cmd {
        CanCmd::Decode {
            source,
            dbc,
            seconds,
            all,
        } => decode(source, dbc, seconds, all),
        CanCmd::Check {
            source,
            dbc,
            seconds,
            json,
        } => check(source, dbc, seconds, json),
    }
}

fn open_log(path: &PathBuf) -> anyhow::Result<Box<dyn BufRead>> {
    if path.as_os_str() == "-" {
        return Ok(Box::new(BufReader::new(std::io::stdin())));
    }
    let f = std::fs::File::open(path)
        .with_context(|| format!("cannot open candump log {}", path.display()))?;
    Ok(Box::new(BufReader::new(f)))
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the tokio runtime")
}

fn seconds_to_duration(s: f64) -> anyhow::Result<Duration> {
    if !(s.is_finite() && s > 0.0 && s < 1e7) {
        bail!("--seconds must be a positive number of seconds, got {s}");
    }
    Ok(Duration::from_secs_f64(s))
}

/// Monotonic receive time to wall-clock time for printing.
fn wall_ns(t_mono_ns: u64) -> u64 {
    realtime_ns().saturating_sub(monotonic_ns().saturating_sub(t_mono_ns))
}

struct Printer {
    codec: Codec,
    all: bool,
    out: std::io::BufWriter<std::io::Stdout>,
    frames: u64,
    decoded: u64,
    not_pacmod: u64,
    malformed: u64,
}

impl Printer {
    fn frame(&mut self, t_wall_ns: u64, iface: &str, f: &CanFrame) -> anyhow::Result<()> {
        self.frames += 1;
        let line = format_line(t_wall_ns, iface, f)
            .unwrap_or_else(|| format!("({t_wall_ns} ns) {iface} id {:#x} out of range", f.id));
        match self.codec.decode(f) {
            Ok(m) => {
                self.decoded += 1;
                writeln!(
                    self.out,
                    "{line}  {} {}",
                    m.kind().name(),
                    serde_json::to_string(&m)?
                )?;
            }
            Err(e) if !f.extended && self.codec.kind_of(f.id).is_some() => {
                self.malformed += 1;
                writeln!(self.out, "{line}  MALFORMED: {e}")?;
            }
            Err(_) => {
                self.not_pacmod += 1;
                if self.all {
                    writeln!(self.out, "{line}  (not PACMod)")?;
                }
            }
        }
        Ok(())
    }

    fn note(&mut self, t_wall_ns: u64, iface: &str, what: &str) -> anyhow::Result<()> {
        let (s, us) = (
            t_wall_ns / 1_000_000_000,
            (t_wall_ns % 1_000_000_000) / 1000,
        );
        writeln!(self.out, "({s}.{us:06}) {iface} {what}")?;
        Ok(())
    }

    fn summary(&mut self, extra: &str) -> anyhow::Result<()> {
        self.out.flush()?;
        eprintln!(
            "{} frames: {} PACMod decoded, {} malformed PACMod, {} other{extra}",
            self.frames, self.decoded, self.malformed, self.not_pacmod
        );
        Ok(())
    }
}

fn decode(source: Source, dbc: DbcVersion, seconds: Option<f64>, all: bool) -> anyhow::Result<()> {
    let mut p = Printer {
        codec: Codec::new(dbc),
        all,
        out: std::io::BufWriter::new(std::io::stdout()),
        frames: 0,
        decoded: 0,
        not_pacmod: 0,
        malformed: 0,
    };
    if let Some(path) = source.file {
        let mut reader = CandumpReader::new(open_log(&path)?);
        for rec in reader.by_ref() {
            match rec.kind {
                LogKind::Data(f) => p.frame(rec.t_ns, &rec.iface, &f)?,
                LogKind::Error(e) => p.note(rec.t_ns, &rec.iface, &format!("ERROR FRAME: {e}"))?,
                LogKind::Remote { id, .. } => {
                    p.note(rec.t_ns, &rec.iface, &format!("remote frame 0x{id:X}"))?
                }
                LogKind::Fd { id } => p.note(
                    rec.t_ns,
                    &rec.iface,
                    &format!("CAN FD frame 0x{id:X} (skipped)"),
                )?,
            }
        }
        if let Some(e) = reader.io_error.take() {
            return Err(e).with_context(|| format!("reading {}", path.display()));
        }
        for (line, e) in &reader.first_errors {
            eprintln!("{}:{line}: {e}", path.display());
        }
        return p.summary(&format!(", {} bad lines", reader.bad_lines));
    }
    let iface = source.can.unwrap_or_default();
    let limit = seconds.map(seconds_to_duration).transpose()?;
    runtime()?.block_on(async {
        let mut bus = SocketCanBus::open(SocketCanConfig::new(&iface))?;
        let stop = async {
            match limit {
                Some(d) => tokio::time::sleep(d).await,
                None => {
                    let _ = tokio::signal::ctrl_c().await;
                }
            }
        };
        tokio::pin!(stop);
        loop {
            tokio::select! {
                _ = &mut stop => break,
                ev = bus.recv() => match ev {
                    None => break,
                    Some(BusEvent::Frame(f)) => p.frame(wall_ns(f.t_ns), &iface, &f.frame)?,
                    Some(BusEvent::Error { t_ns, error }) => p.note(wall_ns(t_ns), &iface, &error.to_string())?,
                    Some(BusEvent::InterfaceDown { t_ns, cause }) => p.note(wall_ns(t_ns), &iface, &format!("INTERFACE DOWN: {cause:?}"))?,
                    Some(BusEvent::InterfaceUp { t_ns, .. }) => p.note(wall_ns(t_ns), &iface, "INTERFACE UP")?,
                },
            }
            p.out.flush()?;
        }
        p.summary("")
    })
}

fn check(source: Source, dbc: DbcVersion, seconds: f64, json: bool) -> anyhow::Result<()> {
    let mut survey = TrafficSurvey::new(dbc);
    let mut notes: Vec<String> = Vec::new();
    let what = if let Some(path) = &source.file {
        let mut reader = CandumpReader::new(open_log(path)?);
        for rec in reader.by_ref() {
            if let LogKind::Data(f) = rec.kind {
                let _ = survey.add(rec.t_ns, &f);
            }
        }
        if let Some(e) = reader.io_error.take() {
            return Err(e).with_context(|| format!("reading {}", path.display()));
        }
        if reader.bad_lines > 0 {
            notes.push(format!("{} unparsable lines in the log", reader.bad_lines));
        }
        format!("log {}", path.display())
    } else {
        let iface = source.can.clone().unwrap_or_default();
        let d = seconds_to_duration(seconds)?;
        runtime()?.block_on(async {
            let mut bus = SocketCanBus::open(SocketCanConfig::new(&iface))?;
            let stop = tokio::time::sleep(d);
            tokio::pin!(stop);
            loop {
                tokio::select! {
                    _ = &mut stop => break,
                    ev = bus.recv() => match ev {
                        None => break,
                        Some(BusEvent::Frame(f)) => { let _ = survey.add(f.t_ns, &f.frame); }
                        Some(BusEvent::Error { error, .. }) => notes.push(error.to_string()),
                        Some(other) => notes.push(format!("{other:?}")),
                    },
                }
            }
            anyhow::Ok(())
        })?;
        format!("interface {iface} for {seconds} s")
    };
    let verdict = survey.verdict();
    if json {
        let kinds: Vec<serde_json::Value> = MessageKind::ALL
            .iter()
            .map(|k| {
                let s = survey.stats(*k);
                serde_json::json!({
                    "name": k.name(), "id": survey.codec().id(*k), "count": s.count,
                    "rate_hz": s.rate_hz(), "max_gap_ns": s.max_gap_ns, "wrong_dlc": s.wrong_dlc,
                    "malformed": s.malformed,
                })
            })
            .collect();
        println!(
            "{}",
            serde_json::json!({
                "source": what, "dbc_version": dbc.as_str(), "frames": survey.frames,
                "pacmod_frames": survey.pacmod_frames(), "messages": kinds,
                "other_ids": survey.other_ids.iter().map(|(id, n)| (id, n, false))
                    .chain(survey.other_extended_ids.iter().map(|(id, n)| (id, n, true)))
                    .map(|(id, n, ext)| serde_json::json!({"id": id, "extended": ext, "count": n})).collect::<Vec<_>>(),
                "component_counter_mismatch": survey.component_counter_mismatch,
                "notes": notes, "dbc": verdict,
            })
        );
    } else {
        println!(
            "PACMod traffic on {what}: {} frames, {} PACMod (DBC {dbc})",
            survey.frames,
            survey.pacmod_frames()
        );
        println!(
            "{:<18} {:>6} {:>7} {:>9} {:>11} {:>9}",
            "message", "id", "count", "rate Hz", "max gap ms", "bad DLC"
        );
        for k in MessageKind::ALL {
            let s = survey.stats(k);
            if s.count == 0 && s.wrong_dlc == 0 && k.is_command() {
                continue;
            }
            let rate = s.rate_hz().map_or("-".to_string(), |r| format!("{r:.1}"));
            let gap = if s.count >= 2 {
                format!("{:.1}", s.max_gap_ns as f64 * 1e-6)
            } else {
                "-".to_string()
            };
            let tag = if k.is_command() { " (command)" } else { "" };
            println!(
                "{:<18} {:>6} {:>7} {:>9} {:>11} {:>9}{tag}",
                k.name(),
                format!("0x{:X}", survey.codec().id(k)),
                s.count,
                rate,
                gap,
                s.wrong_dlc
            );
        }
        if !survey.other_ids.is_empty() {
            let ids: Vec<String> = survey
                .other_ids
                .iter()
                .take(20)
                .map(|(id, n)| format!("0x{id:X} x{n}"))
                .collect();
            println!("other ids: {}", ids.join(", "));
        }
        if !survey.other_extended_ids.is_empty() {
            let ids: Vec<String> = survey
                .other_extended_ids
                .iter()
                .take(20)
                .map(|(id, n)| format!("0x{id:08X} x{n}"))
                .collect();
            println!("other 29-bit ids: {}", ids.join(", "));
        }
        if survey.component_counter_mismatch > 0 {
            println!(
                "COMPONENT_RPT counter/complement disagree in {} frames",
                survey.component_counter_mismatch
            );
        }
        for n in &notes {
            println!("note: {n}");
        }
    }
    match verdict {
        DbcVerdict::Matches => {
            if !json {
                println!("DBC {dbc}: matches (every report present with the expected DLC)");
            }
            Ok(())
        }
        DbcVerdict::NoPacmodTraffic => bail!("no PACMod traffic seen on {what}"),
        DbcVerdict::ReportsMissing { missing } => {
            bail!(
                "PACMod reports missing on {what} (the frames that did arrive fit DBC {dbc}):\n  {}",
                missing.join("\n  ")
            )
        }
        DbcVerdict::Mismatch { reasons } => {
            bail!(
                "PACMod traffic does not fit DBC {dbc}:\n  {}",
                reasons.join("\n  ")
            )
        }
    }
}
