//! DBC 3.4.0 identifiers and layouts (`tests/data/as_pacmod_v3.4.0.dbc`).
//! Signal descriptions keep the DBC's `start|len@0±` notation.

use super::{DecodeError, EncodeStats, Sig};
use crate::can::CanFrame;
use crate::pacmod::messages::*;

pub(super) const fn id(kind: MessageKind) -> u32 {
    match kind {
        MessageKind::SteeringCmd => 0x12C,
        MessageKind::AccelCmd => 0x100,
        MessageKind::BrakeCmd => 0x104,
        MessageKind::ShiftCmd => 0x128,
        MessageKind::TurnCmd => 0x130,
        MessageKind::GlobalRpt => 0x10,
        MessageKind::SteeringRpt => 0x22C,
        MessageKind::AccelRpt => 0x200,
        MessageKind::BrakeRpt => 0x204,
        MessageKind::SteeringAuxRpt => 0x32C,
        MessageKind::VehicleSpeedRpt => 0x400,
        MessageKind::WheelSpeedRpt => 0x407,
        MessageKind::ComponentRpt => 0x20,
    }
}

pub(super) const fn dlc(kind: MessageKind) -> u8 {
    match kind {
        MessageKind::ComponentRpt => 4,
        _ => 8,
    }
}

const fn sig(start: u8, len: u8, signed: bool, scale: f64, min: f64, max: f64) -> Sig {
    Sig {
        start,
        len,
        signed,
        scale,
        min,
        max,
    }
}

// Command byte 0 (all system commands).
const ENABLE: Sig = Sig::bit(0);
const IGNORE_OVERRIDES: Sig = Sig::bit(1);
const CLEAR_OVERRIDE: Sig = Sig::bit(2);
const CLEAR_FAULTS: Sig = Sig::bit(3);

// STEERING_CMD
const STEER_POSITION: Sig = sig(15, 16, true, 0.001, -32.768, 32.767);
const STEER_ROTATION_RATE: Sig = sig(31, 16, false, 0.001, 0.0, 65.535);
// ACCEL_CMD / BRAKE_CMD: 15|16@0+ (0.001,0) [0|1]
const PEDAL_CMD: Sig = sig(15, 16, false, 0.001, 0.0, 1.0);
// SHIFT_CMD / TURN_CMD: 15|8@0+
const ENUM_CMD: Sig = sig(15, 8, false, 1.0, 0.0, 255.0);

// Report status byte 0.
const ENABLED: Sig = Sig::bit(0);
const OVERRIDE_ACTIVE: Sig = Sig::bit(1);
const COMMAND_OUTPUT_FAULT: Sig = Sig::bit(2);
const INPUT_OUTPUT_FAULT: Sig = Sig::bit(3);
const OUTPUT_REPORTED_FAULT: Sig = Sig::bit(4);
const PACMOD_FAULT: Sig = Sig::bit(5);
const VEHICLE_FAULT: Sig = Sig::bit(6);

// STEERING_RPT: 15|16@0-, 31|16@0-, 47|16@0- (0.001,0) rad
const STEER_MANUAL: Sig = sig(15, 16, true, 0.001, -32.768, 32.767);
const STEER_COMMANDED: Sig = sig(31, 16, true, 0.001, -32.768, 32.767);
const STEER_OUTPUT: Sig = sig(47, 16, true, 0.001, -32.768, 32.767);
// ACCEL_RPT / BRAKE_RPT: 15|16@0+, 31|16@0+, 47|16@0+ (0.001,0) [0|1]
const PEDAL_MANUAL: Sig = sig(15, 16, false, 0.001, 0.0, 1.0);
const PEDAL_COMMANDED: Sig = sig(31, 16, false, 0.001, 0.0, 1.0);
const PEDAL_OUTPUT: Sig = sig(47, 16, false, 0.001, 0.0, 1.0);

// GLOBAL_RPT
const G_ENABLED: Sig = Sig::bit(0);
const G_OVERRIDE: Sig = Sig::bit(1);
const G_USR_CAN_TIMEOUT: Sig = Sig::bit(2);
const G_STR_CAN_TIMEOUT: Sig = Sig::bit(3);
const G_BRK_CAN_TIMEOUT: Sig = Sig::bit(4);
const G_SUBSYSTEM_TIMEOUT: Sig = Sig::bit(5);
const G_VEH_CAN_TIMEOUT: Sig = Sig::bit(6);
const G_FAULT: Sig = Sig::bit(7);
const G_CONFIG_FAULT: Sig = Sig::bit(15);
const G_READ_ERRORS: Sig = sig(55, 16, false, 1.0, 0.0, 65535.0);

// STEERING_AUX_RPT
const AUX_RAW_POSITION: Sig = sig(7, 16, true, 0.001, -32.768, 32.767);
const AUX_RAW_TORQUE: Sig = sig(23, 16, true, 0.001, -32.768, 32.767);
const AUX_ROTATION_RATE: Sig = sig(39, 16, false, 0.001, 0.0, 65.535);
const AUX_USER_INTERACTION: Sig = Sig::bit(48);
const AUX_RAW_POSITION_VALID: Sig = Sig::bit(56);
const AUX_RAW_TORQUE_VALID: Sig = Sig::bit(57);
const AUX_ROTATION_RATE_VALID: Sig = Sig::bit(58);
const AUX_USER_INTERACTION_VALID: Sig = Sig::bit(59);

// VEHICLE_SPEED_RPT
const SPEED: Sig = sig(7, 16, true, 0.01, -327.68, 327.67);
const SPEED_VALID: Sig = Sig::bit(16);

// WHEEL_SPEED_RPT. The DBC marks FRONT_LEFT `7|16@0+` with range
// [-327.68|327.67]: a DBC error (wheel speeds are signed like the other
// three). We encode and decode it as signed; see tests/cantools_codec.rs.
const WHEEL_FL: Sig = sig(7, 16, true, 0.01, -327.68, 327.67);
const WHEEL_FR: Sig = sig(23, 16, true, 0.01, -327.68, 327.67);
const WHEEL_RL: Sig = sig(39, 16, true, 0.01, -327.68, 327.67);
const WHEEL_RR: Sig = sig(55, 16, true, 0.01, -327.68, 327.67);

// COMPONENT_RPT (DLC 4)
const COMP_TYPE: Sig = sig(7, 8, false, 1.0, 0.0, 255.0);
const COMP_FUNC: Sig = sig(15, 8, false, 1.0, 0.0, 255.0);
const COMP_COUNTER: Sig = sig(19, 4, false, 1.0, 0.0, 15.0);
const COMP_COMPLEMENT: Sig = sig(23, 4, false, 1.0, 0.0, 15.0);
const COMP_CONFIG_FAULT: Sig = Sig::bit(24);

const FLAGS: [(&str, Sig); 4] = [
    ("ENABLE", ENABLE),
    ("IGNORE_OVERRIDES", IGNORE_OVERRIDES),
    ("CLEAR_OVERRIDE", CLEAR_OVERRIDE),
    ("CLEAR_FAULTS", CLEAR_FAULTS),
];

const STATUS: [(&str, Sig); 7] = [
    ("ENABLED", ENABLED),
    ("OVERRIDE_ACTIVE", OVERRIDE_ACTIVE),
    ("COMMAND_OUTPUT_FAULT", COMMAND_OUTPUT_FAULT),
    ("INPUT_OUTPUT_FAULT", INPUT_OUTPUT_FAULT),
    ("OUTPUT_REPORTED_FAULT", OUTPUT_REPORTED_FAULT),
    ("PACMOD_FAULT", PACMOD_FAULT),
    ("VEHICLE_FAULT", VEHICLE_FAULT),
];

const fn cat<const A: usize, const B: usize, const N: usize>(
    a: [(&'static str, Sig); A],
    b: [(&'static str, Sig); B],
) -> [(&'static str, Sig); N] {
    let mut out = [("", Sig::bit(0)); N];
    let mut i = 0;
    while i < A {
        out[i] = a[i];
        i += 1;
    }
    while i < N {
        out[i] = b[i - A];
        i += 1;
    }
    out
}

/// Every signal above, per message, under the DBC's names.
pub(super) const LAYOUT: &[(MessageKind, &[(&str, Sig)])] = &[
    (
        MessageKind::SteeringCmd,
        &cat::<4, 2, 6>(
            FLAGS,
            [
                ("POSITION", STEER_POSITION),
                ("ROTATION_RATE", STEER_ROTATION_RATE),
            ],
        ),
    ),
    (
        MessageKind::AccelCmd,
        &cat::<4, 1, 5>(FLAGS, [("ACCEL_CMD", PEDAL_CMD)]),
    ),
    (
        MessageKind::BrakeCmd,
        &cat::<4, 1, 5>(FLAGS, [("BRAKE_CMD", PEDAL_CMD)]),
    ),
    (
        MessageKind::ShiftCmd,
        &cat::<4, 1, 5>(FLAGS, [("SHIFT_CMD", ENUM_CMD)]),
    ),
    (
        MessageKind::TurnCmd,
        &cat::<4, 1, 5>(FLAGS, [("TURN_SIGNAL_CMD", ENUM_CMD)]),
    ),
    (
        MessageKind::GlobalRpt,
        &[
            ("PACMOD_SYSTEM_ENABLED", G_ENABLED),
            ("PACMOD_SYSTEM_OVERRIDE_ACTIVE", G_OVERRIDE),
            ("USR_CAN_TIMEOUT", G_USR_CAN_TIMEOUT),
            ("STR_CAN_TIMEOUT", G_STR_CAN_TIMEOUT),
            ("BRK_CAN_TIMEOUT", G_BRK_CAN_TIMEOUT),
            ("PACMOD_SUBSYSTEM_TIMEOUT", G_SUBSYSTEM_TIMEOUT),
            ("VEH_CAN_TIMEOUT", G_VEH_CAN_TIMEOUT),
            ("PACMOD_SYSTEM_FAULT_ACTIVE", G_FAULT),
            ("CONFIG_FAULT_ACTIVE", G_CONFIG_FAULT),
            ("USR_CAN_READ_ERRORS", G_READ_ERRORS),
        ],
    ),
    (
        MessageKind::SteeringRpt,
        &cat::<7, 3, 10>(
            STATUS,
            [
                ("MANUAL_INPUT", STEER_MANUAL),
                ("COMMANDED_VALUE", STEER_COMMANDED),
                ("OUTPUT_VALUE", STEER_OUTPUT),
            ],
        ),
    ),
    (MessageKind::AccelRpt, &PEDAL_RPT),
    (MessageKind::BrakeRpt, &PEDAL_RPT),
    (
        MessageKind::SteeringAuxRpt,
        &[
            ("RAW_POSITION", AUX_RAW_POSITION),
            ("RAW_TORQUE", AUX_RAW_TORQUE),
            ("ROTATION_RATE", AUX_ROTATION_RATE),
            ("USER_INTERACTION", AUX_USER_INTERACTION),
            ("RAW_POSITION_IS_VALID", AUX_RAW_POSITION_VALID),
            ("RAW_TORQUE_IS_VALID", AUX_RAW_TORQUE_VALID),
            ("ROTATION_RATE_IS_VALID", AUX_ROTATION_RATE_VALID),
            ("USER_INTERACTION_IS_VALID", AUX_USER_INTERACTION_VALID),
        ],
    ),
    (
        MessageKind::VehicleSpeedRpt,
        &[
            ("VEHICLE_SPEED", SPEED),
            ("VEHICLE_SPEED_VALID", SPEED_VALID),
        ],
    ),
    (
        MessageKind::WheelSpeedRpt,
        &[
            ("WHEEL_SPD_FRONT_LEFT", WHEEL_FL),
            ("WHEEL_SPD_FRONT_RIGHT", WHEEL_FR),
            ("WHEEL_SPD_REAR_LEFT", WHEEL_RL),
            ("WHEEL_SPD_REAR_RIGHT", WHEEL_RR),
        ],
    ),
    (
        MessageKind::ComponentRpt,
        &[
            ("COMPONENT_TYPE", COMP_TYPE),
            ("COMPONENT_FUNC", COMP_FUNC),
            ("COUNTER", COMP_COUNTER),
            ("COMPLEMENT", COMP_COMPLEMENT),
            ("CONFIG_FAULT", COMP_CONFIG_FAULT),
        ],
    ),
];

const PEDAL_RPT: [(&str, Sig); 10] = cat::<7, 3, 10>(
    STATUS,
    [
        ("MANUAL_INPUT", PEDAL_MANUAL),
        ("COMMANDED_VALUE", PEDAL_COMMANDED),
        ("OUTPUT_VALUE", PEDAL_OUTPUT),
    ],
);

fn put_flags(d: &mut [u8; 8], f: &CommandFlags) {
    ENABLE.put_bool(d, f.enable);
    IGNORE_OVERRIDES.put_bool(d, f.ignore_overrides);
    CLEAR_OVERRIDE.put_bool(d, f.clear_override);
    CLEAR_FAULTS.put_bool(d, f.clear_faults);
}

fn get_flags(d: &[u8; 8]) -> CommandFlags {
    CommandFlags {
        enable: ENABLE.get_bool(d),
        ignore_overrides: IGNORE_OVERRIDES.get_bool(d),
        clear_override: CLEAR_OVERRIDE.get_bool(d),
        clear_faults: CLEAR_FAULTS.get_bool(d),
    }
}

fn put_status(d: &mut [u8; 8], s: &SystemStatus) {
    ENABLED.put_bool(d, s.enabled);
    OVERRIDE_ACTIVE.put_bool(d, s.override_active);
    COMMAND_OUTPUT_FAULT.put_bool(d, s.command_output_fault);
    INPUT_OUTPUT_FAULT.put_bool(d, s.input_output_fault);
    OUTPUT_REPORTED_FAULT.put_bool(d, s.output_reported_fault);
    PACMOD_FAULT.put_bool(d, s.pacmod_fault);
    VEHICLE_FAULT.put_bool(d, s.vehicle_fault);
}

fn get_status(d: &[u8; 8]) -> SystemStatus {
    SystemStatus {
        enabled: ENABLED.get_bool(d),
        override_active: OVERRIDE_ACTIVE.get_bool(d),
        command_output_fault: COMMAND_OUTPUT_FAULT.get_bool(d),
        input_output_fault: INPUT_OUTPUT_FAULT.get_bool(d),
        output_reported_fault: OUTPUT_REPORTED_FAULT.get_bool(d),
        pacmod_fault: PACMOD_FAULT.get_bool(d),
        vehicle_fault: VEHICLE_FAULT.get_bool(d),
    }
}

fn put_pedal_rpt(d: &mut [u8; 8], r: &PedalRpt, st: &mut EncodeStats) {
    put_status(d, &r.status);
    PEDAL_MANUAL.put(d, r.manual_input, st);
    PEDAL_COMMANDED.put(d, r.commanded_value, st);
    PEDAL_OUTPUT.put(d, r.output_value, st);
}

fn get_pedal_rpt(d: &[u8; 8]) -> PedalRpt {
    PedalRpt {
        status: get_status(d),
        manual_input: PEDAL_MANUAL.get(d),
        commanded_value: PEDAL_COMMANDED.get(d),
        output_value: PEDAL_OUTPUT.get(d),
    }
}

pub(super) fn encode(msg: &Message, st: &mut EncodeStats) -> CanFrame {
    let kind = msg.kind();
    let mut d = [0u8; 8];
    match msg {
        Message::SteeringCmd(m) => {
            put_flags(&mut d, &m.flags);
            STEER_POSITION.put(&mut d, m.position_rad, st);
            STEER_ROTATION_RATE.put(&mut d, m.rotation_rate_rad_s, st);
        }
        Message::AccelCmd(m) | Message::BrakeCmd(m) => {
            put_flags(&mut d, &m.flags);
            PEDAL_CMD.put(&mut d, m.pedal, st);
        }
        Message::ShiftCmd(m) => {
            put_flags(&mut d, &m.flags);
            ENUM_CMD.put_int(&mut d, i64::from(m.gear.raw()), st);
        }
        Message::TurnCmd(m) => {
            put_flags(&mut d, &m.flags);
            ENUM_CMD.put_int(&mut d, i64::from(m.signal.raw()), st);
        }
        Message::GlobalRpt(m) => {
            G_ENABLED.put_bool(&mut d, m.system_enabled);
            G_OVERRIDE.put_bool(&mut d, m.system_override_active);
            G_USR_CAN_TIMEOUT.put_bool(&mut d, m.usr_can_timeout);
            G_STR_CAN_TIMEOUT.put_bool(&mut d, m.str_can_timeout);
            G_BRK_CAN_TIMEOUT.put_bool(&mut d, m.brk_can_timeout);
            G_SUBSYSTEM_TIMEOUT.put_bool(&mut d, m.subsystem_timeout);
            G_VEH_CAN_TIMEOUT.put_bool(&mut d, m.veh_can_timeout);
            G_FAULT.put_bool(&mut d, m.system_fault_active);
            G_CONFIG_FAULT.put_bool(&mut d, m.config_fault_active);
            G_READ_ERRORS.put_int(&mut d, i64::from(m.usr_can_read_errors), st);
        }
        Message::SteeringRpt(m) => {
            put_status(&mut d, &m.status);
            STEER_MANUAL.put(&mut d, m.manual_input_rad, st);
            STEER_COMMANDED.put(&mut d, m.commanded_value_rad, st);
            STEER_OUTPUT.put(&mut d, m.output_value_rad, st);
        }
        Message::AccelRpt(m) | Message::BrakeRpt(m) => put_pedal_rpt(&mut d, m, st),
        Message::SteeringAuxRpt(m) => {
            AUX_RAW_POSITION.put(&mut d, m.raw_position, st);
            AUX_RAW_TORQUE.put(&mut d, m.raw_torque, st);
            AUX_ROTATION_RATE.put(&mut d, m.rotation_rate_rad_s, st);
            AUX_USER_INTERACTION.put_bool(&mut d, m.user_interaction);
            AUX_RAW_POSITION_VALID.put_bool(&mut d, m.raw_position_valid);
            AUX_RAW_TORQUE_VALID.put_bool(&mut d, m.raw_torque_valid);
            AUX_ROTATION_RATE_VALID.put_bool(&mut d, m.rotation_rate_valid);
            AUX_USER_INTERACTION_VALID.put_bool(&mut d, m.user_interaction_valid);
        }
        Message::VehicleSpeedRpt(m) => {
            SPEED.put(&mut d, m.speed_m_s, st);
            SPEED_VALID.put_bool(&mut d, m.valid);
        }
        Message::WheelSpeedRpt(m) => {
            WHEEL_FL.put(&mut d, m.front_left_rad_s, st);
            WHEEL_FR.put(&mut d, m.front_right_rad_s, st);
            WHEEL_RL.put(&mut d, m.rear_left_rad_s, st);
            WHEEL_RR.put(&mut d, m.rear_right_rad_s, st);
        }
        Message::ComponentRpt(m) => {
            COMP_TYPE.put_int(&mut d, i64::from(m.component_type), st);
            COMP_FUNC.put_int(&mut d, i64::from(m.component_func), st);
            COMP_COUNTER.put_int(&mut d, i64::from(m.counter), st);
            COMP_COMPLEMENT.put_int(&mut d, i64::from(m.complement), st);
            COMP_CONFIG_FAULT.put_bool(&mut d, m.config_fault);
        }
    }
    let len = dlc(kind);
    let mut data = [0u8; 8];
    data[..usize::from(len)].copy_from_slice(&d[..usize::from(len)]);
    CanFrame {
        id: id(kind),
        extended: false,
        len,
        data,
    }
}

fn enum_u8(d: &[u8; 8], s: Sig) -> u8 {
    s.get_int(d).clamp(0, 255) as u8
}

pub(super) fn decode(kind: MessageKind, d: &[u8; 8]) -> Result<Message, DecodeError> {
    Ok(match kind {
        MessageKind::SteeringCmd => Message::SteeringCmd(SteeringCmd {
            flags: get_flags(d),
            position_rad: STEER_POSITION.get(d),
            rotation_rate_rad_s: STEER_ROTATION_RATE.get(d),
        }),
        MessageKind::AccelCmd => Message::AccelCmd(PedalCmd {
            flags: get_flags(d),
            pedal: PEDAL_CMD.get(d),
        }),
        MessageKind::BrakeCmd => Message::BrakeCmd(PedalCmd {
            flags: get_flags(d),
            pedal: PEDAL_CMD.get(d),
        }),
        MessageKind::ShiftCmd => {
            let raw = enum_u8(d, ENUM_CMD);
            let gear = Gear::from_raw(raw).ok_or(DecodeError::InvalidEnum {
                name: kind.name(),
                signal: "SHIFT_CMD",
                raw,
            })?;
            Message::ShiftCmd(ShiftCmd {
                flags: get_flags(d),
                gear,
            })
        }
        MessageKind::TurnCmd => {
            let raw = enum_u8(d, ENUM_CMD);
            let signal = TurnSignal::from_raw(raw).ok_or(DecodeError::InvalidEnum {
                name: kind.name(),
                signal: "TURN_SIGNAL_CMD",
                raw,
            })?;
            Message::TurnCmd(TurnCmd {
                flags: get_flags(d),
                signal,
            })
        }
        MessageKind::GlobalRpt => Message::GlobalRpt(GlobalRpt {
            system_enabled: G_ENABLED.get_bool(d),
            system_override_active: G_OVERRIDE.get_bool(d),
            usr_can_timeout: G_USR_CAN_TIMEOUT.get_bool(d),
            str_can_timeout: G_STR_CAN_TIMEOUT.get_bool(d),
            brk_can_timeout: G_BRK_CAN_TIMEOUT.get_bool(d),
            subsystem_timeout: G_SUBSYSTEM_TIMEOUT.get_bool(d),
            veh_can_timeout: G_VEH_CAN_TIMEOUT.get_bool(d),
            system_fault_active: G_FAULT.get_bool(d),
            config_fault_active: G_CONFIG_FAULT.get_bool(d),
            usr_can_read_errors: G_READ_ERRORS.get_int(d).clamp(0, i64::from(u16::MAX)) as u16,
        }),
        MessageKind::SteeringRpt => Message::SteeringRpt(SteeringRpt {
            status: get_status(d),
            manual_input_rad: STEER_MANUAL.get(d),
            commanded_value_rad: STEER_COMMANDED.get(d),
            output_value_rad: STEER_OUTPUT.get(d),
        }),
        MessageKind::AccelRpt => Message::AccelRpt(get_pedal_rpt(d)),
        MessageKind::BrakeRpt => Message::BrakeRpt(get_pedal_rpt(d)),
        MessageKind::SteeringAuxRpt => Message::SteeringAuxRpt(SteeringAuxRpt {
            raw_position: AUX_RAW_POSITION.get(d),
            raw_torque: AUX_RAW_TORQUE.get(d),
            rotation_rate_rad_s: AUX_ROTATION_RATE.get(d),
            user_interaction: AUX_USER_INTERACTION.get_bool(d),
            raw_position_valid: AUX_RAW_POSITION_VALID.get_bool(d),
            raw_torque_valid: AUX_RAW_TORQUE_VALID.get_bool(d),
            rotation_rate_valid: AUX_ROTATION_RATE_VALID.get_bool(d),
            user_interaction_valid: AUX_USER_INTERACTION_VALID.get_bool(d),
        }),
        MessageKind::VehicleSpeedRpt => Message::VehicleSpeedRpt(VehicleSpeedRpt {
            speed_m_s: SPEED.get(d),
            valid: SPEED_VALID.get_bool(d),
        }),
        MessageKind::WheelSpeedRpt => Message::WheelSpeedRpt(WheelSpeedRpt {
            front_left_rad_s: WHEEL_FL.get(d),
            front_right_rad_s: WHEEL_FR.get(d),
            rear_left_rad_s: WHEEL_RL.get(d),
            rear_right_rad_s: WHEEL_RR.get(d),
        }),
        MessageKind::ComponentRpt => Message::ComponentRpt(ComponentRpt {
            component_type: enum_u8(d, COMP_TYPE),
            component_func: enum_u8(d, COMP_FUNC),
            counter: enum_u8(d, COMP_COUNTER),
            complement: enum_u8(d, COMP_COMPLEMENT),
            config_fault: COMP_CONFIG_FAULT.get_bool(d),
        }),
    })
}
