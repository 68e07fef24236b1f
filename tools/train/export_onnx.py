#!/usr/bin/env python3
"""Export a trained model to ONNX in the project's contracts and check it.

As the authors did: ``torch.onnx.export`` (the TorchScript exporter), opset 9,
input ``x`` [1, 3, 68, 264]. The decoding is in the graph and the raw head is
a second output (models/README.md):

| model | outputs |
|---|---|
| regression | ``steering`` [1,1] |
| classification | ``steering`` [1] = grid[argmax(logits)], ``logits`` [1,512] |
| mdn | ``steering`` [] = means[argmax(weights)], ``weights`` [1,5] (softmax), ``means`` [1,5], ``sigmas`` [1,5] |
| ebm, ebm_temporal, ebm_soft | ``steering`` [1,1] = grid[argmin(energies)], ``energies`` [1,512] |

The EBM head appends the candidate column to the features inside the graph,
as the reference export does: ``Gemm(Concat(Expand(features), candidates))``
with the [512, 1] candidates, the Expand shape and the [100, 1665] weight as
initializers (the node splits it, src/model/rewrite.rs). ``--ebm-form
reference`` instead exports the authors' own forward ([1, 512, 1665] through
Unsqueeze / Expand / Concat / Reshape, constant folding off), for loader tests.

The check runs onnxruntime on images of the dataset (or seeded noise) and
prints the largest absolute difference to PyTorch for every output, and
for the grid and mixture models how often onnxruntime picks another bin /
candidate / component than PyTorch (an argmax over near-equal values may
flip). It also checks that the graph's ``steering`` is exactly the raw head
decoded in numpy.

    python tools/train/export_onnx.py out/train/ebm/ebm.pt --data DIR   # re-export a checkpoint
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings

import numpy as np
import onnx
import torch
import torch.nn as nn

import pilotnet as pn

OPSET = 9

OUTPUTS = {
    "regression": ["steering"],
    "classification": ["steering", "logits"],
    "mdn": ["steering", "weights", "means", "sigmas"],
    "ebm": ["steering", "energies"],
}


class RegressionGraph(nn.Module):
    def __init__(self, net: pn.PilotNet):
        super().__init__()
        self.net = net

    def forward(self, x):
        return self.net(x)  # [1, 1]


class ClassificationGraph(nn.Module):
    def __init__(self, net: pn.PilotNet):
        super().__init__()
        self.net = net
        self.register_buffer("grid", pn.grid())

    def forward(self, x):
        logits = self.net(x)  # [1, 512]
        idx = torch.argmax(logits, dim=1)  # [1]
        return torch.index_select(self.grid, 0, idx), logits


class MDNGraph(nn.Module):
    def __init__(self, net: pn.PilotNetMDN):
        super().__init__()
        self.net = net

    def forward(self, x):
        pi, mu, sigma = self.net(x)
        weights = torch.softmax(pi, dim=1)
        k = weights.shape[1]
        idx = torch.argmax(weights.reshape(k), dim=0, keepdim=True)  # [1]
        steering = torch.index_select(mu.reshape(k), 0, idx).reshape(())
        return steering, weights, mu, sigma


class EBMGraph(nn.Module):
    """The head scores the 512 candidates as rows of [features | candidate]."""

    def __init__(self, net: pn.PilotNetEBM):
        super().__init__()
        self.net = net
        self.register_buffer("grid", pn.grid())
        self.register_buffer("candidates", pn.grid().reshape(pn.GRID_N, 1))

    def forward(self, x):
        feat = self.net.features(x)  # [1, 1664]
        rows = feat.expand(pn.GRID_N, pn.N_FEATURES)
        e = self.net.head(torch.cat([rows, self.candidates], dim=1))  # [512, 1]
        energies = e.reshape(1, pn.GRID_N)
        idx = torch.argmin(energies, dim=1, keepdim=True)  # [1, 1]
        steering = torch.index_select(self.grid, 0, idx.reshape(1)).reshape(1, 1)
        return steering, energies


class EBMReferenceGraph(nn.Module):
    """The authors' forward: candidates [1, 512, 1], features broadcast to
    [1, 512, 1664], concatenated on the last axis and flattened to rows."""

    def __init__(self, net: pn.PilotNetEBM):
        super().__init__()
        self.net = net
        self.register_buffer("grid", pn.grid())

    def forward(self, x):
        feat = self.net.features(x)
        y = self.grid.reshape(1, -1, 1)
        fused = torch.cat([feat.unsqueeze(1).expand(-1, y.size(1), -1), y], dim=-1)
        b, n, d = fused.size()
        energies = self.net.head(fused.reshape(b * n, d)).view(b, n)
        idx = torch.argmin(energies, dim=1, keepdim=True)
        steering = torch.index_select(self.grid, 0, idx.reshape(1)).reshape(1, 1)
        return steering, energies


def graph_module(model: str, net: nn.Module, ebm_form: str = "concat") -> nn.Module:
    k = pn.MODELS[model]
    if k == "regression":
        return RegressionGraph(net)
    if k == "classification":
        return ClassificationGraph(net)
    if k == "mdn":
        return MDNGraph(net)
    return EBMReferenceGraph(net) if ebm_form == "reference" else EBMGraph(net)


# ops whose constant inputs give a constant output (shape arithmetic of the exporter)
FOLDABLE = {"Constant", "ConstantOfShape", "Mul", "Add", "Sub", "Equal", "Where", "Unsqueeze", "Squeeze",
            "Concat", "Cast", "Reshape", "Gather", "Shape", "Expand", "Tile"}


def fold_constants(m: onnx.ModelProto) -> int:
    """Replaces every node of FOLDABLE whose inputs are all constants by an
    initializer holding its output (evaluated with onnx's reference
    evaluator), then drops unused initializers. The TorchScript exporter at
    opset 9 leaves the Expand's target shape as Constant / ConstantOfShape /
    Where arithmetic; the node's EBM head rewrite wants it stored. Returns how
    many nodes were folded."""
    from onnx import numpy_helper
    from onnx.reference import ReferenceEvaluator

    g = m.graph
    known = {t.name: numpy_helper.to_array(t) for t in g.initializer}
    folded: list = []
    opset = [onnx.helper.make_opsetid("", OPSET)]
    for n in g.node:
        if n.op_type not in FOLDABLE or n.domain or not all(i in known for i in n.input if i):
            continue
        if n.op_type == "Shape":
            continue  # a Shape of a constant is a constant too, but none is expected here
        ins = [onnx.helper.make_tensor_value_info(i, onnx.TensorProto.UNDEFINED, None) for i in n.input if i]
        outs = [onnx.helper.make_tensor_value_info(o, onnx.TensorProto.UNDEFINED, None) for o in n.output]
        sub = onnx.helper.make_model(onnx.helper.make_graph([n], "fold", ins, outs), opset_imports=opset)
        sub.ir_version = m.ir_version
        vals = ReferenceEvaluator(sub).run(None, {i: known[i] for i in n.input if i})
        for o, v in zip(n.output, vals):
            known[o] = np.asarray(v)
        folded.append(n)
    if not folded:
        return 0
    gone = {id(n) for n in folded}
    keep = [n for n in g.node if id(n) not in gone]
    used = {i for n in keep for i in n.input} | {o.name for o in g.output}
    new_inits = [t for t in g.initializer if t.name in used]
    have = {t.name for t in new_inits}
    for n in folded:
        for o in n.output:
            if o in used and o not in have:
                new_inits.append(numpy_helper.from_array(known[o], o))
                have.add(o)
    del g.node[:]
    g.node.extend(keep)
    del g.initializer[:]
    g.initializer.extend(new_inits)
    return len(folded)


def export(model: str, net: nn.Module, path: str, meta: dict, doc: str, ebm_form: str = "concat") -> None:
    net.eval()
    g = graph_module(model, net, ebm_form).eval()
    x = torch.zeros(1, 3, pn.H, pn.W)
    names = OUTPUTS[pn.MODELS[model]]
    tmp = path + ".tmp"
    with torch.no_grad(), warnings.catch_warnings():
        # the TorchScript exporter is deprecated in torch 2.9+, but it is the one that writes opset 9
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(g, (x,), tmp, input_names=["x"], output_names=names, opset_version=OPSET,
                          do_constant_folding=(ebm_form != "reference"), dynamo=False,
                          training=torch.onnx.TrainingMode.EVAL)
    m = onnx.load(tmp)
    os.remove(tmp)
    if ebm_form != "reference":
        fold_constants(m)
    m.ir_version = 4  # as the reference exports and models/contract/*.onnx (IR 4 is ONNX 1.4, opset 9)
    m.doc_string = doc
    m.producer_name = "e2e-steer tools/train"
    del m.metadata_props[:]
    onnx.helper.set_model_props(m, meta)
    onnx.checker.check_model(m, full_check=True)
    with open(path, "wb") as fh:
        fh.write(m.SerializeToString())


def _session(path: str):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    return ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])


def check(model: str, net: nn.Module, path: str, images_u8: np.ndarray, ebm_form: str = "concat") -> dict:
    """onnxruntime vs PyTorch on each image (uint8 NHWC): max abs diff per output."""
    g = graph_module(model, net.eval(), ebm_form).eval()
    s = _session(path)
    names = [o.name for o in s.get_outputs()]
    want = OUTPUTS[pn.MODELS[model]]
    if names != want:
        raise SystemExit(f"FAIL: {path} outputs {names}, contract {want}")
    shapes = {o.name: o.shape for o in s.get_outputs()}
    diff = {n: 0.0 for n in names}
    scale = {n: 0.0 for n in names}
    decoded_mismatch = 0
    grid = pn.grid().numpy()
    for im in images_u8:
        x = (im.astype(np.float32) / 255.0).transpose(2, 0, 1)[None].copy()
        got = s.run(None, {"x": x})
        with torch.no_grad():
            ref = g(torch.from_numpy(x))
        ref = ref if isinstance(ref, tuple) else (ref,)
        for n, a, b in zip(names, got, ref):
            b = b.numpy()
            if a.shape != b.shape:
                raise SystemExit(f"FAIL: {n}: onnxruntime shape {a.shape}, PyTorch {b.shape}")
            diff[n] = max(diff[n], float(np.max(np.abs(a - b))))
            scale[n] = max(scale[n], float(np.max(np.abs(b))))
        # the graph's decoding agrees with the raw head decoded in numpy, exactly
        out = dict(zip(names, got))
        k = pn.MODELS[model]
        raw = {"classification": ("logits", np.argmax), "mdn": ("weights", np.argmax), "ebm": ("energies", np.argmin)}
        if k in raw:  # did onnxruntime pick the same bin / component / candidate as PyTorch?
            name, pick = raw[k]
            decoded_mismatch += int(pick(out[name][0]) != pick(ref[names.index(name)].numpy()[0]))
        if k == "classification":
            node = grid[np.argmax(out["logits"][0])]
        elif k == "mdn":
            node = out["means"][0, np.argmax(out["weights"][0])]
        elif k == "ebm":
            node = grid[np.argmin(out["energies"][0])]
        else:
            node = out["steering"].item()
        if np.float32(node) != np.float32(out["steering"].item()):
            raise SystemExit(f"FAIL: {path}: steering {out['steering']} != raw head decoded {node}")
    return {
        "images": int(len(images_u8)),
        "outputs": {n: shapes[n] for n in names},
        "max_abs_diff": diff,
        "max_abs_value": scale,
        "index_mismatches": decoded_mismatch,
        "bytes": os.path.getsize(path),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoint", help="MODEL.pt written by train.py (state dict + info)")
    ap.add_argument("--out", help="ONNX path (default: beside the checkpoint)")
    ap.add_argument("--data", help="dataset for the check images (default: seeded noise)")
    ap.add_argument("--check-images", type=int, default=32)
    ap.add_argument("--ebm-form", choices=["concat", "reference"], default="concat")
    args = ap.parse_args(argv)
    ck = torch.load(args.checkpoint, map_location="cpu", weights_only=False)
    model = ck["model"]
    net = pn.build(model)
    net.load_state_dict(ck["state_dict"])
    out = args.out or os.path.splitext(args.checkpoint)[0] + ".onnx"
    export(model, net, out, ck["metadata"], ck["doc"], args.ebm_form)
    if args.data:
        import e2e_dataset

        ds = e2e_dataset.Dataset(args.data, check_images=False)
        idx = np.linspace(0, ds.n - 1, min(args.check_images, ds.n)).astype(np.int64)
        imgs = ds.images(idx)
    else:
        imgs = np.random.default_rng(0).integers(0, 256, (args.check_images, pn.H, pn.W, 3), dtype=np.uint8)
    print(json.dumps({"onnx": out, "check": check(model, net, out, imgs, args.ebm_form)}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
