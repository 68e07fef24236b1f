#!/usr/bin/env python3
"""Print an ONNX graph node by node (models/README.md, "The reference exports").

Usage: tools/dump_onnx_graph.py MODEL.onnx ...

For each file: IR, opset, producer, graph inputs and outputs with shapes, the
initializer count and parameter count, then every node in order: name, op,
attributes (tensor attributes as dtype, shape and their first values), inputs
(initializers with their dims, and their values when at most 8) and outputs,
each value with the shape onnx.shape_inference gives it.
"""
import sys

import numpy as np
import onnx
from onnx import numpy_helper, shape_inference

for path in sys.argv[1:]:
    m = onnx.load(path)
    g = m.graph
    print("=" * 80)
    print(path, "ir", m.ir_version, "opset", [(o.domain, o.version) for o in m.opset_import], "producer", m.producer_name, m.producer_version)
    print("inputs:", [(i.name, [d.dim_value or d.dim_param for d in i.type.tensor_type.shape.dim]) for i in g.input])
    print("outputs:", [(o.name, [d.dim_value or d.dim_param for d in o.type.tensor_type.shape.dim]) for o in g.output])
    inits = {t.name: t for t in g.initializer}
    print("initializers:", len(inits), "params", sum(int(np.prod(t.dims)) for t in g.initializer))
    inf = shape_inference.infer_shapes(m)
    shapes = {}
    for vi in list(inf.graph.value_info) + list(inf.graph.output) + list(inf.graph.input):
        shapes[vi.name] = [d.dim_value if d.HasField("dim_value") else d.dim_param for d in vi.type.tensor_type.shape.dim]
    for t in g.initializer:
        shapes[t.name] = list(t.dims)
    for n in g.node:
        attrs = {}
        for a in n.attribute:
            v = onnx.helper.get_attribute_value(a)
            if isinstance(v, onnx.TensorProto):
                arr = numpy_helper.to_array(v)
                v = f"tensor{list(arr.shape)}{arr.dtype}:{arr.ravel()[:6].tolist()}"
            elif isinstance(v, bytes):
                v = v.decode()
            attrs[a.name] = v
        ins = []
        for i in n.input:
            if i in inits:
                t = inits[i]
                arr = numpy_helper.to_array(t)
                s = f"{i}(init{list(t.dims)}"
                if arr.size <= 8: s += f"={arr.ravel().tolist()}"
                s += ")"
                ins.append(s)
            else:
                ins.append(f"{i}{shapes.get(i, '?')}")
        outs = [f"{o}{shapes.get(o, '?')}" for o in n.output]
        print(f"  {n.name:24s} {n.op_type:20s} {attrs} {ins} -> {outs}")
