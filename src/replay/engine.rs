//! The replay engine: the node core driven by a recording's clock.
//!
//! A single-threaded discrete-event loop over the recording's log time.
//! It runs the *same* objects as the live node ([`FrameSlot`],
//! [`Perception`], [`ControlCore`]) and nothing else decides what the node
//! does:
//!
//! - a camera message is put into the slot at its log time (the receive
//!   time), with `stamp_age = log time - header stamp`, and reported to the
//!   control core as [`ControlInput::FrameSeen`];
//! - the inference loop takes a frame the moment it arrives if the rate gate
//!   of `node.inference_rate_hz` admits it ([`FrameRateGate`], as on the
//!   car; the other frames are overwritten in the slot and dropped as *not
//!   newest*). That instant is the inference tick: it runs
//!   [`Perception::step`] with `now` = the tick (stale frames are dropped by
//!   the same rule), and hands the estimate, failure and counters to the
//!   control core;
//! - recorded CAN frames go to [`ControlCore::handle_frame`] at their log
//!   time, poses as [`ControlInput::Pose`];
//! - the control core's deadlines ([`Endpoint::next_deadline`]) become
//!   `handle_timeout` calls, and after every event `poll_transmit` is drained:
//!   every CAN frame the node would have sent is kept with its simulated time.
//!
//! Ties at one instant: recorded messages first (in bag order), then the
//! inference tick, then the control deadline. Simulated compute time is
//! zero: the stage clock of [`Perception::step`] is held at the tick.
//! Nothing here reads a clock except `compute_clock`, used only to time
//! each `Perception::step` for the timing report, never fed back into the
//! timeline: two replays of one recording give the same records.

use super::series::{Series, DEFAULT_MAX_GAP_NS};
use crate::bag::{self, BagMessage};
use crate::can::Endpoint;
use crate::can::{CanFrame, TimedFrame};
use crate::model::{Distribution, Grid, GridKind, Prediction};
use crate::msgs::{CanFrameMsg, CompressedImage, Float64, Image, PoseStamped, RosType};
use crate::node::{
    CompressedCodec, ControlCore, ControlCoreParams, ControlInput, Frame, FrameId, FrameSlot,
    InferenceLoop, NodeOutput, PayloadKind, Perception, PerceptionCounters, PerceptionFailure,
    PerceptionStep, RawEncoding, SlotStats,
};
use crate::pacmod::{Codec, Message, MessageKind, PacmodCounters};
use crate::time::{MonoTime, RosTime};

/// The node's default topics.
pub const DEFAULT_CAMERA_TOPIC: &str = "/interfacea/link2/image/compressed";
pub const DEFAULT_POSE_TOPIC: &str = "/current_pose";
pub const DEFAULT_CAN_TOPIC: &str = "/pacmod/can_rx";

/// At most this many frames leave the control core at one instant (the
/// scheduler spaces frames, so more would mean a bug; the cap keeps the
/// loop finite whatever happens).
const MAX_TX_PER_INSTANT: usize = 16;
/// A control deadline that does not move past the instant it was handled
/// is retried this much later (and counted), so the loop always advances.
const STUCK_DEADLINE_STEP_NS: u64 = 1_000_000;

/// Which topics the replay reads.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Topics {
    /// `sensor_msgs/CompressedImage` or `sensor_msgs/Image`.
    pub camera: String,
    /// `geometry_msgs/PoseStamped`.
    pub pose: String,
    /// `can_msgs/Frame`: the PACMod reports as received by the node.
    pub can: String,
    /// Optional `std_msgs/Float64` steering-wheel angle (rad, positive =
    /// left) used as ground truth instead of STEERING_RPT.MANUAL_INPUT.
    pub steering: Option<String>,
}

impl Default for Topics {
    fn default() -> Self {
        Self {
            camera: DEFAULT_CAMERA_TOPIC.into(),
            pose: DEFAULT_POSE_TOPIC.into(),
            can: DEFAULT_CAN_TOPIC.into(),
            steering: None,
        }
    }
}

impl Topics {
    pub fn all(&self) -> Vec<String> {
        let mut v = vec![self.camera.clone(), self.pose.clone(), self.can.clone()];
        v.extend(self.steering.clone());
        v
    }
}

/// Engine settings besides the node's parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct EngineOptions {
    pub topics: Topics,
    /// Keep each used frame's distribution over the grid (classification,
    /// EBM, MDN) for heat-map plots.
    pub capture_distributions: bool,
    /// See [`super::series`]: the longest gap over which a recorded value is
    /// still aligned to a frame.
    pub max_gap_ns: u64,
}

impl Default for EngineOptions {
    fn default() -> Self {
        Self {
            topics: Topics::default(),
            capture_distributions: false,
            max_gap_ns: DEFAULT_MAX_GAP_NS,
        }
    }
}

/// What became of one camera frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameStatus {
    /// Taken by the inference loop and steered on.
    Used,
    /// Overwritten in the slot by a newer frame before a tick took it.
    NotNewest,
    /// Taken, but older than `node.max_frame_age_ms` at the tick.
    Stale,
    /// Taken; the payload could not be decoded / pre-processed.
    DecodeError,
    /// Taken; the model failed or gave a non-finite angle.
    InferenceError,
    /// A camera message the node cannot take (unknown format or encoding).
    Unsupported,
    /// Still in the slot when the replay ended.
    EndOfReplay,
}

impl FrameStatus {
    /// The `drop_reason` column; `None` for a used frame.
    pub const fn drop_reason(self) -> Option<&'static str> {
        match self {
            Self::Used => None,
            Self::NotNewest => Some("not_newest"),
            Self::Stale => Some("stale"),
            Self::DecodeError => Some("decode_error"),
            Self::InferenceError => Some("inference_error"),
            Self::Unsupported => Some("unsupported"),
            Self::EndOfReplay => Some("end_of_replay"),
        }
    }
}

impl FrameStatus {
    /// Every way a frame can be dropped, in the order the console summary
    /// lists them.
    pub const DROPS: [FrameStatus; 6] = [
        Self::NotNewest,
        Self::Stale,
        Self::DecodeError,
        Self::InferenceError,
        Self::Unsupported,
        Self::EndOfReplay,
    ];

    /// The console summary's label.
    pub const fn label(self) -> &'static str {
        match self {
            Self::Used => "used",
            Self::NotNewest => "not newest",
            Self::Stale => "stale",
            Self::DecodeError => "decode error",
            Self::InferenceError => "inference error",
            Self::Unsupported => "unsupported format",
            Self::EndOfReplay => "end of replay",
        }
    }
}

/// How many frames were dropped for one reason, and the header stamp of
/// the first of them (to find it in the recording).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DropCount {
    pub status: FrameStatus,
    pub count: u64,
    pub first_stamp_ns: Option<u64>,
}

/// The drops of `frames` by reason, one entry per reason of
/// [`FrameStatus::DROPS`] (zero counts included), first stamps in log order.
pub fn drops_by_reason(frames: &[ReplayFrame]) -> Vec<DropCount> {
    FrameStatus::DROPS
        .iter()
        .map(|&status| {
            let mut of = frames.iter().filter(|f| f.status == status);
            let first = of.next();
            DropCount {
                status,
                count: first.map_or(0, |_| 1 + of.count() as u64),
                first_stamp_ns: first.map(|f| f.stamp_ns),
            }
        })
        .collect()
}

/// One camera frame of the replay.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayFrame {
    /// Header stamp, ns.
    pub stamp_ns: u64,
    /// Log (receive) time, ns: when it entered the slot.
    pub log_ns: u64,
    pub status: FrameStatus,
    /// The tick that took it from the slot.
    pub tick_ns: Option<u64>,
    /// Its age at that tick (from the stamp mapped onto the log clock).
    pub age_ns: Option<u64>,
    /// The model's steering-wheel angle, rad.
    pub model_angle_rad: Option<f64>,
    /// The gated setpoint latched for PACMod, rad (the commanded angle).
    pub setpoint_rad: Option<f64>,
    /// The position in the STEERING_CMD sent for it (slewed; the measured
    /// angle while the node is not engaged), rad.
    pub cmd_position_rad: Option<f64>,
    /// Whether the node was engaged when it steered on this frame.
    pub node_engaged: Option<bool>,
    /// Recorded steering-wheel angle at the stamp (see [`super::series`]), rad.
    pub ground_truth_rad: Option<f64>,
    /// Recorded VEHICLE_SPEED_RPT at the stamp, m/s.
    pub speed_m_s: Option<f64>,
    /// Recorded GLOBAL_RPT.SYSTEM_ENABLED at the stamp.
    pub recorded_engaged: Option<bool>,
    /// Wall-clock time of `Perception::step` (varies per run; timing only).
    pub compute_ns: Option<u64>,
    /// ... split into decode + pre-process and inference (timing only).
    pub stage_ns: Option<(u64, u64)>,
}

/// A CAN frame the node sent, at its simulated time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TxFrame {
    pub t_ns: u64,
    pub frame: CanFrame,
}

/// A node output at its simulated time.
#[derive(Clone, Debug, PartialEq)]
pub struct TimedOutput {
    pub t_ns: u64,
    pub output: NodeOutput,
}

/// A model's distribution, copied out of the model's buffers.
#[derive(Clone, Debug, PartialEq)]
pub enum CapturedDistribution {
    Grid {
        grid: Grid,
        kind: GridKind,
        values: Vec<f32>,
    },
    Mixture {
        weights: Vec<f32>,
        means_rad: Vec<f32>,
        sigmas_rad: Vec<f32>,
    },
}

impl CapturedDistribution {
    fn from_prediction(p: &Prediction<'_>) -> Option<Self> {
        match p.distribution {
            Distribution::None => None,
            Distribution::Grid { grid, kind, values } => Some(Self::Grid {
                grid,
                kind,
                values: values.to_vec(),
            }),
            Distribution::Mixture {
                weights,
                means_rad,
                sigmas_rad,
            } => Some(Self::Mixture {
                weights: weights.to_vec(),
                means_rad: means_rad.to_vec(),
                sigmas_rad: sigmas_rad.to_vec(),
            }),
        }
    }
}

/// A perception step computed ahead of the timeline (on another thread,
/// by another [`Perception`] built from the same parameters, on the same
/// frame and tick): see [`StepOracle`].
#[derive(Clone, Debug, PartialEq)]
pub struct PrecomputedStep {
    pub step: PerceptionStep,
    pub distribution: Option<CapturedDistribution>,
    pub compute_ns: u64,
    pub stage_ns: Option<(u64, u64)>,
}

/// Supplies steps computed ahead. The engine asks at each tick for the
/// frame it took (by log time and stamp); `None` makes it run its own
/// [`Perception::step`]. An oracle may only answer with the result of
/// `Perception::step(frame, tick_ns)` for exactly that frame and tick, so
/// the records do not depend on whether or where a step was computed.
pub trait StepOracle {
    fn take(&mut self, log_ns: u64, stamp_ns: u64, tick_ns: u64) -> Option<PrecomputedStep>;
}

/// The distribution behind one used frame.
#[derive(Clone, Debug, PartialEq)]
pub struct DistributionSample {
    /// Index into [`ReplayOutput::frames`].
    pub frame: usize,
    pub stamp_ns: u64,
    pub distribution: CapturedDistribution,
}

/// What the engine saw besides camera frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EngineCounters {
    pub camera_messages: u64,
    pub can_messages: u64,
    /// Recorded RTR / error frames (not handed to the core).
    pub can_non_data: u64,
    pub pose_messages: u64,
    pub steering_messages: u64,
    /// Messages whose CDR or type did not decode (skipped, first error kept).
    pub bad_messages: u64,
    pub inference_ticks: u64,
    /// Perception steps supplied by the [`StepOracle`] (computed ahead).
    pub precomputed_steps: u64,
    pub control_timeouts: u64,
    pub stuck_deadlines: u64,
}

/// Everything a replay produced.
#[derive(Clone, Debug)]
pub struct ReplayOutput {
    /// Simulated span: the engine's start and the last instant it processed.
    pub start_ns: u64,
    pub end_ns: u64,
    pub frames: Vec<ReplayFrame>,
    pub can_tx: Vec<TxFrame>,
    pub outputs: Vec<TimedOutput>,
    pub distributions: Vec<DistributionSample>,
    /// The recorded ground-truth series (log time, rad).
    pub ground_truth: Vec<(u64, f64)>,
    pub counters: EngineCounters,
    pub perception: PerceptionCounters,
    pub slot: SlotStats,
    pub pacmod: PacmodCounters,
    /// The first message that failed to decode, for the report.
    pub first_bad_message: Option<String>,
}

impl ReplayOutput {
    pub fn span_ns(&self) -> u64 {
        self.end_ns.saturating_sub(self.start_ns)
    }
}

/// The engine. Feed it the recording's messages in log-time order with
/// [`ReplayEngine::handle_message`], then call [`ReplayEngine::finish`].
pub struct ReplayEngine<'o, C: FnMut() -> u64> {
    /// The perception half with the rate gate (as in the live node).
    inference: InferenceLoop,
    oracle: Option<Box<dyn StepOracle + 'o>>,
    /// Counters of the steps the oracle supplied.
    oracle_counters: PerceptionCounters,
    control: ControlCore,
    slot: FrameSlot,
    codec: Codec,
    opts: EngineOptions,
    compute_clock: C,
    start_ns: u64,
    now_ns: u64,
    next_tick_ns: Option<u64>,
    last_timeout_ns: Option<u64>,
    pending: Option<usize>,
    frames: Vec<ReplayFrame>,
    can_tx: Vec<TxFrame>,
    outputs: Vec<TimedOutput>,
    distributions: Vec<DistributionSample>,
    truth: Series<f64>,
    speed: Series<f64>,
    engaged: Series<bool>,
    counters: EngineCounters,
    first_bad: Option<String>,
}

impl<'o, C: FnMut() -> u64> ReplayEngine<'o, C> {
    /// An engine whose simulated time starts at `start_ns` (the first log
    /// time replayed); `speed` is the longitudinal core, as the live node
    /// builds it (`None` when `speed.enabled` is false). `compute_clock` is read around each perception step
    /// only (monotonic ns; the CLI passes the wall clock, tests a fake).
    pub fn new(
        perception: Perception,
        core: &ControlCoreParams,
        speed: Option<crate::speed::SpeedCore>,
        opts: EngineOptions,
        start_ns: u64,
        compute_clock: C,
    ) -> Self {
        Self {
            inference: InferenceLoop::new(perception, core.node.inference_period_ns()),
            oracle: None,
            oracle_counters: PerceptionCounters::default(),
            control: ControlCore::new(core, speed, start_ns),
            slot: FrameSlot::default(),
            codec: Codec::new(core.pacmod.dbc_version),
            compute_clock,
            start_ns,
            now_ns: start_ns,
            next_tick_ns: None,
            last_timeout_ns: None,
            pending: None,
            frames: Vec::new(),
            can_tx: Vec::new(),
            outputs: Vec::new(),
            distributions: Vec::new(),
            truth: Series::new(),
            speed: Series::new(),
            engaged: Series::new(),
            counters: EngineCounters::default(),
            first_bad: None,
            opts,
        }
    }

    /// Lets `oracle` supply perception steps computed ahead (see [`StepOracle`]).
    pub fn set_oracle(&mut self, oracle: Box<dyn StepOracle + 'o>) {
        self.oracle = Some(oracle);
    }

    /// The perception counters, including the steps the oracle supplied.
    fn perception_counters(&self) -> PerceptionCounters {
        let slot = self.slot.stats();
        let mut c = self.inference.counters(slot);
        let o = &self.oracle_counters;
        c.dropped_stale += o.dropped_stale;
        c.decode_errors += o.decode_errors;
        c.inference_errors += o.inference_errors;
        c.estimates += o.estimates;
        c
    }

    /// The simulated time of the last event processed.
    pub fn now_ns(&self) -> u64 {
        self.now_ns
    }

    pub fn frames(&self) -> &[ReplayFrame] {
        &self.frames
    }

    pub fn control(&self) -> &ControlCore {
        &self.control
    }

    /// Runs every tick and control deadline before the message's log time,
    /// then handles the message at its log time. Messages of other topics
    /// are ignored; undecodable ones are counted and skipped.
    pub fn handle_message(&mut self, msg: &BagMessage) {
        let t = msg.log_time_ns.max(self.now_ns);
        self.advance_before(t);
        self.now_ns = t;
        let topic: &str = &msg.topic;
        let r = if topic == self.opts.topics.camera {
            self.on_camera(msg, t)
        } else if topic == self.opts.topics.can {
            self.on_can(msg, t)
        } else if topic == self.opts.topics.pose {
            self.on_pose(msg, t)
        } else if self.opts.topics.steering.as_deref() == Some(topic) {
            self.on_steering(msg, t)
        } else {
            Ok(())
        };
        if let Err(e) = r {
            self.counters.bad_messages += 1;
            if self.first_bad.is_none() {
                self.first_bad = Some(e.to_string());
            }
        }
    }

    /// Runs the timeline up to and including `end_ns`, aligns the recorded
    /// series to the frames and returns everything.
    pub fn finish(mut self, end_ns: u64) -> ReplayOutput {
        let end_ns = end_ns.max(self.now_ns);
        self.advance_before(end_ns.saturating_add(1));
        self.now_ns = end_ns;
        let gap = self.opts.max_gap_ns;
        for f in &mut self.frames {
            f.ground_truth_rad = self.truth.interpolate(f.stamp_ns, gap);
            f.speed_m_s = self.speed.interpolate(f.stamp_ns, gap);
            f.recorded_engaged = self.engaged.latest(f.stamp_ns, gap);
        }
        let slot = self.slot.stats();
        ReplayOutput {
            start_ns: self.start_ns,
            end_ns,
            perception: self.perception_counters(),
            slot,
            pacmod: self.control.pacmod().counters(),
            frames: self.frames,
            can_tx: self.can_tx,
            outputs: self.outputs,
            distributions: self.distributions,
            ground_truth: self.truth.samples().to_vec(),
            counters: self.counters,
            first_bad_message: self.first_bad,
        }
    }

    /// Processes inference ticks and control deadlines strictly before `limit_ns`.
    fn advance_before(&mut self, limit_ns: u64) {
        loop {
            let tick = self.next_tick_ns.unwrap_or(u64::MAX);
            let (ctl, bumped) = self.control_due();
            let t = tick.min(ctl);
            if t >= limit_ns {
                return;
            }
            let t = t.max(self.now_ns);
            self.now_ns = t;
            if tick <= ctl {
                self.tick(t);
            } else {
                if bumped {
                    self.counters.stuck_deadlines += 1;
                }
                self.control_timeout(t);
            }
        }
    }

    /// The control core's next deadline, and whether it had to be moved
    /// because it did not pass the last instant it was handled at.
    fn control_due(&self) -> (u64, bool) {
        let d = self.control.next_deadline().unwrap_or(u64::MAX);
        match self.last_timeout_ns {
            Some(last) if d <= last => (last.saturating_add(STUCK_DEADLINE_STEP_NS), true),
            _ => (d, false),
        }
    }

    fn control_timeout(&mut self, t: u64) {
        self.counters.control_timeouts += 1;
        self.control.handle_timeout(t);
        self.drain(t, None);
        self.last_timeout_ns = Some(t);
    }

    /// One inference-loop iteration at `t`.
    fn tick(&mut self, t: u64) {
        self.next_tick_ns = None;
        self.counters.inference_ticks += 1;
        if !self.inference.take(&mut self.slot) {
            return;
        }
        let Some(idx) = self.pending.take() else {
            return;
        };
        let (log_ns, stamp_ns) = (self.frames[idx].log_ns, self.frames[idx].stamp_ns);
        let pre = self
            .oracle
            .as_mut()
            .and_then(|o| o.take(log_ns, stamp_ns, t));
        let (step, captured, compute, stages) = match pre {
            Some(mut p) => {
                // The frame's identity is the engine's (slot sequence, receive time).
                if let (PerceptionStep::Estimate(e), Some(meta)) =
                    (&mut p.step, self.inference.frame().meta)
                {
                    e.frame_seq = meta.seq;
                    e.frame_stamp_ns = meta.stamp_ns;
                    e.frame_recv_ns = meta.recv_ns;
                }
                self.counters.precomputed_steps += 1;
                let c = &mut self.oracle_counters;
                match p.step {
                    PerceptionStep::Stale { .. } => c.dropped_stale += 1,
                    PerceptionStep::Failed {
                        failure: PerceptionFailure::Decode,
                        ..
                    } => c.decode_errors += 1,
                    PerceptionStep::Failed { .. } => c.inference_errors += 1,
                    PerceptionStep::Estimate(_) => c.estimates += 1,
                }
                (Some(p.step), p.distribution, p.compute_ns, p.stage_ns)
            }
            None => {
                let capture = self.opts.capture_distributions;
                let (perception, frame) = self.inference.parts_mut();
                let r = perception_step(perception, frame, t, capture, &mut self.compute_clock);
                (r.step, r.distribution, r.compute_ns, r.stage_ns)
            }
        };
        let counters = self.perception_counters();
        let rec = &mut self.frames[idx];
        rec.tick_ns = Some(t);
        // the slot's exposure time: the stamp, never later than the receive time
        rec.age_ns = Some(t.saturating_sub(rec.stamp_ns.min(rec.log_ns)));
        match step {
            Some(PerceptionStep::Stale { age_ns, .. }) => {
                rec.status = FrameStatus::Stale;
                rec.age_ns = Some(age_ns);
            }
            Some(PerceptionStep::Failed { failure, .. }) => {
                rec.status = match failure {
                    PerceptionFailure::Decode => FrameStatus::DecodeError,
                    PerceptionFailure::Inference => FrameStatus::InferenceError,
                };
                rec.compute_ns = Some(compute);
            }
            Some(PerceptionStep::Estimate(e)) => {
                rec.status = FrameStatus::Used;
                rec.model_angle_rad = Some(e.model_angle_rad);
                rec.compute_ns = Some(compute);
                rec.stage_ns = stages;
                if let Some(distribution) = captured {
                    self.distributions.push(DistributionSample {
                        frame: idx,
                        stamp_ns: rec.stamp_ns,
                        distribution,
                    });
                }
            }
            // A taken frame always has its metadata; nothing to do otherwise.
            None => {}
        }
        if let Some(input) = step.as_ref().and_then(PerceptionStep::control_input) {
            self.control.handle_input(input, t);
        }
        self.control
            .handle_input(ControlInput::PerceptionCounters(counters), t);
        self.drain(t, Some(idx));
    }

    /// Sends what the control core has due at `t` and collects its outputs;
    /// a steering command is attached to frame `frame` (the one just steered on).
    fn drain(&mut self, t: u64, frame: Option<usize>) {
        let steering_id = self.codec.id(MessageKind::SteeringCmd);
        let mut sent_steering = false;
        for _ in 0..MAX_TX_PER_INSTANT {
            match self.control.poll_transmit(t) {
                Some(f) => {
                    sent_steering |= f.id == steering_id && !f.extended;
                    self.can_tx.push(TxFrame { t_ns: t, frame: f });
                }
                None => break,
            }
        }
        while let Some(output) = self.control.poll_output() {
            if let (NodeOutput::SteeringCommand(c), Some(i)) = (&output, frame) {
                let rec = &mut self.frames[i];
                rec.setpoint_rad = Some(c.setpoint_rad);
                rec.node_engaged = Some(c.engaged);
                rec.cmd_position_rad = Some(if sent_steering {
                    self.control.pacmod().commanded_position_rad()
                } else {
                    c.commanded_rad
                });
            }
            self.outputs.push(TimedOutput { t_ns: t, output });
        }
    }

    fn on_camera(&mut self, msg: &BagMessage, t: u64) -> Result<(), bag::BagError> {
        self.counters.camera_messages += 1;
        let (stamp_ns, kind, frame_id, data) = if *msg.ros_type == *CompressedImage::ros_type_name()
        {
            let img: CompressedImage = bag::decode(msg)?;
            let kind =
                CompressedCodec::parse(&img.format).map(|codec| PayloadKind::Compressed { codec });
            (
                img.header.stamp.to_ns(),
                kind,
                FrameId::new(&img.header.frame_id),
                img.data,
            )
        } else {
            let img: Image = bag::decode(msg)?;
            let kind = RawEncoding::parse(&img.encoding).map(|encoding| PayloadKind::Raw {
                width: img.width,
                height: img.height,
                step: img.step,
                encoding,
            });
            (
                img.header.stamp.to_ns(),
                kind,
                FrameId::new(&img.header.frame_id),
                img.data,
            )
        };
        let mut rec = ReplayFrame {
            stamp_ns,
            log_ns: t,
            status: FrameStatus::EndOfReplay,
            tick_ns: None,
            age_ns: None,
            model_angle_rad: None,
            setpoint_rad: None,
            cmd_position_rad: None,
            node_engaged: None,
            ground_truth_rad: None,
            speed_m_s: None,
            recorded_engaged: None,
            compute_ns: None,
            stage_ns: None,
        };
        let idx = self.frames.len();
        match kind {
            Some(kind) => {
                if let Some(prev) = self.pending.replace(idx) {
                    self.frames[prev].status = FrameStatus::NotNewest;
                }
                // Replay's node clock is the recording's log time, which was
                // ROS (wall) time when it was recorded: the stamp's age is
                // the log time minus the stamp.
                let (stamp, recv) = (RosTime::from_ns(stamp_ns), MonoTime::from_ns(t));
                let age = crate::node::arrival_age_ns(stamp, RosTime::from_ns(t));
                self.slot.put(stamp, recv, age, kind, frame_id, &data);
                // Taken the moment it arrives if the rate gate admits it.
                if self.next_tick_ns.is_none() && self.inference.admits(recv) {
                    self.next_tick_ns = Some(t);
                }
            }
            None => rec.status = FrameStatus::Unsupported,
        }
        self.frames.push(rec);
        self.control.handle_input(
            ControlInput::FrameSeen {
                recv_ns: MonoTime::from_ns(t),
            },
            t,
        );
        self.drain(t, None);
        Ok(())
    }

    fn on_can(&mut self, msg: &BagMessage, t: u64) -> Result<(), bag::BagError> {
        self.counters.can_messages += 1;
        let m: CanFrameMsg = bag::decode(msg)?;
        let Some(frame) = bag::to_can_frame(&m)? else {
            self.counters.can_non_data += 1;
            return Ok(());
        };
        if let Ok(report) = self.codec.decode(&frame) {
            match report {
                Message::SteeringRpt(r) if self.opts.topics.steering.is_none() => {
                    self.truth.push(t, r.manual_input_rad);
                }
                Message::GlobalRpt(r) => {
                    self.engaged.push(t, r.system_enabled);
                }
                Message::VehicleSpeedRpt(r) if r.valid => {
                    self.speed.push(t, r.speed_m_s);
                }
                _ => {}
            }
        }
        self.control.handle_frame(&TimedFrame { t_ns: t, frame }, t);
        self.drain(t, None);
        Ok(())
    }

    fn on_pose(&mut self, msg: &BagMessage, t: u64) -> Result<(), bag::BagError> {
        self.counters.pose_messages += 1;
        let p: PoseStamped = bag::decode(msg)?;
        self.control.handle_input(
            ControlInput::Pose {
                x_m: p.pose.position.x,
                y_m: p.pose.position.y,
                yaw_rad: p.pose.orientation.yaw_rad(),
            },
            t,
        );
        self.drain(t, None);
        Ok(())
    }

    fn on_steering(&mut self, msg: &BagMessage, t: u64) -> Result<(), bag::BagError> {
        self.counters.steering_messages += 1;
        let v: Float64 = bag::decode(msg)?;
        if v.data.is_finite() {
            self.truth.push(t, v.data);
        }
        Ok(())
    }
}

/// One [`Perception::step`] at `tick_ns` with `compute_clock` read around
/// it (and after each stage, on the side: the stage clock given to the step
/// returns the tick). Returns the step, the captured distribution, the
/// compute time and the (decode + pre-process, inference) split.
pub fn perception_step(
    perception: &mut Perception,
    frame: &Frame,
    tick_ns: u64,
    capture: bool,
    compute_clock: &mut impl FnMut() -> u64,
) -> StepTimed {
    let mut captured = None;
    let c0 = compute_clock();
    let mut marks = [c0; 2];
    let mut n_marks = 0;
    let tick = MonoTime::from_ns(tick_ns);
    let step = perception.step(
        frame,
        tick,
        || {
            if let Some(m) = marks.get_mut(n_marks) {
                *m = compute_clock();
                n_marks += 1;
            }
            tick
        },
        |p| {
            if capture {
                captured = CapturedDistribution::from_prediction(p);
            }
        },
    );
    let c1 = compute_clock();
    let stages = (n_marks == 2).then(|| {
        (
            marks[0].saturating_sub(c0),
            marks[1].saturating_sub(marks[0]),
        )
    });
    StepTimed {
        step,
        distribution: captured,
        compute_ns: c1.saturating_sub(c0),
        stage_ns: stages,
    }
}

/// What [`perception_step`] returns.
#[derive(Clone, Debug, PartialEq)]
pub struct StepTimed {
    pub step: Option<PerceptionStep>,
    pub distribution: Option<CapturedDistribution>,
    /// Wall time of the whole step, ns.
    pub compute_ns: u64,
    /// (decode + pre-process, inference) wall time, ns, when both ran.
    pub stage_ns: Option<(u64, u64)>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(stamp_ns: u64, status: FrameStatus) -> ReplayFrame {
        ReplayFrame {
            stamp_ns,
            log_ns: stamp_ns + 5,
            status,
            tick_ns: None,
            age_ns: None,
            model_angle_rad: None,
            setpoint_rad: None,
            cmd_position_rad: None,
            node_engaged: None,
            ground_truth_rad: None,
            speed_m_s: None,
            recorded_engaged: None,
            compute_ns: None,
            stage_ns: None,
        }
    }

    /// Issue 17, defect 6: decode errors, unsupported encodings and the
    /// end of the replay are counted apart (not lumped as "other"), each
    /// with the stamp of its first frame.
    #[test]
    fn drops_are_counted_per_reason_with_the_first_stamp() {
        use FrameStatus::*;
        let frames = [
            frame(10, Used),
            frame(20, DecodeError),
            frame(30, NotNewest),
            frame(40, Unsupported),
            frame(50, DecodeError),
            frame(60, Used),
            frame(70, EndOfReplay),
        ];
        let d = drops_by_reason(&frames);
        let get = |s: FrameStatus| *d.iter().find(|c| c.status == s).unwrap();
        assert_eq!(d.len(), 6);
        assert_eq!(
            get(DecodeError),
            DropCount {
                status: DecodeError,
                count: 2,
                first_stamp_ns: Some(20)
            }
        );
        assert_eq!(get(Unsupported).count, 1);
        assert_eq!(get(Unsupported).first_stamp_ns, Some(40));
        assert_eq!(get(EndOfReplay).count, 1);
        assert_eq!(get(Stale).count, 0);
        assert_eq!(get(Stale).first_stamp_ns, None);
        assert_eq!(get(InferenceError).count, 0);
        assert_eq!(get(NotNewest).first_stamp_ns, Some(30));
    }
}
