#!/usr/bin/env python3
"""Ship trained models into the repository: models/trained/MODEL.onnx, a
model card models/trained/MODEL.md, train.py's summary models/trained/MODEL.json, the training curves in
docs/training/MODEL-curves.png and a parameters file
launch-configs/trained/MODEL.yaml (the car's settings of lexus.yaml with
this model; `formulation: steering`, the graph-decoded angle).

Usage: ship_models.py TRAIN_OUT [--models m1,m2,...] [--root REPO]
TRAIN_OUT holds one folder per model as train.py writes it
(MODEL/MODEL.onnx, MODEL.json, MODEL-curves.png). Standard library only.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import shutil
import sys
from pathlib import Path

MODELS = ["regression", "classification", "mdn", "ebm", "ebm_temporal", "ebm_soft"]
TITLES = {
    "regression": "Regression (MAE loss)",
    "classification": "Classification, 512 bins on [-4.5, 4.5] rad",
    "mdn": "Mixture density network, 5 Gaussians",
    "ebm": "Energy-based model, 512 candidates, argmin",
    "ebm_temporal": "EBM with temporal smoothing (alpha 1.0)",
    "ebm_soft": "EBM with soft targets (T 2.5e-3)",
}
RAW = {
    "regression": "`regression` with `output: steering` (the head is the angle)",
    "classification": "`classification` with `output: logits`",
    "mdn": "`mdn` with the default `weights` / `means` / `sigmas`",
    "ebm": "`ebm` with `output: energies`",
    "ebm_temporal": "`ebm` with `output: energies`",
    "ebm_soft": "`ebm` with `output: energies`",
}


def sha256(p: Path) -> str:
    h = hashlib.sha256()
    with open(p, "rb") as f:
        for b in iter(lambda: f.read(1 << 20), b""):
            h.update(b)
    return h.hexdigest()


def card(m: str, s: dict, onnx: Path) -> str:
    v = s["val"]
    d = s["dataset"]
    sp = s["split"]
    t = s["training"]
    o = s["onnx"]
    lines = [
        f"# `{m}`: {TITLES[m]}",
        "",
        "Trained by `tools/train/train.py` on the synthetic recordings of",
        "`tools/train/make_sim_recordings.sh` (seeded procedural gravel roads, a",
        "human-like expert, recovery cameras; asphalt kept out of training), on",
        "this project's 2-core CPU machine. PilotNet backbone, the head of the",
        "facts file; Adam, lr 1e-3, betas 0.9/0.999, weight decay 1e-2, early",
        "stopping on validation MAE with patience 10, within a time budget.",
        "",
        "| | |",
        "|---|---|",
        f"| file | `models/trained/{m}.onnx`, {onnx.stat().st_size:,} bytes |",
        f"| SHA-256 | `{sha256(onnx)}` |",
        f"| contract | input `x` [1,3,68,264] float32 RGB / 255; outputs {', '.join(f'`{k}` {v}' for k, v in o['outputs'].items())} |",
        f"| node params | `launch-configs/trained/{m}.yaml`: `formulation: steering`, `output: steering`; raw head: {RAW[m]} |",
        f"| dataset | `{d['name']}`, {d['samples']:,} samples, index SHA-256 `{d['index_sha256'][:16]}...` |",
        f"| training recordings | {len(sp['train'])}: {', '.join(sp['train'])} |",
        f"| validation recordings | {len(sp['val'])}: {', '.join(sp['val'])} |",
        f"| training samples | {s['train_samples']:,} |",
        f"| seed | {s['seed']} |",
        f"| epochs | {s['epochs']} (best {s['best_epoch']}), stopped: {s['stopped']} |",
        f"| minutes | {s['minutes']} (training {s['train_minutes']}), {t['threads']} thread(s) |",
        f"| batch / epoch samples | {t['batch_size']} / {t['epoch_samples']:,} |",
        f"| parameters | {s['params']:,} |",
        f"| validation MAE | {v['mae_deg']:.2f} deg (RMSE {v['rmse_deg']:.2f} deg) |",
        f"| validation whiteness | {v['whiteness_deg_s']:.1f} deg/s (the expert's: {v['expert_whiteness_deg_s']:.1f} deg/s) |",
        f"| export check | onnxruntime vs PyTorch max abs diff {max(o['max_abs_diff'].values()):.2e} on {o['images']} images |",
        f"| training curves | `docs/training/{m}-curves.png` |",
        "",
        "Closed-loop and off-policy results: `docs/evaluation.md`. The model has",
        "only seen the synthetic renderer's roads: it is a test article for the",
        "node and the harness, not a model for the car.",
        "",
    ]
    opts = {k: t[k] for k in ("optimizer", "lr", "weight_decay", "patience", "plateau_patience",
                              "ebm_step_lr", "temporal", "soft_temperature") if t.get(k) is not None}
    lines.insert(-5, f"Training options: `{json.dumps(opts, sort_keys=True)}`")
    lines.insert(-5, "")
    return "\n".join(lines)


PARAMS = """# The car's parameters (lexus.yaml) with the trained `{m}` model
# (models/trained/{m}.md). Only the model differs from lexus.yaml.
#   e2e-steer infer --params launch-configs/trained/{m}.yaml tests/data/frames/*.jpg
"""


def params_file(root: Path, m: str) -> str:
    base = (root / "launch-configs" / "lexus.yaml").read_text()
    body = base[base.index("e2e_steer:"):]
    pat = re.compile(r"^(      path: ).*\.onnx$", re.M)
    if len(pat.findall(body)) != 1:
        raise SystemExit("launch-configs/lexus.yaml: expected one model `path: ....onnx` line")
    return PARAMS.format(m=m) + pat.sub(rf"\g<1>../../models/trained/{m}.onnx", body)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("train_out", type=Path)
    ap.add_argument("--models", default=",".join(MODELS))
    ap.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[2])
    a = ap.parse_args()
    root = a.root
    (root / "models/trained").mkdir(parents=True, exist_ok=True)
    (root / "docs/training").mkdir(parents=True, exist_ok=True)
    (root / "launch-configs/trained").mkdir(parents=True, exist_ok=True)
    for m in a.models.split(","):
        src = a.train_out / m
        s = json.loads((src / f"{m}.json").read_text())
        onnx = root / "models/trained" / f"{m}.onnx"
        shutil.copyfile(src / f"{m}.onnx", onnx)
        if sha256(onnx) != s["onnx"]["sha256"]:
            print(f"{m}: the ONNX file is not the one train.py checked", file=sys.stderr)
            return 1
        shutil.copyfile(src / f"{m}-curves.png", root / "docs/training" / f"{m}-curves.png")
        shutil.copyfile(src / f"{m}.json", root / "models/trained" / f"{m}.json")
        (root / "models/trained" / f"{m}.md").write_text(card(m, s, onnx))
        (root / "launch-configs/trained" / f"{m}.yaml").write_text(params_file(root, m))
        print(f"{m}: val MAE {s['val']['mae_deg']:.2f} deg, {s['epochs']} epochs, {s['minutes']} min -> {onnx.relative_to(root)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
