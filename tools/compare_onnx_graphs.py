#!/usr/bin/env python3
"""Compare the structure of ONNX graphs, pairwise (models/README.md, "The reference exports").

Usage: tools/compare_onnx_graphs.py A.onnx B.onnx [C.onnx D.onnx ...]

Compares A with B (then C with D ...): IR version, opset, graph inputs and
outputs (names, shapes), every node in order (name, op, attributes, input and
output names) and every initializer (name, dims, type, order). Weights are
not compared: float tensors in Constant attributes compare by dtype and
shape only. Prints the count of identical entries and each difference.
"""
import sys

import numpy as np
import onnx
from onnx import helper, numpy_helper

def struct(path):
    m = onnx.load(path)
    g = m.graph
    nodes = []
    for n in g.node:
        attrs = {}
        for a in n.attribute:
            v = helper.get_attribute_value(a)
            if isinstance(v, onnx.TensorProto):
                arr = numpy_helper.to_array(v)
                v = ("tensor", arr.dtype.str, tuple(arr.shape), tuple(arr.ravel().tolist()) if arr.dtype != np.float32 else "floats")
            elif isinstance(v, float):
                v = round(v, 9)
            elif isinstance(v, list):
                v = tuple(v)
            attrs[a.name] = v
        nodes.append((n.name, n.op_type, tuple(sorted(attrs.items())), tuple(n.input), tuple(n.output)))
    inits = [(t.name, tuple(t.dims), t.data_type) for t in g.initializer]
    outs = [(o.name, tuple(d.dim_value for d in o.type.tensor_type.shape.dim)) for o in g.output]
    ins = [(i.name, tuple(d.dim_value for d in i.type.tensor_type.shape.dim)) for i in g.input]
    return dict(ir=m.ir_version, opset=[(o.domain, o.version) for o in m.opset_import], nodes=nodes, inits=inits, outputs=outs, inputs=ins)

if len(sys.argv) < 3 or len(sys.argv) % 2 == 0:
    print(__doc__, file=sys.stderr)
    sys.exit(2)
for fixture, ref in zip(sys.argv[1::2], sys.argv[2::2]):
    a, b = struct(fixture), struct(ref)
    print(f"== {fixture.split('/')[-1]} vs {ref.split('/')[-1]}")
    for k in ("ir", "opset", "inputs", "outputs"):
        print(f"  {k:8s}: {'same' if a[k] == b[k] else 'DIFFERENT'} {a[k]}" + ("" if a[k] == b[k] else f" vs {b[k]}"))
    print(f"  nodes   : {len(a['nodes'])} vs {len(b['nodes'])}; identical (name, op, attributes, inputs, outputs): "
          f"{sum(x == y for x, y in zip(a['nodes'], b['nodes']))}")
    for x, y in zip(a["nodes"], b["nodes"]):
        if x != y:
            print("    differs:", x, "\n         vs", y)
    print(f"  initializers: {len(a['inits'])} vs {len(b['inits'])}; identical (name, dims, type, order): "
          f"{sum(x == y for x, y in zip(a['inits'], b['inits']))}")
    for x, y in zip(a["inits"], b["inits"]):
        if x != y:
            print("    differs:", x, "vs", y)
