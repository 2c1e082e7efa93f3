#!/usr/bin/env bash
# The environment benchmark of one device session (docs/measurements.md): SD and FD at the given
# world counts, graph vs eager, training throughput; SD's welded legs (the default) against jointed
# legs, and jointed legs in ground contact, and 7 solver iterations instead of 10, in one run; then
# MuJoCo-Warp's stages of one captured substep (tools/physics_profile.py).
#
#   WORLDS=4096 tools/gpu_bench.sh            # results in $OUT/bench*.json, a table on stdout
set -uo pipefail
export PYTHONUNBUFFERED=1 MPLBACKEND=Agg WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache}
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
WORLDS=${WORLDS:-4096}; STEPS=${STEPS:-20}; REPEATS=${REPEATS:-3}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
t0=$(date +%s)
python3 tools/bench.py --device cuda:0 --worlds "$WORLDS" --modes sd,fd --steps "$STEPS" --repeats "$REPEATS" \
  --check-graph --train-iterations "${TRAIN_IT:-4}" --out "$OUT/bench.json" >"$OUT/bench.log" 2>&1
echo "bench (compile included) $(( $(date +%s) - t0 )) s" | tee -a "$OUT/bench.log"
python3 tools/bench.py --device cuda:0 --worlds "$WORLDS" --modes sd --steps "$STEPS" --repeats "$REPEATS" \
  --no-stages --variant jointed-legs:weld_legs=false --variant legs-on-ground:weld_legs=false,legs_touch_ground=true \
  --variant iters7:solver.iterations=7,solver.ls_iterations=7 \
  --out "$OUT/bench-sd-legs.json" >"$OUT/bench-legs.log" 2>&1
grep -c "nconmax\|njmax overflow\|overflow" "$OUT/bench.log" | sed 's/^/overflow lines: /'
python3 tools/physics_profile.py --device cuda:0 --worlds "$WORLDS" --steps "$STEPS" --out "$OUT/profile.json" \
  >"$OUT/profile.log" 2>&1
tail -12 "$OUT/bench.log"
tail -6 "$OUT/bench-legs.log"
tail -30 "$OUT/profile.log"
