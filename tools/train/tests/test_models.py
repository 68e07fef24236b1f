"""Heads, losses and the ONNX export (needs the training venv: torch, onnx, onnxruntime).

python -m unittest discover -s tools/train/tests
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import unittest

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

try:
    import torch
    import onnx
    from onnx import numpy_helper
except ImportError:  # the test venv has no torch: these tests are for .venv-train
    torch = None

if torch is not None:
    import export_onnx as ex
    import formulations as fm
    import pilotnet as pn


def calibrated(model: str, seed: int = 0):
    """A randomly initialised net whose BatchNorm running stats saw some images."""
    torch.manual_seed(seed)
    net = pn.build(model)
    net.train()
    with torch.no_grad():
        for _ in range(3):
            x = torch.rand(16, 3, pn.H, pn.W)
            if pn.MODELS[model] == "ebm":
                net(x, pn.grid())
            else:
                net(x)
    return net.eval()


@unittest.skipIf(torch is None, "torch not installed (use .venv-train)")
class Heads(unittest.TestCase):
    def test_sizes(self):
        # about 300k parameters, as the reference PilotNet (models/README.md)
        for m in pn.MODELS:
            self.assertTrue(300_000 < pn.param_count(pn.build(m)) < 315_000, m)

    def test_ebm_split_first_layer_equals_concat(self):
        net = calibrated("ebm")
        torch.manual_seed(1)
        x = torch.rand(3, 3, pn.H, pn.W)
        with torch.no_grad():
            feat = net.features(x)
            split = net.energies(feat, pn.grid())
            rows = torch.cat([feat.unsqueeze(1).expand(-1, pn.GRID_N, -1),
                              pn.grid().reshape(1, -1, 1).expand(3, -1, -1)], dim=2)
            concat = net.head(rows.reshape(-1, pn.N_FEATURES + 1)).view(3, pn.GRID_N)
        torch.testing.assert_close(split, concat, rtol=1e-5, atol=1e-6)

    def test_nearest_bin(self):
        g = pn.grid()
        y = torch.tensor([-4.5, 4.5, -10.0, 10.0, float(g[100]) + 0.004, float(g[100]) - 0.004])
        self.assertEqual(fm.nearest_bin(y).tolist(), [0, 511, 0, 511, 100, 100])

    def test_mdn_nll_one_component_is_gaussian(self):
        pi = torch.tensor([[0.0, -1e9, -1e9, -1e9, -1e9]])
        mu = torch.tensor([[0.3, 0, 0, 0, 0]])
        sig = torch.tensor([[0.2, 1, 1, 1, 1]])
        y = torch.tensor([0.1])
        want = 0.5 * ((0.1 - 0.3) / 0.2) ** 2 + math.log(0.2) + 0.5 * math.log(2 * math.pi)
        self.assertAlmostEqual(fm.mdn_nll(pi, mu, sig, y).item(), want, places=5)

    def test_ebm_losses(self):
        torch.manual_seed(2)
        net = pn.build("ebm")
        net.train()
        x = torch.rand(4, 3, pn.H, pn.W)
        y = torch.tensor([0.1, -0.2, 0.5, 0.0])
        # plain: cross-entropy with the ground truth (candidate 0) as the class
        loss, parts = fm.Formulation("ebm").loss(net, x, y)
        cands = torch.cat([y.unsqueeze(1), pn.grid().unsqueeze(0).expand(4, -1)], dim=1)
        with torch.no_grad():
            e = net(x, cands)  # train mode: the same batch statistics
        want = (e[:, 0] + torch.logsumexp(-e, dim=1)).mean()  # -log softmax(-e)[0]
        self.assertAlmostEqual(loss.item(), want.item(), places=4)
        self.assertNotIn("temporal", parts)
        # soft targets: p* sums to 1 and peaks at the ground truth
        f = fm.Formulation("ebm_soft")
        p = torch.softmax(-((cands - y.unsqueeze(1)) ** 2) / f.soft_temperature, dim=1)
        torch.testing.assert_close(p.sum(dim=1), torch.ones(4))
        self.assertTrue(bool((p.argmax(dim=1) == 0).all()))
        loss_s, _ = f.loss(net, x, y)
        self.assertTrue(math.isfinite(loss_s.item()))

    def test_temporal_term_masks_the_ground_truth(self):
        """Identical images in a pair with different labels: the grid energies
        are equal, only the ground-truth candidates differ; masked, L_temp is 0."""
        torch.manual_seed(3)
        net = pn.build("ebm").train()
        a, b = torch.rand(1, 3, pn.H, pn.W), torch.rand(1, 3, pn.H, pn.W)
        x = torch.cat([a, a, b, b])
        y = torch.tensor([0.3, -0.4, 1.0, 0.2])
        f = fm.Formulation("ebm_temporal")
        _, parts = f.loss(net, x, y)
        self.assertAlmostEqual(parts["temporal"], 0.0, places=10)
        # different images: L_temp > 0, and loss = ce + alpha * temporal
        x2 = torch.cat([a, b, b, a])
        loss, parts = fm.Formulation("ebm_temporal", temporal_alpha=2.0).loss(net, x2, y)
        self.assertGreater(parts["temporal"], 0.0)
        self.assertAlmostEqual(loss.item(), parts["ce"] + 2.0 * parts["temporal"], places=4)


@unittest.skipIf(torch is None, "torch not installed (use .venv-train)")
class Export(unittest.TestCase):
    def export(self, model: str, form: str = "concat"):
        net = calibrated(model)
        d = tempfile.mkdtemp()
        p = os.path.join(d, f"{model}.onnx")
        ex.export(model, net, p, {"e2e_steer.formulation": pn.MODELS[model], "e2e_steer.trained": "true"}, "test", form)
        return net, p

    def test_every_model_matches_onnxruntime(self):
        imgs = np.random.default_rng(5).integers(0, 256, (6, pn.H, pn.W, 3), dtype=np.uint8)
        for model in pn.MODELS:
            net, p = self.export(model)
            r = ex.check(model, net, p, imgs)
            self.assertEqual(list(r["outputs"]), ex.OUTPUTS[pn.MODELS[model]], model)
            for name, d in r["max_abs_diff"].items():
                self.assertLessEqual(d, 1e-5 * (1 + r["max_abs_value"][name]), (model, name))
            self.assertEqual(r["index_mismatches"], 0, model)
            self.assertTrue(1_150_000 < r["bytes"] < 1_300_000, (model, r["bytes"]))
            m = onnx.load(p)
            self.assertEqual(m.opset_import[0].version, 9)
            self.assertEqual(m.ir_version, 4)
            self.assertEqual([i.name for i in m.graph.input], ["x"])
            props = {q.key: q.value for q in m.metadata_props}
            self.assertEqual(props["e2e_steer.trained"], "true")

    def test_shapes_are_the_contracts(self):
        want = {"regression": {"steering": [1, 1]},
                "classification": {"steering": [1], "logits": [1, 512]},
                "mdn": {"steering": [], "weights": [1, 5], "means": [1, 5], "sigmas": [1, 5]},
                "ebm": {"steering": [1, 1], "energies": [1, 512]}}
        for model, outs in want.items():
            _, p = self.export(model)
            m = onnx.load(p)
            got = {o.name: [d.dim_value for d in o.type.tensor_type.shape.dim] for o in m.graph.output}
            self.assertEqual(got, outs, model)

    def test_ebm_head_is_the_concat_pattern_with_stored_constants(self):
        """Gemm(Concat(Expand(features, shape), candidates), W[100,1665], b), with the
        shape, the candidates and W as initializers: what src/model/rewrite.rs splits."""
        _, p = self.export("ebm_soft")
        m = onnx.load(p)
        g = m.graph
        inits = {t.name: numpy_helper.to_array(t) for t in g.initializer}
        prod = {o: n for n in g.node for o in n.output}
        gemms = [n for n in g.node if n.op_type == "Gemm" and n.input[0] in prod
                 and prod[n.input[0]].op_type == "Concat"]
        self.assertEqual(len(gemms), 1)
        gemm = gemms[0]
        cat = prod[gemm.input[0]]
        self.assertEqual([a.i for a in cat.attribute if a.name == "axis"], [1])
        expand = prod[cat.input[0]]
        self.assertEqual(expand.op_type, "Expand")
        self.assertEqual(prod[expand.input[0]].op_type, "Flatten")
        self.assertEqual(inits[expand.input[1]].tolist(), [512, 1664])
        np.testing.assert_array_equal(inits[cat.input[1]], pn.grid().numpy().reshape(512, 1))
        self.assertEqual(inits[gemm.input[1]].shape, (100, 1665))
        self.assertEqual([a.i for a in gemm.attribute if a.name == "transB"], [1])
        self.assertEqual(inits[gemm.input[2]].shape, (100,))
        self.assertFalse([n for n in g.node if n.op_type in ("Constant", "ConstantOfShape", "Where")])

    def test_reference_form_agrees_with_concat_form(self):
        imgs = np.random.default_rng(6).integers(0, 256, (3, pn.H, pn.W, 3), dtype=np.uint8)
        net, p1 = self.export("ebm")
        p2 = p1.replace(".onnx", "-ref.onnx")
        ex.export("ebm", net, p2, {}, "test", "reference")
        r = ex.check("ebm", net, p2, imgs, "reference")
        self.assertEqual(r["index_mismatches"], 0)
        s1, s2 = ex._session(p1), ex._session(p2)
        for im in imgs:
            x = (im.astype(np.float32) / 255).transpose(2, 0, 1)[None].copy()
            e1, e2 = s1.run(["energies"], {"x": x})[0], s2.run(["energies"], {"x": x})[0]
            np.testing.assert_allclose(e1, e2, rtol=1e-5, atol=1e-6)
        ops = {n.op_type for n in onnx.load(p2).graph.node}
        self.assertIn("Unsqueeze", ops)  # the authors' 3-D broadcast, not folded


if __name__ == "__main__":
    unittest.main()
