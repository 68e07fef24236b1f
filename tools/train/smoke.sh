#!/usr/bin/env bash
# Smoke run of tools/train (about 1-2 minutes on the 2-core machine; no real
# training): the unit tests, then a tiny synthetic dataset, each of the six
# models trained for a few steps, exported to ONNX and checked against
# onnxruntime. Fails on any error or on an export difference above 1e-5
# (relative to the output's size).
# Usage: tools/train/smoke.sh [OUT_DIR]   (default: <repo>/out/train-smoke)
# Uses the training venv (tools/train/setup.sh; E2E_TRAIN_VENV overrides).
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
venv=${E2E_TRAIN_VENV:-$root/.venv-train}
out=${1:-$root/out/train-smoke}
bash "$root/tools/train/setup.sh" "$venv"
py=$venv/bin/python
cd "$root/tools/train"
t0=$(date +%s)
nice "$py" -m unittest discover -s tests 2>&1 | tail -3
rm -rf "$out" && mkdir -p "$out"
"$py" make_synthetic_dataset.py --out "$out/data" --tracks 3 --frames 60 --splits --recovery --quiet
"$py" e2e_dataset.py check "$out/data" > "$out/data-check.json"
for m in regression classification mdn ebm ebm_temporal ebm_soft; do
  s=$(date +%s.%N)
  nice "$py" train.py "$m" --data "$out/data" --out "$out/$m" --threads 1 \
    --epoch-samples 64 --batch-size 16 --max-epochs 2 --val-max-samples 64 --check-images 8 --quiet
  printf '%s: %.1f s\n' "$m" "$(echo "$(date +%s.%N) - $s" | bc)"
done
"$py" - "$out" <<'EOF'
import json, os, sys
out = sys.argv[1]
bad = []
print(f"{'model':15s} {'epochs':>6s} {'val MAE deg':>11s} {'bytes':>9s}  onnxruntime vs PyTorch max abs diff")
for m in ["regression", "classification", "mdn", "ebm", "ebm_temporal", "ebm_soft"]:
    s = json.load(open(os.path.join(out, m, f"{m}.json")))
    o = s["onnx"]
    for k, d in o["max_abs_diff"].items():
        if d > 1e-5 * (1 + o["max_abs_value"][k]):
            bad.append(f"{m}.{k}: {d}")
    for f in (f"{m}.onnx", f"{m}.pt", f"{m}-curves.png"):
        if not os.path.getsize(os.path.join(out, m, f)):
            bad.append(f"{m}: empty {f}")
    diffs = ", ".join(f"{k} {v:.1e}" for k, v in o["max_abs_diff"].items())
    print(f"{m:15s} {s['epochs']:6d} {s['best_val_mae_deg']:11.2f} {o['bytes']:9d}  {diffs}; index mismatches {o['index_mismatches']}/{o['images']}")
if bad:
    sys.exit("smoke FAILED: " + "; ".join(bad))
EOF
echo "smoke OK in $(( $(date +%s) - t0 )) s: $out"
