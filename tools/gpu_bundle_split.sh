#!/usr/bin/env bash
# Cut the GPU bundle (../shared/tools/gpu-bundle .gpu-bundle writes p1/part.00 and p2/part.01) into parts
# that each travel in one device call beside the tracked tree: a call carries at most 64 MiB in all,
# the tracked tree is ~60 MiB in full (2026-12-24; it grows with docs/results/), 2.2 MiB after
# `tools/device_tree.sh slim` (split after slimming), and the last call also carries the Warp kernel
# cache (3.9 MiB as tools/warp_aot_cache.py builds it; 12.3 MiB as a device packs its own).
#   tools/gpu_bundle_split.sh [.gpu-bundle] [45M]   ->  b1/part.00 b2/part.01 b3/part.02 (same bytes)
#   TRIM=1 tools/gpu_bundle_split.sh .gpu-bundle auto  ->  the fewest equal parts that each fit a call beside the
#       tracked tree and the 3.9 MiB CPU-built kernel cache (5 MiB kept free): at 35 MiB (2026-12-22), four of 21.6 MiB.
#   TRIM=1 tools/gpu_bundle_split.sh .gpu-bundle 38M  ->  b1, b2, b3: first repacks the bundle without what a
#       training run never imports (MuJoCo's Studio GUI and Filament renderer, Newton's examples, test files),
#       92.3 -> 86.4 MiB. Each call carries one part beside the tracked tree, under 64 MiB in all: with the
#       tree at 15.5 MiB, 47M cut it into two calls; at 25 MiB (2026-12-21), 38M cuts three (b1 38, b2 38,
#       b3 10.4 MiB + the kernel cache); at 31 MiB (2026-12-21, third session), 30M cuts three (30, 30,
#       26.4 MiB) and the kernel cache rides a fourth call. The split warns when a part and the tracked
#       tree pass 64 MiB.
set -euo pipefail
dir=${1:-.gpu-bundle}; size=${2:-45M}
root=$(git -C "$(dirname "$0")" rev-parse --show-toplevel 2>/dev/null || true)
tree=0  # bytes of the tracked tree, which travels with every call
if [[ -n $root ]]; then
  tree=$(git -C "$root" ls-files -z | (cd "$root" && xargs -0 stat -c %s 2>/dev/null) | awk '{s+=$1} END {print s+0}')
fi
cd "$dir"
tmp=$(mktemp -d .split.XXXX)
trap 'rm -rf "$tmp"' EXIT  # a refused or failed split leaves no half-made (or 86 MiB trimmed) archive behind
src=(p1/part.* p2/part.*)
if [[ ${TRIM:-0} == 1 ]]; then
  mkdir "$tmp/site"
  cat "${src[@]}" | tar -xJ -C "$tmp/site"
  rm -rf "$tmp"/site/mujoco/experimental/studio "$tmp"/site/mujoco/_render_filament.*.so "$tmp"/site/newton/examples
  find "$tmp/site" -name '*_test.py' -delete
  tar -C "$tmp/site" -cf - . | xz -9 -T0 >"$tmp/trimmed.tar.xz"
  rm -rf "$tmp/site"
  src=("$tmp/trimmed.tar.xz")
fi
if [[ $size == auto ]]; then  # the fewest calls: equal parts, each beside the tree and a 5 MiB kernel cache under 64 MiB
  [[ -n $root ]] || { echo "size auto needs the repository (run the script from its checkout)" >&2; exit 2; }
  total=$(cat "${src[@]}" | wc -c); room=$(( 64 * 1048576 - tree - 5 * 1048576 ))
  (( room > 1048576 )) || { echo "the tracked tree ($(( tree / 1048576 )) MiB) leaves no room for a bundle part in a" \
    "64 MiB call: run tools/device_tree.sh slim first (docs/results/ stays on disk, off the calls)" >&2; exit 1; }
  n=$(( (total + room - 1) / room )); size=$(( (total + n - 1) / n ))
  echo "auto: $n parts of $(( size / 1048576 )) MiB beside a $(( tree / 1048576 )) MiB tree"
fi
cat "${src[@]}" | split -b "$size" -d -a 2 - "$tmp/part."
rm -f "$tmp/trimmed.tar.xz"
rm -rf b[0-9]*
i=1; for f in "$tmp"/part.*; do mkdir -p "b$i"; mv "$f" "b$i/"; i=$((i + 1)); done
rmdir "$tmp"
# the parts in the order they were cut (part.NN), not the folders' glob order (b1 b10 b11 ... b2 once there are ten)
in_order() { printf '%s\n' b*/part.* | sort -t/ -k2; }
if [[ ${TRIM:-0} == 1 ]]; then  # the trimmed archive must unpack
  cat $(in_order) | xz -t || { echo "trimmed bundle is corrupt" >&2; exit 1; }
else
  [[ $(cat p1/part.* p2/part.* | md5sum) == $(cat $(in_order) | md5sum) ]] || { echo "split differs" >&2; exit 1; }
fi
du -sh b* | tr '\t' ' '
if [[ -n $root ]]; then  # a part travels beside the tracked tree: together at most 64 MiB per call
  for f in b*/part.*; do
    (( $(stat -c %s "$f") + tree > 64 * 1048576 )) && echo "warning: $f and the tracked tree ($(( tree / 1048576 )) MiB) pass a call's 64 MiB: split smaller" >&2
  done
fi
exit 0
