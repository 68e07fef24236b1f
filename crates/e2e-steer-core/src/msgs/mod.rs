//! ROS 2 message types, field for field in ROS 2 IDL order, with serde so
//! that the same structs serve the DDS adapter (`ros2-client`, which
//! serialises with CDR) and the rosbag2 reader (`cdr` decoding).
//!
//! Each type names its ROS 2 package and type name through [`RosType`];
//! the DDS type name is `<pkg>::msg::dds_::<Name>_`.

pub mod cdr;
mod e2e_steer;
mod types;

pub use e2e_steer::*;
pub use types::*;

/// The ROS 2 interface name of a message type.
pub trait RosType {
    /// Package, e.g. `sensor_msgs`.
    const PACKAGE: &'static str;
    /// Type name, e.g. `CompressedImage`.
    const NAME: &'static str;

    /// `pkg/msg/Name`, as rosbag2 records it in its topic table.
    fn ros_type_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }

    /// `pkg::msg::dds_::Name_`, as it appears on the wire in DDS discovery.
    fn dds_type_name() -> String {
        format!("{}::msg::dds_::{}_", Self::PACKAGE, Self::NAME)
    }
}
