#!/usr/bin/env bash
# Fetches the paper authors' six steering exports into models/reference/ (or DIR)
# and checks their SHA-256. They come from the public repository
# UT-ADL/vista-evaluation, folder models/, which carries no licence: they are
# for local use and are never committed here (models/reference/ is ignored).
#
# Usage: scripts/fetch-reference-models.sh [DIR]
#   REPO=/path/to/a/clone-or-mirror  read them from an existing git repository
#                                    (bare or not) instead of cloning from GitHub
# Then: e2e-steer infer --params launch-configs/reference/ebm-512-s1.yaml IMAGE...
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
dest=${1:-$root/models/reference}
commit=cdaf5f6356ebb6f7a68ac7d6abc95ec013b8de73   # the repository's head when this was written
url=https://github.com/UT-ADL/vista-evaluation.git
declare -A sha=(
  [mae-s2.onnx]=c10324be75fe2c646f8ea74d0caddd3577650e751a32fd958f33417fe7f8b74f
  [classifier-512.onnx]=76d63eec8b81e76b4e45e663b1a1a6d0d7dabd4760629cf32c0ec8e213ad164c
  [mdn-5-s1.onnx]=050d4d4ec23fa34b141c3be5e4c2c3abf0b67c628ba3a02d5cf1613dc6a2dc68
  [ebm-512-s1.onnx]=733381bf5f974d10df1c937d7ea5370eade722411e92650344f4ef3a9da7182c
  [ebm-normal-1-s1.onnx]=12acaf3d81485a676661eda23aff3b4cab2bdbebff58b8af7ffb22c45c3fccfe
  [ebm-spatial-0-s2.onnx]=01daa040b5f99dda35152b6bf94c400f55c4ccba40afacf932e467a330a3761f
)
repo=${REPO:-}
tmp=
if [ -z "$repo" ]; then
  tmp=$(mktemp -d)
  trap 'rm -rf "$tmp"' EXIT
  git clone --quiet --bare --filter=blob:none "$url" "$tmp/repo.git"
  repo=$tmp/repo.git
fi
mkdir -p "$dest"
for f in "${!sha[@]}"; do
  git -C "$repo" show "$commit:models/$f" > "$dest/$f.part"
  got=$(sha256sum "$dest/$f.part" | cut -d' ' -f1)
  if [ "$got" != "${sha[$f]}" ]; then
    echo "$f: SHA-256 $got, expected ${sha[$f]}" >&2
    rm -f "$dest/$f.part"
    exit 1
  fi
  mv "$dest/$f.part" "$dest/$f"
  echo "$dest/$f" >&2
done
