//! The real-time HIL mode (issue 15) over real SocketCAN and DDS: `e2e-steer
//! hil --scenario tests/data/hil/realtime.yaml --can vcan0` starts an
//! unmodified `e2e-steer run --can vcan0` process, plays the PACMod on vcan0,
//! publishes the camera and the poses over DDS (loopback only: the VM has
//! nothing else) and scores what it observes. Ignored outside the VM;
//! `scripts/vm-tests.sh` runs it (part of `bash .ci/run`).
//!
//! It can fail: the shipped trained model must drive both directions of the
//! 60 m road from the frames the harness publishes (if the harness did not
//! feed the node's STEERING_CMD frames to the simulated actuator, or the
//! node steered from nothing, the car would leave its lane and the safety
//! driver take over); the scheduled driver torque (once the node has been
//! engaged for 3 s) must be exactly one intervention, cause steering, that the node detected on its own
//! (the harness sends no intervention: it only counts the node's
//! `/e2e_steer/interventions` messages) and logged; and the commands must
//! carry the frames' capture stamps (latency from them to STEERING_CMD on
//! the bus). A step of the VM's wall clock by an hour in the reverse leg
//! (the clock the node and the camera's stamps share; the harness steps it)
//! must neither disengage the node nor stop it steering; one an hour back
//! must make it stop for a restart (the second test).

use e2e_steer::can::socketcan::iface_is_up;
use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn bin() -> PathBuf {
    std::env::var_os("E2E_STEER_BIN")
        .map_or_else(|| env!("CARGO_BIN_EXE_e2e-steer").into(), PathBuf::from)
}

fn json(path: &std::path::Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `e2e-steer hil --scenario tests/data/hil/<scenario> --can vcan0` with
/// this binary as the node, outputs in `out`.
fn run_hil(scenario: &str, out: &std::path::Path) -> std::process::Output {
    Command::new(bin())
        .args(["hil", "--scenario"])
        .arg(repo().join("tests/data/hil").join(scenario))
        .args(["--can", "vcan0", "--quiet", "--out"])
        .arg(out)
        .arg("--node-bin")
        .arg(bin())
        .env("E2E_STEER_LOG", "info,rustdds=error,ros2_client=error")
        .output()
        .expect("start e2e-steer hil")
}

/// When the run's `wall_clock_step` faults started (harness clock, ns).
fn clock_steps(events: &[Value]) -> Vec<u64> {
    events
        .iter()
        .filter(|e| {
            e["event"] == "fault"
                && e["what"]
                    .as_str()
                    .is_some_and(|w| w.starts_with("wall_clock_step"))
        })
        .filter_map(|e| e["t_ns"].as_u64())
        .collect()
}

#[test]
#[ignore = "needs vcan and DDS on loopback: scripts/vm-tests.sh runs it in a qemu VM"]
fn the_node_process_drives_in_real_time_and_detects_the_driver_torque() {
    assert!(
        std::env::var_os("E2E_STEER_IN_VCAN_VM").is_some(),
        "run through scripts/vm-tests.sh"
    );
    assert!(iface_is_up("vcan0"), "vcan0 missing in the VM");
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("out");
    let t0 = std::time::Instant::now();
    let run = run_hil("realtime.yaml", &out);
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    let node_log = std::fs::read_to_string(out.join("node.log")).unwrap_or_default();
    println!("{stdout}\n(hil took {:.1} s)", t0.elapsed().as_secs_f64());
    assert!(
        run.status.success(),
        "hil failed:\n{stdout}\n{stderr}\nnode.log:\n{node_log}"
    );
    let timing = json(&out.join("timing.json"));
    println!("timing.json: {timing:#}");
    assert_eq!(
        timing["world_finished"], true,
        "the road was driven to its end"
    );
    assert_eq!(timing["node_died_during_run"], false);

    // what the node and the driver did (for a failure's diagnosis)
    let events = json(&out.join("events.json"));
    let events = events.as_array().expect("events");
    for e in events {
        if !matches!(
            e["event"].as_str(),
            Some("engage_request" | "steering_enabled")
        ) {
            println!("event {e}");
        }
    }
    for l in node_log
        .lines()
        .filter(|l| l.contains("engagement transition") || l.contains("WARN"))
    {
        println!("node.log: {l}");
    }
    let m = json(&out.join("metrics.json"));
    let total = &m["total"];
    for dir_name in ["forward", "reverse"] {
        let d = &m["by_direction"][dir_name];
        let dist = d["distance_m"].as_f64().unwrap_or(0.0);
        assert!(dist > 55.0, "{dir_name}: drove {dist} m");
        assert_eq!(
            d["takeovers"], 0,
            "{dir_name}: the safety driver had to take over: {d:#}"
        );
        let share = d["autonomous_share"].as_f64().unwrap_or(0.0);
        assert!(share > 0.3, "{dir_name}: autonomous {share}: {d:#}");
        let mae = d["lateral"]["mae_m"].as_f64().unwrap_or(9.0);
        assert!(mae < 0.5, "{dir_name}: lateral MAE {mae} m");
        let cmds = d["commands"].as_u64().unwrap_or(0);
        assert!(cmds > 5, "{dir_name}: {cmds} commands seen");
    }
    // exactly one intervention, the scripted torque, detected by the node
    assert_eq!(total["interventions"], 1, "{total:#}");
    assert_eq!(total["interventions_by_cause"]["steering"], 1, "{total:#}");
    let torque = events
        .iter()
        .find(|e| {
            e["event"] == "fault"
                && e["active"] == true
                && e["what"]
                    .as_str()
                    .is_some_and(|w| w.starts_with("driver_torque"))
        })
        .and_then(|e| e["t_ns"].as_u64())
        .expect("the scripted torque started (the node was engaged for 3 s)");
    let iv: Vec<&Value> = events
        .iter()
        .filter(|e| e["event"] == "intervention")
        .collect();
    assert_eq!(iv.len(), 1, "{iv:?}");
    let after_ms = (iv[0]["t_ns"].as_u64().unwrap_or(0) as f64 - torque as f64) * 1e-6;
    assert!(
        (0.0..1000.0).contains(&after_ms),
        "the intervention {after_ms} ms after the torque"
    );
    let log = std::fs::read_to_string(out.join("interventions.jsonl")).unwrap_or_default();
    assert_eq!(log.lines().count(), 1, "the node's intervention log: {log}");
    // the VM's wall clock stepped an hour forward under the whole node
    // (camera stamps on the same clock): it stays engaged and steering
    assert_eq!(timing["wall_clock_steps"], 1, "the wall clock was stepped");
    let step = *clock_steps(events)
        .first()
        .expect("the wall clock step came (the node was engaged for 3 s)");
    let off_after_step: Vec<&Value> = events
        .iter()
        .filter(|e| {
            let t = e["t_ns"].as_u64().unwrap_or(0);
            let off = e["event"] == "node_disengage"
                || (e["event"] == "steering_enabled" && e["enabled"] == false);
            off && t >= step && t < step + 3_000_000_000
        })
        .collect();
    assert!(
        off_after_step.is_empty(),
        "disengaged within 3 s of the wall clock step: {off_after_step:?}"
    );
    let start = events
        .iter()
        .find(|e| e["event"] == "leg_start")
        .and_then(|e| e["t_ns"].as_u64())
        .expect("leg start");
    let step_s = step.saturating_sub(start) as f64 * 1e-9;
    let frames = std::fs::read_to_string(out.join("frames.csv")).expect("frames.csv");
    let head: Vec<&str> = frames.lines().next().unwrap_or("").split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).expect(n);
    let (t_col, status_col, engaged_col) = (col("t_s"), col("status"), col("engaged"));
    let steered_after = frames
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|r| {
            let t = r[t_col].parse::<f64>().unwrap_or(0.0);
            t > step_s + 1.0 && r[status_col] == "used" && r[engaged_col] == "1"
        })
        .count();
    assert!(
        steered_after > 0,
        "no frame steered on, engaged, after the step at {step_s:.1} s"
    );
    // the commands carry the frames' stamps: latency capture -> STEERING_CMD
    let p50 = total["latency_ms"]["p50"].as_f64().expect("latency p50");
    assert!((1.0..2000.0).contains(&p50), "latency p50 {p50} ms");
    // the same files as --fast
    for f in [
        "frames.csv",
        "can_tx.log",
        "outputs.mcap",
        "node-params.yaml",
        "expert.csv",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
}

/// The VM's wall clock an hour back under the whole node, once it has
/// steered for 2 s (`tests/data/hil/realtime-clock-back.yaml`): the node's
/// best-effort camera subscription would receive nothing again in this
/// process, so it must see the step and stop for a restart
/// (`io.exit_on_wall_clock_step_back`): disengaged (ENABLE=0, the PACMod
/// reports steering disabled) within 2 s of the step, its run report
/// printed with the step counted, exit status 1.
#[test]
#[ignore = "needs vcan, DDS on loopback and root: scripts/vm-tests.sh runs it in a qemu VM"]
fn a_step_back_of_the_wall_clock_stops_the_node_for_a_restart() {
    assert!(
        std::env::var_os("E2E_STEER_IN_VCAN_VM").is_some(),
        "run through scripts/vm-tests.sh"
    );
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("out");
    let run = run_hil("realtime-clock-back.yaml", &out);
    let stderr = String::from_utf8_lossy(&run.stderr);
    let node_log = std::fs::read_to_string(out.join("node.log")).unwrap_or_default();
    for l in node_log
        .lines()
        .filter(|l| l.contains("engagement transition") || l.contains("ERROR"))
    {
        println!("node.log: {l}");
    }
    // the harness reports the node's exit
    assert!(!run.status.success(), "the run went on: {stderr}");
    assert!(
        stderr.contains("the node exited during the run"),
        "{stderr}\nnode.log:\n{node_log}"
    );
    assert!(
        node_log.contains("stopping: the wall clock stepped back"),
        "{node_log}"
    );
    assert!(node_log.contains("Requested(Shutdown)"), "{node_log}");
    let report = json(&out.join("node-report.json"));
    assert_eq!(report["wall_clock_steps_back"], 1, "{report:#}");
    let timing = json(&out.join("timing.json"));
    assert_eq!(timing["node_exit_code"], 1, "{timing:#}");
    // disengaged on the bus within 2 s of the step
    let events = json(&out.join("events.json"));
    let events = events.as_array().expect("events");
    let step = *clock_steps(events)
        .first()
        .expect("the step came (the node was engaged for 2 s)");
    let off = events
        .iter()
        .filter(|e| e["event"] == "steering_enabled" && e["enabled"] == false)
        .filter_map(|e| e["t_ns"].as_u64())
        .find(|&t| t >= step)
        .expect("steering disabled after the step");
    let after_ms = (off - step) as f64 * 1e-6;
    println!("steering disabled {after_ms:.0} ms after the wall clock stepped back");
    assert!(after_ms < 2000.0, "{after_ms} ms");
}
