#!/usr/bin/env python3
"""Run an ONNX model with onnxruntime on raw float32 inputs; print one JSON object.

Usage: tools/ort_reference.py MODEL INPUT_F32 N

INPUT_F32 holds N tensors of 3*68*264 float32 little-endian values each
(C order, NCHW, one [1,3,68,264] input `x` per sample), concatenated.
Runs onnxruntime (CPUExecutionProvider, intra_op_num_threads=1) once per
sample and prints on stdout:

    {"outputs": {name: [[flattened values of sample 0], [sample 1], ...]},
     "shapes":  {name: [dims]},
     "names":   [the output names in the graph's order]}

Values are printed with repr() precision (float32 round-trips exactly).
Exit code 2 with a message on stderr on bad arguments or a size mismatch.
"""

import json
import os
import sys

import numpy as np
import onnxruntime as ort

SAMPLE = 3 * 68 * 264


def main(argv: list[str]) -> int:
    if len(argv) != 4:
        print(__doc__, file=sys.stderr)
        return 2
    model, path, n_s = argv[1], argv[2], argv[3]
    try:
        n = int(n_s)
    except ValueError:
        print(f"N must be an integer, got {n_s!r}", file=sys.stderr)
        return 2
    size = os.path.getsize(path)
    if n <= 0 or size != n * SAMPLE * 4:
        print(f"{path}: expected {n} x {SAMPLE} float32 = {n * SAMPLE * 4} bytes, got {size}", file=sys.stderr)
        return 2
    x = np.fromfile(path, dtype="<f4").reshape(n, 1, 3, 68, 264)
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    sess = ort.InferenceSession(model, so, providers=["CPUExecutionProvider"])
    names = [o.name for o in sess.get_outputs()]
    outputs: dict = {k: [] for k in names}
    shapes: dict = {}
    for i in range(n):
        res = sess.run(None, {"x": x[i]})
        for k, v in zip(names, res):
            v = np.asarray(v)
            shapes[k] = list(v.shape)
            outputs[k].append([float(e) for e in v.astype(np.float64).ravel()])
    json.dump({"outputs": outputs, "shapes": shapes, "names": names}, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
