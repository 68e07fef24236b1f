//! Issue 17, item 6: the soak. `e2e-steer run --sim-pacmod`
//! (`launch-configs/sim.yaml`) against a Cyclone DDS publisher of 1920x1208
//! JPEG frames at 30 Hz, engaged, with a simulated driver override every
//! minute (at 30 s, 90 s, ...) and a re-engage 5 s after each, for
//! `E2E_STEER_SOAK_S` seconds (default 120: CI's version; the run
//! is 3600). Prints: RSS at the start and the end, the end-to-end latency
//! p99 over the last 60 s at each minute (from `/diagnostics`), the
//! interventions recorded, and the gaps between STEERING_CMD frames on the
//! (in-process, tapped) bus.
//!
//! Asserted: every override that found the node engaged is recorded
//! exactly once (topic and log), and the disengages that were not an
//! override are printed with their cause (on a loaded machine a stall of
//! the process can trip the report watchdog: a correct disengage, but the
//! next override then finds the node disengaged); RSS
//! grows by less than 20 MiB from the 10 s mark to the end; the node exits
//! cleanly. The gaps over 40 ms are printed with their times; they are
//! asserted to be none only with `E2E_STEER_SOAK_STRICT=1` (the issue's
//! target; on a shared 2-core CI machine other jobs cause them too), which
//! also requires every override to find the node engaged. With
//! `E2E_STEER_SOAK_RT_PRIO=N` the node alone runs SCHED_FIFO N (`chrt`).
//!
//! DDS: `#[ignore]`d for a plain `cargo test`; `scripts/soak.sh` runs it in
//! a loopback-only network namespace.

mod dds_common;

use dds_common::{cyclone_peer, repo, require_loopback_only_netns};
use serde_json::Value;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const MS: i64 = 1_000_000;
const DOMAIN: &str = "29";

struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Proc {
    fn term(&mut self) {
        let pid = i32::try_from(self.0.id()).expect("pid");
        // SAFETY: kill(2) on our own child's pid.
        assert_eq!(unsafe { libc::kill(pid, libc::SIGTERM) }, 0);
    }
    fn wait(&mut self, timeout: Duration) -> i32 {
        let end = Instant::now() + timeout;
        loop {
            if let Some(st) = self.0.try_wait().expect("wait") {
                return st.code().unwrap_or(-1);
            }
            assert!(Instant::now() < end, "a child did not exit in {timeout:?}");
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

fn peer(args: &[String], stderr: &Path) -> (Proc, std::io::BufReader<std::process::ChildStdout>) {
    use std::io::BufRead;
    let mut child = Proc(
        cyclone_peer(args)
            .env("ROS_DOMAIN_ID", DOMAIN)
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(stderr).expect("stderr file"))
            .spawn()
            .expect("start cyclone_peer"),
    );
    let mut out = std::io::BufReader::new(child.0.stdout.take().expect("stdout"));
    let mut line = String::new();
    loop {
        line.clear();
        assert!(
            out.read_line(&mut line).expect("read") > 0,
            "peer exited before READY"
        );
        if line.trim() == "READY" {
            return (child, out);
        }
    }
}

/// With E2E_STEER_SOAK_KEEP set, the run's files are copied there at the end.
struct Keep(std::path::PathBuf);

impl Drop for Keep {
    fn drop(&mut self) {
        let Some(to) = std::env::var_os("E2E_STEER_SOAK_KEEP") else {
            return;
        };
        let to = std::path::PathBuf::from(to);
        let _ = std::fs::create_dir_all(&to);
        for e in std::fs::read_dir(&self.0).into_iter().flatten().flatten() {
            let _ = std::fs::copy(e.path(), to.join(e.file_name()));
        }
    }
}

fn rss_kib(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0)
}

fn jsonl(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

fn stamp_ns(h: &Value) -> i64 {
    h["stamp"]["sec"].as_i64().unwrap_or(0) * 1_000_000_000
        + h["stamp"]["nanosec"].as_i64().unwrap_or(0)
}

#[test]
#[ignore = "starts DDS: run in a loopback-only netns via scripts/soak.sh"]
fn soak() {
    require_loopback_only_netns("soak", "scripts/soak.sh");
    let soak_s: u64 = std::env::var("E2E_STEER_SOAK_S")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(120);
    let strict = std::env::var_os("E2E_STEER_SOAK_STRICT").is_some_and(|v| v == "1");
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let _keep = Keep(d.to_path_buf());
    // sim.yaml with the model path made absolute and the log in `dir`
    let text = std::fs::read_to_string(repo().join("launch-configs/sim.yaml")).expect("sim.yaml");
    let mut doc: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).expect("YAML");
    let p = &mut doc["e2e_steer"]["ros__parameters"];
    let model = repo()
        .join("launch-configs")
        .join(p["model"]["path"].as_str().expect("model.path"));
    p["model"]["path"] = model.display().to_string().into();
    let ilog = d.join("interventions.jsonl");
    p["io"]["intervention_log"] = ilog.display().to_string().into();
    let params = d.join("params.yaml");
    std::fs::write(&params, serde_yaml_ng::to_string(&doc).expect("YAML")).expect("write");

    let node_log = d.join("node.log");
    // E2E_STEER_SOAK_RT_PRIO=N: the node alone SCHED_FIFO N, as the unit's
    // `CPUSchedulingPolicy=fifo` would run it; the Cyclone peers (the
    // camera and the observer) stay ordinary processes, as a camera driver
    // and a logger on the car would be.
    let rt_prio = std::env::var("E2E_STEER_SOAK_RT_PRIO").ok();
    let mut cmd = match &rt_prio {
        Some(prio) => {
            let mut c = Command::new("chrt");
            c.args(["-f", prio.as_str()])
                .arg(env!("CARGO_BIN_EXE_e2e-steer"));
            c
        }
        None => Command::new(env!("CARGO_BIN_EXE_e2e-steer")),
    };
    println!(
        "node: {}",
        rt_prio
            .as_ref()
            .map_or("SCHED_OTHER (inherited)".to_string(), |p| format!(
                "SCHED_FIFO {p} (chrt)"
            ))
    );
    let mut node = Proc(
        cmd.args(["run", "--params"])
            .arg(&params)
            .arg("--sim-pacmod")
            .env("ROS_DOMAIN_ID", DOMAIN)
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            .env("NO_COLOR", "1")
            .env_remove("E2E_STEER_LOG")
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&node_log).expect("log"))
            .spawn()
            .expect("start e2e-steer run"),
    );
    let end = Instant::now() + Duration::from_secs(60);
    while !std::fs::read_to_string(&node_log)
        .unwrap_or_default()
        .contains("e2e_steer running")
    {
        assert!(Instant::now() < end, "node not running after 60 s");
        assert!(node.0.try_wait().expect("wait").is_none(), "node exited");
        std::thread::sleep(Duration::from_millis(50));
    }
    let pid = node.0.id();
    let got = d.join("got.jsonl");
    let (mut sub, _so) = peer(
        &[
            "subscribe".into(),
            "--out".into(),
            got.display().to_string(),
            "--duration".into(),
            (soak_s + 120).to_string(),
            "--wait-publishers".into(),
            "60".into(),
            "--topic".into(),
            "/pacmod/can_tx=can_msgs/msg/Frame".into(),
        ],
        &d.join("sub.err"),
    );
    let mut args: Vec<String> = [
        "publish",
        "--synthetic",
        "1920x1208",
        "--noise",
        "8",
        "--rate",
        "30",
        "--wait-subscribers",
        "60",
        "--engage-at",
        "1.0:true",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.push("--duration".into());
    args.push(soak_s.to_string());
    let mut overrides = Vec::new();
    let mut t = 30;
    while t + 10 < soak_s {
        overrides.push(t);
        args.push("--torque-at".into());
        args.push(format!("{t}:4.0"));
        // re-engage after it, and again 10 s before the next one (in case
        // a watchdog disengaged the node meanwhile)
        args.push("--engage-at".into());
        args.push(format!("{}:true", t + 5));
        if t + 50 < soak_s {
            args.push("--engage-at".into());
            args.push(format!("{}:true", t + 50));
        }
        t += 60;
    }
    let manifest = d.join("sent.jsonl");
    args.push("--manifest".into());
    args.push(manifest.display().to_string());
    let (mut publ, _po) = peer(&args, &d.join("pub.err"));
    let t0 = Instant::now();
    let mut rss = Vec::new(); // (s, KiB)
    while publ.0.try_wait().expect("wait").is_none() {
        let s = t0.elapsed().as_secs();
        if rss.last().is_none_or(|&(last, _)| s >= last + 10) {
            rss.push((s, rss_kib(pid)));
        }
        assert!(
            t0.elapsed() < Duration::from_secs(soak_s + 120),
            "publisher did not finish"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    rss.push((t0.elapsed().as_secs(), rss_kib(pid)));
    std::thread::sleep(Duration::from_millis(1500));
    node.term();
    assert_eq!(node.wait(Duration::from_secs(30)), 0, "node exit status");
    let mut report = String::new();
    if let Some(mut out) = node.0.stdout.take() {
        use std::io::Read;
        let _ = out.read_to_string(&mut report);
    }
    let report: Value = serde_json::from_str(report.trim()).unwrap_or(Value::Null);
    sub.term();
    let _ = sub.wait(Duration::from_secs(20));

    let got = jsonl(&got);
    let steer: Vec<(i64, bool)> = got
        .iter()
        .filter(|g| g["topic"] == "/pacmod/can_tx" && g["msg"]["id"] == 0x12C)
        .map(|g| {
            let b0 = g["msg"]["data"]["bytes"][0].as_i64().unwrap_or(0);
            (stamp_ns(&g["msg"]["header"]), b0 & 1 == 1)
        })
        .collect();
    assert!(
        steer.len() as u64 > soak_s * 25,
        "{} STEERING_CMD frames in {soak_s} s",
        steer.len()
    );
    let t_first = steer.first().map_or(0, |s| s.0);
    let gaps: Vec<(f64, f64)> = steer
        .windows(2)
        .filter(|w| w[1].0 - w[0].0 > 40 * MS)
        .map(|w| {
            (
                (w[0].0 - t_first) as f64 * 1e-9,
                (w[1].0 - w[0].0) as f64 * 1e-6,
            )
        })
        .collect();
    let max_gap = steer.windows(2).map(|w| w[1].0 - w[0].0).max().unwrap_or(0) as f64 * 1e-6;
    let p99: Vec<String> = got
        .iter()
        .filter(|g| g["topic"] == "/diagnostics")
        .filter_map(|g| {
            let v = g["msg"]["status"][0]["values"].as_array()?;
            let p = v
                .iter()
                .find(|kv| kv["key"] == "end_to_end_latency_p99_ms_60s")?;
            Some((
                stamp_ns(&g["msg"]["header"]),
                p["value"].as_str()?.to_string(),
            ))
        })
        .collect::<Vec<_>>()
        .chunks(60)
        .filter_map(|c| c.last().map(|(_, v)| v.clone()))
        .collect();
    let interventions = got
        .iter()
        .filter(|g| g["topic"] == "/e2e_steer/interventions")
        .count();
    let logged = jsonl(&ilog).len();
    println!("soak: {soak_s} s, {} STEERING_CMD frames", steer.len());
    println!("RSS KiB every 10 s: {rss:?}");
    println!("end-to-end latency p99 ms over the last 60 s, per minute: {p99:?}");
    println!(
        "overrides at {overrides:?} s: {interventions} on /e2e_steer/interventions, {logged} in the log"
    );
    println!("STEERING_CMD gaps over 40 ms (s from the first frame, ms): {gaps:?}; max gap {max_gap:.1} ms");
    println!(
        "control loop: {} deadlines, woke at most {} ms late, {} more than 5 ms late \
         (a gap over 40 ms needs a wake-up more than 7 ms late)",
        report["control_deadlines"], report["control_late_max_ms"], report["control_late_over_5ms"]
    );
    for w in steer.windows(2).filter(|w| w[1].0 - w[0].0 > 40 * MS) {
        println!(
            "  gap from unix ns {} to {} (ENABLE {} -> {})",
            w[0].0, w[1].0, w[0].1, w[1].1
        );
    }
    // every override that found the node engaged is recorded exactly once
    let torque_ns: Vec<i64> = jsonl(&manifest)
        .iter()
        .filter(|m| m["topic"] == "/pacmod_sim/driver_torque")
        .filter_map(|m| m["send_unix_ns"].as_i64())
        .collect();
    assert_eq!(torque_ns.len(), overrides.len(), "overrides sent");
    let engaged_at = |t: i64| steer.iter().rev().find(|s| s.0 < t).is_some_and(|s| s.1);
    let expected = torque_ns.iter().filter(|&&t| engaged_at(t)).count();
    let log = std::fs::read_to_string(&node_log).unwrap_or_default();
    let other_disengages: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("engagement transition from=Engaged") && !l.contains("Intervention"))
        .collect();
    println!(
        "{expected} of {} overrides found the node engaged; disengages other than by an override: {}",
        overrides.len(),
        other_disengages.len()
    );
    for l in &other_disengages {
        println!("  {l}");
    }
    assert_eq!(interventions, expected, "interventions on the topic");
    assert_eq!(logged, expected, "interventions in the log");
    if strict {
        assert_eq!(
            expected,
            overrides.len(),
            "overrides that found the node disengaged"
        );
    }
    let start = rss.iter().find(|(s, _)| *s >= 10).map_or(0, |r| r.1);
    let last = rss.last().map_or(0, |r| r.1);
    assert!(start > 0 && last > 0, "RSS not read: {rss:?}");
    assert!(
        last < start + 20 * 1024,
        "RSS grew from {start} to {last} KiB"
    );
    if strict {
        assert!(gaps.is_empty(), "gaps over 40 ms: {gaps:?}");
    }
}
