//! The independent transmit check: every frame that leaves the node core
//! is checked here, independently of the code that built it, before it
//! reaches the bus (as comma.ai's safety code re-checks every frame
//! openpilot sends).
//!
//! It knows nothing of the scheduler, the slew limiter, the engagement
//! state machine or the codec: it reads the raw bytes itself (DBC 3.4
//! layout, written out here a second time on purpose), keeps its own view
//! of the PACMod reports (override and fault bits, the measured angle),
//! and holds every frame to these rules:
//!
//! - only the command ids in use may go out (STEERING_CMD, and with speed
//!   control ACCEL_CMD / BRAKE_CMD), as standard 8-byte frames; bits the
//!   node never sets (IGNORE_OVERRIDES, CLEAR_FAULTS, reserved bits,
//!   unused bytes) are zero;
//! - ENABLE=1 only while the node is engaging or engaged, after an explicit
//!   engage request (its own latch, cleared by any disengage it sees on the
//!   wire), and only after the two-frame clear-override handshake on that
//!   command (CLEAR_OVERRIDE=1 with ENABLE=0 first); CLEAR_OVERRIDE never
//!   together with ENABLE, and only while engaging;
//! - the steering position within +-max (and while enabled within the
//!   safety gate's clamp), and while enabled its change since the last
//!   STEERING_CMD sent within the rotation rate x dt, unless it is the
//!   measured wheel angle itself; the ROTATION_RATE within its bound;
//! - pedal ratios within 0..=1, 0 while disabled, and never both pedals
//!   non-zero;
//! - during an override or a fault (reports received after the handshake's
//!   grace) nothing with ENABLE=1: only the disengage.
//!
//! A frame that breaks a rule is never sent: the node core replaces it by
//! the disengage frame of [`TxCheck::replacement`], disengages with its own
//! cause, counts and logs it.

use crate::can::CanFrame;
use serde::Serialize;

/// The DBC 3.4 ids the check knows (its own copy, not the codec's).
const STEERING_CMD: u32 = 0x12C;
const ACCEL_CMD: u32 = 0x100;
const BRAKE_CMD: u32 = 0x104;
const GLOBAL_RPT: u32 = 0x10;
const STEERING_RPT: u32 = 0x22C;
const ACCEL_RPT: u32 = 0x200;
const BRAKE_RPT: u32 = 0x204;

/// Command byte 0.
const ENABLE: u8 = 1 << 0;
const IGNORE_OVERRIDES: u8 = 1 << 1;
const CLEAR_OVERRIDE: u8 = 1 << 2;
const CLEAR_FAULTS: u8 = 1 << 3;

/// One encoding step of the 0.001-scaled signals, with room for rounding
/// on both frames of a difference.
const QUANTUM: f64 = 0.001;
const TOLERANCE: f64 = 2.2 * QUANTUM;

/// A report with an override bit that arrives this long after a
/// CLEAR_OVERRIDE frame was sent still counts as an override (before, it
/// may have been built before the PACMod saw the clear).
pub const OVERRIDE_GRACE_NS: u64 = 50_000_000;

/// What the check holds the frames to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TxCheckParams {
    /// Any STEERING_CMD (a disabled one follows the wheel).
    pub max_steering_wheel_angle_rad: f64,
    /// A STEERING_CMD with ENABLE=1, unless it is where the wheel is: the
    /// tighter of the safety gate's clamp and the PACMod clamp.
    pub max_enabled_angle_rad: f64,
    pub rotation_rate_rad_s: f64,
    pub command_period_ns: u64,
    /// ACCEL_CMD / BRAKE_CMD may go out (speed control).
    pub longitudinal: bool,
}

impl TxCheckParams {
    /// `gate_max_angle_rad`: `control.gate.max_angle_rad`.
    pub fn new(pacmod: &super::PacmodParams, gate_max_angle_rad: f64, longitudinal: bool) -> Self {
        Self {
            max_steering_wheel_angle_rad: pacmod.max_steering_wheel_angle_rad,
            max_enabled_angle_rad: gate_max_angle_rad.min(pacmod.max_steering_wheel_angle_rad),
            rotation_rate_rad_s: pacmod.rotation_rate_rad_s,
            command_period_ns: pacmod.command_period_ms.saturating_mul(1_000_000).max(1),
            longitudinal,
        }
    }
}

/// Which report a bit came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TxReport {
    Global,
    Steering,
    Accel,
    Brake,
}

/// Why a frame was not sent.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "rule")]
pub enum TxViolation {
    /// An id the node does not send (or not with this configuration).
    ForeignId { id: u32, extended: bool },
    /// Not a standard 8-byte frame.
    BadFormat { id: u32, len: u8 },
    /// IGNORE_OVERRIDES, CLEAR_FAULTS, a reserved bit or an unused byte set.
    ForbiddenBits { id: u32 },
    /// ENABLE=1 while the node is not engaging / engaged, or without an
    /// explicit engage request since the last disengage.
    EnableNotEngaged { id: u32 },
    /// ENABLE=1 before the clear-override handshake on that command.
    EnableBeforeHandshake { id: u32 },
    /// CLEAR_OVERRIDE=1 together with ENABLE=1, or while not engaging.
    ClearOverride { id: u32 },
    /// ENABLE=1 while a report shows an override.
    EnableDuringOverride { id: u32, report: TxReport },
    /// ENABLE=1 while a report shows a fault.
    EnableDuringFault { id: u32, report: TxReport },
    /// |position| over the maximum.
    PositionOutOfRange { position_rad: f64 },
    /// The position moved more than the rotation rate allows since the
    /// last STEERING_CMD.
    PositionStep { step_rad: f64, allowed_rad: f64 },
    /// ROTATION_RATE over its bound.
    RotationRate { rate_rad_s: f64 },
    /// A pedal ratio outside 0..=1, or non-zero while disabled.
    Pedal { id: u32, ratio: f64 },
    /// Accelerator and brake both non-zero.
    BothPedals,
}

/// The latest report of one system, as the check reads it.
#[derive(Clone, Copy, Debug, Default)]
struct Seen {
    rx_ns: u64,
    override_active: bool,
    fault: bool,
}

#[derive(Clone, Copy, Debug, Default)]
struct CommandSeen {
    /// A CLEAR_OVERRIDE=1 / ENABLE=0 frame went out since the latch was set.
    handshake: bool,
    /// An ENABLE=1 frame went out since then.
    enabled: bool,
    last_clear_ns: Option<u64>,
    /// The pedal ratio last sent (pedals).
    ratio: f64,
}

/// The check's state.
#[derive(Clone, Debug)]
pub struct TxCheck {
    params: TxCheckParams,
    /// An explicit engage request, not cleared since by a disengage.
    engage_latch: bool,
    global: Option<Seen>,
    steering: Option<Seen>,
    accel: Option<Seen>,
    brake: Option<Seen>,
    measured_rad: Option<f64>,
    /// (time, position) of the last STEERING_CMD sent.
    last_steering: Option<(u64, f64)>,
    cmds: [CommandSeen; 3],
    checked: u64,
    violations: u64,
    last_violation: Option<TxViolation>,
}

fn u16_at(d: &[u8; 8], i: usize) -> u16 {
    u16::from_be_bytes([d[i], d[i + 1]])
}

fn slot(id: u32) -> Option<usize> {
    match id {
        STEERING_CMD => Some(0),
        ACCEL_CMD => Some(1),
        BRAKE_CMD => Some(2),
        _ => None,
    }
}

impl TxCheck {
    pub fn new(params: TxCheckParams) -> Self {
        Self {
            params,
            engage_latch: false,
            global: None,
            steering: None,
            accel: None,
            brake: None,
            measured_rad: None,
            last_steering: None,
            cmds: [CommandSeen::default(); 3],
            checked: 0,
            violations: 0,
            last_violation: None,
        }
    }

    pub fn params(&self) -> &TxCheckParams {
        &self.params
    }
    /// Frames checked.
    pub fn checked(&self) -> u64 {
        self.checked
    }
    /// Frames refused.
    pub fn violations(&self) -> u64 {
        self.violations
    }
    pub fn last_violation(&self) -> Option<TxViolation> {
        self.last_violation
    }

    /// An explicit engage request from the operator: ENABLE=1 may go out
    /// (after the handshake) while the node is engaging or engaged.
    /// (A repeated request while engaged changes nothing.)
    pub fn engage_requested(&mut self) {
        if !self.engage_latch {
            for c in &mut self.cmds {
                c.handshake = false;
                c.enabled = false;
            }
        }
        self.engage_latch = true;
    }

    /// The node is neither engaging nor engaged: a new engagement needs a
    /// new request.
    pub fn disarmed(&mut self) {
        self.engage_latch = false;
    }

    /// A received frame: the check's own reading of the reports.
    pub fn on_rx(&mut self, frame: &CanFrame, now_ns: u64) {
        if frame.extended || frame.len < 2 {
            return;
        }
        let d = &frame.data;
        let status = |b: u8| Seen {
            rx_ns: now_ns,
            override_active: b & 0x02 != 0,
            // COMMAND_OUTPUT, INPUT_OUTPUT, OUTPUT_REPORTED, PACMOD, VEHICLE
            fault: b & 0x7C != 0,
        };
        match frame.id {
            GLOBAL_RPT => {
                self.global = Some(Seen {
                    rx_ns: now_ns,
                    override_active: d[0] & 0x02 != 0,
                    // the CAN timeouts, SYSTEM_FAULT_ACTIVE and CONFIG_FAULT
                    fault: d[0] & 0xFC != 0 || d[1] & 0x80 != 0,
                })
            }
            STEERING_RPT => {
                self.steering = Some(status(d[0]));
                if frame.len >= 7 {
                    self.measured_rad = Some(f64::from(u16_at(d, 5) as i16) * QUANTUM);
                }
            }
            ACCEL_RPT => self.accel = Some(status(d[0])),
            BRAKE_RPT => self.brake = Some(status(d[0])),
            _ => {}
        }
    }

    /// The frame the node sends instead of a refused one: the disengage of
    /// that command (ENABLE=0, pedals 0, the last position sent), or of
    /// STEERING_CMD for an id the node does not send.
    pub fn replacement(&self, refused: &CanFrame) -> CanFrame {
        let pedal = matches!(refused.id, ACCEL_CMD | BRAKE_CMD) && self.params.longitudinal;
        if pedal && !refused.extended {
            return CanFrame::new(refused.id, [0; 8]);
        }
        let pos = self.last_steering.map_or(0.0, |(_, p)| p).clamp(
            -self.params.max_steering_wheel_angle_rad,
            self.params.max_steering_wheel_angle_rad,
        );
        let rate = self.params.rotation_rate_rad_s.clamp(0.0, 65.535);
        let p = ((pos / QUANTUM).round() as i16).to_be_bytes();
        let r = ((rate / QUANTUM).floor() as u16).to_be_bytes();
        CanFrame::new(STEERING_CMD, [0, p[0], p[1], r[0], r[1], 0, 0, 0])
    }

    /// Checks one frame the node is about to send at `now_ns` (`armed`:
    /// the node says it is engaging or engaged). `Ok`: it may go out, and
    /// counts as sent. `Err`: it must not; send [`Self::replacement`]
    /// (which passes) instead.
    pub fn check(&mut self, frame: &CanFrame, armed: bool, now_ns: u64) -> Result<(), TxViolation> {
        self.checked += 1;
        let r = self.rules(frame, armed, now_ns);
        match r {
            Ok(()) => self.sent(frame, now_ns),
            Err(v) => {
                self.violations += 1;
                self.last_violation = Some(v);
                // nothing is enabled again without a new request
                self.engage_latch = false;
            }
        }
        r
    }

    fn rules(&self, f: &CanFrame, armed: bool, now_ns: u64) -> Result<(), TxViolation> {
        let id = f.id;
        let allowed = match slot(id) {
            Some(0) => true,
            Some(_) => self.params.longitudinal,
            None => false,
        };
        if f.extended || !allowed {
            return Err(TxViolation::ForeignId {
                id,
                extended: f.extended,
            });
        }
        if f.len != 8 {
            return Err(TxViolation::BadFormat { id, len: f.len });
        }
        let d = &f.data;
        let flags = d[0];
        let unused_bytes = if id == STEERING_CMD { &d[5..] } else { &d[3..] };
        let forbidden = IGNORE_OVERRIDES | CLEAR_FAULTS | 0xF0;
        if flags & forbidden != 0 || unused_bytes.iter().any(|&b| b != 0) {
            return Err(TxViolation::ForbiddenBits { id });
        }
        let enable = flags & ENABLE != 0;
        let clear = flags & CLEAR_OVERRIDE != 0;
        let cmd = slot(id).map_or(CommandSeen::default(), |i| self.cmds[i]);
        if clear && (enable || !armed || !self.engage_latch) {
            return Err(TxViolation::ClearOverride { id });
        }
        if enable {
            if !(armed && self.engage_latch) {
                return Err(TxViolation::EnableNotEngaged { id });
            }
            if !cmd.handshake {
                return Err(TxViolation::EnableBeforeHandshake { id });
            }
            self.no_override_or_fault(id)?;
        }
        match id {
            STEERING_CMD => self.steering_rules(d, enable, now_ns),
            _ => self.pedal_rules(id, d, enable),
        }
    }

    /// The reports that matter for `id`: GLOBAL_RPT and the system's own.
    fn no_override_or_fault(&self, id: u32) -> Result<(), TxViolation> {
        let own = match id {
            STEERING_CMD => (TxReport::Steering, self.steering),
            ACCEL_CMD => (TxReport::Accel, self.accel),
            _ => (TxReport::Brake, self.brake),
        };
        let last_clear = slot(id).and_then(|i| self.cmds[i].last_clear_ns);
        for (report, seen) in [(TxReport::Global, self.global), own] {
            let Some(s) = seen else { continue };
            if s.fault {
                return Err(TxViolation::EnableDuringFault { id, report });
            }
            // an override latched from before the clear is what the
            // handshake clears; one reported after it is the driver's
            let after_clear =
                last_clear.is_none_or(|c| s.rx_ns > c.saturating_add(OVERRIDE_GRACE_NS));
            if s.override_active && after_clear {
                return Err(TxViolation::EnableDuringOverride { id, report });
            }
        }
        Ok(())
    }

    fn steering_rules(&self, d: &[u8; 8], enable: bool, now_ns: u64) -> Result<(), TxViolation> {
        let p = &self.params;
        let pos = f64::from(u16_at(d, 1) as i16) * QUANTUM;
        let rate = f64::from(u16_at(d, 3)) * QUANTUM;
        if pos.abs() > p.max_steering_wheel_angle_rad + TOLERANCE {
            return Err(TxViolation::PositionOutOfRange { position_rad: pos });
        }
        if rate > p.rotation_rate_rad_s + TOLERANCE {
            return Err(TxViolation::RotationRate { rate_rad_s: rate });
        }
        if enable {
            // While enabled the position slews from the last one sent, or
            // is where the wheel is (engaging follows the measured angle).
            let at_wheel = self
                .measured_rad
                .is_some_and(|m| (pos - m).abs() <= TOLERANCE);
            if pos.abs() > p.max_enabled_angle_rad + TOLERANCE && !at_wheel {
                return Err(TxViolation::PositionOutOfRange { position_rad: pos });
            }
            if let Some((t, last)) = self.last_steering {
                let dt_ns = now_ns.saturating_sub(t).min(2 * p.command_period_ns);
                let allowed = p.rotation_rate_rad_s * dt_ns as f64 * 1e-9 + TOLERANCE;
                let step = (pos - last).abs();
                if step > allowed && !at_wheel {
                    return Err(TxViolation::PositionStep {
                        step_rad: step,
                        allowed_rad: allowed,
                    });
                }
            }
        }
        Ok(())
    }

    fn pedal_rules(&self, id: u32, d: &[u8; 8], enable: bool) -> Result<(), TxViolation> {
        let ratio = f64::from(u16_at(d, 1)) * QUANTUM;
        if ratio > 1.0 + TOLERANCE || (!enable && ratio != 0.0) {
            return Err(TxViolation::Pedal { id, ratio });
        }
        let other = if id == ACCEL_CMD { 2 } else { 1 };
        if ratio > 0.0 && self.cmds[other].ratio > 0.0 {
            return Err(TxViolation::BothPedals);
        }
        Ok(())
    }

    /// Records a frame that passed as sent.
    fn sent(&mut self, f: &CanFrame, now_ns: u64) {
        let Some(i) = slot(f.id) else { return };
        let flags = f.data[0];
        let c = &mut self.cmds[i];
        if flags & CLEAR_OVERRIDE != 0 {
            c.handshake = true;
            c.last_clear_ns = Some(now_ns);
        }
        if flags & ENABLE != 0 {
            c.enabled = true;
        } else if c.enabled && flags & CLEAR_OVERRIDE == 0 {
            // a disengage on the wire: a new engagement needs a new request
            c.enabled = false;
            self.engage_latch = false;
        }
        if i == 0 {
            self.last_steering = Some((now_ns, f64::from(u16_at(&f.data, 1) as i16) * QUANTUM));
        } else {
            c.ratio = f64::from(u16_at(&f.data, 1)) * QUANTUM;
        }
    }
}

#[cfg(test)]
mod tests;
