"""Which LunarLander main engine powers can be landed at all, whatever the policy.

`pdts/LunarLanderDR-v0` trains on main engine powers in [4, 20] (the paper's range). Per power
this prints:

- `thrust/weight`: the main engine's full-throttle impulse per frame over the weight's impulse per
  frame, `power * MAIN_ENGINE_Y_LOCATION / SCALE / (total mass * |gravity| / FPS)` (gymnasium's
  impulse without its random dispersion; the bodies' masses read from Box2D). Below 1 nothing
  can stop the descent.
- `vy change`: the measured change of the (normalised) vertical velocity over 50 frames of full
  main throttle after 10 (mean over the episode seeds); negative: still falling faster.
- `heuristic`: returns of gymnasium's own hand-written lander (`lunar_lander.heuristic`, tuned
  for power 13; it lands there at about 280) as mean and min over `--episodes` episodes, and
  the same controller with its throttle gain multiplied by 13 / power (`oracle gain`: it knows
  the power).

    python benchmarks/lunar_physics.py            # a few seconds on one core
    python benchmarks/lunar_physics.py --validation 2   # and the heuristic on the benchmark's
                                                        # 100 validation tasks (about a minute)

`--validation E` also scores the heuristic as the benchmark scores a policy: the same 100
held-out tasks, `E` episodes each with the evaluation's episode seeds, mean and CVaR of the
per-task mean returns: a reference point for the tables in docs/results/dr.md.

A policy trained on the whole range therefore faces a share of tasks on which every episode
ends in a crash; CVaR_0.9 of the validation returns averages the worst tenth of the range.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

DEFAULT_POWERS = [2.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 13.0, 16.0, 20.0, 23.0]


class HeuristicLander:
    """gymnasium's LunarLander heuristic behind SB3's `predict` interface, with the error term
    of its main throttle command (`hover_todo * 20 - 1`) scaled by `gain`."""

    def __init__(self, env, gain: float = 1.0) -> None:
        self.env, self.gain = env, gain

    def predict(self, obs, deterministic: bool = True):
        from gymnasium.envs.box2d.lunar_lander import heuristic
        action = np.asarray(heuristic(self.env.unwrapped, obs), dtype=np.float64)
        if self.gain != 1.0:  # recompute the main throttle from the heuristic's own terms
            s = obs
            hover_todo = (0.55 * abs(s[0]) - s[1]) * 0.5 - s[3] * 0.5
            if s[6] or s[7]:
                hover_todo = -s[3] * 0.5
            action[0] = np.clip(hover_todo * 20 * self.gain - 1, -1.0, 1.0)
        return action, None


def thrust_to_weight(env, power: float) -> float:
    from gymnasium.envs.box2d import lunar_lander as ll
    lander = env.unwrapped
    mass = lander.lander.mass + sum(leg.mass for leg in lander.legs)
    impulse = power * ll.MAIN_ENGINE_Y_LOCATION / ll.SCALE  # per frame at full throttle
    return impulse / (mass * abs(lander.world.gravity[1]) / ll.FPS)


def full_throttle_dvy(env, power: float, seeds: list[int]) -> float:
    changes = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed, options={"task": [power]})
        vys = []
        for _ in range(60):
            obs, _, terminated, truncated, _ = env.step(np.array([1.0, 0.0]))
            vys.append(float(obs[3]))
            if terminated or truncated:
                break
        changes.append(vys[-1] - vys[min(9, len(vys) - 1)])
    return float(np.mean(changes))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--powers", type=float, nargs="+", default=DEFAULT_POWERS)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0, help="first episode seed")
    parser.add_argument("--env-id", default="pdts/LunarLanderDR-v0",
                        help="pdts/LunarLanderDR-authors-v0: the authors' side engine (6.0)")
    parser.add_argument("--validation", type=int, default=0, metavar="E",
                        help="also score the heuristic on the validation tasks, E episodes each")
    parser.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1; got {args.episodes}")
    if args.validation < 0:
        parser.error(f"--validation must be >= 0; got {args.validation}")
    if any(not p > 0 for p in args.powers):
        parser.error(f"--powers must all be > 0; got {args.powers}")

    import gymnasium as gym

    import pdts.envs  # noqa: F401  (registers pdts/LunarLanderDR-v0)
    from pdts.benchmarks.dr import episode_returns
    from pdts.runs import atomic_write_json

    low, high = min(args.powers), max(args.powers)
    env = gym.make(args.env_id, task_low=min(low, 4.0), task_high=max(high, 20.0))
    env.reset(seed=args.seed)
    seeds = list(range(args.seed, args.seed + args.episodes))
    rows = []
    print("| main engine power | thrust/weight | vy change, 50 frames of full throttle | "
          "heuristic mean | heuristic min | oracle gain mean | oracle gain min |")
    print("|---|---|---|---|---|---|---|")
    for power in args.powers:
        options = {"task": [power]}
        plain, _ = episode_returns(HeuristicLander(env), env, seeds, options)
        oracle, _ = episode_returns(HeuristicLander(env, 13.0 / power), env, seeds, options)
        row = {"power": power, "thrust_to_weight": thrust_to_weight(env, power),
               "full_throttle_dvy": full_throttle_dvy(env, power, seeds),
               "heuristic_mean": float(plain.mean()), "heuristic_min": float(plain.min()),
               "oracle_mean": float(oracle.mean()), "oracle_min": float(oracle.min())}
        rows.append(row)
        print(f"| {power:g} | {row['thrust_to_weight']:.2f} | {row['full_throttle_dvy']:+.3f} | "
              f"{row['heuristic_mean']:.1f} | {row['heuristic_min']:.1f} | "
              f"{row['oracle_mean']:.1f} | {row['oracle_min']:.1f} |")
    report = {"env_id": args.env_id, "episodes": args.episodes, "seed": args.seed, "rows": rows}
    if args.validation:
        report["validation"] = validation_scores(env, args.validation)
        print("\ngymnasium's heuristic on the benchmark's validation tasks "
              f"({args.validation} episodes each):",
              ", ".join(f"{k} {v:.1f}" for k, v in report["validation"].items()))
    if args.json is not None:
        atomic_write_json(args.json, report)


def validation_scores(env, episodes: int) -> dict[str, float]:
    """The heuristic scored as `DRExperiment.evaluate` scores a policy: the validation tasks of
    `env`'s own range and the evaluation's episode seeds (`pdts.benchmarks.dr`)."""
    import gymnasium as gym

    from pdts.benchmarks.dr import DRConfig, episode_returns, episode_seed, validation_tasks
    from pdts.metrics import cvar

    space = gym.make(env.spec.id).unwrapped.task_space  # `env` was widened for the sweep
    tasks = validation_tasks(DRConfig(), space)
    policy = HeuristicLander(env)
    per_task = np.array([episode_returns(policy, env, [episode_seed(j, e, episodes)
                                                       for e in range(episodes)],
                                         {"task": task})[0].mean()
                         for j, task in enumerate(tasks)])
    return {"mean": float(per_task.mean()),
            **{f"cvar{a}": cvar(per_task, a, returns=True) for a in (0.5, 0.7, 0.9)}}

if __name__ == "__main__":
    main()
