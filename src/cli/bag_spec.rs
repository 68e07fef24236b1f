//! The recording spec of `tools/write_bag.py` that `synth demo` and
//! `synth drive` write (`bag.json`): topics and messages by type. Log
//! (receive) times are the header stamps plus a fixed transport delay, so
//! the same drive gives the same bag.

use e2e_steer::can::CanFrame;
use e2e_steer::replay::engine::{DEFAULT_CAN_TOPIC, DEFAULT_POSE_TOPIC};
use serde::Serialize;

pub const CAMERA_DELAY_NS: u64 = 8_000_000;
pub const POSE_DELAY_NS: u64 = 2_000_000;
pub const CAN_DELAY_NS: u64 = 300_000;
pub const CAMERA_FRAME_ID: &str = "interfacea_link2";

#[derive(Serialize)]
pub struct TopicSpec {
    pub name: String,
    #[serde(rename = "type")]
    pub ros_type: &'static str,
}

impl TopicSpec {
    pub fn new(name: &str, ros_type: &'static str) -> Self {
        Self {
            name: name.into(),
            ros_type,
        }
    }
}

#[derive(Serialize)]
#[serde(untagged)]
pub enum MessageSpec {
    /// sensor_msgs/msg/CompressedImage from a JPEG file (relative to the spec).
    Image {
        topic: String,
        log_ns: u64,
        stamp_ns: u64,
        frame_id: &'static str,
        format: &'static str,
        file: String,
    },
    /// std_msgs/msg/Float64 (no header: logged at its stamp).
    Float64 {
        topic: String,
        log_ns: u64,
        data: f64,
    },
    /// geometry_msgs/msg/PoseStamped; the writer makes the quaternion from yaw.
    Pose {
        topic: &'static str,
        log_ns: u64,
        stamp_ns: u64,
        frame_id: &'static str,
        x: f64,
        y: f64,
        yaw: f64,
    },
    /// can_msgs/msg/Frame, a recorded PACMod report.
    Can {
        topic: &'static str,
        log_ns: u64,
        stamp_ns: u64,
        frame_id: &'static str,
        id: u32,
        dlc: u8,
        data: [u8; 8],
    },
}

impl MessageSpec {
    /// A JPEG camera frame captured at `stamp_ns`.
    pub fn jpeg(topic: &str, stamp_ns: u64, file: String) -> Self {
        Self::Image {
            topic: topic.into(),
            log_ns: stamp_ns + CAMERA_DELAY_NS,
            stamp_ns,
            frame_id: CAMERA_FRAME_ID,
            format: "jpeg",
            file,
        }
    }
}

/// One 10 ms tick of a drive: the pose on the replay's pose topic and the
/// recorded PACMod reports on its CAN topic, all stamped `stamp_ns`.
pub fn push_tick(
    messages: &mut Vec<MessageSpec>,
    stamp_ns: u64,
    (x, y, yaw): (f64, f64, f64),
    reports: [CanFrame; 3],
) {
    messages.push(MessageSpec::Pose {
        topic: DEFAULT_POSE_TOPIC,
        log_ns: stamp_ns + POSE_DELAY_NS,
        stamp_ns,
        frame_id: "map",
        x,
        y,
        yaw,
    });
    for f in reports {
        messages.push(MessageSpec::Can {
            topic: DEFAULT_CAN_TOPIC,
            log_ns: stamp_ns + CAN_DELAY_NS,
            stamp_ns,
            frame_id: "pacmod",
            id: f.id,
            dlc: f.len,
            data: f.data,
        });
    }
}
