//! Issue 17, item 2: the fault matrix, through the node core in simulated
//! time (the existing practice of `node_core.rs` and replay).
//!
//! Transport of every row: "core+sim": the real perception half
//! (`Perception`: the JPEG / raw pre-processor and the tract model of
//! `launch-configs/sim.yaml`) and the real control half (`ControlCore`, its
//! watchdogs, the PACMod controller, scheduler and transmit check) talk to
//! the simulated PACMod (`PacmodSim`) over the in-process frame exchange
//! that `e2e-steer run --sim-pacmod` uses, in simulated time (0.5 ms steps).
//! No DDS, no SocketCAN: those rows are in `docs/reliability.md` from the
//! DDS and VM tests. Inference takes zero simulated time unless the row says
//! otherwise, so the latencies are the node's decision latencies, not the
//! machine's.
//!
//! Two pose rows run with speed control on (`SpeedCore` on a straight route,
//! the simulator's longitudinal plant, poses from the distance driven).
//!
//! Each row: drive 30 Hz camera frames through perception at
//! `node.inference_rate_hz`, engage, hold 1.5 s, inject the fault, and
//! measure: detection (the core's disengage output) and the first
//! STEERING_CMD with ENABLE=0 on the wire, both from the fault; the cause;
//! then clear the fault, check that no ENABLE=1 goes out until an explicit
//! re-engage, re-engage (after an override through the clear-override
//! handshake) and check that the node steers again. The test asserts each
//! row's pass criteria and prints the rows as a Markdown table
//! (`cargo test --test fault_matrix -- --nocapture`).

mod speed_common;

use e2e_steer::can::error_frame::{class, ctrl, CAN_ERR_FLAG};
use e2e_steer::can::Endpoint;
use e2e_steer::can::{BusEvent, CanBusError, CanFrame, ErrorFrame, SendError, TimedFrame};
use e2e_steer::config::Params;
use e2e_steer::node::{
    CompressedCodec, ControlCore, ControlInput, Estimate, Frame, FrameId, FrameMeta, NodeOutput,
    PayloadKind, Perception, PerceptionStep, RawEncoding,
};
use e2e_steer::pacmod::{
    Codec, DbcVersion, EngagementState, LongitudinalPlant, Message, PacmodEvent, PacmodSim,
    SimFault, SimParams,
};
use e2e_steer::time::{MonoTime, RosTime};
use std::path::PathBuf;

const MS: u64 = 1_000_000;
const STEP_NS: u64 = 500_000;
const CAMERA_PERIOD_NS: u64 = 33_333_333;
/// One PACMod command period (the target: ENABLE=0 within one period of
/// detection).
const COMMAND_PERIOD_NS: u64 = 33 * MS;
const ENGAGE_AT_NS: u64 = 1_000 * MS;
const FAULT_AT_NS: u64 = 3_000 * MS;
const CLEAR_AFTER_NS: u64 = 1_500 * MS;
const REENGAGE_AFTER_NS: u64 = 3_000 * MS;
const END_AFTER_NS: u64 = 4_500 * MS;
/// A raw STEERING_RPT torque well above the simulator's override threshold.
const DRIVER_TORQUE_RAW: f64 = 4.0;
/// The wall clock (ROS time) at the rig's monotonic 0: a real epoch, so that
/// a jump of an hour backwards stays positive.
const WALL_AT_0_NS: u64 = 1_765_000_000 * 1_000_000_000;
const HOUR_NS: u64 = 3_600_000_000_000;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// What the camera sends on each tick.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Camera {
    Good,
    Off,
    /// JPEG with 4 KiB of entropy-coded data overwritten (markers intact).
    Corrupt,
    /// JPEG with its SOF0 frame header zeroed.
    CorruptHeader,
    /// The first half of the JPEG.
    Truncated,
    /// `sensor_msgs/Image` bgr8 whose data is shorter than height x step.
    RawWrongSize,
    /// Header stamp this far in the past (ns).
    StampPast(u64),
    /// Header stamp this far in the future (ns).
    StampFuture(u64),
    /// Stamps going backwards: each frame 200 ms older than the last.
    StampBackwards,
    /// Five frames at once every 5th tick (a burst after a hiccup).
    Burst,
}

/// What the model does.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Model {
    Real,
    /// The real model, then the estimate's angle replaced by NaN (a model
    /// file that emits NaN behaves so: `Perception` refuses a non-finite
    /// angle as an inference failure; this row checks the control half's
    /// own guard behind it).
    NanEstimate,
    /// Inference takes this long (simulated): the estimate arrives late.
    Slow(u64),
    /// Frames arrive, no estimate comes (the inference thread hangs).
    Hung,
}

/// What the pose source sends (rows with speed control only).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Pose {
    Normal,
    Lost,
    /// 50 m to the side of the true position.
    Jump,
}

/// What the simulated PACMod's frames look like.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Wire {
    Normal,
    /// OVERRIDE_ACTIVE set in this report (id) and in GLOBAL_RPT.
    OverrideBit(u32),
    /// Bus-off: no frame gets through either way (until the controller
    /// restarts, i.e. the fault is cleared).
    Off,
    /// The adapter's transmit queue is full: every frame the core sends is
    /// refused (`SendError::QueueFull`); reports still arrive.
    TxFull,
}

fn bus_event(r: &mut Rig, e: BusEvent) {
    let t = r.t;
    r.core.handle_bus_event(&e, t);
}

fn error_frame(t_ns: u64, classes: u32, data: [u8; 8]) -> BusEvent {
    BusEvent::Error {
        t_ns,
        error: CanBusError::ErrorFrame(ErrorFrame::from_raw(CAN_ERR_FLAG | classes, &data)),
    }
}

struct Rig {
    core: ControlCore,
    sim: PacmodSim,
    perception: Perception,
    codec: Codec,
    t: u64,
    jpeg: Vec<u8>,
    camera: Camera,
    model: Model,
    wire: Wire,
    next_frame_ns: u64,
    next_infer_ns: u64,
    inference_period_ns: u64,
    frame: Frame,
    seq: u64,
    last_stamp_ns: u64,
    /// Wall clock = monotonic + offset: the node's (receive time, the age
    /// of a stamp at arrival) and the camera's (its header stamps). The
    /// core itself only ever sees monotonic time and that age.
    node_wall_offset_ns: u64,
    camera_wall_offset_ns: u64,
    /// The next frame was stamped before a clock step (in flight across it).
    in_flight_offset_ns: Option<u64>,
    pending_estimate: Option<(u64, Estimate)>,
    /// With speed control: the route, the pose mode, the distance driven.
    route: Option<speed_common::Route>,
    pose: Pose,
    distance_m: f64,
    /// (t, enable, clear_override) of every STEERING_CMD
    steering: Vec<(u64, bool, bool)>,
    outputs: Vec<(u64, NodeOutput)>,
}

impl Rig {
    /// With speed control on (`SpeedCore` on a straight 2 km route, the
    /// simulator's longitudinal plant, poses from the distance driven).
    fn with_speed(params: &Params) -> Self {
        let route = speed_common::out_and_back(2000.0, 3.5);
        let speed = e2e_steer::speed::SpeedCore::new(
            e2e_steer::speed::SpeedParams::default(),
            &route.trajectory(),
        )
        .expect("speed core");
        let mut r = Self::new(params);
        r.core = ControlCore::new(&params.control_core(), Some(speed), 0);
        r.route = Some(route);
        r.distance_m = 100.0;
        r
    }

    fn new(params: &Params) -> Self {
        let perception =
            e2e_steer::replay::perception_from_params(params).expect("perception of sim.yaml");
        let jpeg = std::fs::read(repo().join("tests/data/frames/straight.jpg")).expect("frame");
        Self {
            core: ControlCore::new(&params.control_core(), None, 0),
            sim: PacmodSim::new(SimParams::default(), 0),
            perception,
            codec: Codec::new(DbcVersion::V3_4),
            t: 0,
            jpeg,
            camera: Camera::Good,
            model: Model::Real,
            wire: Wire::Normal,
            next_frame_ns: 0,
            next_infer_ns: 0,
            inference_period_ns: params.node.inference_period_ns(),
            frame: Frame::default(),
            seq: 0,
            last_stamp_ns: 0,
            node_wall_offset_ns: WALL_AT_0_NS,
            camera_wall_offset_ns: WALL_AT_0_NS,
            in_flight_offset_ns: None,
            pending_estimate: None,
            route: None,
            pose: Pose::Normal,
            distance_m: 0.0,
            steering: Vec::new(),
            outputs: Vec::new(),
        }
    }

    /// One camera frame at `now` into `self.frame` (the slot's hand-over).
    fn camera_frame(&mut self, now_mono: u64) -> bool {
        // the camera stamps with its wall clock (the offset before a step
        // for a frame in flight across it)
        let cam_offset = self
            .in_flight_offset_ns
            .take()
            .unwrap_or(self.camera_wall_offset_ns);
        let now = now_mono + cam_offset;
        let (stamp_ns, kind, data): (u64, PayloadKind, Vec<u8>) = match self.camera {
            Camera::Off => return false,
            Camera::Good | Camera::Burst => (now, jpeg_kind(), self.jpeg.clone()),
            Camera::Corrupt => {
                let mut d = self.jpeg.clone();
                let n = d.len();
                for b in &mut d[n / 3..n / 3 + 4096] {
                    *b = 0xA5;
                }
                (now, jpeg_kind(), d)
            }
            Camera::CorruptHeader => {
                let mut d = self.jpeg.clone();
                if let Some(i) = d.windows(2).position(|w| w == [0xFF, 0xC0]) {
                    for b in &mut d[i + 2..(i + 12).min(self.jpeg.len())] {
                        *b = 0;
                    }
                }
                (now, jpeg_kind(), d)
            }
            Camera::Truncated => (now, jpeg_kind(), self.jpeg[..self.jpeg.len() / 2].to_vec()),
            Camera::RawWrongSize => (
                now,
                PayloadKind::Raw {
                    width: 1920,
                    height: 1208,
                    step: 1920 * 3,
                    encoding: RawEncoding::parse("bgr8").expect("bgr8"),
                },
                vec![0u8; 640 * 480 * 3],
            ),
            Camera::StampPast(age) => (now.saturating_sub(age), jpeg_kind(), self.jpeg.clone()),
            Camera::StampFuture(ahead) => (now + ahead, jpeg_kind(), self.jpeg.clone()),
            Camera::StampBackwards => {
                let s = self.last_stamp_ns.saturating_sub(200 * MS);
                (s, jpeg_kind(), self.jpeg.clone())
            }
        };
        self.last_stamp_ns = stamp_ns;
        // the live node's and replay's rule for the age at arrival: the
        // node's wall clock at receipt minus the stamp
        let recv_wall_ns = now_mono + self.node_wall_offset_ns;
        let stamp_age_ns = e2e_steer::node::arrival_age_ns(
            RosTime::from_ns(stamp_ns),
            RosTime::from_ns(recv_wall_ns),
        );
        self.frame.data = data;
        self.frame.meta = Some(FrameMeta {
            seq: self.seq,
            stamp_ns: RosTime::from_ns(stamp_ns),
            recv_ns: MonoTime::from_ns(now_mono),
            exposure_ns: MonoTime::from_ns(now_mono).minus_ns(stamp_age_ns),
            kind,
            frame_id: FrameId::new("interfacea_link2"),
        });
        self.seq += 1;
        true
    }

    fn step(&mut self) {
        self.t += STEP_NS;
        let now = self.t;
        // camera
        if now >= self.next_frame_ns {
            self.next_frame_ns += CAMERA_PERIOD_NS;
            let burst = self.camera == Camera::Burst;
            let n = if burst {
                if self.seq % 5 == 0 {
                    5
                } else {
                    0
                }
            } else {
                1
            };
            for _ in 0..n {
                if self.camera_frame(now) {
                    self.core.handle_input(
                        ControlInput::FrameSeen {
                            recv_ns: MonoTime::from_ns(now),
                        },
                        now,
                    );
                }
            }
            if burst && n == 0 {
                self.seq += 1;
            }
            if let Some(route) = &self.route {
                self.distance_m += self.sim.plant().speed_m_s() * CAMERA_PERIOD_NS as f64 * 1e-9;
                let (x, y, yaw, _) = route.at(self.distance_m);
                let side = if self.pose == Pose::Jump { 50.0 } else { 0.0 };
                if self.pose != Pose::Lost {
                    self.core.handle_input(
                        ControlInput::Pose {
                            x_m: x - side * yaw.sin(),
                            y_m: y + side * yaw.cos(),
                            yaw_rad: yaw,
                        },
                        now,
                    );
                }
            }
            // inference at the rate on the newest frame
            if now >= self.next_infer_ns && self.frame.meta.is_some() && self.model != Model::Hung {
                self.next_infer_ns = now + self.inference_period_ns;
                self.infer(now);
            }
            self.frame.meta = None;
        }
        if let Some((at, _)) = &self.pending_estimate {
            if *at <= now {
                if let Some((_, e)) = self.pending_estimate.take() {
                    self.core.handle_input(ControlInput::Estimate(e), now);
                }
            }
        }
        if self.core.next_deadline().is_some_and(|d| d <= now) {
            self.core.handle_timeout(now);
        }
        while let Some(f) = self.core.poll_transmit(now) {
            // what the node handed to the bus (in bus-off, or refused by a
            // full queue, it does not reach the PACMod)
            if let Ok(Message::SteeringCmd(c)) = self.codec.decode(&f) {
                self.steering
                    .push((now, c.flags.enable, c.flags.clear_override));
            }
            if self.wire == Wire::TxFull {
                let e = SendError::QueueFull {
                    id: f.id,
                    capacity: 64,
                };
                self.core.handle_send_error(e, now);
                continue;
            }
            if self.wire != Wire::Off {
                self.sim.handle_frame(&f, now);
            }
        }
        while let Some(mut f) = self.sim.poll_transmit(now) {
            if self.wire == Wire::Off {
                continue;
            }
            if let Wire::OverrideBit(id) = self.wire {
                if !f.extended && (f.id == id || f.id == 0x10) {
                    set_byte0(&mut f, 0x02);
                }
            }
            self.core.handle_frame(
                &TimedFrame {
                    t_ns: now,
                    frame: f,
                },
                now,
            );
        }
        while let Some(o) = self.core.poll_output() {
            self.outputs.push((now, o));
        }
    }

    fn infer(&mut self, now: u64) {
        let stage_ns = match self.model {
            Model::Slow(d) => now + d,
            _ => now,
        };
        let step = self.perception.step(
            &self.frame,
            MonoTime::from_ns(now),
            || MonoTime::from_ns(stage_ns),
            |_| {},
        );
        match step {
            Some(PerceptionStep::Estimate(mut e)) => {
                if self.model == Model::NanEstimate {
                    e.model_angle_rad = f64::NAN;
                }
                if stage_ns > now {
                    self.pending_estimate = Some((stage_ns, e));
                } else {
                    self.core.handle_input(ControlInput::Estimate(e), now);
                }
            }
            Some(PerceptionStep::Failed { stamp_ns, failure }) => self.core.handle_input(
                ControlInput::PerceptionFailed {
                    frame_stamp_ns: stamp_ns,
                    failure,
                },
                now,
            ),
            Some(PerceptionStep::Stale { .. }) | None => {}
        }
    }

    fn run_until(&mut self, t_ns: u64) {
        while self.t < t_ns {
            self.step();
        }
    }

    fn engage(&mut self) {
        let now = self.t;
        self.core.handle_input(ControlInput::Engage(true), now);
    }
}

fn jpeg_kind() -> PayloadKind {
    PayloadKind::Compressed {
        codec: CompressedCodec::parse("jpeg").expect("jpeg"),
    }
}

fn set_byte0(f: &mut CanFrame, bits: u8) {
    if f.len > 0 {
        f.data[0] |= bits;
    }
}

#[derive(Clone, Copy)]
struct Fault {
    name: &'static str,
    /// The cause we expect (Debug text of the core's output).
    expect: &'static str,
    inject: fn(&mut Rig),
    clear: fn(&mut Rig),
    /// After an override the re-engage goes through the handshake.
    override_like: bool,
    /// `false`: the fault must not disengage (the row checks that).
    disengages: bool,
    /// With speed control (pose rows).
    speed: bool,
    /// When the fault is cleared, and the explicit re-engage, after the fault.
    clear_after_ns: u64,
    reengage_after_ns: u64,
}

struct Row {
    name: &'static str,
    detect_ms: Option<f64>,
    enable0_ms: Option<f64>,
    after_detect_ms: Option<f64>,
    cause: String,
    interventions: usize,
    pass: bool,
    why: Vec<String>,
}

fn ms(ns: u64) -> f64 {
    ns as f64 * 1e-6
}

fn run_fault(params: &Params, f: &Fault) -> Row {
    let mut r = if f.speed {
        Rig::with_speed(params)
    } else {
        Rig::new(params)
    };
    r.run_until(ENGAGE_AT_NS);
    r.engage();
    r.run_until(FAULT_AT_NS);
    let mut why = Vec::new();
    if r.core.state() != EngagementState::Engaged {
        why.push(format!(
            "not engaged before the fault: {:?}",
            r.core.state()
        ));
    }
    let n_out = r.outputs.len();
    (f.inject)(&mut r);
    r.run_until(FAULT_AT_NS + f.clear_after_ns);
    (f.clear)(&mut r);
    r.run_until(FAULT_AT_NS + f.reengage_after_ns);
    let reengage_ns = r.t;
    let before_reengage = r.steering.clone();
    r.engage();
    let end_ns = FAULT_AT_NS + f.reengage_after_ns + (END_AFTER_NS - REENGAGE_AFTER_NS);
    r.run_until(end_ns);

    // detection: the first disengage output after the fault
    let mut detect: Option<(u64, String)> = None;
    let mut interventions = 0;
    for (t, o) in &r.outputs[n_out..] {
        if *t >= reengage_ns {
            break;
        }
        match o {
            NodeOutput::Disengaged { cause, .. } if detect.is_none() => {
                detect = Some((*t, format!("{cause:?}")));
            }
            NodeOutput::Pacmod(PacmodEvent::Transition {
                from, to, cause, ..
            }) if detect.is_none()
                && *from == EngagementState::Engaged
                && *to != EngagementState::Engaged =>
            {
                detect = Some((*t, format!("{cause:?}")));
            }
            NodeOutput::Pacmod(PacmodEvent::Intervention(_)) => interventions += 1,
            _ => {}
        }
    }
    let enable0 = before_reengage
        .iter()
        .find(|s| s.0 >= FAULT_AT_NS && !s.1)
        .map(|s| s.0);
    let enable1_again = enable0.and_then(|t0| {
        before_reengage
            .iter()
            .find(|s| s.0 > t0 && s.1)
            .map(|s| s.0)
    });
    let (cause, detect_ms, enable0_ms, after_detect_ms) = match (&detect, enable0) {
        (Some((td, c)), Some(te)) => (
            c.clone(),
            Some(ms(td - FAULT_AT_NS)),
            Some(ms(te - FAULT_AT_NS)),
            Some(ms(te.saturating_sub(*td))),
        ),
        (Some((td, c)), None) => (c.clone(), Some(ms(td - FAULT_AT_NS)), None, None),
        (None, Some(te)) => ("-".into(), None, Some(ms(te - FAULT_AT_NS)), None),
        (None, None) => ("none".into(), None, None, None),
    };
    if f.disengages {
        if detect.is_none() {
            why.push("no disengage".into());
        }
        if !cause.contains(f.expect) {
            why.push(format!("cause {cause}, expected {}", f.expect));
        }
        match (&detect, enable0) {
            (Some((td, _)), Some(te)) if te.saturating_sub(*td) <= COMMAND_PERIOD_NS => {}
            _ => why.push("ENABLE=0 not within one command period of detection".into()),
        }
        if let Some(t) = enable1_again {
            why.push(format!(
                "ENABLE=1 at {:.0} ms without a re-engage",
                ms(t - FAULT_AT_NS)
            ));
        }
        if f.override_like {
            let handshake = r.steering.iter().any(|s| s.0 >= reengage_ns && s.2 && !s.1);
            if !handshake {
                why.push("no CLEAR_OVERRIDE=1/ENABLE=0 frame on the re-engage".into());
            }
            if interventions != 1 {
                why.push(format!("{interventions} interventions, expected 1"));
            }
        }
    } else if detect.is_some()
        || r.steering
            .iter()
            .any(|s| s.0 >= FAULT_AT_NS && s.0 < reengage_ns && !s.1)
    {
        why.push(format!(
            "disengaged ({cause}) on a fault that must not disengage"
        ));
    }
    // the real upstream code never trips the transmit check, faults or not
    if r.core.tx_check().violations() != 0 {
        why.push(format!(
            "transmit check refused a frame: {:?}",
            r.core.tx_check().last_violation()
        ));
    }
    // the node still runs and steers after the explicit re-engage
    if r.core.state() != EngagementState::Engaged {
        why.push(format!(
            "not engaged again after the re-engage: {:?}",
            r.core.state()
        ));
    }
    let steering_after = r
        .steering
        .iter()
        .filter(|s| s.0 > end_ns - 500 * MS && s.1)
        .count();
    if steering_after < 10 {
        why.push(format!(
            "{steering_after} engaged commands in the last 0.5 s"
        ));
    }
    Row {
        name: f.name,
        detect_ms,
        enable0_ms,
        after_detect_ms,
        cause,
        interventions,
        pass: why.is_empty(),
        why,
    }
}

fn nothing(_: &mut Rig) {}
fn camera_good(r: &mut Rig) {
    r.camera = Camera::Good;
}
fn model_real(r: &mut Rig) {
    r.model = Model::Real;
}
/// The wall clock of the computer (node and camera driver alike) steps an
/// hour; the frame in flight was stamped before the step.
fn wall_step(r: &mut Rig, forward: bool) {
    r.in_flight_offset_ns = Some(r.camera_wall_offset_ns);
    for o in [&mut r.node_wall_offset_ns, &mut r.camera_wall_offset_ns] {
        *o = if forward { *o + HOUR_NS } else { *o - HOUR_NS };
    }
}

fn faults() -> Vec<Fault> {
    let f = |name, expect, inject: fn(&mut Rig), clear: fn(&mut Rig)| Fault {
        name,
        expect,
        inject,
        clear,
        override_like: false,
        disengages: true,
        speed: false,
        clear_after_ns: CLEAR_AFTER_NS,
        reengage_after_ns: REENGAGE_AFTER_NS,
    };
    // the speed core holds, ramps down to a stop, then asks to disengage
    let pose_row = |name, expect, inject: fn(&mut Rig)| Fault {
        speed: true,
        clear_after_ns: 16_000 * MS,
        reengage_after_ns: 18_000 * MS,
        ..f(name, expect, inject, |r: &mut Rig| r.pose = Pose::Normal)
    };
    vec![
        pose_row(
            "pose: loss (no poses; speed control on)",
            "Speed(OffRoute(PoseTimeout",
            |r| r.pose = Pose::Lost,
        ),
        pose_row(
            "pose: a 50 m jump sideways (held; speed control on)",
            "Speed(OffRoute(TooFar",
            |r| r.pose = Pose::Jump,
        ),
        f(
            "camera: stall (frames stop)",
            "CameraTimeout",
            |r| r.camera = Camera::Off,
            camera_good,
        ),
        f(
            "camera: corrupt JPEG (4 KiB of scan data overwritten)",
            "PerceptionFailure(Decode)",
            |r| r.camera = Camera::Corrupt,
            camera_good,
        ),
        f(
            "camera: corrupt JPEG (SOF header zeroed)",
            "PerceptionFailure(Decode)",
            |r| r.camera = Camera::CorruptHeader,
            camera_good,
        ),
        f(
            "camera: truncated JPEG",
            "PerceptionFailure(Decode)",
            |r| r.camera = Camera::Truncated,
            camera_good,
        ),
        f(
            "camera: raw Image, data shorter than height x step",
            "PerceptionFailure(Decode)",
            |r| r.camera = Camera::RawWrongSize,
            camera_good,
        ),
        f(
            "camera: stamps 10 s in the past",
            "",
            |r| r.camera = Camera::StampPast(10_000 * MS),
            camera_good,
        ),
        f(
            "camera: stamps going backwards (200 ms per frame)",
            "",
            |r| r.camera = Camera::StampBackwards,
            camera_good,
        ),
        f(
            "camera: stamps 5 s in the future",
            "",
            |r| r.camera = Camera::StampFuture(5_000 * MS),
            camera_good,
        ),
        Fault {
            disengages: false,
            ..f(
                "camera: bursts (5 frames at once every 167 ms)",
                "",
                |r| r.camera = Camera::Burst,
                camera_good,
            )
        },
        Fault {
            disengages: false,
            ..f(
                "clock: the wall clock steps 1 h forward (camera stamps on the same clock)",
                "",
                |r| wall_step(r, true),
                nothing,
            )
        },
        Fault {
            disengages: false,
            ..f(
                "clock: the wall clock steps 1 h back (camera stamps on the same clock)",
                "",
                |r| wall_step(r, false),
                nothing,
            )
        },
        f(
            "clock: the node's wall clock steps 1 h forward, the camera's does not",
            "",
            |r| r.node_wall_offset_ns += HOUR_NS,
            |r| r.camera_wall_offset_ns = r.node_wall_offset_ns,
        ),
        f(
            "model: NaN angle reaching the control half",
            "NonFiniteAngle",
            |r| r.model = Model::NanEstimate,
            model_real,
        ),
        f(
            "model: inference 400 ms per frame (slower than the deadline)",
            "",
            |r| r.model = Model::Slow(400 * MS),
            model_real,
        ),
        f(
            "model: inference hangs (frames keep coming)",
            "InferenceStall",
            |r| r.model = Model::Hung,
            model_real,
        ),
        f(
            "CAN: PACMod stops every report",
            "ReportTimeout",
            |r| {
                let t = r.t;
                r.sim.inject_fault(SimFault::SilenceAllReports, t)
            },
            |r| {
                let t = r.t;
                r.sim.clear_fault(SimFault::SilenceAllReports, t)
            },
        ),
        f(
            "CAN: STEERING_RPT stops",
            "ReportTimeout(Steering)",
            |r| {
                let t = r.t;
                r.sim.inject_fault(SimFault::SilenceSteeringReport, t)
            },
            |r| {
                let t = r.t;
                r.sim.clear_fault(SimFault::SilenceSteeringReport, t)
            },
        ),
        f(
            "CAN: STEERING_RPT PACMOD_FAULT",
            "Fault(",
            |r| {
                let t = r.t;
                r.sim.inject_fault(SimFault::SteeringPacmodFault, t)
            },
            |r| {
                let t = r.t;
                r.sim.clear_fault(SimFault::SteeringPacmodFault, t)
            },
        ),
        f(
            "CAN: STEERING_RPT VEHICLE_FAULT",
            "Fault(",
            |r| {
                let t = r.t;
                r.sim.inject_fault(SimFault::SteeringVehicleFault, t)
            },
            |r| {
                let t = r.t;
                r.sim.clear_fault(SimFault::SteeringVehicleFault, t)
            },
        ),
        f(
            "CAN: GLOBAL_RPT SYSTEM_FAULT_ACTIVE",
            "Fault",
            |r| {
                let t = r.t;
                r.sim.inject_fault(SimFault::SystemFault, t)
            },
            |r| {
                let t = r.t;
                r.sim.clear_fault(SimFault::SystemFault, t)
            },
        ),
        f(
            "CAN: bus-off (error frame; nothing gets through until the controller restarts)",
            "CanBus(BusOff)",
            |r| {
                r.wire = Wire::Off;
                let e = error_frame(r.t, class::BUS_OFF, [0; 8]);
                bus_event(r, e)
            },
            |r| {
                r.wire = Wire::Normal;
                let e = error_frame(r.t, class::RESTARTED, [0; 8]);
                bus_event(r, e)
            },
        ),
        Fault {
            disengages: false,
            ..f(
                "CAN: error-passive error frame (the bus still carries frames)",
                "-",
                |r| {
                    let data = [0, ctrl::TX_PASSIVE, 0, 0, 0, 0, 0, 0];
                    let e = error_frame(r.t, class::CONTROLLER, data);
                    bus_event(r, e)
                },
                nothing,
            )
        },
        f(
            "CAN: a frame refused by the OS (ENOBUFS, the kernel's TX queue full)",
            "CanBus(TxFailed",
            |r| {
                let e = BusEvent::Error {
                    t_ns: r.t,
                    error: CanBusError::TxFailed {
                        id: 0x12C,
                        errno: 105,
                    },
                };
                bus_event(r, e)
            },
            nothing,
        ),
        f(
            "CAN: the adapter's TX queue full (every frame refused until cleared)",
            "CanBus(TxQueueFull",
            |r| r.wire = Wire::TxFull,
            |r| r.wire = Wire::Normal,
        ),
        Fault {
            override_like: true,
            ..f(
                "CAN: driver torque on the wheel (override, then clear-override handshake)",
                "Intervention",
                |r| {
                    let t = r.t;
                    r.sim.apply_driver_torque(DRIVER_TORQUE_RAW, 500 * MS, t)
                },
                nothing,
            )
        },
        Fault {
            override_like: true,
            ..f(
                "CAN: brake override (BRAKE_RPT + GLOBAL_RPT OVERRIDE_ACTIVE)",
                "Intervention",
                |r| r.wire = Wire::OverrideBit(0x204),
                |r| r.wire = Wire::Normal,
            )
        },
        Fault {
            override_like: true,
            ..f(
                "CAN: accelerator override (ACCEL_RPT + GLOBAL_RPT OVERRIDE_ACTIVE)",
                "Intervention",
                |r| r.wire = Wire::OverrideBit(0x200),
                |r| r.wire = Wire::Normal,
            )
        },
    ]
}

/// Rows that fail today: open defects found by this matrix (issue 17),
/// listed so that the test still fails when one of them starts passing
/// (then remove it here and update `docs/reliability.md`) or another
/// row breaks.
/// - corrupt scan data: libjpeg-turbo decodes it without an error or a
///   warning (JPEG carries no checksum; bytes that still form valid
///   Huffman codes cannot be told from an image) and the model steers on
///   the garbled image. A limitation rather than a bug: what bounds it is
///   the gate (clamp, rate limit) and the transmit check, which this row
///   still checks (no violation).
///
/// (Fixed: stamps in the future were taken as age 0 and steered on; now a
/// stamp more than `node::slot::MAX_STAMP_AHEAD_NS` ahead is stale.)
const KNOWN_OPEN: [&str; 1] = ["camera: corrupt JPEG (4 KiB of scan data overwritten)"];

#[test]
fn fault_matrix_through_the_node_core() {
    let params = Params::from_file(&repo().join("launch-configs/sim.yaml")).expect("sim.yaml");
    let mut rows = Vec::new();
    for f in faults() {
        rows.push(run_fault(&params, &f));
    }
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
    println!(
        "\nfault matrix (transport: core+sim, simulated time; sim.yaml, {} Hz inference)",
        params.node.inference_rate_hz
    );
    println!("| fault | detection ms | ENABLE=0 on the wire ms (from fault) | ENABLE=0 after detection ms | cause | interventions | result |");
    println!("|---|---|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {} | {} | {} | {} | `{}` | {} | {} |",
            r.name,
            opt(r.detect_ms),
            opt(r.enable0_ms),
            opt(r.after_detect_ms),
            r.cause,
            r.interventions,
            match (r.pass, KNOWN_OPEN.contains(&r.name)) {
                (true, _) => "pass".to_string(),
                (false, true) => format!("FAIL (known, see KNOWN_OPEN): {}", r.why.join("; ")),
                (false, false) => format!("FAIL: {}", r.why.join("; ")),
            }
        );
    }
    let failed: Vec<&Row> = rows
        .iter()
        .filter(|r| r.pass == KNOWN_OPEN.contains(&r.name))
        .collect();
    assert!(
        failed.is_empty(),
        "{} rows changed (failing, or a known open one passing: update KNOWN_OPEN): {:?}",
        failed.len(),
        failed.iter().map(|r| (r.name, &r.why)).collect::<Vec<_>>()
    );
}
