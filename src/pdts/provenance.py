"""Where a result came from: the pdts version and commit, and the versions of the libraries
whose numerics it depends on.

A run folder's `result.json` records this, so a figure can be traced to the code that made
it (numbers move across library versions, and across commits when a default changes).
"""

from __future__ import annotations

import platform
import subprocess
import sys
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any

LIBRARIES = ("numpy", "scipy", "torch", "gymnasium", "stable-baselines3", "mujoco")


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _git(*args: str) -> str | None:
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), *args], capture_output=True, text=True,
                             timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return None  # not a git checkout (an installed wheel), or no git
    return out.stdout.strip()


@lru_cache(maxsize=1)
def provenance() -> dict[str, Any]:
    """`{"pdts", "commit", "dirty", "python", "platform", "libraries"}`; `commit` and `dirty`
    are None unless the package is part of a git checkout; `dirty` says whether tracked files
    under the package differed from that commit. Computed once per process."""
    from pdts import __version__

    # the package must be tracked by the checkout git finds: an installed copy inside some other
    # repository (a virtualenv in a user's project) would otherwise report that project's commit
    tracked = _git("ls-files", "--error-unmatch", Path(__file__).name) is not None
    commit = _git("rev-parse", "HEAD") if tracked else None
    dirty = None
    if commit is not None:
        status = _git("status", "--porcelain", "--untracked-files=no", "--", ".")
        dirty = None if status is None else bool(status)
    return {
        "pdts": __version__, "commit": commit, "dirty": dirty,
        "python": sys.version.split()[0], "platform": platform.platform(),
        "libraries": {name: v for name in LIBRARIES if (v := _version(name)) is not None},
    }
