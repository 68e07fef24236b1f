#!/usr/bin/env python3
"""onnxruntime timing worker for benches/model_profile.rs (one thread).

Reads one JSON request per line on stdin and answers one JSON line on stdout:

    {"model": PATH, "input": F32_PATH, "iters": N,
     "profile": false, "denormal_as_zero": false}
 -> {"wall_us": [N per-run wall times], "ops": [[node, op_type, median us], ...]}

The session of a model is kept between requests (same options), so a
caller can interleave blocks of tract and onnxruntime runs. The input file
holds one [1,3,68,264] float32 tensor (little-endian, C order). With
"profile", onnxruntime's own profiler records every node; "ops" then lists,
in the order onnxruntime first ran them, the median kernel time per node over the request's runs (the warm-up runs
excluded). "denormal_as_zero" sets the session option
`session.set_denormal_as_zero` (flush-to-zero and denormals-are-zero on
the session's thread). Sessions: CPUExecutionProvider,
intra_op_num_threads = inter_op_num_threads = 1, default graph
optimisations (ORT_ENABLE_ALL).
"""

import json
import os
import sys
import tempfile
import time

import numpy as np
import onnxruntime as ort

WARMUP = 10


def session(model: str, profile: bool, daz: bool, tmp: str):
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    if profile:
        so.enable_profiling = True
        so.profile_file_prefix = os.path.join(tmp, "ort")
    if daz:
        so.add_session_config_entry("session.set_denormal_as_zero", "1")
    return ort.InferenceSession(model, so, providers=["CPUExecutionProvider"])


def ops_of(profile_file: str, warmup: int) -> list:
    with open(profile_file) as fh:
        events = json.load(fh)
    os.remove(profile_file)
    per: dict = {}
    for e in events:
        if e.get("cat") == "Node" and e["name"].endswith("_kernel_time"):
            name = e["name"][: -len("_kernel_time")]
            per.setdefault(name, [e["args"].get("op_name", "?"), []])[1].append(e["dur"])
    out = []
    for name, (op, durs) in per.items():
        d = sorted(durs[warmup:] or durs)
        out.append([name, op, d[len(d) // 2]])
    return out


def main() -> int:
    sessions: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        for line in sys.stdin:
            if not line.strip():
                continue
            req = json.loads(line)
            profile = bool(req.get("profile", False))
            daz = bool(req.get("denormal_as_zero", False))
            x = np.fromfile(req["input"], dtype="<f4").reshape(1, 3, 68, 264)
            iters = int(req["iters"])
            if profile:
                # A profiled session writes its file on end_profiling: one per request.
                s = session(req["model"], True, daz, tmp)
            else:
                key = (req["model"], daz)
                if key not in sessions:
                    sessions[key] = session(req["model"], False, daz, tmp)
                s = sessions[key]
            name = s.get_inputs()[0].name
            for _ in range(WARMUP):
                s.run(None, {name: x})
            wall = []
            for _ in range(iters):
                t = time.perf_counter_ns()
                s.run(None, {name: x})
                wall.append((time.perf_counter_ns() - t) / 1e3)
            ops = ops_of(s.end_profiling(), WARMUP) if profile else []
            sys.stdout.write(json.dumps({"wall_us": wall, "ops": ops}) + "\n")
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
