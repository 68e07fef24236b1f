#!/usr/bin/env bash
# Trains the six models one after another (each at most --max-minutes, 30 by
# default, of training + validation) and prints a table of the summaries.
# Usage: tools/train/train_all.sh DATA_DIR [OUT_DIR] [train.py options...]
#   OUT_DIR defaults to <repo>/out/train; extra options go to every train.py.
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
data=${1:?usage: tools/train/train_all.sh DATA_DIR [OUT_DIR] [train.py options...]}
out=${2:-$root/out/train}
shift $(( $# >= 2 ? 2 : 1 ))
venv=${E2E_TRAIN_VENV:-$root/.venv-train}
bash "$root/tools/train/setup.sh" "$venv"
py=$venv/bin/python
"$py" "$root/tools/train/e2e_dataset.py" check "$data" > /dev/null
for m in regression classification mdn ebm ebm_temporal ebm_soft; do
  nice "$py" "$root/tools/train/train.py" "$m" --data "$data" --out "$out/$m" "$@"
done
"$py" - "$out" <<'EOF'
import json, os, sys
out = sys.argv[1]
print(f"{'model':15s} {'epochs':>6s} {'best':>4s} {'minutes':>7s} {'val MAE deg':>11s} {'W deg/s':>8s} {'expert W':>8s}  stopped")
for m in ["regression", "classification", "mdn", "ebm", "ebm_temporal", "ebm_soft"]:
    s = json.load(open(os.path.join(out, m, f"{m}.json")))
    v = s["val"]
    print(f"{m:15s} {s['epochs']:6d} {s['best_epoch']:4d} {s['minutes']:7.1f} {v['mae_deg']:11.2f} "
          f"{v['whiteness_deg_s']:8.1f} {v['expert_whiteness_deg_s']:8.1f}  {s['stopped']}")
EOF
