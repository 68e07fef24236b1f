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
pub mod cpu_latency;
pub mod crop_tap;
pub mod inference;
pub mod outputs;
pub mod params;
pub mod tap;

pub use params::{CameraType, IoParams};

use crate::can::clock::{monotonic_ns, Clock, MonotonicClock};
use crate::can::driver::{drive, DriveIo, DriveReport};
use crate::can::endpoints::SimInput;
use crate::can::{CanBus, InProcHub, SocketCanBus, SocketCanConfig, TimedFrame};
use crate::config::Params;
use crate::model::SteeringModel;
use crate::msgs::{
    Bool, CanFrameMsg, CompressedImage, DiagnosticArray, Float64, Header, Image, Intervention,
    PoseStamped, SteeringCommand, Time,
};
use crate::node::{ControlCore, ControlInput, NodeOutput, Perception};
use crate::pacmod::{InterventionLog, PacmodSim, SimParams};
use crate::preprocess::Preprocessor;
use crate::ros::systemd::SdNotifier;
use crate::ros::{qos, wall_clock_ns, RosEnv, RosNode};
use crate::speed::{SpeedCore, Trajectory};
use camera::{CameraRejects, SharedSlot};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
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
    Log(#[from] crate::pacmod::InterventionLogError),
    #[error("cannot start the async runtime or a thread: {0}")]
    Runtime(std::io::Error),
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
    pub frames_in: u64,
    pub frames_out: u64,
    pub commands_published: u64,
    pub interventions: u64,
    pub camera_rejected: u64,
    pub preprocess: crate::node::control::StageLatency,
    pub inference: crate::node::control::StageLatency,
    pub end_to_end: crate::node::control::StageLatency,
}

fn to_msg(dir_tx: bool, tf: &TimedFrame) -> CanFrameMsg {
    let wall = wall_clock_ns().saturating_sub(monotonic_ns().saturating_sub(tf.t_ns));
    CanFrameMsg {
        header: Header {
            stamp: Time::from_ns(wall),
            frame_id: if dir_tx { "tx".into() } else { "rx".into() },
        },
        id: tf.frame.id,
        is_rtr: false,
        is_extended: tf.frame.extended,
        is_error: false,
        dlc: tf.frame.len,
        data: tf.frame.data,
    }
}

/// `io.cpu_dma_latency_us`: a failed request is logged, not fatal (the node
/// only runs with more latency, as without it).
fn hold_cpu_latency(latency_us: u32) -> Option<cpu_latency::CpuLatencyRequest> {
    match cpu_latency::CpuLatencyRequest::hold(latency_us) {
        Ok(r) => {
            tracing::info!(
                latency_us,
                "holding a CPU latency request ({})",
                cpu_latency::DEVICE
            );
            Some(r)
        }
        Err(e) => {
            tracing::warn!(
                latency_us,
                "io.cpu_dma_latency_us: cannot open {}: {e}; running without \
                 (systemd/README.md: Real-time options)",
                cpu_latency::DEVICE
            );
            None
        }
    }
}

/// Runs the live node until stopped. Returns an error only for start-up
/// failures; bad input at run time is counted and logged.
pub fn run(params: &Params, opts: &RunOptions) -> Result<RunReport, LiveError> {
    let pre =
        Preprocessor::new(&params.preprocess).map_err(|e| LiveError::Preprocess(e.to_string()))?;
    let model = SteeringModel::load(&params.model)?;
    tracing::info!(
        model = %params.model.path.display(),
        formulation = ?model.formulation(),
        optimized = model.is_optimized(),
        "model loaded"
    );
    let speed = if params.speed.enabled {
        let file = params.speed.trajectory_file.clone().unwrap_or_default();
        let traj = Trajectory::from_csv_path(std::path::Path::new(&file), params.speed.min_points)
            .map_err(|e| LiveError::Trajectory(e.to_string()))?;
        Some(
            SpeedCore::new(params.speed.clone(), &traj)
                .map_err(|e| LiveError::Trajectory(e.to_string()))?,
        )
    } else {
        None
    };
    let log = InterventionLog::open(&params.io.intervention_log)?;
    // Held until `run` returns.
    let _cpu_latency = params
        .io
        .cpu_latency_request_us()
        .and_then(hold_cpu_latency);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(LiveError::Runtime)?;
    let _guard = rt.enter();

    // CAN first: a missing interface is a start-up error before anything else runs.
    let clock = MonotonicClock;
    let (tap_tx, tap_rx) = if params.io.publish_can_frames {
        let (t, r) = std::sync::mpsc::sync_channel::<(TapDir, TimedFrame)>(1024);
        (Some(t), Some(r))
    } else {
        (None, None)
    };
    let mut sim_torque_tx = None;
    let mut sim_task = None;
    enum Bus {
        Socket(TapBus<SocketCanBus>),
        InProc(TapBus<crate::can::InProcBus>),
    }
    let mut bus = if opts.sim_pacmod {
        let hub = InProcHub::new(clock);
        let node_bus = hub.endpoint(1024);
        let mut sim_bus = hub.endpoint(1024);
        let mut sim = PacmodSim::new(SimParams::default(), clock.now_ns());
        let (tx, rx) = mpsc::channel::<SimInput>(16);
        sim_torque_tx = Some(tx);
        sim_task = Some(rt.spawn(async move {
            let io = DriveIo {
                inputs: Some(rx),
                outputs: None,
            };
            drive(
                &mut sim_bus,
                &mut sim,
                &clock,
                io,
                futures::future::pending::<()>(),
            )
            .await
        }));
        tracing::warn!("running against the SIMULATED PACMod on an in-process bus");
        Bus::InProc(TapBus::new(node_bus, tap_tx))
    } else {
        let b = SocketCanBus::open(SocketCanConfig::new(params.io.can_interface.clone()))?;
        Bus::Socket(TapBus::new(b, tap_tx))
    };

    // ROS 2
    let env = RosEnv::from_env()?;
    let mut ros = RosNode::new(&env, "/")?;
    let (ctrl_tx, ctrl_rx) = mpsc::channel::<ControlInput>(256);
    let (out_tx, out_rx) = mpsc::channel::<NodeOutput>(256);
    let shared = Arc::new(SharedSlot::default());
    let rejects = Arc::new(CameraRejects::default());
    let io = &params.io;
    match io.camera_type {
        CameraType::Compressed => {
            ros.subscribe::<CompressedImage, _>(
                &io.camera_topic,
                qos::sensor_data(),
                camera::on_compressed(Arc::clone(&shared), ctrl_tx.clone(), Arc::clone(&rejects)),
            )?;
        }
        CameraType::Raw => {
            ros.subscribe::<Image, _>(
                &io.camera_topic,
                qos::sensor_data(),
                camera::on_raw(Arc::clone(&shared), ctrl_tx.clone(), Arc::clone(&rejects)),
            )?;
        }
    }
    {
        let tx = ctrl_tx.clone();
        ros.subscribe::<PoseStamped, _>(&io.pose_topic, qos::sensor_data(), move |p, _| {
            let pose = p.pose;
            let _ = tx.try_send(ControlInput::Pose {
                x_m: pose.position.x,
                y_m: pose.position.y,
                yaw_rad: pose.orientation.yaw_rad(),
            });
        })?;
    }
    {
        let tx = ctrl_tx.clone();
        ros.subscribe::<Bool, _>(&io.engage_topic, qos::engage_request(), move |b, _| {
            tracing::info!(engage = b.data, "engage request received");
            let _ = tx.try_send(ControlInput::Engage(b.data));
        })?;
    }
    if let Some(tx) = sim_torque_tx.clone() {
        ros.subscribe::<Float64, _>("/pacmod_sim/driver_torque", qos::command(), move |t, _| {
            tracing::info!(raw = t.data, "simulated driver torque");
            let _ = tx.try_send(SimInput::DriverTorque {
                raw: t.data,
                duration_ns: 500_000_000,
            });
        })?;
    }
    let steering = ros.publisher::<SteeringCommand>("/e2e_steer/steering_cmd", qos::command())?;
    let interventions = ros.publisher::<Intervention>("/e2e_steer/interventions", qos::events())?;
    let diagnostics = ros.publisher::<DiagnosticArray>("/diagnostics", qos::diagnostics())?;
    let can_pubs = if params.io.publish_can_frames {
        Some((
            ros.publisher::<CanFrameMsg>(&io.can_rx_topic, qos::command())?,
            ros.publisher::<CanFrameMsg>(&io.can_tx_topic, qos::command())?,
        ))
    } else {
        None
    };

    // Threads
    let stop = Arc::new(AtomicBool::new(false));
    let notifier = SdNotifier::from_env().map_err(LiveError::Runtime)?;
    let out_thread = std::thread::Builder::new()
        .name("e2e-outputs".into())
        .spawn(move || {
            outputs::run(
                out_rx,
                outputs::OutputSinks {
                    steering,
                    interventions,
                    diagnostics,
                    log,
                    notifier,
                },
            )
        })
        .map_err(LiveError::Runtime)?;
    let tap_thread = match (tap_rx, can_pubs) {
        (Some(rx), Some((rx_pub, tx_pub))) => Some(
            std::thread::Builder::new()
                .name("e2e-can-tap".into())
                .spawn(move || {
                    while let Ok((dir, tf)) = rx.recv() {
                        let msg = to_msg(dir == TapDir::Tx, &tf);
                        let _ = match dir {
                            TapDir::Rx => rx_pub.publish(msg),
                            TapDir::Tx => tx_pub.publish(msg),
                        };
                    }
                })
                .map_err(LiveError::Runtime)?,
        ),
        _ => None,
    };
    let (crop_tap, crop_thread) = if io.publish_cropped_image {
        let p = &params.preprocess;
        let (tap, sink) = crop_tap::channel(p.output_width, p.output_height);
        let publisher = ros.publisher::<Image>(&io.cropped_image_topic, qos::sensor_data())?;
        let t = std::thread::Builder::new()
            .name("e2e-crop-pub".into())
            .spawn(move || crop_tap::run_publisher(sink, publisher))
            .map_err(LiveError::Runtime)?;
        (Some(tap), Some(t))
    } else {
        (None, None)
    };
    let perception = Perception::new(pre, model, params.node.max_frame_age_ns());
    let inf_thread = inference::spawn(
        perception,
        &shared,
        ctrl_tx.clone(),
        &params.node,
        &stop,
        crop_tap,
    )
    .map_err(LiveError::Runtime)?;
    drop(ctrl_tx);

    let mut core = ControlCore::new(&params.control_core(), speed, clock.now_ns());
    let _ = SdNotifier::from_env().and_then(|n| n.ready());
    tracing::info!("e2e_steer running");
    let duration = opts.duration;
    let stop_fut = async move {
        let sig = async {
            #[cfg(unix)]
            {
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
    };
    // Kept to hand the output thread what the shutdown itself produces.
    let out_tx_shutdown = out_tx.clone();
    let dio = DriveIo {
        inputs: Some(ctrl_rx),
        outputs: Some(out_tx),
    };
    let report: DriveReport = rt.block_on(async {
        match &mut bus {
            Bus::Socket(b) => drive(b, &mut core, &clock, dio, stop_fut).await,
            Bus::InProc(b) => drive(b, &mut core, &clock, dio, stop_fut).await,
        }
    });
    // Shutdown: ENABLE=0 on every command before anything else stops.
    let _ = SdNotifier::from_env().and_then(|n| n.stopping());
    use crate::can::driver::Endpoint;
    let now = clock.now_ns();
    core.handle_input(ControlInput::Shutdown, now);
    let mut t = now;
    for _ in 0..16 {
        while let Some(f) = core.poll_transmit(t) {
            let _ = match &bus {
                Bus::Socket(b) => b.send(f),
                Bus::InProc(b) => b.send(f),
            };
        }
        t += 1_000_000;
        std::thread::sleep(Duration::from_millis(1));
    }
    // What the shutdown itself produced (the final transition, an
    // intervention record still being completed) goes to the output thread
    // like everything before it: published, and written to the log.
    while let Some(out) = core.poll_output() {
        if let NodeOutput::Pacmod(ev) = &out {
            tracing::info!(?ev, "at shutdown");
        }
        if out_tx_shutdown.try_send(out).is_err() {
            tracing::warn!("output thread gone or full at shutdown: an output was dropped");
        }
    }
    drop(out_tx_shutdown);
    stop.store(true, Ordering::Relaxed);
    shared.fresh.notify_all();
    let _ = inf_thread.join();
    if let Some(t) = crop_thread {
        let _ = t.join();
    }
    let lat = core.latency();
    let stage = |h: &crate::metrics::LatencyHistogram| crate::node::control::StageLatency {
        count: h.count(),
        p50_us: h.quantile_ns(0.5).map_or(0.0, |v| v as f64 / 1e3),
        p99_us: h.quantile_ns(0.99).map_or(0.0, |v| v as f64 / 1e3),
        max_us: h.max_ns().map_or(0.0, |v| v as f64 / 1e3),
    };
    let (pre_l, inf_l, e2e_l) = (
        stage(&lat.preprocess),
        stage(&lat.inference),
        stage(&lat.end_to_end),
    );
    drop(core);
    drop(bus);
    let out_report = out_thread.join().unwrap_or_default();
    if let Some(t) = tap_thread {
        let _ = t.join();
    }
    if let Some(task) = sim_task {
        task.abort();
    }
    ros.shutdown();
    Ok(RunReport {
        frames_in: report.frames_in,
        frames_out: report.frames_out,
        commands_published: out_report.commands,
        interventions: out_report.interventions,
        camera_rejected: rejects.bad_format.load(Ordering::Relaxed),
        preprocess: pre_l,
        inference: inf_l,
        end_to_end: e2e_l,
    })
}
