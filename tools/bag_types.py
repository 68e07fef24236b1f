"""ROS 2 message types for the rosbags-written test bags: the rosbags
typestore plus ``can_msgs/msg/Frame`` as ros2_socketcan defines it, and a
header constructor. Shared by ``make_demo_bag.py``, ``write_drive_bag.py``,
``write_replay_bag.py`` and ``write_test_bags.py``.
"""

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

CAN_FRAME_MSG = """std_msgs/Header header
uint32 id
bool is_rtr
bool is_extended
bool is_error
uint8 dlc
uint8[8] data
"""


def typestore(store: Stores = Stores.ROS2_HUMBLE):
    """The typestore of `store` with ``can_msgs/msg/Frame`` registered."""
    ts = get_typestore(store)
    ts.register(get_types_from_msg(CAN_FRAME_MSG, "can_msgs/msg/Frame"))
    return ts


def header(ts, ns: int, frame_id: str = ""):
    """``std_msgs/msg/Header`` stamped `ns` (nanoseconds since the epoch)."""
    T = ts.types["builtin_interfaces/msg/Time"]
    H = ts.types["std_msgs/msg/Header"]
    return H(stamp=T(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id=frame_id)
