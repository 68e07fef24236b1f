"""The dataset checker accepts the fixture and rejects each broken rule.

numpy only: python -m unittest discover -s tools/train/tests
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import sys
import tempfile
import unittest

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

import e2e_dataset as ed  # noqa: E402
import make_synthetic_dataset as msd  # noqa: E402


def make(root: str, *extra: str) -> str:
    msd.main(["--out", root, "--tracks", "3", "--frames", "40", "--shard-rows", "50", "--seed", "3", "--quiet", *extra])
    return root


def rewrite_index(root: str, edit) -> None:
    p = os.path.join(root, "index.csv")
    with open(p, newline="") as fh:
        rows = list(csv.reader(fh))
    edit(rows)
    with open(p, "w", newline="") as fh:
        csv.writer(fh, lineterminator="\n").writerows(rows)


def rewrite_meta(root: str, edit) -> None:
    p = os.path.join(root, "meta.json")
    with open(p) as fh:
        m = json.load(fh)
    edit(m)
    with open(p, "w") as fh:
        json.dump(m, fh)


class DatasetFormat(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp()
        cls.base = make(os.path.join(cls.tmp, "base"), "--splits", "--recovery")

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp)

    def copy(self) -> str:
        d = tempfile.mkdtemp(dir=self.tmp)
        shutil.rmtree(d)
        shutil.copytree(self.base, d)
        return d

    def assertRejects(self, root: str, words: str) -> None:
        with self.assertRaises(ed.FormatError) as cm:
            ed.Dataset(root)
        self.assertIn(words, str(cm.exception))

    def test_fixture_passes_and_reads_back(self):
        s = ed.check(self.base)
        self.assertTrue(s["ok"])
        ds = ed.Dataset(self.base)
        self.assertEqual(ds.n, s["samples"])
        self.assertGreater(len(ds.meta["shards"]), 1)
        # a batch spanning shards comes back in the asked order, equal to the raw shards
        idx = np.array([ds.n - 1, 0, 51, 49])
        got = ds.images(idx)
        for k, i in enumerate(idx):
            raw = np.load(os.path.join(self.base, f"images-{i // 50:05d}.npy"))[i % 50]
            np.testing.assert_array_equal(got[k], raw)
        self.assertEqual(got.dtype, np.uint8)
        self.assertEqual(got.shape[1:], (68, 264, 3))
        self.assertIn("recovery_offset_m", ds.index)

    def test_pairs_are_consecutive_frames_of_one_sequence(self):
        ds = ed.Dataset(self.base)
        p = ds.pair_starts()
        self.assertGreater(len(p), ds.n * 0.8)
        ix = ds.index
        np.testing.assert_array_equal(ix["sequence"][p], ix["sequence"][p + 1])
        np.testing.assert_array_equal(ix["seq_index"][p] + 1, ix["seq_index"][p + 1])
        # a sequence break (dropped frame) is never a pair
        breaks = np.flatnonzero(ix["sequence"][1:] != ix["sequence"][:-1])
        self.assertGreater(len(breaks), 0)
        self.assertFalse(set(breaks.tolist()) & set(p.tolist()))
        # restricted to a subset: both frames must be in it
        sub = np.arange(0, ds.n, 2)
        self.assertEqual(len(ds.pair_starts(sub)), 0)

    def test_rejects_wrong_format_name(self):
        d = self.copy()
        rewrite_meta(d, lambda m: m.update(format="something"))
        self.assertRejects(d, "format must be")

    def test_rejects_wrong_layout(self):
        d = self.copy()
        rewrite_meta(d, lambda m: m["image"].update(layout="NCHW"))
        self.assertRejects(d, "image.layout")

    def test_rejects_seq_index_gap(self):
        d = self.copy()

        def edit(rows):
            rows[5][5] = str(int(rows[5][5]) + 1)
        rewrite_index(d, edit)
        self.assertRejects(d, "seq_index")

    def test_rejects_stamp_not_increasing(self):
        d = self.copy()

        def edit(rows):
            rows[6][6] = rows[5][6]
        rewrite_index(d, edit)
        self.assertRejects(d, "stamp_ns must increase")

    def test_rejects_unknown_recording(self):
        d = self.copy()

        def edit(rows):
            rows[3][3] = "nope"
        rewrite_index(d, edit)
        self.assertRejects(d, "not in meta.json")

    def test_rejects_shard_rows_mismatch(self):
        d = self.copy()

        def edit(m):
            m["shards"][0]["rows"] -= 1
            m["shards"][1]["rows"] += 1
        rewrite_meta(d, edit)
        self.assertRejects(d, "shard")

    def test_rejects_wrong_image_shape(self):
        d = self.copy()
        p = os.path.join(d, "images-00001.npy")
        a = np.load(p)
        np.save(p, a[:, :, :-1])
        self.assertRejects(d, "shape")

    def test_rejects_float_images(self):
        d = self.copy()
        p = os.path.join(d, "images-00000.npy")
        np.save(p, np.load(p).astype(np.float32))
        self.assertRejects(d, "uint8")

    def test_rejects_truncated_shard(self):
        d = self.copy()
        p = os.path.join(d, "images-00000.npy")
        with open(p, "r+b") as fh:
            fh.truncate(os.path.getsize(p) - 10)
        self.assertRejects(d, "file size")

    def test_rejects_missing_column(self):
        d = self.copy()

        def edit(rows):
            for r in rows:
                del r[8]
        rewrite_index(d, edit)
        self.assertRejects(d, "first columns")

    def test_rejects_nan_label(self):
        d = self.copy()

        def edit(rows):
            rows[2][7] = "nan"
        rewrite_index(d, edit)
        self.assertRejects(d, "steering_rad must be finite")

    def test_npy_header_is_numpy_compatible(self):
        h = msd.npy_header(7)
        self.assertEqual(len(h) % 64, 0)
        with tempfile.NamedTemporaryFile(suffix=".npy", delete=False) as fh:
            fh.write(h + bytes(7 * 68 * 264 * 3))
        try:
            self.assertEqual(np.load(fh.name).shape, (7, 68, 264, 3))
        finally:
            os.remove(fh.name)


class Split(unittest.TestCase):
    def test_split_fields_decide(self):
        with tempfile.TemporaryDirectory() as t:
            ds = ed.Dataset(make(t, "--splits", "--test-track"))
            s = ed.split_recordings(ds)
            self.assertEqual(sorted(s["val"]), ["synth-t2-backward", "synth-t2-forward"])
            self.assertEqual(sorted(s["test"]), ["synth-t1-backward", "synth-t1-forward"])
            self.assertEqual(sorted(s["train"]), ["synth-t0-backward", "synth-t0-forward"])

    def test_without_split_fields_whole_tracks_are_held_out(self):
        with tempfile.TemporaryDirectory() as t:
            ds = ed.Dataset(make(t))
            for seed in range(5):
                s = ed.split_recordings(ds, val_fraction=0.3, seed=seed)
                tracks = {n.split("-")[1] for n in s["val"]}
                self.assertEqual(len(s["val"]), 2 * len(tracks), s)  # both directions of a held-out track
                self.assertFalse(tracks & {n.split("-")[1] for n in s["train"]})

    def test_excluded_style_is_in_no_split(self):
        with tempfile.TemporaryDirectory() as t:
            ds = ed.Dataset(make(t, "--splits"))
            s = ed.split_recordings(ds, exclude_styles=["gravel"])  # track 1 is gravel
            every = s["train"] + s["val"] + s["test"]
            self.assertFalse([n for n in every if "-t1-" in n])

    def test_val_recordings_override(self):
        with tempfile.TemporaryDirectory() as t:
            ds = ed.Dataset(make(t, "--splits"))
            s = ed.split_recordings(ds, val=["synth-t0-forward"])
            self.assertEqual(s["val"], ["synth-t0-forward"])
            with self.assertRaises(ed.FormatError):
                ed.split_recordings(ds, val=["nope"])


class Whiteness(unittest.TestCase):
    def test_hand_computed(self):
        # 1 deg steps at 0.1 s and 2 deg at 0.05 s: rates 10 and 40 deg/s
        a = np.radians([0.0, 1.0, 3.0])
        t = np.array([0, 100_000_000, 150_000_000])
        w = ed.whiteness_deg_s(a, t, np.array([0, 1]))
        self.assertAlmostEqual(w, np.sqrt((10 ** 2 + 40 ** 2) / 2), places=9)
        self.assertAlmostEqual(ed.whiteness_deg_s(a, t, np.array([1])), 40.0, places=9)


if __name__ == "__main__":
    unittest.main()
