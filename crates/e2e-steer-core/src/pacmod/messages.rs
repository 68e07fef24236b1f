//! Typed PACMod 3 messages in SI units, independent of the DBC version's
//! bit layout (that lives in [`super::codec`]).
//!
//! Angles are steering-wheel angles in rad (positive = counter-clockwise =
//! left, REP 103; the sign on the real car is inferred, see the facts file),
//! rates in rad/s, speeds in m/s, pedals as a ratio 0..1.

use serde::Serialize;

/// Byte 0 of every system command (DBC 3.x).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct CommandFlags {
    pub enable: bool,
    /// Never set by the node (the vendor and Autoware drivers never do).
    pub ignore_overrides: bool,
    pub clear_override: bool,
    pub clear_faults: bool,
}

/// STEERING_CMD: steering-wheel position with the PACMod's own rate limit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct SteeringCmd {
    pub flags: CommandFlags,
    pub position_rad: f64,
    pub rotation_rate_rad_s: f64,
}

/// ACCEL_CMD / BRAKE_CMD: pedal ratio 0..1.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PedalCmd {
    pub flags: CommandFlags,
    pub pedal: f64,
}

/// SHIFT_CMD gear values (DBC 3.4 plus NONE = 7 from the vendor driver).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Gear {
    Park,
    Reverse,
    Neutral,
    Forward,
    Low,
    None,
}

impl Gear {
    pub const fn raw(self) -> u8 {
        match self {
            Gear::Park => 0,
            Gear::Reverse => 1,
            Gear::Neutral => 2,
            Gear::Forward => 3,
            Gear::Low => 4,
            Gear::None => 7,
        }
    }

    pub const fn from_raw(raw: u8) -> Option<Self> {
        Some(match raw {
            0 => Gear::Park,
            1 => Gear::Reverse,
            2 => Gear::Neutral,
            3 => Gear::Forward,
            4 => Gear::Low,
            7 => Gear::None,
            _ => return None,
        })
    }
}

/// SHIFT_CMD.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct ShiftCmd {
    pub flags: CommandFlags,
    pub gear: Gear,
}

/// TURN_CMD signal values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum TurnSignal {
    Right,
    None,
    Left,
    Hazard,
}

impl TurnSignal {
    pub const fn raw(self) -> u8 {
        match self {
            TurnSignal::Right => 0,
            TurnSignal::None => 1,
            TurnSignal::Left => 2,
            TurnSignal::Hazard => 3,
        }
    }

    pub const fn from_raw(raw: u8) -> Option<Self> {
        Some(match raw {
            0 => TurnSignal::Right,
            1 => TurnSignal::None,
            2 => TurnSignal::Left,
            3 => TurnSignal::Hazard,
            _ => return None,
        })
    }
}

/// TURN_CMD.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct TurnCmd {
    pub flags: CommandFlags,
    pub signal: TurnSignal,
}

/// GLOBAL_RPT.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct GlobalRpt {
    pub system_enabled: bool,
    pub system_override_active: bool,
    pub usr_can_timeout: bool,
    pub str_can_timeout: bool,
    pub brk_can_timeout: bool,
    pub subsystem_timeout: bool,
    pub veh_can_timeout: bool,
    pub system_fault_active: bool,
    pub config_fault_active: bool,
    pub usr_can_read_errors: u16,
}

impl GlobalRpt {
    /// Any fault or timeout bit that must drop engagement.
    pub const fn any_fault(&self) -> bool {
        self.system_fault_active
            || self.config_fault_active
            || self.usr_can_timeout
            || self.str_can_timeout
            || self.brk_can_timeout
            || self.subsystem_timeout
            || self.veh_can_timeout
    }
}

/// Status byte 0 of ACCEL_RPT / BRAKE_RPT / STEERING_RPT.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct SystemStatus {
    pub enabled: bool,
    pub override_active: bool,
    pub command_output_fault: bool,
    pub input_output_fault: bool,
    pub output_reported_fault: bool,
    pub pacmod_fault: bool,
    pub vehicle_fault: bool,
}

impl SystemStatus {
    pub const fn any_fault(&self) -> bool {
        self.command_output_fault
            || self.input_output_fault
            || self.output_reported_fault
            || self.pacmod_fault
            || self.vehicle_fault
    }
}

/// STEERING_RPT: steering-wheel angles in rad.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct SteeringRpt {
    pub status: SystemStatus,
    /// The operator's (measured) wheel angle.
    pub manual_input_rad: f64,
    pub commanded_value_rad: f64,
    /// The actuator's output: the angle the node treats as measured.
    pub output_value_rad: f64,
}

/// ACCEL_RPT / BRAKE_RPT: pedal ratios 0..1.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PedalRpt {
    pub status: SystemStatus,
    pub manual_input: f64,
    pub commanded_value: f64,
    pub output_value: f64,
}

/// STEERING_AUX_RPT. `raw_torque` is unitless with uncertain scaling (DBC
/// factor 0.001; old drivers used 0.1): thresholds on it are configuration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct SteeringAuxRpt {
    pub raw_position: f64,
    pub raw_torque: f64,
    pub rotation_rate_rad_s: f64,
    pub user_interaction: bool,
    pub raw_position_valid: bool,
    pub raw_torque_valid: bool,
    pub rotation_rate_valid: bool,
    pub user_interaction_valid: bool,
}

/// VEHICLE_SPEED_RPT.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct VehicleSpeedRpt {
    pub speed_m_s: f64,
    pub valid: bool,
}

/// WHEEL_SPEED_RPT (all four signed; the 3.4 DBC wrongly marks FL unsigned).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct WheelSpeedRpt {
    pub front_left_rad_s: f64,
    pub front_right_rad_s: f64,
    pub rear_left_rad_s: f64,
    pub rear_right_rad_s: f64,
}

/// COMPONENT_RPT (DLC 4 in DBC 3.4).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct ComponentRpt {
    pub component_type: u8,
    pub component_func: u8,
    /// 4 bits.
    pub counter: u8,
    /// 4 bits.
    pub complement: u8,
    pub config_fault: bool,
}

/// Which message, independent of the DBC version's identifiers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum MessageKind {
    SteeringCmd,
    AccelCmd,
    BrakeCmd,
    ShiftCmd,
    TurnCmd,
    GlobalRpt,
    SteeringRpt,
    AccelRpt,
    BrakeRpt,
    SteeringAuxRpt,
    VehicleSpeedRpt,
    WheelSpeedRpt,
    ComponentRpt,
}

impl MessageKind {
    pub const ALL: [MessageKind; 13] = [
        MessageKind::SteeringCmd,
        MessageKind::AccelCmd,
        MessageKind::BrakeCmd,
        MessageKind::ShiftCmd,
        MessageKind::TurnCmd,
        MessageKind::GlobalRpt,
        MessageKind::SteeringRpt,
        MessageKind::AccelRpt,
        MessageKind::BrakeRpt,
        MessageKind::SteeringAuxRpt,
        MessageKind::VehicleSpeedRpt,
        MessageKind::WheelSpeedRpt,
        MessageKind::ComponentRpt,
    ];

    /// The reports the node listens to (sent by the PACMod).
    pub const REPORTS: [MessageKind; 8] = [
        MessageKind::GlobalRpt,
        MessageKind::SteeringRpt,
        MessageKind::AccelRpt,
        MessageKind::BrakeRpt,
        MessageKind::SteeringAuxRpt,
        MessageKind::VehicleSpeedRpt,
        MessageKind::WheelSpeedRpt,
        MessageKind::ComponentRpt,
    ];

    /// The message name as spelled in the DBC.
    pub const fn name(self) -> &'static str {
        match self {
            MessageKind::SteeringCmd => "STEERING_CMD",
            MessageKind::AccelCmd => "ACCEL_CMD",
            MessageKind::BrakeCmd => "BRAKE_CMD",
            MessageKind::ShiftCmd => "SHIFT_CMD",
            MessageKind::TurnCmd => "TURN_CMD",
            MessageKind::GlobalRpt => "GLOBAL_RPT",
            MessageKind::SteeringRpt => "STEERING_RPT",
            MessageKind::AccelRpt => "ACCEL_RPT",
            MessageKind::BrakeRpt => "BRAKE_RPT",
            MessageKind::SteeringAuxRpt => "STEERING_AUX_RPT",
            MessageKind::VehicleSpeedRpt => "VEHICLE_SPEED_RPT",
            MessageKind::WheelSpeedRpt => "WHEEL_SPEED_RPT",
            MessageKind::ComponentRpt => "COMPONENT_RPT",
        }
    }

    /// Whether the node sends it (a command) rather than the PACMod.
    pub const fn is_command(self) -> bool {
        matches!(
            self,
            MessageKind::SteeringCmd
                | MessageKind::AccelCmd
                | MessageKind::BrakeCmd
                | MessageKind::ShiftCmd
                | MessageKind::TurnCmd
        )
    }
}

/// Any message the codec handles.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum Message {
    SteeringCmd(SteeringCmd),
    AccelCmd(PedalCmd),
    BrakeCmd(PedalCmd),
    ShiftCmd(ShiftCmd),
    TurnCmd(TurnCmd),
    GlobalRpt(GlobalRpt),
    SteeringRpt(SteeringRpt),
    AccelRpt(PedalRpt),
    BrakeRpt(PedalRpt),
    SteeringAuxRpt(SteeringAuxRpt),
    VehicleSpeedRpt(VehicleSpeedRpt),
    WheelSpeedRpt(WheelSpeedRpt),
    ComponentRpt(ComponentRpt),
}

impl Message {
    pub const fn kind(&self) -> MessageKind {
        match self {
            Message::SteeringCmd(_) => MessageKind::SteeringCmd,
            Message::AccelCmd(_) => MessageKind::AccelCmd,
            Message::BrakeCmd(_) => MessageKind::BrakeCmd,
            Message::ShiftCmd(_) => MessageKind::ShiftCmd,
            Message::TurnCmd(_) => MessageKind::TurnCmd,
            Message::GlobalRpt(_) => MessageKind::GlobalRpt,
            Message::SteeringRpt(_) => MessageKind::SteeringRpt,
            Message::AccelRpt(_) => MessageKind::AccelRpt,
            Message::BrakeRpt(_) => MessageKind::BrakeRpt,
            Message::SteeringAuxRpt(_) => MessageKind::SteeringAuxRpt,
            Message::VehicleSpeedRpt(_) => MessageKind::VehicleSpeedRpt,
            Message::WheelSpeedRpt(_) => MessageKind::WheelSpeedRpt,
            Message::ComponentRpt(_) => MessageKind::ComponentRpt,
        }
    }
}
