#!/usr/bin/env python3
"""Write a small rosbag2 drive recording for `e2e-steer trajectory extract`.

Usage: write_drive_bag.py OUTDIR DBC

Writes, with the PyPI `rosbags` package, the same 40 s drive into
  OUTDIR/mcap/     MCAP bag
  OUTDIR/sqlite3/  sqlite3 bag
each with
  /current_pose   geometry_msgs/msg/PoseStamped at 20 Hz (map frame)
  /pacmod/can_rx  can_msgs/msg/Frame at 30 Hz per id: VEHICLE_SPEED_RPT
                  (0x400, encoded with cantools from the PACMod DBC, VALID=1
                  except for a short invalid stretch), plus GLOBAL_RPT and
                  STEERING_RPT frames and one remote frame the extractor must skip
  /vehicle/speed  std_msgs/msg/Float64 at 10 Hz (the same speed, MCAP only)
and OUTDIR/expected.csv: per pose t_ns, x, y, yaw and the true speed at the
pose's stamp (analytic), for comparison with the extracted trajectory.

Header stamps are the sample times; log times are stamp + 1..5 ms.
"""

from __future__ import annotations

import math
import random
import shutil
import sys
from pathlib import Path

import cantools
import numpy as np
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin

import bag_types

T0_NS = 1_700_000_000_000_000_000
DURATION_S = 40.0


def speed(t: float) -> float:
    """True speed (m/s): from rest up to a varying cruise."""
    return max(0.0, min(t, 6.0)) / 6.0 * (7.0 + 3.0 * math.sin(2 * math.pi * t / 15.0))


def yaw(t: float) -> float:
    return 0.6 * math.sin(2 * math.pi * t / 25.0)


def integrate():
    """Pose (x, y, yaw) at 1 ms resolution by integrating speed and yaw."""
    dt = 0.001
    x = y = 0.0
    out = {}
    n = int(DURATION_S / dt) + 1
    for k in range(n):
        t = k * dt
        out[k] = (x, y, yaw(t))
        x += speed(t) * math.cos(yaw(t)) * dt
        y += speed(t) * math.sin(yaw(t)) * dt
    return out


def main() -> int:
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    outdir, dbc_path = Path(sys.argv[1]), sys.argv[2]
    db = cantools.database.load_file(dbc_path, strict=True)
    vsr = db.get_message_by_name("VEHICLE_SPEED_RPT")
    grpt = db.get_message_by_name("GLOBAL_RPT")
    srpt = db.get_message_by_name("STEERING_RPT")
    ts = bag_types.typestore()
    PS = ts.types["geometry_msgs/msg/PoseStamped"]
    P = ts.types["geometry_msgs/msg/Pose"]
    PT = ts.types["geometry_msgs/msg/Point"]
    Q = ts.types["geometry_msgs/msg/Quaternion"]
    FR = ts.types["can_msgs/msg/Frame"]
    F64 = ts.types["std_msgs/msg/Float64"]
    rng = random.Random(5)
    poses = integrate()

    def header(stamp_ns: int, frame: str):
        return bag_types.header(ts, stamp_ns, frame)

    def frame(stamp_ns, can_id, payload, rtr=False):
        data = np.zeros(8, dtype=np.uint8)
        data[: len(payload)] = list(payload)
        return FR(header=header(stamp_ns, "pacmod"), id=can_id, is_rtr=rtr, is_extended=False,
                  is_error=False, dlc=len(payload), data=data)

    msgs = []  # (topic, log_ns, typename, msg)
    expected = []
    for i in range(int(DURATION_S * 20)):
        stamp = T0_NS + i * 50_000_000
        t = i * 0.05
        x, y, th = poses[int(round(t * 1000))]
        q = Q(x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2))
        m = PS(header=header(stamp, "map"), pose=P(position=PT(x=x, y=y, z=0.0), orientation=q))
        msgs.append(("/current_pose", stamp + rng.randrange(1_000_000, 5_000_000), PS.__msgtype__, m))
        expected.append((stamp, x, y, th, speed(t)))
    for i in range(int(DURATION_S * 30)):
        stamp = T0_NS + i * 33_333_333 + 7_000_000
        t = (stamp - T0_NS) * 1e-9
        valid = not (20.0 <= t < 20.3)
        v = speed(t) if valid else 99.0  # an invalid report carries garbage
        data = vsr.encode({"VEHICLE_SPEED": round(v, 2), "VEHICLE_SPEED_VALID": int(valid)})
        msgs.append(("/pacmod/can_rx", stamp + rng.randrange(1_000_000, 5_000_000), FR.__msgtype__,
                     frame(stamp, vsr.frame_id, data)))
        g = grpt.encode({s.name: 0 for s in grpt.signals})
        msgs.append(("/pacmod/can_rx", stamp + 2_000_000, FR.__msgtype__, frame(stamp, grpt.frame_id, g)))
        s = srpt.encode({sig.name: 0 for sig in srpt.signals})
        msgs.append(("/pacmod/can_rx", stamp + 3_000_000, FR.__msgtype__, frame(stamp, srpt.frame_id, s)))
    msgs.append(("/pacmod/can_rx", T0_NS + 10_500_000_000, FR.__msgtype__,
                 frame(T0_NS + 10_500_000_000, vsr.frame_id, [0] * 8, rtr=True)))
    speed_topic = []
    for i in range(int(DURATION_S * 10)):
        stamp = T0_NS + i * 100_000_000 + 11_000_000
        speed_topic.append(("/vehicle/speed", stamp, F64.__msgtype__, F64(data=speed((stamp - T0_NS) * 1e-9))))
    msgs.sort(key=lambda m: m[1])

    for name, plugin, extra in (("mcap", StoragePlugin.MCAP, speed_topic), ("sqlite3", StoragePlugin.SQLITE3, [])):
        path = outdir / name
        if path.exists():
            shutil.rmtree(path)
        all_msgs = sorted(msgs + extra, key=lambda m: m[1])
        with Writer(path, version=8, storage_plugin=plugin) as w:
            conns = {}
            for topic, _, typ, _ in all_msgs:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, typ, typestore=ts)
            for topic, log, typ, m in all_msgs:
                w.write(conns[topic], log, ts.serialize_cdr(m, typ))
    with open(outdir / "expected.csv", "w") as f:
        f.write("t_ns,x,y,yaw,speed\n")
        for stamp, x, y, th, v in expected:
            f.write(f"{stamp},{x:.6f},{y:.6f},{th:.6f},{v:.6f}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
