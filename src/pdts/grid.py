"""Run a grid of (method, seed, sweep value) runs, in parallel, resumably.

The grid is a list of `RunSpec`s; a `Backend` decides where each `execute(spec)` runs. Backends
only move specs and progress ticks around: benchmarks never know which backend runs them, so a
cluster backend is one more class here (`RayBackend` is one).
"""

from __future__ import annotations

import ctypes
import itertools
import json
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from queue import Empty
from typing import Any, Callable, Protocol

from pdts.errors import InputDataError, MissingDependencyError, PDTSError, check_positive_int
from pdts.runs import RunDir, config_diff, describe_diff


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
    # lengthen a run stored with a smaller budget (`Benchmark.extension_problems`) to this one's
    extend: bool = False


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
    named = [("methods", methods), ("seeds", [int(s) for s in seeds])]
    named += [(f"sweep {k}", list(v)) for k, v in sweeps.items()]
    for name, values in named:  # a repeat would put two writers on one run folder
        repeated = sorted({repr(v) for v in values if values.count(v) > 1})
        if repeated:
            raise InputDataError(
                f"`{name}` must not repeat a value; got {values} ({', '.join(repeated)} repeated)"
            )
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


def resolve_spec(spec: RunSpec) -> dict[str, Any]:
    """The config `spec` runs with (the benchmark validates it fully; nothing is written)."""
    from pdts.benchmarks.registry import get_benchmark

    config = get_benchmark(spec.benchmark).resolve(spec.method, spec.seed, preset=spec.preset,
                                                   overrides=spec.overrides)
    config["label"] = spec.label or spec.method
    return config


def _skipped(spec: RunSpec) -> dict[str, Any]:
    return {"run_dir": spec.run_dir, "status": "skipped (finished)", "seconds": 0.0}


def execute(spec: RunSpec, resume: bool = False, progress: Callable[[int, int], None] | None = None
            ) -> dict[str, Any]:
    """Run one spec in this process (skipping it if already finished)."""
    import torch
    from threadpoolctl import threadpool_limits

    from pdts.benchmarks.registry import get_benchmark

    # one thread per run: with several runs per machine, extra threads only fight for cores
    # (NumPy/SciPy's OpenBLAS too: its spinning threads made a 256 x 256 Cholesky 1000x slower
    # next to another busy run)
    torch.set_num_threads(1)
    threadpool_limits(1)
    run_dir = RunDir(spec.run_dir)
    bench = get_benchmark(spec.benchmark)
    config = resolve_spec(spec)
    lengthen = spec.extend and run_dir.started and _differs(bench, config, run_dir)
    if run_dir.finished and not lengthen:
        run_dir.read_result()  # a damaged result is reported, naming the file, not skipped
        return _skipped(spec)
    start = time.perf_counter()
    with run_dir:  # the lock goes with this process's run, however it ends
        if lengthen:
            _extend(bench, run_dir, config)
        # a started folder is continued even without `resume`: that is a retried task (Ray),
        # since `plan` refuses unfinished runs up front unless resuming
        bench.run(config, run_dir, resume=resume or run_dir.started, progress=progress)
    return {"run_dir": spec.run_dir, "status": "finished", "seconds": time.perf_counter() - start}


def _differs(bench: Any, config: dict[str, Any], run: RunDir) -> bool:
    """Whether the stored run's config (upgraded) is not `config` (compared as JSON)."""
    stored = bench.config_class.upgrade(run.read_config())
    return bool(config_diff(stored, json.loads(json.dumps(config))))


def _extend(bench: Any, run: RunDir, config: dict[str, Any]) -> None:
    problems = bench.extension_problems(run.read_config(), config)
    if problems:
        raise InputDataError(f"the run in {run.path} cannot be extended: {'; '.join(problems)}")
    run.extend(config, budget_key=bench.budget_field, may_differ=bench.budget_relative,
               upgrade=bench.config_class.upgrade)


def plan(specs: list[RunSpec], resume: bool) -> tuple[list[RunSpec], list[dict[str, Any]]]:
    """Validate every spec, then split them into runs to do and finished runs to skip.

    Nothing is written until every spec has resolved and no run folder is claimed twice; then
    each folder to run is created and checked for a live writer and a writable disk.

    Raises:
        InputDataError: a spec does not resolve, two specs share a folder, a folder holds a run
            with another configuration, or holds an unfinished run and `resume` is False.
        RunStoreError: a folder cannot be written or another process is writing to it.
    """
    seen: dict[str, int] = {}
    for spec in specs:
        seen[spec.run_dir] = seen.get(spec.run_dir, 0) + 1
    clashes = [d for d, n in seen.items() if n > 1]
    if clashes:
        raise InputDataError(
            f"`specs` must give every run its own folder; {clashes[0]} is used "
            f"{seen[clashes[0]]} times (a repeated method, seed or sweep value?)"
        )
    from pdts.benchmarks.registry import get_benchmark

    todo, skipped, unfinished = [], [], []
    for spec in specs:
        config = json.loads(json.dumps(resolve_spec(spec)))
        run = RunDir(spec.run_dir)
        if not run.started:
            todo.append(spec)
            continue
        bench = get_benchmark(spec.benchmark)
        diff = config_diff(bench.config_class.upgrade(run.read_config()), config)
        if diff and spec.extend:
            problems = bench.extension_problems(run.read_config(), config)
            if problems:
                raise InputDataError(
                    f"`{run.path}` holds a run that cannot be extended to this command's: "
                    f"{'; '.join(problems)}"
                )
            todo.append(spec)
            continue
        if diff:
            hint = (" (or --extend, to lengthen it)" if bench.extendable
                    and [k for k, _, _ in diff] == [bench.budget_field] else "")
            raise InputDataError(
                f"`{run.config_path}` must hold this command's configuration to continue or "
                f"skip it; differs in {describe_diff(diff)}: choose another --out or "
                f"--tag{hint}"
            )
        if run.finished:
            run.read_result()
            skipped.append(_skipped(spec))
        else:
            unfinished.append(spec.run_dir)
            todo.append(spec)
    if unfinished and not resume and not any(s.extend for s in specs):
        raise InputDataError(
            f"`--out` holds {len(unfinished)} unfinished run(s) of this command (e.g. "
            f"{unfinished[0]}); pass --resume to continue them or choose another --out"
        )
    for spec in todo:
        RunDir(spec.run_dir).check_writable()
    return todo, skipped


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
    except PDTSError as exc:  # a user-facing problem (disk, lock, damaged file): one line
        return {"run_dir": spec.run_dir, "status": "failed", "error": str(exc),
                "user_error": True}
    except Exception:  # one failing run must not take the grid down; its error is reported
        return {"run_dir": spec.run_dir, "status": "failed", "error": traceback.format_exc(),
                "user_error": False}


_PR_SET_PDEATHSIG = 1
_progress_queue = None  # set in each worker process by `_init_worker`


def die_with_parent(parent_pid: int, poll_s: float = 1.0) -> None:
    """End this process as soon as `parent_pid` is gone, so a killed grid leaves no orphans.

    On Linux the kernel sends SIGKILL at the parent's death (prctl PR_SET_PDEATHSIG); a thread
    that watches the parent pid covers other systems.
    """
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:  # it died before the line above took effect
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(poll_s)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="pdts-parent-watch", daemon=True).start()


def _init_worker(queue, parent_pid: int) -> None:
    global _progress_queue
    _progress_queue = queue
    die_with_parent(parent_pid)


def _worker(spec: RunSpec, resume: bool) -> dict[str, Any]:
    last = [0.0]

    def progress(done: int, total: int) -> None:
        now = time.monotonic()
        if now - last[0] > 0.5 or done == total:  # throttle: queue traffic is not free
            last[0] = now
            _progress_queue.put((spec.run_dir, int(done), int(total)))

    return _guarded(spec, resume, progress)


def _summary(future, spec: RunSpec) -> dict[str, Any]:
    try:
        return future.result()
    except Exception as exc:  # a worker died (killed, out of memory): the pool takes all down
        return {"run_dir": spec.run_dir, "status": "failed", "user_error": False,
                "error": f"worker process lost ({type(exc).__name__}: {exc}); --resume "
                         "continues the run from its last checkpoint"}


class LocalBackend:
    """Worker processes on this machine (default: one per core), spawned, not forked.

    Workers die with this process (see `die_with_parent`); progress comes back on a plain
    multiprocessing queue handed over at spawn time, so there is no manager process to orphan.
    """

    def __init__(self, workers: int | None = None) -> None:
        if workers is not None:
            check_positive_int(workers, "workers")
        self.workers = workers or os.cpu_count() or 1

    def run(self, specs, resume, on_progress):
        ctx = mp.get_context("spawn")
        queue = ctx.Queue()

        def drain() -> None:
            while True:
                try:
                    on_progress(*queue.get_nowait())
                except Empty:
                    return

        summaries = []
        with ProcessPoolExecutor(max(1, min(self.workers, len(specs))), mp_context=ctx,
                                 initializer=_init_worker, initargs=(queue, os.getpid())) as pool:
            futures = {pool.submit(_worker, s, resume): s for s in specs}
            pending = set(futures)
            while pending:
                drain()
                done = {f for f in pending if f.done()}
                for f in done:
                    summaries.append(_summary(f, futures[f]))
                    pending.discard(f)
                if pending:
                    time.sleep(0.2)
        drain()
        queue.close()
        order = {s.run_dir: i for i, s in enumerate(specs)}
        return sorted(summaries, key=lambda r: order[r["run_dir"]])


class RayBackend:
    """Runs each spec as a Ray task (`pip install "pdts[ray]"`); progress is per finished run.

    Connects to `address` (e.g. "auto" inside a cluster) or starts a local Ray instance. A task
    whose worker dies is retried `max_retries` times; a retry continues from the run's last
    checkpoint. A run that still fails is reported as failed and `--resume` continues it.
    """

    def __init__(self, address: str | None = None, num_cpus_per_run: float = 1.0,
                 max_retries: int = 3) -> None:
        try:
            import ray
        except ImportError as exc:
            raise MissingDependencyError('RayBackend needs ray: pip install "pdts[ray]"') from exc
        self.ray, self.address, self.num_cpus = ray, address, num_cpus_per_run
        self.max_retries = max_retries

    def run(self, specs, resume, on_progress):
        ray = self.ray
        if not ray.is_initialized():
            ray.init(address=self.address, include_dashboard=False, log_to_driver=False)
        remote = ray.remote(num_cpus=self.num_cpus, max_retries=self.max_retries)(_guarded)
        refs = {remote.remote(s, resume, None): s for s in specs}
        summaries = []
        for ref in as_completed_refs(ray, list(refs)):
            spec = refs[ref]
            try:
                summary = ray.get(ref)
            except Exception as exc:  # the worker itself died; the run's files are intact
                first = (str(exc).strip().splitlines() or [""])[0]
                summary = {"run_dir": spec.run_dir, "status": "failed", "user_error": False,
                           "error": f"Ray task failed ({type(exc).__name__}: {first}); "
                                    "--resume continues it from its last checkpoint"}
            on_progress(spec.run_dir, 1, 1)
            summaries.append(summary)
        order = {s.run_dir: i for i, s in enumerate(specs)}
        return sorted(summaries, key=lambda r: order[r["run_dir"]])


def as_completed_refs(ray, refs):
    while refs:
        ready, refs = ray.wait(refs, num_returns=1)
        yield from ready


_RUNS_FORMAT = "{desc} {percentage:3.0f}%|{bar}| [{elapsed}<{remaining}]"


def run_grid(specs: list[RunSpec], backend: Backend | None = None, *, resume: bool = False,
             show_progress: bool = True) -> list[dict[str, Any]]:
    """Run `specs` on `backend` with a progress bar; finished runs are skipped.

    Every spec is validated first (`plan`), so a bad one fails before anything is written.
    """
    backend = backend or LocalBackend()
    todo, skipped = plan(specs, resume)
    state: dict[str, tuple[int, int]] = {}
    bar = None
    if show_progress and todo:
        from tqdm.auto import tqdm

        if len(todo) == 1:  # one run: its own iterations, in whole numbers
            bar = tqdm(desc=Path(todo[0].run_dir).parent.name or "run", unit="it",
                       smoothing=0.05)
        else:
            bar = tqdm(total=len(todo), desc=f"0/{len(todo)} runs finished", unit="run",
                       smoothing=0.05, bar_format=_RUNS_FORMAT)

    def on_progress(run_dir: str, done: int, total: int) -> None:
        state[run_dir] = (done, total)
        if bar is None:
            return
        if len(todo) == 1:
            bar.total, bar.n = total, done
        else:
            finished = sum(1 for d, t in state.values() if d >= t)
            # fractional progress moves the bar; the text shows only whole runs
            bar.n = finished + sum(d / t for d, t in state.values() if d < t and t)
            bar.set_description_str(f"{finished}/{len(todo)} runs finished", refresh=False)
        bar.refresh()

    summaries = backend.run(todo, resume, on_progress) if todo else []
    if bar is not None:
        bar.close()
    order = {s.run_dir: i for i, s in enumerate(specs)}
    return sorted(summaries + skipped, key=lambda r: order[r["run_dir"]])


__all__ = ["Backend", "LocalBackend", "RayBackend", "RunSpec", "SerialBackend", "build_grid",
           "die_with_parent", "execute", "plan", "resolve_spec", "run_grid", "run_label"]
