#!/usr/bin/env bash
# On-policy evaluation of the trained models in the HIL harness: each model
# of models/trained/ on the evaluation scenarios (scenarios/eval-*.yaml: the
# held-out gravel road under the on-car and the VISTA protocol, the
# held-out asphalt road, the gravel road in two more camera looks for the
# spread), `e2e-steer hil --fast` (deterministic).
# Usage: tools/train/evaluate_hil.sh OUT [MODELS]   (MODELS comma-separated)
# Env: E2E_STEER (binary; default target/release, else target/debug), JOBS (2).
# Then: tools/train/evaluate.py --bags BAGS --hil-out OUT (the tables).
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
out=${1:?usage: evaluate_hil.sh OUT [MODELS]}
models=${2:-ebm,ebm_temporal,ebm_soft,regression,classification,mdn}
bin=${E2E_STEER:-}
if [[ -z $bin ]]; then
  bin=$root/target/release/e2e-steer
  [[ -x $bin ]] || bin=$root/target/debug/e2e-steer
fi
jobs=${JOBS:-2}
runs=()
for m in ${models//,/ }; do
  for s in eval-gravel eval-gravel-vista eval-asphalt eval-gravel-look2 eval-gravel-look3; do runs+=("$s $m"); done
done
one() {
  set -euo pipefail
  local s=$1 m=$2
  nice "$bin" hil --scenario "$root/scenarios/$s.yaml" --fast --quiet \
    --params "$root/launch-configs/trained/$m.yaml" --out "$out/$s/$m" > "$out/$s-$m.txt"
  echo "$s $m: $(tail -n 1 "$out/$s-$m.txt")"
}
export -f one
export root bin out
mkdir -p "$out"
printf '%s\n' "${runs[@]}" | xargs -P "$jobs" -I{} bash -c 'one {}'
