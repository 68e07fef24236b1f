//! `hil --scenario FILE --can IFACE`: the real-time mode. The node under
//! test is an unmodified `e2e-steer run --params P --can IFACE` process
//! (started here, or already running with `--external-node`). The harness
//! runs the same core [`HilWorld`] on `CLOCK_MONOTONIC` as the PACMod on
//! the SocketCAN interface (the CAN driver loop the node and `pacmod-sim`
//! use), renders and publishes the camera as `sensor_msgs/CompressedImage`
//! (stamp = capture time) and the poses as `geometry_msgs/PoseStamped` over
//! DDS, sends the safety driver's engage requests as the node's
//! `e2e_steer_msgs/EngageRequest` with its token, and scores what it
//! observes: the node's frames on the bus (STEERING_CMD feeds the simulated
//! actuator), `/e2e_steer/steering_cmd` and `/e2e_steer/interventions`.
//! The record is scored and written by the same code as `--fast`
//! ([`super::outputs::write_all`]).
//!
//! Threads: the CAN loop ([`crate::can::driver::drive`] on a tokio runtime)
//! owns the world; a dispatcher task publishes poses and engage requests
//! and hands captures to the render thread through a newest-wins slot (a
//! capture the renderer cannot take in time is dropped, counted, and shows
//! as `not_sent` in frames.csv); the DDS subscription threads feed what
//! they hear into the CAN loop as inputs.

use super::fast::{corrupt, CAMERA_FRAME_ID};
use super::frames::{FrameStatus, HilFrame};
use super::outputs::{write_all, RunInfo, RunOutput};
use super::rt_world::{Observed, RtWorld};
use super::setup::{prepare, Prepared};
use super::wall::WallOffsets;
use crate::can::clock::{monotonic_ns, realtime_ns, step_realtime, MonotonicClock};
use crate::can::driver::{drive, DriveIo};
use crate::can::{SocketCanBus, SocketCanConfig};
use crate::config::{CameraType, DdsDiscovery};
use crate::msgs::{
    Bool, CompressedImage, EngageRequest, Header, Intervention, Point, Pose as PoseMsg,
    PoseStamped, Quaternion, SteeringCommand, Time,
};
use crate::node::EngageAuth;
use crate::pacmod::Codec;
use crate::ros::{qos, RosEnv, RosNode, RosPublisher};
use crate::sim::world::{Capture, HilWorld, WorldOutput};
use crate::sim::{CameraPayload, Scores, SimCamera, Track};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// The engage token file the harness writes for the node it starts.
pub const ENGAGE_TOKEN: &str = "engage.token";
/// How long the node may take to start and be discovered, s.
pub const DISCOVERY_TIMEOUT_S: f64 = 120.0;

/// Options of a real-time run (what the command line accepts).
#[derive(Clone, Debug)]
pub struct RealtimeOptions {
    pub scenario: PathBuf,
    pub params: Option<PathBuf>,
    pub out: PathBuf,
    pub can: Option<String>,
    pub node_bin: Option<PathBuf>,
    pub external_node: bool,
    pub quiet: bool,
}

/// What a real-time run gives back besides its files.
pub struct RealtimeSummary {
    pub prepared: Prepared,
    pub info: RunInfo,
    pub scores: Scores,
    pub timing: serde_json::Value,
    pub wall_s: f64,
}

/// Newest-wins hand-over of captures to the render thread.
#[derive(Default)]
struct CaptureSlot {
    state: Mutex<SlotState>,
    cv: Condvar,
}

#[derive(Default)]
struct SlotState {
    next: Option<(Capture, u64)>,
    /// Captures overwritten before the renderer took them.
    dropped: Vec<(Capture, u64)>,
    stop: bool,
}

impl CaptureSlot {
    fn put(&self, c: Capture, now_ns: u64) {
        if let Ok(mut s) = self.state.lock() {
            if let Some(old) = s.next.replace((c, now_ns)) {
                s.dropped.push(old);
            }
            self.cv.notify_one();
        }
    }

    fn stop(&self) {
        if let Ok(mut s) = self.state.lock() {
            s.stop = true;
            self.cv.notify_all();
        }
    }

    /// The next capture, or None once stopped.
    fn take(&self) -> Option<(Capture, u64)> {
        let mut s = self.state.lock().ok()?;
        loop {
            if let Some(c) = s.next.take() {
                return Some(c);
            }
            if s.stop {
                return None;
            }
            s = self.cv.wait(s).ok()?;
        }
    }
}

/// What the render thread did.
#[derive(Default)]
struct RenderOut {
    frames: Vec<HilFrame>,
    camera: Vec<(u64, u64, Vec<u8>)>,
    render_ms: Vec<f64>,
    errors: u64,
}

/// The wall clock at monotonic `mono_ns` (the offset in effect now).
fn wall_ns(w: &Mutex<WallOffsets>, mono_ns: u64) -> u64 {
    w.lock().map_or(mono_ns, |w| w.wall_ns(mono_ns))
}

/// A wall-clock stamp back on the monotonic clock ([`WallOffsets::mono_ns`]).
fn mono_ns(w: &Mutex<WallOffsets>, stamp_ns: u64, now_ns: u64) -> u64 {
    w.lock().map_or(stamp_ns, |w| w.mono_ns(stamp_ns, now_ns))
}

fn stamp(ns: u64) -> Header {
    Header {
        stamp: Time::from_ns(ns),
        frame_id: CAMERA_FRAME_ID.to_string(),
    }
}

#[allow(clippy::too_many_arguments)]
fn render_thread(
    slot: Arc<CaptureSlot>,
    mut cam: SimCamera,
    tracks: Vec<Track>,
    publisher: RosPublisher<CompressedImage>,
    wall: Arc<Mutex<WallOffsets>>,
    keep_hz: f64,
) -> RenderOut {
    let mut out = RenderOut::default();
    let mut next_keep = 0u64;
    while let Some((cap, _)) = slot.take() {
        let t0 = monotonic_ns();
        let Some(track) = tracks.get(cap.leg) else {
            out.errors += 1;
            continue;
        };
        let jpeg = match cam.capture_jpeg(track, &cap.pose, cap.s_m, cap.frame) {
            Ok(j) => j,
            Err(e) => {
                out.errors += 1;
                tracing::warn!("hil: rendering frame {} failed: {e}", cap.frame);
                continue;
            }
        };
        if keep_hz > 0.0 && cap.t_ns >= next_keep {
            next_keep = cap.t_ns + (1e9 / keep_hz) as u64;
            out.camera.push((cap.t_ns, cap.frame, jpeg.to_vec()));
        }
        let data = if cap.corrupt {
            corrupt(jpeg)
        } else {
            jpeg.to_vec()
        };
        let msg = CompressedImage {
            header: stamp(wall_ns(&wall, cap.t_ns)),
            format: "jpeg".to_string(),
            data,
        };
        if let Err(e) = publisher.publish(msg) {
            out.errors += 1;
            tracing::warn!("hil: {e}");
        }
        let t1 = monotonic_ns();
        out.render_ms.push(t1.saturating_sub(t0) as f64 * 1e-6);
        out.frames.push(HilFrame::new(&cap, t1));
    }
    out
}

/// The harness's DDS side: its node, publishers and what it subscribed.
struct Dds {
    ros: RosNode,
    pose: RosPublisher<PoseStamped>,
    engage_req: RosPublisher<EngageRequest>,
    engage_bool: RosPublisher<Bool>,
}

fn pose_msg(t_ns: u64, p: &crate::sim::Pose) -> PoseStamped {
    PoseStamped {
        header: Header {
            stamp: Time::from_ns(t_ns),
            frame_id: "map".to_string(),
        },
        pose: PoseMsg {
            position: Point {
                x: p.x_m,
                y: p.y_m,
                z: 0.0,
            },
            orientation: Quaternion::from_yaw_rad(p.yaw_rad),
        },
    }
}

/// Kills (SIGTERM, then SIGKILL after `grace`) and reaps the node; its
/// stdout's last line is its run report (JSON).
fn stop_node(child: &mut Child, grace: Duration) -> Option<i32> {
    let pid = child.id() as libc::pid_t;
    // SAFETY: plain kill(2) on the pid of a child this process started and
    // has not reaped yet (so the pid cannot have been reused).
    unsafe {
        libc::kill(pid, libc::SIGTERM);
    }
    let t0 = Instant::now();
    loop {
        match child.try_wait() {
            Ok(Some(st)) => return st.code(),
            Ok(None) if t0.elapsed() < grace => std::thread::sleep(Duration::from_millis(50)),
            _ => {
                let _ = child.kill();
                return child.wait().ok().and_then(|s| s.code());
            }
        }
    }
}

fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let v: Vec<&str> = text.lines().collect();
    v[v.len().saturating_sub(lines)..].join("\n")
}

fn random_token() -> String {
    use rand::Rng;
    let mut rng = rand::rng();
    (0..32)
        .map(|_| char::from(b"0123456789abcdef"[rng.random_range(0..16)]))
        .collect()
}

fn percentile(v: &mut [f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v.get(i).copied()
}

/// Runs `o.scenario` in real time against a node process; `progress` gets
/// the share of the track driven.
pub fn run_realtime(o: &RealtimeOptions, progress: &mut dyn FnMut(f64)) -> Result<RealtimeSummary> {
    let Some(iface) = o.can.clone() else {
        bail!(
            "real time needs --can IFACE (the SocketCAN interface the node runs on), or use --fast"
        );
    };
    let mut prep = prepare(&o.scenario, o.params.as_deref(), &o.out)?;
    if prep.scenario.model.oracle.is_some() {
        bail!(
            "the scenario's model is the oracle, which steers in process only (--fast); \
             real time runs the node's ONNX model"
        );
    }
    if prep.scenario.camera.payload != CameraPayload::Jpeg {
        bail!(
            "camera.payload: raw is for --fast only: the real-time harness \
             publishes the camera's JPEGs (sensor_msgs/CompressedImage)"
        );
    }
    if prep.params.io.camera_type != CameraType::Compressed {
        bail!("real time publishes sensor_msgs/CompressedImage: the node's io.camera_type must be compressed");
    }
    let out = std::fs::canonicalize(&o.out)
        .with_context(|| format!("output folder {}", o.out.display()))?;
    prep.params.io.can_interface = iface.clone();
    // the node runs in the output folder: the model by its full path
    let model = &prep.params.model.path;
    prep.params.model.path = std::fs::canonicalize(model)
        .with_context(|| format!("the node's model {}", model.display()))?;
    let token = if o.external_node {
        match prep.params.io.engage_auth {
            EngageAuth::Token => {
                let p = Path::new(&prep.params.io.engage_token_file);
                let t = crate::live::read_engage_token(p)
                    .with_context(|| "the external node's engage token (io.engage_token_file)")?;
                Some(String::from_utf8_lossy(&t).into_owned())
            }
            EngageAuth::Open => None,
        }
    } else {
        // the node this harness starts: its own token, DDS on this host only
        let t = random_token();
        let path = out.join(ENGAGE_TOKEN);
        std::fs::write(&path, format!("{t}\n"))
            .with_context(|| format!("cannot write {}", path.display()))?;
        {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600));
        }
        prep.params.io.engage_auth = EngageAuth::Token;
        prep.params.io.engage_token_file = ENGAGE_TOKEN.to_string();
        prep.params.io.dds_discovery = DdsDiscovery::Localhost;
        Some(t)
    };
    let params_file = out.join("node-params.yaml");
    prep.write_params(&params_file)?;
    let io = prep.params.io.clone();

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("cannot start the tokio runtime")?;
    let mut bus = {
        let _g = rt.enter();
        SocketCanBus::open(SocketCanConfig::new(iface.clone()))
            .with_context(|| format!("the CAN interface {iface}"))?
    };

    // DDS: the node's topics, the other way round
    let env = match io.dds_discovery {
        DdsDiscovery::Localhost => RosEnv::from_env()?.restricted_to_localhost(),
        DdsDiscovery::Environment => RosEnv::from_env()?,
    };
    let mut ros = RosNode::new(&env, "/").context("the harness's DDS participant")?;
    let camera_pub = ros.publisher::<CompressedImage>(&io.camera_topic, qos::sensor_data())?;
    let dds = Dds {
        pose: ros.publisher::<PoseStamped>(&io.pose_topic, qos::sensor_data())?,
        engage_req: ros
            .publisher::<EngageRequest>(&io.engage_request_topic, qos::engage_request())?,
        engage_bool: ros.publisher::<Bool>(&io.engage_topic, qos::engage_request())?,
        ros,
    };
    let Dds {
        mut ros,
        pose: pose_pub,
        engage_req,
        engage_bool,
    } = dds;
    let ros_offset_ns = realtime_ns().saturating_sub(monotonic_ns());
    let wall = Arc::new(Mutex::new(WallOffsets::new(ros_offset_ns)));
    let (obs_tx, obs_rx) = tokio::sync::mpsc::channel::<Observed>(4096);
    {
        let tx = obs_tx.clone();
        let w = Arc::clone(&wall);
        ros.subscribe::<SteeringCommand, _>(
            "/e2e_steer/steering_cmd",
            qos::command(),
            move |m, _| {
                let capture_ns = mono_ns(&w, m.header.stamp.to_ns(), monotonic_ns());
                let age_ns = (m.frame_age_s.max(0.0) * 1e9) as u64;
                let _ = tx.try_send(Observed::Command {
                    recv_ns: monotonic_ns(),
                    capture_ns,
                    latch_ns: capture_ns + age_ns,
                    setpoint_rad: m.commanded_angle_rad,
                    model_rad: m.model_angle_rad,
                    engaged: m.engaged,
                });
            },
        )?;
        let tx = obs_tx.clone();
        let w = Arc::clone(&wall);
        ros.subscribe::<Intervention, _>(
            "/e2e_steer/interventions",
            qos::events(),
            move |m, _| {
                let recv = monotonic_ns();
                let t = mono_ns(&w, m.header.stamp.to_ns(), recv);
                // a stamp on another clock than ours: when it was heard
                let t_ns = if t > recv || recv - t > 5_000_000_000 {
                    recv
                } else {
                    t
                };
                let _ = tx.try_send(Observed::Intervention {
                    recv_ns: recv,
                    t_ns,
                    cause: m.cause,
                });
            },
        )?;
    }

    // the node under test
    let wall0 = Instant::now();
    let mut child = if o.external_node {
        None
    } else {
        let bin = match &o.node_bin {
            Some(b) => b.clone(),
            None => std::env::current_exe().context("this executable (the node to start)")?,
        };
        let stdout = std::fs::File::create(out.join("node-report.json"))?;
        let stderr = std::fs::File::create(out.join("node.log"))?;
        let c = Command::new(&bin)
            .arg("run")
            .arg("--params")
            .arg(&params_file)
            .arg("--can")
            .arg(&iface)
            .current_dir(&out)
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(stderr)
            .spawn()
            .with_context(|| format!("cannot start the node {}", bin.display()))?;
        Some(c)
    };
    let discovered = (|| -> Result<f64> {
        let t0 = Instant::now();
        loop {
            if let Some(c) = child.as_mut() {
                if let Some(st) = c.try_wait()? {
                    bail!(
                        "the node exited ({st}) before it was discovered; node.log:\n{}",
                        tail(&out.join("node.log"), 20)
                    );
                }
            }
            let ready = ros.subscription_count(&io.camera_topic) > 0
                && ros.subscription_count(&io.engage_request_topic) > 0
                && ros.publisher_count("/e2e_steer/steering_cmd") > 0
                && ros.publisher_count("/e2e_steer/interventions") > 0;
            if ready {
                return Ok(t0.elapsed().as_secs_f64());
            }
            if t0.elapsed().as_secs_f64() > DISCOVERY_TIMEOUT_S {
                bail!(
                    "the node was not discovered over DDS within {DISCOVERY_TIMEOUT_S} s \
                     (camera, engage, steering_cmd, interventions topics)"
                );
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    })();
    let discovery_s = match discovered {
        Ok(s) => s,
        Err(e) => {
            if let Some(c) = child.as_mut() {
                stop_node(c, Duration::from_secs(5));
            }
            return Err(e);
        }
    };
    // let the discovery settle both ways (matched readers) before the first frame
    std::thread::sleep(Duration::from_millis(500));

    // the world, on the monotonic clock
    let t_start = monotonic_ns();
    let world = HilWorld::new(prep.world.clone(), prep.legs.clone(), t_start);
    let codec = Codec::new(prep.params.pacmod.dbc_version);
    let mut rtw = RtWorld::new(world, &codec);
    let slot = Arc::new(CaptureSlot::default());
    let cam = SimCamera::new(&prep.scenario.camera).context("the camera")?;
    let tracks: Vec<Track> = prep.legs.iter().map(|(t, _)| t.clone()).collect();
    let render = {
        let slot = Arc::clone(&slot);
        let keep = prep.scenario.outputs.mcap_camera_hz;
        let w = Arc::clone(&wall);
        std::thread::Builder::new()
            .name("hil-render".into())
            .spawn(move || render_thread(slot, cam, tracks, camera_pub, w, keep))
            .context("the render thread")?
    };
    let (out_tx, mut out_rx) = tokio::sync::mpsc::channel::<WorldOutput>(4096);
    let lens: Vec<(f64, f64)> = prep
        .legs
        .iter()
        .map(|(t, _)| (t.start_s_m(), t.driven_length_m()))
        .collect();
    let total_m = prep.total_length_m().max(1.0);
    let progress_state = Arc::new(Mutex::new(0.0f64));
    let dispatcher = {
        let slot = Arc::clone(&slot);
        let token = token.clone();
        let ps = Arc::clone(&progress_state);
        let w = Arc::clone(&wall);
        rt.spawn(async move {
            let mut errors = 0u64;
            let mut engages = 0u64;
            let mut step_errors = Vec::new();
            while let Some(o) = out_rx.recv().await {
                match o {
                    WorldOutput::Capture(c) => {
                        let done: f64 = lens.iter().take(c.leg).map(|l| l.1).sum();
                        let here = lens
                            .get(c.leg)
                            .map_or(0.0, |l| (c.s_m - l.0).clamp(0.0, l.1));
                        if let Ok(mut p) = ps.lock() {
                            *p = ((done + here) / total_m).clamp(0.0, 1.0);
                        }
                        slot.put(c, monotonic_ns());
                    }
                    WorldOutput::Pose { t_ns, pose } => {
                        if pose_pub
                            .publish(pose_msg(wall_ns(&w, t_ns), &pose))
                            .is_err()
                        {
                            errors += 1;
                        }
                    }
                    WorldOutput::WallClockStep { step_ns } => {
                        // the computer's wall clock, which the node reads too
                        match step_realtime(step_ns) {
                            Ok(()) => {
                                let offset = realtime_ns().saturating_sub(monotonic_ns());
                                if let Ok(mut w) = w.lock() {
                                    w.record(offset);
                                }
                                tracing::info!(step_ns, "hil: stepped the wall clock");
                            }
                            Err(e) => {
                                tracing::error!("hil: stepping the wall clock failed: {e}");
                                step_errors.push(e.to_string());
                            }
                        }
                    }
                    WorldOutput::Engage(on) => {
                        engages += 1;
                        let r = match &token {
                            Some(t) => engage_req
                                .publish(EngageRequest {
                                    engage: on,
                                    token: t.clone(),
                                    source: "e2e-steer hil".to_string(),
                                })
                                .is_err(),
                            None => engage_bool.publish(Bool { data: on }).is_err(),
                        };
                        if r {
                            errors += 1;
                        }
                    }
                }
            }
            (
                errors,
                engages,
                step_errors,
                pose_pub,
                engage_req,
                engage_bool,
            )
        })
    };
    let limit_ns = t_start + (prep.max_duration_s() * 1e9) as u64;
    let report = {
        let child_ref = &mut child;
        let pr = &mut *progress;
        let ps = Arc::clone(&progress_state);
        let stop = async move {
            loop {
                tokio::time::sleep(Duration::from_millis(200)).await;
                if let Ok(p) = ps.lock() {
                    pr(*p);
                }
                if monotonic_ns() >= limit_ns {
                    tracing::warn!("hil: the run hit its time limit");
                    break;
                }
                if let Some(c) = child_ref.as_mut() {
                    if let Ok(Some(st)) = c.try_wait() {
                        tracing::error!("hil: the node exited during the run ({st})");
                        break;
                    }
                }
            }
        };
        rt.block_on(drive(
            &mut bus,
            &mut rtw,
            &MonotonicClock,
            DriveIo {
                inputs: Some(obs_rx),
                outputs: Some(out_tx),
            },
            stop,
        ))
    };
    let end_ns = monotonic_ns();
    progress(1.0);
    let node_died = child
        .as_mut()
        .is_some_and(|c| matches!(c.try_wait(), Ok(Some(_))));
    slot.stop();
    let rendered = render
        .join()
        .map_err(|_| anyhow::anyhow!("the render thread panicked"))?;
    let (pub_errors, engages, step_errors, pose_pub, engage_req, engage_bool) =
        rt.block_on(dispatcher).context("the dispatcher task")?;
    // the operator disengages at the end; late messages still arrive
    let _ = engage_bool.publish(Bool { data: false });
    std::thread::sleep(Duration::from_millis(500));
    let node_exit = child
        .as_mut()
        .map(|c| stop_node(c, Duration::from_secs(15)));
    drop((pose_pub, engage_req, engage_bool));
    drop(obs_tx);
    ros.shutdown();
    let wall_s = wall0.elapsed().as_secs_f64();

    // the frames: rendered and sent, or dropped by the harness
    let mut frames = rendered.frames;
    let dropped = slot
        .state
        .lock()
        .map(|mut s| std::mem::take(&mut s.dropped))
        .unwrap_or_default();
    let not_sent = dropped.len();
    for (c, t) in dropped {
        let mut f = HilFrame::new(&c, t);
        f.status = FrameStatus::NotSent;
        frames.push(f);
    }
    frames.sort_by_key(|f| f.frame);
    let steering_cmds = rtw.steering_cmds();
    let (mut record, frames, can_tx) = rtw.finish(end_ns, frames);
    let node_report: Option<serde_json::Value> =
        std::fs::read_to_string(out.join("node-report.json"))
            .ok()
            .and_then(|t| t.lines().last().and_then(|l| serde_json::from_str(l).ok()));
    if let Some(cam) = node_report.as_ref().map(|r| &r["camera"]) {
        let n = |k: &str| cam[k].as_u64().unwrap_or(0);
        record.drops.not_newest = n("dropped_not_newest");
        record.drops.stale = n("dropped_stale");
        record.drops.decode_error = n("decode_errors");
        record.drops.inference_error = n("inference_errors");
    }
    let mut render_ms = rendered.render_ms.clone();
    let sim_s = end_ns.saturating_sub(t_start) as f64 * 1e-9;
    let timing = serde_json::json!({
        "mode": "realtime",
        "can_interface": iface,
        "run_s": sim_s,
        "wall_s": wall_s,
        "discovery_s": discovery_s,
        "node_started_here": !o.external_node,
        "node_died_during_run": node_died,
        "node_exit_code": node_exit.flatten(),
        "world_finished": report.end == crate::can::driver::DriveEnd::Finished,
        "frames_rendered": render_ms.len(),
        "frames_not_sent": not_sent,
        "render_errors": rendered.errors,
        "render_ms_p50": percentile(&mut render_ms, 0.5),
        "render_ms_p99": percentile(&mut render_ms, 0.99),
        "publish_errors": pub_errors,
        "wall_clock_steps": wall.lock().map_or(0, |w| w.steps()),
        "wall_clock_step_errors": step_errors,
        "engage_requests": engages,
        "node_frames_on_bus": can_tx.len(),
        "steering_cmd_frames": steering_cmds,
        "harness_can": {
            "frames_out": report.frames_out,
            "frames_in": report.frames_in,
            "send_errors": report.send_errors,
            "outputs_dropped": report.outputs_dropped,
            "deadline_late_max_ms": report.deadline_late_max_ns as f64 * 1e-6,
            "deadlines_late_over_5ms": report.deadlines_late_over_5ms,
        },
        "node_report": node_report,
    });
    let info = RunInfo::new(
        &prep,
        "realtime",
        format!(
            "measured: the node process's own perception and transport on this machine \
             (camera stamp = capture, to STEERING_CMD on {iface})"
        ),
    );
    let ro = RunOutput {
        info: info.clone(),
        record: &record,
        frames: &frames,
        can_tx: &can_tx,
        camera: &rendered.camera,
        ros_offset_ns,
        timing: timing.clone(),
    };
    let scores = write_all(&prep, &ro, &out)?;
    if let Some(e) = step_errors.first() {
        bail!(
            "the scenario's wall_clock_step could not step the wall clock ({e}): it needs \
             CAP_SYS_TIME (root; the project's VM runs the harness as root); outputs in {}",
            out.display()
        );
    }
    if node_died {
        bail!(
            "the node exited during the run (outputs in {}); node.log:\n{}",
            out.display(),
            tail(&out.join("node.log"), 20)
        );
    }
    Ok(RealtimeSummary {
        prepared: prep,
        info,
        scores,
        timing,
        wall_s,
    })
}
