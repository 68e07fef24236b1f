#!/usr/bin/env python3
"""Recompute a replay's metrics from its frames.csv with numpy (an
independent check of metrics.json).

Usage: check_replay_metrics.py OUT_DIR  -> prints one JSON object:
  frames_total, frames_used, dropped (reason -> count),
  model_mae_rad, model_rmse_rad, commanded_mae_rad (rows with both values),
  whiteness_cmd_deg_s, whiteness_model_deg_s, whiteness_truth_deg_s
  (sqrt(mean((dA/dt)^2)) over consecutive rows that have the value, angle
  in degrees, t = header stamp in s; pairs with dt <= 0 skipped).
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np


def col(rows, name):
    return np.array([float(r[name]) if r[name] != "" else np.nan for r in rows], dtype=np.float64)


def whiteness(t_ns: np.ndarray, a_rad: np.ndarray):
    ok = ~np.isnan(a_rad)
    t = (t_ns[ok] - t_ns[0]).astype(np.float64) * 1e-9
    a = np.degrees(a_rad[ok])
    dt = np.diff(t)
    da = np.diff(a)
    keep = dt > 0
    if keep.sum() == 0:
        return None
    return float(np.sqrt(np.mean((da[keep] / dt[keep]) ** 2)))


def err(pred, truth):
    ok = ~np.isnan(pred) & ~np.isnan(truth)
    if ok.sum() == 0:
        return None, None
    e = pred[ok] - truth[ok]
    return float(np.mean(np.abs(e))), float(np.sqrt(np.mean(e**2)))


def main(argv):
    rows = list(csv.DictReader(open(Path(argv[1]) / "frames.csv", newline="")))
    t_ns = np.array([int(r["stamp_ns"]) for r in rows], dtype=np.int64)
    model, cmd, gt = col(rows, "model_angle_rad"), col(rows, "commanded_angle_rad"), col(rows, "ground_truth_rad")
    dropped = {}
    for r in rows:
        if r["used"] != "1":
            dropped[r["drop_reason"]] = dropped.get(r["drop_reason"], 0) + 1
    mae, rmse = err(model, gt)
    cmae, _ = err(cmd, gt)
    print(json.dumps({
        "frames_total": len(rows),
        "frames_used": sum(1 for r in rows if r["used"] == "1"),
        "dropped": dropped,
        "model_mae_rad": mae,
        "model_rmse_rad": rmse,
        "commanded_mae_rad": cmae,
        "whiteness_cmd_deg_s": whiteness(t_ns, cmd),
        "whiteness_model_deg_s": whiteness(t_ns, model),
        "whiteness_truth_deg_s": whiteness(t_ns, gt),
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
