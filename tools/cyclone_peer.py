#!/usr/bin/env python3
"""A ROS 2 peer on Eclipse Cyclone DDS (PyPI cyclonedds 11) for e2e-steer's
interoperability and integration tests. No ROS installation needed: the
message types are ``tools/ros2_types.py`` (real ROS 2 type names, ``rt/``
topics).

Run it only with DDS confined to loopback (the project's network rule), e.g.
``scripts/netns-run.sh tools/cyclone_peer.py ...`` (which also points
CYCLONEDDS_URI at ``tools/cyclonedds-lo.xml``). Without CYCLONEDDS_URI the
peer sets it to that file itself.

publish: camera frames (sensor_msgs/CompressedImage JPEG, from files or
  synthetic), poses (geometry_msgs/PoseStamped) and engage requests
  (std_msgs/Bool) at a rate, stamped with the wall clock:

    cyclone_peer.py publish --rate 30 --duration 10 --synthetic 1920x1208 \\
        --engage-at 1.0:true --stale-every 10 --stale-age-ms 300 \\
        --camera-stop-after 6 --manifest sent.jsonl

  With ``--stale-run N`` the last N frames of every ``--stale-every`` block
  are stale (a burst); ``--torque-at S:RAW`` publishes std_msgs/Float64 on
  ``/pacmod_sim/driver_torque`` (the simulated PACMod of
  ``e2e-steer run --sim-pacmod``) at S seconds. ``--hostile-at S:KIND:N``
  (fault matrix, issue 17) replaces the camera frames from S seconds on:
  ``bad_format`` N frames with format "bmp", ``truncated`` N frames cut to
  half, ``huge`` one N-MiB message (a JPEG SOI then zeros), and
  ``malformed_cdr`` adds N samples whose CDR cannot be a CompressedImage
  (a one-byte struct under the same type name, from a second participant).

subscribe: records /e2e_steer/steering_cmd, /diagnostics and
  /e2e_steer/interventions (plus --topic NAME=TYPE) as JSON lines
  ``{"topic", "recv_unix_ns", "msg"}``; prints ``READY`` when its readers
  exist:

    cyclone_peer.py subscribe --out got.jsonl --duration 20 \\
        --until /e2e_steer/steering_cmd=100
"""

import argparse
import zlib
import dataclasses
import json
import math
import os
import signal
import struct
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
os.environ.setdefault("CYCLONEDDS_URI", "file://" + os.path.join(HERE, "cyclonedds-lo.xml"))

from cyclonedds.core import Policy, Qos, ReadCondition, SampleState, ViewState, InstanceState, WaitSet  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.internal import InvalidSample  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

import ros2_types as R  # noqa: E402

SENSOR_QOS = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(1))
RELIABLE_QOS = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.Durability.Volatile,
                   Policy.History.KeepLast(100))
LATCHED_QOS = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.Durability.TransientLocal,
                  Policy.History.KeepLast(100))

DEFAULT_SUB_TOPICS = [
    ("/e2e_steer/steering_cmd", "e2e_steer_msgs/msg/SteeringCommand", RELIABLE_QOS),
    ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", RELIABLE_QOS),
    ("/e2e_steer/interventions", "e2e_steer_msgs/msg/Intervention", LATCHED_QOS),
]

_stop = False


def _on_signal(_sig, _frm):
    global _stop
    _stop = True


def say(text: str):
    """A status line on stdout; a closed pipe (reader gone) is not an error."""
    try:
        print(text, flush=True)
    except BrokenPipeError:
        pass


def f64_bits(v: float) -> int:
    return struct.unpack("<Q", struct.pack("<d", v))[0]


# ---------------------------------------------------------------- frames -----
def synthetic_frames(width: int, height: int, count: int, quality: int, noise: int = 0):
    """`count` distinct JPEG frames (BGR gradient, moving bar, frame number,
    plus uniform noise of +-`noise` levels: 8 gives a real scene's JPEG size,
    about 400 kB at 1920x1208, quality 90)."""
    import cv2
    import numpy as np

    ys, xs = np.mgrid[0:height, 0:width]
    frames = []
    for i in range(count):
        img = np.empty((height, width, 3), np.uint8)
        img[..., 0] = (xs * 255 // max(width - 1, 1) + 17 * i) % 256
        img[..., 1] = (ys * 255 // max(height - 1, 1)) % 256
        img[..., 2] = ((xs + ys) // 8 + 40 * i) % 256
        x0 = (i * width // max(count, 1)) % width
        img[:, x0:x0 + max(width // 40, 1)] = (255, 255, 255)
        cv2.putText(img, f"{i}", (width // 20, height // 2), cv2.FONT_HERSHEY_SIMPLEX,
                    max(height / 200, 0.5), (0, 0, 0), max(height // 120, 1))
        if noise > 0:
            rng = np.random.default_rng(i)
            img = np.clip(img.astype(np.int16) + rng.integers(-noise, noise + 1, img.shape), 0, 255).astype(np.uint8)
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
        if not ok:
            raise RuntimeError("cv2.imencode failed")
        frames.append(buf.tobytes())
    return frames


def load_frames(paths):
    frames = []
    for p in paths:
        if os.path.isdir(p):
            for name in sorted(os.listdir(p)):
                if name.lower().endswith((".jpg", ".jpeg")):
                    with open(os.path.join(p, name), "rb") as f:
                        frames.append(f.read())
        else:
            with open(p, "rb") as f:
                frames.append(f.read())
    if not frames:
        raise SystemExit(f"no JPEG frames found in {paths}")
    return frames


# ----------------------------------------------------------------- poses -----
class PoseSource:
    """Poses along a straight line, or cycling the rows of a CSV with columns
    position_x, position_y, yaw (the expert-trajectory layout)."""

    def __init__(self, start, speed_m_s, csv_path):
        self.rows = None
        if csv_path:
            import csv
            with open(csv_path, newline="") as f:
                self.rows = [(float(r["position_x"]), float(r["position_y"]), float(r["yaw"]))
                             for r in csv.DictReader(f)]
            if not self.rows:
                raise SystemExit(f"{csv_path}: no rows")
        self.x0, self.y0, self.yaw0 = start
        self.speed = speed_m_s

    def at(self, i: int, t_s: float):
        if self.rows is not None:
            return self.rows[i % len(self.rows)]
        d = self.speed * t_s
        return (self.x0 + d * math.cos(self.yaw0), self.y0 + d * math.sin(self.yaw0), self.yaw0)


def parse_events(specs, opt="--engage-at", with_token=False):
    """SECONDS:true|false, or with_token SECONDS:true|false[:TOKEN] -> (t, val[, token])."""
    out = []
    for s in specs or []:
        at, _, rest = s.partition(":")
        val, _, token = rest.partition(":") if with_token else (rest, "", "")
        if val.lower() not in ("true", "false", "1", "0"):
            want = "SECONDS:true|false[:TOKEN]" if with_token else "SECONDS:true|false"
            raise SystemExit(f"{opt} {s!r}: expected {want}")
        out.append((float(at), val.lower() in ("true", "1"), token))
    return sorted(out)


HOSTILE_KINDS = ("bad_format", "truncated", "huge", "malformed_cdr")


def parse_hostile(specs):
    out = []
    for s in specs or []:
        parts = s.split(":")
        if len(parts) != 3 or parts[1] not in HOSTILE_KINDS:
            raise SystemExit(f"--hostile-at {s!r}: expected SECONDS:{'|'.join(HOSTILE_KINDS)}:N")
        out.append((float(parts[0]), parts[1], int(parts[2])))
    return sorted(out)


@dataclasses.dataclass
class NotAnImage(R.IdlStruct, typename="sensor_msgs::msg::dds_::CompressedImage_"):
    """Same type name as CompressedImage, one byte of CDR: malformed for the node."""
    b: R.t.uint8 = 0


def parse_torque(specs):
    out = []
    for s in specs or []:
        at, _, val = s.partition(":")
        try:
            out.append((float(at), float(val)))
        except ValueError:
            raise SystemExit(f"--torque-at {s!r}: expected SECONDS:RAW")
    return sorted(out)


def wait_matched(writers, timeout_s):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not _stop:
        if all(len(w.get_matched_subscriptions()) > 0 for w in writers):
            return True
        time.sleep(0.01)
    return False


def cmd_publish(a):
    if a.images:
        frames = load_frames(a.images)
    else:
        w, _, h = a.synthetic.partition("x")
        frames = synthetic_frames(int(w), int(h), a.distinct_frames, a.jpeg_quality, a.noise)
    files = [None] * len(frames)
    if a.save_frames:
        os.makedirs(a.save_frames, exist_ok=True)
        for k, data in enumerate(frames):
            files[k] = os.path.join(a.save_frames, f"frame_{k:03d}.jpg")
            with open(files[k], "wb") as f:
                f.write(data)

    dp = DomainParticipant(a.domain)
    cam_w = DataWriter(dp, Topic(dp, R.topic_dds_name(a.camera_topic), R.CompressedImage), qos=SENSOR_QOS)
    pose_w = None
    if a.pose_topic:
        pose_w = DataWriter(dp, Topic(dp, R.topic_dds_name(a.pose_topic), R.PoseStamped), qos=SENSOR_QOS)
    engage_qos = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)),
                     Policy.Durability.Volatile, Policy.History.KeepLast(1))
    events = parse_events(a.engage_at)
    engage_w = None
    if events:
        engage_w = DataWriter(dp, Topic(dp, R.topic_dds_name(a.engage_topic), R.Bool), qos=engage_qos)
    # e2e_steer_msgs/EngageRequest (the node's io.engage_auth: token)
    requests = parse_events(a.engage_request_at, "--engage-request-at", with_token=True)
    request_w = None
    if requests:
        request_w = DataWriter(dp, Topic(dp, R.topic_dds_name(a.engage_request_topic),
                                         R.EngageRequest), qos=engage_qos)
    torques = parse_torque(a.torque_at)
    torque_w = None
    if torques:
        torque_w = DataWriter(dp, Topic(dp, R.topic_dds_name(a.torque_topic), R.Float64), qos=Qos(
            Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.Durability.Volatile,
            Policy.History.KeepLast(10)))
    hostile = parse_hostile(a.hostile_at)
    bad_w = None
    if any(k == "malformed_cdr" for _, k, _ in hostile):
        # a topic has one type per participant: the impostor needs its own
        dp_bad = DomainParticipant(a.domain)
        bad_w = DataWriter(dp_bad, Topic(dp_bad, R.topic_dds_name(a.camera_topic), NotAnImage), qos=SENSOR_QOS)
    hostile_now = None  # (kind, remaining)
    poses = PoseSource([float(v) for v in a.pose_start.split(",")], a.pose_speed, a.pose_csv)
    manifest = open(a.manifest, "w") if a.manifest else None

    if a.wait_subscribers > 0:
        writers = [cam_w] + [w for w in (pose_w, engage_w, request_w, torque_w) if w]
        if not wait_matched(writers, a.wait_subscribers):
            print(f"cyclone_peer: no subscriber matched within {a.wait_subscribers} s", file=sys.stderr)
            return 3
    say("READY")

    period = 1.0 / a.rate
    t0 = time.monotonic()
    i = 0
    sent = 0
    stale_sent = 0
    while not _stop:
        tick = t0 + i * period
        now_m = time.monotonic()
        if tick > now_m:
            time.sleep(tick - now_m)
        t_s = tick - t0
        if t_s >= a.duration or (a.count and i >= a.count):
            break
        while events and events[0][0] <= t_s:
            _, val, _ = events.pop(0)
            engage_w.write(R.Bool(data=val))
            if manifest:
                manifest.write(json.dumps({"topic": a.engage_topic, "t_s": t_s, "data": val,
                                           "send_unix_ns": time.time_ns()}) + "\n")
        while requests and requests[0][0] <= t_s:
            _, val, token = requests.pop(0)
            request_w.write(R.EngageRequest(engage=val, token=token, source="cyclone_peer"))
            if manifest:
                manifest.write(json.dumps({"topic": a.engage_request_topic, "t_s": t_s, "data": val,
                                           "token": token, "send_unix_ns": time.time_ns()}) + "\n")
        while torques and torques[0][0] <= t_s:
            _, raw = torques.pop(0)
            torque_w.write(R.Float64(data=raw))
            if manifest:
                manifest.write(json.dumps({"topic": a.torque_topic, "t_s": t_s, "data": raw,
                                           "send_unix_ns": time.time_ns()}) + "\n")
        now_ns = time.time_ns()
        if pose_w is not None:
            x, y, yaw = poses.at(i, t_s)
            q = R.Quaternion(0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
            msg = R.PoseStamped(R.Header(R.Time.from_ns(now_ns), a.pose_frame_id),
                                R.Pose(R.Point(x, y, 0.0), q))
            pose_w.write(msg)
            if manifest:
                manifest.write(json.dumps({
                    "topic": a.pose_topic, "i": i, "stamp_ns": now_ns, "frame_id": a.pose_frame_id,
                    "x": x, "y": y, "yaw": yaw, "qz": q.z, "qw": q.w,
                    "bits": [f64_bits(v) for v in (x, y, 0.0, q.x, q.y, q.z, q.w)]}) + "\n")
        while hostile and hostile[0][0] <= t_s:
            _, kind, n = hostile.pop(0)
            if manifest:
                manifest.write(json.dumps({"topic": "hostile", "kind": kind, "n": n, "t_s": t_s,
                                           "send_unix_ns": time.time_ns()}) + "\n")
            if kind == "malformed_cdr":
                for j in range(n):
                    bad_w.write(NotAnImage(b=j & 0xFF))
            elif kind == "huge":
                data = b"\xff\xd8" + bytes(n * 1024 * 1024 - 2)
                cam_w.write(R.CompressedImage(R.Header(R.Time.from_ns(now_ns), a.frame_id), "jpeg", data))
                i += 1
                continue
            else:
                hostile_now = [kind, n]
        if hostile_now is not None and hostile_now[1] > 0:
            k = i % len(frames)
            if hostile_now[0] == "bad_format":
                msg = R.CompressedImage(R.Header(R.Time.from_ns(now_ns), a.frame_id), "bmp", frames[k])
            else:
                msg = R.CompressedImage(R.Header(R.Time.from_ns(now_ns), a.frame_id), "jpeg",
                                        frames[k][:len(frames[k]) // 2])
            cam_w.write(msg)
            hostile_now[1] -= 1
            i += 1
            continue
        camera_on = a.camera_stop_after is None or t_s < a.camera_stop_after
        if camera_on:
            k = i % len(frames)
            stale = a.stale_every > 0 and i % a.stale_every >= a.stale_every - max(a.stale_run, 1)
            stamp_ns = now_ns - int(a.stale_age_ms * 1e6) if stale else now_ns
            msg = R.CompressedImage(R.Header(R.Time.from_ns(stamp_ns), a.frame_id), "jpeg", frames[k])
            cam_w.write(msg)
            sent += 1
            stale_sent += stale
            if manifest:
                manifest.write(json.dumps({
                    "topic": a.camera_topic, "i": i, "k": k, "stamp_ns": stamp_ns, "send_unix_ns": now_ns,
                    "stale": stale, "frame_id": a.frame_id, "len": len(frames[k]), "file": files[k]}) + "\n")
        i += 1
    if manifest:
        manifest.close()
    # Let reliable samples (engage) drain before the participant goes away.
    time.sleep(a.linger)
    say(json.dumps({"frames_sent": sent, "stale_sent": stale_sent, "ticks": i}))
    return 0


# ------------------------------------------------------------- subscribe -----
def to_jsonable(v, float_repr=False):
    if dataclasses.is_dataclass(v):
        return {f.name: to_jsonable(getattr(v, f.name), float_repr) for f in dataclasses.fields(v)}
    if isinstance(v, (bytes, bytearray)):
        if len(v) <= 8:  # a CAN payload: the bytes themselves
            return {"len": len(v), "crc32": zlib.crc32(v), "bytes": list(v)}
        return {"len": len(v), "crc32": zlib.crc32(v)}
    if isinstance(v, list):
        return [to_jsonable(x, float_repr) for x in v]
    if isinstance(v, float) and (float_repr or not math.isfinite(v)):
        return repr(v)  # JSON has no NaN / inf; repr round-trips exactly
    return v


def cmd_subscribe(a):
    topics = [] if a.no_defaults else list(DEFAULT_SUB_TOPICS)
    for spec in a.topic or []:
        name, _, tname = spec.partition("=")
        if tname not in R.TYPES:
            raise SystemExit(f"--topic {spec!r}: unknown type; known: {', '.join(R.TYPES)}")
        topics.append((name, tname, RELIABLE_QOS if not a.best_effort else SENSOR_QOS))
    until = {}
    for spec in a.until or []:
        name, _, n = spec.partition("=")
        until[name] = int(n)

    dp = DomainParticipant(a.domain)
    ws = WaitSet(dp)
    readers = []
    for name, tname, qos in topics:
        rd = DataReader(dp, Topic(dp, R.topic_dds_name(name), R.TYPES[tname]), qos=qos)
        rc = ReadCondition(rd, SampleState.Any | ViewState.Any | InstanceState.Any)
        ws.attach(rc)
        readers.append((name, rd))
    out = open(a.out, "w") if a.out != "-" else sys.stdout
    counts = {name: 0 for name, _ in readers}
    if a.wait_publishers > 0:
        deadline = time.monotonic() + a.wait_publishers
        while not all(len(rd.get_matched_publications()) > 0 for _, rd in readers):
            if _stop or time.monotonic() > deadline:
                print(f"cyclone_peer: no publisher matched every topic within {a.wait_publishers} s",
                      file=sys.stderr)
                return 3
            time.sleep(0.01)
    say("READY")
    deadline = time.monotonic() + a.duration
    while not _stop and time.monotonic() < deadline:
        ws.wait(duration(milliseconds=50))
        for name, rd in readers:
            for s in rd.take(N=256):
                if isinstance(s, InvalidSample):
                    continue  # a dispose / no-writers notification (writer gone), not a message
                recv = time.time_ns()
                out.write(json.dumps({"topic": name, "recv_unix_ns": recv, "msg": to_jsonable(s, a.float_repr)}) + "\n")
                counts[name] += 1
        out.flush()
        if until and all(counts.get(n, 0) >= c for n, c in until.items()):
            break
    if out is not sys.stdout:
        out.close()
    say(json.dumps({"received": counts}))
    if until and not all(counts.get(n, 0) >= c for n, c in until.items()):
        return 4
    return 0


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
    sub = p.add_subparsers(dest="cmd", required=True)

    pub = sub.add_parser("publish", help="camera frames, poses, engage requests")
    src = pub.add_mutually_exclusive_group()
    src.add_argument("--images", nargs="+", help="JPEG files or directories (cycled)")
    src.add_argument("--synthetic", default="1920x1208", help="WxH synthetic JPEG frames (default)")
    pub.add_argument("--distinct-frames", type=int, default=10)
    pub.add_argument("--jpeg-quality", type=int, default=90)
    pub.add_argument("--noise", type=int, default=8, help="synthetic noise amplitude (0: smooth, small JPEGs)")
    pub.add_argument("--save-frames", help="write the distinct frames to this directory (named in the manifest)")
    pub.add_argument("--rate", type=float, default=30.0, help="camera / pose rate, Hz")
    pub.add_argument("--duration", type=float, default=10.0, help="seconds")
    pub.add_argument("--count", type=int, default=0, help="stop after this many ticks (0: by duration)")
    pub.add_argument("--camera-topic", default="/interfacea/link2/image/compressed")
    pub.add_argument("--frame-id", default="interfacea_link2")
    pub.add_argument("--pose-topic", default="/current_pose", help="empty: no poses")
    pub.add_argument("--pose-frame-id", default="map")
    pub.add_argument("--pose-start", default="0,0,0", help="x,y,yaw of the straight-line trajectory")
    pub.add_argument("--pose-speed", type=float, default=8.0, help="m/s along the straight line")
    pub.add_argument("--pose-csv", help="cycle rows of a CSV with position_x, position_y, yaw")
    pub.add_argument("--engage-topic", default="/e2e_steer/engage")
    pub.add_argument("--engage-at", action="append",
                     help="SECONDS:true|false: std_msgs/Bool on --engage-topic (repeatable)")
    pub.add_argument("--hostile-at", action="append",
                     help="SECONDS:bad_format|truncated|huge|malformed_cdr:N (repeatable; see above)")
    pub.add_argument("--engage-request-topic", default="/e2e_steer/engage_request")
    pub.add_argument("--engage-request-at", action="append",
                     help="SECONDS:true|false[:TOKEN]: e2e_steer_msgs/EngageRequest on "
                          "--engage-request-topic (repeatable)")
    pub.add_argument("--stale-every", type=int, default=0, help="every Nth frame gets a stale stamp")
    pub.add_argument("--stale-run", type=int, default=1,
                     help="the last N frames of every --stale-every block are stale (default 1)")
    pub.add_argument("--stale-age-ms", type=float, default=300.0)
    pub.add_argument("--torque-topic", default="/pacmod_sim/driver_torque")
    pub.add_argument("--torque-at", action="append",
                     help="SECONDS:RAW simulated driver torque (std_msgs/Float64, repeatable)")
    pub.add_argument("--camera-stop-after", type=float, help="stop the camera after S seconds (poses go on)")
    pub.add_argument("--wait-subscribers", type=float, default=0.0,
                     help="wait up to S seconds for every writer to match a reader first")
    pub.add_argument("--linger", type=float, default=0.3, help="seconds to stay up after the last sample")
    pub.add_argument("--manifest", help="JSON lines, one per sample sent")

    s = sub.add_parser("subscribe", help="record the node's outputs as JSON lines")
    s.add_argument("--out", default="-")
    s.add_argument("--duration", type=float, default=30.0)
    s.add_argument("--until", action="append", help="TOPIC=N: stop once N samples of TOPIC arrived")
    s.add_argument("--topic", action="append", help="extra NAME=pkg/msg/Type")
    s.add_argument("--wait-publishers", type=float, default=0.0,
                   help="wait up to S seconds for every reader to match a writer before READY")
    s.add_argument("--best-effort", action="store_true", help="extra topics best effort")
    s.add_argument("--no-defaults", action="store_true", help="only the --topic topics")
    s.add_argument("--float-repr", action="store_true",
                   help="write floats as repr strings (exact for parsers that round, e.g. serde_json)")

    a = p.parse_args(argv)
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    return cmd_publish(a) if a.cmd == "publish" else cmd_subscribe(a)


if __name__ == "__main__":
    sys.exit(main())
