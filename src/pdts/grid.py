"""Run a grid of (method, seed, sweep value) runs, in parallel, resumably.

The grid is a list of `RunSpec`s; a `Backend` decides where each `execute(spec)` runs. Backends
only move specs and progress ticks around: benchmarks never know which backend runs them, so a
cluster backend is one more class here (`RayBackend` is one).
"""

from __future__ import annotations

import itertools
import multiprocessing as mp
import os
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol

from pdts.errors import InputDataError, MissingDependencyError


@dataclass(frozen=True)
class RunSpec:
    """One run: which benchmark, method, seed, preset and overrides, and where it is stored."""

    benchmark: str
    method: str
    seed: int
    run_dir: str
    preset: str = "default"
    overrides: dict[str, Any] = field(default_factory=dict)
    label: str = ""


def run_label(method: str, sweep: dict[str, Any], tag: str = "") -> str:
    """Directory-safe name of a grid cell, e.g. `pdts__gamma=0.5`."""
    parts = [method] + [f"{k}={v}" for k, v in sorted(sweep.items())] + ([tag] if tag else [])
    return "__".join(str(p).replace("/", "_").replace(" ", "") for p in parts)


def build_grid(benchmark: str, methods: list[str], seeds: list[int], out: str | os.PathLike[str],
               *, preset: str = "default", overrides: dict[str, Any] | None = None,
               sweeps: dict[str, list[Any]] | None = None, tag: str = "") -> list[RunSpec]:
    """Cartesian product methods x sweep values x seeds; run dirs `out/label/seed{seed}`."""
    if not methods or not seeds:
        raise InputDataError(f"`methods` and `seeds` must be non-empty; got {methods}, {seeds}")
    sweeps = sweeps or {}
    keys = sorted(sweeps)
    specs = []
    for method in methods:
        for values in itertools.product(*(sweeps[k] for k in keys)):
            sweep = dict(zip(keys, values))
            label = run_label(method, sweep, tag)
            for seed in seeds:
                specs.append(RunSpec(benchmark, method, int(seed),
                                     str(Path(out) / label / f"seed{seed}"), preset,
                                     {**(overrides or {}), **sweep}, label))
    return specs


def execute(spec: RunSpec, resume: bool = False, progress: Callable[[int, int], None] | None = None
            ) -> dict[str, Any]:
    """Run one spec in this process (skipping it if already finished)."""
    import torch

    from pdts.benchmarks.registry import get_benchmark
    from pdts.runs import RunDir

    # one thread per run: with several runs per machine, extra threads only fight for cores
    torch.set_num_threads(1)
    run_dir = RunDir(spec.run_dir)
    if run_dir.finished:
        return {"run_dir": spec.run_dir, "status": "skipped (finished)", "seconds": 0.0}
    bench = get_benchmark(spec.benchmark)
    config = bench.resolve(spec.method, spec.seed, preset=spec.preset, overrides=spec.overrides)
    config["label"] = spec.label or spec.method
    start = time.perf_counter()
    bench.run(config, run_dir, resume=resume or run_dir.started, progress=progress)
    return {"run_dir": spec.run_dir, "status": "finished", "seconds": time.perf_counter() - start}


class Backend(Protocol):
    def run(self, specs: list[RunSpec], resume: bool,
            on_progress: Callable[[str, int, int], None]) -> list[dict[str, Any]]:
        """Run every spec; call `on_progress(run_dir, done, total)`; return one summary each."""


class SerialBackend:
    """Runs specs one after another in this process (debugging, tests)."""

    def run(self, specs, resume, on_progress):
        summaries = []
        for spec in specs:
            def progress(done: int, total: int, run_dir: str = spec.run_dir) -> None:
                on_progress(run_dir, done, total)

            summaries.append(_guarded(spec, resume, progress))
        return summaries


def _guarded(spec: RunSpec, resume: bool, progress) -> dict[str, Any]:
    try:
        return execute(spec, resume, progress)
    except Exception:  # one failing run must not take the grid down; its error is reported
        return {"run_dir": spec.run_dir, "status": "failed", "error": traceback.format_exc()}


def _worker(spec: RunSpec, resume: bool, queue) -> dict[str, Any]:
    last = [0.0]

    def progress(done: int, total: int) -> None:
        now = time.monotonic()
        if now - last[0] > 0.5 or done == total:  # throttle: queue traffic is not free
            last[0] = now
            queue.put((spec.run_dir, done, total))

    return _guarded(spec, resume, progress)


class LocalBackend:
    """Worker processes on this machine (default: one per core), spawned, not forked."""

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or os.cpu_count() or 1

    def run(self, specs, resume, on_progress):
        ctx = mp.get_context("spawn")
        with ctx.Manager() as manager:
            queue = manager.Queue()
            with ProcessPoolExecutor(self.workers, mp_context=ctx) as pool:
                futures = {pool.submit(_worker, s, resume, queue): s for s in specs}
                summaries = []
                pending = set(futures)
                while pending:
                    while not queue.empty():
                        on_progress(*queue.get())
                    done = {f for f in pending if f.done()}
                    for f in done:
                        summaries.append(f.result())
                        pending.discard(f)
                    if pending:
                        time.sleep(0.2)
                while not queue.empty():
                    on_progress(*queue.get())
        order = {s.run_dir: i for i, s in enumerate(specs)}
        return sorted(summaries, key=lambda r: order[r["run_dir"]])


class RayBackend:
    """Runs each spec as a Ray task (`pip install "pdts[ray]"`); progress is per finished run.

    Connects to `address` (e.g. "auto" inside a cluster) or starts a local Ray instance.
    """

    def __init__(self, address: str | None = None, num_cpus_per_run: float = 1.0) -> None:
        try:
            import ray
        except ImportError as exc:
            raise MissingDependencyError('RayBackend needs ray: pip install "pdts[ray]"') from exc
        self.ray, self.address, self.num_cpus = ray, address, num_cpus_per_run

    def run(self, specs, resume, on_progress):
        ray = self.ray
        if not ray.is_initialized():
            ray.init(address=self.address, include_dashboard=False, log_to_driver=False)
        remote = ray.remote(num_cpus=self.num_cpus)(_guarded)
        refs = {remote.remote(s, resume, None): s for s in specs}
        summaries = []
        for ref in as_completed_refs(ray, list(refs)):
            summary = ray.get(ref)
            on_progress(refs[ref].run_dir, 1, 1)
            summaries.append(summary)
        order = {s.run_dir: i for i, s in enumerate(specs)}
        return sorted(summaries, key=lambda r: order[r["run_dir"]])


def as_completed_refs(ray, refs):
    while refs:
        ready, refs = ray.wait(refs, num_returns=1)
        yield from ready


def run_grid(specs: list[RunSpec], backend: Backend | None = None, *, resume: bool = False,
             show_progress: bool = True) -> list[dict[str, Any]]:
    """Run `specs` on `backend` with a progress bar; finished runs are skipped when resuming."""
    from pdts.benchmarks.registry import get_benchmark

    backend = backend or LocalBackend()
    for spec in specs:  # bad names and overrides fail here, cleanly, before any worker starts
        get_benchmark(spec.benchmark).resolve(spec.method, spec.seed, preset=spec.preset,
                                              overrides=spec.overrides)
    if not resume:
        clash = [s.run_dir for s in specs if (Path(s.run_dir) / "config.json").exists()]
        if clash:
            raise InputDataError(
                f"`out` already holds {len(clash)} of these runs (e.g. {clash[0]}); pass --resume "
                "to continue them or choose another directory"
            )
    state: dict[str, tuple[int, int]] = {}
    bar = None
    if show_progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(specs), desc="runs", unit="run", smoothing=0.05)

    def on_progress(run_dir: str, done: int, total: int) -> None:
        state[run_dir] = (done, total)
        if bar is not None:
            finished = sum(1 for d, t in state.values() if d >= t)
            bar.n = finished + sum(d / t for d, t in state.values() if d < t and t)
            bar.set_postfix_str(f"{finished}/{len(specs)} finished")
            bar.refresh()

    summaries = backend.run(specs, resume, on_progress)
    if bar is not None:
        bar.n = len(specs)
        bar.close()
    return summaries


__all__ = ["Backend", "LocalBackend", "RayBackend", "RunSpec", "SerialBackend", "build_grid",
           "execute", "run_grid", "run_label"]
