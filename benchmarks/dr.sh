#!/usr/bin/env bash
# Regenerates the DR figures in docs/results/dr.md.
# Usage: bash benchmarks/dr.sh [STEP]...   (default: lunar report)
#   budget runs (docs/results/dr.md, 1 update per 10 transitions): lunar lunar-full pusher
#   issue 11 (1 update per transition): td3-speed erm-search erm-search-next erm-search-zoo
#                                       erm-search-cheap erm-search-long
#                                       erm-search-report fixed-task task-range
#                                       pusher-erm pusher-erm-noise pusher-erm-long
#                                       pusher-erm-near pusher-erm-n1 pusher-erm-vel
#                                       pusher-erm-wide pusher-erm-mid pusher-erm-authors
#                                       pusher-erm-mid-lr ergo-erm
#                                       lunar-learn pusher-learn ergo-learn ergo-learn-defaults
#                                       lunar-zoo64 lunar-landable-n10 lunar-landable
#                                       landable-report
#   report export
# Interrupted? Run it again: --resume continues unfinished runs and skips finished ones.
set -euo pipefail
OUT=${OUT:-runs}
# The budget that fits this 2-core machine (5 methods x 3 seeds in about an hour): 3e5 trained
# environment steps per run, evaluation every 1e5 steps on the 100 validation tasks, 2 episodes
# per task. The paper trains 2e6 steps and evaluates 5 episodes per task: `lunar-full`.
PRESET=(--preset paper-methods)  # the authors' sampler settings on our protocol
BUDGET=(--set total_steps=300000 --set eval_every_steps=100000 --set eval_episodes=2)
# Issue 11: one TD3 update per transition (gradient_steps = n_envs = 10, train_freq 1), Adam 1e-3,
# the rest of TD3 as above; one schedule for every method. `LEARN_NET` is provisional: the cheapest
# width measured (64-64 did not land in 3e5 steps, docs/results/dr.md; set it to the first
# erm-search-next candidate that does); the budgets are environment steps per run.
LEARN=(--set td3.gradient_steps=10 --set "td3.learning_rate=${LEARN_LR:-0.001}")  # the authors': LEARN_LR=0.0003
LEARN_NET=${LEARN_NET:-[64,64]}
LUNAR_LEARN_STEPS=${LUNAR_LEARN_STEPS:-300000}
PUSHER_LEARN_STEPS=${PUSHER_LEARN_STEPS:-300000}
ERGO_LEARN_STEPS=${ERGO_LEARN_STEPS:-100000}  # ERM success 0.84 at 1e5 (dr.md)
read -r -a LEARN_SEEDS <<< "${LEARN_SEEDS:-0 1 2 3 4}"  # e.g. LEARN_SEEDS="0 1 2"
# the ERM search: 1 seed, evaluation every 2.5e4 steps on the 100 validation tasks, 1 episode each
SEARCH=(--methods erm --seeds 0 --backend serial --set total_steps=300000
        --set eval_every_steps=25000 --set eval_episodes=1 "${LEARN[@]}")
# `warm`: the --set that overrides the model-based methods' uniform warm-up fraction with $2
# (nothing when $2 is empty or $1 trains no risk model)
model_warmup() {
  warm=()
  if [[ -n "$2" && $1 =~ ^(mpts|pdts) ]]; then warm=(--set "warmup_fraction=$2"); fi
}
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
    td3-speed)  # 18 min wall, 10 CPU min at a load of 6 (1000 updates per configuration)
      python benchmarks/td3_speed.py --updates 1000 ;;
    erm-search)  # 2 x 3e5 steps: 25 CPU min (64-64, measured) and about 55 (128-128) per run
      pdts grid lunarlander "${SEARCH[@]}" --set 'td3.net_arch=[64,64]' --tag a64 \
        --out "$OUT/dr-erm-search" --resume
      pdts grid lunarlander "${SEARCH[@]}" --set 'td3.net_arch=[128,128]' --tag b128 \
        --out "$OUT/dr-erm-search" --resume ;;
    erm-search-next)  # the candidates after erm-search (64-64 hovered to 3e5, dr.md; c64-g098 ran
      # to 3e5 steps on 2026-12-17 and did not land either, d400 not run):
      # gamma 0.98 (a shorter horizon makes hovering less attractive; our guess, untested), and
      # rl-baselines3-zoo's TD3 LunarLanderContinuous networks (SB3's TD3 defaults 400-300, Adam
      # 1e-3; 3e5 steps, batch 256, 1000 learning starts there too); about 25 and 80 CPU min
      pdts grid lunarlander "${SEARCH[@]}" --set 'td3.net_arch=[64,64]' --set td3.gamma=0.98 \
        --tag c64-g098 --out "$OUT/dr-erm-search" --resume
      pdts grid lunarlander "${SEARCH[@]}" --set 'td3.net_arch=[400,300]' --tag d400 \
        --out "$OUT/dr-erm-search" --resume ;;
    erm-search-zoo)  # rl-baselines3-zoo's whole TD3 LunarLanderContinuous entry, not only its
      # networks: 400-300, gamma 0.98, a 2e5-transition buffer, 1e4 learning starts (noise 0.1,
      # Adam 1e-3 and one update per transition as in LEARN); about 80 CPU min per 3e5 steps
      pdts grid lunarlander "${SEARCH[@]}" --set 'td3.net_arch=[400,300]' --set td3.gamma=0.98 \
        --set td3.buffer_size=200000 --set td3.learning_starts=10000 --tag e400-zoo \
        --out "$OUT/dr-erm-search" --resume ;;
    erm-search-cheap)  # the zoo entry's settings other than its width (gamma 0.98, 2e5 buffer,
      # 1e4 learning starts) on the cheap widths, with fused Adam (about 13 % fewer CPU s per
      # 64-64 update, measured 2026-12-18: 3.3 against 3.8 ms): does a landing need 400-300, or
      # the exploration and horizon? About 25 and 45 CPU min per 3e5 steps; one core each
      for net in 64,64 128,128; do
        pdts grid lunarlander "${SEARCH[@]}" --set "td3.net_arch=[$net]" --set td3.gamma=0.98 \
          --set td3.buffer_size=200000 --set td3.learning_starts=10000 --set td3.fused_adam=true \
          --tag "f${net%%,*}-zoo" --out "$OUT/dr-erm-search" --resume
      done ;;
    erm-search-long)  # f64-zoo's settings (the best LunarLander run at 3e5 steps) to the paper's
      # 2e6 steps, evaluation every 1e5: does it land with more steps? About 3 core-hours
      pdts grid lunarlander "${SEARCH[@]}" --set 'td3.net_arch=[64,64]' --set td3.gamma=0.98 \
        --set td3.buffer_size=200000 --set td3.learning_starts=10000 --set td3.fused_adam=true \
        --set total_steps=2000000 --set eval_every_steps=100000 --tag f64-zoo-2m \
        --out "$OUT/dr-erm-search" --resume ;;
    fixed-task)  # is it the randomisation? Plain SB3 TD3 (no pdts sampler, one env) on the
      # reference task alone, with the erm-search-cheap f64-zoo settings for LunarLander and the
      # pusher-erm settings for Pusher; about 25 CPU min each (2026-12-18)
      mkdir -p "$OUT/td3-fixed"
      python benchmarks/td3_fixed_task.py --steps 300000 --net 64,64 \
        --out "$OUT/td3-fixed/lunar-64.json"
      python benchmarks/td3_fixed_task.py --env-id pdts/PusherDR-v0 --steps 300000 --net 64,64 \
        --gamma 0.99 --buffer-size 300000 --learning-starts 1000 --eval-episodes 20 \
        --out "$OUT/td3-fixed/pusher-64.json" ;;
    task-range)  # which part of LunarLander's power range stops the landing? The fixed-task
      # LunarLander settings, trained on powers uniform in [8, 20] (every power landable) and in
      # the full [4, 20], evaluated at power 13; about 25 CPU min each
      mkdir -p "$OUT/td3-fixed"
      for range in "8 20" "4 20"; do
        python benchmarks/td3_fixed_task.py --task-range $range --steps 300000 --net 64,64 \
          --out "$OUT/td3-fixed/lunar-64-range${range// /-}.json"
      done ;;
    erm-search-report)  # the learning curves as a table, unfinished runs included
      python - "$OUT/dr-erm-search" <<'PY'
import json, pathlib, sys
from pdts.runs import RunDir
print("| run | env steps | mean | cvar0.9 | worst task | std | success |")
print("|---|---|---|---|---|---|---|")
for path in sorted(pathlib.Path(sys.argv[1]).rglob("config.json")):
    for r in RunDir(path.parent).read_metrics():
        if r["kind"] == "eval":
            success = f"{r['test_success']:.2f}" if "test_success" in r else "-"
            print(f"| {path.parent.parent.name} | {r['iteration']} | {r['test_mean']:.1f} | "
                  f"{r['test_cvar0.9']:.1f} | {r['test_min']:.1f} | {r['test_std']:.1f} | "
                  f"{success} |")
PY
      ;;
    landable-report)  # the lunar-landable runs compared at one budget point (LANDABLE_AT, default
      # 2e5 steps: every run has an evaluation there, whatever its own budget), paired by seed
      # against ERM; TD3's return swings between evaluations, so also the mean of the
      # evaluations from LANDABLE_FROM (default 1e5) to LANDABLE_AT (`pdts report --at
      # --span-from`; the report goes to stdout)
      pdts report "$OUT/dr-lunar-landable-n1" --at "${LANDABLE_AT:-200000}" \
        --span-from "${LANDABLE_FROM:-100000}" --no-plots --out "$(mktemp -d)" ;;
    pusher-erm|ergo-erm)  # does ERM learn Pusher / ErgoReacher at this schedule? 1 seed, 3e5
      # steps, about 25 CPU min each; eval records carry test_success (puck on the goal disc /
      # tip within 0.016 m at the episode's end)
      bench=${step%-erm}; [ "$bench" = ergo ] && bench=ergoreacher
      pdts grid "$bench" "${SEARCH[@]}" --set "td3.net_arch=$LEARN_NET" --tag "$bench" \
        --out "$OUT/dr-erm-search" --resume ;;
    pusher-erm-noise)  # pusher-erm learns slowly (dr.md): the arm must find the puck before any
      # reward moves, so try wider exploration, Gaussian noise 0.3 instead of 0.1; 1 seed, 3e5 steps
      pdts grid pusher "${SEARCH[@]}" --set "td3.net_arch=$LEARN_NET" --set td3.action_noise_sigma=0.3 \
        --tag pusher-n03 --out "$OUT/dr-erm-search" --resume ;;
    pusher-erm-long)  # when does ERM learn Pusher at this schedule? 1 seed, 1e6 steps (half the
      # paper's 2e6), evaluation every 5e4 steps; about 95 min of one quiet core
      pdts grid pusher "${SEARCH[@]}" --set "td3.net_arch=$LEARN_NET" --set total_steps=1000000 \
        --set eval_every_steps=50000 --tag pusher-1m --out "$OUT/dr-erm-search" --resume ;;
    pusher-erm-near)  # pusher-erm with gymnasium Pusher-v5's arm-to-puck reward term (weight 0.5,
      # pdts/PusherDR-near-v0): the authors' reward gives the critic no signal until the puck
      # moves (dr.md); the success criterion is unchanged. 1 seed, 3e5 steps
      pdts grid pusher "${SEARCH[@]}" --set "td3.net_arch=$LEARN_NET" \
        --set env_id=pdts/PusherDR-near-v0 --tag pusher-near --out "$OUT/dr-erm-search" --resume ;;
    pusher-erm-n1)  # pusher-erm at the lunar-landable schedule, which landed LunarLander where
      # the 10-env one hovered (dr.md): one env, one update per transition, 1e4 uniformly random
      # warm-up actions and learning starts, 64-64, Adam 1e-3, the authors' reward; 1 seed, 3e5 steps
      pdts grid pusher --methods erm --seeds 0 --backend serial --set n_envs=1 \
        --set td3.gradient_steps=1 --set td3.learning_rate=0.001 --set "td3.net_arch=$LEARN_NET" \
        --set td3.learning_starts=10000 --set td3.random_warmup_steps=10000 \
        --set total_steps=300000 --set eval_every_steps=25000 --set eval_episodes=1 \
        --tag pusher-n1 --out "$OUT/dr-erm-search" --resume ;;
    pusher-erm-vel)  # pusher-erm with the puck's velocity in the observation (pdts/PusherDR-vel-v0):
      # a struck puck slides, and the authors' observation does not say where it will stop;
      # the authors' reward. 1 seed, 3e5 steps
      pdts grid pusher "${SEARCH[@]}" --set "td3.net_arch=$LEARN_NET" \
        --set env_id=pdts/PusherDR-vel-v0 --tag pusher-vel --out "$OUT/dr-erm-search" --resume ;;
    pusher-erm-wide)  # pusher-erm-long stayed flat to 5.5e5 steps at 64-64 (dr.md); the
      # authors' 256-256 networks at the same schedule, 1e6 steps: about 5.5 core-hours
      pdts grid pusher "${SEARCH[@]}" --set 'td3.net_arch=[256,256]' --set total_steps=1000000 \
        --set eval_every_steps=50000 --tag pusher-256-1m --out "$OUT/dr-erm-search" --resume ;;
    pusher-erm-mid)  # between pusher-erm (64-64, flat at 0.1-0.2 success) and pusher-erm-wide
      # (256-256): 128-128 networks at the same schedule, 1e6 steps, about half pusher-erm-wide's
      # cost per update
      pdts grid pusher "${SEARCH[@]}" --set 'td3.net_arch=[128,128]' --set total_steps=1000000 \
        --set eval_every_steps=50000 --tag pusher-128-1m --out "$OUT/dr-erm-search" --resume ;;
    pusher-erm-authors)  # pusher-erm-wide at the authors' Adam rate 3e-4 (LEARN's 1e-3 may be too
      # large for 256-256 networks): their TD3 networks and rate at one update per transition,
      # 10 envs; 1 seed, 3e5 steps, about 85 min of one core
      pdts grid pusher "${SEARCH[@]}" --set 'td3.net_arch=[256,256]' --set td3.learning_rate=0.0003 \
        --tag pusher-256-lr3e-4 --out "$OUT/dr-erm-search" --resume ;;
    pusher-erm-mid-lr)  # pusher-erm-mid (128-128) at the authors' Adam rate 3e-4; 1 seed, 3e5
      # steps, about 40 min of one core
      pdts grid pusher "${SEARCH[@]}" --set 'td3.net_arch=[128,128]' --set td3.learning_rate=0.0003 \
        --tag pusher-128-lr3e-4 --out "$OUT/dr-erm-search" --resume ;;
    lunar-learn)  # 25 runs x 3e5 steps, OOD sweep after training: about 10.5 CPU h (dr.md)
      pdts grid lunarlander "${PRESET[@]}" --methods erm drm gdrm mpts pdts --seeds "${LEARN_SEEDS[@]}" \
        "${LEARN[@]}" --set "td3.net_arch=$LEARN_NET" --set "total_steps=$LUNAR_LEARN_STEPS" \
        --set eval_every_steps=25000 --set eval_episodes=2 --out "$OUT/dr-lunar-learn-$LUNAR_LEARN_STEPS" --resume ;;
    pusher-learn)  # 25 runs x 3e5 steps: about 10 CPU h (assumed as LunarLander's)
      pdts grid pusher "${PRESET[@]}" --methods erm drm gdrm mpts pdts --seeds "${LEARN_SEEDS[@]}" \
        "${LEARN[@]}" --set "td3.net_arch=$LEARN_NET" --set "total_steps=$PUSHER_LEARN_STEPS" \
        --set eval_every_steps=25000 --set eval_episodes=2 --out "$OUT/dr-pusher-learn-$PUSHER_LEARN_STEPS" --resume ;;
    ergo-learn)  # 25 runs x 1e5 steps: 7-10 min of one core each (DRM more), about 4 core-h
      pdts grid ergoreacher "${PRESET[@]}" --methods erm drm gdrm mpts pdts --seeds "${LEARN_SEEDS[@]}" \
        "${LEARN[@]}" --set "td3.net_arch=$LEARN_NET" --set "total_steps=$ERGO_LEARN_STEPS" \
        --set eval_every_steps=25000 --set eval_episodes=2 --out "$OUT/dr-ergo-learn-$ERGO_LEARN_STEPS" --resume ;;
    ergo-learn-defaults)  # the library's sampler defaults on the ergo-learn grid's TD3 (its SB3-global
      # replay stream too, so each run pairs with that grid's ERM run of the same seed); labels
      # pdts__lib, mpts__lib in the same tree; about 9 min of one core per run
      pdts grid ergoreacher --preset default --methods pdts mpts --seeds "${LEARN_SEEDS[@]}" \
        "${LEARN[@]}" --set "td3.net_arch=$LEARN_NET" --set td3.buffer_rng=sb3-global \
        --set "total_steps=$ERGO_LEARN_STEPS" --set eval_every_steps=25000 --set eval_episodes=2 \
        --tag lib --out "$OUT/dr-ergo-learn-$ERGO_LEARN_STEPS" --resume ;;
    lunar-zoo64|lunar-landable-n10)
      # lunar-zoo64: the LunarLander grid on f64-zoo's TD3 (the one that approaches landing,
      # dr.md). lunar-landable-n10: the same on powers [8, 20] only (lunarlander-landable-v0:
      # the part of the range that can be landed); its 10-env schedule hovers there (dr.md), so
      # the landable grid is lunar-landable below. ERM and PDTS
      # first, one seed at a time so that finished seeds pair up; then MPTS, DRM, GDRM
      # (LUNAR_ZOO_METHODS). A fixed 2e5 buffer, so that later sessions can lengthen it with
      # --extend; the risk-model methods' 10 % warm-up (3e4 steps) must then stay 3e4 steps:
      # LUNAR_ZOO_STEPS=1000000 LUNAR_ZOO_WARMUP=0.03 LUNAR_ZOO_EXTEND=--extend. About 12 min of
      # one core per 3e5-step run on a quiet machine
      if [ "$step" = lunar-zoo64 ]; then bench=lunarlander; out=dr-lunar-zoo64
      else bench=lunarlander-landable; out=dr-lunar-landable; fi  # (the n10 runs' directory)
      read -r -a zoo_methods <<< "${LUNAR_ZOO_METHODS:-erm pdts}"
      for seed in "${LEARN_SEEDS[@]}"; do
        for method in "${zoo_methods[@]}"; do
          model_warmup "$method" "${LUNAR_ZOO_WARMUP:-}"
          pdts grid "$bench" "${PRESET[@]}" --methods "$method" --seeds "$seed" --backend serial \
            "${LEARN[@]}" --set 'td3.net_arch=[64,64]' --set td3.gamma=0.98 \
            --set td3.buffer_size=200000 --set td3.learning_starts=10000 --set td3.fused_adam=true \
            --set "total_steps=${LUNAR_ZOO_STEPS:-300000}" "${warm[@]}" --set eval_every_steps=50000 \
            --set eval_episodes=2 --out "$OUT/$out" --resume ${LUNAR_ZOO_EXTEND:-}
        done
      done ;;
    lunar-landable)
      # The LunarLander grid on the landable powers [8, 20] (lunarlander-landable-v0) at the
      # schedule with which plain SB3 TD3 lands there (dr.md): one env, one gradient step per
      # transition, f64-zoo's TD3 (64-64, gamma 0.98, Adam 1e-3, 2e5 buffer, 1e4 learning
      # starts) with 1e4 uniform-random warm-up actions. One method per call so that two calls
      # (LUNAR_LANDABLE_METHODS=erm / =pdts) share the two cores and finished seeds pair up.
      # About 81 min per 3e5-step run with two runs side by side (2026-12-21). A
      # shorter budget that later sessions lengthen with --extend must keep the model-based
      # methods' warm-up at 3e4 steps (10 % of 3e5), e.g. LUNAR_LANDABLE_STEPS=200000
      # LUNAR_LANDABLE_WARMUP=0.15, then LUNAR_LANDABLE_STEPS=300000 LUNAR_LANDABLE_WARMUP=0.1
      # LUNAR_LANDABLE_EXTEND=--extend.
      read -r -a land_methods <<< "${LUNAR_LANDABLE_METHODS:-erm pdts}"
      for seed in "${LEARN_SEEDS[@]}"; do
        for method in "${land_methods[@]}"; do
          model_warmup "$method" "${LUNAR_LANDABLE_WARMUP:-}"
          pdts grid lunarlander-landable "${PRESET[@]}" --methods "$method" --seeds "$seed" "${warm[@]}" \
            --backend serial --set n_envs=1 --set td3.gradient_steps=1 \
            --set td3.learning_rate=0.001 --set 'td3.net_arch=[64,64]' --set td3.gamma=0.98 \
            --set td3.buffer_size=200000 --set td3.learning_starts=10000 \
            --set td3.random_warmup_steps=10000 --set "total_steps=${LUNAR_LANDABLE_STEPS:-300000}" \
            --set eval_every_steps=50000 --set eval_episodes=2 --out "$OUT/dr-lunar-landable-n1" \
            --resume ${LUNAR_LANDABLE_EXTEND:-}
        done
      done ;;
    report)
      for d in "$OUT"/dr-*; do  # directories with finished runs (the ERM search may have none)
        [ -n "$(find "$d" -name result.json -print -quit 2>/dev/null)" ] && pdts report "$d" > /dev/null
      done ;;
    export)  # the finished runs' result files (no checkpoints) into docs/results/runs/, to commit
      repo=$(cd "$(dirname "$0")/.." && pwd)
      for d in "$OUT"/dr-*; do
        [ -n "$(find "$d" -name result.json -print -quit 2>/dev/null)" ] && \
          pdts export "$d" "$repo/docs/results/runs/$(basename "$d")"
      done ;;
    *) echo "unknown step $step (see the usage line)"; exit 2 ;;
  esac
done
