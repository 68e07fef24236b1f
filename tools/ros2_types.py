"""ROS 2 message types as Cyclone DDS (cyclonedds-python 11) IdlStruct classes.

Field for field, in the ROS 2 IDL order, with the DDS type names ROS 2 uses
(``sensor_msgs::msg::dds_::CompressedImage_``), so these interoperate with
any ROS 2 node (and with e2e-steer's ros2-client adapter). Topics carry the
``rt/`` prefix: ``topic_dds_name("/current_pose") == "rt/current_pose"``.

Byte arrays (``uint8[] data``): cyclonedds cannot build the XTypes type
object for a plain ``bytes`` field, and ``sequence[uint8]`` goes through a
per-element struct pack (hundreds of ms per MB). We declare the field as
``sequence[uint8]`` (so the type object is right) and swap its serialiser for
the library's ``BytesMachine`` (uint32 length + raw bytes: the same CDR),
see ``_fast_byte_sequences``. Values are then ``bytes`` both ways.
"""

from dataclasses import dataclass, field
from typing import List

import cyclonedds.idl.types as t
from cyclonedds.idl import IdlStruct
from cyclonedds.idl._machinery import BytesMachine


def topic_dds_name(ros_topic: str) -> str:
    """ROS 2 topic name -> DDS topic name (``/a/b`` -> ``rt/a/b``)."""
    return "rt/" + ros_topic.lstrip("/")


def _fast_byte_sequences(cls, *fields):
    """Serialise the named ``sequence[uint8]`` fields as raw bytes."""
    idl = cls.__idl__
    idl.populate()
    for machine in (idl.v1_machine, idl.v2_machine):
        for f in fields:
            machine.members_machines[f] = BytesMachine()
    return cls


# builtin_interfaces / std_msgs ------------------------------------------------
@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: t.int32 = 0
    nanosec: t.uint32 = 0

    @staticmethod
    def from_ns(ns: int) -> "Time":
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def to_ns(self) -> int:
        return self.sec * 1_000_000_000 + self.nanosec


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class Bool(IdlStruct, typename="std_msgs::msg::dds_::Bool_"):
    data: bool = False


@dataclass
class Float64(IdlStruct, typename="std_msgs::msg::dds_::Float64_"):
    data: t.float64 = 0.0


# sensor_msgs -------------------------------------------------------------------
@dataclass
class CompressedImage(IdlStruct, typename="sensor_msgs::msg::dds_::CompressedImage_"):
    header: Header = field(default_factory=Header)
    format: str = ""
    data: t.sequence[t.uint8] = b""


_fast_byte_sequences(CompressedImage, "data")


@dataclass
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header = field(default_factory=Header)
    height: t.uint32 = 0
    width: t.uint32 = 0
    encoding: str = ""
    is_bigendian: t.uint8 = 0
    step: t.uint32 = 0
    data: t.sequence[t.uint8] = b""


_fast_byte_sequences(Image, "data")


# geometry_msgs -----------------------------------------------------------------
@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0
    w: t.float64 = 1.0


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


# diagnostic_msgs ---------------------------------------------------------------
@dataclass
class KeyValue(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    key: str = ""
    value: str = ""


@dataclass
class DiagnosticStatus(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    level: t.byte = 0
    name: str = ""
    message: str = ""
    hardware_id: str = ""
    values: t.sequence[KeyValue] = field(default_factory=list)


@dataclass
class DiagnosticArray(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    header: Header = field(default_factory=Header)
    status: t.sequence[DiagnosticStatus] = field(default_factory=list)


# can_msgs (ros2_socketcan) -----------------------------------------------------
@dataclass
class CanFrame(IdlStruct, typename="can_msgs::msg::dds_::Frame_"):
    header: Header = field(default_factory=Header)
    id: t.uint32 = 0
    is_rtr: bool = False
    is_extended: bool = False
    is_error: bool = False
    dlc: t.uint8 = 0
    data: t.array[t.uint8, 8] = b"\x00" * 8


# e2e_steer_msgs (launch-configs/e2e_steer_msgs/msg/*.msg) -----------------------
@dataclass
class SteeringCommand(IdlStruct, typename="e2e_steer_msgs::msg::dds_::SteeringCommand_"):
    header: Header = field(default_factory=Header)
    commanded_angle_rad: t.float64 = 0.0
    model_angle_rad: t.float64 = 0.0
    engaged: bool = False
    limited: bool = False
    frame_age_s: t.float64 = 0.0
    sequence: t.uint64 = 0


@dataclass
class Intervention(IdlStruct, typename="e2e_steer_msgs::msg::dds_::Intervention_"):
    CAUSE_UNKNOWN = 0
    CAUSE_STEERING = 1
    CAUSE_BRAKE = 2
    CAUSE_ACCEL = 3
    CAUSE_SYSTEM = 4
    header: Header = field(default_factory=Header)
    cause: t.uint8 = 0
    raw_torque: t.float64 = 0.0
    commanded_angle_rad: t.float64 = 0.0
    measured_angle_rad: t.float64 = 0.0
    speed_m_s: t.float64 = 0.0
    x_m: t.float64 = 0.0
    y_m: t.float64 = 0.0


@dataclass
class EngageRequest(IdlStruct, typename="e2e_steer_msgs::msg::dds_::EngageRequest_"):
    engage: bool = False
    token: str = ""
    source: str = ""


TYPES = {
    "std_msgs/msg/Bool": Bool,
    "std_msgs/msg/Float64": Float64,
    "sensor_msgs/msg/CompressedImage": CompressedImage,
    "sensor_msgs/msg/Image": Image,
    "geometry_msgs/msg/PoseStamped": PoseStamped,
    "diagnostic_msgs/msg/DiagnosticArray": DiagnosticArray,
    "can_msgs/msg/Frame": CanFrame,
    "e2e_steer_msgs/msg/SteeringCommand": SteeringCommand,
    "e2e_steer_msgs/msg/Intervention": Intervention,
    "e2e_steer_msgs/msg/EngageRequest": EngageRequest,
}
