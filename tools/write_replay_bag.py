#!/usr/bin/env python3
"""Write a rosbag2 recording for the replay tests with the PyPI `rosbags` package.

Usage: write_replay_bag.py SPEC.json OUT_BAG_DIR

SPEC.json:
  {"storage": "mcap" | "sqlite3",
   "messages": [
     {"topic": "/cam", "type": "sensor_msgs/msg/CompressedImage", "log_ns": N,
      "stamp_ns": N, "format": "jpeg", "file": "frame.jpg"},
     {"topic": "/cam_raw", "type": "sensor_msgs/msg/Image", "log_ns": N, "stamp_ns": N,
      "width": W, "height": H, "encoding": "rgb8", "file": "pixels.raw"},
       (a .jpg / .png file is decoded with OpenCV to bgr8 pixels instead)
     {"topic": "/can", "type": "can_msgs/msg/Frame", "log_ns": N, "stamp_ns": N,
      "id": 556, "dlc": 8, "data": [0, ...]},
     {"topic": "/pose", "type": "geometry_msgs/msg/PoseStamped", "log_ns": N, "stamp_ns": N,
      "x": 1.0, "y": 2.0, "yaw": 0.1},
     {"topic": "/steer", "type": "std_msgs/msg/Float64", "log_ns": N, "data": 0.25}
   ]}

Messages are written in the order given (rosbag2 orders by log time when
reading). File paths are relative to the spec's folder. OUT_BAG_DIR must
not exist.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin

import bag_types


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    spec_path, out = Path(argv[1]), Path(argv[2])
    spec = json.loads(spec_path.read_text())
    root = spec_path.parent
    ts = bag_types.typestore()

    def header(ns: int, frame_id: str = ""):
        return bag_types.header(ts, ns, frame_id)

    def build(m: dict):
        t = m["type"]
        cls = ts.types[t]
        if t == "sensor_msgs/msg/CompressedImage":
            data = np.frombuffer((root / m["file"]).read_bytes(), dtype=np.uint8)
            return cls(header=header(m["stamp_ns"], "camera"), format=m.get("format", "jpeg"), data=data)
        if t == "sensor_msgs/msg/Image":
            f = root / m["file"]
            if f.suffix in (".jpg", ".jpeg", ".png"):
                import cv2  # decoded as OpenCV does (BGR); encoding must be bgr8

                data = cv2.imdecode(np.frombuffer(f.read_bytes(), dtype=np.uint8), cv2.IMREAD_COLOR).reshape(-1)
            else:
                data = np.frombuffer(f.read_bytes(), dtype=np.uint8)
            ch = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4}.get(m["encoding"], 3)
            return cls(header=header(m["stamp_ns"], "camera"), height=m["height"], width=m["width"],
                       encoding=m["encoding"], is_bigendian=0, step=m["width"] * ch, data=data)
        if t == "can_msgs/msg/Frame":
            return cls(header=header(m["stamp_ns"], "pacmod"), id=m["id"], is_rtr=m.get("rtr", False),
                       is_extended=False, is_error=False, dlc=m["dlc"],
                       data=np.array(m["data"], dtype=np.uint8))
        if t == "geometry_msgs/msg/PoseStamped":
            P, PT, Q = (ts.types[k] for k in ("geometry_msgs/msg/Pose", "geometry_msgs/msg/Point",
                                               "geometry_msgs/msg/Quaternion"))
            yaw = m["yaw"]
            return cls(header=header(m["stamp_ns"], "map"),
                       pose=P(position=PT(x=m["x"], y=m["y"], z=0.0),
                              orientation=Q(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))))
        if t == "std_msgs/msg/Float64":
            return cls(data=float(m["data"]))
        raise SystemExit(f"unsupported type {t}")

    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[spec.get("storage", "mcap")]
    w = Writer(out, version=9, storage_plugin=plugin)
    w.open()
    conns = {}
    for m in spec["messages"]:
        topic, t = m["topic"], m["type"]
        if topic not in conns:
            conns[topic] = w.add_connection(topic, t, typestore=ts)
        w.write(conns[topic], m["log_ns"], bytes(ts.serialize_cdr(build(m), t)))
    w.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
