#!/usr/bin/env bash
# Creates (or refreshes) the training venv: PyTorch (CPU use), matplotlib,
# numpy/onnx/onnxruntime. Separate from the test venv of scripts/setup-venv.sh
# because torch is large and CI never needs it.
# Usage: tools/train/setup.sh [VENV_DIR]   (default: <repo>/.venv-train)
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
venv=${1:-$root/.venv-train}
req=$root/tools/train/requirements.txt
stamp=$venv/.requirements.sha256
want=$(sha256sum "$req" | cut -d' ' -f1)
if [ -x "$venv/bin/python" ] && [ "$(cat "$stamp" 2>/dev/null)" = "$want" ]; then
  exit 0
fi
python3 -m venv "$venv"
"$venv/bin/python" -m pip install -q --upgrade pip
"$venv/bin/python" -m pip install -q -r "$req"
"$venv/bin/python" -c "import torch, onnx, onnxruntime, matplotlib; print('torch', torch.__version__)" >&2
echo "$want" > "$stamp"
echo "training venv ready: $venv ($(du -sh "$venv" | cut -f1))" >&2
