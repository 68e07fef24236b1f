//! [`PacmodController`]: the node's sans-IO PACMod core. It combines the
//! command scheduler, the engagement state machine and intervention
//! detection. Adapters feed it received frames and the model's setpoints,
//! send what [`PacmodController::poll_transmit`] returns, sleep until
//! [`PacmodController::next_deadline_ns`] and drain
//! [`PacmodController::poll_event`]. No allocation, no clock, no panics.

use super::codec::{Codec, DecodeError, EncodeStats};
use super::engagement::*;
use super::intervention::{InterventionCause, InterventionDetector, InterventionRecord};
use super::messages::*;
use super::params::PacmodParams;
use super::scheduler::{slew, CommandScheduler, CommandSlot};
use crate::can::CanFrame;
#[cfg(feature = "fault-injection")]
use crate::fault_injection::UpstreamFault as F;
use serde::Serialize;

/// Counters for diagnostics (all monotonic).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct PacmodCounters {
    pub rx_frames: u64,
    pub rx_reports: u64,
    /// Frames with ids outside the PACMod set, or our own commands.
    pub rx_ignored: u64,
    /// PACMod ids with a bad DLC, format or enumeration value.
    pub rx_malformed: u64,
    pub tx_frames: u64,
    /// Signals clamped while encoding commands.
    pub tx_clamped: u64,
    /// Non-finite setpoints refused (the old setpoint ages instead).
    pub setpoints_rejected: u64,
    pub transitions: u64,
    pub engage_rejected: u64,
    pub interventions: u64,
    /// Indexed by [`InterventionCause::index`].
    pub interventions_by_cause: [u64; 6],
    pub events_dropped: u64,
    pub aux_torque_invalid: u64,
}

#[derive(Clone, Copy, Debug)]
struct Latest<T> {
    rx_ns: u64,
    msg: T,
}

/// An intervention record is completed over this window (more than one
/// 30 Hz report period) before it is published: the reports of one cycle
/// arrive in no fixed order, so a SYSTEM_OVERRIDE_ACTIVE edge (GLOBAL_RPT),
/// which names no subsystem, takes the cause of the first subsystem edge
/// (steering, pedal, torque) in the window, and the record keeps the
/// largest driver torque seen in it. Disengaging never waits.
const CAUSE_WINDOW_NS: u64 = 50_000_000;

/// Steps of the two-frame clear-override sequence, per command slot.
const STEP_CLEAR: u8 = 0;
const STEP_ENABLE: u8 = 1;
const STEP_DONE: u8 = 2;

#[derive(Clone, Debug)]
pub struct PacmodController {
    params: PacmodParams,
    /// Engage only with the wheel within this (see `with_engage_max_angle`).
    engage_max_angle_rad: f64,
    codec: Codec,
    period_ns: u64,
    report_timeout_ns: u64,
    setpoint_timeout_ns: u64,
    engage_timeout_ns: u64,
    release_ns: u64,
    sched: CommandScheduler,
    state: EngagementState,
    state_since_ns: u64,
    engaged_since_ns: u64,
    engage_step: [u8; 5],
    enable_sent_ns: Option<u64>,
    detector: InterventionDetector,
    global: Option<Latest<GlobalRpt>>,
    steering: Option<Latest<SteeringRpt>>,
    accel: Option<Latest<PedalRpt>>,
    brake: Option<Latest<PedalRpt>>,
    aux: Option<Latest<SteeringAuxRpt>>,
    speed: Option<Latest<VehicleSpeedRpt>>,
    setpoint_rad: f64,
    setpoint_ns: Option<u64>,
    accel_pedal: f64,
    brake_pedal: f64,
    longitudinal_ns: Option<u64>,
    position_m: Option<(f64, f64)>,
    commanded_rad: f64,
    last_steer_tx_ns: Option<u64>,
    /// Command slots sent with ENABLE=0 since the node last disarmed (bit
    /// per [`CommandSlot`]): the disengage is on the wire once it covers
    /// every slot in use.
    disabled_sent: u8,
    events: EventQueue,
    /// The intervention record being completed (`CAUSE_WINDOW_NS`).
    pending_intervention: Option<InterventionRecord>,
    counters: PacmodCounters,
    stats: EncodeStats,
    #[cfg(feature = "fault-injection")]
    fault: Option<crate::fault_injection::UpstreamFault>,
}

impl PacmodController {
    /// `params` should have passed [`PacmodParams::validate`]; the
    /// controller stays panic-free with any values.
    pub fn new(params: PacmodParams, now_ns: u64) -> Self {
        let ms = PacmodParams::ms;
        let period_ns = ms(params.command_period_ms).max(1);
        let mut sched =
            CommandScheduler::new(period_ns, params.frame_spacing_us.saturating_mul(1000))
                .with_clear_margin(params.clear_margin_us.saturating_mul(1000));
        sched.activate(CommandSlot::Steering, now_ns);
        Self {
            codec: Codec::new(params.dbc_version),
            period_ns,
            report_timeout_ns: ms(params.report_timeout_ms),
            setpoint_timeout_ns: ms(params.setpoint_timeout_ms),
            engage_timeout_ns: ms(params.engage_timeout_ms),
            release_ns: ms(params.override_release_ms),
            sched,
            state: EngagementState::Disengaged,
            state_since_ns: now_ns,
            engaged_since_ns: now_ns,
            engage_step: [STEP_DONE; 5],
            enable_sent_ns: None,
            detector: InterventionDetector::new(
                params.intervention_torque_threshold_raw,
                ms(params.intervention_torque_duration_ms),
                params.intervention_on_user_interaction,
            ),
            global: None,
            steering: None,
            accel: None,
            brake: None,
            aux: None,
            speed: None,
            setpoint_rad: 0.0,
            setpoint_ns: None,
            accel_pedal: 0.0,
            brake_pedal: 0.0,
            longitudinal_ns: None,
            position_m: None,
            commanded_rad: 0.0,
            last_steer_tx_ns: None,
            disabled_sent: 0,
            events: EventQueue::default(),
            pending_intervention: None,
            counters: PacmodCounters::default(),
            stats: EncodeStats::default(),
            #[cfg(feature = "fault-injection")]
            fault: None,
            engage_max_angle_rad: params.max_steering_wheel_angle_rad,
            params,
        }
    }

    /// Refuses to engage while the measured wheel angle is beyond
    /// `max_rad` (`EngageRejected::WheelOutOfRange`); the node core passes
    /// the safety gate's clamp. Engaging starts from where the wheel is
    /// and slews towards the setpoint, so a wheel the driver left beyond
    /// what the node may command would give enabled frames outside it,
    /// which the transmit check refuses. Default: the PACMod clamp.
    pub fn with_engage_max_angle(mut self, max_rad: f64) -> Self {
        self.engage_max_angle_rad = max_rad.abs().min(self.params.max_steering_wheel_angle_rad);
        self
    }

    /// Plants a bug (tests of the transmit check only).
    #[cfg(feature = "fault-injection")]
    pub fn inject_fault(&mut self, fault: crate::fault_injection::UpstreamFault) {
        self.fault = Some(fault);
    }

    #[cfg(feature = "fault-injection")]
    fn faulty(&self, f: crate::fault_injection::UpstreamFault) -> bool {
        self.fault == Some(f)
    }

    pub fn params(&self) -> &PacmodParams {
        &self.params
    }

    pub fn codec(&self) -> Codec {
        self.codec
    }

    pub fn state(&self) -> EngagementState {
        self.state
    }

    /// The position last put into a STEERING_CMD.
    pub fn commanded_position_rad(&self) -> f64 {
        self.commanded_rad
    }

    /// STEERING_RPT OUTPUT_VALUE of the latest report.
    pub fn measured_angle_rad(&self) -> Option<f64> {
        self.steering.map(|s| s.msg.output_value_rad)
    }

    /// Latest valid VEHICLE_SPEED_RPT.
    pub fn speed_m_s(&self) -> Option<f64> {
        self.speed.filter(|s| s.msg.valid).map(|s| s.msg.speed_m_s)
    }

    pub fn last_global(&self) -> Option<GlobalRpt> {
        self.global.map(|g| g.msg)
    }

    pub fn last_steering(&self) -> Option<SteeringRpt> {
        self.steering.map(|s| s.msg)
    }

    pub fn last_aux(&self) -> Option<SteeringAuxRpt> {
        self.aux.map(|a| a.msg)
    }

    pub fn counters(&self) -> PacmodCounters {
        let mut c = self.counters;
        c.tx_clamped = self.stats.clamped;
        c.events_dropped = self.events.dropped();
        c.aux_torque_invalid = self.detector.torque_invalid_samples();
        c
    }

    pub fn poll_event(&mut self) -> Option<PacmodEvent> {
        self.events.pop()
    }

    /// A received frame (any id; non-PACMod traffic is counted and ignored).
    /// Returns the report it decoded, so that a caller that needs one too
    /// (the speed core, VEHICLE_SPEED_RPT) does not decode it again.
    pub fn handle_frame(&mut self, frame: &CanFrame, now_ns: u64) -> Option<Message> {
        self.counters.rx_frames += 1;
        let msg = match self.codec.decode(frame) {
            Ok(m) => m,
            Err(DecodeError::UnknownId { .. }) => {
                self.counters.rx_ignored += 1;
                return None;
            }
            Err(_) => {
                self.counters.rx_malformed += 1;
                return None;
            }
        };
        // Edges count while engaged, and while an intervention record is
        // being completed (they may name its cause).
        let armed = self.state.is_armed() || self.pending_intervention.is_some();
        let rx_ns = now_ns;
        let cause = match msg {
            Message::GlobalRpt(r) => {
                self.global = Some(Latest { rx_ns, msg: r });
                self.detector.on_global(&r, armed)
            }
            Message::SteeringRpt(r) => {
                self.steering = Some(Latest { rx_ns, msg: r });
                self.detector.on_steering(&r, armed)
            }
            Message::AccelRpt(r) => {
                self.accel = Some(Latest { rx_ns, msg: r });
                self.detector.on_pedal(&r, false, armed)
            }
            Message::BrakeRpt(r) => {
                self.brake = Some(Latest { rx_ns, msg: r });
                self.detector.on_pedal(&r, true, armed)
            }
            Message::SteeringAuxRpt(r) => {
                self.aux = Some(Latest { rx_ns, msg: r });
                let cause = self.detector.on_aux(&r, now_ns, armed);
                if let Some(rec) = &mut self.pending_intervention {
                    let torque = self.detector.last_raw_torque();
                    if torque.abs() > rec.raw_torque.abs() {
                        rec.raw_torque = torque;
                    }
                }
                cause
            }
            Message::VehicleSpeedRpt(r) => {
                self.speed = Some(Latest { rx_ns, msg: r });
                None
            }
            Message::WheelSpeedRpt(_) | Message::ComponentRpt(_) => None,
            Message::SteeringCmd(_)
            | Message::AccelCmd(_)
            | Message::BrakeCmd(_)
            | Message::ShiftCmd(_)
            | Message::TurnCmd(_) => {
                self.counters.rx_ignored += 1;
                return None;
            }
        };
        self.counters.rx_reports += 1;
        if let Some(cause) = cause {
            self.intervene(cause, now_ns);
        }
        self.update(now_ns);
        Some(msg)
    }

    /// The model's steering-wheel angle setpoint (latched; goes stale after
    /// `setpoint_timeout_ms`). Non-finite values are refused and counted.
    pub fn set_steering_setpoint(&mut self, angle_rad: f64, now_ns: u64) {
        if angle_rad.is_finite() {
            self.setpoint_rad = angle_rad;
            self.setpoint_ns = Some(now_ns);
        } else {
            self.counters.setpoints_rejected += 1;
        }
    }

    /// Sends STEERING_CMD at the next allowed instant rather than at the next
    /// 30 Hz cycle, so a fresh setpoint reaches the bus without waiting up
    /// to a period (the frame-in to CAN-out latency budget is 10 ms).
    pub fn send_steering_now(&mut self, now_ns: u64) {
        self.sched.due_now(CommandSlot::Steering, now_ns);
    }

    /// A fresh steering setpoint is expected from `earliest_ns` to
    /// `latest_ns`: periodic frames due around then go out early so that it
    /// finds the bus free (`clear_margin_us`; see `scheduler`).
    pub fn expect_steering_setpoint(&mut self, earliest_ns: u64, latest_ns: u64, now_ns: u64) {
        self.sched
            .expect(CommandSlot::Steering, earliest_ns, latest_ns, now_ns);
    }

    /// Accelerator and brake pedal ratios (0..1) for the speed controller.
    /// The first call starts re-sending ACCEL_CMD and BRAKE_CMD; from then on
    /// a stale longitudinal setpoint disengages like a stale steering one.
    pub fn set_longitudinal(&mut self, accel_pedal: f64, brake_pedal: f64, now_ns: u64) {
        if !(accel_pedal.is_finite() && brake_pedal.is_finite()) {
            self.counters.setpoints_rejected += 1;
            return;
        }
        for slot in [CommandSlot::Accel, CommandSlot::Brake] {
            if !self.sched.in_use(slot) {
                self.sched.activate(slot, now_ns);
                self.engage_step[slot as usize] = if self.state.is_armed() {
                    STEP_CLEAR
                } else {
                    STEP_DONE
                };
            }
        }
        self.accel_pedal = accel_pedal;
        self.brake_pedal = brake_pedal;
        self.longitudinal_ns = Some(now_ns);
    }

    /// The vehicle's position (map frame), recorded with interventions.
    pub fn set_position_m(&mut self, x_m: f64, y_m: f64) {
        self.position_m = (x_m.is_finite() && y_m.is_finite()).then_some((x_m, y_m));
    }

    /// An explicit engage request (never automatic). Rejections are events.
    pub fn request_engage(&mut self, now_ns: u64) {
        self.update(now_ns);
        if let Err(cause) = self.engage_allowed(now_ns) {
            self.counters.engage_rejected += 1;
            tracing::warn!(?cause, "PACMod engage rejected");
            self.events.push(PacmodEvent::EngageRejected {
                t_ns: now_ns,
                cause,
            });
            return;
        }
        self.transition(
            EngagementState::Engaging,
            TransitionCause::EngageRequested,
            now_ns,
        );
    }

    pub fn request_disengage(&mut self, why: DisengageRequest, now_ns: u64) {
        if self.state.is_armed() {
            self.transition(
                EngagementState::Disengaged,
                TransitionCause::Requested(why),
                now_ns,
            );
        }
    }

    /// The node stops: disengage (if armed), complete an intervention record
    /// still open, and send ENABLE=0 on every command in use once more, at
    /// once, whatever the state ([`Self::disengage_on_wire`] then says when
    /// it is out).
    pub fn shutdown(&mut self, now_ns: u64) {
        self.request_disengage(DisengageRequest::Shutdown, now_ns);
        self.finish_intervention();
        self.sched.urgent(now_ns);
        self.disabled_sent = 0;
    }

    /// The next command frame due at `now_ns`, if any. Call again after
    /// sending; at most one frame per `frame_spacing_us`.
    pub fn poll_transmit(&mut self, now_ns: u64) -> Option<CanFrame> {
        self.update(now_ns);
        let slot = self.sched.poll(now_ns)?;
        #[allow(unused_mut)]
        let mut flags = self.flags_for(slot, now_ns);
        #[cfg(feature = "fault-injection")]
        {
            if self.faulty(F::IgnoreOverridesBit) && flags.enable {
                flags.ignore_overrides = true;
            }
        }
        if !flags.enable {
            self.disabled_sent |= 1 << slot as u8;
        }
        let msg = match slot {
            CommandSlot::Steering => Message::SteeringCmd(self.steering_cmd(flags, now_ns)),
            CommandSlot::Accel => Message::AccelCmd(PedalCmd {
                flags,
                pedal: if flags.enable { self.accel_pedal } else { 0.0 },
            }),
            CommandSlot::Brake => Message::BrakeCmd(PedalCmd {
                flags,
                pedal: if flags.enable {
                    self.brake_pedal()
                } else {
                    0.0
                },
            }),
            CommandSlot::Shift => Message::ShiftCmd(ShiftCmd {
                flags,
                gear: Gear::None,
            }),
            CommandSlot::Turn => Message::TurnCmd(TurnCmd {
                flags,
                signal: TurnSignal::None,
            }),
        };
        #[cfg(feature = "fault-injection")]
        let msg = match msg {
            Message::SteeringCmd(_) if self.faulty(F::ForeignId) => Message::ShiftCmd(ShiftCmd {
                flags,
                gear: Gear::None,
            }),
            m => m,
        };
        self.counters.tx_frames += 1;
        Some(self.codec.encode(&msg, &mut self.stats))
    }

    fn brake_pedal(&self) -> f64 {
        #[cfg(feature = "fault-injection")]
        if self.faulty(F::BothPedals) {
            return self.accel_pedal;
        }
        self.brake_pedal
    }

    /// Disarmed, and every command in use has gone out with ENABLE=0 since:
    /// the disengage is on the wire (what shutdown waits for).
    pub fn disengage_on_wire(&self) -> bool {
        let in_use = CommandSlot::ALL
            .iter()
            .filter(|&&s| self.sched.in_use(s))
            .fold(0u8, |m, &s| m | 1 << s as u8);
        !self.state.is_armed() && self.disabled_sent & in_use == in_use
    }

    /// When the controller next needs `poll_transmit` (a frame or a timeout).
    pub fn next_deadline_ns(&self) -> u64 {
        let mut t = self.sched.next_deadline_ns();
        let after = |since: u64, d: u64| since.saturating_add(d).saturating_add(1);
        if let Some(r) = &self.pending_intervention {
            t = t.min(r.t_ns.saturating_add(CAUSE_WINDOW_NS));
        }
        match self.state {
            EngagementState::Engaging | EngagementState::Engaged => {
                if let Some(g) = self.global {
                    t = t.min(after(g.rx_ns, self.report_timeout_ns));
                }
                if let Some(s) = self.steering {
                    t = t.min(after(s.rx_ns, self.report_timeout_ns));
                }
                if let Some(s) = self.setpoint_ns {
                    t = t.min(after(s, self.setpoint_timeout_ns));
                }
                if let Some(s) = self.longitudinal_ns {
                    t = t.min(after(s, self.setpoint_timeout_ns));
                }
                if self.state == EngagementState::Engaging {
                    t = t.min(after(self.state_since_ns, self.engage_timeout_ns));
                }
            }
            EngagementState::Overridden => {
                if let Some(q) = self.detector.quiet_since_ns() {
                    t = t.min(after(q.max(self.state_since_ns), self.release_ns));
                }
            }
            EngagementState::Disengaged | EngagementState::Faulted => {}
        }
        t
    }

    fn steering_cmd(&mut self, flags: CommandFlags, now_ns: u64) -> SteeringCmd {
        let max = self.params.max_steering_wheel_angle_rad;
        #[cfg(feature = "fault-injection")]
        let max = if self.faulty(F::NoPositionClamp) {
            30.0
        } else {
            max
        };
        if self.state == EngagementState::Engaged {
            let dt_ns = self
                .last_steer_tx_ns
                .map_or(self.period_ns, |t| now_ns.saturating_sub(t));
            let dt_s = dt_ns.min(2 * self.period_ns) as f64 * 1e-9;
            self.commanded_rad = slew(
                self.commanded_rad,
                self.setpoint_rad,
                self.params.rotation_rate_rad_s,
                dt_s,
                max,
            );
            #[cfg(feature = "fault-injection")]
            if self.faulty(F::NoSlew) {
                self.commanded_rad = self.setpoint_rad.clamp(-max, max);
            }
        } else {
            // Follow the wheel so that engaging never jumps it.
            let measured = self.measured_angle_rad().unwrap_or(self.commanded_rad);
            self.commanded_rad = if measured.is_finite() {
                measured.clamp(-max, max)
            } else {
                0.0
            };
        }
        self.last_steer_tx_ns = Some(now_ns);
        #[allow(unused_mut)]
        let mut rate = self.params.rotation_rate_rad_s;
        #[cfg(feature = "fault-injection")]
        if self.faulty(F::FastRotationRate) {
            rate *= 2.0;
        }
        SteeringCmd {
            flags,
            position_rad: self.commanded_rad,
            rotation_rate_rad_s: rate,
        }
    }

    fn flags_for(&mut self, slot: CommandSlot, now_ns: u64) -> CommandFlags {
        #[cfg(feature = "fault-injection")]
        if self.faulty(F::EnableWhileDisengaged) && self.state == EngagementState::Disengaged {
            return CommandFlags {
                enable: true,
                ..Default::default()
            };
        }
        if !self.state.is_armed() {
            return CommandFlags::default();
        }
        #[cfg(feature = "fault-injection")]
        if self.faulty(F::SkipHandshake) && self.engage_step[slot as usize] == STEP_CLEAR {
            self.engage_step[slot as usize] = STEP_ENABLE;
        }
        let step = &mut self.engage_step[slot as usize];
        match *step {
            STEP_CLEAR => {
                *step = STEP_ENABLE;
                CommandFlags {
                    clear_override: true,
                    ..Default::default()
                }
            }
            STEP_ENABLE => {
                *step = STEP_DONE;
                if slot == CommandSlot::Steering {
                    self.enable_sent_ns = Some(now_ns);
                }
                CommandFlags {
                    enable: true,
                    ..Default::default()
                }
            }
            _ => CommandFlags {
                enable: true,
                ..Default::default()
            },
        }
    }

    fn fresh<T>(&self, r: &Option<Latest<T>>, now_ns: u64) -> bool {
        r.as_ref()
            .is_some_and(|l| now_ns.saturating_sub(l.rx_ns) <= self.report_timeout_ns)
    }

    fn longitudinal_in_use(&self) -> bool {
        self.sched.in_use(CommandSlot::Accel)
    }

    /// The first missing / stale report the engagement depends on.
    fn stale_report(&self, now_ns: u64) -> Option<ReportSource> {
        if !self.fresh(&self.global, now_ns) {
            return Some(ReportSource::Global);
        }
        if !self.fresh(&self.steering, now_ns) {
            return Some(ReportSource::Steering);
        }
        if self.longitudinal_in_use() {
            if !self.fresh(&self.accel, now_ns) {
                return Some(ReportSource::Accel);
            }
            if !self.fresh(&self.brake, now_ns) {
                return Some(ReportSource::Brake);
            }
        }
        None
    }

    fn fault(&self) -> Option<ReportSource> {
        if self.global.is_some_and(|g| g.msg.any_fault()) {
            return Some(ReportSource::Global);
        }
        if self.steering.is_some_and(|s| s.msg.status.any_fault()) {
            return Some(ReportSource::Steering);
        }
        if self.longitudinal_in_use() {
            if self.accel.is_some_and(|a| a.msg.status.any_fault()) {
                return Some(ReportSource::Accel);
            }
            if self.brake.is_some_and(|b| b.msg.status.any_fault()) {
                return Some(ReportSource::Brake);
            }
        }
        None
    }

    fn override_active(&self) -> Option<ReportSource> {
        if self.global.is_some_and(|g| g.msg.system_override_active) {
            return Some(ReportSource::Global);
        }
        if self.steering.is_some_and(|s| s.msg.status.override_active) {
            return Some(ReportSource::Steering);
        }
        if self.longitudinal_in_use() {
            if self.accel.is_some_and(|a| a.msg.status.override_active) {
                return Some(ReportSource::Accel);
            }
            if self.brake.is_some_and(|b| b.msg.status.override_active) {
                return Some(ReportSource::Brake);
            }
        }
        None
    }

    fn setpoint_stale(&self, now_ns: u64) -> bool {
        let stale =
            |t: Option<u64>| t.is_none_or(|t| now_ns.saturating_sub(t) > self.setpoint_timeout_ns);
        stale(self.setpoint_ns) || (self.longitudinal_in_use() && stale(self.longitudinal_ns))
    }

    fn engage_allowed(&self, now_ns: u64) -> Result<(), EngageRejected> {
        if self.state != EngagementState::Disengaged {
            return Err(EngageRejected::NotDisengaged(self.state));
        }
        if let Some(r) = self.stale_report(now_ns) {
            return Err(EngageRejected::ReportsMissing(r));
        }
        if let Some(r) = self.fault() {
            return Err(EngageRejected::FaultActive(r));
        }
        if self.setpoint_stale(now_ns) {
            return Err(EngageRejected::NoFreshSetpoint);
        }
        if self.detector.driver_active() {
            return Err(EngageRejected::DriverActive);
        }
        // (a missing steering report is ReportsMissing above)
        if let Some(m) = self.measured_angle_rad() {
            if m.is_nan() || m.abs() > self.engage_max_angle_rad {
                return Err(EngageRejected::WheelOutOfRange);
            }
        }
        Ok(())
    }

    /// Whether the system reports (received after the enable frame) show
    /// every system in use enabled without override.
    fn reports_show_enabled(&self) -> bool {
        let Some(sent) = self.enable_sent_ns else {
            return false;
        };
        let after = |rx: u64| rx > sent;
        let global_ok = self
            .global
            .is_some_and(|g| after(g.rx_ns) && g.msg.system_enabled);
        let steer_ok = self
            .steering
            .is_some_and(|s| after(s.rx_ns) && s.msg.status.enabled);
        let pedals_ok = !self.longitudinal_in_use()
            || (self
                .accel
                .is_some_and(|a| after(a.rx_ns) && a.msg.status.enabled)
                && self
                    .brake
                    .is_some_and(|b| after(b.rx_ns) && b.msg.status.enabled));
        global_ok && steer_ok && pedals_ok && self.override_active().is_none()
    }

    fn disabled_report(&self) -> Option<ReportSource> {
        if self.global.is_some_and(|g| !g.msg.system_enabled) {
            return Some(ReportSource::Global);
        }
        if self.steering.is_some_and(|s| !s.msg.status.enabled) {
            return Some(ReportSource::Steering);
        }
        None
    }

    /// Re-evaluates every time- and report-driven transition.
    fn update(&mut self, now_ns: u64) {
        use EngagementState as S;
        if let Some(rec) = self
            .pending_intervention
            .take_if(|r| now_ns >= r.t_ns.saturating_add(CAUSE_WINDOW_NS))
        {
            self.emit_intervention(rec);
        }
        match self.state {
            S::Engaging | S::Engaged => {
                if let Some(r) = self.stale_report(now_ns) {
                    return self.transition(S::Faulted, TransitionCause::ReportTimeout(r), now_ns);
                }
                if let Some(r) = self.fault() {
                    return self.transition(S::Faulted, TransitionCause::Fault(r), now_ns);
                }
                #[cfg(feature = "fault-injection")]
                let ignore = self.faulty(F::IgnoreOverride);
                #[cfg(not(feature = "fault-injection"))]
                let ignore = false;
                if self.state == S::Engaged && !ignore {
                    if let Some(r) = self.override_active() {
                        return self.transition(
                            S::Overridden,
                            TransitionCause::OverrideActive(r),
                            now_ns,
                        );
                    }
                }
                if self.setpoint_stale(now_ns) {
                    return self.transition(S::Disengaged, TransitionCause::SetpointStale, now_ns);
                }
                if self.state == S::Engaged {
                    if let Some(r) = self.disabled_report().filter(|_| !ignore) {
                        self.transition(S::Disengaged, TransitionCause::PacmodDisabled(r), now_ns);
                    }
                } else if self.reports_show_enabled() {
                    self.transition(S::Engaged, TransitionCause::ReportsEnabled, now_ns);
                } else if now_ns.saturating_sub(self.state_since_ns) > self.engage_timeout_ns {
                    self.transition(S::Disengaged, TransitionCause::EngageTimeout, now_ns);
                }
            }
            S::Overridden => {
                if let Some(q) = self.detector.quiet_since_ns() {
                    if now_ns.saturating_sub(q.max(self.state_since_ns)) >= self.release_ns {
                        self.transition(S::Disengaged, TransitionCause::OverrideReleased, now_ns);
                    }
                }
            }
            S::Faulted => {
                if self.stale_report(now_ns).is_none() && self.fault().is_none() {
                    self.transition(S::Disengaged, TransitionCause::FaultCleared, now_ns);
                }
            }
            S::Disengaged => {}
        }
    }

    fn intervene(&mut self, cause: InterventionCause, now_ns: u64) {
        #[cfg(feature = "fault-injection")]
        if self.faulty(F::IgnoreOverride) {
            return;
        }
        if let Some(rec) = &mut self.pending_intervention {
            // Already disengaged: a later edge can only name the subsystem
            // behind a SYSTEM_OVERRIDE edge.
            if rec.cause == InterventionCause::SystemOverride {
                rec.cause = cause;
            }
            return;
        }
        if !self.state.is_armed() {
            return;
        }
        let rec = InterventionRecord {
            t_ns: now_ns,
            cause,
            raw_torque: self.detector.last_raw_torque(),
            commanded_angle_rad: self.commanded_rad,
            measured_angle_rad: self.measured_angle_rad().unwrap_or(f64::NAN),
            setpoint_angle_rad: self.setpoint_rad,
            speed_m_s: self.speed_m_s(),
            position_x_m: self.position_m.map(|p| p.0),
            position_y_m: self.position_m.map(|p| p.1),
            engaged_for_ns: if self.state == EngagementState::Engaged {
                now_ns.saturating_sub(self.engaged_since_ns)
            } else {
                0
            },
        };
        self.pending_intervention = Some(rec);
        self.transition(
            EngagementState::Overridden,
            TransitionCause::Intervention(cause),
            now_ns,
        );
    }

    /// Publishes an intervention record still being completed, as it is
    /// now (at shutdown: a record must not be lost for want of 50 ms).
    pub fn finish_intervention(&mut self) {
        if let Some(rec) = self.pending_intervention.take() {
            self.emit_intervention(rec);
        }
    }

    fn emit_intervention(&mut self, rec: InterventionRecord) {
        self.counters.interventions += 1;
        self.counters.interventions_by_cause[rec.cause.index()] += 1;
        tracing::warn!(
            cause = rec.cause.as_str(),
            raw_torque = rec.raw_torque,
            commanded_rad = rec.commanded_angle_rad,
            measured_rad = rec.measured_angle_rad,
            speed_m_s = rec.speed_m_s,
            "intervention"
        );
        self.events.push(PacmodEvent::Intervention(rec));
    }

    fn transition(&mut self, to: EngagementState, cause: TransitionCause, now_ns: u64) {
        let from = self.state;
        if from == to {
            return;
        }
        self.state = to;
        self.state_since_ns = now_ns;
        self.counters.transitions += 1;
        match to {
            EngagementState::Engaging => {
                for slot in CommandSlot::ALL {
                    self.engage_step[slot as usize] = STEP_CLEAR;
                }
                self.enable_sent_ns = None;
                self.sched.urgent(now_ns);
            }
            EngagementState::Engaged => self.engaged_since_ns = now_ns,
            _ => {}
        }
        if from.is_armed() && !to.is_armed() {
            // ENABLE=0 on every command, as soon as the spacing allows.
            self.sched.urgent(now_ns);
            self.disabled_sent = 0;
        }
        tracing::info!(?from, ?to, ?cause, "PACMod engagement");
        self.events.push(PacmodEvent::Transition {
            t_ns: now_ns,
            from,
            to,
            cause,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn report(c: &Codec, m: Message) -> CanFrame {
        c.encode(&m, &mut EncodeStats::default())
    }

    /// With the wheel beyond the engage limit (the gate's clamp, 4.5 rad)
    /// engage is refused; within it, it goes ahead.
    #[test]
    fn engage_is_refused_with_the_wheel_beyond_the_clamp() {
        let mut ctl = PacmodController::new(PacmodParams::default(), 0).with_engage_max_angle(4.5);
        let c = ctl.codec();
        let mut t = MS;
        for (wheel_rad, expect) in [
            (-4.506, Some(EngageRejected::WheelOutOfRange)),
            (7.5, Some(EngageRejected::WheelOutOfRange)),
            (4.5, None),
        ] {
            ctl.handle_frame(&report(&c, Message::GlobalRpt(GlobalRpt::default())), t);
            let rpt = SteeringRpt {
                output_value_rad: wheel_rad,
                ..Default::default()
            };
            ctl.handle_frame(&report(&c, Message::SteeringRpt(rpt)), t);
            ctl.set_steering_setpoint(0.0, t);
            ctl.request_engage(t);
            let got = match ctl.poll_event() {
                Some(PacmodEvent::EngageRejected { cause, .. }) => Some(cause),
                _ => None,
            };
            assert_eq!(got, expect, "wheel at {wheel_rad}");
            t += MS;
        }
        assert_eq!(ctl.state(), EngagementState::Engaging);
        // the default limit is the PACMod clamp
        let ctl = PacmodController::new(PacmodParams::default(), 0);
        assert_eq!(
            ctl.engage_max_angle_rad,
            PacmodParams::default().max_steering_wheel_angle_rad
        );
    }

    /// GLOBAL_RPT and STEERING_RPT with the systems `on`, and with
    /// `pedals` the ACCEL_RPT and BRAKE_RPT enabled or not.
    fn feed(ctl: &mut PacmodController, t: u64, on: bool, pedals: Option<(bool, bool)>) {
        let c = ctl.codec();
        let status = |enabled: bool| SystemStatus {
            enabled,
            ..Default::default()
        };
        let mut msgs = vec![
            Message::GlobalRpt(GlobalRpt {
                system_enabled: on,
                ..Default::default()
            }),
            Message::SteeringRpt(SteeringRpt {
                status: status(on),
                ..Default::default()
            }),
        ];
        if let Some((accel, brake)) = pedals {
            let pedal = |on| PedalRpt {
                status: status(on),
                ..Default::default()
            };
            msgs.push(Message::AccelRpt(pedal(accel)));
            msgs.push(Message::BrakeRpt(pedal(brake)));
        }
        for m in msgs {
            ctl.handle_frame(&report(&c, m), t);
        }
    }

    /// Engages (the PACMod reports enabled from 100 ms on) and runs to
    /// 200 ms; returns the time.
    fn engage(ctl: &mut PacmodController, pedals: Option<(bool, bool)>) -> u64 {
        feed(ctl, MS, false, pedals.map(|_| (false, false)));
        ctl.set_steering_setpoint(0.0, MS);
        if pedals.is_some() {
            ctl.set_longitudinal(0.0, 0.0, MS);
        }
        ctl.request_engage(MS);
        assert_eq!(ctl.state(), EngagementState::Engaging);
        let mut t = MS;
        while t < 200 * MS {
            t += MS;
            while ctl.poll_transmit(t).is_some() {}
            feed(ctl, t, t > 100 * MS, pedals);
        }
        t
    }

    /// With speed control, engaged only once every report (global,
    /// steering, accel and brake) received after the enable frame shows
    /// its system enabled.
    #[test]
    fn with_speed_control_every_pedal_must_report_enabled() {
        for (accel_on, brake_on) in [(false, true), (true, false), (true, true)] {
            let mut ctl = PacmodController::new(PacmodParams::default(), 0);
            engage(&mut ctl, Some((accel_on, brake_on)));
            let expect = if accel_on && brake_on {
                EngagementState::Engaged
            } else {
                EngagementState::Engaging
            };
            assert_eq!(ctl.state(), expect, "accel {accel_on}, brake {brake_on}");
        }
    }

    /// The disengage is on the wire once disarmed and every command in
    /// use went out with ENABLE=0 since; never while engaged.
    #[test]
    fn the_disengage_is_on_the_wire_after_the_disabled_frames() {
        for pedals in [None, Some((true, true))] {
            let mut ctl = PacmodController::new(PacmodParams::default(), 0);
            let mut t = engage(&mut ctl, pedals);
            assert_eq!(ctl.state(), EngagementState::Engaged);
            assert!(!ctl.disengage_on_wire());
            ctl.request_disengage(DisengageRequest::Operator, t);
            assert!(!ctl.disengage_on_wire(), "nothing sent yet");
            let mut sent = 0;
            while !ctl.disengage_on_wire() && t < 400 * MS {
                t += MS;
                while ctl.poll_transmit(t).is_some() {
                    sent += 1;
                }
            }
            assert!(ctl.disengage_on_wire(), "{pedals:?}");
            let commands = if pedals.is_some() { 3 } else { 1 };
            assert_eq!(sent, commands, "{pedals:?}: one disabled frame per command");
        }
    }

    /// Engaged, the PACMod reporting itself disabled disengages with that
    /// cause (the global report named first).
    #[test]
    fn a_pacmod_that_reports_disabled_disengages_the_node() {
        let mut ctl = PacmodController::new(PacmodParams::default(), 0);
        let t = engage(&mut ctl, None);
        assert_eq!(ctl.state(), EngagementState::Engaged);
        while ctl.poll_event().is_some() {}
        ctl.set_steering_setpoint(0.0, t);
        feed(&mut ctl, t + MS, false, None);
        assert_eq!(ctl.state(), EngagementState::Disengaged);
        assert!(std::iter::from_fn(|| ctl.poll_event()).any(|e| matches!(
            e,
            PacmodEvent::Transition {
                from: EngagementState::Engaged,
                to: EngagementState::Disengaged,
                cause: TransitionCause::PacmodDisabled(ReportSource::Global),
                ..
            }
        )));
    }

    /// Shutdown disengages with its own cause and puts the disabled frames
    /// on the wire at once.
    #[test]
    fn shutdown_disengages_and_sends_the_disabled_frames() {
        let mut ctl = PacmodController::new(PacmodParams::default(), 0);
        let mut t = engage(&mut ctl, None);
        while ctl.poll_event().is_some() {}
        ctl.shutdown(t);
        assert_eq!(ctl.state(), EngagementState::Disengaged);
        assert!(std::iter::from_fn(|| ctl.poll_event()).any(|e| matches!(
            e,
            PacmodEvent::Transition {
                cause: TransitionCause::Requested(DisengageRequest::Shutdown),
                ..
            }
        )));
        t += MS;
        let f = ctl.poll_transmit(t).expect("the disabled frame at once");
        let Ok(Message::SteeringCmd(cmd)) = ctl.codec().decode(&f) else {
            panic!("steering")
        };
        assert!(!cmd.flags.enable);
        assert!(ctl.disengage_on_wire());
    }

    /// A torque intervention's record keeps the largest torque (in
    /// magnitude, with its sign) of the 50 ms after detection.
    #[test]
    fn the_intervention_record_keeps_the_largest_torque() {
        let mut ctl = PacmodController::new(PacmodParams::default(), 0);
        let t = engage(&mut ctl, None);
        assert_eq!(ctl.state(), EngagementState::Engaged);
        // 3.0 for 100 ms (threshold 2.0, duration 100 ms), then -4.5 and 2.5
        // (4.5 after -4.5: the same magnitude, the first one is kept)
        let torques: Vec<f64> = [3.0; 11].into_iter().chain([-4.5, 4.5, 2.5]).collect();
        let rec = torque_intervention(&mut ctl, t, &torques);
        assert_eq!(rec.cause, InterventionCause::Torque);
        assert!((rec.raw_torque + 4.5).abs() < 1e-9, "{}", rec.raw_torque);
    }

    /// Driver torques while engaged, one aux report every 10 ms from `t`
    /// (an override once over the threshold for longer than its duration):
    /// the intervention record.
    fn torque_intervention(
        ctl: &mut PacmodController,
        mut t: u64,
        torques: &[f64],
    ) -> InterventionRecord {
        let c = ctl.codec();
        for &raw_torque in torques {
            let aux = SteeringAuxRpt {
                raw_torque,
                raw_torque_valid: true,
                ..Default::default()
            };
            feed(ctl, t, true, None);
            ctl.set_steering_setpoint(0.0, t);
            ctl.handle_frame(&report(&c, Message::SteeringAuxRpt(aux)), t);
            t += 10 * MS;
        }
        assert_eq!(ctl.state(), EngagementState::Overridden);
        ctl.finish_intervention();
        std::iter::from_fn(|| ctl.poll_event())
            .find_map(|e| match e {
                PacmodEvent::Intervention(r) => Some(r),
                _ => None,
            })
            .expect("an intervention record")
    }

    /// What the node crate reads (the last reports, the counters, the next
    /// deadline) and the position an intervention record carries.
    #[test]
    fn reports_counters_deadline_and_the_position_of_an_intervention() {
        let mut ctl = PacmodController::new(PacmodParams::default(), 0);
        assert_eq!(ctl.last_global(), None);
        // a report too short for its id is malformed, an unknown id ignored;
        // both counted, as every frame
        let mut short = report(&ctl.codec(), Message::SteeringRpt(SteeringRpt::default()));
        short.len = 2;
        for k in 1..=2 {
            ctl.handle_frame(&short, 0);
            ctl.handle_frame(&CanFrame::new(0x7FF, [0; 8]), 0);
            let c = ctl.counters();
            assert_eq!((c.rx_malformed, c.rx_ignored, c.rx_frames), (k, k, 2 * k));
        }
        // a rejected engage is counted
        ctl.request_engage(0);
        assert_eq!(ctl.counters().engage_rejected, 1);
        while ctl.poll_event().is_some() {}
        let t = engage(&mut ctl, None);
        let engaged_at = std::iter::from_fn(|| ctl.poll_event())
            .find_map(|e| match e {
                PacmodEvent::Transition {
                    t_ns,
                    to: EngagementState::Engaged,
                    ..
                } => Some(t_ns),
                _ => None,
            })
            .expect("the transition to Engaged");
        // every frame handed out is counted
        let before = ctl.counters().tx_frames;
        let mut sent = 0;
        for k in 1..=100 {
            feed(&mut ctl, t + k * MS, true, None);
            ctl.set_steering_setpoint(0.0, t + k * MS);
            while ctl.poll_transmit(t + k * MS).is_some() {
                sent += 1;
            }
        }
        assert!(sent >= 3, "{sent} frames in 100 ms");
        assert_eq!(ctl.counters().tx_frames - before, sent);
        let t = t + 100 * MS;
        assert_eq!(ctl.state(), EngagementState::Engaged);
        assert_eq!(
            ctl.counters().transitions,
            2,
            "disengaged -> engaging -> engaged"
        );
        assert!(ctl.last_global().is_some_and(|g| g.system_enabled));
        assert!(ctl.last_steering().is_some_and(|s| s.status.enabled));
        assert_eq!(ctl.last_aux(), None, "no aux report yet");
        let d = ctl.next_deadline_ns();
        assert!(
            d > t && d <= t + 34 * MS,
            "next deadline {d} at {t}: within the next command period"
        );
        ctl.set_position_m(12.5, -3.0);
        let rec = torque_intervention(&mut ctl, t, &[3.0; 12]);
        assert_eq!(rec.cause, InterventionCause::Torque);
        assert_eq!(
            (rec.position_x_m, rec.position_y_m),
            (Some(12.5), Some(-3.0))
        );
        assert_eq!(
            rec.engaged_for_ns,
            rec.t_ns - engaged_at,
            "engaged since {engaged_at}"
        );
        // the parameters it was made with
        let p = PacmodParams {
            rotation_rate_rad_s: 2.5,
            ..Default::default()
        };
        assert_eq!(PacmodController::new(p.clone(), 0).params(), &p);
        assert!(ctl.last_aux().is_some_and(|a| a.raw_torque == 3.0));
        let c = ctl.counters();
        assert_eq!(c.interventions, 1);
        assert_eq!(
            c.interventions_by_cause[InterventionCause::Torque.index()],
            1
        );
        assert_eq!(c.interventions_by_cause.iter().sum::<u64>(), 1);
        // a position with a non-finite coordinate is no position
        for (x, y) in [(f64::NAN, 1.0), (1.0, f64::INFINITY)] {
            let mut ctl = PacmodController::new(PacmodParams::default(), 0);
            let t = engage(&mut ctl, None);
            ctl.set_position_m(x, y);
            let rec = torque_intervention(&mut ctl, t, &[3.0; 12]);
            assert_eq!(
                (rec.position_x_m, rec.position_y_m),
                (None, None),
                "{x}, {y}"
            );
        }
    }

    /// The setpoint is stale once older than the timeout, whenever the
    /// controller is next polled (not only at the exact instant).
    #[test]
    fn a_setpoint_older_than_the_timeout_disengages_at_the_next_poll() {
        let mut ctl = PacmodController::new(PacmodParams::default(), 0);
        let t0 = engage(&mut ctl, None);
        ctl.set_steering_setpoint(0.0, t0);
        let timeout = PacmodParams::default().setpoint_timeout_ms * MS;
        let mut polls: Vec<u64> = (1..25).map(|k| t0 + k * 10 * MS).collect();
        polls.extend([t0 + timeout - MS, t0 + timeout, t0 + timeout + MS / 2]);
        for t in polls {
            feed(&mut ctl, t, true, None);
            while ctl.poll_transmit(t).is_some() {}
            let expect = if t > t0 + timeout {
                EngagementState::Disengaged
            } else {
                EngagementState::Engaged
            };
            assert_eq!(
                ctl.state(),
                expect,
                "{} ms after the setpoint",
                (t - t0) / MS
            );
        }
        let last = std::iter::from_fn(|| ctl.poll_event())
            .filter_map(|e| match e {
                PacmodEvent::Transition { cause, .. } => Some(cause),
                _ => None,
            })
            .last();
        assert_eq!(last, Some(TransitionCause::SetpointStale));
    }

    /// An engage that does not complete times out at the first poll after
    /// the timeout (not only at the exact instant), and a report received
    /// at the very instant the enable frame went out does not count.
    #[test]
    fn engage_times_out_at_the_next_poll_and_needs_reports_after_the_enable() {
        let mut ctl = PacmodController::new(PacmodParams::default(), 0);
        feed(&mut ctl, MS, false, None);
        ctl.set_steering_setpoint(0.0, MS);
        ctl.request_engage(5 * MS);
        assert_eq!(ctl.state(), EngagementState::Engaging);
        let timeout = PacmodParams::default().engage_timeout_ms * MS;
        let mut t = 5 * MS + MS / 2;
        while t < 5 * MS + timeout + 20 * MS {
            feed(&mut ctl, t, false, None);
            ctl.set_steering_setpoint(0.0, t);
            while ctl.poll_transmit(t).is_some() {}
            let expect = if t > 5 * MS + timeout {
                EngagementState::Disengaged
            } else {
                EngagementState::Engaging
            };
            assert_eq!(ctl.state(), expect, "{} us", t / 1000);
            t += 10 * MS;
        }
        // reports at the instant of the enable frame are not yet "after" it
        let mut ctl = PacmodController::new(PacmodParams::default(), 0);
        let c = ctl.codec();
        feed(&mut ctl, MS, false, None);
        ctl.set_steering_setpoint(0.0, MS);
        ctl.request_engage(MS);
        let mut t = MS;
        let mut enable_at = None;
        while enable_at.is_none() && t < 200 * MS {
            t += MS;
            ctl.set_steering_setpoint(0.0, t);
            while let Some(f) = ctl.poll_transmit(t) {
                if let Ok(Message::SteeringCmd(cmd)) = c.decode(&f) {
                    if cmd.flags.enable {
                        enable_at = Some(t);
                    }
                }
            }
            if enable_at.is_none() {
                feed(&mut ctl, t, false, None);
            }
        }
        let te = enable_at.expect("the enable frame");
        feed(&mut ctl, te, true, None);
        assert_eq!(ctl.state(), EngagementState::Engaging, "reports at {te}");
        feed(&mut ctl, te + 1, true, None);
        assert_eq!(ctl.state(), EngagementState::Engaged);
    }

    /// Engaged, a frame that goes out late slews over the whole gap (up to
    /// two periods): 50 ms at 3 rad/s is 0.15 rad.
    #[test]
    fn a_late_frame_slews_over_the_whole_gap() {
        let mut ctl = PacmodController::new(PacmodParams::default(), 0);
        let c = ctl.codec();
        let t = engage(&mut ctl, None);
        let (_, t_last) = run_engaged(&mut ctl, t, 40);
        assert!(ctl.commanded_position_rad().abs() < 1e-9);
        let t_s = t_last + 50 * MS;
        feed(&mut ctl, t_s, true, None);
        ctl.set_steering_setpoint(1.0, t_s);
        let f = ctl.poll_transmit(t_s).expect("the fresh setpoint at once");
        let Ok(Message::SteeringCmd(cmd)) = c.decode(&f) else {
            panic!("{f:?}")
        };
        assert!((cmd.position_rad - 0.15).abs() < 2e-3, "{cmd:?}");
    }

    /// `ms` more milliseconds engaged from `t` (reports, a 0 setpoint and
    /// polls every ms): the time then, and of the last frame sent.
    fn run_engaged(ctl: &mut PacmodController, mut t: u64, ms: u64) -> (u64, u64) {
        let mut last = None;
        for _ in 0..ms {
            t += MS;
            feed(ctl, t, true, None);
            ctl.set_steering_setpoint(0.0, t);
            while ctl.poll_transmit(t).is_some() {
                last = Some(t);
            }
        }
        (t, last.expect("a frame"))
    }

    /// A setpoint expected around the next periodic frame makes that frame
    /// go out early (so the setpoint finds the bus free).
    #[test]
    fn an_expected_setpoint_moves_the_periodic_frame_ahead() {
        let first_after = |expect: bool| {
            let mut ctl = PacmodController::new(PacmodParams::default(), 0);
            let t = engage(&mut ctl, None);
            let (mut t, last) = run_engaged(&mut ctl, t, 40);
            // the next periodic frame is due at last + 33 ms
            let due = last + 33 * MS;
            if expect {
                ctl.expect_steering_setpoint(due - 2 * MS, due + 2 * MS, t);
            }
            loop {
                t += MS / 4;
                feed(&mut ctl, t, true, None);
                if ctl.poll_transmit(t).is_some() {
                    return (t, due);
                }
            }
        };
        let (plain, due) = first_after(false);
        assert_eq!(plain, due, "periodic");
        let (early, _) = first_after(true);
        assert!(early < plain, "{early} vs {plain}");
    }

    /// Engaging completes only when both GLOBAL_RPT and STEERING_RPT
    /// (received after the enable frame) report enabled, and without an
    /// override bit still set.
    #[test]
    fn engaging_needs_every_report_enabled_and_no_override() {
        let c = PacmodController::new(PacmodParams::default(), 0).codec();
        for (global_on, steer_on, override_bit, engaged) in [
            (true, false, false, false),
            (false, true, false, false),
            (true, true, true, false),
            (true, true, false, true),
        ] {
            let mut ctl = PacmodController::new(PacmodParams::default(), 0);
            let mut t = 0;
            while t < 300 * MS {
                t += MS;
                if t == 2 * MS {
                    ctl.request_engage(t);
                    assert_eq!(ctl.state(), EngagementState::Engaging);
                }
                while ctl.poll_transmit(t).is_some() {}
                let on = t > 100 * MS;
                ctl.handle_frame(
                    &report(
                        &c,
                        Message::GlobalRpt(GlobalRpt {
                            system_enabled: on && global_on,
                            // latched from before (no edge for the detector)
                            system_override_active: override_bit,
                            ..Default::default()
                        }),
                    ),
                    t,
                );
                ctl.handle_frame(
                    &report(
                        &c,
                        Message::SteeringRpt(SteeringRpt {
                            status: SystemStatus {
                                enabled: on && steer_on,
                                ..Default::default()
                            },
                            ..Default::default()
                        }),
                    ),
                    t,
                );
                ctl.set_steering_setpoint(0.0, t);
            }
            let expect = if engaged {
                EngagementState::Engaged
            } else {
                EngagementState::Engaging
            };
            assert_eq!(
                ctl.state(),
                expect,
                "global {global_on}, steering {steer_on}, override {override_bit}"
            );
        }
    }

    /// Every report of the systems in use (`pedals`: accel and brake too),
    /// `edit` applied to them, fed at `t`.
    fn feed_edited(ctl: &mut PacmodController, t: u64, pedals: bool, edit: &dyn Fn(&mut Message)) {
        let c = ctl.codec();
        let on = SystemStatus {
            enabled: true,
            ..Default::default()
        };
        let mut msgs = vec![
            Message::GlobalRpt(GlobalRpt {
                system_enabled: true,
                ..Default::default()
            }),
            Message::SteeringRpt(SteeringRpt {
                status: on,
                ..Default::default()
            }),
        ];
        if pedals {
            let pedal = PedalRpt {
                status: on,
                ..Default::default()
            };
            msgs.push(Message::AccelRpt(pedal));
            msgs.push(Message::BrakeRpt(pedal));
        }
        for mut m in msgs {
            edit(&mut m);
            ctl.handle_frame(&report(&c, m), t);
        }
    }

    fn transitions(ctl: &mut PacmodController) -> Vec<(EngagementState, TransitionCause)> {
        std::iter::from_fn(|| ctl.poll_event())
            .filter_map(|e| match e {
                PacmodEvent::Transition { to, cause, .. } => Some((to, cause)),
                _ => None,
            })
            .collect()
    }

    /// Engaged with speed control, a fault of either pedal's report or the
    /// steering report saying disabled ends the engagement, named after
    /// that report (and only the pedals' faults count while they are in
    /// use).
    #[test]
    fn each_systems_fault_or_disabled_report_ends_the_engagement_with_its_source() {
        type Edit = fn(&mut Message);
        let brake_fault: Edit = |m| {
            if let Message::BrakeRpt(r) = m {
                r.status.pacmod_fault = true;
            }
        };
        let accel_fault: Edit = |m| {
            if let Message::AccelRpt(r) = m {
                r.status.vehicle_fault = true;
            }
        };
        let steering_disabled: Edit = |m| {
            if let Message::SteeringRpt(r) = m {
                r.status.enabled = false;
            }
        };
        let cases: [(Edit, EngagementState, TransitionCause); 3] = [
            (
                brake_fault,
                EngagementState::Faulted,
                TransitionCause::Fault(ReportSource::Brake),
            ),
            (
                accel_fault,
                EngagementState::Faulted,
                TransitionCause::Fault(ReportSource::Accel),
            ),
            (
                steering_disabled,
                EngagementState::Disengaged,
                TransitionCause::PacmodDisabled(ReportSource::Steering),
            ),
        ];
        for (edit, state, cause) in cases {
            let mut ctl = PacmodController::new(PacmodParams::default(), 0);
            let t = engage(&mut ctl, Some((true, true)));
            assert_eq!(ctl.state(), EngagementState::Engaged);
            while ctl.poll_event().is_some() {}
            ctl.set_steering_setpoint(0.0, t);
            ctl.set_longitudinal(0.0, 0.0, t);
            feed_edited(&mut ctl, t + MS, true, &edit);
            assert_eq!(ctl.state(), state, "{cause:?}");
            assert_eq!(transitions(&mut ctl), [(state, cause)]);
            // and engage is refused while it lasts (a fault: by its source)
            if state == EngagementState::Faulted {
                let Some(EngageRejected::NotDisengaged(_)) = ctl.engage_allowed(t + MS).err()
                else {
                    panic!("engage allowed while faulted")
                };
            }
        }
        // steering alone: a pedal's fault is not the engagement's
        let mut ctl = PacmodController::new(PacmodParams::default(), 0);
        let t = engage(&mut ctl, None);
        ctl.set_steering_setpoint(0.0, t);
        feed_edited(&mut ctl, t + MS, true, &brake_fault);
        assert_eq!(ctl.state(), EngagementState::Engaged);
    }

    /// An override bit the detector saw no edge of (high since before the
    /// engage): on steering it keeps the engage from completing (engage
    /// timeout); on a pedal it does not matter until the pedals are in use,
    /// and then ends the engagement as an active override of that pedal.
    #[test]
    fn an_override_without_an_edge_blocks_or_ends_the_engagement() {
        // the steering override high since before the engage request
        let steering_override = |m: &mut Message| {
            if let Message::SteeringRpt(r) = m {
                r.status.override_active = true;
            }
        };
        let mut ctl = PacmodController::new(PacmodParams::default(), 0);
        let mut t = MS;
        feed_edited(&mut ctl, t, false, &steering_override);
        ctl.set_steering_setpoint(0.0, t);
        ctl.request_engage(t);
        assert_eq!(ctl.state(), EngagementState::Engaging);
        let end = (PacmodParams::default().engage_timeout_ms + 100) * MS;
        while t < end {
            t += MS;
            while ctl.poll_transmit(t).is_some() {}
            ctl.set_steering_setpoint(0.0, t);
            feed_edited(&mut ctl, t, false, &steering_override);
        }
        let seen = transitions(&mut ctl);
        assert!(
            !seen.iter().any(|(s, _)| *s == EngagementState::Engaged),
            "{seen:?}"
        );
        assert_eq!(
            seen.last(),
            Some(&(EngagementState::Disengaged, TransitionCause::EngageTimeout))
        );
        assert_eq!(ctl.counters().interventions, 0, "no edge, no intervention");
        // a pedal's override high since before: engaged on steering alone,
        // then the speed control starts using the pedals
        for brake in [true, false] {
            let pedal_override = move |m: &mut Message| match m {
                Message::BrakeRpt(r) if brake => r.status.override_active = true,
                Message::AccelRpt(r) if !brake => r.status.override_active = true,
                _ => {}
            };
            let mut ctl = PacmodController::new(PacmodParams::default(), 0);
            let mut t = MS;
            feed_edited(&mut ctl, t, true, &pedal_override);
            ctl.set_steering_setpoint(0.0, t);
            ctl.request_engage(t);
            while t < 200 * MS {
                t += MS;
                while ctl.poll_transmit(t).is_some() {}
                ctl.set_steering_setpoint(0.0, t);
                feed_edited(&mut ctl, t, true, &pedal_override);
            }
            assert_eq!(ctl.state(), EngagementState::Engaged, "brake {brake}");
            while ctl.poll_event().is_some() {}
            ctl.set_steering_setpoint(0.0, t);
            ctl.set_longitudinal(0.0, 0.0, t);
            feed_edited(&mut ctl, t + MS, true, &pedal_override);
            let source = if brake {
                ReportSource::Brake
            } else {
                ReportSource::Accel
            };
            assert_eq!(
                transitions(&mut ctl),
                [(
                    EngagementState::Overridden,
                    TransitionCause::OverrideActive(source)
                )],
                "brake {brake}"
            );
        }
    }

    /// Reaching Engaged (from Engaging: both armed) sends nothing at once:
    /// the commands keep their period. Only leaving the armed states
    /// re-sends at once (the disengage).
    #[test]
    fn engaged_keeps_the_command_period_and_only_a_disengage_is_urgent() {
        let mut ctl = PacmodController::new(PacmodParams::default(), 0);
        feed(&mut ctl, MS, false, None);
        ctl.set_steering_setpoint(0.0, MS);
        ctl.request_engage(MS);
        let mut sends = Vec::new();
        let mut engaged_at = None;
        let mut t = MS;
        while t < 400 * MS {
            t += MS / 2;
            while ctl.poll_transmit(t).is_some() {
                sends.push(t);
            }
            feed(&mut ctl, t, t > 100 * MS, None);
            ctl.set_steering_setpoint(0.0, t);
            if engaged_at.is_none() && ctl.state() == EngagementState::Engaged {
                engaged_at = Some(t);
            }
        }
        let te = engaged_at.expect("engaged");
        // the clear-override frame at once, then every 33 ms, through the
        // transition to Engaged
        let periodic: Vec<u64> = sends.iter().copied().filter(|&s| s >= 33 * MS).collect();
        assert!(periodic.first() < Some(&te) && periodic.last() > Some(&te));
        assert!(
            periodic.windows(2).all(|w| w[1] - w[0] == 33 * MS),
            "engaged at {te}: {sends:?}"
        );
        // a disengage goes out at once, not at the next period
        let t_off = t + MS;
        ctl.request_disengage(DisengageRequest::Operator, t_off);
        let mut first = None;
        let mut t = t_off;
        while first.is_none() && t < t_off + 33 * MS {
            if ctl.poll_transmit(t).is_some() {
                first = Some(t);
            }
            t += MS / 2;
        }
        let first = first.expect("the disengage frame");
        assert!(first - t_off <= 10 * MS, "{} ms", (first - t_off) / MS);
    }

    #[test]
    fn engage_is_rejected_with_a_cause_and_frames_stay_disabled() {
        let mut ctl = PacmodController::new(PacmodParams::default(), 0);
        ctl.request_engage(0);
        assert_eq!(
            ctl.poll_event(),
            Some(PacmodEvent::EngageRejected {
                t_ns: 0,
                cause: EngageRejected::ReportsMissing(ReportSource::Global)
            })
        );
        let c = ctl.codec();
        ctl.handle_frame(&report(&c, Message::GlobalRpt(GlobalRpt::default())), MS);
        ctl.handle_frame(
            &report(
                &c,
                Message::SteeringRpt(SteeringRpt {
                    output_value_rad: -0.7,
                    ..Default::default()
                }),
            ),
            MS,
        );
        ctl.request_engage(2 * MS);
        assert!(matches!(
            ctl.poll_event(),
            Some(PacmodEvent::EngageRejected {
                cause: EngageRejected::NoFreshSetpoint,
                ..
            })
        ));
        let f = ctl.poll_transmit(3 * MS).unwrap();
        let Ok(Message::SteeringCmd(cmd)) = c.decode(&f) else {
            panic!("steering")
        };
        assert!(!cmd.flags.enable);
        assert!(
            (cmd.position_rad + 0.7).abs() < 1e-9,
            "disengaged: command = measured"
        );
        assert!((ctl.commanded_position_rad() - cmd.position_rad).abs() < 1e-9);
        assert_eq!(ctl.counters().rx_reports, 2);
        ctl.handle_frame(&f, 3 * MS);
        assert_eq!(ctl.counters().rx_ignored, 1, "a command is not a report");
        assert_eq!(ctl.counters().rx_reports, 2);
        assert_eq!(ctl.params(), &PacmodParams::default());
        ctl.set_steering_setpoint(f64::NAN, 4 * MS);
        assert_eq!(ctl.counters().setpoints_rejected, 1);
        ctl.set_longitudinal(0.1, f64::INFINITY, 4 * MS);
        assert_eq!(ctl.counters().setpoints_rejected, 2);
        ctl.set_steering_setpoint(0.1, 4 * MS);
        ctl.request_engage(5 * MS);
        assert_eq!(ctl.state(), EngagementState::Engaging);
        // Next frame (spacing allows it at 5 ms; urgent): CLEAR_OVERRIDE=1, ENABLE=0.
        let f = ctl.poll_transmit(5 * MS).unwrap();
        let Ok(Message::SteeringCmd(cmd)) = c.decode(&f) else {
            panic!("steering")
        };
        assert!(cmd.flags.clear_override && !cmd.flags.enable);
        // No enabled report within the engage timeout -> disengaged, with cause.
        let mut t = 5 * MS;
        while t < 1200 * MS {
            t += MS;
            let _ = ctl.poll_transmit(t);
            if t % (30 * MS) == 0 {
                ctl.handle_frame(&report(&c, Message::GlobalRpt(GlobalRpt::default())), t);
                ctl.handle_frame(&report(&c, Message::SteeringRpt(SteeringRpt::default())), t);
                ctl.set_steering_setpoint(0.1, t);
            }
        }
        let mut causes = Vec::new();
        while let Some(e) = ctl.poll_event() {
            if let PacmodEvent::Transition { cause, .. } = e {
                causes.push(cause);
            }
        }
        assert_eq!(
            causes,
            vec![
                TransitionCause::EngageRequested,
                TransitionCause::EngageTimeout
            ]
        );
    }
}
