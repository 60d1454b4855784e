"""`kill -9` at random points, then `--resume`: the run folders equal an uninterrupted run's.

Covers a single `pdts run` (killed before the first evaluation, before the first checkpoint and
at a random later point) and a `pdts grid` parent, whose workers must die with it.
"""

from __future__ import annotations

import sys

import pytest
from faultkit import (
    RECORDS, RNG, SEED, SMALL, assert_same_run, descendants, kill9, records, run_cli, start_cli,
    still_alive, wait_until,
)

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(sys.platform != "linux", reason="needs Linux /proc")]


# 0: as soon as config.json exists; 1: after the iteration-0 evaluation, before any checkpoint
@pytest.mark.parametrize("point", [0, 1, "random"])
def test_killed_run_resumes_to_identical_files(tmp_path, reference, point):
    after = RNG.randrange(2, RECORDS - 4) if point == "random" else point
    args = ["run", "sinusoid", "--method", "erm", "--seed", "0", "--out", str(tmp_path),
            "--quiet", *SMALL]
    run_dir = tmp_path / "erm" / "seed0"
    proc = start_cli(*args)
    wait_until(lambda: (run_dir / "config.json").exists() and records(run_dir) >= after, proc,
               f"{after} metric records")
    kill9(proc)
    assert not (run_dir / "result.json").exists()
    if point in (0, 1):  # the kill must land where the resume has no checkpoint to start from
        assert not (run_dir / "checkpoint.pt").exists()

    if point == 1:  # without --resume: refused, pointing at --resume
        again = run_cli(*args)
        assert again.returncode == 2 and "pass --resume" in again.stderr
        assert again.stderr.count("\n") == 1 and "Traceback" not in again.stderr

    resumed = run_cli(*args, "--resume")
    assert resumed.returncode == 0, f"{resumed.stderr} [PDTS_FAULT_SEED={SEED}]"
    assert_same_run(run_dir, reference / "erm" / "seed0")


def test_killed_grid_leaves_no_process_and_resumes_to_identical_files(tmp_path, reference):
    after = RNG.randrange(1, RECORDS - 4)
    args = ["grid", "sinusoid", "--methods", "erm", "--seeds", "0", "1", "--workers", "2",
            "--out", str(tmp_path), "--quiet", *SMALL]
    runs = [tmp_path / "erm" / f"seed{s}" for s in (0, 1)]
    proc = start_cli(*args)
    wait_until(lambda: max(records(r) for r in runs) >= after, proc, f"{after} metric records")
    below = descendants(proc.pid)
    kill9(proc)
    assert len(below) >= 2, "the workers were not found"  # else the check below means nothing
    assert not still_alive(below), "processes outlived the killed grid"
    assert not any((r / "result.json").exists() for r in runs)

    resumed = run_cli(*args, "--resume")  # at once: no second writer is left to fight
    assert resumed.returncode == 0, f"{resumed.stderr} [PDTS_FAULT_SEED={SEED}]"
    for run in runs:
        assert_same_run(run, reference / "erm" / run.name)
