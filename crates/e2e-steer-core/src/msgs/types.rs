//! The message structs. Field order is the ROS 2 definition's order, which
//! is what CDR depends on; do not reorder.

use super::RosType;
use crate::time::RosTime;
use serde::{Deserialize, Serialize};

macro_rules! ros_type {
    ($t:ty, $pkg:literal, $name:literal) => {
        impl RosType for $t {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
        }
    };
}

/// `builtin_interfaces/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// Nanoseconds since the epoch of the stamp's clock; negative stamps map to 0.
    pub fn to_ns(self) -> u64 {
        if self.sec < 0 {
            return 0;
        }
        (self.sec as u64) * 1_000_000_000 + u64::from(self.nanosec)
    }

    /// The stamp as the core's ROS time type.
    pub fn to_ros(self) -> RosTime {
        RosTime::from_ns(self.to_ns())
    }

    /// The message stamp of a ROS time.
    pub fn from_ros(t: RosTime) -> Self {
        Self::from_ns(t.ns())
    }

    /// The stamp for `ns` nanoseconds (saturating at `i32::MAX` seconds).
    pub fn from_ns(ns: u64) -> Self {
        let sec = (ns / 1_000_000_000).min(i32::MAX as u64) as i32;
        Self {
            sec,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// `std_msgs/Header`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `sensor_msgs/Image`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub encoding: String,
    pub is_bigendian: u8,
    pub step: u32,
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}
ros_type!(Image, "sensor_msgs", "Image");

/// `sensor_msgs/CompressedImage`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}
ros_type!(CompressedImage, "sensor_msgs", "CompressedImage");

/// `geometry_msgs/Point`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/Quaternion` (x, y, z, w).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

impl Quaternion {
    /// Yaw (rotation about +z, counter-clockwise positive) in radians.
    pub fn yaw_rad(&self) -> f64 {
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            self.w, self.x, self.y, self.z,
        ));
        q.euler_angles().2
    }

    /// A pure yaw rotation.
    pub fn from_yaw_rad(yaw_rad: f64) -> Self {
        let (s, c) = (yaw_rad * 0.5).sin_cos();
        Self {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }
}

/// `geometry_msgs/Pose`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// `geometry_msgs/PoseStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}
ros_type!(PoseStamped, "geometry_msgs", "PoseStamped");

/// `std_msgs/Bool`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Bool {
    pub data: bool,
}
ros_type!(Bool, "std_msgs", "Bool");

/// `std_msgs/Float64`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Float64 {
    pub data: f64,
}
ros_type!(Float64, "std_msgs", "Float64");

/// `can_msgs/Frame` (ros2_socketcan / ros_canopen): one CAN frame.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CanFrameMsg {
    pub header: Header,
    pub id: u32,
    pub is_rtr: bool,
    pub is_extended: bool,
    pub is_error: bool,
    pub dlc: u8,
    pub data: [u8; 8],
}
ros_type!(CanFrameMsg, "can_msgs", "Frame");

/// `diagnostic_msgs/KeyValue`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct KeyValue {
    pub key: String,
    pub value: String,
}

/// `diagnostic_msgs/DiagnosticStatus`. `level`: 0 OK, 1 WARN, 2 ERROR, 3 STALE.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    pub level: u8,
    pub name: String,
    pub message: String,
    pub hardware_id: String,
    pub values: Vec<KeyValue>,
}

/// `diagnostic_msgs/DiagnosticArray`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticArray {
    pub header: Header,
    pub status: Vec<DiagnosticStatus>,
}
ros_type!(DiagnosticArray, "diagnostic_msgs", "DiagnosticArray");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_follow_ros2_conventions() {
        assert_eq!(
            CompressedImage::ros_type_name(),
            "sensor_msgs/msg/CompressedImage"
        );
        assert_eq!(
            CompressedImage::dds_type_name(),
            "sensor_msgs::msg::dds_::CompressedImage_"
        );
        assert_eq!(CanFrameMsg::ros_type_name(), "can_msgs/msg/Frame");
    }

    #[test]
    fn yaw_round_trips_through_quaternion() {
        for yaw in [-3.0, -1.0, 0.0, 0.5, 2.9] {
            let q = Quaternion::from_yaw_rad(yaw);
            assert!((q.yaw_rad() - yaw).abs() < 1e-12, "yaw {yaw}");
        }
    }

    #[test]
    fn time_ns_round_trip() {
        let t = Time {
            sec: 1_700_000_000,
            nanosec: 123_456_789,
        };
        assert_eq!(Time::from_ns(t.to_ns()), t);
        assert_eq!(
            Time {
                sec: -1,
                nanosec: 5
            }
            .to_ns(),
            0
        );
    }
}
