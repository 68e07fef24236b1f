#!/usr/bin/env python3
"""Time the reference Python pipeline: the baseline the Rust node is compared to.

Usage:
  tools/bench_python_pipeline.py --threads 1 --models models/contract/*.onnx \
      --frames tests/data/frames/*.jpg --iters 200 [--warmup 20]

Per iteration (frames cycled, JPEG bytes preloaded in memory, as they arrive
in a CompressedImage message): cv2.imdecode (BGR) -> cv2.cvtColor to RGB ->
crop rows 520..864, cols 300..1620 -> cv2.resize to 264x68 INTER_LINEAR ->
float32 /255 -> NCHW -> onnxruntime (CPUExecutionProvider). Decode +
pre-process and inference are timed separately and together, in wall time
(time.perf_counter_ns) and in process CPU time (time.process_time_ns, the
cpu_* fields: what the pipeline costs when other processes share the cores). cv2.setNumThreads(threads), ORT
intra_op_num_threads=threads, inter_op_num_threads=1.

Prints one JSON line per model:
  {"model": ..., "threads": T, "iters": N, "decode_preprocess_ms": {"p50", "p99"},
   "inference_ms": {...}, "total_ms": {...}}
"""

import argparse
import json
import os
import platform
import sys
import time

import cv2
import numpy as np
import onnxruntime as ort

CROP = (520, 864, 300, 1620)  # top, bottom, left, right
SIZE = (264, 68)  # width, height


def preprocess(jpeg: np.ndarray) -> np.ndarray:
    bgr = cv2.imdecode(jpeg, cv2.IMREAD_COLOR)
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    t, b, l, r = CROP
    small = cv2.resize(rgb[t:b, l:r], SIZE, interpolation=cv2.INTER_LINEAR)
    return np.ascontiguousarray((small.astype(np.float32) / 255.0).transpose(2, 0, 1)[None])


def pct(v: list, q: float) -> float:
    return round(float(np.percentile(np.array(v) / 1e6, q)), 3)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--models", nargs="+", required=True)
    ap.add_argument("--frames", nargs="+", required=True)
    ap.add_argument("--iters", type=int, default=200)
    ap.add_argument("--warmup", type=int, default=20)
    a = ap.parse_args()
    cv2.setNumThreads(a.threads)
    frames = [np.fromfile(f, dtype=np.uint8) for f in a.frames]
    for path in a.models:
        so = ort.SessionOptions()
        so.intra_op_num_threads = a.threads
        so.inter_op_num_threads = 1
        sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
        pre, inf, tot = [], [], []
        cpu_pre, cpu_inf, cpu_tot = [], [], []
        for i in range(a.warmup + a.iters):
            c0, t0 = time.process_time_ns(), time.perf_counter_ns()
            x = preprocess(frames[i % len(frames)])
            c1, t1 = time.process_time_ns(), time.perf_counter_ns()
            sess.run(None, {"x": x})
            c2, t2 = time.process_time_ns(), time.perf_counter_ns()
            if i >= a.warmup:
                pre.append(t1 - t0)
                inf.append(t2 - t1)
                tot.append(t2 - t0)
                cpu_pre.append(c1 - c0)
                cpu_inf.append(c2 - c1)
                cpu_tot.append(c2 - c0)
        print(json.dumps({
            "model": os.path.basename(path), "threads": a.threads, "iters": a.iters,
            "decode_preprocess_ms": {"p50": pct(pre, 50), "p99": pct(pre, 99)},
            "inference_ms": {"p50": pct(inf, 50), "p99": pct(inf, 99)},
            "total_ms": {"p50": pct(tot, 50), "p99": pct(tot, 99)},
            # process CPU time (all threads): insensitive to other processes on a shared machine
            "cpu_decode_preprocess_ms": {"p50": pct(cpu_pre, 50), "p99": pct(cpu_pre, 99)},
            "cpu_inference_ms": {"p50": pct(cpu_inf, 50), "p99": pct(cpu_inf, 99)},
            "cpu_total_ms": {"p50": pct(cpu_tot, 50), "p99": pct(cpu_tot, 99)},
            "onnxruntime": ort.__version__, "opencv": cv2.__version__, "machine": platform.machine(),
        }), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
