//! A simulated PACMod 3 (sans-IO) for tests, replay and the HIL harness. It
//! speaks the same frames as the car on any bus: feed it the node's
//! commands with [`PacmodSim::handle_frame`], send what
//! [`PacmodSim::poll_transmit`] returns (call until `None`), wake at
//! [`PacmodSim::next_deadline_ns`].
//!
//! Behaviour (facts file): a system enables on an ENABLE 0 -> 1 edge with no
//! fault and no override latched; a frame with CLEAR_OVERRIDE=1 clears the
//! latch but never enables (newer firmware: two separate frames); ENABLE=0
//! disables; no command for `command_timeout_ms` disables and raises
//! USR_CAN_TIMEOUT; driver torque at or above `override_torque_raw` for
//! `override_delay_ms` while enabled latches OVERRIDE_ACTIVE (system and
//! global) and disables; injected faults disable and block enabling.
//!
//! The steering actuator follows the position command with a rate limit
//! (the command's ROTATION_RATE, capped by the actuator) and a first-order
//! lag. When disabled the driver moves the wheel (rate proportional to
//! their torque). Speed comes from a [`LongitudinalPlant`].
//!
//! Report rates: the exact vendor rates are not published; all reports are
//! sent every `report_period_ms` (default 33 ms, ~30 Hz, the low end of the
//! 30-50 Hz vendor reports, i.e. the worst case for detection latency), and
//! COMPONENT_RPT every `component_period_ms` (default 100 ms).

use super::codec::{Codec, DbcVersion, EncodeStats};
use super::messages::*;
use crate::can::CanFrame;
use serde::{Deserialize, Serialize};

/// The hook for longitudinal dynamics (the speed issue may bring its own).
pub trait LongitudinalPlant {
    /// Advances by `dt_s`. A pedal is `Some(ratio)` while the PACMod drives
    /// it (its system enabled), `None` while the human does.
    fn step(&mut self, accel_pedal: Option<f64>, brake_pedal: Option<f64>, dt_s: f64);
    fn speed_m_s(&self) -> f64;
}

/// Pedal -> acceleration with a first-order lag, quadratic drag and rolling
/// resistance. While neither pedal is under PACMod control the human holds
/// `human_speed_m_s` (approached with a 1 s time constant).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimplePlant {
    pub speed_m_s: f64,
    pub human_speed_m_s: f64,
    pub max_accel_m_s2: f64,
    pub max_brake_m_s2: f64,
    pub lag_s: f64,
    /// a_drag = drag_per_m * v^2.
    pub drag_per_m: f64,
    pub rolling_m_s2: f64,
    #[serde(skip)]
    accel_state_m_s2: f64,
}

impl Default for SimplePlant {
    fn default() -> Self {
        Self {
            speed_m_s: 10.0,
            human_speed_m_s: 10.0,
            max_accel_m_s2: 3.0,
            max_brake_m_s2: 8.0,
            lag_s: 0.3,
            drag_per_m: 0.0004,
            rolling_m_s2: 0.1,
            accel_state_m_s2: 0.0,
        }
    }
}

impl LongitudinalPlant for SimplePlant {
    fn step(&mut self, accel: Option<f64>, brake: Option<f64>, dt_s: f64) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        if accel.is_none() && brake.is_none() {
            self.accel_state_m_s2 = 0.0;
            self.speed_m_s += (self.human_speed_m_s - self.speed_m_s) * (1.0 - (-dt_s).exp());
            return;
        }
        let a = accel.unwrap_or(0.0).clamp(0.0, 1.0) * self.max_accel_m_s2;
        let b = brake.unwrap_or(0.0).clamp(0.0, 1.0) * self.max_brake_m_s2;
        let alpha = 1.0 - (-dt_s / self.lag_s.max(1e-3)).exp();
        self.accel_state_m_s2 += (a - b - self.accel_state_m_s2) * alpha;
        let v = self.speed_m_s;
        let resist = self.drag_per_m * v * v + if v > 0.0 { self.rolling_m_s2 } else { 0.0 };
        self.speed_m_s = (v + (self.accel_state_m_s2 - resist) * dt_s).max(0.0);
    }

    fn speed_m_s(&self) -> f64 {
        self.speed_m_s
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimParams {
    pub dbc_version: DbcVersion,
    pub report_period_ms: u64,
    pub component_period_ms: u64,
    pub command_timeout_ms: u64,
    pub actuator_max_rate_rad_s: f64,
    pub actuator_lag_s: f64,
    pub max_wheel_angle_rad: f64,
    pub override_torque_raw: f64,
    pub override_delay_ms: u64,
    pub user_interaction_torque_raw: f64,
    /// Wheel rate per unit of driver torque while the system is disabled.
    pub driver_rate_rad_s_per_raw: f64,
    pub wheel_radius_m: f64,
}

impl Default for SimParams {
    fn default() -> Self {
        Self {
            dbc_version: DbcVersion::V3_4,
            report_period_ms: 33,
            component_period_ms: 100,
            command_timeout_ms: 100,
            actuator_max_rate_rad_s: 6.0,
            actuator_lag_s: 0.08,
            max_wheel_angle_rad: 11.0,
            override_torque_raw: 3.0,
            override_delay_ms: 20,
            user_interaction_torque_raw: 0.5,
            driver_rate_rad_s_per_raw: 0.5,
            wheel_radius_m: 0.37,
        }
    }
}

/// Faults the simulator can inject.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SimFault {
    /// STEERING_RPT PACMOD_FAULT.
    SteeringPacmodFault,
    /// STEERING_RPT VEHICLE_FAULT.
    SteeringVehicleFault,
    /// GLOBAL_RPT SYSTEM_FAULT_ACTIVE (disables every system).
    SystemFault,
    /// Stop sending STEERING_RPT.
    SilenceSteeringReport,
    /// Stop sending every report.
    SilenceAllReports,
}

impl SimFault {
    const fn bit(self) -> u8 {
        1 << (self as u8)
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct System {
    enabled: bool,
    override_latched: bool,
    last_enable_bit: bool,
    last_cmd_ns: Option<u64>,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct SimCounters {
    pub rx_commands: u64,
    pub rx_ignored: u64,
    pub rx_malformed: u64,
    pub enable_edges: u64,
    pub overrides_latched: u64,
    pub command_timeouts: u64,
    pub tx_reports: u64,
}

const REPORTS: [MessageKind; 8] = MessageKind::REPORTS;
const SUBSTEP_NS: u64 = 1_000_000;
const MAX_SUBSTEPS: u64 = 2_000;

#[derive(Clone, Debug)]
pub struct PacmodSim<P: LongitudinalPlant = SimplePlant> {
    params: SimParams,
    codec: Codec,
    t_ns: u64,
    steer: System,
    accel: System,
    brake: System,
    steer_cmd_rad: f64,
    steer_cmd_rate_rad_s: f64,
    accel_cmd: f64,
    brake_cmd: f64,
    wheel_rad: f64,
    wheel_ref_rad: f64,
    wheel_rate_rad_s: f64,
    driver_torque_raw: f64,
    driver_torque_until_ns: u64,
    torque_over_since_ns: Option<u64>,
    faults: u8,
    next_report_ns: [u64; 8],
    component_counter: u8,
    plant: P,
    stats: EncodeStats,
    counters: SimCounters,
}

impl PacmodSim<SimplePlant> {
    pub fn new(params: SimParams, now_ns: u64) -> Self {
        Self::with_plant(params, SimplePlant::default(), now_ns)
    }
}

impl<P: LongitudinalPlant> PacmodSim<P> {
    pub fn with_plant(params: SimParams, plant: P, now_ns: u64) -> Self {
        Self {
            codec: Codec::new(params.dbc_version),
            params,
            t_ns: now_ns,
            steer: System::default(),
            accel: System::default(),
            brake: System::default(),
            steer_cmd_rad: 0.0,
            steer_cmd_rate_rad_s: 0.0,
            accel_cmd: 0.0,
            brake_cmd: 0.0,
            wheel_rad: 0.0,
            wheel_ref_rad: 0.0,
            wheel_rate_rad_s: 0.0,
            driver_torque_raw: 0.0,
            driver_torque_until_ns: 0,
            torque_over_since_ns: None,
            faults: 0,
            next_report_ns: [now_ns; 8],
            component_counter: 0,
            plant,
            stats: EncodeStats::default(),
            counters: SimCounters::default(),
        }
    }

    pub fn params(&self) -> &SimParams {
        &self.params
    }

    pub fn counters(&self) -> SimCounters {
        self.counters
    }

    pub fn plant(&self) -> &P {
        &self.plant
    }

    pub fn plant_mut(&mut self) -> &mut P {
        &mut self.plant
    }

    pub fn wheel_angle_rad(&self) -> f64 {
        self.wheel_rad
    }

    /// Integrates the physics (actuator, wheel, plant) up to `now_ns`
    /// without sending anything: for a world that reads the wheel and the
    /// speed between the simulator's own events.
    pub fn advance_to(&mut self, now_ns: u64) {
        self.advance(now_ns);
    }

    /// Whether `fault` is injected.
    pub fn has_fault(&self, fault: SimFault) -> bool {
        self.has(fault)
    }

    /// Puts the wheel somewhere (as if the driver had turned it).
    pub fn set_wheel_angle_rad(&mut self, angle_rad: f64) {
        if angle_rad.is_finite() {
            let m = self.params.max_wheel_angle_rad;
            self.wheel_rad = angle_rad.clamp(-m, m);
            self.wheel_ref_rad = self.wheel_rad;
        }
    }

    pub fn steering_enabled(&self) -> bool {
        self.steer.enabled
    }

    pub fn steering_override_latched(&self) -> bool {
        self.steer.override_latched
    }

    pub fn driver_torque_raw(&self) -> f64 {
        self.driver_torque_raw
    }

    /// The driver applies `raw` torque (STEERING_AUX_RPT units) for
    /// `duration_ns` from `now_ns`.
    pub fn apply_driver_torque(&mut self, raw: f64, duration_ns: u64, now_ns: u64) {
        self.advance(now_ns);
        self.driver_torque_raw = if raw.is_finite() { raw } else { 0.0 };
        self.driver_torque_until_ns = now_ns.saturating_add(duration_ns);
    }

    pub fn inject_fault(&mut self, fault: SimFault, now_ns: u64) {
        self.advance(now_ns);
        self.faults |= fault.bit();
        if self.steering_faulted() {
            self.steer.enabled = false;
        }
        if self.has(SimFault::SystemFault) {
            self.accel.enabled = false;
            self.brake.enabled = false;
        }
    }

    pub fn clear_fault(&mut self, fault: SimFault, now_ns: u64) {
        self.advance(now_ns);
        self.faults &= !fault.bit();
    }

    fn has(&self, f: SimFault) -> bool {
        self.faults & f.bit() != 0
    }

    fn steering_faulted(&self) -> bool {
        self.has(SimFault::SteeringPacmodFault)
            || self.has(SimFault::SteeringVehicleFault)
            || self.has(SimFault::SystemFault)
    }

    /// A frame from the bus (the node's commands; anything else is ignored).
    pub fn handle_frame(&mut self, frame: &CanFrame, now_ns: u64) {
        self.advance(now_ns);
        let msg = match self.codec.decode(frame) {
            Ok(m) => m,
            Err(super::codec::DecodeError::UnknownId { .. }) => {
                self.counters.rx_ignored += 1;
                return;
            }
            Err(_) => {
                self.counters.rx_malformed += 1;
                return;
            }
        };
        let system_fault = self.has(SimFault::SystemFault);
        let steer_fault = self.steering_faulted();
        let (sys, fault, flags) = match msg {
            Message::SteeringCmd(c) => {
                let m = self.params.max_wheel_angle_rad;
                self.steer_cmd_rad = c.position_rad.clamp(-m, m);
                self.steer_cmd_rate_rad_s = c.rotation_rate_rad_s;
                (&mut self.steer, steer_fault, c.flags)
            }
            Message::AccelCmd(c) => {
                self.accel_cmd = c.pedal;
                (&mut self.accel, system_fault, c.flags)
            }
            Message::BrakeCmd(c) => {
                self.brake_cmd = c.pedal;
                (&mut self.brake, system_fault, c.flags)
            }
            _ => {
                self.counters.rx_ignored += 1;
                return;
            }
        };
        self.counters.rx_commands += 1;
        sys.last_cmd_ns = Some(now_ns);
        if flags.clear_override {
            sys.override_latched = false;
        }
        if !flags.enable {
            sys.enabled = false;
        } else if !sys.last_enable_bit
            && !flags.clear_override
            && !sys.override_latched
            && !fault
            && !sys.enabled
        {
            sys.enabled = true;
            self.counters.enable_edges += 1;
        }
        sys.last_enable_bit = flags.enable;
    }

    fn report_period_ns(&self, kind: MessageKind) -> u64 {
        let ms = if kind == MessageKind::ComponentRpt {
            self.params.component_period_ms
        } else {
            self.params.report_period_ms
        };
        ms.max(1).saturating_mul(1_000_000)
    }

    fn muted(&self, kind: MessageKind) -> bool {
        self.has(SimFault::SilenceAllReports)
            || (kind == MessageKind::SteeringRpt && self.has(SimFault::SilenceSteeringReport))
    }

    /// The next report due at `now_ns`; call until `None`.
    pub fn poll_transmit(&mut self, now_ns: u64) -> Option<CanFrame> {
        self.advance(now_ns);
        for (i, kind) in REPORTS.iter().copied().enumerate() {
            if self.next_report_ns[i] > now_ns {
                continue;
            }
            let period = self.report_period_ns(kind);
            let mut next = self.next_report_ns[i].saturating_add(period);
            if next <= now_ns {
                next = now_ns.saturating_add(period);
            }
            self.next_report_ns[i] = next;
            if self.muted(kind) {
                continue;
            }
            let msg = self.report(kind);
            self.counters.tx_reports += 1;
            return Some(self.codec.encode(&msg, &mut self.stats));
        }
        None
    }

    pub fn next_deadline_ns(&self) -> u64 {
        self.next_report_ns
            .iter()
            .copied()
            .min()
            .unwrap_or(u64::MAX)
    }

    fn usr_can_timeout(&self) -> bool {
        let timeout = self.params.command_timeout_ms.saturating_mul(1_000_000);
        [self.steer, self.accel, self.brake].iter().any(|s| {
            s.last_cmd_ns
                .is_some_and(|t| self.t_ns.saturating_sub(t) > timeout)
        })
    }

    fn report(&mut self, kind: MessageKind) -> Message {
        let status = |s: &System| SystemStatus {
            enabled: s.enabled,
            override_active: s.override_latched,
            ..Default::default()
        };
        match kind {
            MessageKind::GlobalRpt => Message::GlobalRpt(GlobalRpt {
                system_enabled: self.steer.enabled || self.accel.enabled || self.brake.enabled,
                system_override_active: self.steer.override_latched
                    || self.accel.override_latched
                    || self.brake.override_latched,
                usr_can_timeout: self.usr_can_timeout(),
                // Any subsystem fault shows as a system fault too.
                system_fault_active: self.steering_faulted(),
                ..Default::default()
            }),
            MessageKind::SteeringRpt => {
                let mut st = status(&self.steer);
                st.pacmod_fault = self.has(SimFault::SteeringPacmodFault);
                st.vehicle_fault = self.has(SimFault::SteeringVehicleFault);
                Message::SteeringRpt(SteeringRpt {
                    status: st,
                    manual_input_rad: self.wheel_rad,
                    commanded_value_rad: self.steer_cmd_rad,
                    output_value_rad: self.wheel_rad,
                })
            }
            MessageKind::AccelRpt => Message::AccelRpt(PedalRpt {
                status: status(&self.accel),
                manual_input: 0.0,
                commanded_value: self.accel_cmd,
                output_value: if self.accel.enabled {
                    self.accel_cmd
                } else {
                    0.0
                },
            }),
            MessageKind::BrakeRpt => Message::BrakeRpt(PedalRpt {
                status: status(&self.brake),
                manual_input: 0.0,
                commanded_value: self.brake_cmd,
                output_value: if self.brake.enabled {
                    self.brake_cmd
                } else {
                    0.0
                },
            }),
            MessageKind::SteeringAuxRpt => Message::SteeringAuxRpt(SteeringAuxRpt {
                raw_position: self.wheel_rad,
                raw_torque: self.driver_torque_raw,
                rotation_rate_rad_s: self.wheel_rate_rad_s.abs(),
                user_interaction: self.driver_torque_raw.abs()
                    >= self.params.user_interaction_torque_raw,
                raw_position_valid: true,
                raw_torque_valid: true,
                rotation_rate_valid: true,
                user_interaction_valid: true,
            }),
            MessageKind::VehicleSpeedRpt => Message::VehicleSpeedRpt(VehicleSpeedRpt {
                speed_m_s: self.plant.speed_m_s(),
                valid: true,
            }),
            MessageKind::WheelSpeedRpt => {
                let w = self.plant.speed_m_s() / self.params.wheel_radius_m.max(0.01);
                Message::WheelSpeedRpt(WheelSpeedRpt {
                    front_left_rad_s: w,
                    front_right_rad_s: w,
                    rear_left_rad_s: w,
                    rear_right_rad_s: w,
                })
            }
            MessageKind::ComponentRpt => {
                self.component_counter = (self.component_counter + 1) & 0x0F;
                Message::ComponentRpt(ComponentRpt {
                    component_type: 0,
                    component_func: 0,
                    counter: self.component_counter,
                    complement: !self.component_counter & 0x0F,
                    config_fault: false,
                })
            }
            // Not reports: never scheduled.
            MessageKind::SteeringCmd
            | MessageKind::AccelCmd
            | MessageKind::BrakeCmd
            | MessageKind::ShiftCmd
            | MessageKind::TurnCmd => Message::GlobalRpt(GlobalRpt::default()),
        }
    }

    /// Integrates the physics up to `now_ns` (substeps of <= 1 ms, bounded).
    fn advance(&mut self, now_ns: u64) {
        let dt_ns = now_ns.saturating_sub(self.t_ns);
        if dt_ns == 0 {
            return;
        }
        let n = dt_ns.div_ceil(SUBSTEP_NS).clamp(1, MAX_SUBSTEPS);
        let h_ns = dt_ns / n;
        for i in 1..=n {
            let t = if i == n {
                now_ns
            } else {
                self.t_ns.saturating_add(h_ns)
            };
            let h_s = t.saturating_sub(self.t_ns) as f64 * 1e-9;
            self.t_ns = t;
            self.step(h_s);
        }
    }

    fn step(&mut self, h_s: f64) {
        let now = self.t_ns;
        let timeout = self.params.command_timeout_ms.saturating_mul(1_000_000);
        for s in [&mut self.steer, &mut self.accel, &mut self.brake] {
            if s.enabled
                && s.last_cmd_ns
                    .is_some_and(|t| now.saturating_sub(t) > timeout)
            {
                s.enabled = false;
                self.counters.command_timeouts += 1;
            }
        }
        if now >= self.driver_torque_until_ns {
            self.driver_torque_raw = 0.0;
        }
        let over = self.driver_torque_raw.abs() >= self.params.override_torque_raw;
        if over {
            let since = *self.torque_over_since_ns.get_or_insert(now);
            let delay = self.params.override_delay_ms.saturating_mul(1_000_000);
            if self.steer.enabled && now.saturating_sub(since) >= delay {
                self.steer.enabled = false;
                self.steer.override_latched = true;
                self.counters.overrides_latched += 1;
            }
        } else {
            self.torque_over_since_ns = None;
        }
        let m = self.params.max_wheel_angle_rad;
        let prev = self.wheel_rad;
        if self.steer.enabled {
            let rate = self
                .steer_cmd_rate_rad_s
                .clamp(0.0, self.params.actuator_max_rate_rad_s);
            let step = rate * h_s;
            self.wheel_ref_rad += (self.steer_cmd_rad - self.wheel_ref_rad).clamp(-step, step);
            let alpha = 1.0 - (-h_s / self.params.actuator_lag_s.max(1e-4)).exp();
            self.wheel_rad += (self.wheel_ref_rad - self.wheel_rad) * alpha;
        } else {
            self.wheel_rad += self.params.driver_rate_rad_s_per_raw * self.driver_torque_raw * h_s;
            self.wheel_ref_rad = self.wheel_rad;
        }
        if !self.wheel_rad.is_finite() {
            self.wheel_rad = 0.0;
        }
        self.wheel_rad = self.wheel_rad.clamp(-m, m);
        self.wheel_ref_rad = self.wheel_ref_rad.clamp(-m, m);
        self.wheel_rate_rad_s = if h_s > 0.0 {
            (self.wheel_rad - prev) / h_s
        } else {
            0.0
        };
        let accel = self.accel.enabled.then_some(self.accel_cmd);
        let brake = self.brake.enabled.then_some(self.brake_cmd);
        self.plant.step(accel, brake, h_s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn steer(sim: &mut PacmodSim, enable: bool, clear: bool, pos: f64, now: u64) {
        let mut st = EncodeStats::default();
        let f = Codec::new(DbcVersion::V3_4).encode(
            &Message::SteeringCmd(SteeringCmd {
                flags: CommandFlags {
                    enable,
                    clear_override: clear,
                    ..Default::default()
                },
                position_rad: pos,
                rotation_rate_rad_s: 3.0,
            }),
            &mut st,
        );
        sim.handle_frame(&f, now);
    }

    #[test]
    fn enable_edge_override_latch_and_two_frame_clear() {
        let mut sim = PacmodSim::new(SimParams::default(), 0);
        steer(&mut sim, true, false, 0.0, 0);
        assert!(sim.steering_enabled(), "0 -> 1 edge from power-up state");
        steer(&mut sim, true, false, 1.0, 30 * MS);
        sim.apply_driver_torque(5.0, 200 * MS, 40 * MS);
        steer(&mut sim, true, false, 1.0, 60 * MS);
        steer(&mut sim, true, false, 1.0, 95 * MS);
        assert!(!sim.steering_enabled() && sim.steering_override_latched());
        // ENABLE stays 1: no edge, no re-enable; one frame with both: clears, no enable.
        steer(&mut sim, true, true, 1.0, 300 * MS);
        assert!(!sim.steering_override_latched() && !sim.steering_enabled());
        steer(&mut sim, false, true, 1.0, 330 * MS);
        steer(&mut sim, true, false, 1.0, 360 * MS);
        assert!(sim.steering_enabled());
    }

    #[test]
    fn command_timeout_disables_and_actuator_is_rate_limited() {
        let mut sim = PacmodSim::new(SimParams::default(), 0);
        steer(&mut sim, true, false, 5.0, 0);
        let mut t = 0;
        while t < 500 * MS {
            t += 33 * MS;
            steer(&mut sim, true, false, 5.0, t);
            assert!(sim.wheel_angle_rad() <= 3.0 * t as f64 * 1e-9 + 1e-9);
        }
        assert!(sim.wheel_angle_rad() > 1.0);
        sim.poll_transmit(t + 101 * MS);
        assert!(!sim.steering_enabled());
        assert_eq!(sim.counters().command_timeouts, 1);
    }

    #[test]
    fn reports_at_their_rate() {
        let mut sim = PacmodSim::new(SimParams::default(), 0);
        let mut n = 0;
        let mut t = 0;
        while t <= 1000 * MS {
            while let Some(f) = sim.poll_transmit(t) {
                if f.id == 0x22C {
                    n += 1;
                }
            }
            t += MS;
        }
        assert_eq!(n, 31, "STEERING_RPT every 33 ms over 1 s, from t=0");
    }
}
