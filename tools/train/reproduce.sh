#!/usr/bin/env bash
# Issue 16 end to end, or only its evaluation.
#
#   tools/train/reproduce.sh all  [OUT]   the synthetic recordings, the six
#        models trained (two at a time, one thread each, 11 minutes each, as
#        the shipped ones were), shipped into models/trained/, the HIL runs
#        and docs/evaluation.md (about 1 h 45 min on the 2-core machine)
#   tools/train/reproduce.sh eval [OUT]   only the evaluation of the shipped
#        models: the held-out recordings, the HIL runs, docs/evaluation.md
#        (about 45 min)
#
# OUT defaults to out/reproduce. The stages are the scripts it calls, each
# usable alone: make_sim_recordings.sh, train.py, ship_models.py,
# evaluate_hil.sh, evaluate.py. Needs the test venv (.venv,
# scripts/setup-venv.sh) and, for `all`, the training venv
# (tools/train/setup.sh).
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
what=${1:?usage: reproduce.sh all|eval [OUT]}
out=${2:-$root/out/reproduce}
py=${E2E_STEER_PYTHON:-$root/.venv/bin/python}
cd "$root"
[[ -x $py ]] || bash scripts/setup-venv.sh .venv
cargo build --bin e2e-steer
export E2E_STEER=$root/target/debug/e2e-steer E2E_STEER_PYTHON=$py
case $what in
  all)
    tools/train/make_sim_recordings.sh "$out/sim" full
    venv=${E2E_TRAIN_VENV:-$root/.venv-train}
    bash tools/train/setup.sh "$venv"
    train() {
      for m in "$@"; do
        nice "$venv/bin/python" tools/train/train.py "$m" --data "$out/sim/dataset" --out "$out/train/$m" \
          --threads 1 --max-minutes 11 --epoch-samples 8192 --val-max-samples 2200 --quiet
      done
    }
    train regression mdn ebm_temporal & a=$!
    train classification ebm ebm_soft & b=$!
    wait $a; wait $b
    python3 tools/train/ship_models.py "$out/train"
    ;;
  eval)
    tools/train/make_sim_recordings.sh "$out/sim" heldout
    ;;
  *) echo "usage: reproduce.sh all|eval [OUT]" >&2; exit 2 ;;
esac
tools/train/evaluate_hil.sh "$out/hil"
"$py" tools/train/evaluate.py --bags "$out/sim/bags" --hil-out "$out/hil"
echo "docs/evaluation.md regenerated"
