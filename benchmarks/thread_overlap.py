"""Can a sampler hide its cost by preparing the next batch in a background thread?

A model-based sampler's next batch is fixed once `update()` returns, so it could be computed in a
thread while the caller trains. This measures whether that pays in CPython: a small-MLP training
loop (the sinusoid benchmark's kind of learner: many small torch ops) runs alone, then beside a
thread that repeatedly does one of

- `draw`: the default PDTS sampler's whole next batch on the sinusoid's space (pool 1024,
  random-feature scoring, the min-distance greedy: NumPy calls on small arrays);
- `cos`: only the scoring's float32 cosines of a 1024 x 128 array (one torch op that releases
  the GIL);

with a 2 ms pause between repetitions (about one learner step), and prints the learner's time
for each. Needs a free core for the thread (pause other jobs):

    python benchmarks/thread_overlap.py --steps 3000
"""

from __future__ import annotations

import argparse
import threading
import time

import numpy as np
import torch


def learner_seconds(steps: int) -> float:
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Linear(1, 40), torch.nn.ReLU(), torch.nn.Linear(40, 40),
                              torch.nn.ReLU(), torch.nn.Linear(40, 1))
    optimizer = torch.optim.Adam(net.parameters())
    x = torch.randn(160, 1)
    start = time.perf_counter()
    for _ in range(steps):
        optimizer.zero_grad()
        (net(x) ** 2).mean().backward()
        optimizer.step()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=3000, help="learner steps per measurement")
    args = parser.parse_args()
    if args.steps < 1:
        parser.error(f"--steps must be >= 1; got {args.steps}")
    torch.set_num_threads(1)

    import pdts
    from pdts.benchmarks.sinusoid import SINUSOID_SPACE

    sampler = pdts.make_sampler("pdts", SINUSOID_SPACE, batch_size=16, seed=0)
    rng = np.random.default_rng(0)
    for _ in range(50):  # past warm-up and the first kernel refits
        tasks = sampler.sample()
        sampler.update(tasks, np.sin(tasks).sum(1) + 0.1 * rng.normal(size=len(tasks)))
    features = torch.rand(1024, 128)
    work = {
        # the sampler's proposal step (nothing else uses this sampler while the thread runs)
        "draw": sampler.sample,
        "cos": lambda: features.clone().cos_(),
    }

    print("| background thread | learner time | x alone | thread repetitions |")
    print("|---|---|---|---|")
    alone = learner_seconds(args.steps)
    print(f"| none | {alone:.2f} s | x1.00 | - |")
    for name, fn in work.items():
        stop, count = threading.Event(), [0]

        def loop(fn=fn, count=count, stop=stop) -> None:
            while not stop.is_set():
                fn()
                count[0] += 1
                time.sleep(0.002)

        thread = threading.Thread(target=loop, daemon=True)
        thread.start()
        seconds = learner_seconds(args.steps)
        stop.set()
        thread.join()
        print(f"| {name} | {seconds:.2f} s | x{seconds / alone:.2f} | {count[0]} |")


if __name__ == "__main__":
    main()
