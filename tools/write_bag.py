#!/usr/bin/env python3
"""Write rosbag2 recordings from a spec, with the PyPI `rosbags` package.

Usage: write_bag.py SPEC OUT [--report REPORT.json]

The one bag writer of the project: the tests (tests/bag_read.rs,
tests/replay_engine.rs, tests/speed_extract.rs), the demo recording
(scripts/make-demo.sh, from the spec `e2e-steer synth demo` writes) and the
throughput bags (tools/bag_specs/throughput.yaml) are all written by it, so
e2e-steer's reader is tested against files written by an independent
rosbag2 writer. SPEC is JSON (.json) or YAML (.yaml, .yml); file paths in it
are relative to its folder. Without `bags`, OUT is the bag directory and
must not exist; with `bags`, OUT is a folder (created if needed) that gets
one bag directory per entry. Every bag is read back with rosbags' Reader
and compared with what was written. The same spec gives the same bytes.

SPEC (every key but `messages` optional; unknown keys are errors):

  description: text                 ignored
  typestore: humble                 rosbags typestore Stores.ROS2_<NAME> (humble,
                                    jazzy, ...); can_msgs/msg/Frame (ros2_socketcan)
                                    is registered on top
  dbc: path                         DBC file for CAN frames given by signal (cantools)
  seed: 0                           seed of the numpy generator behind `random` payloads
  order: as_given                   as_given: messages are written in the order
                                    listed (receive order); log_time: stable sort
                                    by log_ns first
  # the bag settings, defaults of every entry of `bags`:
  storage: mcap                     mcap | sqlite3
  compression: none                 MCAP chunk compression: none | zstd | lz4
                                    (lz4: rosbags' MCAP writer with its chunk
                                    compressor swapped for lz4.frame)
  chunk_bytes: N                    MCAP: close a chunk once it holds more than N
                                    bytes (at most rosbags' 1 MiB, its default);
                                    ignored by sqlite3 bags
  version: 9                        rosbag2 metadata version, 8 or 9
  split: false                      true: one storage file per message `part`
                                    (<bag>_<k>.<ext>, as rosbag2 names a split bag
                                    on Humble/Jazzy) and one merged metadata.yaml;
                                    every file registers every topic
  exclude_topics: [name, ...]       topics left out of the bag
  topics:                           registered in this order, before any message;
    - name: /camera/image/compressed  topics only named by messages follow, in order
      type: sensor_msgs/msg/CompressedImage  of first use (every topic is in every
      qos: [{reliability: best_effort, depth: 5}]   file, with or without messages)
  messages: [message, ...]          see below
  bags:                             several bags of the same messages: OUT/<name>/
    name: {storage: sqlite3, ...}   the bag settings above, over the top-level ones

QoS profile keys (offered_qos_profiles, as rosbag2 records them): history
(keep_last | keep_all | system_default | unknown, default unknown), depth (0),
reliability (reliable | best_effort | system_default, default reliable),
durability (volatile | transient_local | system_default, default volatile),
liveliness (automatic, ...), deadline, lifespan, liveliness_lease_duration
({sec, nsec}, default 0), avoid_ros_namespace_conventions (false).

A message: `topic`, `log_ns` (receive time), `type` (unless the topic is
listed in `topics`), `part` (file index in split bags, default 0; ignored by
the others), `repeat: {count: N, period_ns: P}` (N copies, the k-th with
log_ns and stamp_ns advanced by k * P), and the fields of its type. Messages
with a header take `stamp_ns` (default: log_ns) and `frame_id` (default
shown per type). Byte payloads come from exactly one of `file` (a path),
`hex` (a hex string) or `random` (that many bytes from the seeded generator).

  sensor_msgs/msg/CompressedImage   frame_id camera; format (jpeg); payload
  sensor_msgs/msg/Image             frame_id camera; width, height, encoding,
                                    step (default width x bytes per pixel),
                                    is_bigendian (0); payload, of step x height
                                    bytes; a .jpg/.jpeg/.png `file` is decoded
                                    by OpenCV to bgr8 pixels (encoding bgr8)
  can_msgs/msg/Frame                frame_id pacmod; id, data (up to 8 bytes,
                                    zero-padded to 8), dlc (default len(data)),
                                    extended, rtr, error (false); or, instead
                                    of id and data, dbc: {message: NAME,
                                    signals: {SIGNAL: value}}, encoded by
                                    cantools from `dbc` (signals not named are
                                    0; id, dlc and extended from the DBC)
  geometry_msgs/msg/PoseStamped     frame_id map; x, y, z (0); yaw (rad: the
                                    quaternion (0, 0, sin(yaw/2), cos(yaw/2)),
                                    numpy) or orientation [x, y, z, w]
                                    (default 0, 0, 0, 1)
  std_msgs/msg/Float64              data

REPORT (--report): JSON of what was written, for tests to compare with:
  {"messages": [{"topic", "type", "log_ns", "cdr": hex}, ...]   in write order
   "bags": {name: {"storage", "compression" ("" | "zstd" | "lz4", as the MCAP
            chunks record it), "files": [file, ...], "file_messages": [[index
            into messages, in write order], ...]}}}   (name "." without `bags`)
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
import tempfile
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from ruamel.yaml import YAML

CAN_FRAME_MSG = """std_msgs/Header header
uint32 id
bool is_rtr
bool is_extended
bool is_error
uint8 dlc
uint8[8] data
"""

TOP_KEYS = {"description", "typestore", "dbc", "seed", "order", "topics", "messages", "bags"}
BAG_KEYS = {"storage", "compression", "chunk_bytes", "version", "split", "exclude_topics"}
BAG_DEFAULTS = {"storage": "mcap", "compression": "none", "chunk_bytes": None, "version": 9, "split": False,
                "exclude_topics": []}
MESSAGE_KEYS = {"topic", "type", "log_ns", "part", "repeat"}
HEADER_KEYS = {"stamp_ns", "frame_id"}
PAYLOAD_KEYS = {"file", "hex", "random"}
MCAP_CHUNK_LIMIT = 2**20  # rosbags closes MCAP chunks above 1 MiB
BYTES_PER_PIXEL = {"mono8": 1, "8UC1": 1, "mono16": 2, "16UC1": 2, "rgb8": 3, "bgr8": 3, "8UC3": 3,
                   "rgba8": 4, "bgra8": 4, "8UC4": 4}
IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png"}


class SpecError(Exception):
    """A spec that cannot be written, with where in the spec."""


def check_keys(where: str, d, allowed: set[str], required: tuple[str, ...] = ()) -> None:
    if not isinstance(d, dict):
        raise SpecError(f"{where}: expected a mapping, got {d!r}")
    missing = [k for k in required if k not in d]
    if missing:
        raise SpecError(f"{where}: missing {', '.join(missing)}")
    unknown = sorted(set(d) - allowed - set(required))
    if unknown:
        raise SpecError(f"{where}: unknown key(s) {', '.join(unknown)} (allowed: {', '.join(sorted(allowed | set(required)))})")


def load_spec(path: Path) -> dict:
    text = path.read_text()
    if path.suffix in (".yaml", ".yml"):
        return YAML(typ="safe").load(text)
    return json.loads(text)


@dataclass
class Built:
    """One message, serialized once and written into every bag."""

    topic: str
    msgtype: str
    log_ns: int
    part: int
    cdr: bytes


class Builder:
    """Turns the spec's messages into CDR bytes with the typestore."""

    def __init__(self, spec: dict, root: Path):
        name = spec.get("typestore", "humble")
        store = getattr(Stores, f"ROS2_{str(name).upper()}", None)
        if store is None:
            raise SpecError(f"typestore: unknown {name!r} (rosbags has {', '.join(s.name for s in Stores)})")
        self.ts = get_typestore(store)
        self.ts.register(get_types_from_msg(CAN_FRAME_MSG, "can_msgs/msg/Frame"))
        self.root = root
        self.rng = np.random.default_rng(int(spec.get("seed", 0)))
        self.dbc_path = spec.get("dbc")
        self._dbc = None
        self.types = self.ts.types
        self.build_fns = {
            "sensor_msgs/msg/CompressedImage": self.compressed_image,
            "sensor_msgs/msg/Image": self.image,
            "can_msgs/msg/Frame": self.can_frame,
            "geometry_msgs/msg/PoseStamped": self.pose,
            "std_msgs/msg/Float64": self.float64,
        }

    def dbc(self):
        if self._dbc is None:
            if self.dbc_path is None:
                raise SpecError("a CAN frame given by `dbc` needs the spec's `dbc` file")
            import cantools

            self._dbc = cantools.database.load_file(str(self.root / self.dbc_path), strict=True)
        return self._dbc

    def header(self, m: dict, frame_id: str):
        ns = int(m.get("stamp_ns", m["log_ns"]))
        T = self.types["builtin_interfaces/msg/Time"]
        H = self.types["std_msgs/msg/Header"]
        return H(stamp=T(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id=m.get("frame_id", frame_id))

    def payload(self, where: str, m: dict) -> bytes:
        given = [k for k in PAYLOAD_KEYS if k in m]
        if len(given) != 1:
            raise SpecError(f"{where}: give exactly one of file, hex, random")
        if "file" in m:
            try:
                return (self.root / m["file"]).read_bytes()
            except OSError as e:
                raise SpecError(f"{where}: {e}") from None
        if "hex" in m:
            return bytes.fromhex(m["hex"])
        return self.rng.integers(0, 256, int(m["random"]), dtype=np.uint8).tobytes()

    def compressed_image(self, where: str, m: dict):
        check_keys(where, m, MESSAGE_KEYS | HEADER_KEYS | PAYLOAD_KEYS | {"format"})
        data = np.frombuffer(self.payload(where, m), dtype=np.uint8)
        cls = self.types["sensor_msgs/msg/CompressedImage"]
        return cls(header=self.header(m, "camera"), format=m.get("format", "jpeg"), data=data)

    def image(self, where: str, m: dict):
        check_keys(where, m, MESSAGE_KEYS | HEADER_KEYS | PAYLOAD_KEYS | {"step", "is_bigendian"},
                   ("width", "height", "encoding"))
        width, height, encoding = int(m["width"]), int(m["height"]), m["encoding"]
        if "step" in m:
            step = int(m["step"])
        elif encoding in BYTES_PER_PIXEL:
            step = width * BYTES_PER_PIXEL[encoding]
        else:
            raise SpecError(f"{where}: encoding {encoding!r} needs an explicit step")
        if "file" in m and Path(m["file"]).suffix.lower() in IMAGE_SUFFIXES:
            import cv2  # decoded as OpenCV does: BGR

            pixels = cv2.imdecode(np.fromfile(self.root / m["file"], dtype=np.uint8), cv2.IMREAD_COLOR)
            if pixels is None or pixels.shape != (height, width, 3) or encoding != "bgr8":
                got = None if pixels is None else pixels.shape
                raise SpecError(f"{where}: {m['file']} decodes to {got}, the spec says {height}x{width} {encoding}"
                                " (a decoded file is bgr8)")
            data = pixels.reshape(-1)
        else:
            data = np.frombuffer(self.payload(where, m), dtype=np.uint8)
        if data.size != step * height:
            raise SpecError(f"{where}: {data.size} bytes of pixels, step x height is {step * height}")
        cls = self.types["sensor_msgs/msg/Image"]
        return cls(header=self.header(m, "camera"), height=height, width=width, encoding=encoding,
                   is_bigendian=int(m.get("is_bigendian", 0)), step=step, data=data)

    def can_frame(self, where: str, m: dict):
        flags = {"dlc", "extended", "rtr", "error"}
        if "dbc" in m:
            check_keys(where, m, MESSAGE_KEYS | HEADER_KEYS | flags | {"dbc", "id"})
            check_keys(f"{where} dbc", m["dbc"], {"signals"}, ("message",))
            try:
                msg = self.dbc().get_message_by_name(m["dbc"]["message"])
            except KeyError:
                raise SpecError(f"{where}: no message {m['dbc']['message']!r} in {self.dbc_path}") from None
            signals = {s.name: 0 for s in msg.signals}
            unknown = sorted(set(m["dbc"].get("signals", {})) - set(signals))
            if unknown:
                raise SpecError(f"{where}: {msg.name} has no signal(s) {', '.join(unknown)}")
            signals.update(m["dbc"].get("signals", {}))
            try:
                payload = list(msg.encode(signals))
            except Exception as e:  # cantools' EncodeError and range errors
                raise SpecError(f"{where}: cantools cannot encode {msg.name} {signals}: {e}") from None
            can_id, extended = int(m.get("id", msg.frame_id)), bool(m.get("extended", msg.is_extended_frame))
        else:
            check_keys(where, m, MESSAGE_KEYS | HEADER_KEYS | flags, ("id", "data"))
            payload = [int(b) for b in m["data"]]
            can_id, extended = int(m["id"]), bool(m.get("extended", False))
        if len(payload) > 8 or any(not 0 <= b <= 255 for b in payload):
            raise SpecError(f"{where}: data must be at most 8 bytes 0..255, got {payload}")
        data = np.zeros(8, dtype=np.uint8)
        data[: len(payload)] = payload
        cls = self.types["can_msgs/msg/Frame"]
        return cls(header=self.header(m, "pacmod"), id=can_id, is_rtr=bool(m.get("rtr", False)),
                   is_extended=extended, is_error=bool(m.get("error", False)),
                   dlc=int(m.get("dlc", len(payload))), data=data)

    def pose(self, where: str, m: dict):
        check_keys(where, m, MESSAGE_KEYS | HEADER_KEYS | {"z", "yaw", "orientation"}, ("x", "y"))
        if "yaw" in m and "orientation" in m:
            raise SpecError(f"{where}: give yaw or orientation, not both")
        if "yaw" in m:
            yaw = float(m["yaw"])
            q = (0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2)))
        else:
            q = tuple(float(v) for v in m.get("orientation", (0.0, 0.0, 0.0, 1.0)))
            if len(q) != 4:
                raise SpecError(f"{where}: orientation is [x, y, z, w]")
        P, PT, Q = (self.types[k] for k in ("geometry_msgs/msg/Pose", "geometry_msgs/msg/Point",
                                            "geometry_msgs/msg/Quaternion"))
        pose = P(position=PT(x=float(m["x"]), y=float(m["y"]), z=float(m.get("z", 0.0))),
                 orientation=Q(x=q[0], y=q[1], z=q[2], w=q[3]))
        return self.types["geometry_msgs/msg/PoseStamped"](header=self.header(m, "map"), pose=pose)

    def float64(self, where: str, m: dict):
        check_keys(where, m, MESSAGE_KEYS, ("data",))
        return self.types["std_msgs/msg/Float64"](data=float(m["data"]))

    def build(self, where: str, m: dict, msgtype: str) -> Built:
        fn = self.build_fns.get(msgtype)
        if fn is None:
            raise SpecError(f"{where}: unsupported type {msgtype} (supported: {', '.join(self.build_fns)})")
        msg = fn(where, m)
        cdr = bytes(self.ts.serialize_cdr(msg, msgtype))
        return Built(m["topic"], msgtype, int(m["log_ns"]), int(m.get("part", 0)), cdr)


def expand(messages) -> list[tuple[str, dict]]:
    """The messages with `repeat` unrolled, each with where it came from."""
    if not isinstance(messages, list):
        raise SpecError("messages: expected a list")
    out = []
    for i, m in enumerate(messages):
        where = f"messages[{i}]"
        if not isinstance(m, dict) or "topic" not in m or "log_ns" not in m:
            raise SpecError(f"{where}: expected a mapping with topic and log_ns, got {m!r}")
        if "repeat" not in m:
            out.append((where, m))
            continue
        check_keys(f"{where} repeat", m["repeat"], set(), ("count", "period_ns"))
        count, period = int(m["repeat"]["count"]), int(m["repeat"]["period_ns"])
        base = {k: v for k, v in m.items() if k != "repeat"}
        for k in range(count):
            c = dict(base, log_ns=int(base["log_ns"]) + k * period)
            if "stamp_ns" in base:
                c["stamp_ns"] = int(base["stamp_ns"]) + k * period
            out.append((f"{where} repeat {k}", c))
    return out


def parse_qos(where: str, profiles) -> list[Qos]:
    if isinstance(profiles, dict):
        profiles = [profiles]
    out = []
    for k, p in enumerate(profiles):
        w = f"{where}[{k}]"
        check_keys(w, p, {"history", "depth", "reliability", "durability", "liveliness", "deadline", "lifespan",
                          "liveliness_lease_duration", "avoid_ros_namespace_conventions"})

        def enum(cls, key, default):
            name = str(p.get(key, default)).upper()
            if name not in cls.__members__:
                raise SpecError(f"{w}: {key} {p[key]!r} is not one of {', '.join(cls.__members__).lower()}")
            return cls[name]

        def dur(key):
            d = p.get(key, {"sec": 0, "nsec": 0})
            check_keys(f"{w} {key}", d, set(), ("sec", "nsec"))
            return QosTime(int(d["sec"]), int(d["nsec"]))

        out.append(Qos(enum(QosHistory, "history", "unknown"), int(p.get("depth", 0)),
                       enum(QosReliability, "reliability", "reliable"), enum(QosDurability, "durability", "volatile"),
                       dur("deadline"), dur("lifespan"), enum(QosLiveliness, "liveliness", "automatic"),
                       dur("liveliness_lease_duration"), bool(p.get("avoid_ros_namespace_conventions", False))))
    return out


@dataclass
class Topic:
    name: str
    msgtype: str
    qos: list[Qos]


def resolve_topics(spec: dict, expanded: list[tuple[str, dict]]) -> dict[str, Topic]:
    topics: dict[str, Topic] = {}
    for k, t in enumerate(spec.get("topics", [])):
        where = f"topics[{k}]"
        check_keys(where, t, {"qos"}, ("name", "type"))
        if t["name"] in topics:
            raise SpecError(f"{where}: {t['name']} listed twice")
        topics[t["name"]] = Topic(t["name"], t["type"], parse_qos(f"{where} qos", t.get("qos", [])))
    for where, m in expanded:
        known = topics.get(m["topic"])
        msgtype = m.get("type", known.msgtype if known else None)
        if msgtype is None:
            raise SpecError(f"{where}: no type for {m['topic']} (give `type` or list the topic in `topics`)")
        if known is None:
            topics[m["topic"]] = Topic(m["topic"], msgtype, [])
        elif known.msgtype != msgtype:
            raise SpecError(f"{where}: {m['topic']} is {known.msgtype}, this message says {msgtype}")
    return topics


def bag_settings(spec: dict) -> dict[str, dict]:
    """name -> settings; the name "." is OUT itself."""
    top = dict(BAG_DEFAULTS, **{k: spec[k] for k in BAG_KEYS if k in spec})
    if "bags" not in spec:
        bags = {".": top}
    else:
        if not isinstance(spec["bags"], dict) or not spec["bags"]:
            raise SpecError("bags: expected a mapping of bag names to settings")
        bags = {}
        for name, b in spec["bags"].items():
            check_keys(f"bags.{name}", b if b is not None else {}, BAG_KEYS)
            if not name or "/" in name or name.startswith("."):
                raise SpecError(f"bags: {name!r} is not a plain directory name")
            bags[name] = dict(top, **(b or {}))
    for name, s in bags.items():
        where = "spec" if name == "." else f"bags.{name}"
        if s["storage"] not in ("mcap", "sqlite3"):
            raise SpecError(f"{where}: storage {s['storage']!r} is not mcap or sqlite3")
        if s["compression"] not in ("none", "zstd", "lz4"):
            raise SpecError(f"{where}: compression {s['compression']!r} is not none, zstd or lz4")
        if s["storage"] != "mcap" and s["compression"] != "none":
            raise SpecError(f"{where}: compression applies to MCAP chunks only")
        if s["chunk_bytes"] is not None and not 0 < int(s["chunk_bytes"]) <= MCAP_CHUNK_LIMIT:
            raise SpecError(f"{where}: chunk_bytes must be in 1..{MCAP_CHUNK_LIMIT}")
        if s["version"] not in (8, 9):
            raise SpecError(f"{where}: version must be 8 or 9")
    return bags


def writer_class(settings: dict) -> type[Writer]:
    """rosbags' Writer, with an MCAP storage that closes chunks at chunk_bytes
    and compresses them with lz4 when asked (rosbags itself offers zstd only)."""
    codec, chunk_bytes = settings["compression"], settings["chunk_bytes"]
    if settings["storage"] != "mcap" or (codec != "lz4" and chunk_bytes is None):
        return Writer

    class Storage(McapWriter):
        def __init__(self, path, compression):
            super().__init__(path, compression)
            if codec == "lz4":
                import lz4.frame

                self.compression = "lz4"
                self.compressor = lz4.frame.compress

        def write(self, connection, timestamp, data):
            super().write(connection, timestamp, data)
            if chunk_bytes is not None and self.chunk.bio.tell() > chunk_bytes:
                self.close_chunk()

    class ChunkedWriter(Writer):
        STORAGE_PLUGINS = {StoragePlugin.SQLITE3: Writer.STORAGE_PLUGINS[StoragePlugin.SQLITE3],
                           StoragePlugin.MCAP: Storage}

    return ChunkedWriter


def write_storage(path: Path, settings: dict, ts, topics: list[Topic], msgs: list[Built]) -> None:
    """One rosbags Writer: a bag directory with one storage file."""
    plugin = StoragePlugin.MCAP if settings["storage"] == "mcap" else StoragePlugin.SQLITE3
    writer = writer_class(settings)(path, version=settings["version"], storage_plugin=plugin)
    if settings["compression"] != "none":
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        conns = {t.name: writer.add_connection(t.name, t.msgtype, typestore=ts, offered_qos_profiles=t.qos)
                 for t in topics}
        for m in msgs:
            writer.write(conns[m.topic], m.log_ns, m.cdr)


def load_yaml(path: Path):
    return YAML(typ="safe").load(path.read_text())


def write_split(bagdir: Path, settings: dict, ts, topics: list[Topic], msgs: list[Built]) -> list[list[int]]:
    """A split bag as rosbag2 writes it with --max-bag-size / --max-bag-duration:
    `<dir>_<k>.<ext>` files and one metadata.yaml whose relative_file_paths and
    files list every part, with bag-wide starting_time, duration and counts.
    Each part is written by a rosbags Writer, moved in, and the metadata merged."""
    ext = "mcap" if settings["storage"] == "mcap" else "db3"
    n_parts = max((m.part for m in msgs), default=0) + 1
    parts: list[list[int]] = [[i for i, m in enumerate(msgs) if m.part == k] for k in range(n_parts)]
    empty = [k for k, p in enumerate(parts) if not p]
    if empty:
        raise SpecError(f"{bagdir.name}: split part(s) {empty} have no messages")
    bagdir.parent.mkdir(parents=True, exist_ok=True)
    infos = []
    with tempfile.TemporaryDirectory(dir=bagdir.parent, prefix=f".{bagdir.name}-parts-") as tmp:
        for k, part in enumerate(parts):
            pdir = Path(tmp) / f"{bagdir.name}_{k}"
            write_storage(pdir, settings, ts, topics, [msgs[i] for i in part])
            infos.append(load_yaml(pdir / "metadata.yaml")["rosbag2_bagfile_information"])
        bagdir.mkdir()
        for k in range(n_parts):
            name = f"{bagdir.name}_{k}.{ext}"
            shutil.move(str(Path(tmp) / f"{bagdir.name}_{k}" / name), str(bagdir / name))
    start = min(i["starting_time"]["nanoseconds_since_epoch"] for i in infos)
    end = max(i["starting_time"]["nanoseconds_since_epoch"] + i["duration"]["nanoseconds"] for i in infos)
    merged = dict(infos[0])
    merged["relative_file_paths"] = [p for i in infos for p in i["relative_file_paths"]]
    merged["files"] = [f for i in infos for f in i["files"]]
    merged["starting_time"] = {"nanoseconds_since_epoch": start}
    merged["duration"] = {"nanoseconds": end - start}
    merged["message_count"] = sum(i["message_count"] for i in infos)
    merged["topics_with_message_count"] = [
        {
            "topic_metadata": t["topic_metadata"],
            "message_count": sum(u["message_count"] for i in infos for u in i["topics_with_message_count"]
                                 if u["topic_metadata"]["name"] == t["topic_metadata"]["name"]),
        }
        for t in infos[0]["topics_with_message_count"]
    ]
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    with (bagdir / "metadata.yaml").open("w") as f:
        yaml.dump({"rosbag2_bagfile_information": merged}, f)
    return parts


def digest(topic: str, log_ns: int, data) -> tuple[str, int, bytes]:
    return topic, log_ns, hashlib.blake2b(bytes(data), digest_size=16).digest()


def read_back(bagdir: Path, msgs: list[Built]) -> None:
    """rosbags' own Reader must give back every message written, no other."""
    with Reader(bagdir) as reader:
        got = Counter(digest(c.topic, t, d) for c, t, d in reader.messages())
    want = Counter(digest(m.topic, m.log_ns, m.cdr) for m in msgs)
    if got != want:
        raise SystemExit(f"{bagdir}: read back {sum(got.values())} messages, {len(got - want)} not written, "
                         f"{len(want - got)} missing of {sum(want.values())}")


def write(spec: dict, spec_dir: Path, out: Path) -> dict:
    check_keys("spec", spec, TOP_KEYS | BAG_KEYS, ("messages",))
    if spec.get("order", "as_given") not in ("as_given", "log_time"):
        raise SpecError(f"order: {spec['order']!r} is not as_given or log_time")
    builder = Builder(spec, spec_dir)
    expanded = expand(spec["messages"])
    topics = resolve_topics(spec, expanded)
    bags = bag_settings(spec)
    msgs = [builder.build(where, m, topics[m["topic"]].msgtype) for where, m in expanded]
    if spec.get("order") == "log_time":
        msgs.sort(key=lambda m: m.log_ns)
    report = {
        "messages": [{"topic": m.topic, "type": m.msgtype, "log_ns": m.log_ns, "cdr": m.cdr.hex()} for m in msgs],
        "bags": {},
    }
    for name, s in bags.items():
        bagdir = out if name == "." else out / name
        excluded = set(s["exclude_topics"])
        unknown = excluded - set(topics)
        if unknown:
            raise SpecError(f"bags.{name}: exclude_topics names no topic: {', '.join(sorted(unknown))}")
        kept = [i for i, m in enumerate(msgs) if m.topic not in excluded]
        bag_msgs = [msgs[i] for i in kept]
        bag_topics = [t for t in topics.values() if t.name not in excluded]
        ext = "mcap" if s["storage"] == "mcap" else "db3"
        if s["split"]:
            parts = write_split(bagdir, s, builder.ts, bag_topics, bag_msgs)
            files = [f"{bagdir.name}_{k}.{ext}" for k in range(len(parts))]
        else:
            write_storage(bagdir, s, builder.ts, bag_topics, bag_msgs)
            parts, files = [list(range(len(bag_msgs)))], [f"{bagdir.name}.{ext}"]
        read_back(bagdir, bag_msgs)
        report["bags"][name] = {
            "storage": s["storage"],
            "compression": "" if s["compression"] == "none" else s["compression"],
            "files": files,
            "file_messages": [[kept[i] for i in p] for p in parts],
        }
        size = sum(p.stat().st_size for p in bagdir.iterdir())
        counts = Counter(m.topic for m in bag_msgs)
        counts = {t.name: counts[t.name] for t in bag_topics}
        print(f"{bagdir}: {len(bag_msgs)} messages in {len(files)} file(s), {size / 1e6:.2f} MB, {counts}")
    return report


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                                 usage="write_bag.py SPEC OUT [--report REPORT.json]")
    ap.add_argument("spec", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--report", type=Path, help="write what was written (JSON) to this file")
    a = ap.parse_args(argv[1:])
    try:
        spec = load_spec(a.spec)
        report = write(spec, a.spec.parent, a.out)
    except SpecError as e:
        print(f"write_bag.py: {a.spec}: {e}", file=sys.stderr)
        return 2
    if a.report is not None:
        a.report.write_text(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
