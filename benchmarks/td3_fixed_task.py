"""Can TD3 solve the env at all with one fixed task? Plain Stable-Baselines3, no pdts sampler.

The DR runs (`benchmarks/dr.sh`) draw a new task every episode through the pdts pipeline (10
sub-envs, `TaskSamplingCallback`). When ERM does not learn there, this separates the three
suspects: the TD3 settings, the pipeline, and the randomisation itself. It trains SB3's TD3 on one
sub-env whose task never changes (the env's reference task unless `--task` is given), with
rl-baselines3-zoo's TD3 LunarLanderContinuous entry by default (gamma 0.98, 2e5 buffer, 1e4
learning starts, Adam 1e-3, noise 0.1, one update per transition; widths `--net`), and evaluates
deterministic episodes on the same task:

    python benchmarks/td3_fixed_task.py --steps 300000 --net 64,64 --out runs/td3-fixed/lunar-64.json

`--task-range LOW HIGH` trains on a 1-d task drawn uniformly from [LOW, HIGH] at every reset
instead (plain uniform domain randomisation, the script's own seeded generator), still
evaluating on the fixed task: which part of a randomisation range stops the learning.

Prints one line per evaluation (env steps, mean and min return, the success rate where the env
reports `is_success`, CPU-seconds so far) and writes
the curve as JSON (atomically, after every evaluation). Seeded: the same arguments give the same
curve on CPU.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np


def _widths(text: str) -> list[int]:
    try:
        widths = [int(w) for w in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--net must be comma-separated ints; got {text!r}")
    if not widths or min(widths) < 1:
        raise argparse.ArgumentTypeError(f"--net widths must be >= 1; got {text!r}")
    return widths


def _uniform_task_wrapper():
    import gymnasium as gym

    class UniformTask(gym.Wrapper):
        """A new 1-d task uniform in [low, high] at every reset (through `options`, so the
        env's own task contract validates it)."""

        def __init__(self, env: gym.Env, low: float, high: float, seed: int) -> None:
            super().__init__(env)
            self.low, self.high = low, high
            self.task_rng = np.random.default_rng(seed)

        def reset(self, *, seed=None, options=None):
            task = [float(self.task_rng.uniform(self.low, self.high))]
            return self.env.reset(seed=seed, options={**(options or {}), "task": task})

    return UniformTask


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env-id", default="pdts/LunarLanderDR-v0")
    parser.add_argument("--task", type=float, nargs="+", default=None,
                        help="the fixed task (default: the env's reference task)")
    parser.add_argument("--task-range", type=float, nargs=2, default=None, metavar=("LOW", "HIGH"),
                        help="train on a 1-d task uniform in [LOW, HIGH] per episode")
    parser.add_argument("--n-envs", type=int, default=1,
                        help="parallel envs (DummyVecEnv), with as many gradient steps per "
                             "vector step: one update per transition, as the DR benchmark runs")
    parser.add_argument("--steps", type=int, default=300_000)
    parser.add_argument("--net", type=_widths, default=[64, 64])
    parser.add_argument("--gamma", type=float, default=0.98)
    parser.add_argument("--learning-rate", type=float, default=1e-3)
    parser.add_argument("--buffer-size", type=int, default=200_000)
    parser.add_argument("--learning-starts", type=int, default=10_000)
    parser.add_argument("--noise", type=float, default=0.1)
    parser.add_argument("--eval-every", type=int, default=25_000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="JSON file for the curve")
    args = parser.parse_args()
    if args.task_range is not None and not args.task_range[0] <= args.task_range[1]:
        parser.error(f"--task-range must be LOW <= HIGH; got {args.task_range}")
    for name in ("steps", "eval_every", "eval_episodes", "buffer_size", "n_envs"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1; got {getattr(args, name)}")
    if args.eval_every % args.n_envs:  # SB3 counts steps n_envs at a time
        parser.error(f"--eval-every must be a multiple of --n-envs; got {args.eval_every} and "
                     f"{args.n_envs}")

    import gymnasium as gym
    import torch
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    import pdts.envs  # noqa: F401  (registers the pdts envs)
    from pdts.benchmarks.dr import episode_returns
    from pdts.runs import atomic_write_json

    torch.set_num_threads(1)
    UniformTask = _uniform_task_wrapper()

    def make_env() -> gym.Env:
        env = gym.make(args.env_id)
        if args.task is not None:
            env.unwrapped.set_task(args.task)  # sticky: every later episode keeps it
        return env

    eval_env = make_env()
    task = [float(t) for t in getattr(eval_env.unwrapped, "default_task", args.task or [])]
    if args.task is not None:
        task = list(args.task)
    curve: list[dict[str, float]] = []
    start = time.process_time()

    def evaluate(model: TD3, steps: int) -> None:
        # episode seeds far from training's, the same at every evaluation
        r, successes = episode_returns(model, eval_env, range(1_000_000,
                                                              1_000_000 + args.eval_episodes))
        row = {"steps": steps, "mean": float(r.mean()), "min": float(r.min()),
               "std": float(r.std()), "cpu_s": time.process_time() - start}
        if successes is not None:  # Pusher and ErgoReacher say; LunarLander does not
            row["success"] = float(successes.mean())
        curve.append(row)
        success = f"  success {row['success']:.2f}" if successes is not None else ""
        print(f"{steps:>8d} steps  mean {row['mean']:8.1f}  min {row['min']:8.1f}{success}  "
              f"cpu {row['cpu_s']:7.0f} s", flush=True)
        if args.out is not None:
            atomic_write_json(args.out, {"args": {k: (str(v) if isinstance(v, Path) else v)
                                                  for k, v in vars(args).items()},
                                         "task": task, "curve": curve})

    class Every(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % args.eval_every == 0:
                evaluate(self.model, self.num_timesteps)
            return True

    def make_train_env(rank: int = 0) -> gym.Env:
        env = make_env()
        if args.task_range is not None:
            env = UniformTask(env, *args.task_range, seed=args.seed + rank)
        return env

    if args.n_envs == 1:
        env = make_train_env()
    else:
        from stable_baselines3.common.vec_env import DummyVecEnv
        env = DummyVecEnv([lambda rank=rank: make_train_env(rank) for rank in range(args.n_envs)])
    n_actions = env.action_space.shape[0]
    model = TD3(
        "MlpPolicy", env, learning_rate=args.learning_rate, buffer_size=args.buffer_size,
        learning_starts=args.learning_starts, gamma=args.gamma, train_freq=1,
        gradient_steps=args.n_envs,
        action_noise=NormalActionNoise(np.zeros(n_actions), args.noise * np.ones(n_actions)),
        policy_kwargs={"net_arch": args.net}, seed=args.seed, device="cpu", verbose=0,
    )
    evaluate(model, 0)
    model.learn(total_timesteps=args.steps, callback=Every())


if __name__ == "__main__":
    main()
