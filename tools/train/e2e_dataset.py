#!/usr/bin/env python3
"""Reader and checker of the e2e-steer dataset format (docs/dataset-format.md).

numpy only (no torch, nothing of the project), so it runs in the test venv
too. As a command it checks a dataset directory against every rule of the
format and prints a JSON summary:

    python tools/train/e2e_dataset.py check DIR        # exit 1 on a violation

As a module it is what tools/train/train.py reads data with:
``Dataset(DIR)`` gives the index as numpy arrays, the recordings, the
train/val/test split and uint8 NHWC image batches.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from dataclasses import dataclass

import numpy as np

FORMAT = "e2e-steer-dataset"
VERSION = 1
HEIGHT, WIDTH, CHANNELS = 68, 264, 3
REQUIRED_COLUMNS = ["sample", "shard", "row", "recording", "sequence", "seq_index", "stamp_ns",
                    "steering_rad", "speed_m_s"]
INT_COLUMNS = {"sample", "shard", "row", "sequence", "seq_index", "stamp_ns"}
SPLITS = ("train", "val", "test")


class FormatError(ValueError):
    """The directory breaks a rule of docs/dataset-format.md."""


@dataclass
class Recording:
    name: str
    track_id: str | None = None
    style: str | None = None
    direction: str | None = None
    split: str | None = None
    frame_period_ns: int | None = None
    extra: dict | None = None


def _req(cond: bool, msg: str) -> None:
    if not cond:
        raise FormatError(msg)


def read_meta(root: str) -> dict:
    path = os.path.join(root, "meta.json")
    _req(os.path.isfile(path), f"{path}: missing")
    with open(path, encoding="utf-8") as fh:
        meta = json.load(fh)
    _req(meta.get("format") == FORMAT, f"meta.json: format must be {FORMAT!r}, is {meta.get('format')!r}")
    _req(meta.get("version") == VERSION, f"meta.json: version must be {VERSION}, is {meta.get('version')!r}")
    img = meta.get("image", {})
    want = {"height": HEIGHT, "width": WIDTH, "channels": CHANNELS, "layout": "NHWC", "dtype": "uint8",
            "colour": "RGB"}
    for k, v in want.items():
        _req(img.get(k) == v, f"meta.json: image.{k} must be {v!r}, is {img.get(k)!r}")
    _req(img.get("normalise") == "divide by 255", "meta.json: image.normalise must be 'divide by 255'")
    shards = meta.get("shards")
    _req(isinstance(shards, list) and len(shards) > 0, "meta.json: shards must be a non-empty list")
    for i, s in enumerate(shards):
        _req(isinstance(s.get("file"), str) and isinstance(s.get("rows"), int) and s["rows"] > 0,
             f"meta.json: shards[{i}] needs file (string) and rows (> 0)")
        _req(s["file"] == f"images-{i:05d}.npy", f"meta.json: shards[{i}].file must be images-{i:05d}.npy")
    recs = meta.get("recordings")
    _req(isinstance(recs, list) and len(recs) > 0, "meta.json: recordings must be a non-empty list")
    names = [r.get("name") for r in recs]
    _req(all(isinstance(n, str) and n for n in names), "meta.json: every recording needs a name")
    _req(len(set(names)) == len(names), "meta.json: recording names must be unique")
    for r in recs:
        sp = r.get("split")
        _req(sp is None or sp in SPLITS, f"meta.json: recording {r['name']}: split must be one of {SPLITS}")
    _req(isinstance(meta.get("samples"), int), "meta.json: samples (int) missing")
    _req(meta["samples"] == sum(s["rows"] for s in shards), "meta.json: samples != sum of shard rows")
    return meta


def read_npy_header(path: str) -> tuple[tuple, str, bool, int]:
    """(shape, descr, fortran_order, data offset) of a .npy file, read by hand
    so that a wrong header is reported instead of loaded."""
    with open(path, "rb") as fh:
        magic = fh.read(8)
        _req(magic[:6] == b"\x93NUMPY", f"{path}: not a .npy file")
        major = magic[6]
        if major == 1:
            hlen = int.from_bytes(fh.read(2), "little")
            off = 10 + hlen
        elif major in (2, 3):
            hlen = int.from_bytes(fh.read(4), "little")
            off = 12 + hlen
        else:
            raise FormatError(f"{path}: unknown .npy version {major}")
        header = fh.read(hlen).decode("latin1")
    import ast

    d = ast.literal_eval(header)
    return tuple(d["shape"]), d["descr"], bool(d["fortran_order"]), off


def read_index(path: str) -> dict[str, np.ndarray]:
    _req(os.path.isfile(path), f"{path}: missing")
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = list(reader)
    _req(header[: len(REQUIRED_COLUMNS)] == REQUIRED_COLUMNS,
         f"index.csv: the first columns must be {','.join(REQUIRED_COLUMNS)}; got {','.join(header)}")
    _req(len(set(header)) == len(header), "index.csv: duplicate column names")
    cols: dict[str, list] = {h: [] for h in header}
    for ln, r in enumerate(rows, start=2):
        _req(len(r) == len(header), f"index.csv line {ln}: {len(r)} fields, header has {len(header)}")
        for h, v in zip(header, r):
            cols[h].append(v)
    out: dict[str, np.ndarray] = {}
    for h, vals in cols.items():
        if h == "recording":
            out[h] = np.array(vals, dtype=object)
        elif h in INT_COLUMNS:
            try:
                out[h] = np.array([int(v) for v in vals], dtype=np.int64)
            except ValueError as e:
                raise FormatError(f"index.csv: column {h}: {e}") from None
        else:
            try:  # optional columns may be empty (= not applicable) -> NaN
                out[h] = np.array([float(v) if v != "" else np.nan for v in vals], dtype=np.float64)
            except ValueError:
                out[h] = np.array(vals, dtype=object)  # a text column we do not know
    return out


class Dataset:
    """A dataset directory: meta, index columns, recordings, shards."""

    def __init__(self, root: str, check_images: bool = True):
        self.root = root
        self.meta = read_meta(root)
        self.index = read_index(os.path.join(root, "index.csv"))
        self.recordings = [
            Recording(name=r["name"], track_id=r.get("track_id"), style=r.get("style"),
                      direction=r.get("direction"), split=r.get("split"),
                      frame_period_ns=r.get("frame_period_ns"),
                      extra={k: v for k, v in r.items() if k not in (
                          "name", "track_id", "style", "direction", "split", "frame_period_ns")})
            for r in self.meta["recordings"]]
        self.n = len(self.index["sample"])
        self._shards: list[np.ndarray | None] = [None] * len(self.meta["shards"])
        self._check_index()
        if check_images:
            self._check_shards()

    # -- checks ---------------------------------------------------------------

    def _check_index(self) -> None:
        ix, meta = self.index, self.meta
        n = self.n
        _req(n == meta["samples"], f"index.csv has {n} rows, meta.json samples = {meta['samples']}")
        _req(np.array_equal(ix["sample"], np.arange(n)), "index.csv: sample must be 0, 1, 2, ... in order")
        rows = np.array([s["rows"] for s in meta["shards"]])
        starts = np.concatenate([[0], np.cumsum(rows)[:-1]])
        shard_of = np.repeat(np.arange(len(rows)), rows)
        row_of = np.arange(n) - starts[shard_of]
        _req(np.array_equal(ix["shard"], shard_of), "index.csv: shard does not follow the shards' row counts")
        _req(np.array_equal(ix["row"], row_of), "index.csv: row does not follow the shards' row counts")
        names = {r.name for r in self.recordings}
        unknown = set(ix["recording"]) - names
        _req(not unknown, f"index.csv: recordings not in meta.json: {sorted(unknown)[:5]}")
        empty = names - set(ix["recording"])
        _req(not empty, f"meta.json: recordings with no sample: {sorted(empty)[:5]}")
        for c in ("steering_rad", "speed_m_s"):
            _req(ix[c].dtype == np.float64 and bool(np.all(np.isfinite(ix[c]))), f"index.csv: {c} must be finite numbers")
        # sequences: contiguous, one recording, seq_index 0.., stamps increasing
        seq, si, st, rec = ix["sequence"], ix["seq_index"], ix["stamp_ns"], ix["recording"]
        new = np.ones(n, dtype=bool)
        new[1:] = seq[1:] != seq[:-1]
        _req(bool(np.all(si[new] == 0)), "index.csv: a sequence must start at seq_index 0")
        cont = ~new
        _req(bool(np.all(si[1:][cont[1:]] == si[:-1][cont[1:]] + 1)), "index.csv: seq_index must step by 1 within a sequence")
        _req(bool(np.all(st[1:][cont[1:]] > st[:-1][cont[1:]])), "index.csv: stamp_ns must increase within a sequence")
        _req(bool(np.all(rec[1:][cont[1:]] == rec[:-1][cont[1:]])), "index.csv: a sequence must stay in one recording")
        starts_seq = seq[new]
        _req(len(np.unique(starts_seq)) == len(starts_seq), "index.csv: a sequence id must be one contiguous run of rows")

    def _check_shards(self) -> None:
        for i, s in enumerate(self.meta["shards"]):
            p = os.path.join(self.root, s["file"])
            _req(os.path.isfile(p), f"{p}: missing")
            shape, descr, fortran, off = read_npy_header(p)
            _req(descr == "|u1", f"{p}: dtype must be uint8 ('|u1'), is {descr!r}")
            _req(not fortran, f"{p}: must be C order (fortran_order False)")
            _req(shape == (s["rows"], HEIGHT, WIDTH, CHANNELS),
                 f"{p}: shape {shape}, meta.json says ({s['rows']}, {HEIGHT}, {WIDTH}, {CHANNELS})")
            _req(os.path.getsize(p) == off + int(np.prod(shape)),
                 f"{p}: file size {os.path.getsize(p)} != header + data ({off} + {int(np.prod(shape))})")

    # -- access ---------------------------------------------------------------

    def shard(self, i: int) -> np.ndarray:
        if self._shards[i] is None:
            self._shards[i] = np.load(os.path.join(self.root, self.meta["shards"][i]["file"]), mmap_mode="r")
        return self._shards[i]

    def images(self, samples: np.ndarray) -> np.ndarray:
        """uint8 [len(samples), 68, 264, 3] in the order of ``samples``."""
        samples = np.asarray(samples, dtype=np.int64)
        out = np.empty((len(samples), HEIGHT, WIDTH, CHANNELS), dtype=np.uint8)
        sh, rw = self.index["shard"][samples], self.index["row"][samples]
        for s in np.unique(sh):
            m = sh == s
            out[m] = self.shard(int(s))[rw[m]]
        return out

    def load_all(self, samples: np.ndarray) -> np.ndarray:
        """The images of ``samples`` read into memory once (for training)."""
        return self.images(np.sort(np.asarray(samples)))

    def pair_starts(self, samples: np.ndarray | None = None) -> np.ndarray:
        """Samples i whose next row i+1 is the next frame of the same
        sequence (seq_index + 1); optionally only those with both in ``samples``."""
        seq, si = self.index["sequence"], self.index["seq_index"]
        ok = np.zeros(self.n, dtype=bool)
        ok[:-1] = (seq[1:] == seq[:-1]) & (si[1:] == si[:-1] + 1)
        if samples is not None:
            member = np.zeros(self.n, dtype=bool)
            member[samples] = True
            ok &= member & np.roll(member, -1)
            ok[-1] = False
        return np.flatnonzero(ok)

    def samples_of(self, recordings: list[str]) -> np.ndarray:
        return np.flatnonzero(np.isin(self.index["recording"], np.array(recordings, dtype=object)))


def split_recordings(ds: Dataset, val_fraction: float = 0.2, seed: int = 0,
                     val: list[str] | None = None, exclude_styles: list[str] | None = None) -> dict[str, list[str]]:
    """Recordings per split, always whole recordings.

    - ``val`` given: those recordings are validation, the rest training
      (recordings marked ``test`` stay out).
    - otherwise, when any recording has a ``split`` field, those fields
      decide (a recording without one is training).
    - otherwise whole tracks are held out: recordings are grouped by
      ``track_id`` (a recording without one is its own group) and a seeded
      choice of groups, about ``val_fraction`` of the samples, is validation.
    Recordings of an excluded style are in no split (the "unseen style").
    """
    excl = set(exclude_styles or [])
    recs = [r for r in ds.recordings if r.style not in excl]
    names, n_per = np.unique(ds.index["recording"], return_counts=True)
    counts = dict(zip(names, (int(c) for c in n_per)))
    out: dict[str, list[str]] = {"train": [], "val": [], "test": []}
    if val:
        unknown = set(val) - {r.name for r in ds.recordings}
        if unknown:
            raise FormatError(f"--val-recordings: unknown recordings {sorted(unknown)}")
        for r in recs:
            out["val" if r.name in val else ("test" if r.split == "test" else "train")].append(r.name)
    elif any(r.split for r in recs):
        for r in recs:
            out[r.split or "train"].append(r.name)
    else:
        groups: dict[str, list[str]] = {}
        for r in recs:
            groups.setdefault(r.track_id if r.track_id is not None else f"recording:{r.name}", []).append(r.name)
        keys = sorted(groups)
        rng = np.random.default_rng(seed)
        order = [keys[i] for i in rng.permutation(len(keys))]
        total = sum(counts[n] for n in (r.name for r in recs))
        taken = 0
        for k in order:
            if len(groups) > 1 and taken < val_fraction * total and len(out["val"]) < len(recs) - 1:
                out["val"].extend(groups[k])
                taken += sum(counts[n] for n in groups[k])
            else:
                out["train"].extend(groups[k])
    if not out["train"] or not out["val"]:
        raise FormatError(f"split needs training and validation recordings; got {out}")
    return out


def whiteness_deg_s(values_rad: np.ndarray, stamps_ns: np.ndarray, pair_first: np.ndarray) -> float:
    """W = sqrt(mean(((a[i+1] - a[i]) / (t[i+1] - t[i]))^2)) in deg/s over the
    consecutive pairs (i, i+1) listed by their first positions ``pair_first``
    (positions into ``values_rad``/``stamps_ns``)."""
    if len(pair_first) == 0:
        return float("nan")
    a = np.degrees(np.asarray(values_rad, dtype=np.float64))
    t = np.asarray(stamps_ns, dtype=np.float64) * 1e-9
    i = np.asarray(pair_first)
    rate = (a[i + 1] - a[i]) / (t[i + 1] - t[i])
    return float(np.sqrt(np.mean(rate ** 2)))


def check(root: str) -> dict:
    ds = Dataset(root)
    ix = ds.index
    optional = [c for c in ix if c not in REQUIRED_COLUMNS]
    pairs = ds.pair_starts()
    seqs = len(np.unique(ix["sequence"]))
    per_rec = {}
    for r in ds.recordings:
        s = ds.samples_of([r.name])
        per_rec[r.name] = {"samples": int(len(s)), "split": r.split, "track_id": r.track_id, "style": r.style,
                           "direction": r.direction}
    # the images really load (first and last row of every shard)
    for i, s in enumerate(ds.meta["shards"]):
        a = ds.shard(i)
        _ = int(a[0].sum()) + int(a[s["rows"] - 1].sum())
    return {
        "ok": True, "samples": ds.n, "shards": len(ds.meta["shards"]), "recordings": len(ds.recordings),
        "sequences": seqs, "consecutive_pairs": int(len(pairs)), "optional_columns": optional,
        "steering_rad": {"min": float(ix["steering_rad"].min()), "max": float(ix["steering_rad"].max()),
                         "mean": float(ix["steering_rad"].mean())},
        "expert_whiteness_deg_s": whiteness_deg_s(ix["steering_rad"], ix["stamp_ns"], pairs),
        "per_recording": per_rec,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("check", help="check a dataset directory and print a JSON summary")
    c.add_argument("dir")
    args = ap.parse_args(argv)
    try:
        print(json.dumps(check(args.dir), indent=1))
    except FormatError as e:
        print(f"dataset format error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
