//! `e2e-steer can decode` / `can check` on candump logs (no CAN needed):
//! the log is produced by the node's controller and the simulated PACMod
//! exchanging frames in virtual time, written in `candump -l` format.

use e2e_steer::can::candump::format_line;
use e2e_steer::pacmod::{PacmodController, PacmodParams, PacmodSim, SimParams};
use std::io::Write;
use std::process::Command;

fn bin() -> Command {
    Command::new(
        std::env::var_os("E2E_STEER_BIN").unwrap_or_else(|| env!("CARGO_BIN_EXE_e2e-steer").into()),
    )
}

/// 2 s of node + simulator traffic (virtual time), as candump lines.
fn session_log() -> String {
    let t0 = 1_700_000_000_000_000_000u64;
    let mut ctl = PacmodController::new(PacmodParams::default(), t0);
    let mut sim = PacmodSim::new(SimParams::default(), t0);
    let mut out = String::new();
    let mut t = t0;
    while t < t0 + 2_000_000_000 {
        ctl.set_steering_setpoint(0.1, t);
        while let Some(f) = ctl.poll_transmit(t) {
            sim.handle_frame(&f, t);
            out.push_str(&format_line(t, "can0", &f).unwrap());
            out.push('\n');
        }
        while let Some(f) = sim.poll_transmit(t) {
            ctl.handle_frame(&f, t);
            out.push_str(&format_line(t, "can0", &f).unwrap());
            out.push('\n');
        }
        t += 500_000;
    }
    out
}

fn write_tmp(text: &str) -> tempfile::NamedTempFile {
    let mut f = tempfile::NamedTempFile::new().unwrap();
    f.write_all(text.as_bytes()).unwrap();
    f
}

#[test]
fn check_reports_rates_and_a_matching_dbc() {
    let mut log = session_log();
    log.push_str("this line is garbage\n");
    let f = write_tmp(&log);
    let out = bin()
        .args(["can", "check", "--file"])
        .arg(f.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "stdout:\n{stdout}\nstderr:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("DBC 3.4: matches"), "{stdout}");
    assert!(
        stdout.contains("note: 1 unparsable lines in the log"),
        "{stdout}"
    );
    let global = stdout
        .lines()
        .find(|l| l.starts_with("GLOBAL_RPT"))
        .unwrap();
    let rate: f64 = global.split_whitespace().nth(3).unwrap().parse().unwrap();
    assert!((29.0..31.5).contains(&rate), "{global}");
    let steer = stdout
        .lines()
        .find(|l| l.starts_with("STEERING_CMD"))
        .unwrap();
    assert!(steer.ends_with("(command)"), "{steer}");

    let out = bin()
        .args(["can", "check", "--json", "--file"])
        .arg(f.path())
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["dbc"]["verdict"], "matches");
    let comp = v["messages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["name"] == "COMPONENT_RPT")
        .unwrap();
    let hz = comp["rate_hz"].as_f64().unwrap();
    assert!((9.5..10.5).contains(&hz), "{hz}");
}

#[test]
fn check_fails_without_pacmod_traffic_or_with_a_wrong_dlc() {
    let f = write_tmp("(1.000000) can0 7E8#0102\n(1.100000) can0 7E8#0102\n");
    let out = bin()
        .args(["can", "check", "--file"])
        .arg(f.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("no PACMod traffic seen"), "{stderr}");

    // GLOBAL_RPT (0x10) with 7 data bytes everywhere
    let log: String = session_log()
        .lines()
        .map(|l| {
            if l.contains(" 010#") {
                format!("{}\n", &l[..l.len() - 2])
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    let f = write_tmp(&log);
    let out = bin()
        .args(["can", "check", "--file"])
        .arg(f.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("does not fit DBC 3.4") && stderr.contains("GLOBAL_RPT (0x10)"),
        "{stderr}"
    );
}

/// Issue 17, defect 3: a 29-bit id (J1939 traffic on the same bus) is
/// printed as candump writes it (0x18FEF100, not with the internal
/// extended-frame flag as 0x98FEF100), and a log that lacks only one report
/// (COMPONENT_RPT) says which report is missing instead of calling the
/// traffic a DBC mismatch.
#[test]
fn check_prints_29_bit_ids_and_names_a_missing_report() {
    let mut log: String = session_log()
        .lines()
        .filter(|l| !l.contains(" 020#"))
        .map(|l| format!("{l}\n"))
        .collect();
    log.push_str("(1700000000.100000) can0 18FEF100#0102030405060708\n");
    let f = write_tmp(&log);
    let out = bin()
        .args(["can", "check", "--file"])
        .arg(f.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stdout}");
    assert!(stdout.contains("0x18FEF100"), "{stdout}");
    assert!(!stdout.contains("98FEF100"), "{stdout}");
    assert!(
        stderr.contains("COMPONENT_RPT (0x20) never arrived"),
        "{stderr}"
    );
    assert!(!stderr.contains("does not fit"), "{stderr}");
    assert!(stderr.contains("missing"), "{stderr}");

    let out = bin()
        .args(["can", "check", "--json", "--file"])
        .arg(f.path())
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let other = &v["other_ids"][0];
    assert_eq!(other["id"], 0x18FE_F100u32, "{v}");
    assert_eq!(other["extended"], true, "{v}");
    assert_eq!(v["dbc"]["verdict"], "reports_missing", "{v}");
}

#[test]
fn decode_prints_the_golden_vector_and_counts_bad_lines() {
    let f = write_tmp(
        "(1436509052.249713) vcan0 12C#01FC180BB8000000\n\
         not a candump line\n\
         (1436509052.249800) vcan0 7E8#01\n\
         (1436509052.249900) vcan0 22C#01\n",
    );
    let out = bin()
        .args(["can", "decode", "--file"])
        .arg(f.path())
        .output()
        .unwrap();
    assert!(out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 2, "{stdout}");
    assert!(
        lines[0].starts_with("(1436509052.249713) vcan0 12C#01FC180BB8000000  STEERING_CMD {"),
        "{}",
        lines[0]
    );
    let json: serde_json::Value =
        serde_json::from_str(lines[0].split_once(" STEERING_CMD ").unwrap().1).unwrap();
    let cmd = &json["SteeringCmd"];
    assert_eq!(cmd["flags"]["enable"], true);
    assert!((cmd["position_rad"].as_f64().unwrap() + 1.0).abs() < 1e-9);
    assert!((cmd["rotation_rate_rad_s"].as_f64().unwrap() - 3.0).abs() < 1e-9);
    assert!(lines[1].contains("22C#01  MALFORMED"), "{}", lines[1]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("3 frames: 1 PACMod decoded, 1 malformed PACMod, 1 other, 1 bad lines"),
        "{stderr}"
    );
    assert!(
        stderr.contains(":2: Invalid timestamp (expected `(seconds.micros) iface ID#DATA`"),
        "{stderr}"
    );

    let out = bin()
        .args(["can", "decode", "--all", "--file"])
        .arg(f.path())
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).contains("7E8#01  (not PACMod)"));
}

#[test]
fn missing_log_and_bad_arguments_are_clear_errors() {
    let out = bin()
        .args(["can", "decode", "--file", "/nonexistent/x.log"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("cannot open candump log /nonexistent/x.log")
    );
    let out = bin().args(["can", "decode"]).output().unwrap();
    assert!(!out.status.success(), "a source is required");
    let out = bin()
        .args(["can", "check", "--file", "x", "--can", "can0"])
        .output()
        .unwrap();
    assert!(!out.status.success(), "--file and --can are exclusive");
    let out = bin()
        .args(["can", "check", "--dbc", "11", "--file", "x"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("unsupported PACMod DBC version"));
    let out = bin()
        .args(["pacmod-sim", "--can", "vcan0", "--fault", "1:bogus"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown fault \"bogus\""));
}
