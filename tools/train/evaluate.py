#!/usr/bin/env python3
"""The paper's evaluation of the trained models, on this project's data.

Usage: evaluate.py --bags DIR [--hil-out DIR] [--models m1,...] [--out FILE]
                   [--bin E2E_STEER] [--quick]

1. Off-policy: every held-out recording in --bags (the ones whose
   self-description says split val or test, `tools/train/make_sim_recordings.sh`)
   replayed through the node core (`e2e-steer replay`) with each model in
   models/trained/: MAE, RMSE, whiteness of the model's output and the
   expert's, grouped as validation roads, test roads (gravel, seen style) and
   test roads of the style kept out of training (asphalt).
2. On-policy (with --hil-out, the runs `tools/train/evaluate_hil.sh` left
   there: OUT/<scenario>/<model>/metrics.json): interventions, crashes,
   W_cmd, W_eff, lateral error, side-road swerves, beside the paper's Table 1.
3. Training: epochs, minutes, validation MAE and whiteness of each model
   (models/trained/MODEL.json, train.py's summary).
Writes docs/evaluation.md (--out): the generated sections, and the
hand-written findings kept from the existing file between the
<!-- findings --> and <!-- /findings --> markers. Needs ruamel.yaml
(the project venv, scripts/setup-venv.sh).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MODELS = ["ebm", "ebm_temporal", "ebm_soft", "regression", "classification", "mdn"]
PAPER = {  # Table 1 of the paper (real world, means over 3 runs)
    "ebm": (2.33, 32.05, 165.82, 1.67, 119.19),
    "ebm_temporal": (3.33, 41.03, 111.30, 2.33, 55.98),
    "ebm_soft": (4.66, 36.12, 56.78, 3, 80.85),
    "regression": (1.66, 27.54, 48.76, 0, 24.47),
    "classification": (3.00, 45.77, 210.60, 1, 111.04),
    "mdn": (3.66, 25.59, 35.49, 3, 36.27),
}
NAMES = {"ebm": "EBM", "ebm_temporal": "EBM temporal smoothing", "ebm_soft": "EBM soft targets",
         "regression": "Regression (MAE)", "classification": "Classification (512)", "mdn": "MDN (5)"}


def info(bag: Path) -> dict:
    """The recording's self-description (metadata.yaml custom_data)."""
    from ruamel.yaml import YAML  # rosbags' own YAML library, in the project venv

    meta = YAML(typ="safe").load((bag / "metadata.yaml").read_text())
    cd = (meta.get("rosbag2_bagfile_information") or {}).get("custom_data") or {}
    v = cd.get("e2e_steer.dataset")
    return json.loads(v) if v else {}


def group(i: dict) -> str | None:
    sp = i.get("split")
    if sp == "val":
        return "validation roads"
    if sp == "test":
        return "test roads, asphalt (style not trained)" if i.get("style") == "asphalt" else "test roads, gravel"
    return None


def replay(bin_: str, model: str, bag: Path, tmp: Path) -> dict:
    params = tmp / f"{model}.yaml"
    params.write_text(
        "e2e_steer:\n  ros__parameters:\n    preprocess:\n      jpeg_decoder: turbojpeg_crop\n"
        f"    model:\n      path: {ROOT / 'models/trained' / (model + '.onnx')}\n"
        "      formulation: steering\n      output: steering\n")
    out = tmp / f"{model}-{bag.name}"
    r = subprocess.run([bin_, "--log", "error", "replay", "--params", str(params), str(bag),
                        "--out", str(out), "--no-plots"], capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"replay {model} {bag.name} failed:\n{r.stderr[-2000:]}")
    return json.loads((out / "metrics.json").read_text())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bags", type=Path, required=True)
    ap.add_argument("--hil-out", type=Path)
    ap.add_argument("--models", default=",".join(MODELS))
    ap.add_argument("--out", type=Path, default=ROOT / "docs/evaluation.md")
    ap.add_argument("--bin", default=str(ROOT / "target/release/e2e-steer"))
    a = ap.parse_args()
    if not Path(a.bin).exists():
        a.bin = str(ROOT / "target/debug/e2e-steer")
    models = a.models.split(",")
    bags = sorted(p for p in a.bags.iterdir() if (p / "metadata.yaml").exists())
    groups: dict[str, list[Path]] = {}
    for b in bags:
        g = group(info(b))
        if g:
            groups.setdefault(g, []).append(b)
    if not groups:
        raise SystemExit(f"no held-out (val/test) recordings in {a.bags}")
    order = ["validation roads", "test roads, gravel", "test roads, asphalt (style not trained)"]
    groups = dict(sorted(groups.items(), key=lambda kv: order.index(kv[0])))
    rows = {}
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        for m in models:
            for g, gb in groups.items():
                acc = {"n": 0, "ae": 0.0, "se": 0.0, "w": 0.0, "wt": 0.0, "s": 0.0}
                for b in gb:
                    r = replay(a.bin, m, b, tmp)
                    mv = r["model_vs_truth"]
                    n, d = mv["n"], r["duration_s"]
                    acc["n"] += n
                    acc["ae"] += mv["mae_deg"] * n
                    acc["se"] += mv["rmse_deg"] ** 2 * n
                    acc["w"] += r["whiteness_model_deg_s"] * d
                    acc["wt"] += r["whiteness_truth_deg_s"] * d
                    acc["s"] += d
                rows[(m, g)] = acc
    out = HEADER + training_table(models) + ["## Off-policy: held-out recordings through `e2e-steer replay`", "",
           "Front camera only, the node core at 12 Hz, the graph-decoded angle;",
           "MAE / RMSE against the expert's STEERING_RPT at the frame stamp, frame",
           "weighted; whiteness (deg/s) of the model's output and of the expert,",
           "time weighted over the recordings of the group.", ""]
    for g, gb in groups.items():
        out += [f"### {g} ({len(gb)} recordings: {', '.join(b.name for b in gb)})", "",
                "| model | MAE deg | RMSE deg | W model deg/s | W expert deg/s | frames |",
                "|---|---|---|---|---|---|"]
        for m in models:
            r = rows[(m, g)]
            n = max(r["n"], 1)
            s = max(r["s"], 1e-9)
            out.append(f"| {NAMES.get(m, m)} | {r['ae'] / n:.2f} | {(r['se'] / n) ** 0.5:.2f} | "
                       f"{r['w'] / s:.1f} | {r['wt'] / s:.1f} | {r['n']} |")
        out.append("")
    if a.hil_out:
        out += hil_tables(a.hil_out, models)
    findings = "<!-- findings -->\n(none yet)\n<!-- /findings -->"
    if a.out.exists():
        old = a.out.read_text()
        i, j = old.find("<!-- findings -->"), old.find("<!-- /findings -->")
        if i >= 0 and j > i:
            findings = old[i:j + len("<!-- /findings -->")]
    out += ["## Findings", "", findings, ""]
    text = "\n".join(out) + "\n"
    a.out.write_text(text)
    print(text)
    return 0


HEADER = [
    "# Evaluation of the trained models, laid out like the paper",
    "",
    "Generated by `tools/train/evaluate.py` (the findings at the end are",
    "written by hand and kept on regeneration). To regenerate:",
    "",
    "```sh",
    "tools/train/make_sim_recordings.sh out/sim full              # the recordings (once)",
    "tools/train/evaluate_hil.sh out/hil                          # the HIL runs",
    ".venv/bin/python tools/train/evaluate.py --bags out/sim/bags --hil-out out/hil",
    "```",
    "",
    "The models (`models/trained/*.md`) were trained on synthetic recordings",
    "of 8 procedural gravel roads driven both ways (`tools/train/README.md`);",
    "road 202 is the validation road, roads 301 (gravel) and 401 (asphalt, a",
    "style never trained on) are the test roads, held out of training and",
    "validation entirely. Everything is this project's simulator: the",
    "numbers say how the formulations compare on it and that the node and",
    "the harness close the loop, not how the models would drive the car.",
    "",
]


def training_table(models: list[str]) -> list[str]:
    out = ["## Training (`tools/train/train.py`, CPU, one thread each, two at a time)", "",
           "| model | epochs (best) | stopped | minutes | train samples | val MAE deg | val RMSE deg "
           "| val W deg/s | expert W deg/s | curves |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for m in models:
        f = ROOT / "models/trained" / f"{m}.json"
        if not f.exists():
            continue
        s = json.loads(f.read_text())
        v = s["val"]
        out.append(f"| {NAMES.get(m, m)} | {s['epochs']} ({s['best_epoch']}) | {s['stopped']} | {s['minutes']:.1f} | "
                   f"{s['train_samples']:,} | {v['mae_deg']:.2f} | {v['rmse_deg']:.2f} | {v['whiteness_deg_s']:.1f} | "
                   f"{v['expert_whiteness_deg_s']:.1f} | [png](training/{m}-curves.png) |")
    return out + [""]


SCENARIOS = [("eval-gravel", "held-out gravel road, on-car protocol (safety driver)"),
             ("eval-gravel-vista", "held-out gravel road, VISTA protocol"),
             ("eval-asphalt", "held-out asphalt road (style never trained on), on-car protocol")]


LOOKS = ["eval-gravel", "eval-gravel-look2", "eval-gravel-look3"]


def spread_table(d: Path, models: list[str]) -> list[str]:
    """The held-out gravel road under the on-car protocol in three camera
    looks (texture, light, shadows, sensor noise seeds): mean and range."""
    rows = []
    for m in models:
        ts = [json.loads(f.read_text())["total"] for f in (d / s / m / "metrics.json" for s in LOOKS) if f.exists()]
        if len(ts) < 2:
            continue

        def col(get, fmt):
            v = [get(t) for t in ts]
            mean = sum(v) / len(v)
            return f"{mean:{fmt}} ({min(v):{fmt}}-{max(v):{fmt}})"
        rows.append(f"| {NAMES.get(m, m)} | {len(ts)} | {col(lambda t: t['interventions'], '.2f')} | "
                    f"{col(lambda t: 1000 * t['interventions'] / max(t['autonomous_distance_m'], 1e-9), '.2f')} | "
                    f"{col(lambda t: t['w_cmd_deg_s'], '.1f')} | {col(lambda t: t['w_eff_deg_s'], '.1f')} | "
                    f"{col(lambda t: t['lateral']['mae_m'] or 0, '.3f')} | {col(lambda t: (t['lateral']['over_share'] or 0) * 100, '.2f')} | "
                    f"{col(lambda t: 100 * (t['swerve_rate'] or 0), '.0f')} |")
    if not rows:
        return []
    return ["### Spread over camera looks: the held-out gravel road, on-car protocol", "",
            "`eval-gravel`, `eval-gravel-look2`, `eval-gravel-look3`: the same road and protocol,",
            "three seeds of the renderer's texture, time of day, shadows and sensor noise.",
            "Mean (min-max) over the looks; interventions per autonomous km; failure rate",
            "= share of autonomous samples more than 1 m off the line.", "",
            "| model | looks | interventions | per km | W_cmd deg/s | W_eff deg/s | lateral MAE m "
            "| failure rate % | swerve rate % |",
            "|---|---|---|---|---|---|---|---|---|"] + rows + [""]


def hil_tables(d: Path, models: list[str]) -> list[str]:
    out = ["## On-policy: the HIL harness (`e2e-steer hil --fast`)", "",
           "Each model steers the simulated Lexus on the held-out roads, both",
           "directions, at 80 % of the expert's speed through the node's own speed",
           "control (`tools/train/evaluate_hil.sh`; scenarios `scenarios/eval-*.yaml`;",
           "docs/hil.md for the metrics). Interventions are the node's own",
           "detections of the safety driver's torque; crashes are the VISTA",
           "protocol's |offset| > 2 m.", ""]
    for scen, title in SCENARIOS:
        runs = [(m, d / scen / m / "metrics.json") for m in models]
        runs = [(m, f) for m, f in runs if f.exists()]
        if not runs:
            continue
        km = json.loads(runs[0][1].read_text())["total"]["distance_m"] / 1000
        out += [f"### {title} (`{scen}`, {km:.1f} km)", "",
                "| model | interventions | crashes | autonomous % | W_cmd deg/s | W_eff deg/s | W_expert deg/s "
                "| lateral MAE m | lateral max m | swerve rate % |",
                "|---|---|---|---|---|---|---|---|---|---|"]
        for m, f in runs:
            t = json.loads(f.read_text())["total"]
            out.append(f"| {NAMES.get(m, m)} | {t['interventions']} | {t['crashes']} | "
                       f"{100 * t['autonomous_share']:.1f} | {t['w_cmd_deg_s']:.1f} | {t['w_eff_deg_s']:.1f} | "
                       f"{t['w_expert_deg_s']:.1f} | {t['lateral']['mae_m']:.3f} | {t['lateral']['max_m']:.2f} | "
                       f"{100 * t['swerve_rate']:.0f} |")
        out.append("")
    out += spread_table(d, models)
    out += ["### The paper's Table 1 (real car, 4.3 km track both ways, means over 3 runs)", "",
            "| model | interventions | W_eff deg/s | W_cmd deg/s | VISTA crashes | VISTA W_cmd deg/s |",
            "|---|---|---|---|---|---|"]
    for m in models:
        p = PAPER.get(m)
        if p:
            out.append(f"| {NAMES[m]} | " + " | ".join(str(x) for x in p) + " |")
    return out + [""]


if __name__ == "__main__":
    sys.exit(main())
