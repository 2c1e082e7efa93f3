#!/usr/bin/env bash
# Cut the GPU bundle (../shared/tools/gpu-bundle .gpu-bundle writes p1/part.00 and p2/part.01) into parts
# that each travel in one device call beside the tracked tree: a call carries at most 64 MiB in all,
# the tracked tree is ~17 MiB and the last call also carries the ~21 MiB Warp kernel cache.
#   tools/gpu_bundle_split.sh [.gpu-bundle] [45M]   ->  b1/part.00 b2/part.01 b3/part.02 (same bytes)
set -euo pipefail
dir=${1:-.gpu-bundle}; size=${2:-45M}
cd "$dir"
tmp=$(mktemp -d .split.XXXX)
cat p1/part.* p2/part.* | split -b "$size" -d -a 2 - "$tmp/part."
rm -rf b[0-9]*
i=1; for f in "$tmp"/part.*; do mkdir -p "b$i"; mv "$f" "b$i/"; i=$((i + 1)); done
rmdir "$tmp"
[[ $(cat p1/part.* p2/part.* | md5sum) == $(cat b*/part.* | md5sum) ]] || { echo "split differs" >&2; exit 1; }
du -sh b* | tr '\t' ' '
