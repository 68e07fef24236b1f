//! The node's frame path at camera rate, with the live node's own pieces
//! (src/live) minus ROS 2: a camera thread calls the node's camera
//! callback (`live::camera::on_compressed`) with JPEG payloads at 30 Hz, the
//! node's inference thread (`live::inference`: the core's `InferenceLoop` =
//! real `Preprocessor` + `SteeringModel`) takes the newest frame, and the
//! control loop (`live::control_loop`, the same `drive` loop and shutdown)
//! runs `ControlCore` on an in-process bus against the simulated PACMod
//! (`live::sim_bus`), which is engaged for real.
//!
//! Per frame it measures: received -> pre-processed -> inferred -> command
//! latched (the estimate handled by the control loop) -> STEERING_CMD
//! handed to the bus (`poll_transmit`) -> written (`send` returned), and
//! samples the process RSS every second. It also prints the node's own
//! histograms (`ControlCore::latency()`, what the 1 Hz diagnostics report).
//!
//! Run (release): `cargo bench --bench node_frame_path`
//! Options, as env or after `--`:
//!   NODE_BENCH_SECS / --secs N          run time, default 60
//!   NODE_BENCH_MODEL / --model NAME     launch-configs/infer-NAME.yaml, default ebm;
//!                                       a comma list runs each in turn; `all` = every infer-*.yaml;
//!                                       `reference/NAME` = launch-configs/reference/NAME.yaml with
//!                                       the model from E2E_STEER_REFERENCE_MODELS; `reference` = all six
//!   NODE_BENCH_CAMERA_HZ / --camera-hz  camera rate, default 30
//!   NODE_BENCH_INFER_HZ / --infer-hz    node.inference_rate_hz, default 30 (every frame)
//!   NODE_BENCH_RESTART_ROWS / --restart-rows N
//!                                       re-write the frames losslessly with a JPEG restart
//!                                       marker every N MCU rows, default 0 (as recorded: none)
//!   NODE_BENCH_JPEG_THREADS / --jpeg-threads N
//!                                       preprocess.jpeg_threads (1 or 2), default the params file's
//!   NODE_BENCH_CPU_DMA_LATENCY_US / --cpu-dma-latency-us N
//!                                       io.cpu_dma_latency_us: hold a CPU latency request of N us
//!                                       for the run (as `e2e-steer run` does), default -1 (off)
//! Prints one JSON line per second (RSS, frames, engaged) and one summary
//! JSON line per model (`"summary": true`), then a readable table.

mod common;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use e2e_steer::can::clock::{monotonic_ns, realtime_ns, Clock, MonotonicClock};
use e2e_steer::can::Endpoint;
use e2e_steer::can::{BusEvent, BusStatsSnapshot, CanBus, CanFrame, SendError, TimedFrame};
use e2e_steer::live::camera::{CameraRejects, SharedSlot};
use e2e_steer::live::control_loop::control_loop;
use e2e_steer::live::{inference, sim_bus};
use e2e_steer::metrics::LatencyHistogram;
use e2e_steer::model::SteeringModel;
use e2e_steer::msgs::{CompressedImage, Header, Time};
use e2e_steer::node::{ControlCore, ControlInput, NodeOutput, Perception};
use e2e_steer::pacmod::{Codec, EngagementState, MessageKind, PacmodEvent};
use e2e_steer::ros::RxInfo;
use tokio::sync::mpsc;

/// The codec's STEERING_CMD identifier.
fn steering_cmd_id() -> u32 {
    Codec::new(Default::default()).id(MessageKind::SteeringCmd)
}

/// Per-frame stage times of the frame whose command is in flight, and the
/// histograms they go into once the STEERING_CMD carrying it is written.
#[derive(Default)]
struct Stages {
    /// (recv, preprocessed, inferred, latched) of the newest estimate.
    pending: Option<[u64; 4]>,
    /// The STEERING_CMD carrying it was handed to the bus at this time.
    handed_ns: Option<u64>,
    recv_to_pre: LatencyHistogram,
    pre_to_inf: LatencyHistogram,
    inf_to_latched: LatencyHistogram,
    latched_to_handed: LatencyHistogram,
    handed_to_written: LatencyHistogram,
    end_to_end: LatencyHistogram,
    /// Frames whose command went out while the sim was engaged.
    engaged_e2e: LatencyHistogram,
}

fn rec(h: &mut LatencyHistogram, from: u64, to: u64) {
    h.record_ns(to.saturating_sub(from));
}

/// `ControlCore` with probes at "latched" and "handed to the bus".
struct Probe {
    core: ControlCore,
    stages: Arc<Mutex<Stages>>,
    steering_id: u32,
}

impl Endpoint for Probe {
    type Input = ControlInput;
    type Output = NodeOutput;

    fn handle_frame(&mut self, frame: &TimedFrame, now_ns: u64) {
        self.core.handle_frame(frame, now_ns)
    }
    fn handle_bus_event(&mut self, event: &BusEvent, now_ns: u64) {
        self.core.handle_bus_event(event, now_ns)
    }
    fn handle_input(&mut self, input: ControlInput, now_ns: u64) {
        if let ControlInput::Estimate(e) = &input {
            if let Ok(mut s) = self.stages.lock() {
                s.pending = Some([
                    e.frame_recv_ns.ns(),
                    e.preprocessed_ns.ns(),
                    e.inferred_ns.ns(),
                    now_ns,
                ]);
                s.handed_ns = None;
            }
        }
        self.core.handle_input(input, now_ns)
    }
    fn handle_timeout(&mut self, now_ns: u64) {
        self.core.handle_timeout(now_ns)
    }
    fn poll_transmit(&mut self, now_ns: u64) -> Option<CanFrame> {
        let f = self.core.poll_transmit(now_ns)?;
        if f.id == self.steering_id {
            if let Ok(mut s) = self.stages.lock() {
                if s.pending.is_some() && s.handed_ns.is_none() {
                    s.handed_ns = Some(now_ns);
                }
            }
        }
        Some(f)
    }
    fn handle_send_error(&mut self, error: SendError, now_ns: u64) {
        self.core.handle_send_error(error, now_ns)
    }
    fn poll_output(&mut self) -> Option<NodeOutput> {
        self.core.poll_output()
    }
    fn next_deadline(&self) -> Option<u64> {
        self.core.next_deadline()
    }
    fn is_finished(&self) -> bool {
        self.core.is_finished()
    }
}

/// The node's bus with a probe at "written" (`send` returned).
struct ProbeBus<B> {
    inner: B,
    stages: Arc<Mutex<Stages>>,
    engaged: Arc<AtomicBool>,
    steering_id: u32,
}

impl<B: CanBus> CanBus for ProbeBus<B> {
    fn send(&self, frame: CanFrame) -> Result<(), SendError> {
        let r = self.inner.send(frame);
        if r.is_ok() && frame.id == self.steering_id {
            let written = monotonic_ns();
            if let Ok(mut s) = self.stages.lock() {
                if let (Some([recv, pre, inf, latched]), Some(handed)) = (s.pending, s.handed_ns) {
                    rec(&mut s.recv_to_pre, recv, pre);
                    rec(&mut s.pre_to_inf, pre, inf);
                    rec(&mut s.inf_to_latched, inf, latched);
                    rec(&mut s.latched_to_handed, latched, handed);
                    rec(&mut s.handed_to_written, handed, written);
                    rec(&mut s.end_to_end, recv, written);
                    if self.engaged.load(Ordering::Relaxed) {
                        rec(&mut s.engaged_e2e, recv, written);
                    }
                    s.pending = None;
                    s.handed_ns = None;
                }
            }
        }
        r
    }
    fn recv(&mut self) -> impl std::future::Future<Output = Option<BusEvent>> + Send {
        self.inner.recv()
    }
    fn stats(&self) -> BusStatsSnapshot {
        self.inner.stats()
    }
}

fn rss_bytes() -> u64 {
    // /proc/self/statm: size resident shared ... (pages)
    let page = {
        // SAFETY: sysconf has no preconditions.
        let p = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
        if p > 0 {
            p as u64
        } else {
            4096
        }
    };
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| {
            s.split_whitespace()
                .nth(1)
                .and_then(|v| v.parse::<u64>().ok())
        })
        .map_or(0, |pages| pages * page)
}

struct Opts {
    secs: f64,
    models: Vec<String>,
    camera_hz: f64,
    infer_hz: f64,
    restart_rows: u16,
    jpeg_threads: Option<usize>,
    /// io.cpu_dma_latency_us (-1: off)
    cpu_dma_latency_us: i64,
}

fn opts(root: &Path) -> Opts {
    let env = |k: &str| std::env::var(k).ok();
    let mut secs = env("NODE_BENCH_SECS");
    let mut model = env("NODE_BENCH_MODEL");
    let mut cam = env("NODE_BENCH_CAMERA_HZ");
    let mut inf = env("NODE_BENCH_INFER_HZ");
    let mut rst = env("NODE_BENCH_RESTART_ROWS");
    let mut jt = env("NODE_BENCH_JPEG_THREADS");
    let mut lat = env("NODE_BENCH_CPU_DMA_LATENCY_US");
    let args: Vec<String> = std::env::args().collect();
    let mut i = 1;
    while i < args.len() {
        let v = args.get(i + 1).cloned();
        match args[i].as_str() {
            "--secs" => secs = v,
            "--model" => model = v,
            "--camera-hz" => cam = v,
            "--infer-hz" => inf = v,
            "--restart-rows" => rst = v,
            "--jpeg-threads" => jt = v,
            "--cpu-dma-latency-us" => lat = v,
            _ => {
                i += 1;
                continue;
            }
        }
        i += 2;
    }
    let num = |v: Option<String>, d: f64| v.and_then(|s| s.parse().ok()).unwrap_or(d);
    let model = model.unwrap_or_else(|| "ebm".into());
    let models = if model == "all" {
        common::infer_configs(root)
            .into_iter()
            .map(|(n, _)| n)
            .collect()
    } else if model == "reference" {
        common::reference_configs(root)
    } else {
        model.split(',').map(str::to_string).collect()
    };
    Opts {
        secs: num(secs, 60.0),
        models,
        camera_hz: num(cam, 30.0),
        infer_hz: num(inf, 30.0),
        restart_rows: rst.and_then(|s| s.parse().ok()).unwrap_or(0),
        jpeg_threads: jt.and_then(|s| s.parse().ok()),
        cpu_dma_latency_us: lat.and_then(|s| s.parse().ok()).unwrap_or(-1),
    }
}

fn ms(ns: Option<u64>) -> f64 {
    ns.map_or(f64::NAN, |v| v as f64 / 1e6)
}

fn stage_json(h: &LatencyHistogram) -> serde_json::Value {
    serde_json::json!({
        "n": h.count(),
        "p50_ms": ms(h.quantile_ns(0.5)),
        "p99_ms": ms(h.quantile_ns(0.99)),
        "max_ms": ms(h.max_ns()),
    })
}

fn run_one(root: &Path, name: &str, o: &Opts) -> serde_json::Value {
    let mut params = common::model_params(root, name);
    params.node.inference_rate_hz = o.infer_hz;
    params.node.validate().expect("node params");
    if let Some(n) = o.jpeg_threads {
        params.preprocess.jpeg_threads = n;
    }
    params.io.cpu_dma_latency_us = o.cpu_dma_latency_us;
    params.io.validate().expect("io params");
    // as `live::run`: held for the run
    let _cpu_latency = params.io.cpu_latency_request_us().map(|us| {
        e2e_steer::live::cpu_latency::CpuLatencyRequest::hold(us).expect("cpu_dma_latency")
    });
    let frames: Vec<Vec<u8>> = ["left_curve", "right_curve", "shadows", "straight"]
        .iter()
        .map(|n| std::fs::read(root.join(format!("tests/data/frames/{n}.jpg"))).expect("frame"))
        .map(|f| match o.restart_rows {
            0 => f,
            n => e2e_steer::camera::restart::with_restart_rows(&f, n).expect("restart markers"),
        })
        .collect();

    let rss_start = rss_bytes();
    let pre = e2e_steer::workers::preprocessor(&params.preprocess).expect("preprocessor");
    let model = SteeringModel::load(&params.model).expect("model");
    let rss_loaded = rss_bytes();

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let _guard = rt.enter();
    let clock = MonotonicClock;
    let stages = Arc::new(Mutex::new(Stages::default()));
    let engaged = Arc::new(AtomicBool::new(false));
    let sim_stop = Arc::new(tokio::sync::Notify::new());
    let sim = {
        let stop = Arc::clone(&sim_stop);
        sim_bus::spawn(&rt, clock, async move { stop.notified().await })
    };
    let mut node_bus = ProbeBus {
        inner: sim.node_bus,
        stages: Arc::clone(&stages),
        engaged: Arc::clone(&engaged),
        steering_id: steering_cmd_id(),
    };
    let sim_task = sim.task;

    let (ctrl_tx, ctrl_rx) = mpsc::channel::<ControlInput>(256);
    let (out_tx, mut out_rx) = mpsc::channel::<NodeOutput>(256);
    let shared = Arc::new(SharedSlot::default());
    let stop = Arc::new(AtomicBool::new(false));
    let perception = Perception::new(pre, model, params.node.max_frame_age_ns());
    let inf_thread = inference::spawn(
        perception,
        &shared,
        ctrl_tx.clone(),
        &params.node,
        &stop,
        None,
    )
    .expect("inference thread");

    // The camera: 30 Hz, through the node's own camera callback (copy into
    // the slot, tell the control loop a frame arrived, wake the inference
    // thread), with the message a subscription would hand it.
    let frames_sent = Arc::new(AtomicU64::new(0));
    let cam_stop = Arc::new(AtomicBool::new(false));
    let cam_thread = {
        let mut on_frame = e2e_steer::live::camera::on_compressed(
            Arc::clone(&shared),
            ctrl_tx.clone(),
            Arc::new(CameraRejects::default()),
        );
        let (stop, sent) = (Arc::clone(&cam_stop), Arc::clone(&frames_sent));
        let period_ns = (1e9 / o.camera_hz).round() as u64;
        std::thread::Builder::new()
            .name("camera".into())
            .spawn(move || {
                let t0 = monotonic_ns();
                let mut i: u64 = 0;
                while !stop.load(Ordering::Relaxed) {
                    let due = t0 + i * period_ns;
                    let now = monotonic_ns();
                    if due > now {
                        std::thread::sleep(Duration::from_nanos(due - now));
                    }
                    let stamp_ns = realtime_ns();
                    let msg = CompressedImage {
                        header: Header {
                            stamp: Time::from_ns(stamp_ns),
                            frame_id: "interfacea_link2".into(),
                        },
                        format: "jpeg".into(),
                        data: frames[i as usize % frames.len()].clone(),
                    };
                    let info = RxInfo {
                        recv_unix_ns: stamp_ns,
                        source_unix_ns: Some(stamp_ns),
                        sequence: i as i64,
                        publisher: [0; 24],
                    };
                    on_frame(msg, info);
                    sent.fetch_add(1, Ordering::Relaxed);
                    i += 1;
                }
            })
            .expect("camera thread")
    };

    // Outputs: engagement state, the last diagnostics.
    let last_diag = Arc::new(Mutex::new(None));
    let commands = Arc::new(AtomicU64::new(0));
    let out_task = {
        let (engaged, last_diag, commands) = (
            Arc::clone(&engaged),
            Arc::clone(&last_diag),
            Arc::clone(&commands),
        );
        rt.spawn(async move {
            let mut transitions = Vec::new();
            while let Some(o) = out_rx.recv().await {
                match o {
                    NodeOutput::SteeringCommand(c) => {
                        commands.fetch_add(1, Ordering::Relaxed);
                        engaged.store(c.engaged, Ordering::Relaxed);
                    }
                    NodeOutput::Pacmod(PacmodEvent::Transition { to, .. }) => {
                        engaged.store(to == EngagementState::Engaged, Ordering::Relaxed);
                        transitions.push(format!("{to:?}"));
                    }
                    NodeOutput::Diagnostics(d) => {
                        if let Ok(mut l) = last_diag.lock() {
                            *l = Some(*d);
                        }
                    }
                    _ => {}
                }
            }
            transitions
        })
    };

    // The operator: engage after 1 s, retry every second while not engaged.
    // Second by second: RSS and progress.
    let rss = Arc::new(Mutex::new(Vec::<(f64, u64)>::new()));
    let t_start = monotonic_ns();
    let script = {
        let (tx, engaged, rss, sent, commands) = (
            ctrl_tx.clone(),
            Arc::clone(&engaged),
            Arc::clone(&rss),
            Arc::clone(&frames_sent),
            Arc::clone(&commands),
        );
        let secs = o.secs;
        async move {
            let mut k = 0u64;
            let mut engaged_at = None;
            loop {
                tokio::time::sleep_until(
                    tokio::time::Instant::now()
                        + Duration::from_nanos(
                            (t_start + (k + 1) * 1_000_000_000).saturating_sub(monotonic_ns()),
                        ),
                )
                .await;
                k += 1;
                let t = (monotonic_ns() - t_start) as f64 * 1e-9;
                let r = rss_bytes();
                if let Ok(mut v) = rss.lock() {
                    v.push((t, r));
                }
                let eng = engaged.load(Ordering::Relaxed);
                if eng && engaged_at.is_none() {
                    engaged_at = Some(t);
                }
                println!(
                    "{}",
                    serde_json::json!({"t_s": (t * 10.0).round() / 10.0, "rss_mb": r as f64 / 1e6,
                        "frames": sent.load(Ordering::Relaxed), "commands": commands.load(Ordering::Relaxed),
                        "engaged": eng})
                );
                if !eng {
                    let _ = tx.try_send(ControlInput::Engage(true));
                }
                if t >= secs {
                    return engaged_at;
                }
            }
        }
    };
    drop(ctrl_tx);

    let mut probe = Probe {
        core: ControlCore::new(&params.control_core(), None, clock.now_ns()),
        stages: Arc::clone(&stages),
        steering_id: steering_cmd_id(),
    };
    let (engaged_at, report) = rt.block_on(async {
        let (done_tx, done_rx) = tokio::sync::oneshot::channel();
        let stop_fut = async move {
            let _ = done_rx.await;
        };
        let drive_fut = control_loop(
            &mut node_bus,
            &mut probe,
            &clock,
            ctrl_rx,
            out_tx,
            stop_fut,
            || {},
        );
        let script_fut = async move {
            let r = script.await;
            let _ = done_tx.send(());
            r
        };
        tokio::join!(script_fut, drive_fut)
    });
    let engaged_end = probe.core.state() == EngagementState::Engaged;
    cam_stop.store(true, Ordering::Relaxed);
    let _ = cam_thread.join();
    stop.store(true, Ordering::Relaxed);
    shared.fresh.notify_all();
    let _ = inf_thread.join();
    sim_stop.notify_one();
    let (_, sim) = rt.block_on(sim_task).expect("sim task");
    let lat = probe.core.latency();
    let node_own = serde_json::json!({
        "preprocess": stage_json(&lat.preprocess),
        "inference": stage_json(&lat.inference),
        "end_to_end": stage_json(&lat.end_to_end),
    });
    drop(probe);
    let transitions = rt.block_on(out_task).unwrap_or_default();
    let diag = last_diag.lock().ok().and_then(|d| *d);
    let s = stages.lock().expect("stages");
    let rss = rss.lock().expect("rss").clone();
    let rss_max = rss.iter().map(|r| r.1).max().unwrap_or(0);
    let rss_end = rss.last().map_or(0, |r| r.1);
    // growth: after 5 s of warm-up to the end
    let rss_5s = rss.iter().find(|r| r.0 >= 5.0).map_or(rss_loaded, |r| r.1);
    let slot = shared.slot.lock().map(|s| s.stats()).ok();
    let summary = serde_json::json!({
        "summary": true,
        "model": name,
        "secs": o.secs,
        "camera_hz": o.camera_hz,
        "inference_rate_hz": o.infer_hz,
        "jpeg_restart_rows": o.restart_rows,
        "jpeg_threads": params.preprocess.jpeg_threads,
        "cpu_dma_latency_us": o.cpu_dma_latency_us,
        "frames_sent": frames_sent.load(Ordering::Relaxed),
        "slot": slot.map(|s| serde_json::json!({"received": s.received, "taken": s.taken, "not_newest": s.not_newest})),
        "commands": commands.load(Ordering::Relaxed),
        "drive": {"frames_in": report.run.frames_in, "frames_out": report.run.frames_out,
            "send_errors": report.run.send_errors, "outputs_dropped": report.run.outputs_dropped,
            "disengaged_cleanly": report.disengaged_cleanly()},
        "perception": diag.map(|d| serde_json::to_value(d.perception).unwrap_or_default()),
        "can_tx_frames": diag.map(|d| d.can_tx_frames),
        "can_rx_frames": diag.map(|d| d.can_rx_frames),
        "engaged_at_s": engaged_at,
        "engaged_at_end": engaged_end,
        "sim_enable_edges": sim.counters().enable_edges,
        "transitions": transitions,
        "watchdog_trips": diag.map(|d| d.watchdog_trips),
        "latency": {
            "recv_to_preprocessed": stage_json(&s.recv_to_pre),
            "preprocessed_to_inferred": stage_json(&s.pre_to_inf),
            "inferred_to_latched": stage_json(&s.inf_to_latched),
            "latched_to_handed": stage_json(&s.latched_to_handed),
            "handed_to_written": stage_json(&s.handed_to_written),
            "end_to_end_written": stage_json(&s.end_to_end),
            "end_to_end_written_engaged": stage_json(&s.engaged_e2e),
        },
        "node_histograms": node_own,
        "rss_mb": {
            "start": rss_start as f64 / 1e6,
            "model_loaded": rss_loaded as f64 / 1e6,
            "at_5s": rss_5s as f64 / 1e6,
            "end": rss_end as f64 / 1e6,
            "max": rss_max as f64 / 1e6,
            "growth_5s_to_end": (rss_end as f64 - rss_5s as f64) / 1e6,
        },
    });
    println!("{summary}");
    let row = |label: &str, h: &LatencyHistogram| {
        println!(
            "  {label:<34} {:>6} {:>8.3} {:>8.3} {:>8.3}",
            h.count(),
            ms(h.quantile_ns(0.5)),
            ms(h.quantile_ns(0.99)),
            ms(h.max_ns())
        )
    };
    println!(
        "model {name}: {:.0} s, camera {} Hz, inference {} Hz, JPEG restart rows {}, jpeg_threads {}, cpu_dma_latency_us {}",
        o.secs, o.camera_hz, o.infer_hz, o.restart_rows, params.preprocess.jpeg_threads, o.cpu_dma_latency_us
    );
    println!(
        "  {:<34} {:>6} {:>8} {:>8} {:>8}",
        "stage", "n", "p50 ms", "p99 ms", "max ms"
    );
    row("received -> pre-processed", &s.recv_to_pre);
    row("pre-processed -> inferred", &s.pre_to_inf);
    row("inferred -> command latched", &s.inf_to_latched);
    row("latched -> STEERING_CMD handed", &s.latched_to_handed);
    row("handed -> written (send returned)", &s.handed_to_written);
    row("END TO END received -> written", &s.end_to_end);
    row("  of which while engaged", &s.engaged_e2e);
    println!(
        "  RSS MB: start {:.1}, model loaded {:.1}, at 5 s {:.1}, end {:.1}, max {:.1}",
        rss_start as f64 / 1e6,
        rss_loaded as f64 / 1e6,
        rss_5s as f64 / 1e6,
        rss_end as f64 / 1e6,
        rss_max as f64 / 1e6
    );
    drop(s);
    drop(_guard);
    rt.shutdown_timeout(Duration::from_secs(1));
    summary
}

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let o = opts(&root);
    for m in &o.models {
        run_one(&root, m, &o);
    }
}
