//! `hil --fast`: the whole loop in process, on a simulated clock, as a
//! deterministic discrete-event simulation (like replay's engine): the
//! world ([`HilWorld`], the PACMod side of the bus), the node core exactly
//! as the live node runs it ([`FrameSlot`], [`InferenceLoop`] with the real
//! model, [`ControlCore`]), and between them the transport delays of the
//! scenario (camera -> slot, poses, CAN frames on the wire).
//!
//! - A camera capture arrives in the slot after `transport.camera_ms`; the
//!   control core hears of it (`FrameSeen`). Only a frame the inference
//!   loop's rate gate can take ([`InferenceLoop::admits`]: received at or
//!   after the gate's next instant) is rendered and JPEG-encoded; the others
//!   are put into the slot with an empty payload (the node never decodes a
//!   frame that is overwritten before it is taken, and the gate never takes
//!   one received before its next instant). Same slot, same counters.
//! - The loop takes a frame the moment it arrives if it is idle and the
//!   gate admits it (as the live inference thread does), runs
//!   `Perception::step`, and hands the estimate to the control core when the
//!   step's simulated time is up: fixed stage times from the scenario
//!   (deterministic), or the measured wall time of the step
//!   (`latency: {mode: measured}`: not deterministic). A frame that arrives
//!   while the step runs waits in the slot, newest wins.
//! - With `model: {oracle: ...}` the network is replaced by steering from
//!   the true geometry at the frame's capture (same gate, same staleness
//!   rule, same stage times; no rendering).
//! - Ties at one instant: queued deliveries first (in the order they were
//!   queued), then the world's deadline, then the control core's.

use super::frames::{FrameStatus, HilFrame};
use super::setup::Prepared;
use super::wall::WallOffsets;
use crate::can::{CanFrame, Endpoint, TimedFrame};
use crate::node::{
    CompressedCodec, ControlCore, ControlInput, Estimate, Frame, FrameId, FrameRateGate, FrameSlot,
    InferenceLoop, NodeOutput, PayloadKind, Perception, PerceptionCounters, PerceptionFailure,
    PerceptionStep, RawEncoding,
};
use crate::pacmod::{Codec, EngagementState, MessageKind, PacmodEvent};
use crate::sim::record::{CommandSample, LatencySample, RunEvent, RunRecord};
use crate::sim::scenario::LatencyModel;
use crate::sim::world::{Capture, HilWorld, WorldOutput};
use crate::sim::{CameraPayload, Oracle, SimCamera};
use crate::speed::SpeedCore;
use crate::time::{MonoTime, RosTime};
use anyhow::{Context, Result};
use std::collections::BTreeMap;

/// The simulated clock starts here (ns).
pub const T0_NS: u64 = 1_000_000_000;
/// ROS time of the simulated clock's 0 (2023-11-14T22:13:20Z).
pub const ROS_EPOCH_NS: u64 = 1_700_000_000_000_000_000;
/// The camera frames' `header.frame_id`.
pub const CAMERA_FRAME_ID: &str = "interfacea_link2";

const STUCK_STEP_NS: u64 = 1_000_000;
const MAX_TX_PER_INSTANT: usize = 32;

/// What steers: the network, or the oracle.
enum Source {
    Model(Box<InferenceLoop>),
    Oracle(Box<OracleSource>),
}

/// The oracle in the network's place: the same rate gate and staleness
/// rule, steering from the true geometry at the frame's capture.
struct OracleSource {
    oracle: Oracle,
    gate: FrameRateGate,
    frame: Frame,
    max_age_ns: u64,
    counters: PerceptionCounters,
}

impl Source {
    fn admits(&self, recv: MonoTime) -> bool {
        match self {
            Source::Model(l) => l.admits(recv),
            Source::Oracle(o) => o.gate.admits(recv),
        }
    }

    fn take(&mut self, slot: &mut FrameSlot) -> Option<crate::node::FrameMeta> {
        match self {
            Source::Model(l) => {
                if l.take(slot) {
                    l.frame().meta
                } else {
                    None
                }
            }
            Source::Oracle(o) => {
                if !slot.take_received_since(o.gate.earliest_recv_ns(), &mut o.frame) {
                    return None;
                }
                let meta = o.frame.meta?;
                o.gate.taken(meta.recv_ns);
                Some(meta)
            }
        }
    }

    fn counters(&self, slot: &FrameSlot) -> PerceptionCounters {
        let st = slot.stats();
        match self {
            Source::Model(l) => l.counters(st),
            Source::Oracle(o) => PerceptionCounters {
                frames_received: st.received,
                dropped_not_newest: st.not_newest,
                ..o.counters
            },
        }
    }
}

/// Something delivered later.
#[derive(Clone, Debug)]
enum Ev {
    ToNode(CanFrame),
    ToWorld(CanFrame),
    /// A camera frame and its stamp (the shared wall clock at capture).
    Frame(Capture, RosTime),
    Pose(crate::sim::Pose),
    Engage(bool),
    StepDone {
        input: Option<ControlInput>,
        frame: usize,
    },
}

/// What the in-process run produced.
pub struct FastOutput {
    pub record: RunRecord,
    pub frames: Vec<HilFrame>,
    /// Every frame the node sent, at its time (simulated ns).
    pub can_tx: Vec<(u64, CanFrame)>,
    /// JPEGs kept for outputs.mcap: (capture ns, frame, bytes).
    pub camera: Vec<(u64, u64, Vec<u8>)>,
    /// Simulated span, s; wall time of the loop, s.
    pub sim_s: f64,
    pub wall_s: f64,
    /// Frames rendered (and encoded) / not rendered.
    pub rendered: u64,
    pub skipped_render: u64,
    /// How latency was simulated.
    pub latency_model: String,
    pub stuck_deadlines: u64,
    pub perception: PerceptionCounters,
    /// Where the wall time went (not deterministic; `timing.json`).
    pub stages: StageTimes,
}

/// Wall time of the loop's stages, ns, from the run's compute clock: what
/// bounds the throughput (`timing.json`). The simulated clock never reads
/// them unless `latency: {mode: measured}`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    /// The camera's renderer (pixels of the frames rendered).
    pub render_ns: u64,
    /// The camera's JPEG encode (libjpeg-turbo).
    pub encode_ns: u64,
    /// `Perception::step` up to the tensor: the node's decode, crop, resize.
    pub preprocess_ns: u64,
    /// `Perception::step` from the tensor: the model (tract) and its decode.
    pub inference_ns: u64,
    /// Perception steps run.
    pub steps: u64,
}

impl StageTimes {
    /// The figures for `timing.json`, s, with the rest of `wall_s`.
    pub fn to_json(&self, wall_s: f64) -> serde_json::Value {
        let s = |ns: u64| ns as f64 * 1e-9;
        let staged = s(self.render_ns + self.encode_ns + self.preprocess_ns + self.inference_ns);
        serde_json::json!({
            "render_s": s(self.render_ns),
            "jpeg_encode_s": s(self.encode_ns),
            "node_preprocess_s": s(self.preprocess_ns),
            "node_inference_s": s(self.inference_ns),
            "rest_s": (wall_s - staged).max(0.0),
            "perception_steps": self.steps,
        })
    }
}

/// The in-process harness.
pub struct FastRun<'p> {
    prep: &'p Prepared,
    world: HilWorld,
    control: ControlCore,
    source: Source,
    slot: FrameSlot,
    camera: Option<SimCamera>,
    codec: Codec,
    queue: BTreeMap<(u64, u64), Ev>,
    seq: u64,
    now: u64,
    busy: bool,
    frames: Vec<HilFrame>,
    can_tx: Vec<(u64, CanFrame)>,
    camera_keep: Vec<(u64, u64, Vec<u8>)>,
    next_keep_ns: u64,
    pending_latency: Option<u64>,
    rendered: u64,
    skipped: u64,
    last_world_t: Option<u64>,
    last_ctl_t: Option<u64>,
    stuck: u64,
    was_armed: bool,
    compute_clock: Box<dyn FnMut() -> u64 + 'p>,
    stages: StageTimes,
    /// The simulated wall clock the camera and the node share.
    wall: WallOffsets,
}

fn ms_ns(ms: f64) -> u64 {
    (ms.max(0.0) * 1e6).round() as u64
}

impl<'p> FastRun<'p> {
    /// Builds the run: the world, the node core from `prep.params` (the
    /// model loaded from its file unless the scenario names the oracle).
    pub fn new(prep: &'p Prepared, compute_clock: Box<dyn FnMut() -> u64 + 'p>) -> Result<Self> {
        let params = &prep.params;
        let speed = SpeedCore::new(params.speed.clone(), &prep.trajectory)
            .context("the node's speed control")?;
        let control = ControlCore::new(&params.control_core(), Some(speed), T0_NS);
        let (source, camera) = match &prep.scenario.model.oracle {
            Some(o) => (
                Source::Oracle(Box::new(OracleSource {
                    oracle: Oracle::new(*o),
                    gate: FrameRateGate::new(params.node.inference_period_ns()),
                    frame: Frame::default(),
                    max_age_ns: params.node.max_frame_age_ns(),
                    counters: PerceptionCounters::default(),
                })),
                None,
            ),
            None => {
                let perception: Perception = crate::replay::perception_from_params(params)
                    .context("the node's perception (model)")?;
                (
                    Source::Model(Box::new(InferenceLoop::new(
                        perception,
                        params.node.inference_period_ns(),
                    ))),
                    Some(SimCamera::new(&prep.scenario.camera).context("the camera")?),
                )
            }
        };
        let world = HilWorld::new(prep.world.clone(), prep.legs.clone(), T0_NS);
        Ok(Self {
            prep,
            world,
            control,
            source,
            slot: FrameSlot::default(),
            camera,
            codec: Codec::new(params.pacmod.dbc_version),
            queue: BTreeMap::new(),
            seq: 0,
            now: T0_NS,
            busy: false,
            frames: Vec::new(),
            can_tx: Vec::new(),
            camera_keep: Vec::new(),
            next_keep_ns: T0_NS,
            pending_latency: None,
            rendered: 0,
            skipped: 0,
            last_world_t: None,
            last_ctl_t: None,
            stuck: 0,
            was_armed: false,
            compute_clock,
            stages: StageTimes::default(),
            wall: WallOffsets::new(ROS_EPOCH_NS),
        })
    }

    fn push(&mut self, t: u64, ev: Ev) {
        self.queue.insert((t, self.seq), ev);
        self.seq += 1;
    }

    fn deadline(&mut self, d: Option<u64>, last: Option<u64>) -> (u64, bool) {
        let d = d.unwrap_or(u64::MAX);
        match last {
            Some(l) if d <= l => (l + STUCK_STEP_NS, true),
            _ => (d, false),
        }
    }

    /// Runs to the end of the last leg (or the time limit); `progress`
    /// gets the share of the track driven, now and then.
    pub fn run(mut self, progress: &mut dyn FnMut(f64)) -> Result<FastOutput> {
        let wall0 = std::time::Instant::now();
        let limit = T0_NS + (self.prep.max_duration_s() * 1e9) as u64;
        let total_m = self.prep.total_length_m().max(1.0);
        let mut next_progress = T0_NS;
        // the world's first outputs (leg start, first reports)
        self.drain_world(T0_NS)?;
        while !self.world.finished() && self.now < limit {
            let q = self.queue.keys().next().map_or(u64::MAX, |k| k.0);
            let (w, w_stuck) = self.deadline(self.world.next_deadline(), self.last_world_t);
            let (c, c_stuck) = self.deadline(self.control.next_deadline(), self.last_ctl_t);
            let t = q.min(w).min(c).max(self.now);
            if t == u64::MAX {
                break;
            }
            self.now = t;
            if q <= t {
                if let Some((_, ev)) = self.queue.pop_first() {
                    self.deliver(ev, t)?;
                }
            } else if w <= t {
                if w_stuck {
                    self.stuck += 1;
                }
                self.world.handle_timeout(t);
                self.last_world_t = Some(t);
                self.drain_world(t)?;
            } else {
                if c_stuck {
                    self.stuck += 1;
                }
                self.control.handle_timeout(t);
                self.last_ctl_t = Some(t);
                self.drain_control(t);
            }
            if t >= next_progress {
                next_progress = t + 1_000_000_000;
                progress(self.driven_share(total_m));
            }
        }
        progress(1.0);
        let perception = self.source.counters(&self.slot);
        let end = self.now;
        let mut record = self.world.into_record(end);
        record.drops.not_newest = perception.dropped_not_newest;
        record.drops.stale = perception.dropped_stale;
        record.drops.decode_error = perception.decode_errors;
        record.drops.inference_error = perception.inference_errors;
        let mut frames = self.frames;
        for f in &mut frames {
            if f.status == FrameStatus::Pending {
                f.status = FrameStatus::EndOfRun;
            }
        }
        Ok(FastOutput {
            record,
            frames,
            can_tx: self.can_tx,
            camera: self.camera_keep,
            sim_s: end.saturating_sub(T0_NS) as f64 * 1e-9,
            wall_s: wall0.elapsed().as_secs_f64(),
            rendered: self.rendered,
            skipped_render: self.skipped,
            latency_model: describe_latency(&self.prep.scenario.latency),
            stuck_deadlines: self.stuck,
            perception,
            stages: self.stages,
        })
    }

    fn driven_share(&self, total_m: f64) -> f64 {
        let leg = self.world.leg();
        let done: f64 = self
            .prep
            .legs
            .iter()
            .take(leg)
            .map(|(t, _)| t.driven_length_m())
            .sum();
        let cur = self.world.track();
        let here = (self.world.s_m() - cur.start_s_m()).clamp(0.0, cur.driven_length_m());
        ((done + here) / total_m).clamp(0.0, 1.0)
    }

    fn deliver(&mut self, ev: Ev, t: u64) -> Result<()> {
        match ev {
            Ev::ToNode(frame) => {
                self.control.handle_frame(&TimedFrame { t_ns: t, frame }, t);
                self.drain_control(t);
            }
            Ev::ToWorld(frame) => {
                self.world.handle_frame(&TimedFrame { t_ns: t, frame }, t);
                self.drain_world(t)?;
            }
            Ev::Frame(cap, stamp) => self.on_frame(cap, stamp, t)?,
            Ev::Pose(pose) => {
                self.control.handle_input(
                    ControlInput::Pose {
                        x_m: pose.x_m,
                        y_m: pose.y_m,
                        yaw_rad: pose.yaw_rad,
                    },
                    t,
                );
                self.drain_control(t);
            }
            Ev::Engage(on) => {
                // the operator is the authorised one: an EngageRequest with
                // the node's token (node::engage), whatever `io.engage_auth`
                let req = ControlInput::EngageRequest {
                    engage: on,
                    token_valid: true,
                };
                self.control.handle_input(req, t);
                self.drain_control(t);
            }
            Ev::StepDone { input, frame } => {
                if let Some(input) = input {
                    if matches!(input, ControlInput::Estimate(_)) {
                        self.pending_latency = Some(self.frames[frame].capture_ns);
                    }
                    self.control.handle_input(input, t);
                }
                let counters = self.source.counters(&self.slot);
                self.control
                    .handle_input(ControlInput::PerceptionCounters(counters), t);
                self.drain_control_for(t, Some(frame));
                self.busy = false;
                self.try_take(t)?;
            }
        }
        Ok(())
    }

    fn on_frame(&mut self, cap: Capture, stamp: RosTime, t: u64) -> Result<()> {
        let recv = MonoTime::from_ns(t);
        // the age on arrival as the live adapter computes it: the shared
        // wall clock now minus the stamp (a frame in flight across a clock
        // step looks that much older or younger)
        let age = crate::node::arrival_age_ns(stamp, RosTime::from_ns(self.wall.wall_ns(t)));
        let idx = self.frames.len();
        if let Some(prev) = self
            .frames
            .iter_mut()
            .rev()
            .find(|f| f.status == FrameStatus::Pending)
        {
            prev.status = FrameStatus::NotNewest;
        }
        self.frames.push(HilFrame::new(&cap, t));
        self.control
            .handle_input(ControlInput::FrameSeen { recv_ns: recv }, t);
        self.drain_control(t);
        let params = &self.prep.scenario.camera;
        let raw = params.payload == CameraPayload::Raw;
        let kind = if raw {
            let (w, h) = (params.width_px as u32, params.height_px as u32);
            PayloadKind::Raw {
                width: w,
                height: h,
                step: 3 * w,
                encoding: RawEncoding::Rgb8,
            }
        } else {
            PayloadKind::Compressed {
                codec: CompressedCodec::Jpeg,
            }
        };
        let frame_id = FrameId::new(CAMERA_FRAME_ID);
        let admitted = self.source.admits(recv);
        match (admitted, self.camera.as_mut()) {
            (true, Some(cam)) => {
                let track = &self.world.tracks()[cap.leg];
                let c0 = (self.compute_clock)();
                cam.render(track, &cap.pose, cap.s_m, cap.frame);
                let c1 = (self.compute_clock)();
                self.stages.render_ns += c1.saturating_sub(c0);
                self.rendered += 1;
                let keep_hz = self.prep.scenario.outputs.mcap_camera_hz;
                let keep = keep_hz > 0.0 && cap.t_ns >= self.next_keep_ns;
                // the JPEG: every frame, or (raw) only those kept for outputs.mcap
                let jpeg = if keep || !raw {
                    let j = cam.encode_last().context("encoding a camera frame")?;
                    self.stages.encode_ns += (self.compute_clock)().saturating_sub(c1);
                    Some(j)
                } else {
                    None
                };
                if let (true, Some(j)) = (keep, jpeg) {
                    self.next_keep_ns = cap.t_ns + (1e9 / keep_hz) as u64;
                    self.camera_keep.push((cap.t_ns, cap.frame, j.to_vec()));
                }
                let payload = match jpeg {
                    Some(j) if !raw => j,
                    _ => cam.rgb(),
                };
                if cap.corrupt {
                    let bad = corrupt(payload);
                    self.slot.put(stamp, recv, age, kind, frame_id, &bad);
                } else {
                    self.slot.put(stamp, recv, age, kind, frame_id, payload);
                }
            }
            (_, cam) => {
                self.skipped += u64::from(cam.is_some());
                self.slot.put(stamp, recv, age, kind, frame_id, &[]);
            }
        }
        debug_assert_eq!(self.slot.stats().received as usize, idx + 1);
        if !self.busy {
            self.try_take(t)?;
        }
        Ok(())
    }

    /// Takes the newest frame if the gate admits it and runs the step.
    fn try_take(&mut self, t: u64) -> Result<()> {
        if self.busy {
            return Ok(());
        }
        let Some(meta) = self.source.take(&mut self.slot) else {
            return Ok(());
        };
        let idx = meta.seq as usize;
        let (pre_ns, inf_ns) = match self.prep.scenario.latency {
            LatencyModel::Fixed {
                preprocess_ms,
                inference_ms,
            } => (ms_ns(preprocess_ms), ms_ns(inference_ms)),
            LatencyModel::Measured => (0, 0),
        };
        let measured = matches!(self.prep.scenario.latency, LatencyModel::Measured);
        let tick = MonoTime::from_ns(t);
        let (step, done_at) = match &mut self.source {
            Source::Model(l) => {
                let clock = &mut self.compute_clock;
                let c0 = clock();
                let mut n = 0u32;
                // the clock at the end of pre-processing (the first reading)
                let mut c_pre = None;
                let step = l.run(
                    tick,
                    || {
                        n += 1;
                        let c = clock();
                        if n == 1 {
                            c_pre = Some(c);
                        }
                        if measured {
                            MonoTime::from_ns(t + c.saturating_sub(c0))
                        } else if n == 1 {
                            MonoTime::from_ns(t + pre_ns)
                        } else {
                            MonoTime::from_ns(t + pre_ns + inf_ns)
                        }
                    },
                    |_| {},
                );
                let c1 = (self.compute_clock)();
                if step.is_some() {
                    let c_pre = c_pre.unwrap_or(c1);
                    self.stages.steps += 1;
                    self.stages.preprocess_ns += c_pre.saturating_sub(c0);
                    self.stages.inference_ns += c1.saturating_sub(c_pre);
                }
                let done = if measured {
                    t + c1.saturating_sub(c0)
                } else {
                    t + pre_ns + inf_ns
                };
                (step, done)
            }
            Source::Oracle(o) => {
                let f = &self.frames[idx];
                let age = tick.since(meta.exposure_ns);
                let step = if age > o.max_age_ns {
                    o.counters.dropped_stale += 1;
                    PerceptionStep::Stale {
                        stamp_ns: meta.stamp_ns,
                        age_ns: age,
                    }
                } else {
                    let track = &self.world.tracks()[f.leg];
                    let a = o.oracle.steer(track, &f.pose, f.s_m, f.speed_m_s);
                    o.counters.estimates += 1;
                    PerceptionStep::Estimate(Estimate {
                        frame_seq: meta.seq,
                        frame_stamp_ns: meta.stamp_ns,
                        frame_recv_ns: meta.recv_ns,
                        preprocessed_ns: MonoTime::from_ns(t + pre_ns),
                        inferred_ns: MonoTime::from_ns(t + pre_ns + inf_ns),
                        model_angle_rad: a,
                        frame_id: meta.frame_id,
                    })
                };
                (Some(step), t + pre_ns + inf_ns)
            }
        };
        let rec = &mut self.frames[idx];
        rec.tick_ns = Some(t);
        let input = match step {
            Some(PerceptionStep::Estimate(e)) => {
                rec.status = FrameStatus::Used;
                rec.model_rad = Some(e.model_angle_rad);
                Some(ControlInput::Estimate(e))
            }
            Some(PerceptionStep::Stale { .. }) => {
                rec.status = FrameStatus::Stale;
                None
            }
            Some(PerceptionStep::Failed { stamp_ns, failure }) => {
                rec.status = match failure {
                    PerceptionFailure::Decode => FrameStatus::DecodeError,
                    PerceptionFailure::Inference => FrameStatus::InferenceError,
                };
                Some(ControlInput::PerceptionFailed {
                    frame_stamp_ns: stamp_ns,
                    failure,
                })
            }
            None => None,
        };
        self.busy = true;
        self.push(done_at.max(t), Ev::StepDone { input, frame: idx });
        Ok(())
    }

    fn drain_world(&mut self, t: u64) -> Result<()> {
        let can = (self.prep.scenario.transport.can_us.max(0.0) * 1e3).round() as u64;
        for _ in 0..MAX_TX_PER_INSTANT {
            match self.world.poll_transmit(t) {
                Some(f) => self.push(t + can, Ev::ToNode(f)),
                None => break,
            }
        }
        let tr = self.prep.scenario.transport;
        while let Some(out) = self.world.poll_output() {
            match out {
                WorldOutput::Capture(c) => {
                    let stamp = RosTime::from_ns(self.wall.wall_ns(c.t_ns));
                    self.push(t + ms_ns(tr.camera_ms), Ev::Frame(c, stamp));
                }
                WorldOutput::WallClockStep { step_ns } => self.wall.step(step_ns),
                WorldOutput::Pose { pose, .. } => self.push(t + ms_ns(tr.pose_ms), Ev::Pose(pose)),
                WorldOutput::Engage(on) => self.push(t, Ev::Engage(on)),
            }
        }
        Ok(())
    }

    fn drain_control(&mut self, t: u64) {
        self.drain_control_for(t, None);
    }

    fn drain_control_for(&mut self, t: u64, frame: Option<usize>) {
        let can = (self.prep.scenario.transport.can_us.max(0.0) * 1e3).round() as u64;
        let steering_id = self.codec.id(MessageKind::SteeringCmd);
        for _ in 0..MAX_TX_PER_INSTANT {
            let Some(f) = self.control.poll_transmit(t) else {
                break;
            };
            if f.id == steering_id && !f.extended {
                if let Some(capture_ns) = self.pending_latency.take() {
                    self.world.record_mut().latency.push(LatencySample {
                        capture_ns,
                        bus_ns: t,
                    });
                }
            }
            self.can_tx.push((t, f));
            self.push(t + can, Ev::ToWorld(f));
        }
        while let Some(out) = self.control.poll_output() {
            self.on_output(out, t, frame);
        }
        let armed = self.control.state().is_armed();
        self.was_armed = armed;
    }

    fn on_output(&mut self, out: NodeOutput, t: u64, frame: Option<usize>) {
        match out {
            NodeOutput::SteeringCommand(c) => {
                let capture_ns = self.wall.mono_ns(c.stamp_ns.ns(), t);
                let idx =
                    frame.or_else(|| self.frames.iter().rposition(|f| f.capture_ns == capture_ns));
                let frame_no = idx.map(|i| self.frames[i].frame);
                if let Some(i) = idx {
                    let f = &mut self.frames[i];
                    f.setpoint_rad = Some(c.setpoint_rad);
                    f.engaged = Some(c.engaged);
                }
                self.world.record_mut().commands.push(CommandSample {
                    t_ns: t,
                    capture_ns,
                    frame: frame_no,
                    setpoint_rad: c.setpoint_rad,
                    model_rad: c.model_angle_rad,
                    engaged: c.engaged,
                });
            }
            NodeOutput::Pacmod(PacmodEvent::Intervention(r)) => {
                let coarse = super::coarse_cause(r.cause);
                self.world.record_mut().events.push(RunEvent::Intervention {
                    t_ns: r.t_ns,
                    cause: r.cause.as_str().to_string(),
                    coarse: coarse.to_string(),
                });
            }
            NodeOutput::Pacmod(PacmodEvent::Transition {
                t_ns,
                from,
                to,
                cause,
            }) => {
                let armed = |s: EngagementState| s.is_armed();
                if armed(from) && !armed(to) {
                    self.world
                        .record_mut()
                        .events
                        .push(RunEvent::NodeDisengage {
                            t_ns,
                            cause: format!("{cause:?}"),
                        });
                }
            }
            // a refused engage (node::engage: rate limit, token) shows in
            // the run as the car staying under the driver's control
            NodeOutput::Pacmod(PacmodEvent::EngageRejected { .. })
            | NodeOutput::EngageRefused { .. }
            | NodeOutput::Disengaged { .. }
            | NodeOutput::Diagnostics(_) => {}
        }
    }
}

/// A damaged frame. A JPEG: the headers, then the entropy-coded data cut
/// short after a third and a run of bytes that are no valid Huffman code.
/// A raw frame (`camera.payload: raw`): a third of its rows and those
/// bytes, a size the node's raw-image path refuses.
pub fn corrupt(payload: &[u8]) -> Vec<u8> {
    let keep = payload.len() / 3;
    let mut v = payload[..keep].to_vec();
    v.extend(std::iter::repeat_n(0xFFu8, 64));
    v.extend_from_slice(&[0xFF, 0xD9]);
    v
}

/// The latency model in words (metrics.json says which one ran).
pub fn describe_latency(l: &LatencyModel) -> String {
    match l {
        LatencyModel::Fixed {
            preprocess_ms,
            inference_ms,
        } => format!(
            "fixed: decode + pre-processing {preprocess_ms} ms, inference {inference_ms} ms (simulated, deterministic)"
        ),
        LatencyModel::Measured => {
            "measured: the wall time of each perception step on this machine (not deterministic)"
                .to_string()
        }
    }
}
