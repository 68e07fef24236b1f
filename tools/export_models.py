#!/usr/bin/env python3
"""Build the PilotNet steering models of e2e-steer as real ONNX graphs.

No torch: the graphs are written with ``onnx.helper`` and the weights with
numpy. The weights are SEEDED RANDOM, NOT TRAINED. A small amount of
structure is imposed on the last layers (and the batch-norm running
statistics are calibrated on synthetic images) so that the decoded angle
depends on the input and spreads over roughly +-1.5 rad; the angles mean
nothing for driving. Only the contracts (names, shapes, units, grids,
decoding) and the numerics are real.

Four of the files (refform_*.onnx, tools/refform_models.py) take the graph
form of the paper authors' exports (UT-ADL/vista-evaluation), node for node,
with these seeded weights (models/README.md, "The reference exports").

Usage:
    tools/export_models.py [--out models/contract]      # write the 13 .onnx files + verify
    tools/export_models.py --check             # regenerate into a temp dir and
                                               # compare bytes with models/contract/ (exit 1
                                               # on any difference)

Reproducible: fixed seeds, numpy's PCG64 generator (platform independent),
calibration in float64 with every calibrated scalar rounded to 4 significant
digits before it is used, deterministic protobuf serialisation. Two runs give
byte-identical files.
"""

from __future__ import annotations

import argparse
import filecmp
import json
import os
import sys
import tempfile

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OPSET = 9
IR_VERSION = 4
H, W = 68, 264
GRID_N = 512
GRID_MIN, GRID_MAX = -4.5, 4.5
LEAKY_ALPHA = 0.01
BN_EPS = 1e-5
N_MDN = 5
TARGET_STD_RAD = 0.7  # std of the calibrated "steering signal" over the calibration set

# One seed per formulation; the two (or three) files of a formulation share it.
SEEDS = {"regression": 1001, "classification": 2002, "mdn": 3003, "ebm": 4004}
# The parameter sets: the four formulations, and the variants the reference forms need
# (refform_mae and refform_classifier share the regression / classification weights).
PARAM_SETS = {
    "regression": {"formulation": "regression"},
    "classification": {"formulation": "classification"},
    "mdn": {"formulation": "mdn"},
    "ebm": {"formulation": "ebm"},
    "mdn_refform": {"formulation": "mdn", "seed": 3013, "last_act": "tanh"},
    "ebm_refform": {"formulation": "ebm", "seed": 4014, "dead": 0.4},
}
CALIB_SEED = 77

# (out_channels, kernel, stride) of the PilotNet backbone
CONVS = [(24, 5, 2), (36, 5, 2), (48, 5, 2), (64, 3, 1), (64, 3, 1)]
N_FEATURES = 64 * 1 * 26  # 1664

NOT_TRAINED = (
    "PilotNet-shaped model with SEEDED RANDOM, NOT TRAINED weights (e2e-steer "
    "tools/export_models.py). The steering angles mean nothing for driving; "
    "only the contract and the numerics are real. Input x float32 [1,3,68,264] "
    "RGB /255 NCHW; steering-wheel angle in rad, positive = left."
)


def grid() -> np.ndarray:
    """The 512 bin centres / EBM candidates, float32(np.linspace(-4.5, 4.5, 512))."""
    return np.linspace(GRID_MIN, GRID_MAX, GRID_N).astype(np.float32)


def r4(x: float) -> float:
    """Round a calibrated scalar to 4 significant digits (reproducibility guard)."""
    return float("%.4g" % float(x))


def r4a(a: np.ndarray) -> np.ndarray:
    return np.array([r4(v) for v in np.asarray(a, dtype=np.float64).ravel()]).reshape(np.shape(a))


# ---------------------------------------------------------------------------
# float64 numpy reference of the network (used for calibration and for checks)


def lrelu(z: np.ndarray) -> np.ndarray:
    return np.where(z >= 0, z, LEAKY_ALPHA * z)


def conv2d(x: np.ndarray, w: np.ndarray, b: np.ndarray, stride: int) -> np.ndarray:
    k = w.shape[2]
    win = np.lib.stride_tricks.sliding_window_view(x, (k, k), axis=(2, 3))
    win = win[:, :, ::stride, ::stride]
    return np.einsum("nchwij,ocij->nohw", win, w, optimize=True) + b[None, :, None, None]


def bn(z: np.ndarray, p: dict, name: str) -> np.ndarray:
    shape = (1, -1, 1, 1) if z.ndim == 4 else (1, -1)
    g, bta, m, v = (p[f"{name}.{k}"].astype(np.float64).reshape(shape) for k in ("gamma", "beta", "mean", "var"))
    return g * (z - m) / np.sqrt(v + BN_EPS) + bta


def f64(p: dict, k: str) -> np.ndarray:
    return p[k].astype(np.float64)


def backbone(x: np.ndarray, p: dict) -> np.ndarray:
    a = x
    for i, (_, _, s) in enumerate(CONVS):
        n = f"conv{i + 1}"
        a = lrelu(bn(conv2d(a, f64(p, f"{n}.weight"), f64(p, f"{n}.bias"), s), p, f"{n}.bn"))
    return a.reshape(a.shape[0], -1)


def fc_trunk(feat: np.ndarray, p: dict, last_act: str = "lrelu") -> np.ndarray:
    a = lrelu(bn(feat @ f64(p, "fc1.weight").T + f64(p, "fc1.bias"), p, "fc1.bn"))
    a = lrelu(bn(a @ f64(p, "fc2.weight").T + f64(p, "fc2.bias"), p, "fc2.bn"))
    z = a @ f64(p, "fc3.weight").T + f64(p, "fc3.bias")
    return np.tanh(z) if last_act == "tanh" else lrelu(z)


def ebm_energies_ref(feat: np.ndarray, p: dict) -> np.ndarray:
    c = grid().astype(np.float64)[:, None]  # [512,1]
    u = (feat @ f64(p, "ebm.fc1.weight_f").T)[:, None, :] + (c @ f64(p, "ebm.fc1.weight_c").T)[None] + f64(p, "ebm.fc1.bias")
    with_bn = "ebm.fc1.bn.gamma" in p  # the reference form has BN after the first two layers
    a = lrelu(bn(u, p, "ebm.fc1.bn") if with_bn else u)
    z = a @ f64(p, "ebm.fc2.weight").T + f64(p, "ebm.fc2.bias")
    a = lrelu(bn(z, p, "ebm.fc2.bn") if with_bn else z)
    a = lrelu(a @ f64(p, "ebm.fc3.weight").T + f64(p, "ebm.fc3.bias"))
    e = a @ f64(p, "ebm.fc4.weight").T + f64(p, "ebm.fc4.bias")
    return e[..., 0]  # [N,512]


# ---------------------------------------------------------------------------
# synthetic calibration / test images (numpy only, no codec in the loop)


def smooth_images(rng: np.random.Generator, n: int) -> np.ndarray:
    """Road-like smooth images: vertical gradient + low-frequency colour fields."""
    out = np.empty((n, 3, H, W))
    yy = np.linspace(0, 1, H)[:, None]
    for i in range(n):
        coarse = rng.uniform(0, 1, (3, 5, 12))
        # bilinear upsample with numpy (np.interp per axis)
        up = np.empty((3, H, W))
        xs = np.linspace(0, 11, W)
        ys = np.linspace(0, 4, H)
        for ch in range(3):
            rows = np.array([np.interp(xs, np.arange(12), coarse[ch, r]) for r in range(5)])
            up[ch] = np.array([np.interp(ys, np.arange(5), rows[:, j]) for j in range(W)]).T
        base = rng.uniform(0.2, 0.8) * (1 - yy) + rng.uniform(0.1, 0.6) * yy
        img = 0.5 * up + 0.5 * base[None] + rng.normal(0, 0.03, (3, H, W))
        out[i] = np.clip(img, 0, 1)
    return out


def calibration_set() -> np.ndarray:
    rng = np.random.default_rng(CALIB_SEED)
    noise = rng.uniform(0, 1, (64, 3, H, W))
    return np.concatenate([noise, smooth_images(rng, 64)])


# ---------------------------------------------------------------------------
# parameters


def he(rng: np.random.Generator, shape: tuple, fan_in: int) -> np.ndarray:
    return rng.standard_normal(shape) * np.sqrt(2.0 / fan_in)


def torch_bias(rng: np.random.Generator, n: int, fan_in: int) -> np.ndarray:
    bound = 1.0 / np.sqrt(fan_in)
    return rng.uniform(-bound, bound, n)


def set_bn(p: dict, rng: np.random.Generator, name: str, z: np.ndarray) -> None:
    """BN eval parameters: running stats calibrated on z, seeded gamma/beta."""
    axes = (0, 2, 3) if z.ndim == 4 else (0,)
    c = z.shape[1]
    p[f"{name}.gamma"] = (1.0 + 0.1 * rng.standard_normal(c)).astype(np.float32)
    p[f"{name}.beta"] = (0.1 * rng.standard_normal(c)).astype(np.float32)
    p[f"{name}.mean"] = r4a(z.mean(axis=axes)).astype(np.float32)
    p[f"{name}.var"] = r4a(z.var(axis=axes)).astype(np.float32)


def make_params(formulation: str, calib: np.ndarray, seed: int | None = None, last_act: str = "lrelu",
                dead: float = 0.0) -> dict:
    """Seeded parameters of one formulation. `seed`, `last_act` (the trunk's last activation,
    "tanh" in the reference MDN) and `dead` (the fraction of dead units, see `kill_units`) make
    the variants of the reference forms; the defaults give the original files' parameters."""
    rng = np.random.default_rng(SEEDS[formulation] if seed is None else seed)
    p: dict = {}
    a = calib
    cin = 3
    for i, (cout, k, s) in enumerate(CONVS):
        n = f"conv{i + 1}"
        fan = cin * k * k
        p[f"{n}.weight"] = he(rng, (cout, cin, k, k), fan).astype(np.float32)
        p[f"{n}.bias"] = torch_bias(rng, cout, fan).astype(np.float32)
        z = conv2d(a, f64(p, f"{n}.weight"), f64(p, f"{n}.bias"), s)
        set_bn(p, rng, f"{n}.bn", z)
        if dead and i > 0:
            kill_units(p, rng, f"{n}.bn", dead)
        a = lrelu(bn(z, p, f"{n}.bn"))
        cin = cout
    feat = a.reshape(a.shape[0], -1)
    assert feat.shape[1] == N_FEATURES, feat.shape

    if formulation == "ebm":
        make_ebm_head(p, rng, feat)
        if dead:
            add_ebm_bn_and_dead_units(p, rng, dead)
        return p

    # FC trunk 1664 -> 100 -BN- 50 -BN- 10
    for name, (nin, nout), use_bn in (("fc1", (N_FEATURES, 100), True), ("fc2", (100, 50), True), ("fc3", (50, 10), False)):
        p[f"{name}.weight"] = he(rng, (nout, nin), nin).astype(np.float32)
        p[f"{name}.bias"] = torch_bias(rng, nout, nin).astype(np.float32)
        if use_bn:
            z = feat @ f64(p, f"{name}.weight").T + f64(p, f"{name}.bias")
            set_bn(p, rng, f"{name}.bn", z)
            feat = lrelu(bn(z, p, f"{name}.bn"))
    h = fc_trunk(a.reshape(a.shape[0], -1), p, last_act)  # [N,10]

    # a calibrated linear "steering signal" s = h.v + b0 with mean 0, std TARGET_STD_RAD
    v = he(rng, (10,), 10)
    s = h @ v
    scale = r4(TARGET_STD_RAD / s.std())
    v = v * scale
    b0 = -r4(s.mean() * scale)

    if formulation == "regression":
        p["head.weight"] = v[None].astype(np.float32)
        p["head.bias"] = np.array([b0], dtype=np.float32)
    elif formulation == "classification":
        # logits_k = 2 beta c_k s - beta c_k^2 + noise: a Gaussian-like bump around s
        beta = 2.0
        c = grid().astype(np.float64)
        noise_w = rng.standard_normal((GRID_N, 10)) * 0.005
        noise_b = rng.standard_normal(GRID_N) * 0.01
        p["head.weight"] = (2 * beta * c[:, None] * v[None] + noise_w).astype(np.float32)
        p["head.bias"] = (2 * beta * c * b0 - beta * c * c + noise_b).astype(np.float32)
    elif formulation == "mdn":
        # 5 components with different gains / offsets around s; weight logits random
        gains = 1.0 + 0.2 * rng.standard_normal(N_MDN)
        offs = np.linspace(-0.6, 0.6, N_MDN) + 0.05 * rng.standard_normal(N_MDN)
        wm = gains[:, None] * v[None] + rng.standard_normal((N_MDN, 10)) * 0.05
        p["mdn.mean.weight"] = wm.astype(np.float32)
        p["mdn.mean.bias"] = (gains * b0 + offs).astype(np.float32)
        wl = he(rng, (N_MDN, 10), 10)
        lz = h @ wl.T
        lscale = r4(1.5 / lz.std())
        p["mdn.logit.weight"] = (wl * lscale).astype(np.float32)
        p["mdn.logit.bias"] = (-r4a(lz.mean(axis=0) * lscale)).astype(np.float32)
        ws = he(rng, (N_MDN, 10), 10) * 0.05
        p["mdn.logsigma.weight"] = ws.astype(np.float32)
        p["mdn.logsigma.bias"] = np.log(rng.uniform(0.05, 0.3, N_MDN)).astype(np.float32)
    else:
        raise ValueError(formulation)
    return p


def make_ebm_head(p: dict, rng: np.random.Generator, feat: np.ndarray) -> None:
    """EBM head 1665 -> 100 -> 50 -> 10 -> 1 (LeakyReLU between, no BN).

    Input-convex in the candidate: layers 2..4 have non-negative weights and
    LeakyReLU is increasing and convex, so the energy is a convex piecewise
    linear function of the candidate c; first-layer unit j has its kink at
    t_j(x) = s(x) + tau_j + noise_j(x) where s(x) is a calibrated random
    projection of the conv features. The argmin therefore moves with the input.
    """
    nin = N_FEATURES
    pdir = he(rng, (nin,), nin)
    s = feat @ pdir
    scale = r4(TARGET_STD_RAD / s.std())
    pdir = pdir * scale
    off = -r4(s.mean() * scale)
    sign = np.where(np.arange(100) % 2 == 0, 1.0, -1.0)
    wc = sign * (0.5 + np.abs(rng.standard_normal(100)))
    tau = 0.3 * rng.standard_normal(100)
    noise = he(rng, (100, nin), nin)
    nz = feat @ noise.T
    nscale = r4(0.3 / nz.std())
    noise = noise * nscale
    noff = -r4a(nz.mean(axis=0) * nscale)
    # u_j = wc_j * (c - t_j),  t_j = s + tau_j + noise_j
    p["ebm.fc1.weight_f"] = (-(wc[:, None]) * (pdir[None] + noise)).astype(np.float32)
    p["ebm.fc1.weight_c"] = wc[:, None].astype(np.float32)  # [100,1]
    p["ebm.fc1.bias"] = (-wc * (off + tau + noff)).astype(np.float32)
    for name, (n_in, n_out) in (("ebm.fc2", (100, 50)), ("ebm.fc3", (50, 10)), ("ebm.fc4", (10, 1))):
        p[f"{name}.weight"] = np.abs(he(rng, (n_out, n_in), n_in)).astype(np.float32)
        p[f"{name}.bias"] = torch_bias(rng, n_out, n_in).astype(np.float32)


DENORMAL = 1e-39  # below float32's smallest normal, 1.18e-38


def kill_units(p: dict, rng: np.random.Generator, bn_name: str, frac: float) -> None:
    """Dead units, as training leaves them in the reference EBM exports: a BN scale (and shift)
    of denormal size, so the unit's output, and its folded Conv weights, are denormal floats."""
    c = p[f"{bn_name}.gamma"].size
    dead = rng.choice(c, int(round(frac * c)), replace=False)
    p[f"{bn_name}.gamma"][dead] = (DENORMAL * rng.uniform(0.1, 1.0, dead.size)).astype(np.float32)
    p[f"{bn_name}.beta"][dead] = (DENORMAL * rng.standard_normal(dead.size)).astype(np.float32)


def add_ebm_bn_and_dead_units(p: dict, rng: np.random.Generator, frac: float) -> None:
    """The reference EBM head: BatchNorm after its first two layers, and many dead units.

    BN 1 is a positive scale per unit (its running mean makes the shift zero), so the
    first-layer kinks stay where `make_ebm_head` put them; BN 2 is a positive affine map.
    Both keep the energy convex in the candidate. A fraction `frac` of the units of each
    layer is dead: weights, bias and BN parameters of denormal size (as in ebm-512-s1, where
    most first- and second-layer weights are denormal floats).
    """
    for name, n in (("ebm.fc1.bn", 100), ("ebm.fc2.bn", 50)):
        gamma = rng.uniform(0.8, 1.25, n)
        var = rng.uniform(0.5, 2.0, n)
        beta = (0.1 if name == "ebm.fc1.bn" else 0.05) * rng.standard_normal(n)
        mean = beta * np.sqrt(var + BN_EPS) / gamma if name == "ebm.fc1.bn" else 0.1 * rng.standard_normal(n)
        for k, v in (("gamma", gamma), ("beta", beta), ("mean", mean), ("var", var)):
            p[f"{name}.{k}"] = v.astype(np.float32)
    for layer, bn_name, n, nxt in (("ebm.fc1", "ebm.fc1.bn", 100, "ebm.fc2"),
                                   ("ebm.fc2", "ebm.fc2.bn", 50, "ebm.fc3")):
        dead = np.sort(rng.choice(n, int(round(frac * n)), replace=False))
        tiny = lambda shape: DENORMAL * rng.uniform(-1.0, 1.0, shape)  # noqa: E731
        keys = ("weight_f", "weight_c", "bias") if layer == "ebm.fc1" else ("weight", "bias")
        for k in keys:
            arr = p[f"{layer}.{k}"].astype(np.float64)
            arr[dead] = tiny(arr[dead].shape)
            p[f"{layer}.{k}"] = arr.astype(np.float32)
        for k in ("gamma", "beta", "mean", "var"):
            arr = p[f"{bn_name}.{k}"].astype(np.float64)
            arr[dead] = np.abs(tiny(dead.size)) if k in ("gamma", "var") else tiny(dead.size)
            p[f"{bn_name}.{k}"] = arr.astype(np.float32)
        w = p[f"{nxt}.weight"].astype(np.float64)
        w[:, dead] = np.abs(tiny(w[:, dead].shape))  # non-negative: the energy stays convex
        p[f"{nxt}.weight"] = w.astype(np.float32)


# ---------------------------------------------------------------------------
# ONNX graph construction


class G:
    def __init__(self, p: dict):
        self.p = p
        self.nodes: list = []
        self.inits: dict = {}
        self.n = 0

    def init(self, name: str, arr: np.ndarray) -> str:
        if name not in self.inits:
            self.inits[name] = numpy_helper.from_array(np.ascontiguousarray(arr), name)
        return name

    def param(self, name: str) -> str:
        return self.init(name, self.p[name])

    def op(self, op: str, inputs: list, out: str | None = None, **attrs) -> str:
        self.n += 1
        out = out or f"{op.lower()}_{self.n}"
        self.nodes.append(helper.make_node(op, inputs, [out], name=f"{op}_{self.n}", **attrs))
        return out

    def bn(self, x: str, name: str) -> str:
        ins = [self.param(f"{name}.{k}") for k in ("gamma", "beta", "mean", "var")]
        return self.op("BatchNormalization", [x] + ins, epsilon=BN_EPS)

    def lrelu(self, x: str) -> str:
        return self.op("LeakyRelu", [x], alpha=LEAKY_ALPHA)

    def gemm(self, x: str, name: str, out: str | None = None) -> str:
        return self.op("Gemm", [x, self.param(f"{name}.weight"), self.param(f"{name}.bias")], out, transB=1)

    def backbone(self) -> str:
        a = "x"
        for i, (_, k, s) in enumerate(CONVS):
            n = f"conv{i + 1}"
            a = self.op("Conv", [a, self.param(f"{n}.weight"), self.param(f"{n}.bias")],
                        kernel_shape=[k, k], strides=[s, s], pads=[0, 0, 0, 0])
            a = self.lrelu(self.bn(a, f"{n}.bn"))
        return self.op("Flatten", [a], "features", axis=1)

    def trunk(self, feat: str) -> str:
        a = self.lrelu(self.bn(self.gemm(feat, "fc1"), "fc1.bn"))
        a = self.lrelu(self.bn(self.gemm(a, "fc2"), "fc2.bn"))
        return self.lrelu(self.gemm(a, "fc3"))

    def model(self, outputs: list, formulation: str, contract: str) -> onnx.ModelProto:
        x = helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, H, W])
        outs = [helper.make_tensor_value_info(n, TensorProto.FLOAT, s) for n, s in outputs]
        graph = helper.make_graph(self.nodes, f"pilotnet_{formulation}_{contract}", [x], outs,
                                  initializer=[self.inits[k] for k in self.inits])
        m = helper.make_model(graph, producer_name="e2e-steer tools/export_models.py", producer_version="1",
                              opset_imports=[helper.make_opsetid("", OPSET)], doc_string=NOT_TRAINED)
        m.ir_version = IR_VERSION
        meta = {
            "e2e_steer.formulation": formulation,
            "e2e_steer.contract": contract,
            "e2e_steer.trained": "false (seeded random weights)",
            "e2e_steer.seed": str(SEEDS[formulation]),
            "e2e_steer.units": "steering-wheel angle rad, positive = left",
        }
        if formulation in ("classification", "ebm"):
            meta["e2e_steer.grid"] = f"float32(numpy.linspace({GRID_MIN}, {GRID_MAX}, {GRID_N}))"
        helper.set_model_props(m, meta)
        return m


def build(formulation: str, contract: str, p: dict) -> onnx.ModelProto:
    g = G(p)
    feat = g.backbone()
    if formulation == "regression":
        h = g.trunk(feat)
        name = "steering" if contract == "decoded" else "raw"
        g.gemm(h, "head", name)
        return g.model([(name, [1, 1])], formulation, contract)
    if formulation == "classification":
        h = g.trunk(feat)
        if contract == "raw":
            g.gemm(h, "head", "logits")
            return g.model([("logits", [1, GRID_N])], formulation, contract)
        logits = g.gemm(h, "head", "logits")
        idx = g.op("ArgMax", [logits], axis=1, keepdims=0)  # [1] int64
        g.op("Gather", [g.init("grid", grid()), idx], "steering", axis=0)  # [1]
        return g.model([("steering", [1])], formulation, contract)
    if formulation == "mdn":
        h = g.trunk(feat)
        logit = g.gemm(h, "mdn.logit")
        weights = g.op("Softmax", [logit], "weights", axis=1)
        means = g.gemm(h, "mdn.mean", "means")
        if contract == "raw":
            g.op("Exp", [g.gemm(h, "mdn.logsigma")], "sigmas")
            return g.model([("weights", [1, N_MDN]), ("means", [1, N_MDN]), ("sigmas", [1, N_MDN])],
                           formulation, contract)
        flat = g.init("shape_5", np.array([N_MDN], dtype=np.int64))
        idx = g.op("ArgMax", [g.op("Reshape", [weights, flat])], axis=0, keepdims=0)  # rank 0 int64
        g.op("Gather", [g.op("Reshape", [means, flat]), idx], "steering", axis=0)  # rank 0
        return g.model([("steering", [])], formulation, contract)
    if formulation == "ebm":
        cand = g.init("candidates", grid()[:, None])  # [512,1]
        if contract == "concat":
            w1 = np.concatenate([p["ebm.fc1.weight_f"], p["ebm.fc1.weight_c"]], axis=1)  # [100,1665]
            rows = g.op("Expand", [feat, g.init("expand_shape", np.array([GRID_N, N_FEATURES], dtype=np.int64))])
            xc = g.op("Concat", [rows, cand], axis=1)  # [512,1665]
            a = g.op("Gemm", [xc, g.init("ebm.fc1.weight", w1), g.param("ebm.fc1.bias")], transB=1)
        else:
            fpart = g.op("Gemm", [feat, g.param("ebm.fc1.weight_f"), g.param("ebm.fc1.bias")], transB=1)  # [1,100]
            wct = g.init("ebm.fc1.weight_c_t", np.ascontiguousarray(p["ebm.fc1.weight_c"].T))  # [1,100]
            cpart = g.op("MatMul", [cand, wct])  # [512,100]
            a = g.op("Add", [cpart, fpart])  # broadcast [512,100]
        a = g.lrelu(a)
        a = g.lrelu(g.gemm(a, "ebm.fc2"))
        a = g.lrelu(g.gemm(a, "ebm.fc3"))
        e = g.gemm(a, "ebm.fc4")  # [512,1]
        energies = g.op("Reshape", [e, g.init("shape_1x512", np.array([1, GRID_N], dtype=np.int64))], "energies")
        if contract == "energies":
            return g.model([("energies", [1, GRID_N])], formulation, contract)
        idx = g.op("ArgMin", [energies], axis=1, keepdims=1)  # [1,1] int64
        g.op("Gather", [g.init("grid", grid()), idx], "steering", axis=0)  # [1,1]
        return g.model([("steering", [1, 1]), ("energies", [1, GRID_N])], formulation, contract)
    raise ValueError(formulation)


FILES = [
    ("regression.onnx", "regression", "decoded"),
    ("regression_raw.onnx", "regression", "raw"),
    ("classification.onnx", "classification", "decoded"),
    ("classification_logits.onnx", "classification", "raw"),
    ("mdn.onnx", "mdn", "decoded"),
    ("mdn_raw.onnx", "mdn", "raw"),
    ("ebm.onnx", "ebm", "decoded"),
    ("ebm_concat.onnx", "ebm", "concat"),
    ("ebm_energies.onnx", "ebm", "energies"),
]

# The reference exports' forms (tools/refform_models.py): file, parameter set, the
# reference file whose graph it reproduces.
REFFORM_FILES = [
    ("refform_mae.onnx", "regression", "mae-s2.onnx"),
    ("refform_classifier.onnx", "classification", "classifier-512.onnx"),
    ("refform_mdn.onnx", "mdn_refform", "mdn-5-s1.onnx"),
    ("refform_ebm.onnx", "ebm_refform", "ebm-512-s1.onnx, ebm-normal-1-s1.onnx, ebm-spatial-0-s2.onnx"),
]
ALL_FILES = [f for f, _, _ in FILES] + [f for f, _, _ in REFFORM_FILES]


def build_refform(fname: str, key: str, reference: str, p: dict) -> onnx.ModelProto:
    import refform_models as rf

    formulation = PARAM_SETS[key]["formulation"]
    seed = PARAM_SETS[key].get("seed", SEEDS[formulation])
    meta = {
        "e2e_steer.formulation": "steering",
        "e2e_steer.contract": "refform",
        "e2e_steer.form": f"the graph of the paper authors' export {reference} (UT-ADL/vista-evaluation), "
                          "with seeded weights",
        "e2e_steer.trained": "false (seeded random weights)",
        "e2e_steer.seed": str(seed),
        "e2e_steer.units": "steering-wheel angle rad, positive = left",
    }
    if formulation in ("classification", "ebm"):
        meta["e2e_steer.grid"] = f"float32(numpy.linspace({GRID_MIN}, {GRID_MAX}, {GRID_N}))"
    kw = {"doc": NOT_TRAINED, "meta": meta, "opset": OPSET, "ir": IR_VERSION}
    if fname == "refform_mae.onnx":
        return rf.mae(p, **kw)
    if fname == "refform_classifier.onnx":
        return rf.classifier(p, grid(), **kw)
    if fname == "refform_mdn.onnx":
        return rf.mdn(p, N_MDN, **kw)
    if fname == "refform_ebm.onnx":
        return rf.ebm(p, grid(), **kw)
    raise ValueError(fname)


def generate(out_dir: str, log=print) -> dict:
    os.makedirs(out_dir, exist_ok=True)
    calib = calibration_set()
    params = {k: make_params(calib=calib, **v) for k, v in PARAM_SETS.items()}
    models = [(fname, build(form, contract, params[form])) for fname, form, contract in FILES]
    models += [(fname, build_refform(fname, key, ref, params[key])) for fname, key, ref in REFFORM_FILES]
    for fname, m in models:
        onnx.checker.check_model(m)
        with open(os.path.join(out_dir, fname), "wb") as fh:
            fh.write(m.SerializeToString(deterministic=True))
        log(f"wrote {fname} ({os.path.getsize(os.path.join(out_dir, fname))} bytes)")
    return params


# ---------------------------------------------------------------------------
# verification


def session(path: str):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    return ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])


def run(sess, x: np.ndarray) -> list[dict]:
    return [dict(zip([o.name for o in sess.get_outputs()], sess.run(None, {"x": xi[None].astype(np.float32)}))) for xi in x]


def param_count(path: str) -> int:
    m = onnx.load(path)
    return int(sum(np.prod(t.dims) for t in m.graph.initializer if t.data_type == TensorProto.FLOAT and t.name not in ("grid", "candidates")))


def verify(out_dir: str, params: dict) -> dict:
    rng = np.random.default_rng(12345)
    tests = {
        "uniform_noise": rng.uniform(0, 1, (48, 3, H, W)),
        "smooth_synthetic": smooth_images(rng, 16),
    }
    x20 = tests["uniform_noise"][:20]
    s = {f: session(os.path.join(out_dir, f)) for f, _, _ in FILES}
    for f, _, _ in FILES:
        m = onnx.load(os.path.join(out_dir, f))
        onnx.checker.check_model(m, full_check=True)
    gr = grid()
    report: dict = {"files": {}, "spread": {}}
    for f, _, _ in FILES:
        path = os.path.join(out_dir, f)
        report["files"][f] = {"bytes": os.path.getsize(path), "params": param_count(path)}

    # graph decoding == raw head + numpy decoding, exactly
    def decoded(f, xs):
        return np.array([np.asarray(o["steering"]).item() for o in run(s[f], xs)])

    def node_decode(f, xs):
        outs = run(s[f], xs)
        if f == "regression_raw.onnx":
            return np.array([o["raw"].item() for o in outs])
        if f == "classification_logits.onnx":
            return np.array([gr[int(np.argmax(o["logits"][0]))] for o in outs])
        if f == "mdn_raw.onnx":
            return np.array([o["means"][0, int(np.argmax(o["weights"][0]))] for o in outs])
        if f == "ebm_energies.onnx":
            return np.array([gr[int(np.argmin(o["energies"][0]))] for o in outs])
        raise ValueError(f)

    for dec, raw in (("regression.onnx", "regression_raw.onnx"), ("classification.onnx", "classification_logits.onnx"),
                     ("mdn.onnx", "mdn_raw.onnx"), ("ebm.onnx", "ebm_energies.onnx"), ("ebm_concat.onnx", "ebm_energies.onnx")):
        a, b = decoded(dec, x20), node_decode(raw, x20)
        if not np.array_equal(a.astype(np.float32), b.astype(np.float32)):
            raise SystemExit(f"FAIL: {dec} decoded != {raw} + numpy decoding: {a} vs {b}")
    # mdn raw sanity
    for o in run(s["mdn_raw.onnx"], x20):
        if not (np.all(o["sigmas"] > 0) and abs(float(o["weights"].sum()) - 1) < 1e-5):
            raise SystemExit("FAIL: mdn_raw sigmas/weights contract")
    # ebm split and concat agree
    e_split = np.array([o["energies"][0] for o in run(s["ebm.onnx"], x20)])
    e_cat = np.array([o["energies"][0] for o in run(s["ebm_concat.onnx"], x20)])
    rel = float(np.max(np.abs(e_split - e_cat)) / np.max(np.abs(e_split)))
    if rel > 1e-5:
        raise SystemExit(f"FAIL: ebm split vs concat energies differ, rel {rel}")
    report["ebm_split_vs_concat_max_rel_diff"] = rel
    # onnxruntime agrees with the float64 numpy reference of the intended architecture
    xr = x20[:4]
    feat_p = {f: backbone(xr, params[f]) for f in SEEDS}
    ref = {
        "regression.onnx": fc_trunk(feat_p["regression"], params["regression"]) @ f64(params["regression"], "head.weight").T
        + f64(params["regression"], "head.bias"),
        "classification_logits.onnx": fc_trunk(feat_p["classification"], params["classification"])
        @ f64(params["classification"], "head.weight").T + f64(params["classification"], "head.bias"),
        "ebm_energies.onnx": ebm_energies_ref(feat_p["ebm"], params["ebm"]),
    }
    for f, r in ref.items():
        got = np.array([next(iter(o.values()))[0] for o in run(s[f], xr)]).reshape(r.shape)
        err = float(np.max(np.abs(got - r)) / (np.max(np.abs(r)) + 1e-12))
        if err > 1e-4:
            raise SystemExit(f"FAIL: {f} onnxruntime vs numpy float64 reference rel err {err}")
        report.setdefault("ort_vs_numpy_f64_max_rel_err", {})[f] = err
    # spread of the decoded angles
    for name, xs in tests.items():
        for f in ("regression.onnx", "classification.onnx", "mdn.onnx", "ebm.onnx"):
            a = decoded(f, xs)
            report["spread"].setdefault(name, {})[f] = {
                "n": len(a), "min": round(float(a.min()), 3), "max": round(float(a.max()), 3),
                "std": round(float(a.std()), 3), "distinct": int(len(np.unique(a))),
            }
    report["refform"] = verify_refform(out_dir, params, tests, s)
    return report


def denormals(path: str) -> int:
    """How many float32 weights of the file are denormal (non-zero, below the smallest normal)."""
    m = onnx.load(path)
    tiny = np.finfo(np.float32).tiny
    return int(sum(np.sum((a != 0) & (np.abs(a) < tiny)) for a in
                   (numpy_helper.to_array(t) for t in m.graph.initializer) if a.dtype == np.float32))


def verify_refform(out_dir: str, params: dict, tests: dict, s: dict) -> dict:
    """The reference-form files against their plain twins and the float64 numpy reference."""
    rng = np.random.default_rng(54321)
    x20 = rng.uniform(0, 1, (20, 3, H, W))
    rs = {f: session(os.path.join(out_dir, f)) for f, _, _ in REFFORM_FILES}
    report: dict = {}
    for f, _, _ in REFFORM_FILES:
        path = os.path.join(out_dir, f)
        m = onnx.load(path)
        onnx.checker.check_model(m, full_check=True)
        report[f] = {"bytes": os.path.getsize(path), "outputs": [o.name for o in m.graph.output],
                     "nodes": len(m.graph.node), "denormal_weights": denormals(path)}

    def first(f, xs, name):
        return np.array([np.asarray(o[name]).ravel() for o in run(rs[f], xs)])

    # mae: the regression weights, BN folded into the convs: the same angle to float rounding.
    a, b = first("refform_mae.onnx", x20, "78")[:, 0], np.array([o["steering"].item() for o in run(s["regression.onnx"], x20)])
    err = float(np.max(np.abs(a - b)))
    if err > 1e-4:
        raise SystemExit(f"FAIL: refform_mae vs regression.onnx: {err}")
    report["refform_mae.onnx"]["max_abs_diff_vs_regression_onnx"] = err
    # classifier: the classification weights: the same bin.
    a, b = first("refform_classifier.onnx", x20, "81")[:, 0], np.array([o["steering"].item() for o in run(s["classification.onnx"], x20)])
    if not np.array_equal(a, b):
        raise SystemExit(f"FAIL: refform_classifier vs classification.onnx: {a} vs {b}")
    # mdn: the mean of the component with the largest pi, numpy float64, tanh trunk.
    pm = params["mdn_refform"]
    h = fc_trunk(backbone(x20, pm), pm, "tanh")
    pi = h @ f64(pm, "mdn.logit.weight").T + f64(pm, "mdn.logit.bias")
    mu = h @ f64(pm, "mdn.mean.weight").T + f64(pm, "mdn.mean.bias")
    want = mu[np.arange(len(mu)), np.argmax(pi, axis=1)]
    got = first("refform_mdn.onnx", x20, "105")[:, 0]
    err = float(np.max(np.abs(got - want)))
    if err > 1e-4:
        raise SystemExit(f"FAIL: refform_mdn vs numpy: {err}")
    report["refform_mdn.onnx"]["max_abs_diff_vs_numpy_f64"] = err
    # ebm: energies against numpy float64, the angle = the grid value at their argmin.
    pe = params["ebm_refform"]
    e_ref = ebm_energies_ref(backbone(x20, pe), pe)
    e = first("refform_ebm.onnx", x20, "onnx::ArgMin_132")
    err = float(np.max(np.abs(e - e_ref)) / np.max(np.abs(e_ref)))
    if err > 1e-4:
        raise SystemExit(f"FAIL: refform_ebm energies vs numpy rel {err}")
    angle = first("refform_ebm.onnx", x20, "156")[:, 0]
    if not np.array_equal(angle, grid()[np.argmin(e, axis=1)]):
        raise SystemExit("FAIL: refform_ebm angle is not the grid value at the argmin of its energies")
    report["refform_ebm.onnx"]["energies_rel_err_vs_numpy_f64"] = err
    # spread of the decoded angles
    for name, xs in tests.items():
        for f, out in (("refform_mae.onnx", "78"), ("refform_classifier.onnx", "81"), ("refform_mdn.onnx", "105"),
                       ("refform_ebm.onnx", "156")):
            a = first(f, xs, out).ravel()
            report[f].setdefault("spread", {})[name] = {
                "min": round(float(a.min()), 3), "max": round(float(a.max()), 3),
                "std": round(float(a.std()), 3), "distinct": int(len(np.unique(a))), "n": len(a)}
    return report


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "models", "contract"))
    ap.add_argument("--check", action="store_true", help="regenerate into a temp dir and compare with --out")
    ap.add_argument("--no-verify", action="store_true")
    args = ap.parse_args()
    out = os.path.normpath(args.out)
    if args.check:
        with tempfile.TemporaryDirectory() as tmp:
            generate(tmp, log=lambda *_: None)
            bad = []
            for f in ALL_FILES:
                a, b = os.path.join(tmp, f), os.path.join(out, f)
                if not os.path.exists(b) or not filecmp.cmp(a, b, shallow=False):
                    bad.append(f)
            if bad:
                print(f"DIFFERENT from regenerated: {bad}", file=sys.stderr)
                return 1
            print(f"OK: {len(ALL_FILES)} files in {out} are byte-identical to a fresh generation")
            return 0
    params = generate(out)
    if not args.no_verify:
        print(json.dumps(verify(out, params), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
