"""What the fault tests share: the CLI as a real process, `kill -9`, and run-folder comparison."""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import time
from pathlib import Path

import pytest

# a sinusoid run of a few seconds: 19 metric records (7 evaluations, 12 train logs) and a
# checkpoint every 50 iterations, so kills land before, between and after checkpoints
SMALL = ["--set", "iterations=300", "eval_every=50", "log_every=25", "test_tasks=50",
         "validation_tasks=50", "eval_points=50"]
RECORDS = 19
OVERRIDES = {item.split("=")[0]: int(item.split("=")[1]) for item in SMALL[1:]}

# kill points are drawn at random; PDTS_FAULT_SEED=<n> replays a failing draw
SEED = int(os.environ.get("PDTS_FAULT_SEED", random.SystemRandom().randrange(10**6)))
RNG = random.Random(SEED)


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "pdts", *args]


def run_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(cli(*args), capture_output=True, text=True, timeout=timeout,
                          check=False)


def start_cli(*args: str) -> subprocess.Popen:
    return subprocess.Popen(cli(*args), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)


def records(run_dir: Path) -> int:
    try:
        return (run_dir / "metrics.jsonl").read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def wait_until(condition, proc: subprocess.Popen, what: str, timeout: float = 180) -> None:
    """Poll `condition` (every few ms, so the kill lands close to the point drawn)."""
    deadline = time.monotonic() + timeout
    while not condition():
        if proc.poll() is not None:
            pytest.fail(f"the process ended (rc {proc.returncode}) before {what} "
                        f"[PDTS_FAULT_SEED={SEED}]: {proc.stderr.read()[-2000:]}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.003)


def kill9(proc: subprocess.Popen) -> None:
    proc.kill()  # SIGKILL: no handler, no cleanup, like the OOM killer or a lost node
    proc.wait()
    assert proc.returncode == -9


def _stat(pid: int) -> tuple[int, str] | None:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    fields = text[text.rindex(")") + 2:].split()  # the command name may hold spaces
    return int(fields[1]), fields[0]  # (ppid, state)


def descendants(pid: int) -> set[int]:
    """Every live process below `pid` (Linux /proc)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (stat := _stat(int(entry.name))) is not None:
            children.setdefault(stat[0], []).append(int(entry.name))
    found, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            if child not in found:
                found.add(child)
                todo.append(child)
    return found


def still_alive(pids: set[int], timeout: float = 20) -> set[int]:
    """The `pids` that are still running (not gone, not zombies) after up to `timeout` s."""
    deadline = time.monotonic() + timeout
    while True:
        alive = {p for p in pids if (stat := _stat(p)) is not None and stat[1] not in "ZX"}
        if not alive or time.monotonic() > deadline:
            return alive
        time.sleep(0.05)


# wall-clock times, and the count of interruptions survived: all that may tell the runs apart
PROCESS_FIELDS = ("timing", "resumes")


def without_timing(result: dict) -> dict:
    return {k: v for k, v in result.items() if k not in PROCESS_FIELDS}


def assert_same_run(resumed: Path, reference: Path) -> None:
    """Same files byte for byte, except result.json's `PROCESS_FIELDS`."""
    for name in ("config.json", "metrics.jsonl"):
        assert (resumed / name).read_bytes() == (reference / name).read_bytes(), \
            f"{resumed / name} differs from the uninterrupted run [PDTS_FAULT_SEED={SEED}]"
    got = json.loads((resumed / "result.json").read_text())
    want = json.loads((reference / "result.json").read_text())
    assert without_timing(got) == without_timing(want), f"[PDTS_FAULT_SEED={SEED}]"
    assert sorted(p.name for p in resumed.iterdir()) == sorted(p.name for p in reference.iterdir())
