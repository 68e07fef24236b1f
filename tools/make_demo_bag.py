#!/usr/bin/env python3
"""Write the demo rosbag2 (MCAP, zstd chunks) from a `e2e-steer synth demo` folder.

Usage: tools/make_demo_bag.py MANIFEST OUT_BAG_DIR

MANIFEST is the drive.json written by `e2e-steer synth demo --out DIR`; the
JPEG files it names are relative to its folder. The bag is written with the
PyPI `rosbags` package (an independent rosbag2 writer), so e2e-steer's own
reader is tested against files it did not write. Topics (the node's defaults):

  /interfacea/link2/image/compressed  sensor_msgs/msg/CompressedImage  format "jpeg", 30 Hz
  /current_pose                       geometry_msgs/msg/PoseStamped     frame "map", 100 Hz
  /pacmod/can_rx                      can_msgs/msg/Frame                GLOBAL_RPT, STEERING_RPT,
                                                                       VEHICLE_SPEED_RPT, 100 Hz each

Log (receive) times are the header stamps plus a fixed transport delay
(camera 8 ms, pose 2 ms, CAN 0.3 ms), so the bag is deterministic: the same
manifest and frames give the same bytes. OUT_BAG_DIR must not exist.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin

import bag_types

CAMERA_TOPIC = "/interfacea/link2/image/compressed"
POSE_TOPIC = "/current_pose"
CAN_TOPIC = "/pacmod/can_rx"
CAMERA_DELAY_NS = 8_000_000
POSE_DELAY_NS = 2_000_000
CAN_DELAY_NS = 300_000


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    manifest_path, out = Path(argv[1]), Path(argv[2])
    m = json.loads(manifest_path.read_text())
    root = manifest_path.parent

    ts = bag_types.typestore()
    CI = ts.types["sensor_msgs/msg/CompressedImage"]
    PS = ts.types["geometry_msgs/msg/PoseStamped"]
    P = ts.types["geometry_msgs/msg/Pose"]
    PT = ts.types["geometry_msgs/msg/Point"]
    Q = ts.types["geometry_msgs/msg/Quaternion"]
    FR = ts.types["can_msgs/msg/Frame"]

    def header(ns: int, frame_id: str):
        return bag_types.header(ts, ns, frame_id)

    records: list[tuple[int, int, str, bytes]] = []  # (log ns, order, topic, cdr)
    order = 0
    for f in m["frames"]:
        data = (root / f["file"]).read_bytes()
        msg = CI(header=header(f["stamp_ns"], m["camera_frame_id"]), format="jpeg", data=np.frombuffer(data, dtype=np.uint8))
        records.append((f["stamp_ns"] + CAMERA_DELAY_NS, order, CAMERA_TOPIC, bytes(ts.serialize_cdr(msg, CI.__msgtype__))))
        order += 1
    for s in m["samples"]:
        yaw = s["yaw_rad"]
        pose = PS(
            header=header(s["stamp_ns"], m["map_frame_id"]),
            pose=P(
                position=PT(x=s["x_m"], y=s["y_m"], z=0.0),
                orientation=Q(x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2))),
            ),
        )
        records.append((s["stamp_ns"] + POSE_DELAY_NS, order, POSE_TOPIC, bytes(ts.serialize_cdr(pose, PS.__msgtype__))))
        order += 1
        for c in s["can"]:
            frame = FR(
                header=header(s["stamp_ns"], "pacmod"),
                id=c["id"],
                is_rtr=False,
                is_extended=False,
                is_error=False,
                dlc=c["dlc"],
                data=np.array(c["data"], dtype=np.uint8),
            )
            records.append((s["stamp_ns"] + CAN_DELAY_NS, order, CAN_TOPIC, bytes(ts.serialize_cdr(frame, FR.__msgtype__))))
            order += 1
    records.sort()

    w = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
    w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)  # zstd MCAP chunks
    w.open()
    conns = {
        CAMERA_TOPIC: w.add_connection(CAMERA_TOPIC, CI.__msgtype__, typestore=ts),
        POSE_TOPIC: w.add_connection(POSE_TOPIC, PS.__msgtype__, typestore=ts),
        CAN_TOPIC: w.add_connection(CAN_TOPIC, FR.__msgtype__, typestore=ts),
    }
    for log_ns, _, topic, cdr in records:
        w.write(conns[topic], log_ns, cdr)
    w.close()
    size = sum(p.stat().st_size for p in out.iterdir())
    counts = {t: sum(1 for r in records if r[2] == t) for t in conns}
    print(f"{out}: {size / 1e6:.2f} MB, {counts}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
