#!/usr/bin/env bash
# Regenerates every sinusoid figure in docs/results/sinusoid.md (2-core machine: about 1 h, plus about 2 h for defaults-full).
# Usage: bash benchmarks/sinusoid.sh [main|gamma|gamma-full|pool|defaults|defaults-full|seeds15|report]...
#   (default: all but seeds15, in order; seeds15 is the 15-seed check of the default against
#   cheaper settings, about 1.5 h)
# Interrupted? Run it again: --resume continues unfinished runs and skips finished ones.
set -euo pipefail
OUT=${OUT:-runs}
# the numbers in docs/results were made with the authors' sampler settings on our protocol
PRESET=(--preset paper-methods)
steps=${*:-main gamma gamma-full pool defaults defaults-full report}
for step in $steps; do
  case $step in
    main)   # full protocol: 7 methods x 5 seeds x 20000 iterations
      pdts grid sinusoid "${PRESET[@]}" --methods erm drm gdrm mpts pdts mpts+p mpts+d --seeds 0 1 2 3 4 \
        --out "$OUT/sinusoid-main" --resume ;;
    gamma)  # App. D ablation: diversity weight (reduced budget: 5000 iterations, 3 seeds)
      pdts grid sinusoid "${PRESET[@]}" --methods pdts --seeds 0 1 2 --sweep gamma=0,0.5,1,2,5,10 \
        --set iterations=5000 --out "$OUT/sinusoid-gamma" --resume ;;
    gamma-full)  # the gamma ablation at the full protocol (20000 iterations, 3 seeds)
      pdts grid sinusoid "${PRESET[@]}" --methods pdts --seeds 0 1 2 --sweep gamma=0,0.5,1,2,5,10 \
        --out "$OUT/sinusoid-gamma-full" --resume ;;
    pool)   # App. D ablation: pool size B_hat = 2B..64B for MPTS and PDTS (same budget)
      pdts grid sinusoid "${PRESET[@]}" --methods mpts pdts --seeds 0 1 2 --sweep pool_size=32,64,128,256,512,1024 \
        --set iterations=5000 --out "$OUT/sinusoid-pool" --resume ;;
    defaults)  # the library defaults (default preset) at 5000 iterations, 3 seeds, and the
               # controlled 2000-iteration comparison of the selection's score transform
      pdts grid sinusoid --methods erm mpts pdts --seeds 0 1 2 --set iterations=5000 \
        --out "$OUT/sinusoid-defaults-5000" --resume
      pdts grid sinusoid --methods pdts --seeds 0 1 --set iterations=2000 score_transform=rank \
        --sweep gamma=1,2,4,10,25 --out "$OUT/sinusoid-rank" --resume ;;
    defaults-full)  # the library defaults at the full protocol (20000 iterations, 5 seeds), and
                    # the two selections they were compared with (docs/results/sinusoid.md)
      pdts grid sinusoid --methods pdts --seeds 0 1 2 3 4 --out "$OUT/sinusoid-defaults-main" --resume
      pdts grid sinusoid --methods mpts --seeds 0 1 2 3 4 --out "$OUT/sinusoid-mpts-default" --resume
      pdts grid sinusoid --methods pdts --seeds 0 1 2 3 4 --set objective=min --set gamma=1 \
        --out "$OUT/sinusoid-defaults-min1" --resume
      pdts grid sinusoid --methods pdts --seeds 0 1 2 --set objective=sum --set gamma=2 \
        --out "$OUT/sinusoid-defaults-sum2" --resume ;;
    seeds15)  # 15 seeds of ERM, the default PDTS and the cheaper settings that meet the speed
              # target (docs/results/sinusoid.md, fourteenth session)
      all=(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14)
      pdts grid sinusoid --methods erm pdts --seeds "${all[@]}" --out "$OUT/sin-more" --resume
      pdts grid sinusoid --methods pdts --seeds "${all[@]}" --set pool_ratio=32 \
        --set 'risk_model_settings={"fit_steps": 10, "num_features": 96}' --tag=-cheap --out "$OUT/sin-more" --resume
      pdts grid sinusoid --methods pdts --seeds "${all[@]}" --set pool_ratio=32 --set random_fraction=0.0625 \
        --set 'risk_model_settings={"fit_steps": 10, "num_features": 96}' --tag=-cheap-rf1 --out "$OUT/sin-more" --resume
      pdts grid sinusoid --methods pdts --seeds 0 1 2 5 10 13 --set pool_ratio=32 --set random_fraction=0.25 \
        --set 'risk_model_settings={"fit_steps": 10, "num_features": 96}' --tag=-cheap-rf25 --out "$OUT/sin-more" --resume ;;
    report)
      for d in main gamma gamma-full pool defaults-5000 rank defaults-main mpts-default defaults-min1 defaults-sum2; do
        if [ -d "$OUT/sinusoid-$d" ]; then pdts report "$OUT/sinusoid-$d" > /dev/null; fi
      done
      if [ -d "$OUT/sin-more" ]; then pdts report "$OUT/sin-more" --no-plots > /dev/null; fi ;;
    *) echo "unknown step $step (main|gamma|gamma-full|pool|defaults|defaults-full|seeds15|report)"; exit 2 ;;
  esac
done
