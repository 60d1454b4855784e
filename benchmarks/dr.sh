#!/usr/bin/env bash
# Regenerates the DR figures in docs/results/dr.md.
# Usage: bash benchmarks/dr.sh [lunar|lunar-full|pusher|report]...   (default: lunar report)
# Interrupted? Run it again: --resume continues unfinished runs and skips finished ones.
set -euo pipefail
OUT=${OUT:-runs}
# The budget that fits this 2-core machine (5 methods x 3 seeds in about an hour): 3e5 trained
# environment steps per run, evaluation every 1e5 steps on the 100 validation tasks, 2 episodes
# per task. The paper trains 2e6 steps and evaluates 5 episodes per task: `lunar-full`.
PRESET=(--preset paper-methods)  # the authors' sampler settings on our protocol
BUDGET=(--set total_steps=300000 --set eval_every_steps=100000 --set eval_episodes=2)
steps=${*:-lunar report}
for step in $steps; do
  case $step in
    lunar)
      pdts grid lunarlander "${PRESET[@]}" --methods erm drm gdrm mpts pdts --seeds 0 1 2 "${BUDGET[@]}" \
        --out "$OUT/dr-lunar" --resume ;;
    lunar-full)
      pdts grid lunarlander "${PRESET[@]}" --methods erm drm gdrm mpts pdts --seeds 0 1 2 3 4 5 6 \
        --out "$OUT/dr-lunar-full" --resume ;;
    pusher)
      pdts grid pusher "${PRESET[@]}" --methods erm drm gdrm mpts pdts --seeds 0 1 2 "${BUDGET[@]}" \
        --out "$OUT/dr-pusher" --resume ;;
    report)
      for d in "$OUT"/dr-*; do [ -d "$d" ] && pdts report "$d" > /dev/null; done ;;
    *) echo "unknown step $step (lunar|lunar-full|pusher|report)"; exit 2 ;;
  esac
done
