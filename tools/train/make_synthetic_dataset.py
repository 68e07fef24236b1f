#!/usr/bin/env python3
"""Write a small synthetic dataset in the e2e-steer dataset format.

A TEST FIXTURE, not training data for a car: simple rendered road images
(a flat road seen through a pinhole camera, its centre line bending with the
road's curvature) with the steering-wheel angle that follows that curvature
as the label, so a model can learn something in a few hundred steps. The real
data comes from `e2e-steer dataset export` (docs/dataset-format.md).

    python tools/train/make_synthetic_dataset.py --out out/synth-ds [--tracks 3] [--frames 240] [--seed 0]

Each track is driven in both directions (two recordings, one track_id);
tracks alternate the styles "asphalt" and "gravel". Every recording is cut
into sequences by dropping a frame now and then. With --splits the last
track is marked val (and with --test-track the one before it test);
without it the recordings carry no split field. --recovery adds recovery
recordings (camera displaced in offset and heading, corrective label) with the
optional columns recovery_offset_m / recovery_heading_rad.
numpy only; seeded (PCG64), byte-identical output for the same arguments.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys

import numpy as np

H, W = 68, 264
FPS = 30.0
HORIZON = 14.0  # image row of the horizon
CAM_H = 1.5  # camera height, m
F_PX = 110.0  # focal length in px at 264x68
STEER_RATIO, WHEELBASE = 14.7, 2.79
ROAD_HALF_M = 2.0

STYLES = {
    "asphalt": {"road": (70, 72, 78), "ground": (70, 110, 50), "sky": (150, 180, 215), "line": (230, 230, 220)},
    "gravel": {"road": (150, 130, 100), "ground": (90, 120, 60), "sky": (170, 190, 210), "line": None},
}


def curvature_profile(rng: np.random.Generator, n: int) -> np.ndarray:
    """Smooth random curvature (1/m) per frame: a filtered random walk."""
    k = np.zeros(n)
    v = 0.0
    for i in range(1, n):
        v = 0.97 * v + rng.normal(0, 2.5e-4)
        k[i] = np.clip(0.995 * k[i - 1] + v, -0.03, 0.03)
    return k


def render(kappa: float, offset_m: float, heading_rad: float, style: str, light: float,
           rng: np.random.Generator) -> np.ndarray:
    """One RGB uint8 [68, 264, 3] frame of a road with curvature ``kappa``,
    the camera ``offset_m`` left of the centre line and yawed ``heading_rad``
    to the left (REP 103: positive = left)."""
    s = STYLES[style]
    img = np.empty((H, W, 3), dtype=np.float32)
    img[:] = s["ground"]
    img[: int(HORIZON)] = s["sky"]
    y = np.arange(int(HORIZON) + 1, H, dtype=np.float64)
    d = CAM_H * F_PX / (y - HORIZON)  # ground distance of each row, m
    # lateral position of the centre line (left positive) relative to the camera axis
    lat = 0.5 * kappa * d ** 2 - offset_m - heading_rad * d
    xc = W / 2 - F_PX * lat / d  # image x grows to the right
    hw = F_PX * ROAD_HALF_M / d
    x = np.arange(W, dtype=np.float64)[None, :]
    road = np.abs(x - xc[:, None]) < hw[:, None]
    rows = img[int(HORIZON) + 1:]
    rows[road] = s["road"]
    if s["line"] is not None:
        line = np.abs(x - xc[:, None]) < np.maximum(0.6, 0.08 * hw[:, None])
        rows[line] = s["line"]
    img *= light
    img += rng.normal(0, 6.0, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def steering_for(kappa: float, offset_m: float = 0.0, heading_rad: float = 0.0) -> float:
    """Steering-wheel angle (rad, + left) of an expert following curvature
    ``kappa``, plus the correction back to the centre line when displaced."""
    k = kappa - 0.03 * offset_m - 0.3 * heading_rad
    return float(STEER_RATIO * np.arctan(WHEELBASE * k))


def npy_header(rows: int) -> bytes:
    d = "{'descr': '|u1', 'fortran_order': False, 'shape': (%d, %d, %d, %d), }" % (rows, H, W, 3)
    pad = 64 - (10 + len(d) + 1) % 64
    return b"\x93NUMPY\x01\x00" + (len(d) + pad + 1).to_bytes(2, "little") + (d + " " * pad + "\n").encode("latin1")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--tracks", type=int, default=3)
    ap.add_argument("--frames", type=int, default=240, help="frames per recording (before recovery)")
    ap.add_argument("--shard-rows", type=int, default=256)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--splits", action="store_true", help="write split fields (last track val)")
    ap.add_argument("--test-track", action="store_true", help="with --splits: the track before the last is test")
    ap.add_argument("--recovery", action="store_true", help="add one recovery recording per track")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    os.makedirs(args.out, exist_ok=True)

    recordings, rows_meta = [], []
    frames: list[np.ndarray] = []
    seq_id = 0
    t0 = 1_700_000_000_000_000_000
    for t in range(args.tracks):
        style = "asphalt" if t % 2 == 0 else "gravel"
        kap = curvature_profile(rng, args.frames)
        split = None
        if args.splits:
            split = "val" if t == args.tracks - 1 else ("test" if args.test_track and t == args.tracks - 2 else "train")
        drives = [("forward", kap, 0.0, 0.0), ("backward", -kap[::-1], 0.0, 0.0)]
        if args.recovery:
            drives.append(("recovery", kap, 0.8, 0.05))
        for direction, k, off0, head0 in drives:
            name = f"synth-t{t}-{direction}"
            rec = {"name": name, "track_id": f"t{t}", "style": style, "direction": "forward" if direction == "recovery" else direction,
                   "frame_period_ns": int(round(1e9 / FPS))}
            if split:
                rec["split"] = split
            recordings.append(rec)
            light = rng.uniform(0.75, 1.2)
            seq_index = 0
            speed = rng.uniform(6.0, 12.0)
            for i in range(len(k)):
                if i > 0 and rng.random() < 0.02:  # a dropped frame ends the sequence
                    seq_id += 1
                    seq_index = 0
                    continue
                # recovery: the camera swings slowly off the centre line and back (4 s period)
                off = off0 * np.sin(2 * np.pi * i / (4 * FPS))
                head = head0 * np.cos(2 * np.pi * i / (4 * FPS))
                label = steering_for(k[i], off, head) + rng.normal(0, 0.004)
                frames.append(render(k[i], off, head, style, light, rng))
                row = {"recording": name, "sequence": seq_id, "seq_index": seq_index,
                       "stamp_ns": t0 + int(round(i * 1e9 / FPS)), "steering_rad": round(label, 9),
                       "speed_m_s": round(speed + 0.5 * np.sin(i / 50), 6)}
                if args.recovery:
                    row["recovery_offset_m"] = round(off, 6) if direction == "recovery" else ""
                    row["recovery_heading_rad"] = round(head, 6) if direction == "recovery" else ""
                rows_meta.append(row)
                seq_index += 1
            seq_id += 1
            t0 += 10 ** 12

    n = len(frames)
    shards = []
    for si, start in enumerate(range(0, n, args.shard_rows)):
        block = np.stack(frames[start:start + args.shard_rows])
        fname = f"images-{si:05d}.npy"
        with open(os.path.join(args.out, fname), "wb") as fh:
            fh.write(npy_header(len(block)))
            fh.write(np.ascontiguousarray(block).tobytes())
        shards.append({"file": fname, "rows": int(len(block))})
    # sequence ids as dense 0.. in order of appearance (ids of empty sequences skipped)
    remap: dict[int, int] = {}
    for r in rows_meta:
        r["sequence"] = remap.setdefault(r["sequence"], len(remap))
    cols = ["sample", "shard", "row", "recording", "sequence", "seq_index", "stamp_ns", "steering_rad", "speed_m_s"]
    if args.recovery:
        cols += ["recovery_offset_m", "recovery_heading_rad"]
    with open(os.path.join(args.out, "index.csv"), "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(cols)
        for i, r in enumerate(rows_meta):
            w.writerow([i, i // args.shard_rows, i % args.shard_rows] + [r[c] for c in cols[3:]])
    meta = {
        "format": "e2e-steer-dataset",
        "version": 1,
        "name": f"synthetic-fixture-seed{args.seed}",
        "created_by": "tools/train/make_synthetic_dataset.py (test fixture, rendered roads)",
        "image": {"height": H, "width": W, "channels": 3, "layout": "NHWC", "dtype": "uint8", "colour": "RGB",
                  "normalise": "divide by 255"},
        "preprocess": {"kind": "synthetic", "note": "rendered directly at 264x68; no camera frame, no crop"},
        "label": {"column": "steering_rad", "quantity": "steering-wheel angle at the frame stamp", "unit": "rad",
                  "positive": "left"},
        "samples": n,
        "shards": shards,
        "recordings": recordings,
    }
    with open(os.path.join(args.out, "meta.json"), "w", encoding="utf-8") as fh:
        json.dump(meta, fh, indent=1)
        fh.write("\n")
    if not args.quiet:
        print(f"wrote {n} samples, {len(shards)} shards, {len(recordings)} recordings to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
