"""SB3 TD3 speed on pdts/LunarLanderDR-v0 through the DR benchmark's own code path.

Each configuration builds the `DRExperiment` that `pdts grid lunarlander --methods erm --set ...`
would build (same config resolution, TaskSamplingCallback, TaskReplayBuffer, one torch thread),
fills the buffer past `learning_starts`, then times three things on it:

- **loop**: `experiment.train` over `--updates` gradient updates at the configuration's own
  schedule (what a run spends per budget step: env steps, callback, updates);
- **updates only**: `model.train(gradient_steps=--updates)` on the filled buffer;
- **collection only**: the same loop with the update schedule set to 0 updates per transition.

Levers: network widths, minibatch size, n_envs (one update per transition: `gradient_steps =
n_envs`, `train_freq=1`), and two ways to cut per-update overhead on CPU: PyTorch's fused Adam
(the benchmark's `td3.fused_adam` setting) and `nn.Module.compile()` (in
place, so SB3's state_dict keys and checkpoints are unchanged) of the four networks. The
benchmark's unfused Adam is torch's `foreach` form (bitwise its per-parameter loop); the
"Adam loop" cases put back torch's CPU default to show what that saves; likewise the benchmark's
TD3 policy writes the training-mode flags itself (`FastModeTD3Policy`, bitwise the same
training) and the "SB3 mode switches" cases put back SB3's `set_training_mode`. The learning
rate does not change the cost of an update and is not measured. Rates are per CPU second of this
process (the machine is shared) and per wall second. Prints a markdown table and the machine load
(`/proc/loadavg`) before and after.

    OMP_NUM_THREADS=1 python benchmarks/td3_speed.py [--updates 1000] [--only NAME ...]
    OMP_NUM_THREADS=1 python benchmarks/td3_speed.py --mode-share [--updates 1000]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import dataclass, field
from typing import Any

import torch


@dataclass(frozen=True)
class Case:
    name: str
    net_arch: tuple[int, ...]
    batch: int = 256
    n_envs: int = 1
    gradient_steps: int | None = None  # None: n_envs (one update per transition)
    compile: bool = False
    adam_foreach: bool = True  # False: torch's default per-parameter loop (same numbers)
    fast_mode: bool = True  # False: SB3's own set_training_mode (same numbers)
    extra: dict[str, Any] = field(default_factory=dict)


CASES = [
    # the schedule of docs/results/dr.md's budget runs: 0.1 updates per transition
    Case("dr.md budget runs (1 update / 10 transitions)", (256, 256), 256, 10, gradient_steps=1),
    Case("64-64", (64, 64)),
    Case("128-128", (128, 128)),
    Case("256-256", (256, 256)),
    Case("400-300", (400, 300)),
    Case("64-64, batch 100", (64, 64), 100),
    Case("128-128, batch 100", (128, 128), 100),
    Case("256-256, batch 100", (256, 256), 100),
    Case("64-64, 4 envs", (64, 64), 256, 4),
    Case("64-64, 10 envs", (64, 64), 256, 10),
    Case("256-256, 10 envs", (256, 256), 256, 10),
    Case("64-64, fused Adam", (64, 64), extra={"td3.fused_adam": True}),
    Case("256-256, fused Adam", (256, 256), extra={"td3.fused_adam": True}),
    Case("64-64, Adam loop", (64, 64), adam_foreach=False),
    Case("256-256, Adam loop", (256, 256), adam_foreach=False),
    Case("64-64, SB3 mode switches", (64, 64), fast_mode=False),
    Case("256-256, SB3 mode switches", (256, 256), fast_mode=False),
    Case("64-64, compiled", (64, 64), compile=True),
    Case("256-256, compiled", (256, 256), compile=True),
]


def load() -> str:
    with open("/proc/loadavg") as fh:
        return " ".join(fh.read().split()[:3])


def build(case: Case) -> Any:
    from pdts.benchmarks.dr import DRConfig, DRExperiment
    from pdts.benchmarks.registry import get_benchmark

    overrides = {
        "total_steps": 10_000_000, "n_envs": case.n_envs,
        "td3.net_arch": list(case.net_arch), "td3.batch_size": case.batch,
        "td3.train_freq": 1,
        "td3.gradient_steps": case.gradient_steps or case.n_envs, **case.extra,
    }
    config = get_benchmark("lunarlander").resolve("erm", 0, overrides=overrides)
    return DRExperiment(DRConfig.from_dict(config))


def speed_up(exp: Any, case: Case) -> float:
    """Compile the networks if the case says so; returns the seconds it took."""
    model = exp.model
    if not case.fast_mode:  # SB3's own method on the benchmark's policy object
        import types

        from stable_baselines3.td3.policies import TD3Policy
        model.policy.set_training_mode = types.MethodType(TD3Policy.set_training_mode,
                                                          model.policy)
    if not case.adam_foreach:
        for optimizer in (model.actor.optimizer, model.critic.optimizer):
            for group in optimizer.param_groups:
                group["foreach"] = False
    t0 = time.perf_counter()
    if case.compile:
        for net in (model.actor, model.actor_target, model.critic, model.critic_target):
            net.compile()
        model.train(gradient_steps=4, batch_size=model.batch_size)  # trigger compilation
    return time.perf_counter() - t0


def _timed(fn: Any) -> tuple[float, float]:
    """(wall seconds, CPU seconds of this process) of `fn()`."""
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w0, time.process_time() - c0


def measure(case: Case, updates: int) -> dict[str, Any]:
    exp = build(case)
    cb, model = exp.callback, exp.model
    exp.train(exp.cfg.td3.learning_starts + 500)  # fill the buffer, warm the caches
    compile_s = speed_up(exp, case)
    rate = cb.updates_per_transition

    # the loop at the case's own schedule
    s0, u0 = exp.counter(), cb.gradient_updates
    loop_wall, loop_cpu = _timed(lambda: exp.train(s0 + int(updates / rate)))
    loop_steps, loop_updates = exp.counter() - s0, cb.gradient_updates - u0

    train_wall, train_cpu = _timed(
        lambda: model.train(gradient_steps=updates, batch_size=model.batch_size))

    cb.updates_per_transition = 0.0
    s0 = exp.counter()
    collect_wall, collect_cpu = _timed(lambda: exp.train(s0 + updates))
    collect_steps = exp.counter() - s0
    exp.close()
    return {
        "case": case.name, "net": "-".join(map(str, case.net_arch)), "batch": case.batch,
        "n_envs": case.n_envs, "rate": rate,
        "loop_steps_cpu": loop_steps / loop_cpu, "loop_updates_cpu": loop_updates / loop_cpu,
        "loop_steps_wall": loop_steps / loop_wall,
        "updates_cpu": updates / train_cpu, "collect_steps_cpu": collect_steps / collect_cpu,
        "cpu_share": (loop_cpu + train_cpu + collect_cpu) / (loop_wall + train_wall
                                                             + collect_wall),
        "compile_s": compile_s if case.compile else None,
    }


def mode_switch_share(steps: int) -> list[str]:
    """CPU time inside `policy.set_training_mode` in the 64-64 loop, SB3's switch against the
    benchmark's `FastModeTD3Policy`, alternated twice on one experiment (timing the calls
    themselves, so the machine's load moves both sides alike)."""
    import types

    from stable_baselines3.td3.policies import TD3Policy

    from pdts.integrations.sb3 import FastModeTD3Policy

    exp = build(next(c for c in CASES if c.name == "64-64"))
    exp.train(exp.cfg.td3.learning_starts + 200)
    policy, lines = exp.model.policy, []
    for name, method in (("SB3's", TD3Policy.set_training_mode),
                         ("FastModeTD3Policy", FastModeTD3Policy.set_training_mode)) * 2:
        spent = {"calls": 0, "cpu": 0.0}

        def timed(self: Any, mode: bool, method: Any = method, spent: dict = spent) -> None:
            spent["calls"] += 1
            c0 = time.process_time()
            method(self, mode)
            spent["cpu"] += time.process_time() - c0

        policy.set_training_mode = types.MethodType(timed, policy)
        s0 = exp.counter()
        _, cpu = _timed(lambda: exp.train(s0 + steps))
        n = exp.counter() - s0
        lines.append(f"{name} set_training_mode: {spent['calls'] / n:.2f} calls per env step, "
                     f"{1e6 * spent['cpu'] / spent['calls']:.0f} us of CPU each, "
                     f"{100 * spent['cpu'] / cpu:.1f} % of the loop's CPU ({n} steps, "
                     f"{n / cpu:.0f} steps per CPU s)")
    exp.close()
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=1000,
                        help="gradient updates (and collection steps) per measurement")
    parser.add_argument("--only", nargs="+", default=None, metavar="NAME",
                        help="run only the cases whose name contains one of these strings")
    parser.add_argument("--mode-share", action="store_true",
                        help="only the share of the 64-64 loop spent switching training modes")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.mode_share:
        print("\n".join(mode_switch_share(args.updates)))
        return
    cases = [c for c in CASES if not args.only or any(s in c.name for s in args.only)]
    before, t_all = load(), time.perf_counter()
    rows = []
    for case in cases:
        rows.append(measure(case, args.updates))
        r = rows[-1]
        print(f"# {r['case']}: loop {r['loop_steps_cpu']:.0f} steps per CPU s, "
              f"{r['updates_cpu']:.0f} updates per CPU s alone, CPU share {r['cpu_share']:.2f} "
              f"(load {load()})", flush=True)
    print(f"\nSB3 TD3 on pdts/LunarLanderDR-v0 (ERM, DR benchmark code path), {args.updates} "
          f"updates per measurement; torch {torch.__version__}, 1 thread, "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"load average (1/5/15 min) {before} before, {load()} after; "
          f"{time.perf_counter() - t_all:.0f} s in all. Rates are per CPU second this process "
          "received (less sensitive to the other jobs on the machine than wall rates, but not "
          "free of them: shared caches); the wall rate and the CPU share show the "
          "contention.\n")
    print("| configuration | net | batch | n_envs | updates / transition | loop steps/s | "
          "loop updates/s | updates/s (updates only) | steps/s (collection only) | "
          "loop steps/s (wall) | CPU share |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        name = r["case"] + (f" ({r['compile_s']:.0f} s to compile)" if r["compile_s"] else "")
        print(f"| {name} | {r['net']} | {r['batch']} | {r['n_envs']} | {r['rate']:g} | "
              f"{r['loop_steps_cpu']:.0f} | {r['loop_updates_cpu']:.0f} | "
              f"{r['updates_cpu']:.0f} | {r['collect_steps_cpu']:.0f} | "
              f"{r['loop_steps_wall']:.0f} | {r['cpu_share']:.2f} |")


if __name__ == "__main__":
    main()
