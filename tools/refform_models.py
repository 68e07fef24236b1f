"""Graphs in the form of the paper authors' ONNX exports, for tools/export_models.py.

The authors' exports (UT-ADL/vista-evaluation, models/*.onnx: mae-s2,
classifier-512, mdn-5-s1, ebm-*; torch.onnx.export from PyTorch 1.11,
opset 9, IR 4) carry no licence, so they are not in this repository. These
builders write graphs with the same ops, attributes, node order and naming
style (node `Op_<index>`, values `input.<n>` / `onnx::<Consumer>_<n>`,
outputs named by numbers), with e2e-steer's seeded weights instead of
theirs. The inspection they were written from is in models/README.md
("The reference exports").

As in a torch export of a model in eval mode, each Conv carries its
BatchNorm folded in (`fold_conv_bn`); the fully connected trunk keeps its
BatchNormalization nodes (epsilon 1e-5, momentum 0.9).
"""

from __future__ import annotations

import numpy as np
from onnx import TensorProto, helper, numpy_helper

BN_EPS = 1e-5
LEAKY = 0.01
CONVS = [(5, 2), (5, 2), (5, 2), (3, 1), (3, 1)]


def fold_conv_bn(p: dict) -> dict:
    """Conv + BatchNorm (eval) -> one Conv, in float64, as torch's exporter folds them."""
    out = {}
    for i in range(len(CONVS)):
        n = f"conv{i + 1}"
        g, b, m, v = (p[f"{n}.bn.{k}"].astype(np.float64) for k in ("gamma", "beta", "mean", "var"))
        s = g / np.sqrt(v + BN_EPS)
        out[f"{n}.weight"] = (p[f"{n}.weight"].astype(np.float64) * s[:, None, None, None]).astype(np.float32)
        out[f"{n}.bias"] = ((p[f"{n}.bias"].astype(np.float64) - m) * s + b).astype(np.float32)
    return out


class Graph:
    """Nodes named `Op_<index>` in order, as torch names them."""

    def __init__(self):
        self.nodes: list = []
        self.inits: list = []

    def op(self, op: str, inputs: list, outputs, **attrs) -> None:
        outs = [outputs] if isinstance(outputs, str) else list(outputs)
        self.nodes.append(helper.make_node(op, inputs, outs, name=f"{op}_{len(self.nodes)}", **attrs))

    def const(self, out: str, value) -> None:
        arr = np.asarray(value)
        self.op("Constant", [], out, value=numpy_helper.from_array(arr, ""))

    def init(self, name: str, arr: np.ndarray) -> str:
        self.inits.append(numpy_helper.from_array(np.ascontiguousarray(arr), name))
        return name

    def conv_backbone(self, names: list, flatten_out: str, feat_out: str) -> None:
        """5 x (Conv with folded BN -> LeakyRelu) -> Flatten; `names`: the 10 weight names."""
        acts = ["x", "input.4", "input.8", "input.16", "input.20", "input.28", "input.32",
                "input.40", "input.44", "input.52", flatten_out]
        for i, (k, s) in enumerate(CONVS):
            w, b = names[2 * i], names[2 * i + 1]
            self.op("Conv", [acts[2 * i], w, b], acts[2 * i + 1], dilations=[1, 1], group=1,
                    kernel_shape=[k, k], pads=[0, 0, 0, 0], strides=[s, s])
            self.op("LeakyRelu", [acts[2 * i + 1]], acts[2 * i + 2], alpha=LEAKY)
        self.op("Flatten", [flatten_out], feat_out, axis=1)

    def gemm(self, x: str, w: str, b: str, out: str) -> None:
        self.op("Gemm", [x, w, b], out, alpha=1.0, beta=1.0, transB=1)

    def bn(self, x: str, prefix: str, out: str) -> None:
        ins = [f"{prefix}.weight", f"{prefix}.bias", f"{prefix}.running_mean", f"{prefix}.running_var"]
        self.op("BatchNormalization", [x] + ins, out, epsilon=BN_EPS, momentum=0.9)

    def shape_of(self, values: list, consts: list, unsqueezed: list, out: str) -> None:
        """Constant scalars -> Unsqueeze(axes 0) each -> Concat: torch's way to build a shape."""
        for c, v in zip(consts, values):
            self.const(c, np.array(v, dtype=np.int64))
        for c, u in zip(consts, unsqueezed):
            self.op("Unsqueeze", [c], u, axes=[0])
        self.op("Concat", unsqueezed, out, axis=0)


def bn_inits(g: Graph, prefix: str, p: dict, src: str) -> None:
    for k, t in (("weight", "gamma"), ("bias", "beta"), ("running_mean", "mean"), ("running_var", "var")):
        g.init(f"{prefix}.{k}", p[f"{src}.{t}"])


def trunk_inits(g: Graph, prefix: str, p: dict) -> None:
    """The FC trunk's weights under torch's names, in module order: `<prefix>.0` Gemm,
    `.1` BN, `.3` Gemm, `.4` BN, `.6` Gemm."""
    for idx, src in (("0", "fc1"), ("3", "fc2"), ("6", "fc3")):
        g.init(f"{prefix}.{idx}.weight", p[f"{src}.weight"])
        g.init(f"{prefix}.{idx}.bias", p[f"{src}.bias"])
        if src != "fc3":
            bn_inits(g, f"{prefix}.{int(idx) + 1}", p, f"{src}.bn")


def trunk(g: Graph, prefix: str, feat: str, gemm_ins: list, last_act: str, last_out: str) -> None:
    """Gemm 100 -> BN -> LeakyRelu -> Gemm 50 -> BN -> LeakyRelu -> Gemm 10 -> LeakyRelu or Tanh."""
    g.gemm(feat, f"{prefix}.0.weight", f"{prefix}.0.bias", "input.56")
    g.bn("input.56", f"{prefix}.1", "input.60")
    g.op("LeakyRelu", ["input.60"], gemm_ins[0], alpha=LEAKY)
    g.gemm(gemm_ins[0], f"{prefix}.3.weight", f"{prefix}.3.bias", "input.64")
    g.bn("input.64", f"{prefix}.4", "input.68")
    g.op("LeakyRelu", ["input.68"], gemm_ins[1], alpha=LEAKY)
    g.gemm(gemm_ins[1], f"{prefix}.6.weight", f"{prefix}.6.bias", gemm_ins[2])
    if last_act == "tanh":
        g.op("Tanh", [gemm_ins[2]], last_out)
    else:
        g.op("LeakyRelu", [gemm_ins[2]], last_out, alpha=LEAKY)


def conv_inits(g: Graph, conv: dict, first: int) -> list:
    """Folded conv weights named as torch numbers them (`onnx::Conv_<n>`, two per layer, one skipped)."""
    names = []
    for i in range(len(CONVS)):
        w, b = f"onnx::Conv_{first + 3 * i}", f"onnx::Conv_{first + 3 * i + 1}"
        g.init(w, conv[f"conv{i + 1}.weight"])
        g.init(b, conv[f"conv{i + 1}.bias"])
        names += [w, b]
    return names


def finish(g: Graph, outputs: list, name: str, doc: str, meta: dict, opset: int, ir: int):
    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, 68, 264])
    outs = [helper.make_tensor_value_info(n, TensorProto.FLOAT, s) for n, s in outputs]
    graph = helper.make_graph(g.nodes, name, [x], outs, initializer=g.inits)
    m = helper.make_model(graph, producer_name="e2e-steer tools/export_models.py", producer_version="1",
                          opset_imports=[helper.make_opsetid("", opset)], doc_string=doc)
    m.ir_version = ir
    helper.set_model_props(m, meta)
    return m


def mae(p: dict, **kw):
    """mae-s2's form: backbone, trunk, Gemm 10 -> 1, output `78` [1, 1]."""
    g = Graph()
    trunk_inits(g, "regressor", p)
    g.init("regressor.8.weight", p["head.weight"])
    g.init("regressor.8.bias", p["head.bias"])
    names = conv_inits(g, fold_conv_bn(p), 80)
    g.conv_backbone(names, "onnx::Flatten_68", "onnx::Gemm_69")
    trunk(g, "regressor", "onnx::Gemm_69", ["onnx::Gemm_72", "onnx::Gemm_75", "input.72"], "lrelu", "onnx::Gemm_77")
    g.gemm("onnx::Gemm_77", "regressor.8.weight", "regressor.8.bias", "78")
    return finish(g, [("78", [1, 1])], "pilotnet_regression_refform", **kw)


def classifier(p: dict, grid: np.ndarray, **kw):
    """classifier-512's form: Gemm 10 -> 512, ArgMax, Gather from a Constant grid, output `81` [1]."""
    g = Graph()
    trunk_inits(g, "model.classifier", p)
    g.init("model.classifier.8.weight", p["head.weight"])
    g.init("model.classifier.8.bias", p["head.bias"])
    names = conv_inits(g, fold_conv_bn(p), 83)
    g.conv_backbone(names, "onnx::Flatten_68", "onnx::Gemm_69")
    trunk(g, "model.classifier", "onnx::Gemm_69", ["onnx::Gemm_72", "onnx::Gemm_75", "input.72"], "lrelu",
          "onnx::Gemm_77")
    g.gemm("onnx::Gemm_77", "model.classifier.8.weight", "model.classifier.8.bias", "onnx::ArgMax_78")
    g.op("ArgMax", ["onnx::ArgMax_78"], "onnx::Gather_79", axis=1, keepdims=0)
    g.const("onnx::Gather_80", grid)
    g.op("Gather", ["onnx::Gather_80", "onnx::Gather_79"], "81", axis=0)
    return finish(g, [("81", [1])], "pilotnet_classification_refform", **kw)


def mdn(p: dict, k: int, **kw):
    """mdn-5-s1's form: trunk ending in Tanh, Gemms `pi` and `mu`, the mean of the heaviest
    component picked by ArgMax -> OneHot -> Mul -> ReduceSum, then a Squeeze without axes:
    output `105`, a scalar."""
    g = Graph()
    trunk_inits(g, "model.regressor", p)
    g.init("model.regressor.8.pi.weight", p["mdn.logit.weight"])
    g.init("model.regressor.8.pi.bias", p["mdn.logit.bias"])
    g.init("model.regressor.8.mu.weight", p["mdn.mean.weight"])
    g.init("model.regressor.8.mu.bias", p["mdn.mean.bias"])
    names = conv_inits(g, fold_conv_bn(p), 107)
    g.conv_backbone(names, "onnx::Flatten_73", "onnx::Gemm_74")
    trunk(g, "model.regressor", "onnx::Gemm_74", ["onnx::Gemm_77", "onnx::Gemm_80", "onnx::Tanh_81"], "tanh",
          "onnx::Gemm_82")
    g.gemm("onnx::Gemm_82", "model.regressor.8.pi.weight", "model.regressor.8.pi.bias", "pi")
    g.gemm("onnx::Gemm_82", "model.regressor.8.mu.weight", "model.regressor.8.mu.bias", "onnx::Reshape_84")
    g.const("onnx::Reshape_85", np.array([-1, k, 1], dtype=np.int64))
    g.op("Reshape", ["onnx::Reshape_84", "onnx::Reshape_85"], "mu")
    g.op("ArgMax", ["pi"], "onnx::Reshape_87", axis=1, keepdims=0)
    g.shape_of([1, 1, 1], ["onnx::Unsqueeze_88", "onnx::Unsqueeze_89", "onnx::Unsqueeze_90"],
               ["onnx::Concat_91", "onnx::Concat_92", "onnx::Concat_93"], "onnx::Reshape_94")
    g.op("Reshape", ["onnx::Reshape_87", "onnx::Reshape_94"], "onnx::OneHot_95")
    g.const("onnx::OneHot_96", np.array([0, 1], dtype=np.int64))
    g.const("onnx::Gather_97", np.array([1], dtype=np.int64))
    g.op("Shape", ["mu"], "onnx::Gather_98")
    g.op("Gather", ["onnx::Gather_98", "onnx::Gather_97"], "onnx::OneHot_99", axis=0)
    g.op("OneHot", ["onnx::OneHot_95", "onnx::OneHot_99", "onnx::OneHot_96"], "onnx::Cast_100", axis=1)
    g.op("Cast", ["onnx::Cast_100"], "onnx::Mul_101", to=TensorProto.FLOAT)
    g.op("Unsqueeze", ["mu"], "onnx::Mul_102", axes=[2])
    g.op("Mul", ["onnx::Mul_102", "onnx::Mul_101"], "onnx::ReduceSum_103")
    g.op("ReduceSum", ["onnx::ReduceSum_103"], "onnx::Squeeze_104", axes=[1], keepdims=0)
    g.op("Squeeze", ["onnx::Squeeze_104"], "105")
    return finish(g, [("105", [])], "pilotnet_mdn_refform", **kw)


def ebm(p: dict, grid: np.ndarray, **kw):
    """ebm-512-s1's form (and ebm-normal-1-s1's, ebm-spatial-0-s2's: the same graph).

    The candidate column: a Constant [1, 512, 1] -> Expand (to ConstantOfShape(Shape(...)))
    -> Tile -> Reshape [1, 512, -1]. The features: Flatten -> Unsqueeze(1) -> Expand to
    Where(Equal(s, -1 * ones), ones, s) with s = [-1, 512, -1] (torch's `expand(-1, 512, -1)`).
    Joined by Concat(axis -1) -> Reshape [512, 1665] -> Gemm 100 -> BN -> LeakyRelu -> Gemm 50
    -> BN -> LeakyRelu -> Gemm 10 -> LeakyRelu -> Gemm 1 -> Reshape [1, 512]: the energies,
    output `onnx::ArgMin_132`. The angle: ArgMin, then the candidate at that index gathered
    through NonZero / Transpose / Squeeze / Flatten / Gather / Reshape: output `156` [1, 1],
    listed first.
    """
    n = len(grid)
    feat_n = p["ebm.fc1.weight_f"].shape[1]
    g = Graph()
    w1 = np.concatenate([p["ebm.fc1.weight_f"], p["ebm.fc1.weight_c"]], axis=1)
    g.init("ebm.regressor.0.weight", w1)
    g.init("ebm.regressor.0.bias", p["ebm.fc1.bias"])
    bn_inits(g, "ebm.regressor.1", p, "ebm.fc1.bn")
    g.init("ebm.regressor.3.weight", p["ebm.fc2.weight"])
    g.init("ebm.regressor.3.bias", p["ebm.fc2.bias"])
    bn_inits(g, "ebm.regressor.4", p, "ebm.fc2.bn")
    g.init("ebm.regressor.6.weight", p["ebm.fc3.weight"])
    g.init("ebm.regressor.6.bias", p["ebm.fc3.bias"])
    g.init("ebm.regressor.8.weight", p["ebm.fc4.weight"])
    g.init("ebm.regressor.8.bias", p["ebm.fc4.bias"])
    names = conv_inits(g, fold_conv_bn(p), 158)

    # The candidate column [1, 512, 1].
    g.const("onnx::Unsqueeze_54", np.array(1, dtype=np.int64))
    g.const("onnx::Expand_55", grid.reshape(1, n, 1))
    g.const("onnx::Unsqueeze_56", np.array(1, dtype=np.int64))
    g.const("onnx::Unsqueeze_57", np.array(1, dtype=np.int64))
    for c, u in (("54", "58"), ("56", "59"), ("57", "60")):
        g.op("Unsqueeze", [f"onnx::Unsqueeze_{c}"], f"onnx::Concat_{u}", axes=[0])
    g.op("Concat", ["onnx::Concat_58", "onnx::Concat_59", "onnx::Concat_60"], "onnx::Shape_61", axis=0)
    for c, u in (("54", "62"), ("56", "63"), ("57", "64")):
        g.op("Unsqueeze", [f"onnx::Unsqueeze_{c}"], f"onnx::Concat_{u}", axes=[0])
    g.op("Concat", ["onnx::Concat_62", "onnx::Concat_63", "onnx::Concat_64"], "onnx::Tile_65", axis=0)
    g.op("Shape", ["onnx::Shape_61"], "onnx::ConstantOfShape_66")
    g.op("ConstantOfShape", ["onnx::ConstantOfShape_66"], "onnx::Expand_67",
         value=numpy_helper.from_array(np.array([1], dtype=np.int64), ""))
    g.op("Expand", ["onnx::Expand_55", "onnx::Expand_67"], "onnx::Tile_68")
    g.op("Tile", ["onnx::Tile_68", "onnx::Tile_65"], "onnx::Reshape_69")
    g.shape_of([1, n, -1], ["onnx::Unsqueeze_70", "onnx::Unsqueeze_71", "onnx::Unsqueeze_72"],
               ["onnx::Concat_73", "onnx::Concat_74", "onnx::Concat_75"], "onnx::Reshape_76")
    g.op("Reshape", ["onnx::Reshape_69", "onnx::Reshape_76"], "onnx::Concat_77")

    # The features [1, 1664], broadcast to [1, 512, 1664].
    g.conv_backbone(names, "onnx::Flatten_92", "onnx::Unsqueeze_93")
    g.op("Unsqueeze", ["onnx::Unsqueeze_93"], "onnx::Expand_94", axes=[1])
    g.const("onnx::Unsqueeze_95", np.array(n, dtype=np.int64))
    g.const("onnx::Unsqueeze_96", np.array(-1, dtype=np.int64))
    g.const("onnx::Unsqueeze_97", np.array(-1, dtype=np.int64))
    for c, u in (("96", "98"), ("95", "99"), ("97", "100")):
        g.op("Unsqueeze", [f"onnx::Unsqueeze_{c}"], f"onnx::Concat_{u}", axes=[0])
    g.op("Concat", ["onnx::Concat_98", "onnx::Concat_99", "onnx::Concat_100"], "onnx::Reshape_101", axis=0)
    g.const("onnx::Reshape_102", np.array([-1], dtype=np.int64))
    g.op("Reshape", ["onnx::Reshape_101", "onnx::Reshape_102"], "onnx::Shape_103")
    g.op("Shape", ["onnx::Shape_103"], "onnx::ConstantOfShape_104")
    g.op("ConstantOfShape", ["onnx::ConstantOfShape_104"], "onnx::Mul_105",
         value=numpy_helper.from_array(np.array([1], dtype=np.int64), ""))
    g.const("onnx::Mul_106", np.array(-1, dtype=np.int64))
    g.op("Mul", ["onnx::Mul_105", "onnx::Mul_106"], "onnx::Equal_107")
    g.op("Equal", ["onnx::Shape_103", "onnx::Equal_107"], "onnx::Where_108")
    g.op("Where", ["onnx::Where_108", "onnx::Mul_105", "onnx::Shape_103"], "onnx::Expand_109")
    g.op("Expand", ["onnx::Expand_94", "onnx::Expand_109"], "onnx::Concat_110")

    # The join and the head.
    g.op("Concat", ["onnx::Concat_110", "onnx::Concat_77"], "onnx::Reshape_111", axis=-1)
    g.const("onnx::Unsqueeze_112", np.array(1, dtype=np.int64))
    g.const("onnx::Unsqueeze_113", np.array(n, dtype=np.int64))
    g.const("onnx::Unsqueeze_114", np.array(feat_n + 1, dtype=np.int64))
    g.const("onnx::Unsqueeze_115", np.array(n, dtype=np.int64))
    g.op("Unsqueeze", ["onnx::Unsqueeze_115"], "onnx::Concat_116", axes=[0])
    g.op("Unsqueeze", ["onnx::Unsqueeze_114"], "onnx::Concat_117", axes=[0])
    g.op("Concat", ["onnx::Concat_116", "onnx::Concat_117"], "onnx::Reshape_118", axis=0)
    g.op("Reshape", ["onnx::Reshape_111", "onnx::Reshape_118"], "onnx::Gemm_119")
    g.gemm("onnx::Gemm_119", "ebm.regressor.0.weight", "ebm.regressor.0.bias", "input.56")
    g.bn("input.56", "ebm.regressor.1", "input.60")
    g.op("LeakyRelu", ["input.60"], "onnx::Gemm_122", alpha=LEAKY)
    g.gemm("onnx::Gemm_122", "ebm.regressor.3.weight", "ebm.regressor.3.bias", "input.64")
    g.bn("input.64", "ebm.regressor.4", "input.68")
    g.op("LeakyRelu", ["input.68"], "onnx::Gemm_125", alpha=LEAKY)
    g.gemm("onnx::Gemm_125", "ebm.regressor.6.weight", "ebm.regressor.6.bias", "input.72")
    g.op("LeakyRelu", ["input.72"], "onnx::Gemm_127", alpha=LEAKY)
    g.gemm("onnx::Gemm_127", "ebm.regressor.8.weight", "ebm.regressor.8.bias", "onnx::Reshape_128")
    g.op("Unsqueeze", ["onnx::Unsqueeze_112"], "onnx::Concat_129", axes=[0])
    g.op("Unsqueeze", ["onnx::Unsqueeze_113"], "onnx::Concat_130", axes=[0])
    g.op("Concat", ["onnx::Concat_129", "onnx::Concat_130"], "onnx::Reshape_131", axis=0)
    g.op("Reshape", ["onnx::Reshape_128", "onnx::Reshape_131"], "onnx::ArgMin_132")

    # The angle: the candidate at the argmin, torch.gather style.
    g.op("ArgMin", ["onnx::ArgMin_132"], "onnx::Add_133", axis=-1, keepdims=0)
    g.const("onnx::Cast_134", np.array(1, dtype=np.int64))
    g.op("Cast", ["onnx::Cast_134"], "onnx::Unsqueeze_135", to=TensorProto.INT64)
    g.op("Unsqueeze", ["onnx::Unsqueeze_135"], "onnx::ConstantOfShape_136", axes=[0])
    g.op("ConstantOfShape", ["onnx::ConstantOfShape_136"], "onnx::NonZero_137",
         value=numpy_helper.from_array(np.array([1], dtype=np.int64), ""))
    g.op("NonZero", ["onnx::NonZero_137"], "onnx::Transpose_138")
    g.op("Transpose", ["onnx::Transpose_138"], "onnx::Squeeze_139", perm=[1, 0])
    g.op("Squeeze", ["onnx::Squeeze_139"], "onnx::Cast_140", axes=[1])
    g.op("Cast", ["onnx::Cast_140"], "onnx::Mul_141", to=TensorProto.INT64)
    g.op("Shape", ["onnx::Concat_77"], "onnx::Gather_142")
    g.const("onnx::Gather_143", np.array([1], dtype=np.int64))
    g.op("Gather", ["onnx::Gather_142", "onnx::Gather_143"], "onnx::Mul_144", axis=0)
    g.const("onnx::Gather_145", np.array([2], dtype=np.int64))
    g.op("Gather", ["onnx::Gather_142", "onnx::Gather_145"], "onnx::Concat_146", axis=0)
    g.op("Flatten", ["onnx::Concat_77"], "onnx::Gather_147", axis=2)
    g.op("Mul", ["onnx::Mul_141", "onnx::Mul_144"], "onnx::Add_148")
    g.op("Add", ["onnx::Add_133", "onnx::Add_148"], "onnx::Gather_149")
    g.op("Gather", ["onnx::Gather_147", "onnx::Gather_149"], "onnx::Reshape_150", axis=0)
    g.op("Shape", ["onnx::Gather_149"], "onnx::Concat_151")
    g.const("onnx::Concat_152", np.array([-1], dtype=np.int64))
    g.op("Concat", ["onnx::Concat_152", "onnx::Concat_146"], "onnx::Reshape_153", axis=0)
    g.op("Reshape", ["onnx::Reshape_150", "onnx::Reshape_153"], "onnx::Reshape_154")
    g.op("Concat", ["onnx::Concat_151", "onnx::Concat_146"], "onnx::Reshape_155", axis=0)
    g.op("Reshape", ["onnx::Reshape_154", "onnx::Reshape_155"], "156")
    return finish(g, [("156", [1, 1]), ("onnx::ArgMin_132", [1, n])], "pilotnet_ebm_refform", **kw)
