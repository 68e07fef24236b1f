//! ROS 2 interoperability of the `ros2-client` adapter with Eclipse Cyclone
//! DDS (PyPI `cyclonedds`, `tools/cyclone_peer.py`), both directions, with
//! exact values.
//!
//! These tests start DDS, so they must run in a network namespace that has
//! only `lo` (the project's network rule). They are `#[ignore]`d for a plain
//! `cargo test`, and run by CI through
//!
//! ```text
//! scripts/ros-interop.sh        # = netns-run.sh cargo test --test ros_interop -- --include-ignored
//! ```
//!
//! Run outside such a namespace (e.g. `--include-ignored` on the host) they
//! FAIL before touching the network; without Python (`E2E_STEER_PYTHON`) they
//! fail too. Both sides are also restricted to loopback (RustDDS
//! `with_only_networks([127.0.0.1])`, Cyclone `tools/cyclonedds-lo.xml`).

mod dds_common;

use dds_common::{cyclone_peer, require_loopback_only_netns};
use e2e_steer::msgs::{
    Bool, CompressedImage, DiagnosticArray, DiagnosticStatus, Header, Intervention, KeyValue,
    PoseStamped, SteeringCommand, Time,
};
use e2e_steer::ros::{qos, wall_clock_ns, RosEnv, RosNode, RxInfo};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const CAMERA: &str = "/interfacea/link2/image/compressed";
const POSE: &str = "/current_pose";
const ENGAGE: &str = "/e2e_steer/engage";

/// A child process killed on drop (so a failing assertion never leaves it).
struct Peer(Child);

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Peer {
    fn spawn(args: &[&str]) -> Peer {
        let child = cyclone_peer(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start tools/cyclone_peer.py");
        Peer(child)
    }

    /// Reads stdout until `READY`; returns the remaining reader.
    fn wait_ready(&mut self) -> BufReader<std::process::ChildStdout> {
        let mut out = BufReader::new(self.0.stdout.take().expect("stdout"));
        let mut line = String::new();
        loop {
            line.clear();
            let n = out.read_line(&mut line).expect("read peer stdout");
            assert!(n > 0, "cyclone_peer exited before READY");
            if line.trim() == "READY" {
                return out;
            }
        }
    }

    fn wait_exit(&mut self, timeout: Duration) -> i32 {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(st) = self.0.try_wait().expect("wait peer") {
                return st.code().unwrap_or(-1);
            }
            assert!(
                Instant::now() < deadline,
                "cyclone_peer did not finish in {timeout:?}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

fn read_jsonl(path: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .map(|l| serde_json::from_str(l).expect("JSON line"))
        .collect()
}

fn percentile_ms(sorted_ns: &[i64], p: f64) -> f64 {
    let i = ((sorted_ns.len() - 1) as f64 * p).round() as usize;
    sorted_ns[i] as f64 / 1e6
}

fn stamp_ns(t: &Time) -> i64 {
    t.to_ns() as i64
}

#[test]
#[ignore = "starts DDS: run in a loopback-only netns via scripts/ros-interop.sh"]
fn cyclone_publishes_image_pose_engage_rust_receives_exact_values() {
    require_loopback_only_netns("ros_interop", "scripts/ros-interop.sh");
    let dir = tempfile::tempdir().expect("tempdir");
    let frames_dir = dir.path().join("frames");
    let manifest = dir.path().join("sent.jsonl");

    let mut node = RosNode::new(&RosEnv::localhost(0), "/").expect("ROS node");
    let images: Arc<Mutex<Vec<(CompressedImage, RxInfo)>>> = Arc::default();
    let poses: Arc<Mutex<Vec<PoseStamped>>> = Arc::default();
    let engages: Arc<Mutex<Vec<bool>>> = Arc::default();
    let (i2, p2, e2) = (images.clone(), poses.clone(), engages.clone());
    let img_stats = node
        .subscribe::<CompressedImage, _>(CAMERA, qos::sensor_data(), move |m, rx| {
            i2.lock().unwrap().push((m, rx))
        })
        .expect("camera subscription");
    node.subscribe::<PoseStamped, _>(POSE, qos::sensor_data(), move |m, _| {
        p2.lock().unwrap().push(m)
    })
    .expect("pose subscription");
    node.subscribe::<Bool, _>(ENGAGE, qos::engage_request(), move |m, _| {
        e2.lock().unwrap().push(m.data)
    })
    .expect("engage subscription");

    let frames = 90;
    let mut peer = Peer::spawn(&[
        "publish",
        "--synthetic",
        "1920x1208",
        "--distinct-frames",
        "10",
        "--rate",
        "30",
        "--count",
        &frames.to_string(),
        "--duration",
        "60",
        "--pose-start",
        "100.5,-20.25,0.3",
        "--pose-speed",
        "7.5",
        "--engage-at",
        "0.5:true",
        "--engage-at",
        "1.5:false",
        "--wait-subscribers",
        "20",
        "--save-frames",
        frames_dir.to_str().unwrap(),
        "--manifest",
        manifest.to_str().unwrap(),
    ]);
    let _stdout = peer.wait_ready();
    assert_eq!(
        peer.wait_exit(Duration::from_secs(60)),
        0,
        "publisher failed"
    );
    std::thread::sleep(Duration::from_millis(300));

    let sent = read_jsonl(&manifest);
    let sent_images: Vec<&Value> = sent.iter().filter(|v| v["topic"] == CAMERA).collect();
    let sent_poses: Vec<&Value> = sent.iter().filter(|v| v["topic"] == POSE).collect();
    assert_eq!(sent_images.len(), frames);

    let images = images.lock().unwrap();
    let mut latencies = Vec::new();
    for (img, rx) in images.iter() {
        let st = stamp_ns(&img.header.stamp);
        let m = sent_images
            .iter()
            .find(|v| v["stamp_ns"].as_i64() == Some(st))
            .unwrap_or_else(|| panic!("received an image with stamp {st} that was never sent"));
        let file = m["file"].as_str().expect("frame file");
        let want = std::fs::read(file).expect("saved frame");
        assert_eq!(img.data, want, "image bytes differ from {file}");
        assert_eq!(img.format, "jpeg");
        assert_eq!(img.header.frame_id, "interfacea_link2");
        latencies.push(rx.recv_unix_ns as i64 - st);
    }
    let first = &images.first().expect("no image received").0;
    let decoded = image::load_from_memory_with_format(&first.data, image::ImageFormat::Jpeg)
        .expect("received data is a JPEG");
    assert_eq!((decoded.width(), decoded.height()), (1920, 1208));
    let lost = frames - images.len();
    assert!(
        lost * 20 <= frames,
        "lost {lost} of {frames} frames (more than 5 %)"
    );
    assert_eq!(img_stats.errors(), 0);

    let poses = poses.lock().unwrap();
    assert!(
        poses.len() * 20 >= sent_poses.len() * 19,
        "poses: {} of {}",
        poses.len(),
        sent_poses.len()
    );
    for p in poses.iter() {
        let st = stamp_ns(&p.header.stamp);
        let m = sent_poses
            .iter()
            .find(|v| v["stamp_ns"].as_i64() == Some(st))
            .unwrap_or_else(|| panic!("pose with stamp {st} was never sent"));
        let bits: Vec<u64> = m["bits"]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| b.as_u64().unwrap())
            .collect();
        let got = [
            p.pose.position.x,
            p.pose.position.y,
            p.pose.position.z,
            p.pose.orientation.x,
            p.pose.orientation.y,
            p.pose.orientation.z,
            p.pose.orientation.w,
        ];
        let got_bits: Vec<u64> = got.iter().map(|v| v.to_bits()).collect();
        assert_eq!(got_bits, bits, "pose values differ (stamp {st})");
        assert_eq!(p.header.frame_id, "map");
        assert!((p.pose.orientation.yaw_rad() - 0.3).abs() < 1e-12);
    }
    assert_eq!(
        *engages.lock().unwrap(),
        vec![true, false],
        "engage requests"
    );

    latencies.sort_unstable();
    println!(
        "cyclone -> rust CompressedImage 1920x1208 JPEG ({} B) at 30 Hz: received {}/{} (lost {}), \
         stamp -> receive latency p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; poses {}/{}",
        first.data.len(),
        images.len(),
        frames,
        lost,
        percentile_ms(&latencies, 0.5),
        percentile_ms(&latencies, 0.99),
        percentile_ms(&latencies, 1.0),
        poses.len(),
        sent_poses.len()
    );
    drop(images);
    drop(poses);
    node.shutdown();
}

fn steering_command(i: u64) -> SteeringCommand {
    SteeringCommand {
        header: Header {
            stamp: Time::from_ns(wall_clock_ns()),
            frame_id: "interfacea_link2".into(),
        },
        commanded_angle_rad: -0.3 + 0.01 * i as f64,
        model_angle_rad: -0.5 + 0.0625 * i as f64,
        engaged: i % 2 == 0,
        limited: i % 3 == 0,
        frame_age_s: 0.001 * i as f64,
        sequence: 1000 + i,
    }
}

fn diagnostics(i: u64) -> DiagnosticArray {
    DiagnosticArray {
        header: Header {
            stamp: Time {
                sec: 1_700_000_000 + i as i32,
                nanosec: 123_456_789,
            },
            frame_id: String::new(),
        },
        status: vec![
            DiagnosticStatus {
                level: 0,
                name: "e2e_steer: camera".into(),
                message: "ok".into(),
                hardware_id: "interfacea_link2".into(),
                values: vec![
                    KeyValue {
                        key: "rate_hz".into(),
                        value: format!("{:.1}", 29.5 + i as f64),
                    },
                    KeyValue {
                        key: "dropped_stale".into(),
                        value: i.to_string(),
                    },
                ],
            },
            DiagnosticStatus {
                level: 1,
                name: "e2e_steer: engagement".into(),
                message: "disengaged: camera timeout".into(),
                hardware_id: "pacmod3".into(),
                values: vec![],
            },
        ],
    }
}

fn intervention(i: u64) -> Intervention {
    Intervention {
        header: Header {
            stamp: Time {
                sec: 1_700_000_100,
                nanosec: i as u32,
            },
            frame_id: "map".into(),
        },
        cause: Intervention::CAUSE_STEERING,
        raw_torque: if i == 0 { f64::NAN } else { 1.375 },
        commanded_angle_rad: 0.25,
        measured_angle_rad: -0.125,
        speed_m_s: 8.5,
        x_m: 100.5 + i as f64,
        y_m: -20.25,
    }
}

/// A float the subscriber wrote with `--float-repr` (Python `repr`, parsed
/// here with Rust's correctly rounded parser: exact, NaN included).
fn f(v: &Value) -> f64 {
    let s = v
        .as_str()
        .unwrap_or_else(|| panic!("float not written as repr string: {v}"));
    s.parse().unwrap_or_else(|e| panic!("float {s:?}: {e}"))
}

fn header_of(v: &Value) -> Header {
    Header {
        stamp: Time {
            sec: v["stamp"]["sec"].as_i64().unwrap() as i32,
            nanosec: v["stamp"]["nanosec"].as_u64().unwrap() as u32,
        },
        frame_id: v["frame_id"].as_str().unwrap().to_string(),
    }
}

#[test]
#[ignore = "starts DDS: run in a loopback-only netns via scripts/ros-interop.sh"]
fn rust_publishes_steering_cmd_diagnostics_interventions_cyclone_receives_exact_values() {
    require_loopback_only_netns("ros_interop", "scripts/ros-interop.sh");
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("got.jsonl");
    let n_cmd = 60u64;
    let n_diag = 3u64;
    let n_int = 2u64;
    let mut peer = Peer::spawn(&[
        "subscribe",
        "--float-repr",
        "--out",
        out.to_str().unwrap(),
        "--duration",
        "40",
        "--until",
        &format!("/e2e_steer/steering_cmd={n_cmd}"),
        "--until",
        &format!("/diagnostics={n_diag}"),
        "--until",
        &format!("/e2e_steer/interventions={n_int}"),
    ]);
    let _stdout = peer.wait_ready();

    let mut node = RosNode::new(&RosEnv::localhost(0), "/").expect("ROS node");
    let cmd_pub = node
        .publisher::<SteeringCommand>("/e2e_steer/steering_cmd", qos::command())
        .unwrap();
    let diag_pub = node
        .publisher::<DiagnosticArray>("/diagnostics", qos::diagnostics())
        .unwrap();
    let int_pub = node
        .publisher::<Intervention>("/e2e_steer/interventions", qos::events())
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    for t in [
        "/e2e_steer/steering_cmd",
        "/diagnostics",
        "/e2e_steer/interventions",
    ] {
        while node.subscription_count(t) == 0 {
            assert!(
                Instant::now() < deadline,
                "Cyclone reader on {t} not discovered"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    std::thread::sleep(Duration::from_millis(300));

    let mut sent_cmds = Vec::new();
    let t0 = Instant::now();
    for i in 0..n_cmd {
        let due = t0 + Duration::from_nanos(i * 1_000_000_000 / 30);
        if let Some(d) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        let c = steering_command(i);
        cmd_pub.publish(c.clone()).expect("publish steering_cmd");
        sent_cmds.push(c);
        if i % 20 == 0 {
            diag_pub
                .publish(diagnostics(i / 20))
                .expect("publish diagnostics");
        }
        if i % 30 == 0 {
            int_pub
                .publish(intervention(i / 30))
                .expect("publish intervention");
        }
    }
    let code = peer.wait_exit(Duration::from_secs(30));
    assert_eq!(code, 0, "subscriber did not get everything (exit {code})");
    drop((cmd_pub, diag_pub, int_pub));
    node.shutdown();

    let got = read_jsonl(&out);
    let on = |t: &str| got.iter().filter(|v| v["topic"] == t).collect::<Vec<_>>();
    let cmds = on("/e2e_steer/steering_cmd");
    assert_eq!(cmds.len() as u64, n_cmd);
    let mut latencies = Vec::new();
    for (g, want) in cmds.iter().zip(&sent_cmds) {
        let m = &g["msg"];
        let got = SteeringCommand {
            header: header_of(&m["header"]),
            commanded_angle_rad: f(&m["commanded_angle_rad"]),
            model_angle_rad: f(&m["model_angle_rad"]),
            engaged: m["engaged"].as_bool().unwrap(),
            limited: m["limited"].as_bool().unwrap(),
            frame_age_s: f(&m["frame_age_s"]),
            sequence: m["sequence"].as_u64().unwrap(),
        };
        assert_eq!(&got, want, "steering_cmd in order, exact");
        latencies.push(g["recv_unix_ns"].as_i64().unwrap() - stamp_ns(&want.header.stamp));
    }

    let diags = on("/diagnostics");
    assert_eq!(diags.len() as u64, n_diag);
    for (i, g) in diags.iter().enumerate() {
        let m = &g["msg"];
        let status = m["status"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| DiagnosticStatus {
                level: s["level"].as_u64().unwrap() as u8,
                name: s["name"].as_str().unwrap().into(),
                message: s["message"].as_str().unwrap().into(),
                hardware_id: s["hardware_id"].as_str().unwrap().into(),
                values: s["values"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|kv| KeyValue {
                        key: kv["key"].as_str().unwrap().into(),
                        value: kv["value"].as_str().unwrap().into(),
                    })
                    .collect(),
            })
            .collect();
        let got = DiagnosticArray {
            header: header_of(&m["header"]),
            status,
        };
        assert_eq!(got, diagnostics(i as u64), "diagnostics exact");
    }

    let ints = on("/e2e_steer/interventions");
    assert_eq!(ints.len() as u64, n_int);
    for (i, g) in ints.iter().enumerate() {
        let m = &g["msg"];
        let want = intervention(i as u64);
        assert_eq!(header_of(&m["header"]), want.header);
        assert_eq!(m["cause"].as_u64().unwrap() as u8, want.cause);
        let fields = [
            "raw_torque",
            "commanded_angle_rad",
            "measured_angle_rad",
            "speed_m_s",
            "x_m",
            "y_m",
        ];
        let wants = [
            want.raw_torque,
            want.commanded_angle_rad,
            want.measured_angle_rad,
            want.speed_m_s,
            want.x_m,
            want.y_m,
        ];
        for (k, w) in fields.iter().zip(wants) {
            let gv = f(&m[*k]);
            assert!(
                gv.to_bits() == w.to_bits() || (gv.is_nan() && w.is_nan()),
                "{k}: {gv} != {w}"
            );
        }
    }

    latencies.sort_unstable();
    println!(
        "rust -> cyclone SteeringCommand at 30 Hz: {}/{} received in order, stamp -> Python receive \
         latency p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; diagnostics {}/{}, interventions {}/{}",
        cmds.len(),
        n_cmd,
        percentile_ms(&latencies, 0.5),
        percentile_ms(&latencies, 0.99),
        percentile_ms(&latencies, 1.0),
        diags.len(),
        n_diag,
        ints.len(),
        n_int
    );
}

#[test]
fn interop_tests_refuse_to_run_on_a_host_network() {
    // The guard itself: on a machine with more than `lo` it must panic.
    let ifaces = std::fs::read_dir("/sys/class/net")
        .map(|d| d.count())
        .unwrap_or(0);
    if ifaces > 1 {
        assert!(std::panic::catch_unwind(|| {
            require_loopback_only_netns("ros_interop", "scripts/ros-interop.sh")
        })
        .is_err());
    } else {
        require_loopback_only_netns("ros_interop", "scripts/ros-interop.sh");
    }
}

/// Captures everything tracing (and `log`, through tracing-log) writes.
#[derive(Clone, Default)]
struct LogBuf(Arc<Mutex<Vec<u8>>>);

impl std::io::Write for LogBuf {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
#[ignore = "starts DDS: run in a loopback-only netns via scripts/ros-interop.sh"]
fn loopback_round_trip_and_orderly_shutdown_log_no_errors() {
    require_loopback_only_netns("ros_interop", "scripts/ros-interop.sh");
    let logs = LogBuf::default();
    let w = logs.clone();
    tracing_subscriber::fmt()
        .with_env_filter("warn,e2e_steer=info")
        .with_ansi(false)
        .with_writer(move || w.clone())
        .try_init()
        .expect("tracing subscriber (this test must run in its own process or first)");

    let mut node = RosNode::new(&RosEnv::localhost(0), "/").expect("ROS node");
    assert_eq!(node.fully_qualified_name(), "/e2e_steer");
    let got: Arc<Mutex<Vec<SteeringCommand>>> = Arc::default();
    let g = got.clone();
    node.subscribe::<SteeringCommand, _>("/e2e_steer/steering_cmd", qos::command(), move |m, _| {
        g.lock().unwrap().push(m)
    })
    .unwrap();
    let p = node
        .publisher::<SteeringCommand>("/e2e_steer/steering_cmd", qos::command())
        .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut i = 0;
    while got.lock().unwrap().len() < 5 {
        assert!(
            Instant::now() < deadline,
            "no loopback delivery within 10 s"
        );
        p.publish(steering_command(i)).unwrap();
        i += 1;
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(p.failed(), 0);
    for m in got.lock().unwrap().iter() {
        assert_eq!(
            m,
            &SteeringCommand {
                header: m.header.clone(),
                ..steering_command(m.sequence - 1000)
            }
        );
    }
    drop(p);
    let t = Instant::now();
    node.shutdown();
    let shutdown = t.elapsed();
    let text = String::from_utf8(logs.0.lock().unwrap().clone()).unwrap();
    let bad: Vec<&str> = text.lines().filter(|l| l.contains("ERROR")).collect();
    assert!(
        bad.is_empty(),
        "error logs around shutdown:\n{}",
        bad.join("\n")
    );
    assert!(text.contains("ROS 2 node stopped"), "logs:\n{text}");
    println!(
        "loopback: {} of {i} delivered; orderly shutdown took {shutdown:?}, no ERROR logs",
        got.lock().unwrap().len()
    );
}
