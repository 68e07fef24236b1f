//! The control half of the node core: a sans-IO [`Endpoint`] on the CAN bus
//! that turns steering estimates into PACMod commands.
//!
//! estimate -> [`LateralControl`] (calibration, smoothing, gate) ->
//! [`PacmodController`] (30 Hz scheduler, engagement, interventions) -> CAN.
//!
//! It also owns the node's watchdogs (camera silence, inference stall,
//! perception failures), the per-frame latency histograms and the 1 Hz
//! diagnostics snapshot. The live node drives it with `can::driver::drive`;
//! replay and the HIL harness call the same methods with their own clocks.

use super::engage::{EngageGate, EngageParams, EngageRefused, EngageVia};
use super::forecast::SetpointForecast;
use super::params::NodeParams;
use super::rate::FrameRateGate;
use super::slot::FrameId;
use super::watchdog::{Watchdog, WatchdogTrip};
use crate::can::{BusEvent, CanBusError, CanFrame, Endpoint, SendError, TimedFrame};
use crate::control::{ControlParams, GateOutcome, LateralControl};
use crate::metrics::{LatencyHistogram, RecentLatency, WindowedWhiteness};
use crate::pacmod::{
    DisengageRequest, EngagementState, Message, MessageKind, PacmodController, PacmodEvent,
    PacmodParams, TxCheck, TxCheckParams, TxViolation,
};
use crate::speed::{SpeedCore, SpeedDisengageCause};
use crate::time::{MonoTime, RosTime};
use std::collections::VecDeque;

const DIAG_PERIOD_NS: u64 = 1_000_000_000;
/// The recent window of the latency figures in `/diagnostics`.
pub const RECENT_WINDOW_NS: u64 = 60 * DIAG_PERIOD_NS;
const OUTPUT_CAPACITY: usize = 256;

/// One steering estimate from the perception half, with its time points
/// (all on the node's clock).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    pub frame_seq: u64,
    pub frame_stamp_ns: RosTime,
    pub frame_recv_ns: MonoTime,
    pub preprocessed_ns: MonoTime,
    pub inferred_ns: MonoTime,
    pub model_angle_rad: f64,
    /// The camera frame's `header.frame_id`.
    pub frame_id: FrameId,
}

/// Why perception produced no estimate for a frame it should have steered on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PerceptionFailure {
    /// The payload could not be decoded (corrupt, wrong size or encoding).
    Decode,
    /// The model failed or produced a non-finite angle.
    Inference,
}

/// Counters the perception half reports with each step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct PerceptionCounters {
    pub frames_received: u64,
    pub dropped_not_newest: u64,
    pub dropped_stale: u64,
    pub decode_errors: u64,
    pub inference_errors: u64,
    pub estimates: u64,
}

/// Inputs from the application side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ControlInput {
    Estimate(Estimate),
    PerceptionFailed {
        frame_stamp_ns: RosTime,
        failure: PerceptionFailure,
    },
    PerceptionCounters(PerceptionCounters),
    /// A camera frame arrived (sent by the camera callback, for the watchdog).
    FrameSeen {
        recv_ns: MonoTime,
    },
    /// Vehicle pose in the map frame.
    Pose {
        x_m: f64,
        y_m: f64,
        yaw_rad: f64,
    },
    /// Operator engage (true) / disengage (false) request without a
    /// credential (`std_msgs/Bool` on the engage topic).
    Engage(bool),
    /// An `e2e_steer_msgs/EngageRequest`: engage / disengage, and whether
    /// its token matched the node's.
    EngageRequest {
        engage: bool,
        token_valid: bool,
    },
    Shutdown,
}

/// Why the node core itself disengaged.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NodeDisengageCause {
    CameraTimeout,
    InferenceStall,
    PerceptionFailure(PerceptionFailure),
    NonFiniteAngle,
    /// The speed core lost the route or the speed report.
    Speed(SpeedDisengageCause),
    /// The independent transmit check refused a frame (it was replaced by
    /// the disengage).
    TxCheck(TxViolation),
    /// The CAN bus or adapter lost or refused our frames: the PACMod may be
    /// holding a stale command, so the node disengages at once instead of
    /// waiting for the report timeout.
    CanBus(CanBusFault),
}

/// What on the CAN side makes the node disengage ([`NodeDisengageCause::CanBus`]).
/// Other error frames (error-warning, error-passive, lost arbitration,
/// protocol errors) are counted in `can_bus_errors` and logged: the bus
/// still carries frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CanBusFault {
    /// A bus-off error frame: the controller is off the bus, nothing we
    /// send reaches the PACMod until it restarts.
    BusOff,
    /// The interface went down or away (an adapter event, or a frame
    /// refused because of it).
    InterfaceDown,
    /// The OS refused a frame we sent (errno, e.g. 105 ENOBUFS: the
    /// kernel's transmit queue is full).
    TxFailed { id: u32, errno: i32 },
    /// The adapter's own transmit queue was full: frame `id` was dropped.
    TxQueueFull { id: u32 },
}

impl CanBusFault {
    /// The fault a bus event means, if any.
    pub fn of_event(event: &BusEvent) -> Option<Self> {
        match *event {
            BusEvent::Error {
                error: CanBusError::ErrorFrame(e),
                ..
            } if e.is_bus_off() => Some(Self::BusOff),
            BusEvent::Error {
                error: CanBusError::TxFailed { id, errno },
                ..
            } => Some(Self::TxFailed { id, errno }),
            BusEvent::InterfaceDown { .. } => Some(Self::InterfaceDown),
            BusEvent::Error { .. } | BusEvent::InterfaceUp { .. } | BusEvent::Frame(_) => None,
        }
    }

    /// The fault a refused send means.
    pub fn of_send_error(error: &SendError) -> Self {
        match *error {
            SendError::QueueFull { id, .. } => Self::TxQueueFull { id },
            SendError::InterfaceDown { .. } | SendError::Closed { .. } => Self::InterfaceDown,
        }
    }
}

/// What one accepted estimate became.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SteeringCommandOut {
    /// Stamp and `frame_id` of the camera frame the command was computed from.
    pub stamp_ns: RosTime,
    pub frame_id: FrameId,
    pub model_angle_rad: f64,
    /// The gated setpoint latched into the PACMod scheduler.
    pub setpoint_rad: f64,
    /// What STEERING_CMD carries now (slewed; the measured angle when disengaged).
    pub commanded_rad: f64,
    pub engaged: bool,
    pub limited: bool,
}

/// Latency percentiles of one stage, microseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct StageLatency {
    pub count: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
}

/// The 1 Hz health snapshot (published as `/diagnostics`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Diagnostics {
    pub t_ns: u64,
    pub state: EngagementState,
    pub camera_rate_hz: f64,
    pub perception: PerceptionCounters,
    pub interventions: u64,
    pub watchdog_trips: u64,
    pub can_send_errors: u64,
    pub can_bus_errors: u64,
    pub can_rx_frames: u64,
    pub can_tx_frames: u64,
    pub outputs_dropped: u64,
    pub setpoints_limited: u64,
    /// Frames the transmit check refused (and replaced by the disengage).
    pub tx_violations: u64,
    /// Engage requests the gate refused (no token, too frequent).
    pub engage_refused: u64,
    pub command_whiteness_deg_s: Option<f64>,
    /// Camera frame received -> pre-processed.
    pub preprocess: StageLatency,
    /// Pre-processed -> inferred.
    pub inference: StageLatency,
    /// Frame received -> STEERING_CMD with the new setpoint handed to the bus.
    pub end_to_end: StageLatency,
    /// The same three over the recent window only (`recent_window_s`): the
    /// totals above count from the start and hide drift.
    pub preprocess_recent: StageLatency,
    pub inference_recent: StageLatency,
    pub end_to_end_recent: StageLatency,
    pub recent_window_s: f64,
}

/// Outputs for publishing and logging (the diagnostics snapshot is boxed:
/// one small allocation per second, none per frame).
#[derive(Clone, Debug, PartialEq)]
pub enum NodeOutput {
    SteeringCommand(SteeringCommandOut),
    Pacmod(PacmodEvent),
    Disengaged {
        t_ns: u64,
        cause: NodeDisengageCause,
    },
    Diagnostics(Box<Diagnostics>),
    /// An engage request the gate refused (`node::engage`).
    EngageRefused {
        t_ns: u64,
        why: EngageRefused,
        via: EngageVia,
    },
}

/// Parameters the control half needs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ControlCoreParams {
    pub node: NodeParams,
    pub control: ControlParams,
    pub pacmod: PacmodParams,
    /// Who may engage (the parameters file: `io.engage_*`).
    pub engage: EngageParams,
}

/// Latency histograms, one per stage (since the start).
#[derive(Clone, Debug, Default)]
pub struct LatencyStages {
    pub preprocess: LatencyHistogram,
    pub inference: LatencyHistogram,
    pub end_to_end: LatencyHistogram,
}

/// The same stages over the recent window.
#[derive(Clone, Debug)]
struct RecentStages {
    preprocess: RecentLatency,
    inference: RecentLatency,
    end_to_end: RecentLatency,
}

impl RecentStages {
    fn new(now_ns: u64) -> Self {
        Self {
            preprocess: RecentLatency::new(RECENT_WINDOW_NS, now_ns),
            inference: RecentLatency::new(RECENT_WINDOW_NS, now_ns),
            end_to_end: RecentLatency::new(RECENT_WINDOW_NS, now_ns),
        }
    }
}

/// The control half of the node core.
pub struct ControlCore {
    pacmod: PacmodController,
    /// Longitudinal control at 80 % of the expert, when enabled.
    speed: Option<SpeedCore>,
    speed_period_ns: u64,
    next_speed_tick_ns: u64,
    lateral: LateralControl,
    watchdog: Watchdog,
    outputs: VecDeque<NodeOutput>,
    outputs_dropped: u64,
    latency: LatencyStages,
    recent: RecentStages,
    pending_latency_recv_ns: Option<MonoTime>,
    whiteness: WindowedWhiteness,
    perception: PerceptionCounters,
    frames_seen: u64,
    frames_seen_at_last_diag: u64,
    next_diag_ns: u64,
    last_diag_ns: u64,
    was_armed: bool,
    interventions: u64,
    watchdog_trips: u64,
    send_errors: u64,
    bus_errors: u64,
    rx_frames: u64,
    tx_frames: u64,
    setpoints_limited: u64,
    /// The inference loop's rate gate, replayed on `FrameSeen`: which frames
    /// will come back as estimates.
    frame_gate: FrameRateGate,
    /// When a taken frame's setpoint will come (frame received -> latched).
    forecast: SetpointForecast,
    /// `ControlInput::Shutdown` was handled.
    shutting_down: bool,
    /// Every frame that leaves the core passes it (`pacmod::tx_check`).
    tx_check: TxCheck,
    tx_violation_logged_ns: Option<u64>,
    engage_gate: EngageGate,
}

impl ControlCore {
    /// `speed`: the speed core (built from the `speed:` section and the
    /// expert trajectory), or `None` when the driver keeps the pedals.
    pub fn new(params: &ControlCoreParams, speed: Option<SpeedCore>, now_ns: u64) -> Self {
        let n = &params.node;
        let speed_period_ns = params.pacmod.command_period_ms.max(1) * 1_000_000;
        let longitudinal = speed.is_some();
        let tx_params = TxCheckParams::new(
            &params.pacmod,
            params.control.gate.max_angle_rad,
            longitudinal,
        );
        Self {
            // engage only where the transmit check lets enabled frames go
            pacmod: PacmodController::new(params.pacmod.clone(), now_ns)
                .with_engage_max_angle(tx_params.max_enabled_angle_rad),
            speed,
            speed_period_ns,
            next_speed_tick_ns: now_ns,
            lateral: LateralControl::new(&params.control),
            watchdog: Watchdog::new(n.camera_timeout_ns(), n.stall_timeout_ns())
                .with_setpoint_timeout(params.pacmod.setpoint_timeout_ms.saturating_mul(1_000_000)),
            outputs: VecDeque::with_capacity(OUTPUT_CAPACITY),
            outputs_dropped: 0,
            latency: LatencyStages::default(),
            recent: RecentStages::new(now_ns),
            pending_latency_recv_ns: None,
            // one minute of 30 Hz commands
            whiteness: WindowedWhiteness::new(60 * DIAG_PERIOD_NS, 60 * 31),
            perception: PerceptionCounters::default(),
            frames_seen: 0,
            frames_seen_at_last_diag: 0,
            next_diag_ns: now_ns + DIAG_PERIOD_NS,
            last_diag_ns: now_ns,
            was_armed: false,
            interventions: 0,
            watchdog_trips: 0,
            send_errors: 0,
            bus_errors: 0,
            rx_frames: 0,
            tx_frames: 0,
            setpoints_limited: 0,
            frame_gate: FrameRateGate::new(n.inference_period_ns()),
            forecast: SetpointForecast::default(),
            shutting_down: false,
            tx_check: TxCheck::new(tx_params),
            tx_violation_logged_ns: None,
            engage_gate: EngageGate::new(params.engage),
        }
    }

    /// A camera frame arrived: if the inference loop will take it, its
    /// setpoint is expected between the fastest and the slowest recent
    /// latency (`SetpointForecast`), and the PACMod scheduler clears the
    /// bus for it.
    fn on_frame_seen(&mut self, recv_ns: MonoTime, now_ns: u64) {
        if !self.frame_gate.offer(recv_ns) {
            return;
        }
        self.watchdog.frame_admitted(recv_ns.ns());
        if let Some((earliest, latest)) = self.forecast.window(recv_ns.ns()) {
            self.pacmod
                .expect_steering_setpoint(earliest, latest, now_ns);
        }
    }

    pub fn pacmod(&self) -> &PacmodController {
        &self.pacmod
    }
    pub fn state(&self) -> EngagementState {
        self.pacmod.state()
    }
    pub fn latency(&self) -> &LatencyStages {
        &self.latency
    }
    pub fn tx_check(&self) -> &TxCheck {
        &self.tx_check
    }
    pub fn engage_gate(&self) -> &EngageGate {
        &self.engage_gate
    }

    /// Plants a bug upstream of the transmit check (its tests only).
    #[cfg(feature = "fault-injection")]
    pub fn inject_upstream_fault(&mut self, fault: crate::fault_injection::UpstreamFault) {
        self.lateral.inject_fault(fault);
        self.pacmod.inject_fault(fault);
    }

    /// An engage request: the gate (token, rate), then the controller's own
    /// conditions (reports, faults, setpoint, the driver's hands).
    fn on_engage(&mut self, via: EngageVia, now_ns: u64) {
        if let Err(why) = self.engage_gate.engage(via, now_ns) {
            tracing::warn!(?why, ?via, "engage request refused");
            self.push_output(NodeOutput::EngageRefused {
                t_ns: now_ns,
                why,
                via,
            });
            return;
        }
        // the check's own latch; cleared again at once (sync_state) if the
        // controller refuses the request
        self.tx_check.engage_requested();
        self.pacmod.request_engage(now_ns);
    }

    fn push_output(&mut self, out: NodeOutput) {
        if self.outputs.len() >= OUTPUT_CAPACITY {
            self.outputs.pop_front();
            self.outputs_dropped += 1;
        }
        self.outputs.push_back(out);
    }

    fn disengage(&mut self, cause: NodeDisengageCause, now_ns: u64) {
        // A refused frame is reported whatever the state (ENABLE=1 while
        // disengaged is exactly what the check is for).
        if !self.pacmod.state().is_armed() && !matches!(cause, NodeDisengageCause::TxCheck(_)) {
            return;
        }
        let req = match cause {
            NodeDisengageCause::CameraTimeout => DisengageRequest::CameraTimeout,
            NodeDisengageCause::InferenceStall => DisengageRequest::InferenceStall,
            NodeDisengageCause::PerceptionFailure(_) | NodeDisengageCause::NonFiniteAngle => {
                DisengageRequest::InferenceError
            }
            NodeDisengageCause::Speed(_) => DisengageRequest::SpeedControl,
            NodeDisengageCause::TxCheck(_) => DisengageRequest::TxCheck,
            NodeDisengageCause::CanBus(_) => DisengageRequest::CanBus,
        };
        tracing::warn!(?cause, "node core disengages");
        self.pacmod.request_disengage(req, now_ns);
        self.push_output(NodeOutput::Disengaged {
            t_ns: now_ns,
            cause,
        });
    }

    /// Follows the engagement state: arm the watchdog and restart the gate
    /// from the measured angle when engaging; disarm when not armed.
    fn sync_state(&mut self, now_ns: u64) {
        let armed = self.pacmod.state().is_armed();
        if armed && !self.was_armed {
            self.watchdog.arm(now_ns);
            let measured = self.pacmod.measured_angle_rad().unwrap_or(0.0);
            self.lateral.reset(measured, now_ns);
        } else if !armed && self.was_armed {
            self.watchdog.disarm();
        }
        if !armed {
            self.tx_check.disarmed();
        }
        self.was_armed = armed;
        while let Some(ev) = self.pacmod.poll_event() {
            if matches!(ev, PacmodEvent::Intervention(_)) {
                self.interventions += 1;
            }
            self.push_output(NodeOutput::Pacmod(ev));
        }
    }

    fn check_watchdog(&mut self, now_ns: u64) {
        if let Some(trip) = self.watchdog.check(now_ns) {
            self.watchdog_trips += 1;
            let cause = match trip {
                WatchdogTrip::CameraSilent { .. } => NodeDisengageCause::CameraTimeout,
                WatchdogTrip::InferenceStalled { .. } => NodeDisengageCause::InferenceStall,
            };
            self.disengage(cause, now_ns);
            self.watchdog.disarm();
        }
    }

    fn on_estimate(&mut self, e: Estimate, now_ns: u64) {
        self.watchdog.estimate_seen(now_ns, e.frame_recv_ns.ns());
        self.forecast
            .observe(now_ns.saturating_sub(e.frame_recv_ns.ns()));
        rec(
            &mut self.latency.preprocess,
            &mut self.recent.preprocess,
            e.frame_recv_ns,
            e.preprocessed_ns,
        );
        rec(
            &mut self.latency.inference,
            &mut self.recent.inference,
            e.preprocessed_ns,
            e.inferred_ns,
        );
        match self.lateral.step(e.model_angle_rad, now_ns) {
            GateOutcome::Accepted {
                setpoint_rad,
                limited,
            } => {
                if limited {
                    self.setpoints_limited += 1;
                }
                self.pacmod.set_steering_setpoint(setpoint_rad, now_ns);
                self.pacmod.send_steering_now(now_ns);
                self.pending_latency_recv_ns = Some(e.frame_recv_ns);
                self.whiteness.push(now_ns, setpoint_rad);
                let engaged = self.pacmod.state() == EngagementState::Engaged;
                self.push_output(NodeOutput::SteeringCommand(SteeringCommandOut {
                    stamp_ns: e.frame_stamp_ns,
                    frame_id: e.frame_id,
                    model_angle_rad: e.model_angle_rad,
                    setpoint_rad,
                    commanded_rad: self.pacmod.commanded_position_rad(),
                    engaged,
                    limited,
                }));
            }
            GateOutcome::Rejected { .. } => {
                self.disengage(NodeDisengageCause::NonFiniteAngle, now_ns)
            }
        }
    }

    /// One longitudinal step per command period: pedals into ACCEL/BRAKE_CMD,
    /// a disengage cause into the engagement state machine.
    fn maybe_speed_tick(&mut self, now_ns: u64) {
        let Some(speed) = self.speed.as_mut() else {
            return;
        };
        if now_ns < self.next_speed_tick_ns {
            return;
        }
        self.next_speed_tick_ns = now_ns + self.speed_period_ns;
        let engaged = self.pacmod.state() == EngagementState::Engaged;
        let out = speed.tick(now_ns, engaged);
        self.pacmod
            .set_longitudinal(out.pedals.accel_ratio, out.pedals.brake_ratio, now_ns);
        if let Some(cause) = out.disengage {
            self.disengage(NodeDisengageCause::Speed(cause), now_ns);
        }
    }

    fn maybe_diagnostics(&mut self, now_ns: u64) {
        if now_ns < self.next_diag_ns {
            return;
        }
        let dt_s = now_ns.saturating_sub(self.last_diag_ns) as f64 * 1e-9;
        let frames = self.frames_seen - self.frames_seen_at_last_diag;
        let d = Diagnostics {
            t_ns: now_ns,
            state: self.pacmod.state(),
            camera_rate_hz: if dt_s > 0.0 {
                frames as f64 / dt_s
            } else {
                0.0
            },
            perception: self.perception,
            interventions: self.interventions,
            watchdog_trips: self.watchdog_trips,
            can_send_errors: self.send_errors,
            can_bus_errors: self.bus_errors,
            can_rx_frames: self.rx_frames,
            can_tx_frames: self.tx_frames,
            outputs_dropped: self.outputs_dropped,
            setpoints_limited: self.setpoints_limited,
            tx_violations: self.tx_check.violations(),
            engage_refused: self.engage_gate.refused(),
            command_whiteness_deg_s: self.whiteness.value(now_ns),
            preprocess: StageLatency::of(&self.latency.preprocess),
            inference: StageLatency::of(&self.latency.inference),
            end_to_end: StageLatency::of(&self.latency.end_to_end),
            preprocess_recent: StageLatency::of(self.recent.preprocess.window(now_ns)),
            inference_recent: StageLatency::of(self.recent.inference.window(now_ns)),
            end_to_end_recent: StageLatency::of(self.recent.end_to_end.window(now_ns)),
            recent_window_s: RECENT_WINDOW_NS as f64 / 1e9,
        };
        self.frames_seen_at_last_diag = self.frames_seen;
        self.last_diag_ns = now_ns;
        self.next_diag_ns = now_ns + DIAG_PERIOD_NS;
        self.push_output(NodeOutput::Diagnostics(Box::new(d)));
    }
}

fn rec(h: &mut LatencyHistogram, recent: &mut RecentLatency, from: MonoTime, to: MonoTime) {
    if to >= from {
        h.record_ns(to.since(from));
        recent.record_ns(to.ns(), to.since(from));
    }
}

impl StageLatency {
    /// The percentiles of `h`.
    pub fn of(h: &LatencyHistogram) -> Self {
        let us = |v: Option<u64>| v.map_or(0.0, |ns| ns as f64 / 1e3);
        Self {
            count: h.count(),
            p50_us: us(h.quantile_ns(0.5)),
            p99_us: us(h.quantile_ns(0.99)),
            max_us: us(h.max_ns()),
        }
    }
}

impl Endpoint for ControlCore {
    type Input = ControlInput;
    type Output = NodeOutput;

    fn handle_frame(&mut self, frame: &TimedFrame, now_ns: u64) {
        self.rx_frames += 1;
        // The node's own watchdogs first, so that a silent camera is reported
        // as such even when a report is what wakes the loop up.
        self.check_watchdog(now_ns);
        self.tx_check.on_rx(&frame.frame, now_ns);
        let report = self.pacmod.handle_frame(&frame.frame, now_ns);
        if let (Some(speed), Some(Message::VehicleSpeedRpt(r))) = (self.speed.as_mut(), report) {
            speed.on_speed_report(r.speed_m_s, r.valid, now_ns);
        }
        self.sync_state(now_ns);
    }

    fn handle_bus_event(&mut self, event: &BusEvent, now_ns: u64) {
        if !matches!(event, BusEvent::Frame(_)) {
            self.bus_errors += 1;
            tracing::warn!(?event, "CAN bus event");
        }
        if let Some(fault) = CanBusFault::of_event(event) {
            self.disengage(NodeDisengageCause::CanBus(fault), now_ns);
        }
        self.sync_state(now_ns);
    }

    fn handle_input(&mut self, input: ControlInput, now_ns: u64) {
        self.check_watchdog(now_ns);
        match input {
            ControlInput::Estimate(e) => self.on_estimate(e, now_ns),
            ControlInput::PerceptionFailed { failure, .. } => {
                self.disengage(NodeDisengageCause::PerceptionFailure(failure), now_ns)
            }
            ControlInput::PerceptionCounters(c) => self.perception = c,
            ControlInput::FrameSeen { recv_ns } => {
                self.frames_seen += 1;
                self.watchdog.frame_seen(recv_ns.ns());
                self.on_frame_seen(recv_ns, now_ns);
            }
            ControlInput::Pose { x_m, y_m, yaw_rad } => {
                self.pacmod.set_position_m(x_m, y_m);
                if let Some(speed) = self.speed.as_mut() {
                    speed.on_pose(x_m, y_m, yaw_rad, now_ns);
                }
            }
            ControlInput::Engage(true) => self.on_engage(EngageVia::Plain, now_ns),
            ControlInput::EngageRequest {
                engage: true,
                token_valid,
            } => self.on_engage(EngageVia::Token { valid: token_valid }, now_ns),
            // anyone may disengage, at any rate
            ControlInput::Engage(false) | ControlInput::EngageRequest { engage: false, .. } => self
                .pacmod
                .request_disengage(DisengageRequest::Operator, now_ns),
            ControlInput::Shutdown => {
                self.shutting_down = true;
                self.pacmod.shutdown(now_ns);
            }
        }
        self.sync_state(now_ns);
        self.check_watchdog(now_ns);
        self.sync_state(now_ns);
    }

    fn handle_timeout(&mut self, now_ns: u64) {
        self.maybe_speed_tick(now_ns);
        self.check_watchdog(now_ns);
        self.sync_state(now_ns);
        self.maybe_diagnostics(now_ns);
    }

    fn poll_transmit(&mut self, now_ns: u64) -> Option<CanFrame> {
        // The node's watchdogs before the controller's own timeouts (see
        // `watchdog`): a silent camera is reported as such.
        self.check_watchdog(now_ns);
        let f = self.pacmod.poll_transmit(now_ns)?;
        let armed = self.pacmod.state().is_armed();
        let f = match self.tx_check.check(&f, armed, now_ns) {
            Ok(()) => f,
            Err(violation) => {
                // never sent: the disengage goes out instead, and the node
                // disengages with the check's own cause (logged at most
                // once a second: a bug may refuse every frame)
                let n = self.tx_check.violations();
                if self
                    .tx_violation_logged_ns
                    .is_none_or(|t| now_ns.saturating_sub(t) >= DIAG_PERIOD_NS)
                {
                    self.tx_violation_logged_ns = Some(now_ns);
                    tracing::error!(?violation, refused = ?f, violations = n, "transmit check refused a frame");
                }
                let r = self.tx_check.replacement(&f);
                if let Err(v) = self.tx_check.check(&r, armed, now_ns) {
                    tracing::error!(?v, "transmit check refused its own replacement");
                }
                self.disengage(NodeDisengageCause::TxCheck(violation), now_ns);
                r
            }
        };
        self.tx_frames += 1;
        if f.id == self.pacmod.codec().id(MessageKind::SteeringCmd) {
            if let Some(recv) = self.pending_latency_recv_ns.take() {
                rec(
                    &mut self.latency.end_to_end,
                    &mut self.recent.end_to_end,
                    recv,
                    MonoTime::from_ns(now_ns),
                );
            }
        }
        self.sync_state(now_ns);
        Some(f)
    }

    fn handle_send_error(&mut self, error: SendError, now_ns: u64) {
        self.send_errors += 1;
        tracing::warn!(%error, "CAN send failed");
        let fault = CanBusFault::of_send_error(&error);
        self.disengage(NodeDisengageCause::CanBus(fault), now_ns);
        self.sync_state(now_ns);
    }

    fn poll_output(&mut self) -> Option<NodeOutput> {
        self.outputs.pop_front()
    }

    fn next_deadline(&self) -> Option<u64> {
        let mut t = self.pacmod.next_deadline_ns().min(self.next_diag_ns);
        if let Some(w) = self.watchdog.next_deadline_ns() {
            t = t.min(w);
        }
        if self.speed.is_some() {
            t = t.min(self.next_speed_tick_ns);
        }
        Some(t)
    }

    /// After `Shutdown`: once ENABLE=0 went out on every command in use and
    /// every output was taken.
    fn is_finished(&self) -> bool {
        self.shutting_down && self.pacmod.disengage_on_wire() && self.outputs.is_empty()
    }
}
