//! The live node (`e2e-steer run`): the node core between ROS 2 and the
//! PACMod bus. Threads and tasks:
//!
//! - subscription threads (ROS 2): the camera callback writes the single
//!   frame slot; pose and engage requests go to the control loop;
//! - the inference thread: newest frame at the configured rate ->
//!   [`Perception`] -> estimate to the control loop;
//! - the control loop (tokio): [`ControlCore`] on the CAN bus through
//!   `can::driver::drive` (30 Hz commands, engagement, watchdogs);
//! - the output thread: ROS 2 publishing, the fsync'd intervention log,
//!   the systemd watchdog ping.
//!
//! `--sim-pacmod` runs the simulated PACMod on an in-process bus instead of
//! SocketCAN (tests, demos, HIL without a car); driver torque can then be
//! injected on `/pacmod_sim/driver_torque` (std_msgs/Float64, raw torque
//! held for 0.5 s).

pub mod camera;
pub mod control_loop;
pub mod cpu_latency;
pub mod crop_tap;
pub mod inference;
pub mod intervention_log;
pub mod outputs;
pub mod sim_bus;
pub mod tap;

pub use crate::config::{CameraType, IoParams};
pub use intervention_log::{InterventionLog, InterventionLogError};

use crate::can::clock::{Clock, MonotonicClock};
use crate::can::{InProcBus, SocketCanBus, SocketCanConfig, TimedFrame};
use crate::config::Params;
use crate::model::SteeringModel;
use crate::msgs::{
    Bool, CanFrameMsg, CompressedImage, DiagnosticArray, EngageRequest, Float64, Image,
    Intervention, PoseStamped, SteeringCommand,
};
use crate::node::control::StageLatency;
use crate::node::{ControlCore, ControlInput, NodeOutput, Perception};
use crate::pacmod::endpoints::SimInput;
use crate::ros::systemd::SdNotifier;
use crate::ros::{qos, RosEnv, RosNode};
use crate::speed::{SpeedCore, Trajectory};
use camera::{CameraRejects, SharedSlot};
use control_loop::{control_loop, ControlLoopReport};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;
use tap::{TapBus, TapDir};
use tokio::sync::mpsc;

/// Start-up failures (the only reasons `run` returns an error).
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error("pre-processing: {0}")]
    Preprocess(String),
    #[error("model: {0}")]
    Model(#[from] crate::model::ModelError),
    #[error("expert trajectory: {0}")]
    Trajectory(String),
    #[error("CAN: {0}")]
    Can(#[from] crate::can::SocketCanError),
    #[error("ROS 2: {0}")]
    Ros(#[from] crate::ros::RosError),
    #[error("ROS 2 environment: {0}")]
    RosEnv(#[from] crate::ros::RosEnvError),
    #[error("intervention log: {0}")]
    Log(#[from] InterventionLogError),
    #[error("cannot start the async runtime or a thread: {0}")]
    Runtime(std::io::Error),
    #[error("parameter `io.engage_token_file`: {0}")]
    EngageToken(String),
}

/// The shortest token accepted (`io.engage_token_file`).
pub const MIN_TOKEN_LEN: usize = 16;

/// Reads the engage token: the file's first line, at least
/// [`MIN_TOKEN_LEN`] bytes. A file that others may read is a warning.
pub fn read_engage_token(path: &std::path::Path) -> Result<Vec<u8>, LiveError> {
    let err = |m: String| LiveError::EngageToken(format!("{}: {m}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| {
        err(format!(
            "{e} (write a random token there, e.g. `head -c 24 /dev/urandom | base64 > FILE; chmod 600 FILE`, \
             or set io.engage_auth: open for a simulation)"
        ))
    })?;
    let token = text.lines().next().unwrap_or("").trim().as_bytes().to_vec();
    if token.len() < MIN_TOKEN_LEN {
        return Err(err(format!(
            "the token must be at least {MIN_TOKEN_LEN} characters on the first line, got {}",
            token.len()
        )));
    }
    {
        use std::os::unix::fs::PermissionsExt;
        if let Ok(m) = std::fs::metadata(path) {
            if m.permissions().mode() & 0o077 != 0 {
                tracing::warn!(file = %path.display(), "the engage token file is readable by others (chmod 600)");
            }
        }
    }
    Ok(token)
}

/// How to run.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Simulated PACMod on an in-process bus instead of SocketCAN.
    pub sim_pacmod: bool,
    /// Stop after this long (tests, benches); `None` = until SIGINT/SIGTERM.
    pub duration: Option<Duration>,
}

/// What a run did, printed on exit.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RunReport {
    /// CAN frames received / sent by the control loop.
    pub can_frames_in: u64,
    pub can_frames_out: u64,
    /// Camera frames: received, used, dropped by reason.
    pub camera: CameraReport,
    pub commands_published: u64,
    pub interventions: u64,
    pub preprocess: crate::node::control::StageLatency,
    pub inference: crate::node::control::StageLatency,
    pub end_to_end: crate::node::control::StageLatency,
    /// The control loop's deadlines (periodic frames, watchdogs) and how
    /// late it woke for them: `control_late_max_ms` above 7 ms is a gap over
    /// 40 ms between STEERING_CMD frames.
    pub control_deadlines: u64,
    pub control_late_max_ms: f64,
    pub control_late_over_5ms: u64,
    /// Steps of the wall clock back by more than a second (the camera's
    /// best-effort subscription then goes quiet: `outputs::WallClockWatch`).
    pub wall_clock_steps_back: u64,
}

/// The camera frames of a run: every message the camera callback got is
/// either `rejected_format` or went into the slot (`into_slot`); of
/// those, `used` gave a steering estimate, and the others were dropped for
/// one reason each (`not_newest`: overwritten or not taken by the rate gate
/// before the next frame; `stale`: too old; `decode_errors`;
/// `inference_errors`; `pending`: still in the slot at the end).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct CameraReport {
    pub received: u64,
    pub rejected_format: u64,
    /// Larger than `node.max_camera_message_mib`.
    pub rejected_oversize: u64,
    pub into_slot: u64,
    pub used: u64,
    pub dropped_not_newest: u64,
    pub dropped_stale: u64,
    pub decode_errors: u64,
    pub inference_errors: u64,
    pub pending: u64,
    /// `FrameSeen` inputs the control loop's full channel dropped (the
    /// frame itself still reached the slot).
    pub control_inputs_dropped: u64,
}

impl CameraReport {
    pub fn new(
        c: &crate::node::PerceptionCounters,
        rejected_format: u64,
        rejected_oversize: u64,
        inputs_dropped: u64,
    ) -> Self {
        let accounted = c.estimates
            + c.dropped_not_newest
            + c.dropped_stale
            + c.decode_errors
            + c.inference_errors;
        Self {
            received: c.frames_received + rejected_format + rejected_oversize,
            rejected_format,
            rejected_oversize,
            into_slot: c.frames_received,
            used: c.estimates,
            dropped_not_newest: c.dropped_not_newest,
            dropped_stale: c.dropped_stale,
            decode_errors: c.decode_errors,
            inference_errors: c.inference_errors,
            pending: c.frames_received.saturating_sub(accounted),
            control_inputs_dropped: inputs_dropped,
        }
    }
}

/// Runs the live node until stopped: build, start, run, shut down. Returns
/// an error only for start-up failures; bad input at run time is counted
/// and logged.
pub fn run(params: &Params, opts: &RunOptions) -> Result<RunReport, LiveError> {
    let built = Built::new(params)?;
    let (mut node, io) = Started::new(params, opts, built)?;
    let report = node.run(io, opts.duration);
    Ok(node.shut_down(report))
}

/// The control loop's ends of its channels.
struct LoopIo {
    inputs: mpsc::Receiver<ControlInput>,
    outputs: mpsc::Sender<NodeOutput>,
}

/// What start-up loads and checks before anything runs.
struct Built {
    /// The engage token (`io.engage_auth: token`).
    engage_token: Option<Arc<Vec<u8>>>,
    perception: Perception,
    speed: Option<SpeedCore>,
    log: InterventionLog,
    /// Held until the node stops.
    cpu_latency: Option<cpu_latency::CpuLatencyRequest>,
}

impl Built {
    fn new(params: &Params) -> Result<Self, LiveError> {
        let pre = crate::workers::preprocessor(&params.preprocess)
            .map_err(|e| LiveError::Preprocess(e.to_string()))?;
        let model = SteeringModel::load(&params.model)?;
        tracing::info!(
            model = %params.model.path.display(),
            formulation = ?model.formulation(),
            optimized = model.is_optimized(),
            "model loaded"
        );
        let speed = if params.speed.enabled {
            let file = params.speed.trajectory_file.clone().unwrap_or_default();
            let traj =
                Trajectory::from_csv_path(std::path::Path::new(&file), params.speed.min_points)
                    .map_err(|e| LiveError::Trajectory(e.to_string()))?;
            Some(
                SpeedCore::new(params.speed.clone(), &traj)
                    .map_err(|e| LiveError::Trajectory(e.to_string()))?,
            )
        } else {
            None
        };
        let engage_token = match params.io.engage_auth {
            crate::node::EngageAuth::Token => Some(Arc::new(read_engage_token(
                std::path::Path::new(&params.io.engage_token_file),
            )?)),
            crate::node::EngageAuth::Open => {
                tracing::warn!(
                    "io.engage_auth: open: any std_msgs/Bool true on {} engages (simulation only)",
                    params.io.engage_topic
                );
                None
            }
        };
        Ok(Self {
            engage_token,
            perception: Perception::new(pre, model, params.node.max_frame_age_ns()),
            speed,
            log: InterventionLog::open(&params.io.intervention_log)?,
            cpu_latency: params
                .io
                .cpu_latency_request_us()
                .and_then(cpu_latency::hold_or_warn),
        })
    }
}

/// The node's end of the PACMod bus.
enum Bus {
    Socket(TapBus<SocketCanBus>),
    InProc(TapBus<InProcBus>),
}

/// The started node: bus, ROS 2, threads, and the control core to run.
struct Started {
    rt: tokio::runtime::Runtime,
    bus: Bus,
    sim_task: Option<
        tokio::task::JoinHandle<(crate::can::driver::DriveReport, crate::pacmod::PacmodSim)>,
    >,
    ros: RosNode,
    core: ControlCore,
    shared: Arc<SharedSlot>,
    rejects: Arc<CameraRejects>,
    stop: Arc<AtomicBool>,
    inference: JoinHandle<crate::node::PerceptionCounters>,
    outputs: JoinHandle<outputs::OutputReport>,
    tap: Option<JoinHandle<()>>,
    crop: Option<JoinHandle<()>>,
    _cpu_latency: Option<cpu_latency::CpuLatencyRequest>,
    /// The output thread's request to stop: the wall clock stepped back
    /// (`io.exit_on_wall_clock_step_back`).
    step_back: Arc<tokio::sync::Notify>,
}

impl Started {
    /// In this order: the CAN bus (a missing interface is a start-up error
    /// before anything else runs), ROS 2, the threads, the control core,
    /// then `READY=1`.
    fn new(params: &Params, opts: &RunOptions, built: Built) -> Result<(Self, LoopIo), LiveError> {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .map_err(LiveError::Runtime)?;
        let io = &params.io;
        let clock = MonotonicClock;
        let (tap_tx, tap_rx) = if io.publish_can_frames {
            let (t, r) = std::sync::mpsc::sync_channel::<(TapDir, TimedFrame)>(tap::TAP_CAPACITY);
            (Some(t), Some(r))
        } else {
            (None, None)
        };
        let (bus, sim) = if opts.sim_pacmod {
            let sim = {
                let _guard = rt.enter();
                sim_bus::spawn(&rt, clock, futures::future::pending())
            };
            tracing::warn!("running against the SIMULATED PACMod on an in-process bus");
            let bus = Bus::InProc(TapBus::new(sim.node_bus, tap_tx));
            (bus, Some((sim.inputs, sim.task)))
        } else {
            let b = {
                let _guard = rt.enter();
                SocketCanBus::open(SocketCanConfig::new(io.can_interface.clone()))?
            };
            (Bus::Socket(TapBus::new(b, tap_tx)), None)
        };
        let (sim_inputs, sim_task) = sim.unzip();

        let env = match io.dds_discovery {
            crate::config::DdsDiscovery::Localhost => RosEnv::from_env()?.restricted_to_localhost(),
            crate::config::DdsDiscovery::Environment => RosEnv::from_env()?,
        };
        let mut ros = RosNode::new(&env, "/")?;
        let (ctrl_tx, ctrl_rx) = mpsc::channel::<ControlInput>(256);
        let (out_tx, out_rx) = mpsc::channel::<NodeOutput>(256);
        let shared = Arc::new(SharedSlot::default());
        let step_back = Arc::new(tokio::sync::Notify::new());
        let rejects = Arc::new(CameraRejects::with_limit(
            params.node.max_camera_message_bytes(),
        ));
        subscribe(
            &mut ros,
            io,
            &shared,
            &ctrl_tx,
            &rejects,
            sim_inputs,
            built.engage_token.clone(),
        )?;
        let sinks = outputs::OutputSinks {
            steering: ros
                .publisher::<SteeringCommand>("/e2e_steer/steering_cmd", qos::command())?,
            interventions: ros
                .publisher::<Intervention>("/e2e_steer/interventions", qos::events())?,
            diagnostics: ros.publisher::<DiagnosticArray>("/diagnostics", qos::diagnostics())?,
            log: built.log,
            notifier: SdNotifier::from_env().map_err(LiveError::Runtime)?,
            stop_on_step_back: io
                .exit_on_wall_clock_step_back
                .then(|| Arc::clone(&step_back)),
        };
        let tap = match tap_rx {
            Some(rx) => {
                let rx_pub = ros.publisher::<CanFrameMsg>(&io.can_rx_topic, qos::command())?;
                let tx_pub = ros.publisher::<CanFrameMsg>(&io.can_tx_topic, qos::command())?;
                Some(spawn("e2e-can-tap", move || {
                    tap::run_publisher(rx, rx_pub, tx_pub)
                })?)
            }
            None => None,
        };
        let (crop_tap, crop) = if io.publish_cropped_image {
            let p = &params.preprocess;
            let (tap, sink) = crop_tap::channel(p.output_width, p.output_height);
            let publisher = ros.publisher::<Image>(&io.cropped_image_topic, qos::sensor_data())?;
            let t = spawn("e2e-crop-pub", move || {
                crop_tap::run_publisher(sink, publisher)
            })?;
            (Some(tap), Some(t))
        } else {
            (None, None)
        };
        let outputs = spawn("e2e-outputs", move || outputs::run(out_rx, sinks))?;
        let stop = Arc::new(AtomicBool::new(false));
        let inference = inference::spawn(
            built.perception,
            &shared,
            ctrl_tx,
            &params.node,
            &stop,
            crop_tap,
        )
        .map_err(LiveError::Runtime)?;
        let core = ControlCore::new(&params.control_core(), built.speed, clock.now_ns());
        let _ = SdNotifier::from_env().and_then(|n| n.ready());
        tracing::info!("e2e_steer running");
        let node = Self {
            rt,
            bus,
            sim_task,
            ros,
            core,
            shared,
            rejects,
            stop,
            inference,
            outputs,
            tap,
            crop,
            _cpu_latency: built.cpu_latency,
            step_back,
        };
        let io = LoopIo {
            inputs: ctrl_rx,
            outputs: out_tx,
        };
        Ok((node, io))
    }

    /// The control loop, until SIGINT / SIGTERM (or `duration`), then
    /// through the shutdown until the disengage is on the wire.
    fn run(&mut self, io: LoopIo, duration: Option<Duration>) -> ControlLoopReport {
        let clock = MonotonicClock;
        let LoopIo { inputs, outputs } = io;
        let stopping = || {
            let _ = SdNotifier::from_env().and_then(|n| n.stopping());
        };
        let (core, bus) = (&mut self.core, &mut self.bus);
        let step_back = Arc::clone(&self.step_back);
        self.rt.block_on(async {
            let stop = async move {
                tokio::select! {
                    _ = stop_signal(duration) => {}
                    _ = step_back.notified() => {
                        tracing::error!("stopping: the wall clock stepped back (io.exit_on_wall_clock_step_back)");
                    }
                }
            };
            match bus {
                Bus::Socket(b) => {
                    control_loop(b, core, &clock, inputs, outputs, stop, stopping).await
                }
                Bus::InProc(b) => {
                    control_loop(b, core, &clock, inputs, outputs, stop, stopping).await
                }
            }
        })
    }

    /// Stops the threads in order and reports. The output thread ends when
    /// the control loop's sender is gone (after the shutdown's outputs).
    fn shut_down(self, report: ControlLoopReport) -> RunReport {
        self.stop.store(true, Ordering::Relaxed);
        self.shared.fresh.notify_all();
        let perception = self.inference.join().unwrap_or_default();
        if let Some(t) = self.crop {
            let _ = t.join();
        }
        let (pre_l, inf_l, e2e_l) = {
            let lat = self.core.latency();
            (
                StageLatency::of(&lat.preprocess),
                StageLatency::of(&lat.inference),
                StageLatency::of(&lat.end_to_end),
            )
        };
        drop(self.core);
        drop(self.bus);
        let out_report = self.outputs.join().unwrap_or_default();
        if let Some(t) = self.tap {
            let _ = t.join();
        }
        if let Some(task) = self.sim_task {
            task.abort();
        }
        self.ros.shutdown();
        RunReport {
            can_frames_in: report.run.frames_in + report.shutdown.frames_in,
            can_frames_out: report.run.frames_out + report.shutdown.frames_out,
            camera: CameraReport::new(
                &perception,
                self.rejects.bad_format.load(Ordering::Relaxed),
                self.rejects.oversize.load(Ordering::Relaxed),
                self.rejects.inputs_dropped.load(Ordering::Relaxed),
            ),
            commands_published: out_report.commands,
            interventions: out_report.interventions,
            preprocess: pre_l,
            inference: inf_l,
            end_to_end: e2e_l,
            control_deadlines: report.run.deadlines,
            control_late_max_ms: report.run.deadline_late_max_ns as f64 * 1e-6,
            control_late_over_5ms: report.run.deadlines_late_over_5ms,
            wall_clock_steps_back: out_report.wall_clock_steps_back,
        }
    }
}

fn spawn<T: Send + 'static>(
    name: &str,
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<JoinHandle<T>, LiveError> {
    std::thread::Builder::new()
        .name(name.into())
        .spawn(f)
        .map_err(LiveError::Runtime)
}

/// The subscriptions: camera, pose, engage requests (and with the
/// simulated PACMod, `/pacmod_sim/driver_torque`).
fn subscribe(
    ros: &mut RosNode,
    io: &IoParams,
    shared: &Arc<SharedSlot>,
    ctrl_tx: &mpsc::Sender<ControlInput>,
    rejects: &Arc<CameraRejects>,
    sim: Option<mpsc::Sender<SimInput>>,
    engage_token: Option<Arc<Vec<u8>>>,
) -> Result<(), LiveError> {
    let (slot, tx, rej) = (Arc::clone(shared), ctrl_tx.clone(), Arc::clone(rejects));
    match io.camera_type {
        CameraType::Compressed => ros.subscribe::<CompressedImage, _>(
            &io.camera_topic,
            qos::sensor_data(),
            camera::on_compressed(slot, tx, rej),
        )?,
        CameraType::Raw => ros.subscribe::<Image, _>(
            &io.camera_topic,
            qos::sensor_data(),
            camera::on_raw(slot, tx, rej),
        )?,
    };
    let tx = ctrl_tx.clone();
    ros.subscribe::<PoseStamped, _>(&io.pose_topic, qos::sensor_data(), move |p, _| {
        let pose = p.pose;
        let _ = tx.try_send(ControlInput::Pose {
            x_m: pose.position.x,
            y_m: pose.position.y,
            yaw_rad: pose.orientation.yaw_rad(),
        });
    })?;
    let tx = ctrl_tx.clone();
    ros.subscribe::<Bool, _>(&io.engage_topic, qos::engage_request(), move |b, rx| {
        tracing::info!(
            engage = b.data,
            publisher = %rx.publisher_hex(),
            "engage request received (std_msgs/Bool)"
        );
        let _ = tx.try_send(ControlInput::Engage(b.data));
    })?;
    let tx = ctrl_tx.clone();
    ros.subscribe::<EngageRequest, _>(
        &io.engage_request_topic,
        qos::engage_request(),
        move |r, rx| {
            let token_valid = engage_token
                .as_deref()
                .is_some_and(|t| crate::node::engage::token_matches(t, r.token.as_bytes()));
            tracing::info!(
                engage = r.engage,
                token_valid,
                source = %r.source,
                publisher = %rx.publisher_hex(),
                "engage request received (EngageRequest)"
            );
            let _ = tx.try_send(ControlInput::EngageRequest {
                engage: r.engage,
                token_valid,
            });
        },
    )?;
    if let Some(tx) = sim {
        ros.subscribe::<Float64, _>("/pacmod_sim/driver_torque", qos::command(), move |t, _| {
            tracing::info!(raw = t.data, "simulated driver torque");
            let _ = tx.try_send(SimInput::DriverTorque {
                raw: t.data,
                duration_ns: 500_000_000,
            });
        })?;
    }
    Ok(())
}

/// SIGINT or SIGTERM, or `duration` passed.
async fn stop_signal(duration: Option<Duration>) {
    let sig = async {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    };
    match duration {
        Some(d) => {
            tokio::select! {
                _ = sig => {}
                _ = tokio::time::sleep(d) => {}
            }
        }
        None => sig.await,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::node::PerceptionCounters;

    #[test]
    fn the_engage_token_file_must_hold_a_long_enough_token() {
        let dir = tempfile::tempdir().unwrap();
        let missing = read_engage_token(&dir.path().join("none")).unwrap_err();
        assert!(
            missing.to_string().contains("io.engage_token_file"),
            "{missing}"
        );
        assert!(
            missing.to_string().contains("engage_auth: open"),
            "{missing}"
        );
        let short = dir.path().join("short");
        std::fs::write(&short, "abc\n").unwrap();
        let e = read_engage_token(&short).unwrap_err();
        assert!(e.to_string().contains("at least 16"), "{e}");
        let good = dir.path().join("good");
        std::fs::write(&good, "  0123456789abcdefXYZ  \nsecond line\n").unwrap();
        assert_eq!(
            read_engage_token(&good).unwrap(),
            b"0123456789abcdefXYZ".to_vec()
        );
    }

    /// Issue 17, defect 2: the exit report counts camera frames (received,
    /// used, dropped by reason), not only CAN frames.
    #[test]
    fn the_run_report_accounts_for_every_camera_frame() {
        let c = PerceptionCounters {
            frames_received: 300,
            dropped_not_newest: 170,
            dropped_stale: 8,
            decode_errors: 2,
            inference_errors: 1,
            estimates: 118,
        };
        let r = CameraReport::new(&c, 5, 2, 0);
        assert_eq!(r.received, 307);
        assert_eq!(r.rejected_format, 5);
        assert_eq!(r.rejected_oversize, 2);
        assert_eq!(r.used, 118);
        assert_eq!(r.pending, 1);
        assert_eq!(
            r.used
                + r.dropped_not_newest
                + r.dropped_stale
                + r.decode_errors
                + r.inference_errors
                + r.pending
                + r.rejected_format
                + r.rejected_oversize,
            r.received
        );
        let v = serde_json::to_value(RunReport {
            can_frames_in: 1,
            can_frames_out: 2,
            camera: r,
            commands_published: 118,
            interventions: 0,
            preprocess: Default::default(),
            inference: Default::default(),
            end_to_end: Default::default(),
            control_deadlines: 10,
            control_late_max_ms: 8.5,
            control_late_over_5ms: 1,
            wall_clock_steps_back: 0,
        })
        .unwrap();
        assert_eq!(v["camera"]["dropped_stale"], 8);
        assert_eq!(v["control_late_max_ms"], 8.5);
        assert_eq!(v["can_frames_out"], 2);
    }
}
