"""A read-only or full output disk: one line naming the path and the OS's reason, exit 2."""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest
from faultkit import SMALL, cli


def _mountable(target) -> bool:
    probe = subprocess.run(["unshare", "-m", "sh", "-c", f"mount -t tmpfs -o ro probe {target}"],
                           capture_output=True, check=False)
    return probe.returncode == 0


def _run_on(target, disk: str, *args: str) -> subprocess.CompletedProcess:
    """Run the CLI with `target` read-only or full, for this one process only."""
    if os.geteuid() != 0:  # permissions bind us: a read-only folder is enough
        if disk == "full":
            pytest.skip("filling a disk needs root (a private tmpfs mount)")
        target.chmod(0o555)
        return subprocess.run(cli(*args), capture_output=True, text=True, check=False)
    # root ignores permissions: mount a private tmpfs that only the child process sees
    if not shutil.which("unshare") or not _mountable(target):
        pytest.skip("needs `unshare -m` and mount rights to fake a read-only or full disk")
    setup = (f"mount -t tmpfs -o ro pdts-test {target}" if disk == "readonly" else
             f"mount -t tmpfs -o size=64k pdts-test {target} && "
             f"(head -c 1048576 /dev/zero > {target}/filler 2>/dev/null; true)")
    return subprocess.run(["unshare", "-m", "sh", "-c", f'{setup} && exec "$@"', "sh",
                           *cli(*args)], capture_output=True, text=True, check=False)


@pytest.mark.parametrize("disk, command", [("readonly", "run"), ("readonly", "grid"),
                                           ("full", "run")])
def test_unwritable_output_is_one_line(tmp_path, disk, command):
    target = tmp_path / "out"
    target.mkdir()
    pick = ["--method", "erm"] if command == "run" else ["--methods", "erm", "--seeds", "0", "1"]
    proc = _run_on(target, disk, command, "sinusoid", *pick, "--out", str(target), "--quiet",
                   *SMALL)
    reasons = {"readonly": ("Read-only file system", "Permission denied"),
               "full": ("No space left on device",)}[disk]
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("pdts: error: cannot ") and proc.stderr.count("\n") == 1, \
        proc.stderr
    assert str(target) in proc.stderr and any(r in proc.stderr for r in reasons), proc.stderr
