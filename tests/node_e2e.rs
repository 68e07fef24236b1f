//! The live node end to end (issue 4, "Must show"): `e2e-steer run
//! --sim-pacmod` (the built binary, the sim parameters of
//! `launch-configs/sim.yaml`) against Eclipse Cyclone DDS peers
//! (`tools/cyclone_peer.py`, PyPI `cyclonedds`):
//!
//! - a publisher sends real `sensor_msgs/CompressedImage` JPEG frames
//!   (`tests/data/frames/*.jpg`) and `geometry_msgs/PoseStamped` poses at
//!   30 Hz, bursts of frames with stale stamps, two engage requests, one
//!   simulated driver torque on `/pacmod_sim/driver_torque`, and then stops
//!   the camera (poses go on);
//! - a subscriber records `/e2e_steer/steering_cmd`, `/diagnostics` and
//!   `/e2e_steer/interventions`.
//!
//! Checked: commands follow the frames (every command carries the stamp of a
//! fresh frame that was sent, none a stale one, at most one per frame, in
//! order, the same image gives the same model angle, a plausible count for
//! the inference rate), stale frames are dropped and counted (diagnostics
//! `dropped_stale` against the bursts sent, and the slot's accounting adds
//! up), stopping the camera disengages within the configured camera timeout
//! (the node's log, `/diagnostics`, and `steering_cmd` stops), and the torque
//! gives exactly one `/e2e_steer/interventions` message and one line in the
//! intervention log, with the pose that was sent.
//!
//! Timing: a loaded 2-core CI machine runs this on a debug build, so the
//! assertions are on causality and counts with margins; the measured delays
//! are printed.
//!
//! DDS: like `tests/ros_interop.rs` the test is `#[ignore]`d for a plain
//! `cargo test` and run by `scripts/node-e2e.sh` inside a network namespace
//! that has only `lo`; outside one it fails before starting anything. Without
//! Python (`E2E_STEER_PYTHON`) it fails too.

mod dds_common;

use dds_common::{cyclone_peer, repo, require_loopback_only_netns};
use serde_json::Value;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Publisher timeline, seconds after its first frame.
const RATE_HZ: f64 = 30.0;
const ENGAGE_1_S: f64 = 1.5;
const TORQUE_S: f64 = 3.0;
const TORQUE_RAW: f64 = 4.0;
const ENGAGE_2_S: f64 = 5.0;
const CAMERA_STOP_S: f64 = 7.38;
const DURATION_S: f64 = 9.5;
/// Every STALE_EVERY frames, the last STALE_RUN are stamped STALE_AGE_MS in
/// the past: a 67 ms burst, shorter than an inference period at 12 Hz, so a
/// burst costs at most one estimate (a longer one can cost two in a row and,
/// on a loaded machine, trip the 250 ms setpoint timeout); the inference
/// loop meets about 4 in 5 bursts (16 frames is no multiple of its period).
const STALE_EVERY: usize = 16;
const STALE_RUN: usize = 2;
const STALE_AGE_MS: f64 = 500.0;
/// Pose speed of the publisher's straight line (its default), m/s.
const POSE_SPEED_M_S: f64 = 8.0;
const DOMAIN: &str = "23";
/// The camera's frames: two sample JPEGs, and the third re-encoded by OpenCV
/// with a restart marker per MCU row (so the node decodes only the band of
/// rows around the crop for it; `tools/cv2_encode_jpeg.py`).
fn frame_files(dir: &Path) -> Vec<PathBuf> {
    let frames = repo().join("tests/data/frames");
    let rst = dir.join("right_curve_rst.jpg");
    let python = std::env::var("E2E_STEER_PYTHON").expect("E2E_STEER_PYTHON");
    let st = Command::new(python)
        .arg(repo().join("tools/cv2_encode_jpeg.py"))
        .arg(frames.join("right_curve.jpg"))
        .arg(&rst)
        .args(["--restart-interval", "120"])
        .status()
        .expect("run cv2_encode_jpeg.py");
    assert!(st.success(), "cv2_encode_jpeg.py failed");
    vec![
        frames.join("straight.jpg"),
        frames.join("left_curve.jpg"),
        rst,
    ]
}

fn name(path: &Path) -> String {
    path.file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
}
const CROP_TOPIC: &str = "/e2e_steer/cropped_image";
const MS: i64 = 1_000_000;
/// Setpoint and stall timeouts of the test (see `params_file`), ms.
const LOADED_TIMEOUT_MS: u64 = 400;

fn guard() {
    require_loopback_only_netns("node_e2e", "scripts/node-e2e.sh");
}

#[test]
fn node_e2e_refuses_to_run_on_a_host_network() {
    // The guard itself: on a machine with more than `lo` it must panic.
    let ifaces = std::fs::read_dir("/sys/class/net")
        .map(|d| d.count())
        .unwrap_or(0);
    if ifaces > 1 {
        assert!(std::panic::catch_unwind(guard).is_err());
    } else {
        guard();
    }
}

/// A child process, killed on drop (a failing assertion never leaves it).
struct Proc {
    child: Child,
    name: &'static str,
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Proc {
    fn peer(name: &'static str, args: &[String], stderr: &Path) -> Proc {
        let child = cyclone_peer(args)
            .env("ROS_DOMAIN_ID", DOMAIN)
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(stderr).expect("peer stderr file"))
            .spawn()
            .expect("start tools/cyclone_peer.py");
        Proc { child, name }
    }

    /// Reads stdout until `READY`; returns the remaining reader.
    fn wait_ready(&mut self) -> BufReader<std::process::ChildStdout> {
        let mut out = BufReader::new(self.child.stdout.take().expect("stdout"));
        let mut line = String::new();
        loop {
            line.clear();
            let n = out.read_line(&mut line).expect("read peer stdout");
            assert!(n > 0, "{} exited before READY", self.name);
            if line.trim() == "READY" {
                return out;
            }
        }
    }

    fn terminate(&self) {
        let pid = i32::try_from(self.child.id()).expect("pid");
        // SAFETY: kill(2) on our own child's pid, no memory involved.
        let rc = unsafe { libc::kill(pid, libc::SIGTERM) };
        assert_eq!(rc, 0, "SIGTERM to {}", self.name);
    }

    fn wait_exit(&mut self, timeout: Duration) -> i32 {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(st) = self.child.try_wait().expect("wait") {
                return st.code().unwrap_or(-1);
            }
            assert!(
                Instant::now() < deadline,
                "{} did not finish in {timeout:?}",
                self.name
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

fn read_jsonl(path: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{}: {e}: {l}", path.display())))
        .collect()
}

fn stamp_ns(header: &Value) -> i64 {
    header["stamp"]["sec"].as_i64().expect("sec") * 1_000_000_000
        + header["stamp"]["nanosec"].as_i64().expect("nanosec")
}

fn i64_of(v: &Value) -> i64 {
    v.as_i64().unwrap_or_else(|| panic!("not an integer: {v}"))
}

fn f64_of(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// Writes the test's parameters: `launch-configs/sim.yaml` with the model
/// path made absolute, the intervention log in `dir`, and (for a loaded
/// 2-core CI machine running a debug build, where inference p99 reaches
/// 90 ms) the PACMod setpoint timeout and the inference stall timeout at
/// 400 ms instead of 250 / 300 ms. The camera timeout, which the test
/// checks, stays as configured, so it is the first watchdog to trip when
/// the camera stops.
fn params_file(dir: &Path) -> (PathBuf, PathBuf) {
    let sim = repo().join("launch-configs/sim.yaml");
    let text = std::fs::read_to_string(&sim).expect("launch-configs/sim.yaml");
    let mut doc: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).expect("sim.yaml is YAML");
    let p = &mut doc["e2e_steer"]["ros__parameters"];
    let model = p["model"]["path"]
        .as_str()
        .expect("sim.yaml: model.path")
        .to_string();
    let model = repo().join("launch-configs").join(model);
    assert!(model.exists(), "model {} missing", model.display());
    p["model"]["path"] = serde_yaml_ng::Value::String(model.display().to_string());
    let log = dir.join("interventions.jsonl");
    p["io"]["intervention_log"] = serde_yaml_ng::Value::String(log.display().to_string());
    p["node"]["stall_timeout_ms"] = serde_yaml_ng::Value::Number(LOADED_TIMEOUT_MS.into());
    p["io"]["publish_cropped_image"] = serde_yaml_ng::Value::Bool(true);
    // idle CPUs poll while the node runs (checked below where the device is)
    p["io"]["cpu_dma_latency_us"] = serde_yaml_ng::Value::Number(0.into());
    if p.get("pacmod").is_none() {
        p["pacmod"] = serde_yaml_ng::Value::Mapping(Default::default());
    }
    p["pacmod"]["setpoint_timeout_ms"] = serde_yaml_ng::Value::Number(LOADED_TIMEOUT_MS.into());
    let out = dir.join("params.yaml");
    std::fs::write(&out, serde_yaml_ng::to_string(&doc).expect("YAML")).expect("write params");
    (out, log)
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Unix ns of a tracing timestamp `2026-12-14T22:31:13.195203Z`.
fn parse_log_time(ts: &str) -> Option<i64> {
    let ts = ts.strip_suffix('Z')?;
    let (date, time) = ts.split_once('T')?;
    let mut d = date.split('-').map(|v| v.parse::<i64>());
    let (y, mo, da) = (d.next()?.ok()?, d.next()?.ok()?, d.next()?.ok()?);
    let (hms, frac) = time.split_once('.').unwrap_or((time, "0"));
    let mut t = hms.split(':').map(|v| v.parse::<i64>());
    let (h, mi, s) = (t.next()?.ok()?, t.next()?.ok()?, t.next()?.ok()?);
    let frac_ns = format!("{frac:0<9}")[..9].parse::<i64>().ok()?;
    let secs = days_from_civil(y, mo, da) * 86_400 + h * 3600 + mi * 60 + s;
    Some(secs * 1_000_000_000 + frac_ns)
}

/// The node's stderr log without ANSI colours, as (unix ns, line).
fn log_lines(path: &Path) -> Vec<(i64, String)> {
    let raw = std::fs::read_to_string(path).expect("node log");
    let mut out = Vec::new();
    for line in raw.lines() {
        let mut clean = String::with_capacity(line.len());
        let mut chars = line.chars();
        while let Some(c) = chars.next() {
            if c == '\u{1b}' {
                for c2 in chars.by_ref() {
                    if c2.is_ascii_alphabetic() {
                        break;
                    }
                }
            } else {
                clean.push(c);
            }
        }
        if let Some(t) = clean.split_whitespace().next().and_then(parse_log_time) {
            out.push((t, clean));
        }
    }
    out
}

fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// With NODE_E2E_KEEP set, copies the run's files (params, node log,
/// manifests, recordings) to that directory when the test ends, passed or not.
struct Keep(PathBuf);

impl Drop for Keep {
    fn drop(&mut self) {
        let Some(to) = std::env::var_os("NODE_E2E_KEEP") else {
            return;
        };
        let to = PathBuf::from(to);
        let _ = std::fs::create_dir_all(&to);
        if let Ok(entries) = std::fs::read_dir(&self.0) {
            for e in entries.flatten() {
                let _ = std::fs::copy(e.path(), to.join(e.file_name()));
            }
        }
        eprintln!("node_e2e: files kept in {}", to.display());
    }
}

struct Frame {
    stamp_ns: i64,
    send_ns: i64,
    stale: bool,
    k: usize,
    i: usize,
}

struct Cmd {
    stamp_ns: i64,
    recv_ns: i64,
    seq: i64,
    engaged: bool,
    model_angle_rad: f64,
}

struct Diag {
    stamp_ns: i64,
    v: HashMap<String, String>,
}

impl Diag {
    fn n(&self, key: &str) -> i64 {
        self.v
            .get(key)
            .unwrap_or_else(|| panic!("diagnostics without {key}"))
            .parse()
            .unwrap_or_else(|e| panic!("diagnostics {key}: {e}"))
    }
    fn state(&self) -> &str {
        self.v.get("engagement_state").expect("engagement_state")
    }
}

#[test]
#[ignore = "starts DDS: run in a loopback-only netns via scripts/node-e2e.sh"]
fn live_node_steers_on_frames_drops_stale_disengages_on_camera_stop_and_logs_one_intervention() {
    guard();
    let t_start = Instant::now();
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let _keep = Keep(dir.path().to_path_buf());
    let (params_path, ilog) = params_file(d);
    let params = e2e_steer::config::Params::from_file(&params_path).expect("params file valid");
    let camera_timeout_ns = params.node.camera_timeout_ns() as i64;
    let max_age_ns = params.node.max_frame_age_ns() as i64;
    let infer_hz = params.node.inference_rate_hz;
    assert_eq!(params.pacmod.setpoint_timeout_ms, LOADED_TIMEOUT_MS);
    assert!(camera_timeout_ns < params.node.stall_timeout_ns() as i64);
    assert!(
        (STALE_AGE_MS * 1e6) as i64 > 2 * max_age_ns,
        "stale frames must be clearly older than node.max_frame_age_ms"
    );

    // The node.
    let cpu_latency_dev = std::path::Path::new(e2e_steer::live::cpu_latency::DEVICE);
    let cpu_latency_before = e2e_steer::live::cpu_latency::current_limit_us(cpu_latency_dev).ok();
    let node_log = d.join("node.log");
    let node_child = Command::new(env!("CARGO_BIN_EXE_e2e-steer"))
        .args(["run", "--params"])
        .arg(&params_path)
        .arg("--sim-pacmod")
        .env("ROS_DOMAIN_ID", DOMAIN)
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("NO_COLOR", "1")
        .env_remove("E2E_STEER_LOG")
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(&node_log).expect("node log file"))
        .spawn()
        .expect("start e2e-steer run");
    let mut node = Proc {
        child: node_child,
        name: "e2e-steer run",
    };
    let deadline = Instant::now() + Duration::from_secs(60);
    while !std::fs::read_to_string(&node_log)
        .unwrap_or_default()
        .contains("e2e_steer running")
    {
        if let Some(st) = node.child.try_wait().expect("wait node") {
            panic!(
                "e2e-steer run exited ({st}) before running:\n{}",
                tail(&node_log, 30)
            );
        }
        assert!(
            Instant::now() < deadline,
            "node not running after 60 s:\n{}",
            tail(&node_log, 30)
        );
        std::thread::sleep(Duration::from_millis(50));
    }

    // io.cpu_dma_latency_us: 0 is held while the node runs (here as root;
    // without the device, the node only warns).
    if cpu_latency_before.is_some() {
        let held = e2e_steer::live::cpu_latency::current_limit_us(cpu_latency_dev);
        assert_eq!(held.ok(), Some(0), "{}", tail(&node_log, 30));
    }

    // The subscriber: READY once every reader matched the node's writers.
    let got = d.join("got.jsonl");
    let mut sub = Proc::peer(
        "cyclone_peer subscribe",
        &[
            "subscribe".into(),
            "--out".into(),
            got.display().to_string(),
            "--duration".into(),
            "300".into(),
            "--wait-publishers".into(),
            "60".into(),
            "--topic".into(),
            format!("{CROP_TOPIC}=sensor_msgs/msg/Image"),
            "--best-effort".into(),
        ],
        &d.join("sub.err"),
    );
    let _sub_out = sub.wait_ready();

    // The publisher: starts once the node's readers matched its writers.
    let sent_path = d.join("sent.jsonl");
    let frame_paths = frame_files(d);
    let images: Vec<String> = frame_paths
        .iter()
        .map(|f| f.display().to_string())
        .collect();
    let mut pub_args: Vec<String> = vec!["publish".into(), "--images".into()];
    pub_args.extend(images);
    for a in [
        "--rate".to_string(),
        RATE_HZ.to_string(),
        "--duration".into(),
        DURATION_S.to_string(),
        "--engage-at".into(),
        format!("{ENGAGE_1_S}:true"),
        "--engage-at".into(),
        format!("{ENGAGE_2_S}:true"),
        "--torque-at".into(),
        format!("{TORQUE_S}:{TORQUE_RAW}"),
        "--stale-every".into(),
        STALE_EVERY.to_string(),
        "--stale-run".into(),
        STALE_RUN.to_string(),
        "--stale-age-ms".into(),
        STALE_AGE_MS.to_string(),
        "--camera-stop-after".into(),
        CAMERA_STOP_S.to_string(),
        "--pose-speed".into(),
        POSE_SPEED_M_S.to_string(),
        "--wait-subscribers".into(),
        "60".into(),
        "--manifest".into(),
        sent_path.display().to_string(),
    ] {
        pub_args.push(a);
    }
    let mut publ = Proc::peer("cyclone_peer publish", &pub_args, &d.join("pub.err"));
    let mut pub_out = publ.wait_ready();
    let rc = publ.wait_exit(Duration::from_secs(DURATION_S as u64 + 60));
    assert_eq!(rc, 0, "publisher failed:\n{}", tail(&d.join("pub.err"), 20));
    let mut summary = String::new();
    pub_out.read_line(&mut summary).expect("publisher summary");
    let summary: Value = serde_json::from_str(summary.trim()).expect("publisher summary JSON");

    // Sent: frames, poses, engage and torque times.
    let sent = read_jsonl(&sent_path);
    let cam_topic = params.io.camera_topic.as_str();
    let frames: Vec<Frame> = sent
        .iter()
        .filter(|s| s["topic"] == cam_topic)
        .map(|s| Frame {
            stamp_ns: i64_of(&s["stamp_ns"]),
            send_ns: i64_of(&s["send_unix_ns"]),
            stale: s["stale"].as_bool().expect("stale"),
            k: i64_of(&s["k"]) as usize,
            i: i64_of(&s["i"]) as usize,
        })
        .collect();
    let poses: Vec<(i64, f64)> = sent
        .iter()
        .filter(|s| s["topic"] == params.io.pose_topic.as_str())
        .map(|s| (i64_of(&s["stamp_ns"]), f64_of(&s["x"])))
        .collect();
    let send_of = |topic: &str, nth: usize| -> i64 {
        let v: Vec<i64> = sent
            .iter()
            .filter(|s| s["topic"] == topic)
            .map(|s| i64_of(&s["send_unix_ns"]))
            .collect();
        *v.get(nth)
            .unwrap_or_else(|| panic!("manifest: no {topic} #{nth}"))
    };
    let engage_1_ns = send_of(params.io.engage_topic.as_str(), 0);
    let engage_2_ns = send_of(params.io.engage_topic.as_str(), 1);
    let torque_ns = send_of("/pacmod_sim/driver_torque", 0);
    let stale_sent = frames.iter().filter(|f| f.stale).count();
    let bursts: HashSet<usize> = frames
        .iter()
        .filter(|f| f.stale)
        .map(|f| f.i / STALE_EVERY)
        .collect();
    assert_eq!(i64_of(&summary["frames_sent"]) as usize, frames.len());
    assert_eq!(i64_of(&summary["stale_sent"]) as usize, stale_sent);
    assert!(
        !frames.last().expect("frames sent").stale,
        "the camera must stop on fresh frames"
    );
    let first_send = frames[0].send_ns;
    let last_send = frames.last().expect("frames").send_ns;
    let fresh: HashMap<i64, &Frame> = frames
        .iter()
        .filter(|f| !f.stale)
        .map(|f| (f.stamp_ns, f))
        .collect();
    let stale_stamps: HashSet<i64> = frames
        .iter()
        .filter(|f| f.stale)
        .map(|f| f.stamp_ns)
        .collect();

    // Let diagnostics after the camera stop arrive, then stop the node
    // (SIGTERM: orderly shutdown, report on stdout) and the subscriber.
    let diag_after = last_send + camera_timeout_ns + 1_500 * MS;
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let n = std::fs::read_to_string(&got)
            .unwrap_or_default()
            .lines()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .filter(|v| v["topic"] == "/diagnostics" && stamp_ns(&v["msg"]["header"]) > diag_after)
            .count();
        if n >= 1 {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "no /diagnostics 1.5 s after the camera stop"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    node.terminate();
    let rc = node.wait_exit(Duration::from_secs(30));
    assert_eq!(rc, 0, "e2e-steer run exit status:\n{}", tail(&node_log, 30));
    if let Some(before) = cpu_latency_before {
        let after = e2e_steer::live::cpu_latency::current_limit_us(cpu_latency_dev).ok();
        assert_eq!(
            after,
            Some(before),
            "the CPU latency request outlived the node"
        );
    }
    let mut report = String::new();
    node.child
        .stdout
        .take()
        .expect("node stdout")
        .read_to_string(&mut report)
        .expect("read the run report");
    let report: Value = serde_json::from_str(report.trim())
        .unwrap_or_else(|e| panic!("run report {report:?}: {e}"));
    std::thread::sleep(Duration::from_millis(300));
    sub.terminate();
    assert_eq!(
        sub.wait_exit(Duration::from_secs(20)),
        0,
        "subscriber failed"
    );
    let got = read_jsonl(&got);
    let logs = log_lines(&node_log);
    // The node decoded the restart-marker frame by its band, and said so
    // once (and once that the sample JPEGs have no markers).
    for (what, say) in [
        (
            "with",
            "camera JPEGs carry restart markers: decoding only rows 496..880",
        ),
        ("without", "camera JPEGs carry no restart markers"),
    ] {
        let n = logs.iter().filter(|(_, l)| l.contains(say)).count();
        assert_eq!(n, 1, "log lines for JPEGs {what} restart markers");
    }

    // ---------------------------------------------------------- commands
    let cmds: Vec<Cmd> = got
        .iter()
        .filter(|g| g["topic"] == "/e2e_steer/steering_cmd")
        .map(|g| Cmd {
            stamp_ns: stamp_ns(&g["msg"]["header"]),
            recv_ns: i64_of(&g["recv_unix_ns"]),
            seq: i64_of(&g["msg"]["sequence"]),
            engaged: g["msg"]["engaged"].as_bool().expect("engaged"),
            model_angle_rad: f64_of(&g["msg"]["model_angle_rad"]),
        })
        .collect();
    assert!(!cmds.is_empty(), "no /e2e_steer/steering_cmd received");
    for g in got
        .iter()
        .filter(|g| g["topic"] == "/e2e_steer/steering_cmd")
    {
        assert_eq!(
            g["msg"]["header"]["frame_id"], "interfacea_link2",
            "steering_cmd carries the camera frame's frame_id"
        );
    }
    for (n, c) in cmds.iter().enumerate() {
        assert_eq!(
            c.seq,
            n as i64 + 1,
            "steering_cmd sequence: every command received, in order"
        );
        assert!(
            !stale_stamps.contains(&c.stamp_ns),
            "command #{} steered on a stale frame",
            c.seq
        );
        let f = fresh.get(&c.stamp_ns).unwrap_or_else(|| {
            panic!(
                "command #{} stamp {} is no frame that was sent",
                c.seq, c.stamp_ns
            )
        });
        assert!(
            c.recv_ns > f.send_ns,
            "command #{} received before its frame was sent",
            c.seq
        );
    }
    for w in cmds.windows(2) {
        assert!(
            w[1].stamp_ns > w[0].stamp_ns,
            "commands follow newer frames, one per frame at most"
        );
    }
    let mut angle_of: BTreeMap<usize, f64> = BTreeMap::new();
    for c in &cmds {
        let k = fresh[&c.stamp_ns].k;
        let a = *angle_of.entry(k).or_insert(c.model_angle_rad);
        assert!(
            (a - c.model_angle_rad).abs() <= 1e-9,
            "image {} gave model angles {a} and {}",
            name(&frame_paths[k]),
            c.model_angle_rad
        );
    }
    check_cropped_images(&got, &fresh, d, &frame_paths);
    let distinct: HashSet<u64> = angle_of.values().map(|a| a.to_bits()).collect();
    assert!(
        distinct.len() >= 2,
        "the model angle does not depend on the image: {angle_of:?}"
    );
    let span_s = (last_send - first_send) as f64 * 1e-9;
    let expected = span_s * infer_hz;
    let n_cmds = cmds.len() as f64;
    assert!(
        n_cmds <= expected + 3.0,
        "{n_cmds} commands in {span_s:.2} s of camera: more than {infer_hz} Hz"
    );
    assert!(
        n_cmds >= 0.4 * expected,
        "{n_cmds} commands in {span_s:.2} s of camera: far below {infer_hz} Hz"
    );
    let last_cmd = cmds.last().expect("commands");
    assert!(
        last_cmd.stamp_ns >= last_send - 500 * MS,
        "commands stopped before the camera did (last command's frame {:.3} s before the last frame)",
        (last_send - last_cmd.stamp_ns) as f64 * 1e-9
    );
    assert!(
        cmds.iter().all(|c| c.recv_ns <= last_send + 1_000 * MS),
        "steering_cmd went on more than 1 s after the camera stopped"
    );
    assert_eq!(
        i64_of(&report["commands_published"]),
        cmds.len() as i64,
        "run report vs received"
    );

    // ------------------------------------------------------- diagnostics
    let diags: Vec<Diag> = got
        .iter()
        .filter(|g| g["topic"] == "/diagnostics")
        .map(|g| {
            let st = &g["msg"]["status"][0];
            let v = st["values"]
                .as_array()
                .expect("values")
                .iter()
                .map(|kv| {
                    (
                        kv["key"].as_str().expect("key").to_string(),
                        kv["value"].as_str().expect("value").to_string(),
                    )
                })
                .collect();
            Diag {
                stamp_ns: stamp_ns(&g["msg"]["header"]),
                v,
            }
        })
        .collect();
    assert!(
        diags.len() >= 5,
        "only {} /diagnostics received",
        diags.len()
    );
    let last = diags.last().expect("diagnostics");
    for w in diags.windows(2) {
        assert!(
            w[1].n("dropped_stale") >= w[0].n("dropped_stale"),
            "dropped_stale is a counter"
        );
    }
    let received = last.n("frames_received");
    let dropped_stale = last.n("dropped_stale");
    let estimates = last.n("estimates");
    assert!(
        received <= frames.len() as i64 && received as f64 >= 0.9 * frames.len() as f64,
        "node received {received} of {} frames",
        frames.len()
    );
    assert_eq!(last.n("decode_errors"), 0);
    assert_eq!(last.n("inference_errors"), 0);
    assert_eq!(
        estimates,
        cmds.len() as i64,
        "every estimate became one steering_cmd"
    );
    assert_eq!(
        received,
        last.n("dropped_not_newest") + dropped_stale + estimates,
        "every received frame was steered on, dropped as stale or overwritten by a newer one"
    );
    assert!(dropped_stale > 0, "no stale frame was dropped");
    // the exit report accounts for the camera frames too (issue 17):
    // the final counters, at least those of the last /diagnostics
    let cam = &report["camera"];
    assert_eq!(i64_of(&cam["rejected_format"]), 0, "{cam}");
    assert!(i64_of(&cam["into_slot"]) >= received, "{cam}");
    assert!(i64_of(&cam["received"]) <= frames.len() as i64, "{cam}");
    assert!(i64_of(&cam["used"]) >= estimates, "{cam}");
    assert!(i64_of(&cam["dropped_stale"]) >= dropped_stale, "{cam}");
    assert_eq!(
        i64_of(&cam["received"]),
        i64_of(&cam["used"])
            + i64_of(&cam["dropped_not_newest"])
            + i64_of(&cam["dropped_stale"])
            + i64_of(&cam["decode_errors"])
            + i64_of(&cam["inference_errors"])
            + i64_of(&cam["pending"])
            + i64_of(&cam["rejected_format"])
            + i64_of(&cam["rejected_oversize"]),
        "the run report's camera frames add up: {cam}"
    );
    assert!(
        dropped_stale as f64 >= bursts.len() as f64 / 4.0,
        "dropped_stale {dropped_stale} for {} stale bursts of {STALE_RUN} frames",
        bursts.len()
    );
    assert!(
        dropped_stale <= stale_sent as i64 + received / 10,
        "dropped_stale {dropped_stale}: far more than the {stale_sent} stale frames sent"
    );

    // ------------------------------------------------------ camera stop
    let transition = |from: &str, to: &str| -> Vec<(i64, String)> {
        logs.iter()
            .filter(|(_, l)| {
                l.contains("e2e_steer::live::outputs")
                    && l.contains("engagement transition")
                    && l.contains(&format!("from={from} "))
                    && l.contains(&format!("to={to} "))
            })
            .cloned()
            .collect()
    };
    let stops: Vec<(i64, String)> = transition("Engaged", "Disengaged")
        .into_iter()
        .filter(|(t, _)| *t > engage_2_ns)
        .collect();
    assert_eq!(
        stops.len(),
        1,
        "one disengagement after the camera stop: {stops:?}"
    );
    let (t_stop, line) = &stops[0];
    assert!(
        line.contains("cause=Requested(CameraTimeout)"),
        "disengage cause: {line}"
    );
    assert!(
        logs.iter().any(
            |(t, l)| l.contains("node core disengages cause=CameraTimeout")
                && (*t - t_stop).abs() < 100 * MS
        ),
        "the node's watchdog logs the camera timeout"
    );
    let delay = t_stop - last_send;
    println!(
        "camera stop -> disengaged: {:.1} ms after the last frame was sent (camera_timeout {} ms)",
        delay as f64 / 1e6,
        camera_timeout_ns / MS
    );
    assert!(
        delay >= camera_timeout_ns - 2 * MS,
        "disengaged {:.1} ms after the last frame: before the camera timeout",
        delay as f64 / 1e6
    );
    assert!(
        delay <= camera_timeout_ns + 500 * MS,
        "disengaged {:.1} ms after the last frame: camera timeout {} ms (+500 ms margin)",
        delay as f64 / 1e6,
        camera_timeout_ns / MS
    );
    assert!(
        diags.iter().any(|g| g.stamp_ns > engage_2_ns + 500 * MS
            && g.stamp_ns < last_send
            && g.state() == "engaged"),
        "/diagnostics never showed engaged before the camera stop"
    );
    let after: Vec<&Diag> = diags
        .iter()
        .filter(|g| g.stamp_ns > t_stop + 50 * MS)
        .collect();
    assert!(!after.is_empty(), "no /diagnostics after the disengagement");
    assert!(
        after.iter().all(|g| g.state() != "engaged"),
        "/diagnostics shows engaged after the camera stopped"
    );
    assert_eq!(
        last.n("watchdog_trips"),
        1,
        "one watchdog trip (the camera stop)"
    );

    // ----------------------------------------------------- intervention
    let ints: Vec<&Value> = got
        .iter()
        .filter(|g| g["topic"] == "/e2e_steer/interventions")
        .collect();
    assert_eq!(
        ints.len(),
        1,
        "one /e2e_steer/interventions message for one torque: {ints:?}"
    );
    let im = &ints[0]["msg"];
    let t_int = stamp_ns(&im["header"]);
    // Steering torque is CAUSE_STEERING (1), although the simulated
    // PACMod's GLOBAL_RPT (SYSTEM_OVERRIDE_ACTIVE) reaches the node before
    // the STEERING_RPT and AUX_RPT of its burst: the record is completed
    // over a 50 ms window (cause of the first subsystem edge, peak torque).
    let cause = i64_of(&im["cause"]);
    assert_eq!(cause, 1, "cause CAUSE_STEERING: {im}");
    assert_eq!(f64_of(&im["raw_torque"]), TORQUE_RAW, "{im}");
    println!(
        "intervention cause {cause}, raw_torque {}",
        im["raw_torque"]
    );
    assert!(
        t_int > torque_ns && t_int < torque_ns + 1_000 * MS,
        "intervention {:.1} ms after the torque was sent",
        (t_int - torque_ns) as f64 / 1e6
    );
    println!(
        "torque sent -> intervention: {:.1} ms",
        (t_int - torque_ns) as f64 / 1e6
    );
    let x_m = f64_of(&im["x_m"]);
    assert!(
        poses
            .iter()
            .any(|(st, x)| *st >= torque_ns - 500 * MS && *st <= t_int && *x == x_m),
        "intervention x_m {x_m} is none of the poses sent in the 0.5 s before it"
    );
    let lines = read_jsonl(&ilog);
    assert_eq!(
        lines.len(),
        1,
        "one line in the intervention log: {lines:?}"
    );
    let rec = &lines[0];
    assert_eq!(f64_of(&rec["raw_torque"]), f64_of(&im["raw_torque"]));
    assert_eq!(
        f64_of(&rec["commanded_angle_rad"]),
        f64_of(&im["commanded_angle_rad"])
    );
    assert_eq!(f64_of(&rec["position_x_m"]), x_m);
    assert_eq!(i64_of(&report["interventions"]), 1);
    assert_eq!(last.n("interventions"), 1);
    let overrides = transition("Engaged", "Overridden");
    assert_eq!(overrides.len(), 1, "one override: {overrides:?}");
    assert!(overrides[0].0 > torque_ns && overrides[0].0 < engage_2_ns);
    // Engaged flags of the commands around the takeover.
    let engaged_in = |a: i64, b: i64| {
        cmds.iter()
            .filter(move |c| c.stamp_ns > a && c.stamp_ns < b)
    };
    assert!(
        engaged_in(engage_1_ns + 500 * MS, torque_ns).any(|c| c.engaged),
        "no engaged command after the first engage"
    );
    assert!(
        engaged_in(t_int + 100 * MS, engage_2_ns).all(|c| !c.engaged),
        "commands claim engaged between the takeover and the second engage"
    );
    assert!(
        engaged_in(engage_2_ns + 500 * MS, last_send).any(|c| c.engaged),
        "no engaged command after the second engage"
    );

    println!(
        "node_e2e: {} frames ({stale_sent} stale in {} bursts), {} commands, dropped_stale {dropped_stale}, \
         {} diagnostics, {:.1} s",
        frames.len(),
        bursts.len(),
        cmds.len(),
        diags.len(),
        t_start.elapsed().as_secs_f64()
    );
}

/// `/e2e_steer/cropped_image` (enabled in `params_file`): rgb8 264x68,
/// stamped with a fresh frame's stamp, and its pixels are OpenCV's crop and
/// INTER_LINEAR resize of that frame (`tools/cv2_preprocess.py`), compared
/// through the CRC-32 the peer reports.
fn check_cropped_images(
    got: &[Value],
    fresh: &HashMap<i64, &Frame>,
    dir: &Path,
    frames: &[PathBuf],
) {
    let python = std::env::var("E2E_STEER_PYTHON").expect("E2E_STEER_PYTHON");
    let out = dir.join("cv2_crops.f32");
    let mut cmd = Command::new(python);
    cmd.arg(repo().join("tools/cv2_preprocess.py"));
    cmd.args(frames);
    let st = cmd
        .arg("--out")
        .arg(&out)
        .status()
        .expect("run cv2_preprocess.py");
    assert!(st.success(), "cv2_preprocess.py failed");
    let bytes = std::fs::read(&out).expect("cv2 tensors");
    let (w, h) = (264usize, 68usize);
    let plane = w * h;
    let expected: Vec<u32> = bytes
        .chunks_exact(3 * plane * 4)
        .map(|t| {
            let f: Vec<f32> = t
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            let mut rgb = vec![0u8; 3 * plane];
            for i in 0..plane {
                for c in 0..3 {
                    rgb[i * 3 + c] = (f[c * plane + i] * 255.0).round() as u8;
                }
            }
            crc32fast::hash(&rgb)
        })
        .collect();
    assert_eq!(expected.len(), frames.len());
    let crops: Vec<&Value> = got
        .iter()
        .filter(|g| g["topic"] == CROP_TOPIC)
        .map(|g| &g["msg"])
        .collect();
    assert!(crops.len() >= 10, "{} cropped images received", crops.len());
    for m in &crops {
        assert_eq!(
            (
                i64_of(&m["width"]),
                i64_of(&m["height"]),
                i64_of(&m["step"])
            ),
            (w as i64, h as i64, 3 * w as i64),
            "{m}"
        );
        assert_eq!(m["encoding"], "rgb8");
        assert_eq!(i64_of(&m["data"]["len"]), (3 * plane) as i64);
        let stamp = stamp_ns(&m["header"]);
        let f = fresh
            .get(&stamp)
            .unwrap_or_else(|| panic!("cropped image stamp {stamp} is no fresh frame"));
        assert_eq!(
            i64_of(&m["data"]["crc32"]) as u32,
            expected[f.k],
            "cropped image of {} differs from OpenCV's",
            name(&frames[f.k])
        );
    }
    println!(
        "{} cropped images equal OpenCV's crop + resize",
        crops.len()
    );
}

/// Starts `e2e-steer run --params P --sim-pacmod` and waits for
/// "e2e_steer running" (60 s).
fn start_node(params_path: &Path, node_log: &Path) -> Proc {
    let child = Command::new(env!("CARGO_BIN_EXE_e2e-steer"))
        .args(["run", "--params"])
        .arg(params_path)
        .arg("--sim-pacmod")
        .env("ROS_DOMAIN_ID", DOMAIN)
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("NO_COLOR", "1")
        .env_remove("E2E_STEER_LOG")
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(node_log).expect("node log file"))
        .spawn()
        .expect("start e2e-steer run");
    let mut node = Proc {
        child,
        name: "e2e-steer run",
    };
    let deadline = Instant::now() + Duration::from_secs(60);
    while !std::fs::read_to_string(node_log)
        .unwrap_or_default()
        .contains("e2e_steer running")
    {
        if let Some(st) = node.child.try_wait().expect("wait node") {
            panic!(
                "e2e-steer run exited ({st}) before running:\n{}",
                tail(node_log, 30)
            );
        }
        assert!(
            Instant::now() < deadline,
            "node not running after 60 s:\n{}",
            tail(node_log, 30)
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    node
}

/// Issue 17, item 3 (who may engage) over DDS: the node with
/// `io.engage_auth: token` against a Cyclone DDS peer. A `std_msgs/Bool
/// true` on `/e2e_steer/engage`, an `EngageRequest` with a wrong token and
/// one without a token are refused and logged (with the publisher's GID,
/// never the token) and no engaged command goes out for them; the right
/// token engages; a second right request within `engage_min_interval_ms`
/// is refused as rate-limited; a plain `Bool false` from anyone
/// disengages; `/diagnostics` counts the refusals. Also: with the token
/// file missing, `run` exits with an error naming `io.engage_token_file`
/// before any DDS participant exists.
#[test]
#[ignore = "starts DDS: run in a loopback-only netns via scripts/node-e2e.sh"]
fn live_node_engages_only_with_the_token_over_dds() {
    guard();
    const TOKEN: &str = "node-e2e-test-token-5f3a9c";
    const PLAIN_S: f64 = 1.0;
    const WRONG_S: f64 = 2.2;
    const EMPTY_S: f64 = 3.4;
    const RIGHT_S: f64 = 4.6;
    const AGAIN_S: f64 = 5.0;
    const OFF_S: f64 = 6.2;
    const END_S: f64 = 7.5;
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let _keep = Keep(dir.path().to_path_buf());
    let (base, _ilog) = params_file(d);
    let mut doc: serde_yaml_ng::Value =
        serde_yaml_ng::from_str(&std::fs::read_to_string(&base).expect("params")).expect("YAML");
    let token_file = d.join("engage.token");
    {
        let io = &mut doc["e2e_steer"]["ros__parameters"]["io"];
        io["engage_auth"] = "token".into();
        io["engage_token_file"] = token_file.display().to_string().into();
        io["engage_min_interval_ms"] = 1000.into();
        io["publish_cropped_image"] = false.into();
    }
    let params_path = d.join("params_token.yaml");
    std::fs::write(&params_path, serde_yaml_ng::to_string(&doc).expect("YAML")).expect("write");

    // No token file: a start-up error naming the key, nothing runs.
    let t0 = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_e2e-steer"))
        .args(["run", "--params"])
        .arg(&params_path)
        .arg("--sim-pacmod")
        .env("ROS_DOMAIN_ID", DOMAIN)
        .env("NO_COLOR", "1")
        .output()
        .expect("run e2e-steer");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "run started without a token file");
    assert!(err.contains("io.engage_token_file"), "{err}");
    assert!(!err.contains("e2e_steer running"), "{err}");
    assert!(!err.contains("ROS 2 node started"), "{err}");
    eprintln!(
        "engage: missing token file refused in {:.0} ms",
        t0.elapsed().as_secs_f64() * 1e3
    );

    std::fs::write(&token_file, format!("{TOKEN}\n")).expect("token file");
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&token_file, std::fs::Permissions::from_mode(0o600))
            .expect("chmod 600");
    }
    let node_log = d.join("node.log");
    let mut node = start_node(&params_path, &node_log);

    let got = d.join("got.jsonl");
    let mut sub = Proc::peer(
        "cyclone_peer subscribe",
        &[
            "subscribe".into(),
            "--out".into(),
            got.display().to_string(),
            "--duration".into(),
            "120".into(),
            "--wait-publishers".into(),
            "60".into(),
        ],
        &d.join("sub.err"),
    );
    let _sub_out = sub.wait_ready();
    let sent_path = d.join("sent.jsonl");
    let frames = repo().join("tests/data/frames");
    let pub_args: Vec<String> = vec![
        "publish".into(),
        "--images".into(),
        frames.join("straight.jpg").display().to_string(),
        frames.join("left_curve.jpg").display().to_string(),
        "--rate".into(),
        RATE_HZ.to_string(),
        "--duration".into(),
        END_S.to_string(),
        "--engage-at".into(),
        format!("{PLAIN_S}:true"),
        "--engage-request-at".into(),
        format!("{WRONG_S}:true:not-the-token-0123456789"),
        "--engage-request-at".into(),
        format!("{EMPTY_S}:true"),
        "--engage-request-at".into(),
        format!("{RIGHT_S}:true:{TOKEN}"),
        "--engage-request-at".into(),
        format!("{AGAIN_S}:true:{TOKEN}"),
        "--engage-at".into(),
        format!("{OFF_S}:false"),
        "--wait-subscribers".into(),
        "60".into(),
        "--manifest".into(),
        sent_path.display().to_string(),
    ];
    let mut publ = Proc::peer("cyclone_peer publish", &pub_args, &d.join("pub.err"));
    let _pub_out = publ.wait_ready();
    let rc = publ.wait_exit(Duration::from_secs(END_S as u64 + 60));
    assert_eq!(rc, 0, "publisher failed:\n{}", tail(&d.join("pub.err"), 20));
    std::thread::sleep(Duration::from_millis(1500)); // one more /diagnostics
    node.terminate();
    assert_eq!(
        node.wait_exit(Duration::from_secs(30)),
        0,
        "e2e-steer run exit status:\n{}",
        tail(&node_log, 30)
    );
    sub.terminate();
    assert_eq!(
        sub.wait_exit(Duration::from_secs(20)),
        0,
        "subscriber failed"
    );

    let sent = read_jsonl(&sent_path);
    let send_at = |t_s: f64| -> i64 {
        sent.iter()
            .find(|s| {
                s.get("t_s")
                    .and_then(Value::as_f64)
                    .is_some_and(|t| (t - t_s).abs() < 0.04)
            })
            .map(|s| i64_of(&s["send_unix_ns"]))
            .unwrap_or_else(|| panic!("manifest: no engage event at {t_s} s"))
    };
    let (right_ns, off_ns) = (send_at(RIGHT_S), send_at(OFF_S));
    let got = read_jsonl(&got);
    let cmds: Vec<(i64, bool)> = got
        .iter()
        .filter(|g| g["topic"] == "/e2e_steer/steering_cmd")
        .map(|g| {
            (
                i64_of(&g["recv_unix_ns"]),
                g["msg"]["engaged"].as_bool().expect("engaged"),
            )
        })
        .collect();
    assert!(cmds.len() > 20, "{} steering commands", cmds.len());
    let engaged_before = cmds.iter().filter(|c| c.1 && c.0 < right_ns).count();
    assert_eq!(
        engaged_before, 0,
        "engaged before the request with the token"
    );
    let first_engaged = cmds
        .iter()
        .find(|c| c.1)
        .unwrap_or_else(|| panic!("never engaged:\n{}", tail(&node_log, 40)));
    assert!(
        cmds.iter().any(|c| c.1 && c.0 < off_ns),
        "not engaged between the token request and the disengage"
    );
    let engaged_after_off = cmds
        .iter()
        .filter(|c| c.1 && c.0 > off_ns + 500 * MS)
        .count();
    assert_eq!(engaged_after_off, 0, "a plain Bool false did not disengage");
    eprintln!(
        "engage: request with the token -> first engaged steering_cmd {:.1} ms",
        (first_engaged.0 - right_ns) as f64 * 1e-6
    );

    let log = std::fs::read_to_string(&node_log).expect("node log");
    assert!(!log.contains(TOKEN), "the node logged the token");
    let refused: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("engage request refused (node::engage)"))
        .collect();
    assert_eq!(refused.len(), 4, "refusals logged:\n{}", refused.join("\n"));
    assert!(refused[0].contains("NotAuthorized") && refused[0].contains("Plain"));
    for r in &refused[1..3] {
        assert!(
            r.contains("NotAuthorized") && r.contains("valid: false"),
            "{r}"
        );
    }
    assert!(refused[3].contains("RateLimited") && refused[3].contains("valid: true"));
    let received: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("engage request received"))
        .collect();
    assert_eq!(received.len(), 6, "{}", received.join("\n"));
    assert!(
        received
            .iter()
            .all(|l| l.contains("publisher=") && !l.contains("publisher=0000000000000000")),
        "the publisher's GID is logged:\n{}",
        received.join("\n")
    );
    let last_refused = got
        .iter()
        .filter(|g| g["topic"] == "/diagnostics")
        .filter_map(|g| {
            g["msg"]["status"][0]["values"]
                .as_array()?
                .iter()
                .find(|kv| kv["key"] == "engage_refused")
                .and_then(|kv| kv["value"].as_str()?.parse::<i64>().ok())
        })
        .next_back();
    assert_eq!(last_refused, Some(4), "/diagnostics engage_refused");
}

/// Issue 17, item 2, the camera rows over real DDS: the live node
/// (`--sim-pacmod`, `sim.yaml`) against a Cyclone DDS publisher that,
/// engaged, sends malformed CDR on the camera topic (good frames go on),
/// frames with an unsupported format, truncated JPEGs and one 50 MiB
/// message. Measured per fault, from the hostile message's send time: the
/// node's disengage log line (detection) and the first STEERING_CMD with
/// ENABLE=0 on the (in-process, tapped) bus as `/pacmod/can_tx` shows it;
/// checked: the cause, no ENABLE=1 until the explicit re-engage, and the
/// node still steering and exiting cleanly afterwards. Prints table rows.
#[test]
#[ignore = "starts DDS: run in a loopback-only netns via scripts/node-e2e.sh"]
fn live_node_survives_hostile_camera_messages_over_dds() {
    guard();
    // (seconds, kind, n, expected cause in the disengage log line or "")
    const FAULTS: [(f64, &str, usize, &str); 4] = [
        (2.0, "malformed_cdr", 20, ""),
        (3.0, "bad_format", 15, "CameraTimeout"),
        (5.5, "truncated", 3, "PerceptionFailure(Decode)"),
        (8.0, "huge", 50, ""),
    ];
    const ENGAGES: [f64; 4] = [1.0, 4.5, 7.0, 9.0];
    const END_S: f64 = 11.0;
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let _keep = Keep(dir.path().to_path_buf());
    let (params_path, _ilog) = params_file(d);
    let node_log = d.join("node.log");
    let mut node = start_node(&params_path, &node_log);
    let got = d.join("got.jsonl");
    let mut sub = Proc::peer(
        "cyclone_peer subscribe",
        &[
            "subscribe".into(),
            "--out".into(),
            got.display().to_string(),
            "--duration".into(),
            "120".into(),
            "--wait-publishers".into(),
            "60".into(),
            "--topic".into(),
            "/pacmod/can_tx=can_msgs/msg/Frame".into(),
        ],
        &d.join("sub.err"),
    );
    let _sub_out = sub.wait_ready();
    let sent_path = d.join("sent.jsonl");
    let frames = repo().join("tests/data/frames");
    let mut pub_args: Vec<String> = vec![
        "publish".into(),
        "--images".into(),
        frames.join("straight.jpg").display().to_string(),
        frames.join("left_curve.jpg").display().to_string(),
        "--rate".into(),
        RATE_HZ.to_string(),
        "--duration".into(),
        END_S.to_string(),
        "--wait-subscribers".into(),
        "60".into(),
        "--manifest".into(),
        sent_path.display().to_string(),
    ];
    for s in ENGAGES {
        pub_args.push("--engage-at".into());
        pub_args.push(format!("{s}:true"));
    }
    for (s, kind, n, _) in FAULTS {
        pub_args.push("--hostile-at".into());
        pub_args.push(format!("{s}:{kind}:{n}"));
    }
    let mut publ = Proc::peer("cyclone_peer publish", &pub_args, &d.join("pub.err"));
    let _pub_out = publ.wait_ready();
    let rc = publ.wait_exit(Duration::from_secs(END_S as u64 + 60));
    assert_eq!(rc, 0, "publisher failed:\n{}", tail(&d.join("pub.err"), 20));
    std::thread::sleep(Duration::from_millis(1000));
    node.terminate();
    assert_eq!(
        node.wait_exit(Duration::from_secs(30)),
        0,
        "e2e-steer run exit status:\n{}",
        tail(&node_log, 30)
    );
    sub.terminate();
    assert_eq!(
        sub.wait_exit(Duration::from_secs(20)),
        0,
        "subscriber failed"
    );

    let sent = read_jsonl(&sent_path);
    let hostile_ns: Vec<i64> = sent
        .iter()
        .filter(|s| s["topic"] == "hostile")
        .map(|s| i64_of(&s["send_unix_ns"]))
        .collect();
    assert_eq!(hostile_ns.len(), FAULTS.len(), "hostile events sent");
    let engage_ns: Vec<i64> = sent
        .iter()
        .filter(|s| s["topic"] == "/e2e_steer/engage")
        .map(|s| i64_of(&s["send_unix_ns"]))
        .collect();
    assert_eq!(engage_ns.len(), ENGAGES.len());
    let got = read_jsonl(&got);
    // STEERING_CMD frames the node sent: (wall ns at send, ENABLE)
    let steer: Vec<(i64, bool)> = got
        .iter()
        .filter(|g| g["topic"] == "/pacmod/can_tx" && g["msg"]["id"] == 0x12C)
        .map(|g| {
            let b0 = g["msg"]["data"]["bytes"][0]
                .as_i64()
                .expect("data.bytes[0]");
            (stamp_ns(&g["msg"]["header"]), b0 & 1 == 1)
        })
        .collect();
    assert!(
        steer.len() > 100,
        "{} STEERING_CMD frames tapped",
        steer.len()
    );
    let logs = log_lines(&node_log);
    let disengaged: Vec<(i64, &str)> = logs
        .iter()
        .filter(|(_, l)| l.contains("node disengaged"))
        .map(|(t, l)| (*t, l.as_str()))
        .collect();
    println!("\nfault rows over DDS (transport: Cyclone DDS -> e2e-steer run --sim-pacmod, loopback netns; wall clock)");
    println!("| fault | detection ms | ENABLE=0 on the wire ms (from fault) | cause | result |");
    println!("|---|---|---|---|---|");
    let mut failures = Vec::new();
    for (k, (_, kind, n, expect)) in FAULTS.iter().enumerate() {
        let t_f = hostile_ns[k];
        let next_engage = engage_ns
            .iter()
            .copied()
            .find(|&e| e > t_f)
            .unwrap_or(i64::MAX);
        let next_fault = hostile_ns.get(k + 1).copied().unwrap_or(i64::MAX);
        let window_end = next_engage.min(next_fault);
        let det = disengaged
            .iter()
            .find(|(t, _)| *t >= t_f && *t < window_end);
        let off = steer.iter().find(|s| s.0 >= t_f && !s.1).map(|s| s.0);
        let was_engaged = steer.iter().rev().find(|s| s.0 < t_f).is_some_and(|s| s.1);
        let mut why = Vec::new();
        if !was_engaged {
            why.push("not engaged at the fault".to_string());
        }
        let cause = det.map_or("none".to_string(), |(_, l)| {
            l.split("cause=").nth(1).unwrap_or("?").trim().to_string()
        });
        if expect.is_empty() {
            // must not disengage while good frames go on (malformed CDR), or
            // may (the huge message, if it arrives, fails to decode)
            if *kind == "malformed_cdr" && det.is_some() {
                why.push(format!(
                    "disengaged ({cause}) on malformed CDR beside good frames"
                ));
            }
        } else {
            if !cause.contains(expect) {
                why.push(format!("cause {cause}, expected {expect}"));
            }
            match (det, off) {
                (Some((td, _)), Some(te)) if te - td <= 33 * MS + 10 * MS => {}
                (Some(_), Some(_)) => {
                    why.push("ENABLE=0 later than one period after the log line".into())
                }
                _ => why.push("no disengage".into()),
            }
            if let Some(te) = off {
                if let Some(s) = steer.iter().find(|s| s.0 > te && s.0 < next_engage && s.1) {
                    why.push(format!(
                        "ENABLE=1 {:.0} ms after the disengage without a re-engage",
                        (s.0 - te) as f64 * 1e-6
                    ));
                }
            }
        }
        let ms_of = |t: Option<i64>| {
            t.map_or("-".to_string(), |t| {
                format!("{:.1}", (t - t_f) as f64 * 1e-6)
            })
        };
        println!(
            "| camera over DDS: {kind} ({n}) | {} | {} | `{cause}` | {} |",
            ms_of(det.map(|d| d.0)),
            ms_of(if det.is_some() { off } else { None }),
            if why.is_empty() {
                "pass".to_string()
            } else {
                format!("FAIL: {}", why.join("; "))
            }
        );
        failures.extend(why.into_iter().map(|w| format!("{kind}: {w}")));
    }
    // the 50 MiB message: the camera gap it caused on the publisher's side
    // (writing it takes the Python peer a while), and the node steering
    // again after the last re-engage
    let cam_sends: Vec<i64> = sent
        .iter()
        .filter(|s| s["topic"] == "/interfacea/link2/image/compressed")
        .map(|s| i64_of(&s["send_unix_ns"]))
        .collect();
    let huge_ns = hostile_ns[3];
    let before = cam_sends.iter().rev().find(|&&t| t < huge_ns).copied();
    let after = cam_sends.iter().find(|&&t| t > huge_ns).copied();
    let last_engage = *engage_ns.last().expect("engages");
    let engaged_at_end = steer
        .iter()
        .filter(|s| s.0 > last_engage + 500 * MS && s.1)
        .count();
    let last_diag = got
        .iter()
        .filter(|g| g["topic"] == "/diagnostics")
        .filter_map(|g| g["msg"]["status"][0]["values"].as_array())
        .next_back()
        .map(|v| {
            v.iter()
                .filter(|kv| {
                    ["frames", "decode", "reject", "dropped"]
                        .iter()
                        .any(|k| kv["key"].as_str().is_some_and(|key| key.contains(k)))
                })
                .map(|kv| {
                    format!(
                        "{}={}",
                        kv["key"].as_str().unwrap_or("?"),
                        kv["value"].as_str().unwrap_or("?")
                    )
                })
                .collect::<Vec<_>>()
                .join(" ")
        })
        .unwrap_or_default();
    println!(
        "50 MiB message: the publisher's camera gap around it {} ms; {engaged_at_end} ENABLE=1 frames after the last re-engage; \
         last /diagnostics: {last_diag}",
        match (before, after) {
            (Some(b), Some(a)) => format!("{:.0}", (a - b) as f64 * 1e-6),
            _ => "?".into(),
        }
    );
    let drops = logs
        .iter()
        .filter(|(_, l)| l.contains("dropped a sample"))
        .count();
    println!("'dropped a sample' log lines: {drops}");
    // gaps between STEERING_CMD frames on the bus (issue 17 defect: gaps
    // over 40 ms in a soak), as the tap stamped them at send
    let mut gaps: Vec<i64> = steer.windows(2).map(|w| w[1].0 - w[0].0).collect();
    gaps.sort_unstable();
    let over_40 = gaps.iter().filter(|&&g| g > 40 * MS).count();
    println!(
        "STEERING_CMD gaps: {} frames, p50 {:.1} ms, max {:.1} ms, {over_40} over 40 ms (informational)",
        steer.len(),
        gaps.get(gaps.len() / 2).copied().unwrap_or(0) as f64 * 1e-6,
        gaps.last().copied().unwrap_or(0) as f64 * 1e-6
    );
    if engaged_at_end < 10 {
        failures.push("not steering after the last re-engage".into());
    }
    if drops == 0 {
        failures.push("the malformed CDR was not reported".into());
    }
    assert!(
        failures.is_empty(),
        "{}\n{}",
        failures.join("\n"),
        tail(&node_log, 40)
    );
}

/// Issue 17, item 2, the model-at-start and process rows over DDS:
/// - a missing and a corrupt model file: `run` exits non-zero with an error
///   naming `model.path` before any DDS participant exists;
/// - SIGKILL of an engaged node after an intervention, then a restart on
///   the same intervention log, a second intervention and SIGTERM: the log
///   holds exactly the two records, every line complete JSON, the restarted
///   node does not engage by itself (it needs the explicit request).
#[test]
#[ignore = "starts DDS: run in a loopback-only netns via scripts/node-e2e.sh"]
fn live_node_refuses_a_bad_model_and_keeps_its_log_across_sigkill() {
    guard();
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let _keep = Keep(dir.path().to_path_buf());
    let (base, ilog) = params_file(d);
    let text = std::fs::read_to_string(&base).expect("params");
    let corrupt = d.join("corrupt.onnx");
    std::fs::write(&corrupt, b"this is not an ONNX model\x00\x01\x02").expect("write");
    for (what, model) in [
        ("missing", d.join("no-such-model.onnx")),
        ("corrupt", corrupt),
    ] {
        let mut doc: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).expect("YAML");
        doc["e2e_steer"]["ros__parameters"]["model"]["path"] = model.display().to_string().into();
        let p = d.join(format!("params_{what}.yaml"));
        std::fs::write(&p, serde_yaml_ng::to_string(&doc).expect("YAML")).expect("write");
        let t0 = Instant::now();
        let out = Command::new(env!("CARGO_BIN_EXE_e2e-steer"))
            .args(["run", "--params"])
            .arg(&p)
            .arg("--sim-pacmod")
            .env("ROS_DOMAIN_ID", DOMAIN)
            .env("NO_COLOR", "1")
            .output()
            .expect("run e2e-steer");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "run started with a {what} model");
        assert!(err.contains("model"), "{what}: {err}");
        assert!(
            err.contains(&model.display().to_string()),
            "{what}: the error names no path: {err}"
        );
        assert!(!err.contains("ROS 2 node started"), "{what}: {err}");
        println!(
            "| model file {what} at start | start-up error in {:.0} ms, exit {:?}: {} | pass |",
            t0.elapsed().as_secs_f64() * 1e3,
            out.status.code(),
            err.lines().last().unwrap_or("").trim()
        );
    }

    // SIGKILL, restart, SIGTERM
    let frames = repo().join("tests/data/frames");
    let publisher = |name: &str, engage: bool| -> Proc {
        let mut args: Vec<String> = vec![
            "publish".into(),
            "--images".into(),
            frames.join("straight.jpg").display().to_string(),
            "--rate".into(),
            RATE_HZ.to_string(),
            "--duration".into(),
            "4".into(),
            "--wait-subscribers".into(),
            "60".into(),
            "--torque-at".into(),
            format!("2.0:{TORQUE_RAW}"),
        ];
        if engage {
            args.push("--engage-at".into());
            args.push("1.0:true".into());
        }
        let mut p = Proc::peer(
            "cyclone_peer publish",
            &args,
            &d.join(format!("{name}.err")),
        );
        let _ = p.wait_ready();
        p
    };
    let node_log = d.join("node1.log");
    let node = start_node(&base, &node_log);
    let mut publ = publisher("pub1", true);
    assert_eq!(publ.wait_exit(Duration::from_secs(60)), 0, "publisher 1");
    let pid = i32::try_from(node.child.id()).expect("pid");
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0);
    let mut node = node;
    let rc = node.wait_exit(Duration::from_secs(10));
    let after_kill = read_jsonl(&ilog);
    assert_eq!(
        after_kill.len(),
        1,
        "records after SIGKILL (exit {rc}):\n{}",
        tail(&node_log, 30)
    );

    let node_log2 = d.join("node2.log");
    let mut node2 = start_node(&base, &node_log2);
    // no engage request: the torque must give no intervention
    let mut publ = publisher("pub2", false);
    assert_eq!(publ.wait_exit(Duration::from_secs(60)), 0, "publisher 2");
    // not engaged: the driver torque is no intervention
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(
        read_jsonl(&ilog).len(),
        1,
        "the restarted node engaged without a request:\n{}",
        tail(&node_log2, 30)
    );
    let mut publ = publisher("pub3", true);
    assert_eq!(publ.wait_exit(Duration::from_secs(60)), 0, "publisher 3");
    node2.terminate();
    assert_eq!(
        node2.wait_exit(Duration::from_secs(30)),
        0,
        "{}",
        tail(&node_log2, 30)
    );
    let text = std::fs::read_to_string(&ilog).expect("intervention log");
    assert!(text.ends_with('\n'), "the log ends in a torn line");
    let recs = read_jsonl(&ilog);
    assert_eq!(recs.len(), 2, "records after restart:\n{text}");
    println!(
        "| process: SIGKILL engaged after an intervention (exit {rc}), restart on the same log | \
         1 record kept; restarted node stays disengaged without a request (the torque without one gave no record); \
         a second intervention, SIGTERM: 2 complete JSON lines | pass |"
    );
}
