"""Returns of a DR run's checkpointed policy on chosen tasks (default: the env's reference task).

The validation metric averages 100 tasks across the whole training range; issue 11's landing
criterion is about one task (LunarLander's reference main engine power 13). This loads the TD3
policy of a run's last checkpoint (written after every evaluation, so an unfinished run has one)
and rolls it out deterministically, `--episodes` per task, episode seeds `--seed`, `--seed`+1, ...:

    python benchmarks/policy_returns.py runs/dr-erm-search/erm__f64-zoo-2m/seed0 --tasks 13 4 20

Prints one line per task: mean, min and std of the returns, and the success rate where the env
reports `is_success`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a DR run directory (with checkpoint.pt)")
    parser.add_argument("--tasks", type=float, nargs="+", default=None,
                        help="1-d tasks to evaluate (default: the env's reference task)")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1000)
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1; got {args.episodes}")

    from pdts.benchmarks.dr import episode_returns, load_policy, make_dr_env
    from pdts.runs import RunDir

    config = RunDir(args.run).read_config()
    model = load_policy(args.run)
    env = make_dr_env(config["env_id"], config.get("max_episode_steps"))
    reference = np.asarray(env.unwrapped.default_task, dtype=float)
    tasks = [reference] if args.tasks is None else [np.array([t]) for t in args.tasks]
    print(f"{args.run}: policy at {model.num_timesteps} env steps, {args.episodes} "
          f"deterministic episodes per task")
    for task in tasks:
        r, successes = episode_returns(model, env, range(args.seed, args.seed + args.episodes),
                                       {"task": task})
        success = f"  success {successes.mean():.2f}" if successes is not None else ""
        print(f"task {np.array2string(task, precision=4)}: mean {r.mean():8.1f}  min "
              f"{r.min():8.1f}  std {r.std():6.1f}{success}")


if __name__ == "__main__":
    main()
