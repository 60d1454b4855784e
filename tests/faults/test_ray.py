"""`RayBackend` on a local Ray instance: the local backend's results, and a killed worker.

A worker killed mid-run fails that run only; `--resume` (or Ray's own retry) continues it from
its checkpoint to the files an uninterrupted run writes.
"""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest
from faultkit import OVERRIDES, RECORDS, RNG, SEED, assert_same_run, records

from pdts.grid import RayBackend, build_grid, run_grid

ray = pytest.importorskip("ray")
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def _grid(out, seeds=(0, 1)):
    return build_grid("sinusoid", ["erm"], list(seeds), out, overrides=OVERRIDES)


def _kill_writer_of(run_dir, after: int, killed: list) -> threading.Thread:
    """SIGKILL whichever process holds `run_dir`'s lock once it has logged `after` records."""
    def kill() -> None:
        deadline = time.monotonic() + 240
        while records(run_dir) < after and time.monotonic() < deadline:
            time.sleep(0.003)
        pid = int((run_dir / ".lock").read_text().split()[0])  # "pid machine"
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    thread = threading.Thread(target=kill, daemon=True)
    thread.start()
    return thread


def test_killed_ray_worker_fails_one_run_and_resume_completes_it(tmp_path, local_ray, reference):
    specs = _grid(tmp_path)
    victim = tmp_path / "erm" / "seed0"
    killed: list[int] = []
    thread = _kill_writer_of(victim, RNG.randrange(1, RECORDS - 4), killed)
    first = run_grid(specs, RayBackend(max_retries=0), show_progress=False)
    thread.join()
    assert killed and os.getpid() not in killed
    assert [s["status"] for s in first] == ["failed", "finished"], f"[PDTS_FAULT_SEED={SEED}]"
    assert "--resume continues it" in first[0]["error"]
    assert_same_run(tmp_path / "erm" / "seed1", reference / "erm" / "seed1")  # = local backend

    second = run_grid(specs, RayBackend(), resume=True, show_progress=False)
    assert [s["status"] for s in second] == ["finished", "skipped (finished)"]
    assert_same_run(victim, reference / "erm" / "seed0")


def test_ray_retry_of_a_killed_worker_continues_from_the_checkpoint(tmp_path, local_ray,
                                                                    reference):
    specs = _grid(tmp_path, seeds=(1,))
    killed: list[int] = []
    thread = _kill_writer_of(tmp_path / "erm" / "seed1", RNG.randrange(5, RECORDS - 4), killed)
    [summary] = run_grid(specs, RayBackend(max_retries=2), show_progress=False)
    thread.join()
    assert killed and summary["status"] == "finished", summary
    assert_same_run(tmp_path / "erm" / "seed1", reference / "erm" / "seed1")
