#!/usr/bin/env bash
# Creates (or refreshes) the Python venv with the independent reference tools
# the tests check against: onnxruntime, OpenCV, cantools, rosbags, cyclonedds.
# Usage: scripts/setup-venv.sh [VENV_DIR]   (default: <repo>/.venv)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=${1:-$root/.venv}
req=$root/tools/requirements.txt
stamp=$venv/.requirements.sha256
want=$(sha256sum "$req" | cut -d' ' -f1)
if [ -x "$venv/bin/python" ] && [ "$(cat "$stamp" 2>/dev/null)" = "$want" ]; then
  exit 0
fi
python3 -m venv "$venv"
"$venv/bin/python" -m pip install -q --upgrade pip
"$venv/bin/python" -m pip install -q -r "$req"
echo "$want" > "$stamp"
echo "venv ready: $venv" >&2
