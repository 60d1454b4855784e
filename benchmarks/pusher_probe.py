"""What a Pusher policy does with the puck: distances at the start and end of its episodes.

The validation return (-0.1 |a|^2 - puck-goal distance, summed over 100 steps) does not say
whether the arm fails to reach the puck or pushes it the wrong way; this does. Loads the TD3
policy from a DR run directory's checkpoint (written after every evaluation, so an unfinished
run has one too) and rolls it out deterministically on the default task:

    python benchmarks/pusher_probe.py runs/dr-erm-search/erm__pusher/seed0 --episodes 40

Prints, over the episodes: the puck-goal distance at the first and the last step, the closest
the paddle centre came to the puck, the fraction of episodes that ended at least 0.05 m nearer
the goal than they started, and the success rate (puck centre on the goal disc, radius 0.15 m).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a pusher run directory (with checkpoint.pt)")
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--seed", type=int, default=1000, help="episode seeds seed, seed+1, ...")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1; got {args.episodes}")

    import gymnasium as gym

    from pdts.envs import ENV_IDS  # importing registers the ids
    from pdts.benchmarks.dr import load_policy
    from pdts.runs import RunDir

    run = RunDir(args.run)
    config = run.read_config()
    pusher_ids = [i for i in ENV_IDS if i.startswith("pdts/PusherDR")]  # the variants too
    env_id = config.get("env_id")
    if env_id not in pusher_ids:
        parser.error(f"run must be a Pusher DR run ({', '.join(pusher_ids)}); got env_id {env_id!r}")
    model = load_policy(run.path)
    env = gym.make(env_id)  # the run's own reward; the puck and goal distances are the same
    rows = []
    for episode in range(args.episodes):
        obs, _ = env.reset(seed=args.seed + episode)
        start, closest, info = None, np.inf, {}
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            start = info["goal_dist"] if start is None else start  # pre-step: the start
            closest = min(closest, info["arm_dist"])
            done = terminated or truncated
        rows.append((start, info["goal_dist"], closest, float(info.get("is_success", 0.0))))
    r = np.asarray(rows)
    print(f"{args.run} at {model.num_timesteps} env steps, {args.episodes} episodes on the default "
          f"task: puck-goal {r[:, 0].mean():.3f} m at the start, {r[:, 1].mean():.3f} at the "
          f"end (median {np.median(r[:, 1]):.3f}); paddle-puck closest {r[:, 2].mean():.3f} "
          f"(median {np.median(r[:, 2]):.3f}); nearer the goal by 0.05 m or more "
          f"{np.mean(r[:, 1] < r[:, 0] - 0.05):.2f}; success {r[:, 3].mean():.2f}")


if __name__ == "__main__":
    main()
