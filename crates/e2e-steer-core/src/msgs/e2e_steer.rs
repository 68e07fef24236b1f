//! `e2e_steer_msgs`: the node's own message types. The ROS 2 definitions are
//! `launch-configs/e2e_steer_msgs/msg/*.msg` (an ament interface package a
//! ROS user can build); the structs below follow them field for field, in the
//! same order (CDR depends on it; a test checks the names and order against
//! the .msg files).

use super::{Header, RosType};
use serde::{Deserialize, Serialize};

/// `e2e_steer_msgs/SteeringCommand`: one per inference that reached the
/// control path. Angles: steering-wheel rad, positive = left.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SteeringCommand {
    /// Stamp = the source camera image's header stamp; frame_id = its frame.
    pub header: Header,
    /// After sign/offset, optional smoothing and the safety gate.
    pub commanded_angle_rad: f64,
    /// The model's raw decoded output.
    pub model_angle_rad: f64,
    /// PACMod steering enabled when the command was latched.
    pub engaged: bool,
    /// The safety gate changed the value (clamp or rate limit).
    pub limited: bool,
    /// Latch time minus the image stamp, seconds.
    pub frame_age_s: f64,
    /// Inference counter.
    pub sequence: u64,
}

impl RosType for SteeringCommand {
    const PACKAGE: &'static str = "e2e_steer_msgs";
    const NAME: &'static str = "SteeringCommand";
}

/// `e2e_steer_msgs/Intervention`: one per autonomous -> manual transition.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Intervention {
    /// Stamp = when the override was seen; frame_id = the frame of `x_m`, `y_m`.
    pub header: Header,
    /// One of the `CAUSE_*` constants.
    pub cause: u8,
    /// STEERING_AUX_RPT RAW_TORQUE (unitless); NaN if missing or invalid.
    pub raw_torque: f64,
    pub commanded_angle_rad: f64,
    pub measured_angle_rad: f64,
    /// NaN if unknown.
    pub speed_m_s: f64,
    /// NaN if no pose was received.
    pub x_m: f64,
    pub y_m: f64,
}

impl Intervention {
    pub const CAUSE_UNKNOWN: u8 = 0;
    /// Torque on the steering wheel (STEERING_RPT OVERRIDE_ACTIVE).
    pub const CAUSE_STEERING: u8 = 1;
    /// Brake pedal (BRAKE_RPT OVERRIDE_ACTIVE).
    pub const CAUSE_BRAKE: u8 = 2;
    /// Accelerator pedal (ACCEL_RPT OVERRIDE_ACTIVE).
    pub const CAUSE_ACCEL: u8 = 3;
    /// GLOBAL_RPT SYSTEM_OVERRIDE_ACTIVE without a subsystem naming it.
    pub const CAUSE_SYSTEM: u8 = 4;
}

impl RosType for Intervention {
    const PACKAGE: &'static str = "e2e_steer_msgs";
    const NAME: &'static str = "Intervention";
}

/// `e2e_steer_msgs/EngageRequest`: an engage / disengage request with the
/// node's token (`node::engage`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EngageRequest {
    pub engage: bool,
    pub token: String,
    /// Free text for the log.
    pub source: String,
}

impl RosType for EngageRequest {
    const PACKAGE: &'static str = "e2e_steer_msgs";
    const NAME: &'static str = "EngageRequest";
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{cdr, Time};

    /// Field names of a .msg file in order (constants and comments skipped).
    fn msg_fields(file: &str) -> (Vec<String>, Vec<(String, u8)>) {
        let path = crate::repo_root().join(format!("launch-configs/e2e_steer_msgs/msg/{file}"));
        let text = std::fs::read_to_string(&path).unwrap();
        let mut fields = Vec::new();
        let mut consts = Vec::new();
        for line in text.lines() {
            let line = line.split('#').next().unwrap().trim();
            if line.is_empty() {
                continue;
            }
            let mut parts = line.split_whitespace();
            let _ty = parts.next().unwrap();
            let name = parts.next().unwrap();
            if let Some((n, v)) = name.split_once('=') {
                consts.push((n.to_string(), v.parse().unwrap()));
            } else {
                fields.push(name.to_string());
            }
        }
        (fields, consts)
    }

    /// Top-level field names of a struct in serialisation order.
    fn struct_fields<T: Serialize>(v: &T) -> Vec<String> {
        let yaml = serde_yaml_ng::to_string(v).unwrap();
        yaml.lines()
            .filter(|l| !l.starts_with(' ') && l.contains(':'))
            .map(|l| l.split(':').next().unwrap().to_string())
            .collect()
    }

    #[test]
    fn field_order_matches_msg_files() {
        assert_eq!(
            struct_fields(&SteeringCommand::default()),
            msg_fields("SteeringCommand.msg").0
        );
        assert_eq!(
            struct_fields(&EngageRequest::default()),
            msg_fields("EngageRequest.msg").0
        );
        let (fields, consts) = msg_fields("Intervention.msg");
        assert_eq!(struct_fields(&Intervention::default()), fields);
        let rust_consts = [
            ("CAUSE_UNKNOWN", Intervention::CAUSE_UNKNOWN),
            ("CAUSE_STEERING", Intervention::CAUSE_STEERING),
            ("CAUSE_BRAKE", Intervention::CAUSE_BRAKE),
            ("CAUSE_ACCEL", Intervention::CAUSE_ACCEL),
            ("CAUSE_SYSTEM", Intervention::CAUSE_SYSTEM),
        ];
        let rust_consts: Vec<(String, u8)> = rust_consts
            .iter()
            .map(|(n, v)| (n.to_string(), *v))
            .collect();
        assert_eq!(rust_consts, consts);
    }

    #[test]
    fn steering_command_cdr_layout() {
        let m = SteeringCommand {
            header: Header {
                stamp: Time { sec: 3, nanosec: 4 },
                frame_id: String::new(),
            },
            commanded_angle_rad: 0.5,
            model_angle_rad: -0.25,
            engaged: true,
            limited: false,
            frame_age_s: 0.0,
            sequence: 7,
        };
        let b = cdr::encode(&m).unwrap();
        // encapsulation, sec, nanosec, empty string (len 1 + NUL), pad to 8 (body offset 13 -> 16)
        assert_eq!(&b[4..17], &[3, 0, 0, 0, 4, 0, 0, 0, 1, 0, 0, 0, 0]);
        assert_eq!(&b[20..28], &0.5f64.to_le_bytes());
        assert_eq!(&b[28..36], &(-0.25f64).to_le_bytes());
        assert_eq!(&b[36..38], &[1, 0]);
        assert_eq!(cdr::decode::<SteeringCommand>(&b).unwrap(), m);
        assert_eq!(
            SteeringCommand::dds_type_name(),
            "e2e_steer_msgs::msg::dds_::SteeringCommand_"
        );
    }
}
