"""Meta-RL rollout and meta-iteration speed (docs/results/metarl.md, "Speed").

For each env family: `K x N` trajectories of the MAML policy (20 tasks x 20 trajectories, the
full horizon) stepped in lock-step with one batched policy forward per step, by
(a) `pdts.metarl.rollout.BatchedSampler` (bare `MjData`, vectorised rewards) and
(b) gymnasium's `SyncVectorEnv` over the same registered envs;
then the seconds of one MAML-TRPO outer step on those trajectories (after a warm-up step). One
thread.

    python benchmarks/metarl_speed.py [--envs pdts/ReacherPos-v0 ...] [--out speed.json]

With `--runs DIR ...` it instead reads the `result.json` files under each DIR (short
`pdts grid` runs, e.g. `bash benchmarks/metarl.sh iter-speed`) and prints the seconds per
meta-iteration of the rollouts and of the learner, and per evaluation, as a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
import torch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=["pdts/ReacherPos-v0",
                                                      "pdts/HalfCheetahVel-v0",
                                                      "pdts/Walker2dVel-v0"])
    parser.add_argument("--tasks", type=int, default=20)
    parser.add_argument("--trajectories", type=int, default=20)
    parser.add_argument("--out", default=None)
    parser.add_argument("--runs", nargs="+", default=None,
                        help="summarise the per-iteration timings of these run folders")
    args = parser.parse_args()
    if args.runs:
        summarise_runs(args.runs)
        return
    torch.set_num_threads(1)
    from pdts.metarl.memory import keep_freed_memory
    keep_freed_memory()
    import gymnasium as gym

    from pdts.envs.metarl import FAMILIES
    from pdts.metarl.maml_trpo import MAMLTRPO
    from pdts.metarl.policy import forward, init_policy
    from pdts.metarl.rollout import BatchedSampler

    rows = []
    for env_id in args.envs:
        family = FAMILIES[env_id]()
        k, n, horizon = args.tasks, args.trajectories, family.HORIZON
        rng = np.random.default_rng(0)
        gen = torch.Generator().manual_seed(0)
        params = init_policy(family.OBS_DIM, family.act_dim, generator=gen)
        tasks = family.task_space.sample(k, rng)
        sampler = BatchedSampler(family)
        sampler.sample(tasks[:2], params, 2, rng=rng, generator=gen, batched_params=False)
        t0 = time.perf_counter()
        support = sampler.sample(tasks, params, n, rng=rng, generator=gen, batched_params=False)
        batched_s = time.perf_counter() - t0
        learner = MAMLTRPO(params)
        adapted = learner.adapt(support)
        query = sampler.sample(tasks, adapted, n, rng=rng, generator=gen, batched_params=True)
        MAMLTRPO(params).step(support, query)  # warm-up: the first step in a process is slower
        t0 = time.perf_counter()
        learner.step(support, query)
        step_s = time.perf_counter() - t0

        envs = gym.vector.SyncVectorEnv([lambda: gym.make(env_id) for _ in range(k * n)])
        task_list = np.repeat(tasks, n, axis=0)
        obs = np.stack([envs.envs[i].reset(seed=i, options={"task": task_list[i]})[0]
                        for i in range(k * n)])
        t0 = time.perf_counter()
        for _ in range(horizon):
            with torch.no_grad():
                mean, std = forward(params, torch.as_tensor(obs, dtype=torch.float32))
                action = (mean + std * torch.randn(mean.shape, generator=gen)).numpy()
            obs, *_ = envs.step(action.astype(np.float64))
        vector_s = time.perf_counter() - t0
        envs.close()
        steps = k * n * horizon
        rows.append({"env": env_id, "tasks": k, "trajectories": n, "horizon": horizon,
                     "batched_steps_per_s": steps / batched_s,
                     "sync_vector_env_steps_per_s": steps / vector_s,
                     "speedup": vector_s / batched_s,
                     "rollout_s_per_iteration": 2 * batched_s, "outer_step_s": step_s})
        print(json.dumps(rows[-1]))
    info = {"rows": rows, "machine": platform.processor() or platform.machine(),
            "load_average": os.getloadavg(), "torch_threads": torch.get_num_threads()}
    if args.out:
        with open(args.out, "w") as handle:
            json.dump(info, handle, indent=1)


def summarise_runs(folders: list[str]) -> None:
    """One row per run: timing.{rollout,learner}_s / iterations, eval_s / evaluations."""
    import glob

    print("| runs | method | iterations | rollout s/it | learner s/it | s per evaluation |")
    print("|---|---|---|---|---|---|")
    for folder in folders:
        for path in sorted(glob.glob(os.path.join(folder, "**", "result.json"), recursive=True)):
            with open(path) as handle:
                result = json.load(handle)
            timing, iterations = result["timing"], result["budget"]
            with open(os.path.join(os.path.dirname(path), "metrics.jsonl")) as handle:
                evals = sum(1 for line in handle if json.loads(line).get("kind") == "eval")
            rollout, learner = timing["rollout_s"] / iterations, timing["learner_s"] / iterations
            print(f"| {folder} | {result['method']} | {iterations} | {rollout:.2f} | "
                  f"{learner:.2f} | {timing['eval_s'] / max(evals, 1):.1f} |")


if __name__ == "__main__":
    main()
