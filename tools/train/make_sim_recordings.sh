#!/usr/bin/env bash
# The synthetic training recordings and the training dataset, the way a
# user's own drives would go: `e2e-steer synth drive` (the expert on seeded
# HIL tracks, recovery cameras) -> rosbag2 MCAP by tools/write_bag.py (the
# `rosbags` package) -> `e2e-steer dataset export` (the node's own
# pre-processing) -> OUT/dataset.
#
# Usage: tools/train/make_sim_recordings.sh OUT [SCALE]
#   SCALE full (default): 8 gravel training roads, 1 validation road
#     (whole roads held out), 1 gravel test road and 1 asphalt test road
#     (a style kept out of training entirely), 700 m each, both
#     directions (15.4 km), 5 Hz, front + 2 recovery cameras.
#   SCALE heldout: only the validation and test roads (the evaluation).
#   SCALE smoke: one 120 m road per split (seconds; CI).
# Env: E2E_STEER (the binary; default target/release/e2e-steer, else
#   target/debug), E2E_STEER_PYTHON (a python with rosbags; default .venv),
#   JOBS (parallel synth drives, default 2).
# OUT/bags/<name>/ holds the recordings (test ones are for replay and HIL
# evaluation), OUT/dataset the train + val dataset, OUT/test-dataset the
# held-out test recordings' dataset.
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
out=${1:?usage: make_sim_recordings.sh OUT [full|smoke]}
scale=${2:-full}
bin=${E2E_STEER:-}
if [[ -z $bin ]]; then
  bin=$root/target/release/e2e-steer
  [[ -x $bin ]] || bin=$root/target/debug/e2e-steer
fi
py=${E2E_STEER_PYTHON:-$root/.venv/bin/python}
jobs=${JOBS:-2}
case $scale in
  full) len=700; rate=5; sides=1
        train=(101 102 103 104 105 106 107 108); val=(202)
        test=(301); test_asphalt=(401) ;;
  heldout) len=700; rate=5; sides=1; train=(); val=(202); test=(301); test_asphalt=(401) ;;
  smoke) len=120; rate=5; sides=0; train=(101); val=(202); test=(301); test_asphalt=(401) ;;
  *) echo "SCALE must be full, heldout or smoke" >&2; exit 2 ;;
esac
mkdir -p "$out/frames" "$out/bags"
t0=$(date +%s)
# one job per road: "seed style split side_roads"
specs=()
for s in "${train[@]+"${train[@]}"}"; do specs+=("$s gravel train $(( sides * (s % 2) ))"); done
for s in "${val[@]}"; do specs+=("$s gravel val $sides"); done
for s in "${test[@]}"; do specs+=("$s gravel test $(( 2 * sides ))"); done
for s in "${test_asphalt[@]}"; do specs+=("$s asphalt test $(( 2 * sides ))"); done
road() {
  set -euo pipefail
  local seed=$1 style=$2 split=$3 side=$4
  nice "$bin" synth drive --out "$out/frames" --seed "$seed" --style "$style" \
    --split "$split" --side-roads "$side" --length-m "$len" --rate-hz "$rate"
  for d in "$out/frames/$style-$(printf %04d "$seed")"-*; do
    local name; name=$(basename "$d")
    rm -rf "$out/bags/$name"
    nice "$py" "$root/tools/write_bag.py" "$d/bag.json" "$out/bags/$name" > /dev/null
    rm -rf "$d"
  done
}
export -f road
export root bin py out len rate
printf '%s\n' "${specs[@]}" | xargs -P "$jobs" -I{} bash -c 'road {}'
t1=$(date +%s)
trainval=(); testbags=()
for b in "$out"/bags/*; do
  case $(basename "$b") in
    gravel-01*|gravel-02*) trainval+=("$b") ;;
    *) testbags+=("$b") ;;
  esac
done
rm -rf "$out/dataset" "$out/test-dataset"
"$bin" dataset export "${trainval[@]}" --out "$out/dataset" --name sim-train-val
"$bin" dataset export "${testbags[@]}" --out "$out/test-dataset" --name sim-test
t2=$(date +%s)
du -sh "$out/bags" "$out/dataset" "$out/test-dataset"
echo "recordings: $((t1 - t0)) s, dataset export: $((t2 - t1)) s"
