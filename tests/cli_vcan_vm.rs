//! The CLI tools on a real SocketCAN interface: `pacmod-sim --can vcan0`
//! running standalone, `can check` / `can decode` listening to it, and the
//! clear errors for a quiet or missing interface. Ignored outside the VM;
//! `scripts/vm-tests.sh` runs it.

use e2e_steer::can::socketcan::iface_is_up;
use std::process::{Command, Stdio};

fn bin() -> Command {
    let mut c = Command::new(
        std::env::var_os("E2E_STEER_BIN").unwrap_or_else(|| env!("CARGO_BIN_EXE_e2e-steer").into()),
    );
    c.env("E2E_STEER_LOG", "warn");
    c
}

fn require_vcan() {
    assert!(
        std::env::var_os("E2E_STEER_IN_VCAN_VM").is_some(),
        "run through scripts/vm-tests.sh"
    );
    assert!(
        iface_is_up("vcan0") && iface_is_up("vcan1"),
        "vcan0 / vcan1 missing in the VM"
    );
}

#[test]
#[ignore = "needs vcan: scripts/vm-tests.sh runs it in a qemu VM"]
fn pacmod_sim_is_seen_by_can_check_and_can_decode() {
    require_vcan();
    let sim = bin()
        .args([
            "pacmod-sim",
            "--can",
            "vcan0",
            "--seconds",
            "3",
            "--fault",
            "1.5:system_fault",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(200));

    let out = bin()
        .args(["can", "check", "--can", "vcan0", "--seconds", "1", "--json"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "can check failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["dbc"]["verdict"], "matches");
    for m in v["messages"].as_array().unwrap() {
        let name = m["name"].as_str().unwrap();
        if name.ends_with("_CMD") {
            assert_eq!(m["count"], 0, "{name}: nobody commands here");
            continue;
        }
        let hz = m["rate_hz"].as_f64().unwrap_or(0.0);
        let want = if name == "COMPONENT_RPT" { 10.0 } else { 30.3 };
        assert!(
            (hz - want).abs() < 0.15 * want,
            "{name}: {hz} Hz, expected about {want}"
        );
    }

    // after 1.5 s the simulator reports SYSTEM_FAULT_ACTIVE
    let out = bin()
        .args(["can", "decode", "--can", "vcan0", "--seconds", "0.5"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    let global: Vec<&str> = stdout
        .lines()
        .filter(|l| l.contains("  GLOBAL_RPT "))
        .collect();
    assert!(global.len() >= 10, "{stdout}");
    assert!(
        global
            .last()
            .unwrap()
            .contains("\"system_fault_active\":true"),
        "{}",
        global.last().unwrap()
    );
    assert!(stdout
        .lines()
        .all(|l| l.starts_with('(') && l.contains(" vcan0 ")));

    let out = sim.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "pacmod-sim: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(summary["frames_out"].as_u64().unwrap() > 600, "{summary}");
    assert_eq!(summary["send_errors"], 0);
}

#[test]
#[ignore = "needs vcan: scripts/vm-tests.sh runs it in a qemu VM"]
fn quiet_or_missing_interfaces_exit_non_zero() {
    require_vcan();
    let out = bin()
        .args(["can", "check", "--can", "vcan1", "--seconds", "0.3"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("no PACMod traffic seen on interface vcan1")
    );
    for args in [
        &["can", "check", "--can", "nosuch0", "--seconds", "0.3"][..],
        &["pacmod-sim", "--can", "nosuch0", "--seconds", "0.3"][..],
        &["can", "decode", "--can", "nosuch0", "--seconds", "0.3"][..],
    ] {
        let out = bin().args(args).output().unwrap();
        assert!(!out.status.success(), "{args:?} succeeded");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.contains("cannot open CAN interface \"nosuch0\""),
            "{args:?}: {stderr}"
        );
    }
}
