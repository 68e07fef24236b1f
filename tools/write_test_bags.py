#!/usr/bin/env python3
"""Write rosbag2 test recordings with the PyPI `rosbags` package.

Usage: write_test_bags.py OUTDIR
       write_test_bags.py --big SECONDS OUTDIR   (throughput bags, see write_big)

Writes, under OUTDIR, the same message series into several rosbag2 bags:

  mcap_plain/     MCAP, uncompressed chunks
  mcap_zstd/      MCAP, zstd chunk compression (rosbags' storage compression)
  mcap_lz4/       MCAP, lz4 chunk compression (rosbags' MCAP writer with its
                  chunk compressor swapped for lz4.frame; rosbags itself only
                  offers zstd)
  sqlite3/        sqlite3 .db3
  split_mcap/     MCAP split into two files (split_mcap_0.mcap, _1.mcap)
  split_sqlite3/  sqlite3 split into two files (split_sqlite3_0.db3, _1.db3)

Chunks are closed every 64 KiB (rosbags closes at 1 MiB) so that the small
test bags have many chunks, and messages are written in "receive order"
(log time plus jitter), so log times are not monotonic in the file and chunk
time ranges overlap, as in real recordings.

A split bag is what rosbag2 writes with --max-bag-size / --max-bag-duration:
one directory holding `<dir>_0.<ext>`, `<dir>_1.<ext>`, ... (Humble/Jazzy
naming; rosbag2 on rolling names them `<k>_<prefix>_<timestamp>.<ext>`, and
readers take the names from metadata.yaml only) and one metadata.yaml whose
`relative_file_paths` and `files` list every part, with bag-wide
starting_time / duration / message_count and per-topic counts summed over
the parts; every part registers every topic (rosbag2's SequentialWriter
re-creates all topics in the new file on split). Each part is written by a rosbags Writer (which names its
file `<writer dir>.<ext>`), the parts are moved into the bag directory and
the metadata is merged; the result is then read back with rosbags' own
Reader as a check.

OUTDIR/expected.json holds the exact values written: per message the topic,
type, log time, write position, the serialized CDR bytes (hex) and the
decoded fields; per bag its storage, files and which messages went into
which file.
"""

from __future__ import annotations

import json
import random
import shutil
import struct
import sys
from pathlib import Path

import lz4.frame
import numpy as np
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import Stores
from ruamel.yaml import YAML

import bag_types

CHUNK_BYTES = 64 * 1024
T0_NS = 1_700_000_000_000_000_000 + 123_456_789

TOPICS = {
    "/camera/image_raw/compressed": "sensor_msgs/msg/CompressedImage",
    "/camera/image_raw": "sensor_msgs/msg/Image",
    "/pose": "geometry_msgs/msg/PoseStamped",
    "/pacmod/can_tx": "can_msgs/msg/Frame",
    "/steering_angle": "std_msgs/msg/Float64",
}


def make_typestore():
    return bag_types.typestore(Stores.ROS2_JAZZY)


def f64_bits(v: float) -> int:
    """The IEEE 754 bits of a float, so the Rust side can compare exactly."""
    return struct.unpack("<Q", struct.pack("<d", v))[0]


def time_fields(ns: int) -> dict:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def make_series(ts, rng: random.Random) -> list[dict]:
    """The message series: dicts with topic, type, log_time_ns, fields, cdr."""
    out = []

    def header(stamp_ns: int, frame_id: str):
        return bag_types.header(ts, stamp_ns, frame_id), {
            "stamp": time_fields(stamp_ns),
            "frame_id": frame_id,
        }

    def add(topic, log_ns, msg, fields):
        typ = TOPICS[topic]
        cdr = bytes(ts.serialize_cdr(msg, typ))
        out.append(
            {"topic": topic, "type": typ, "log_time_ns": log_ns, "fields": fields, "cdr": cdr.hex()}
        )

    duration_ns = 2_000_000_000
    # 30 Hz JPEG-like compressed frames (random bytes between SOI and EOI markers).
    CI = ts.types["sensor_msgs/msg/CompressedImage"]
    for i in range(60):
        stamp = T0_NS + i * 33_333_333
        log = stamp + 4_000_000 + rng.randrange(0, 3_000_000)
        body = bytes(rng.getrandbits(8) for _ in range(rng.randrange(2_000, 9_000)))
        data = b"\xff\xd8\xff\xe0" + body + b"\xff\xd9"
        h, hf = header(stamp, "camera")
        msg = CI(header=h, format="jpeg", data=np.frombuffer(data, dtype=np.uint8))
        add("/camera/image_raw/compressed", log, msg, {"header": hf, "format": "jpeg", "data": data.hex()})
    # 10 Hz raw rgb8 frames, 40x30 with 8 bytes of row padding (step 128).
    IM = ts.types["sensor_msgs/msg/Image"]
    width, height, step = 40, 30, 40 * 3 + 8
    for i in range(20):
        stamp = T0_NS + i * 100_000_000 + 1_000_000
        log = stamp + 6_000_000
        data = bytes(rng.getrandbits(8) for _ in range(step * height))
        h, hf = header(stamp, "camera")
        msg = IM(
            header=h,
            height=height,
            width=width,
            encoding="rgb8",
            is_bigendian=0,
            step=step,
            data=np.frombuffer(data, dtype=np.uint8),
        )
        add(
            "/camera/image_raw",
            log,
            msg,
            {
                "header": hf,
                "height": height,
                "width": width,
                "encoding": "rgb8",
                "is_bigendian": 0,
                "step": step,
                "data": data.hex(),
            },
        )
    # 50 Hz poses.
    PS = ts.types["geometry_msgs/msg/PoseStamped"]
    P = ts.types["geometry_msgs/msg/Pose"]
    PT = ts.types["geometry_msgs/msg/Point"]
    Q = ts.types["geometry_msgs/msg/Quaternion"]
    for i in range(100):
        stamp = T0_NS + i * 20_000_000
        log = stamp + rng.randrange(0, 2_000_000)
        x, y, z = rng.uniform(-500, 500), rng.uniform(-500, 500), rng.uniform(-5, 5)
        yaw = rng.uniform(-3.1, 3.1)
        q = (0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2)))
        h, hf = header(stamp, "map")
        msg = PS(header=h, pose=P(position=PT(x=x, y=y, z=z), orientation=Q(x=q[0], y=q[1], z=q[2], w=q[3])))
        add(
            "/pose",
            log,
            msg,
            {
                "header": hf,
                "position_bits": [f64_bits(v) for v in (x, y, z)],
                "orientation_bits": [f64_bits(v) for v in q],
            },
        )
    # 100 Hz raw CAN frames from PACMod: standard ids, one extended id, short dlc.
    FR = ts.types["can_msgs/msg/Frame"]
    ids = [(0x22C, False), (0x221, False), (0x18FEF100, True), (0x12C, False)]
    for i in range(200):
        stamp = T0_NS + i * 10_000_000
        log = stamp + rng.randrange(0, 500_000)
        can_id, ext = ids[i % len(ids)]
        dlc = 8 if i % 5 else 3
        payload = [rng.getrandbits(8) if k < dlc else 0 for k in range(8)]
        h, hf = header(stamp, "pacmod")
        msg = FR(
            header=h,
            id=can_id,
            is_rtr=False,
            is_extended=ext,
            is_error=False,
            dlc=dlc,
            data=np.array(payload, dtype=np.uint8),
        )
        add(
            "/pacmod/can_tx",
            log,
            msg,
            {"header": hf, "id": can_id, "is_rtr": False, "is_extended": ext, "is_error": False, "dlc": dlc, "data": payload},
        )
    # 50 Hz steering-wheel angle; two messages share a log time with a pose
    # on purpose (ties are ordered by write order).
    F64 = ts.types["std_msgs/msg/Float64"]
    for i in range(100):
        log = T0_NS + i * 20_000_000 + 250_000
        value = rng.uniform(-8.0, 8.0)
        add("/steering_angle", log, F64(data=value), {"data_bits": f64_bits(value)})
    pose_logs = [m["log_time_ns"] for m in out if m["topic"] == "/pose"]
    steer = [m for m in out if m["topic"] == "/steering_angle"]
    steer[10]["log_time_ns"] = pose_logs[10]
    steer[50]["log_time_ns"] = pose_logs[50]

    # Receive order: log time plus jitter; the bag gets them in this order.
    keyed = [(m["log_time_ns"] + rng.randrange(0, 8_000_000), k, m) for k, m in enumerate(out)]
    keyed.sort(key=lambda e: (e[0], e[1]))
    series = [m for _, _, m in keyed]
    for pos, m in enumerate(series):
        m["write_index"] = pos
    assert max(m["log_time_ns"] for m in series) - T0_NS < duration_ns + 50_000_000
    return series


class _ChunkedMcap(McapWriter):
    """rosbags' MCAP storage writer with small chunks and a chosen codec."""

    codec = ""

    def __init__(self, path, compression):
        super().__init__(path, compression)
        if self.codec == "lz4":
            self.compression = "lz4"
            self.compressor = lz4.frame.compress

    def write(self, connection, timestamp, data):
        super().write(connection, timestamp, data)
        if self.chunk.bio.tell() > CHUNK_BYTES:
            self.close_chunk()


def _writer_class(codec: str):
    storage = type("Mcap_" + (codec or "plain"), (_ChunkedMcap,), {"codec": codec})

    class W(Writer):
        STORAGE_PLUGINS = {StoragePlugin.SQLITE3: Writer.STORAGE_PLUGINS[StoragePlugin.SQLITE3], StoragePlugin.MCAP: storage}

    return W


def write_part(path: Path, storage: str, codec: str, ts, messages: list[dict]) -> None:
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = _writer_class(codec)(path, version=9, storage_plugin=plugin)
    if codec in ("zstd", "lz4"):
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        conns = {topic: writer.add_connection(topic, typ, typestore=ts) for topic, typ in TOPICS.items()}
        for m in messages:
            writer.write(conns[m["topic"]], m["log_time_ns"], bytes.fromhex(m["cdr"]))


def load_yaml(path: Path):
    return YAML(typ="safe").load(path.read_text())


def write_split(bagdir: Path, storage: str, ts, series: list[dict], tmp: Path) -> list[list[int]]:
    ext = "mcap" if storage == "mcap" else "db3"
    half = len(series) // 2
    parts = [series[:half], series[half:]]
    # One message arrives late, after the split: the parts overlap in log
    # time, so a reader must merge them rather than concatenate.
    late = next(m for m in reversed(parts[0][:-20]) if m["topic"] == "/camera/image_raw/compressed")
    parts[0].remove(late)
    parts[1].insert(0, late)
    infos = []
    for k, part in enumerate(parts):
        pdir = tmp / f"{bagdir.name}_{k}"
        write_part(pdir, storage, "", ts, part)
        infos.append(load_yaml(pdir / "metadata.yaml")["rosbag2_bagfile_information"])
    bagdir.mkdir()
    for k in range(len(parts)):
        name = f"{bagdir.name}_{k}.{ext}"
        shutil.move(str(tmp / f"{bagdir.name}_{k}" / name), str(bagdir / name))
    start = min(i["starting_time"]["nanoseconds_since_epoch"] for i in infos)
    end = max(i["starting_time"]["nanoseconds_since_epoch"] + i["duration"]["nanoseconds"] for i in infos)
    merged = dict(infos[0])
    merged["relative_file_paths"] = [p for i in infos for p in i["relative_file_paths"]]
    merged["files"] = [f for i in infos for f in i["files"]]
    merged["starting_time"] = {"nanoseconds_since_epoch": start}
    merged["duration"] = {"nanoseconds": end - start}
    merged["message_count"] = sum(i["message_count"] for i in infos)
    topics = []
    for t in infos[0]["topics_with_message_count"]:
        name = t["topic_metadata"]["name"]
        count = sum(
            u["message_count"] for i in infos for u in i["topics_with_message_count"] if u["topic_metadata"]["name"] == name
        )
        topics.append({"topic_metadata": t["topic_metadata"], "message_count": count})
    merged["topics_with_message_count"] = topics
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    with (bagdir / "metadata.yaml").open("w") as f:
        yaml.dump({"rosbag2_bagfile_information": merged}, f)
    # Check with rosbags' own reader that the merged bag is a valid split bag.
    with Reader(bagdir) as reader:
        got = [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]
        assert len(got) == len(series), (len(got), len(series))
        assert sorted(got) == sorted((m["topic"], m["log_time_ns"], bytes.fromhex(m["cdr"])) for m in series)
    return [[m["write_index"] for m in p] for p in parts]


def write_big(out: Path, seconds: int) -> None:
    """Throughput bags: 30 Hz 1920x1208-sized JPEG payloads (400 KB of
    incompressible bytes, like real JPEG), 100 Hz CAN, 50 Hz pose, in MCAP
    (plain and zstd) and sqlite3."""
    ts = make_typestore()
    CI = ts.types["sensor_msgs/msg/CompressedImage"]
    FR = ts.types["can_msgs/msg/Frame"]
    rng = np.random.default_rng(7)
    msgs = []
    for i in range(seconds * 30):
        t = T0_NS + i * 33_333_333
        h = bag_types.header(ts, t, "camera")
        data = rng.integers(0, 256, 400_000, dtype=np.uint8)
        msgs.append((t, "/camera/image_raw/compressed", ts.serialize_cdr(CI(header=h, format="jpeg", data=data), TOPICS["/camera/image_raw/compressed"])))
    for i in range(seconds * 100):
        t = T0_NS + i * 10_000_000
        h = bag_types.header(ts, t, "pacmod")
        m = FR(header=h, id=0x22C, is_rtr=False, is_extended=False, is_error=False, dlc=8, data=np.zeros(8, dtype=np.uint8))
        msgs.append((t, "/pacmod/can_tx", ts.serialize_cdr(m, TOPICS["/pacmod/can_tx"])))
    msgs.sort(key=lambda m: m[0])
    for name, storage, codec in [("big_mcap", "mcap", ""), ("big_mcap_zstd", "mcap", "zstd"), ("big_sqlite3", "sqlite3", "")]:
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(out / name, version=9, storage_plugin=plugin)
        if codec:
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        with writer:
            conns = {t: writer.add_connection(t, TOPICS[t], typestore=ts) for t in ("/camera/image_raw/compressed", "/pacmod/can_tx")}
            for t, topic, data in msgs:
                writer.write(conns[topic], t, data)


def main() -> int:
    if len(sys.argv) == 4 and sys.argv[1] == "--big":
        write_big(Path(sys.argv[3]), int(sys.argv[2]))
        return 0
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    ts = make_typestore()
    series = make_series(ts, random.Random(20261201))
    tmp = out / "_parts"
    tmp.mkdir(exist_ok=True)
    bags = {}
    all_idx = [m["write_index"] for m in series]
    for name, storage, codec in [
        ("mcap_plain", "mcap", ""),
        ("mcap_zstd", "mcap", "zstd"),
        ("mcap_lz4", "mcap", "lz4"),
        ("sqlite3", "sqlite3", ""),
    ]:
        write_part(out / name, storage, codec, ts, series)
        ext = "mcap" if storage == "mcap" else "db3"
        bags[name] = {"storage": storage, "compression": codec, "files": [f"{name}.{ext}"], "file_messages": [all_idx]}
    for name, storage in [("split_mcap", "mcap"), ("split_sqlite3", "sqlite3")]:
        parts = write_split(out / name, storage, ts, series, tmp)
        ext = "mcap" if storage == "mcap" else "db3"
        bags[name] = {
            "storage": storage,
            "compression": "",
            "files": [f"{name}_{k}.{ext}" for k in range(len(parts))],
            "file_messages": parts,
        }
    shutil.rmtree(tmp)
    expected = {"topics": TOPICS, "messages": series, "bags": bags}
    (out / "expected.json").write_text(json.dumps(expected))
    return 0


if __name__ == "__main__":
    sys.exit(main())
