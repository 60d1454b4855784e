"""The run store: one directory per (benchmark, method, seed) run, written so nothing is lost.

Layout of a run directory::

    config.json        the fully resolved configuration (written once, before the first step)
    metrics.jsonl      one JSON record per logging/evaluation event, append-only
    checkpoint.pt      everything needed to continue (torch.save), replaced atomically
    result.json        final results; its presence marks the run as finished

Every file is written to a temporary sibling and moved into place with `os.replace`, so a crash
leaves either the old or the new version, never half a file. On resume, metric records newer than
the checkpoint are dropped, so a resumed run's stream equals an uninterrupted one.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import torch

from pdts.errors import InputDataError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# mkstemp creates files readable by the owner only; run files are meant to be shared
FILE_MODE = 0o666 & ~_umask()


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode())


class RunDir:
    """Reads and writes one run's files. `RunDir(path).finished` tells whether to skip it."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)

    config_path = property(lambda self: self.path / "config.json")
    metrics_path = property(lambda self: self.path / "metrics.jsonl")
    checkpoint_path = property(lambda self: self.path / "checkpoint.pt")
    result_path = property(lambda self: self.path / "result.json")

    @property
    def finished(self) -> bool:
        return self.result_path.exists()

    @property
    def started(self) -> bool:
        return self.config_path.exists()

    def start(self, config: dict[str, Any], *, resume: bool) -> dict[str, Any] | None:
        """Prepare the directory; returns the checkpoint to resume from, if any.

        Raises:
            InputDataError: if the directory holds a run and `resume` is False, or holds a run
                with a different configuration.
        """
        if self.started:
            if not resume:
                raise InputDataError(
                    f"`run_dir` {self.path} already holds a run; pass resume=True (--resume) to "
                    "continue it or choose another directory"
                )
            saved = json.loads(self.config_path.read_text())
            if saved != json.loads(json.dumps(config)):
                diff = sorted(k for k in set(saved) | set(config) if saved.get(k) != config.get(k))
                raise InputDataError(
                    f"`config` must match the run being resumed in {self.path}; differs in {diff}"
                )
        else:
            atomic_write_json(self.config_path, config)
        checkpoint = self.load_checkpoint() if resume else None
        self._truncate_metrics(checkpoint["iteration"] if checkpoint else 0)
        return checkpoint

    def _truncate_metrics(self, iteration: int) -> None:
        if not self.metrics_path.exists():
            return
        kept = []
        for line in self.metrics_path.read_text().splitlines():
            try:
                record = json.loads(line)
            except json.JSONDecodeError:  # a line cut short by a crash
                continue
            if record.get("iteration", 0) <= iteration:
                kept.append(line)
        atomic_write_bytes(self.metrics_path, "".join(line + "\n" for line in kept).encode())

    def log(self, record: dict[str, Any]) -> None:
        """Append one metrics record (flushed at once; a torn last line is dropped on resume)."""
        with open(self.metrics_path, "a") as handle:
            handle.write(json.dumps(record, sort_keys=True) + "\n")
            handle.flush()

    def save_checkpoint(self, state: dict[str, Any]) -> None:
        buffer = io.BytesIO()
        torch.save(state, buffer)
        atomic_write_bytes(self.checkpoint_path, buffer.getvalue())

    def load_checkpoint(self) -> dict[str, Any] | None:
        if not self.checkpoint_path.exists():
            return None
        return torch.load(self.checkpoint_path, weights_only=False)

    def finish(self, result: dict[str, Any]) -> None:
        atomic_write_json(self.result_path, result)

    def read_config(self) -> dict[str, Any]:
        return json.loads(self.config_path.read_text())

    def read_result(self) -> dict[str, Any]:
        return json.loads(self.result_path.read_text())

    def read_metrics(self) -> list[dict[str, Any]]:
        if not self.metrics_path.exists():
            return []
        records = []
        for line in self.metrics_path.read_text().splitlines():
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                continue
        return records
