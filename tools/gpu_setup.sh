#!/usr/bin/env bash
# The set-up half of a device call (docs/results.md "Training across device calls"): source it at the
# start of the call that carries the bundle's second half, then run the work in the same command.
#
#   source tools/gpu_setup.sh && ENVS=2048 MINUTES=4 RUNS="..." tools/gpu_train.sh
#
# 1. Unpacks the GPU bundle into /tmp/site, unless a warm machine already has it, and installs robotmover
#    there (no network). The bundle travels in parts that each fit a call beside the tracked tree (64 MiB
#    in all): `TRIM=1 tools/gpu_bundle_split.sh .gpu-bundle 38M` cuts a trimmed bundle into b1, b2, b3 (the
#    calls before copy b1 and b2 to /tmp/gb, this one carries b3). However it was cut: the last part here.
# 2. Restores Warp's kernel cache from $WARP_CACHE_PARTS (default scratch/warpcache/part*, carried) into
#    /tmp/warpcache when the machine has none: a fresh machine then skips the ~200 s first build.
# 3. Exports PYTHONPATH, WARP_CACHE_PATH, PYTHONUNBUFFERED and MPLBACKEND, and prints the card and the
#    seconds each step took.
# `pack_warp_cache` (defined here) writes the cache back as $OUT/warpcache.tgz.partNN (15 MiB parts, the
# device's 16 MiB per-file limit) to be kept, ignored, under scratch/warpcache/ for the next machine.
_t0=$(date +%s)
export PYTHONPATH=/tmp/site WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1 MPLBACKEND=Agg
if [[ ! -d /tmp/site/warp ]]; then
  mkdir -p /tmp/gb && cp .gpu-bundle/*/part.* /tmp/gb/ 2>/dev/null  # the part carried into this call
  if ! ls /tmp/gb/part.* >/dev/null 2>&1; then
    echo "gpu_setup: no bundle: copy the earlier parts (.gpu-bundle/b1[, b2]) to /tmp/gb in the calls before and carry the last" >&2
    return 3 2>/dev/null || exit 3
  fi
  mkdir -p /tmp/site && cat /tmp/gb/part.* | tar -xJ -C /tmp/site \
    || { echo "gpu_setup: the bundle did not unpack: a part is missing ($(ls /tmp/gb | tr '\n' ' '))" >&2; rm -rf /tmp/site; return 3 2>/dev/null || exit 3; }
fi
python3 -m pip install -q --no-deps --no-build-isolation --no-index -e . >/tmp/gpu_setup_pip.log 2>&1 \
  || { echo "gpu_setup: pip install failed:" >&2; tail -5 /tmp/gpu_setup_pip.log >&2; }
_parts=${WARP_CACHE_PARTS:-scratch/warpcache/warpcache.tgz.part}
if [[ ! -d /tmp/warpcache ]] && ls "$_parts"* >/dev/null 2>&1; then
  cat "$_parts"* | tar -xz -C /tmp && echo "gpu_setup: Warp kernel cache restored ($(du -sh /tmp/warpcache | cut -f1))"
fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
echo "gpu_setup: ready in $(( $(date +%s) - _t0 )) s"

pack_warp_cache() {  # the cache back through $OUT, in parts a device call can return
  (cd /tmp && tar -czf /tmp/warpcache.tgz warpcache) && split -b 15M -d /tmp/warpcache.tgz "$OUT/warpcache.tgz.part"
}
