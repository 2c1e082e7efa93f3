#!/usr/bin/env bash
# Train several runs side by side on one GPU, evaluate each, and pack the run folders for the trip
# back (the device machine keeps nothing; see docs/results.md "Training across device calls").
#
#   METHODS="robotmover rl" ENVS=4096 MINUTES=7 OBJECT=chair MODE=sd SEEDS="0" tools/gpu_train.sh
#   RUNS="rm-kl01|robotmover|;rm-kl05|robotmover|--set ppo.desired_kl=0.05" tools/gpu_train.sh
#   RESUME=1 RUNS="rm-kl01||;rm-kl05||" MINUTES=7 tools/gpu_train.sh   # continue runs unpacked under runs/gpu/
#   RUNS="chair-sd-rm||;chair-sd-rlik|rl_ik|" tools/gpu_train.sh   # an empty method resumes that run
#   EVAL=0: no evaluation (the runs go on next call); BEST_EVAL=0: evaluate latest.pt only
#   SEQUENTIAL=1: one run after another, each alone on the card for MINUTES (a whole card per run trains
#   faster than runs that share it: 126 k env-steps/s alone against 2 x 40 k side by side, 2026-12-21)
#   STOP_BY=$(( $(date +%s) + 520 )): stop training by then at the latest, the kernel build included
#   (on a fresh machine the first run's start-up, up to ~2 min, comes out of it: warm up first, below, or
#   give that call a later STOP_BY; docs/results.md section 5)
#   WARMUP=1: train nothing; build each RUNS entry's env and quick evaluation once (one iteration in
#   $WARM_DIR, default /tmp/warm; nothing packed; its log in $OUT), so that a fresh machine's device-only
#   kernel builds land in its cache and the next call's runs get their whole MINUTES. Run it in the call
#   that carries the bundle's last part: `source tools/gpu_setup.sh && WARMUP=1 RUNS="..." tools/gpu_train.sh`
#   ITER=500 (with MINUTES=8): stop at whichever comes first, so that a run on another card or machine than
#   its reference runs gets no more samples than they had (500 iterations of 4096 x 24 = 49.2 M env-steps,
#   the 8.0-minute H100 references' 491-498 iterations; a wall-time budget alone gave one H100 13 % more)
#
# Each run is runs/gpu/<object>-<mode>-<method>-s<seed>; its final checkpoint is evaluated on the
# held-out clips (10 clips x 5 seeds). Each run folder, with its train/eval logs and eval.json, is
# packed into $OUT/<run>.tgz (no model_N.pt; latest.pt keeps the optimizer, best.pt is slimmed), one
# file per run because a device call returns at most 8 files of 16 MiB.
set -uo pipefail
export PYTHONUNBUFFERED=1 MPLBACKEND=Agg WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/warpcache}
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT" runs/gpu
METHODS=${METHODS:-robotmover rl}; ENVS=${ENVS:-4096}; MINUTES=${MINUTES:-7}; OBJECT=${OBJECT:-chair}
MODE=${MODE:-sd}; SEEDS=${SEEDS:-0}; ITER=${ITER:-100000}; RESUME=${RESUME:-0}; EXTRA=${EXTRA:-}
pids=()
# RUNS="name|method|extra flags;..." names each run and its flags; default: one run per method x seed
if [[ -z ${RUNS:-} ]]; then
  RUNS=""
  for method in $METHODS; do for seed in $SEEDS; do
    RUNS+="$OBJECT-$MODE-$method-s$seed|$method|--seed $seed $EXTRA;"
  done; done
fi
IFS=';' read -ra specs <<<"$RUNS"
resumes() { [[ $RESUME == 1 || -z $1 ]]; }  # a spec whose method ($1) is empty, or RESUME=1: continue runs/gpu/<name>
new_run_args() {  # args=( a new run's train flags ): method, iterations, run folder, then the spec's own flags
  args=(--object "$OBJECT" --mode "$MODE" --method "$1" --num-envs "$ENVS" --iterations "$2" --run-dir "$3")
  args+=("${@:4}")
}
if [[ ${WARMUP:-0} == 1 ]]; then
  WARM_DIR=${WARM_DIR:-/tmp/warm}
  rc=0
  for spec in "${specs[@]}"; do
    [[ -z $spec ]] && continue
    IFS='|' read -r name method flags <<<"$spec"
    if resumes "$method"; then echo "gpu_train: warm-up: $name resumes a run; name its method to warm it"; continue; fi
    rm -rf "$WARM_DIR/$name"; mkdir -p "$WARM_DIR"; t=$(date +%s)
    # shellcheck disable=SC2086
    new_run_args "$method" 1 "$WARM_DIR/$name" $flags
    if python3 -m robotmover.cli train "${args[@]}" --set best_eval_interval=1 --no-eval --video-interval 0 \
        >"$OUT/$name.warmup.log" 2>&1; then
      echo "gpu_train: warm-up: $name built in $(( $(date +%s) - t )) s ($(grep -m1 -o 'ready in [0-9.]* s' "$OUT/$name.warmup.log"))"
    else
      rc=1; echo "gpu_train: warm-up: $name failed:"; tail -5 "$OUT/$name.warmup.log"
    fi
  done
  exit $rc
fi
names=()  # this call's runs: only these are scored, packed and listed (a warm machine keeps earlier calls' folders)
for spec in "${specs[@]}"; do
  [[ -z $spec ]] && continue
  IFS='|' read -r name method flags <<<"$spec"
  names+=("$name")
  if resumes "$method"; then
    args=(--resume "runs/gpu/$name")
  else
    # shellcheck disable=SC2086
    new_run_args "$method" "$ITER" "runs/gpu/$name" $flags
  fi
  # STOP_BY (seconds since the epoch): also stop there, the kernel build counted (a device call's hard end)
  python3 -m robotmover.cli train "${args[@]}" --max-minutes "$MINUTES" ${STOP_BY:+--stop-by "$STOP_BY"} \
    --no-eval --video-interval 0 \
    >"runs/gpu/$name.train.log" 2>&1 &
  pids+=($!)
  if [[ ${SEQUENTIAL:-0} == 1 ]]; then wait "$!"; fi
done
for p in "${pids[@]}"; do wait "$p"; done
evaluate() {  # one run's evaluations; the runs are scored side by side (they share the card)
  local d=$1
  if [[ ${EVAL:-1} == 1 ]]; then  # EVAL=0: pack only (a run that goes on in the next call)
    python3 -m robotmover.cli eval --checkpoint "$d" --clips 10 --seeds 5 --out "$d" >"$d/eval.log" 2>&1
  fi
  if [[ ${EVAL:-1} == 1 && ${BEST_EVAL:-1} == 1 && -f $d/checkpoints/best.pt ]]; then  # the policy the quick held-out evaluations liked best
    python3 tools/slim_checkpoint.py "$d/checkpoints/best.pt" "$d/checkpoints/best.pt" >/dev/null 2>&1
    python3 -m robotmover.cli eval --checkpoint "$d/checkpoints/best.pt" --clips 10 --seeds 5 --out "$d/best" \
      >"$d/best-eval.log" 2>&1
  fi
}
pids=()
dirs=()
for name in "${names[@]}"; do
  d=runs/gpu/$name/
  if [[ ! -d $d ]]; then echo "gpu_train: $name left no run folder (see runs/gpu/$name.train.log)"; continue; fi
  dirs+=("$d")
  [[ -f runs/gpu/$name.train.log ]] && mv "runs/gpu/$name.train.log" "$d/train.log"
  evaluate "$d" & pids+=($!)
done
for p in "${pids[@]}"; do wait "$p"; done
for d in "${dirs[@]}"; do
  tar -czf "$OUT/$(basename "$d").tgz" --exclude='model_*.pt' "$d"
done
for name in "${names[@]}"; do  # a run that failed before its folder existed: its log comes back instead
  [[ -f runs/gpu/$name.train.log ]] && cp "runs/gpu/$name.train.log" "$OUT/"
done
for d in "${dirs[@]}"; do grep -h "overflow\|Overflow" "$d/train.log"; done | sort | uniq -c | head -5
printf '%-34s %9s %8s %8s\n' run iters score std
for d in "${dirs[@]}"; do
  python3 - "$d" <<'PY'
import csv, json, pathlib, sys
d = pathlib.Path(sys.argv[1]); rows = list(csv.DictReader(open(d / "progress.csv")))
last = rows[-1] if rows else {}
quick = [float(r["eval_score"]) for r in rows if r.get("eval_score", "nan") not in ("", "nan")]  # the quick validation
q = f"quick eval last {quick[-1]:.3f} max {max(quick):.3f}" if quick else "no quick eval"
tail = [float(r["tracking_score"]) for r in rows[-10:]]  # the training episodes' score, 4096 worlds each
q += f"  training-episode score (last {len(tail)} it.) {sum(tail) / len(tail):.3f}" if tail else ""
med = lambda k: sorted(float(r[k]) for r in rows)[len(rows) // 2] if rows else float("nan")
q += f"  collect {med('collect_s'):.3f} s, update {med('learn_s'):.3f} s (medians)"
for tag, f in (("latest", d / "eval.json"), ("best", d / "best" / "eval.json")):
    e = json.loads(f.read_text()) if f.exists() else {}
    print(f"{d.name + ' ' + tag:<34} {last.get('iteration', '?'):>9} {e.get('tracking_score_mean', float('nan')):8.3f} "
          f"{e.get('tracking_score_std', float('nan')):8.3f}  {last.get('steps_per_s', '?')} steps/s  "
          f"{q}  ended {e.get('ended_by', {})}")
PY
done
