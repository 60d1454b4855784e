#!/usr/bin/env bash
# Regenerates the Meta-RL figures of docs/results/metarl.md (MAML-TRPO, paper Sec. 5.1).
# Usage: bash benchmarks/metarl.sh [budget|speed|iter-speed|full|walker|walker-smoke|walker-budget|fig3|fig3-reacher|report|export]...
#   (default: budget speed report; the paper-budget steps are listed, not run by default)
# Interrupted? Run it again: --resume continues unfinished runs and skips finished ones.
# Each run uses one core; OMP/BLAS threads are pinned to 1.
set -euo pipefail
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
OUT=${OUT:-runs}
REPO=$(cd "$(dirname "$0")/.." && pwd)
METHODS=(erm drm gdrm mpts pdts)
# the run trees the report and export steps look for below $OUT
TREES=(metarl-reacherpos-budget metarl-reacherpos metarl-walker2dvel metarl-walker2dvel-smoke
       metarl-walker2dvel-budget metarl-walker2dvel-fig3)
steps=${*:-budget speed report}
mkdir -p "$OUT"
cd "$OUT"  # run directories are relative to $OUT
for step in $steps; do
  case $step in
    budget)  # what fits in ~1 h of one core: 30 iterations, 3 seeds, seeds in turn
      for seed in 0 1 2; do
        pdts grid reacherpos --methods "${METHODS[@]}" --seeds $seed --backend serial --quiet \
          --set iterations=30 --set validation_tasks=0 --out metarl-reacherpos-budget --resume
      done
      for seed in 0 1 2; do  # the diversity ablation: PDTS with the min-distance greedy
        pdts grid reacherpos --methods pdts --seeds $seed --backend serial --quiet --set iterations=30 \
          --set validation_tasks=0 --set objective=min --tag=-min --out metarl-reacherpos-budget --resume
      done ;;
    speed)   # env steps/s: batched MjData sampler vs gymnasium's SyncVectorEnv; s per iteration
      python "$REPO/benchmarks/metarl_speed.py" --out metarl-speed.json ;;
    iter-speed)  # s per ReacherPos meta-iteration (rollout, learner) and per 100-task meta-test:
                 # ERM, 5 iterations, this tree; with BASE=<commit> also that commit's code first
      speed_run() {  # $1: out folder, $2: source tree
        echo "$1: $(uptime)"
        PYTHONPATH=$2 pdts grid reacherpos --methods erm --seeds 0 --backend serial --quiet \
          --set iterations=5 --set eval_every=5 --set validation_tasks=0 --out "$1"
      }
      folders=()
      if [ -n "${BASE:-}" ]; then
        base_src=$(mktemp -d)
        git -C "$REPO" archive "$BASE" src | tar -x -C "$base_src"
        speed_run "metarl-iter-speed-$BASE" "$base_src/src"; folders+=("metarl-iter-speed-$BASE")
      fi
      speed_run metarl-iter-speed "$REPO/src"; folders+=(metarl-iter-speed)
      python "$REPO/benchmarks/metarl_speed.py" --runs "${folders[@]}" ;;
    full)    # the paper's budget, ReacherPos: 250 iterations x 5 methods x 3 seeds, the meta-test
             # (100 tasks) every 25 iterations (11 in all), no validation split; one process per
             # seed. Measured on seed 0 (docs/results/metarl.md): about 2 h of one core per seed
             # (ERM 19 min, DRM about 34, GDRM about 26, MPTS 21, PDTS 20). 7 seeds: x 7/3.
      # seeds in turn, so that an interrupted grid leaves whole seeds behind
      for seed in 0 1 2; do
        pdts grid reacherpos --methods "${METHODS[@]}" --seeds $seed --backend serial --quiet \
          --set eval_every=25 --set validation_tasks=0 --out metarl-reacherpos --resume
      done ;;
    walker)  # the paper's budget: Walker2dVel 500 iterations x 7 seeds (~200 core-h)
      pdts grid walker2dvel --methods "${METHODS[@]}" --seeds 0 1 2 3 4 5 6 --set iterations=500 \
        --out metarl-walker2dvel --resume ;;
    walker-smoke)   # Walker2dVel end to end with its timings: ERM and PDTS, 5 iterations, 1 seed
      pdts grid walker2dvel --methods erm pdts --seeds 0 --backend serial --quiet --set iterations=5 \
        --set eval_every=5 --set test_tasks=20 --set validation_tasks=0 \
        --out metarl-walker2dvel-smoke --resume ;;
    walker-budget)  # Walker2dVel at a reduced budget (about 12 core-h): 40 iterations x 3 seeds
      pdts grid walker2dvel --methods "${METHODS[@]}" --seeds 0 1 2 --set iterations=40 \
        --set validation_tasks=0 --out metarl-walker2dvel-budget --resume ;;
    fig3)    # paper Fig. 3: MPTS with a pool of 8 B on Walker2dVel concentrates (histogram)
      pdts grid walker2dvel --methods mpts pdts --seeds 0 1 2 --preset paper-methods \
        --set iterations=500 --set pool_size=160 --out metarl-walker2dvel-fig3 --resume ;;
    fig3-reacher)  # Fig. 3's question on ReacherPos at the paper's budget: MPTS (library
      # defaults) with a pool of 8 B = 160 instead of its default 40, seed 0, beside the full grid
      # (about 21 min of one core); then benchmarks/task_concentration.py on metarl-reacherpos
      pdts grid reacherpos --methods mpts --seeds 0 --backend serial --quiet --set eval_every=25 \
        --set validation_tasks=0 --set pool_size=160 --tag pool8b --out metarl-reacherpos --resume
      python "$REPO/benchmarks/task_concentration.py" metarl-reacherpos ;;
    report)
      for d in "${TREES[@]}"; do
        if [ -d "$d" ]; then
          pdts report "$d" > /dev/null
          python "$REPO/benchmarks/metarl_paired.py" "$d" > "$d/paired.md"
        fi
      done ;;
    export)  # the finished runs' result files (no checkpoints) into docs/results/runs/, to commit
      for d in "${TREES[@]}"; do
        if [ -d "$d" ]; then pdts export "$d" "$REPO/docs/results/runs/$d"; fi
      done ;;
    *) echo "unknown step $step (budget|speed|iter-speed|full|walker|walker-smoke|walker-budget|fig3|fig3-reacher|report|export)"
       exit 2 ;;
  esac
done
