"""`die_with_parent`: a worker ends when its parent is killed, by the kernel or by the watcher."""

from __future__ import annotations

import subprocess
import sys

import pytest
from faultkit import kill9, still_alive

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="needs Linux /proc")

# the parent starts a child that calls die_with_parent, prints the child's pid, then waits
PARENT = """
import subprocess, sys, time
child = subprocess.Popen([sys.executable, "-c", sys.argv[1]], stdout=subprocess.PIPE, text=True)
assert child.stdout.readline().strip() == "ready"
print(child.pid, flush=True)
time.sleep(120)
"""
CHILD = """
import os, sys, time
from pdts.grid import die_with_parent
platform = sys.platform
if {watch_only}:
    sys.platform = "other"  # no prctl: only the parent-watch thread can end us
die_with_parent(os.getppid(), poll_s=0.05)
sys.platform = platform
print("ready", flush=True)
time.sleep(120)
"""


@pytest.mark.parametrize("watch_only", [False, True], ids=["pdeathsig", "watch-thread"])
def test_child_dies_with_its_killed_parent(watch_only):
    parent = subprocess.Popen([sys.executable, "-c", PARENT,
                               CHILD.format(watch_only=watch_only)],
                              stdout=subprocess.PIPE, text=True)
    child = int(parent.stdout.readline())
    assert still_alive({child}, timeout=0) == {child}  # it runs while the parent lives
    kill9(parent)
    assert not still_alive({child}, timeout=20)
