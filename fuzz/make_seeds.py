#!/usr/bin/env python3
"""Writes the seed corpora of the fuzz targets into fuzz/seeds/<target>/.

Usage: fuzz/make_seeds.py   (with the venv's Python: scripts/setup-venv.sh)

Every seed comes from tests/data, launch-configs or an independent writer:
- bag_mcap, bag_sqlite, bag_metadata: small rosbag2 recordings written by
  tools/write_bag.py (the PyPI `rosbags` package) with one message of each
  type the replay reads (CompressedImage, Image, PoseStamped, can_msgs/Frame,
  Float64): MCAP plain / zstd / lz4 chunks, sqlite3, and their metadata.yaml;
- cdr_msgs: the CDR payloads of those messages (rosbags' serializer, from
  the writer's report) and hand-built Bool / EngageRequest payloads;
- camera_encoded: the frames of tests/data/frames scaled to the target's
  96x64 frame and encoded by OpenCV (baseline, progressive, restart markers,
  grey JPEG; RGB, RGBA, grey, 16-bit PNG);
- camera_raw: raw pixels of the same frames in every encoding the node takes;
- pacmod, candump: the PACMod traffic of the demo recording
  (tests/data/demo/demo.mcap, encoded by cantools from the DBC), as the
  pacmod target's 16-byte records and as `candump -l` lines;
- params_yaml: launch-configs/*.yaml and the parameter files of tests/data;
- trajectory_csv: trajectories in the documented CSV format.

Crash inputs found by fuzzing are kept beside these (`crash-*` files); this
script never deletes a file it did not write.
"""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SEEDS = ROOT / "fuzz" / "seeds"
W, H = 96, 64


def put(target: str, name: str, data: bytes) -> None:
    d = SEEDS / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data)


def frames() -> dict[str, np.ndarray]:
    out = {}
    for p in sorted((ROOT / "tests/data/frames").glob("*.jpg")):
        img = cv2.imread(str(p), cv2.IMREAD_COLOR)
        out[p.stem] = cv2.resize(img, (W, H), interpolation=cv2.INTER_AREA)
    return out


def camera(imgs: dict[str, np.ndarray]) -> None:
    for name, img in imgs.items():
        ok, jpg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 80])
        assert ok
        put("camera_encoded", f"{name}.jpg", jpg.tobytes())
    img = imgs["left_curve"]
    variants = {
        "progressive.jpg": (".jpg", [cv2.IMWRITE_JPEG_PROGRESSIVE, 1]),
        "restart.jpg": (".jpg", [cv2.IMWRITE_JPEG_RST_INTERVAL, 2]),
        "sampling444.jpg": (".jpg", [cv2.IMWRITE_JPEG_SAMPLING_FACTOR, 0x111111]),
        "rgb.png": (".png", [cv2.IMWRITE_PNG_COMPRESSION, 9]),
    }
    for fname, (ext, flags) in variants.items():
        ok, buf = cv2.imencode(ext, img, flags)
        assert ok
        put("camera_encoded", fname, buf.tobytes())
    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    ok, buf = cv2.imencode(".jpg", grey)
    put("camera_encoded", "grey.jpg", buf.tobytes())
    ok, buf = cv2.imencode(".png", grey)
    put("camera_encoded", "grey.png", buf.tobytes())
    ok, buf = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_BGR2BGRA))
    put("camera_encoded", "rgba.png", buf.tobytes())
    ok, buf = cv2.imencode(".png", img.astype(np.uint16) * 257)
    put("camera_encoded", "rgb16.png", buf.tobytes())
    # a frame of another size (rejected by the size check)
    ok, buf = cv2.imencode(".jpg", cv2.resize(img, (48, 32)))
    put("camera_encoded", "wrong_size.jpg", buf.tobytes())

    # raw: width u16, height u16, step u32, encoding length u8, encoding, pixels
    def raw(name: str, pixels: np.ndarray, encoding: str, pad: int = 0) -> None:
        h, w = pixels.shape[:2]
        rows = pixels.reshape(h, -1)
        step = rows.shape[1] + pad
        data = np.zeros((h, step), np.uint8)
        data[:, : rows.shape[1]] = rows
        head = struct.pack("<HHIB", w, h, step, len(encoding)) + encoding.encode()
        put("camera_raw", name, head + data.tobytes())

    raw("bgr8", img, "bgr8")
    raw("rgb8", img[:, :, ::-1], "rgb8")
    raw("bgra8", cv2.cvtColor(img, cv2.COLOR_BGR2BGRA), "bgra8")
    raw("rgba8_padded", cv2.cvtColor(img, cv2.COLOR_BGR2RGBA), "rgba8", pad=16)
    raw("mono8", grey, "mono8")


def bags(tmp: Path, jpg: Path) -> list[dict]:
    spec = {
        "description": "fuzz seeds: one message of each type the replay reads",
        "typestore": "jazzy",
        "dbc": str(ROOT / "tests/data/as_pacmod_v3.4.0.dbc"),
        "seed": 1,
        "custom_data": {"fuzz": "seed"},
        "messages": [
            {"topic": "/camera/image/compressed", "type": "sensor_msgs/msg/CompressedImage",
             "log_ns": 1700000000000000000, "file": str(jpg)},
            {"topic": "/camera/image_raw", "type": "sensor_msgs/msg/Image",
             "log_ns": 1700000000010000000, "width": 4, "height": 2, "encoding": "rgb8",
             "hex": "00" * 24},
            {"topic": "/current_pose", "type": "geometry_msgs/msg/PoseStamped",
             "log_ns": 1700000000020000000, "x": 1.5, "y": -2.0, "yaw": 0.3},
            {"topic": "/pacmod/can_rx", "type": "can_msgs/msg/Frame",
             "log_ns": 1700000000030000000, "id": 0x22C, "data": [1, 2, 3, 4, 5, 6, 7, 8]},
            {"topic": "/pacmod/can_rx", "log_ns": 1700000000040000000,
             "dbc": {"message": "GLOBAL_RPT", "signals": {"PACMOD_SYSTEM_ENABLED": 1}}},
            {"topic": "/speed", "type": "std_msgs/msg/Float64",
             "log_ns": 1700000000050000000, "data": 3.25},
        ],
        "bags": {
            "bag_mcap": {"storage": "mcap"},
            "bag_mcap_zstd": {"storage": "mcap", "compression": "zstd"},
            "bag_mcap_lz4": {"storage": "mcap", "compression": "lz4"},
            "bag_sqlite": {"storage": "sqlite3"},
        },
    }
    spec_path = tmp / "spec.json"
    spec_path.write_text(json.dumps(spec))
    out = tmp / "bags"
    report_path = tmp / "report.json"
    subprocess.run([sys.executable, str(ROOT / "tools/write_bag.py"), str(spec_path), str(out),
                    "--report", str(report_path)], check=True)
    report = json.loads(report_path.read_text())
    for name, bag in report["bags"].items():
        (f,) = bag["files"]
        src = out / name / f
        target = "bag_sqlite" if bag["storage"] == "sqlite3" else "bag_mcap"
        seed_name = {"bag_mcap": "small.mcap", "bag_sqlite": "small.db3"}.get(name, f)
        put(target, seed_name, src.read_bytes())
        # metadata.yaml naming the file as the bag_metadata target's directory holds it
        meta = (out / name / "metadata.yaml").read_text()
        held = {"bag_mcap": "bag_mcap_0.mcap", "bag_sqlite": "bag_sqlite_0.db3"}.get(name)
        if held:
            put("bag_metadata", f"{name}.yaml", meta.replace(f, held).encode())
    put("bag_metadata", "demo.yaml", (ROOT / "tests/data/demo/metadata.yaml").read_bytes())
    return report["messages"]


def cdr(messages: list[dict]) -> None:
    for i, m in enumerate(messages):
        put("cdr_msgs", f"{i}_{m['type'].replace('/', '_')}", bytes.fromhex(m["cdr"]))

    def string(s: str) -> bytes:
        b = s.encode() + b"\0"
        return struct.pack("<I", len(b)) + b

    put("cdr_msgs", "bool_true", b"\x00\x01\x00\x00\x01")
    body = b"\x01" + b"\0" * 3 + string("token-123")
    body += b"\0" * (-len(body) % 4) + string("fuzz seed")
    put("cdr_msgs", "engage_request", b"\x00\x01\x00\x00" + body)
    put("cdr_msgs", "float64_be", b"\x00\x00\x00\x00" + struct.pack(">d", 1.5))


def demo_can_frames(limit_per_id: int = 3) -> list[tuple[int, int, bool, int, bytes]]:
    """(log_ns, id, extended, dlc, data) of the demo bag's PACMod reports."""
    from rosbags.rosbag2 import Reader

    out, seen = [], {}
    with Reader(ROOT / "tests/data/demo") as reader:
        conns = [c for c in reader.connections if c.msgtype == "can_msgs/msg/Frame"]
        for conn, t, raw in reader.messages(connections=conns):
            # CDR: header 4, stamp 8, frame_id string (padded), id u32, rtr,
            # extended, error, dlc u8, data[8]
            off = 4 + 8
            (n,) = struct.unpack_from("<I", raw, off)
            off += 4 + n
            off += -(off - 4) % 4
            (can_id,) = struct.unpack_from("<I", raw, off)
            rtr, ext, err, dlc = raw[off + 4: off + 8]
            data = raw[off + 8: off + 16]
            if seen.get(can_id, 0) >= limit_per_id or rtr or err:
                continue
            seen[can_id] = seen.get(can_id, 0) + 1
            out.append((t, can_id, bool(ext), dlc, data))
    return out


def can(frames_: list[tuple[int, int, bool, int, bytes]]) -> None:
    recs = b""
    prev = frames_[0][0]
    lines = []
    for t, can_id, ext, dlc, data in frames_:
        dt_ms = min(0xFFFF, (t - prev) // 1_000_000)
        prev = t
        rec = struct.pack("<IBB", can_id, int(ext), dlc) + data.ljust(8, b"\0")[:8]
        recs += rec + struct.pack("<H", dt_ms)
        ident = f"{can_id:08X}" if ext else f"{can_id:03X}"
        lines.append(f"({t // 1_000_000_000}.{t // 1000 % 1_000_000:06d}) can0 "
                     f"{ident}#{data[:dlc].hex().upper()}")
    put("pacmod", "demo_reports", recs)
    # one record per PACMod message of the DBC (its id and DLC, a payload of 0x55)
    dbc = (ROOT / "tests/data/as_pacmod_v3.4.0.dbc").read_text()
    every = b""
    for line in dbc.splitlines():
        if line.startswith("BO_ "):
            _, ident, _name, dlc, _sender = line.split()
            every += struct.pack("<IBB", int(ident), 0, int(dlc)) + b"\x55" * 8 + struct.pack("<H", 10)
    put("pacmod", "dbc_every_message", every)
    # an engage request, then a setpoint, over the same reports
    flagged = bytearray(recs)
    flagged[4] |= 2
    flagged[16 + 4] |= 4
    put("pacmod", "demo_engage_setpoint", bytes(flagged))
    put("candump", "demo.log", ("\n".join(lines) + "\n").encode())
    put("candump", "kinds.log", (
        "# comment line\n\n"
        "(1700000000.000100) can0 22C#0102030405060708\n"
        "(1700000000.000200) can0 18FEF100#11223344\n"
        "(1700000000.000300) vcan0 123#R\n"
        "(1700000000.000400) can0 20000004#0000000000000000\n"
        "(1700000000.000500) can0 123##1112233445566778899AABBCCDDEEFF00\n"
        "(1700000000.000600) can0 7FF# R\n"
        "(1700000000.000700) can0 12G#00\n"
    ).encode())


def params() -> None:
    for p in sorted((ROOT / "launch-configs").glob("*.yaml")):
        put("params_yaml", p.name, p.read_bytes())
    for p in sorted((ROOT / "tests/data").rglob("*.yaml")):
        if "ros__parameters" in p.read_text():
            put("params_yaml", f"{p.parent.name}-{p.name}", p.read_bytes())


def trajectories() -> None:
    rows = ["t_ns,x,y,yaw,speed,steering_angle"]
    for i in range(12):
        rows.append(f"{1700000000000000000 + i * 100_000_000},{i * 0.8:.3f},{0.05 * i * i:.3f},"
                    f"{0.1 * i:.4f},{8.0 + 0.1 * i:.2f},{0.01 * i:.3f}")
    put("trajectory_csv", "full.csv", ("\n".join(rows) + "\n").encode())
    put("trajectory_csv", "alt_names.csv", (
        "position_x, position_y, yaw, vehicle_speed, extra\n"
        "0.0, 0.0, 0.0, 5.0, a\n1.0, 0.1, 0.05, 5.5, b\n2.0, 0.3, 0.1, 6.0, c\n"
    ).encode())
    put("trajectory_csv", "t_seconds.csv",
        b"t,x,y,yaw,speed\n0.0,0,0,0,1\n0.1,1,0,0,1\n0.2,2,0,0,1\n0.3,3,0,3.14159,0\n")


def main() -> None:
    imgs = frames()
    camera(imgs)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        jpg = tmp / "frame.jpg"
        ok, buf = cv2.imencode(".jpg", imgs["straight"])
        jpg.write_bytes(buf.tobytes())
        cdr(bags(tmp, jpg))
    can(demo_can_frames())
    params()
    trajectories()
    for d in sorted(SEEDS.iterdir()):
        files = list(d.iterdir())
        print(f"{d.name}: {len(files)} seeds, {sum(f.stat().st_size for f in files)} bytes")


if __name__ == "__main__":
    main()
