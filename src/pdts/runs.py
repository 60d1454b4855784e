"""The run store: one directory per (benchmark, method, seed) run, written so nothing is lost.

Layout of a run directory::

    config.json        the fully resolved configuration (written once, before the first step)
    metrics.jsonl      one JSON record per logging/evaluation event, append-only
    checkpoint.pt      everything needed to continue (torch.save), replaced atomically
    result.json        final results; its presence marks the run as finished
    .lock              holds the pid and machine of the one process allowed to write here

Every file is written to a temporary sibling and moved into place with `os.replace`, so a crash
leaves either the old or the new version, never half a file. A run folder has one writer at a
time, enforced by an OS lock (`flock`) that dies with its holder, so `kill -9` never leaves a
stale lock. Each checkpoint records the hash of its configuration and the length of
`metrics.jsonl` when it was taken; resuming cuts the metrics back to that length (or to nothing
when there is no checkpoint), so a resumed run's files equal an uninterrupted run's.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import pickle
import socket
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import torch

from pdts.errors import InputDataError, PDTSError

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no OS lock, one writer is the user's job
    fcntl = None  # type: ignore[assignment]

LOCK_NAME = ".lock"
CHECKPOINT_FORMAT = "pdts-checkpoint-v1"
_RUN_FILES = ("config.json", "metrics.jsonl", "checkpoint.pt", "result.json")


class RunStoreError(PDTSError):
    """The file system refused an operation on a run folder (read-only, full, no permission)."""


class RunLockedError(RunStoreError):
    """Another live process is writing to this run folder."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# mkstemp creates files readable by the owner only; run files are meant to be shared
FILE_MODE = 0o666 & ~_umask()


@contextlib.contextmanager
def _os_errors(path: Path, action: str) -> Iterator[None]:
    """Turn an OSError into one line naming the path and the OS's reason."""
    try:
        yield
    except RunStoreError:
        raise
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise RunStoreError(f"cannot {action} `{exc.filename or path}`: {reason}") from exc


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path = Path(path)
    with _os_errors(path, "write"):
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


def config_hash(config: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON of `config` (what a checkpoint is tied to)."""
    canonical = json.dumps(config, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


class _Unset:
    def __repr__(self) -> str:
        return "not set"


UNSET = _Unset()  # the side of a config diff where a key is missing


class _Defaulted:
    """A stored value that the stored file lacks: the setting was added later, and `upgrade`
    read it as its default."""

    def __init__(self, value: Any) -> None:
        self.value = value

    def __repr__(self) -> str:
        return f"not set, so its default {self.value!r}"


def _has_key(config: Any, dotted: str) -> bool:
    for part in dotted.split("."):
        if not isinstance(config, dict) or part not in config:
            return False
        config = config[part]
    return True


def config_diff(old: Any, new: Any, prefix: str = "") -> list[tuple[str, Any, Any]]:
    """(dotted key, old value, new value) for every leaf where two configs differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for key in sorted(set(old) | set(new), key=str):
            name = f"{prefix}.{key}" if prefix else str(key)
            if key not in old or key not in new:
                out.append((name, old.get(key, UNSET), new.get(key, UNSET)))
            else:
                out.extend(config_diff(old[key], new[key], name))
        return out
    return [] if old == new else [(prefix or "<config>", old, new)]


def budget_change(stored: dict[str, Any], config: dict[str, Any], budget_key: str,
                  may_differ: tuple[str, ...] = ()) -> tuple[list[tuple[str, Any, Any]], bool]:
    """What lengthening the run stored as `stored` into `config` would change besides its
    budget: the `config_diff` entries other than `budget_key` and the dotted keys
    `may_differ`, and whether the budget (a top-level integer) grows. An extension needs no
    such entries and a growing budget; the store (`RunDir.extend`) and the benchmarks
    (`Benchmark.extension_problems`) both ask this, and word their own refusals."""
    others = [d for d in config_diff(stored, config)
              if d[0] != budget_key and d[0] not in may_differ]
    old, new = stored.get(budget_key), config.get(budget_key)
    grows = all(isinstance(v, int) and not isinstance(v, bool) for v in (old, new)) and new > old
    return others, grows


def describe_diff(diff: list[tuple[str, Any, Any]], limit: int = 5) -> str:
    """`a.b (stored 1, given 2), ...` for an error message."""
    parts = [f"{key} (stored {old!r}, given {new!r})" for key, old, new in diff[:limit]]
    more = f" and {len(diff) - limit} more" if len(diff) > limit else ""
    return ", ".join(parts) + more


def read_json(path: Path) -> Any:
    """Parse a run file, naming it when it is missing or damaged."""
    with _os_errors(path, "read"):
        text = Path(path).read_text()
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputDataError(
            f"`{path}` must be valid JSON; it is damaged ({exc.msg} at line {exc.lineno}, "
            f"column {exc.colno}): restore it, or delete the run folder and run it again"
        ) from exc


def _lock_owner(text: str) -> tuple[int, str | None] | None:
    """(pid, machine) from a lock file's text, `"pid machine"` (or `"pid"`, as written before
    machines were recorded); None if it holds no pid."""
    fields = text.split()
    try:
        return int(fields[0]), (fields[1] if len(fields) > 1 else None)
    except (ValueError, IndexError):
        return None


class RunDir:
    """Reads and writes one run's files. `RunDir(path).finished` tells whether to skip it.

    A writer holds the folder's lock from `start` until `finish` or `close`; `with RunDir(p) as
    run:` closes it on the way out. Readers (`read_*`, `finished`) take no lock.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._lock_fd: int | None = None
        self._config_hash: str | None = None

    config_path = property(lambda self: self.path / "config.json")
    metrics_path = property(lambda self: self.path / "metrics.jsonl")
    checkpoint_path = property(lambda self: self.path / "checkpoint.pt")
    result_path = property(lambda self: self.path / "result.json")
    lock_path = property(lambda self: self.path / LOCK_NAME)

    @property
    def finished(self) -> bool:
        return self.result_path.exists()

    @property
    def started(self) -> bool:
        return self.config_path.exists()

    def writer_pid(self) -> int | None:
        """The pid of the live process that holds this folder's lock (writing it now), or None.

        Read from the kernel's table of `flock` locks (`/proc/locks`), never by taking the lock,
        so that a probe cannot make a writer starting that instant fail; it sees writers on
        this machine only (`lock_owner` names the machine of the last writer). Where there is
        no such table, the pid in the lock file is reported
        if that process is alive (it may be another process that reused a dead writer's pid).
        """
        try:
            stat = self.lock_path.stat()
        except OSError:
            return None
        try:
            table = Path("/proc/locks").read_text()
        except OSError:
            return self._pid_in_lock_file()
        device = f"{os.major(stat.st_dev):02x}:{os.minor(stat.st_dev):02x}:{stat.st_ino}"
        for line in table.splitlines():
            fields = line.split()
            # "1: FLOCK  ADVISORY  WRITE 4242 00:2f:123 0 EOF"; "->" marks a waiter
            if len(fields) >= 6 and fields[1] == "FLOCK" and fields[5] == device:
                return int(fields[4])
        return None

    def _pid_in_lock_file(self) -> int | None:
        owner = self.lock_owner()
        if owner is None or owner[1] not in (None, socket.gethostname()):
            return None  # another machine's pid says nothing about this machine's processes
        try:
            os.kill(owner[0], 0)
        except OSError:
            return None
        return owner[0]

    def lock_owner(self) -> tuple[int, str | None] | None:
        """(pid, machine) of the last process that took this folder's lock, as its lock file
        says (the machine is None for lock files written before machines were recorded), or
        None without a readable lock file. The process may have ended since: `writer_pid` says
        whether it still holds the lock, for a writer on this machine."""
        try:
            return _lock_owner(self.lock_path.read_text())
        except OSError:
            return None

    # ---------------------------------------------------------------- the writer's lock
    def acquire(self) -> None:
        """Become this folder's only writer (creating it), or raise naming the current one.

        Raises:
            RunLockedError: another live process holds the lock.
            RunStoreError: the folder or its lock file cannot be created.
        """
        if self._lock_fd is not None:
            return
        with _os_errors(self.path, "create the run folder"):
            self.path.mkdir(parents=True, exist_ok=True)
        with _os_errors(self.lock_path, "open the lock file"):
            fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, FILE_MODE)
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                owner = _lock_owner(os.read(fd, 256).decode(errors="replace"))
                os.close(fd)
                holder = "unknown" if owner is None else str(owner[0]) + (
                    f" on {owner[1]}" if owner[1] else "")
                raise RunLockedError(
                    f"run folder `{self.path}` is being written by another writer (pid "
                    f"{holder}); wait for it to end or stop it, then --resume"
                ) from None
        with _os_errors(self.lock_path, "write"):
            os.ftruncate(fd, 0)
            # the machine too: on a shared file system `pdts status` elsewhere can then say
            # whose run it is, though not whether that process is still alive
            os.write(fd, f"{os.getpid()} {socket.gethostname()}\n".encode())
        self._lock_fd = fd

    def check_writable(self) -> None:
        """Raise now what `start` would raise about the lock or the disk, holding nothing."""
        if self._lock_fd is None:
            self.acquire()
            self.close()

    def close(self) -> None:
        """Give up the lock (the files stay as they are)."""
        fd, self._lock_fd = self._lock_fd, None
        if fd is not None:
            os.close(fd)  # closing the only descriptor releases the flock

    def __enter__(self) -> RunDir:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # interpreter shutdown may have torn `os` down
            self.close()

    # ---------------------------------------------------------------- writing
    def start(self, config: dict[str, Any], *, resume: bool,
              upgrade: Callable[[Any], Any] | None = None) -> dict[str, Any] | None:
        """Lock and prepare the directory; returns the checkpoint to resume from, if any.

        `upgrade` maps the stored config to what it means today (settings added since, at
        their defaults: `pdts.experiments.config.Section.upgrade`) before it is compared with
        `config`; the run keeps its stored config.json and the checkpoints' tie to it.

        Raises:
            InputDataError: if the directory holds a run and `resume` is False, holds a run with
                a different configuration, or its checkpoint belongs to another configuration.
            RunLockedError: if another process is writing to the directory.
        """
        config = json.loads(json.dumps(config))  # compare and hash what is stored
        self.acquire()
        try:
            return self._start(config, resume, upgrade)
        except BaseException:
            self.close()
            raise

    def _start(self, config: dict[str, Any], resume: bool,
               upgrade: Callable[[Any], Any] | None) -> dict[str, Any] | None:
        self._remove_temp_files()
        digest = config_hash(config)
        leftovers = [n for n in _RUN_FILES if (self.path / n).exists()]
        if leftovers and not resume:
            what = "a run" if self.started else f"files of a run ({', '.join(leftovers)})"
            raise InputDataError(
                f"`run_dir` {self.path} already holds {what}; pass resume=True (--resume) to "
                "continue it or choose another directory"
            )
        if self.started:
            stored = self.read_config()
            diff = config_diff(upgrade(stored) if upgrade else stored, config)
            diff = [(key, old if old is UNSET or _has_key(stored, key) else _Defaulted(old), new)
                    for key, old, new in diff]
            if diff:
                raise InputDataError(
                    f"`config` must match the run being resumed in {self.path}; differs in "
                    f"{describe_diff(diff)}"
                )
            digest = config_hash(stored)  # what its checkpoints were, and will be, tied to
        self._config_hash = digest
        checkpoint = self._resume_point(digest) if resume else None
        if checkpoint is None:
            for path in (self.metrics_path, self.checkpoint_path, self.result_path):
                with _os_errors(path, "remove"):
                    path.unlink(missing_ok=True)
        if not self.started:
            atomic_write_json(self.config_path, config)
        return checkpoint

    def extend(self, config: dict[str, Any], *, budget_key: str, may_differ: tuple[str, ...] = (),
               upgrade: Callable[[Any], Any] | None = None) -> int | None:
        """Lengthen the stored run's budget to `config`'s, so that a resume continues it.

        The stored config (after `upgrade`) may differ from `config` only in `budget_key`, a
        top-level integer that must grow, and in the dotted keys `may_differ`; whether the
        longer budget changes anything the run resolved from it is the benchmark's question
        (`Benchmark.extension_problems`), not this store's. The run keeps its metrics; its last checkpoint (which must exist: a
        finished run keeps the one taken at its last evaluation) is re-tied to `config` with
        `{"from", "to"}` appended to its runner state's `extensions`; a finished run's result
        moves to `result.<old budget>.json`; `config.json` is replaced last. Each step is
        atomic and the sequence can be retried after a crash at any point. Holds the lock
        until `close`, like `start`. Returns the old budget, or None when the stored run
        already has `config`'s (nothing to do).

        Raises:
            InputDataError: no run is stored, the configs differ elsewhere, the budget does not
                grow, or there is no checkpoint to continue from.
            RunLockedError: another process is writing to the directory.
        """
        config = json.loads(json.dumps(config))
        if not self.started:
            raise InputDataError(f"`run_dir` {self.path} must hold a run to extend; it holds none")
        self.acquire()
        stored = self.read_config()
        current = upgrade(stored) if upgrade else stored  # `stored` itself keys the checkpoint
        if not config_diff(current, config):
            return None
        others, grows = budget_change(current, config, budget_key, may_differ)
        if others:
            allowed = ", ".join(f"`{k}`" for k in (budget_key, *may_differ))
            raise InputDataError(
                f"`config` may differ from the run being extended in {self.path} only in "
                f"{allowed}; it also differs in {describe_diff(others)}"
            )
        old, new = current.get(budget_key), config.get(budget_key)
        if not grows:
            raise InputDataError(
                f"`{budget_key}` must grow to extend the run in {self.path}; got {old!r} -> "
                f"{new!r}"
            )
        checkpoint = self._read_checkpoint()
        if checkpoint is None or checkpoint.get("format") != CHECKPOINT_FORMAT:
            raise InputDataError(
                f"`{self.path}` must hold a checkpoint to extend its run from; "
                + ("it has none" if checkpoint is None else "its checkpoint has no config hash "
                   "(an older pdts wrote it)")
                + ": delete the run folder to start it over with the new budget"
            )
        old_digest, new_digest = config_hash(stored), config_hash(config)
        if checkpoint["config_hash"] not in (old_digest, new_digest):  # new: a retried extend
            raise InputDataError(
                f"`{self.checkpoint_path}` must belong to the stored configuration to extend it; "
                f"it was saved under config hash {checkpoint['config_hash'][:12]}"
            )
        if checkpoint["config_hash"] == old_digest:
            state = checkpoint["state"]
            runner = state.setdefault("runner", {})
            runner["extensions"] = list(runner.get("extensions", [])) + [{"from": old, "to": new}]
            checkpoint["config_hash"] = new_digest
            buffer = io.BytesIO()
            torch.save(checkpoint, buffer)
            atomic_write_bytes(self.checkpoint_path, buffer.getvalue())
        if self.result_path.exists():
            with _os_errors(self.result_path, "rename"):
                os.replace(self.result_path, self.path / f"result.{old}.json")
        atomic_write_json(self.config_path, config)
        return old

    def _resume_point(self, digest: str) -> dict[str, Any] | None:
        stored = self._read_checkpoint()
        if stored is None:
            return None
        if stored.get("format") == CHECKPOINT_FORMAT:
            if stored["config_hash"] != digest:
                raise InputDataError(
                    f"`{self.checkpoint_path}` must belong to the configuration being resumed; "
                    f"it was saved under config hash {stored['config_hash'][:12]}, this run's is "
                    f"{digest[:12]}: restore the matching config.json (or, after an interrupted "
                    "--extend, run that command again), or delete the checkpoint to start over"
                )
            self._truncate_metrics_to(int(stored["metrics_bytes"]))
            return stored["state"]
        if not self.started:  # an older checkpoint without a hash: only config.json vouches
            raise InputDataError(
                f"`{self.checkpoint_path}` has no config hash (an older pdts wrote it) and "
                f"config.json is missing, so it cannot be tied to this configuration: restore "
                "config.json, or delete the checkpoint to start over"
            )
        self._truncate_metrics_by_iteration(int(stored.get("iteration", 0)))
        return stored

    def _remove_temp_files(self) -> None:
        # left by a kill -9 in the middle of an atomic write; we hold the lock, so none is live
        for name in _RUN_FILES:
            for tmp in self.path.glob(f".{name}.*.tmp"):
                with _os_errors(tmp, "remove"):
                    tmp.unlink(missing_ok=True)

    def _metrics_size(self) -> int:
        try:
            return self.metrics_path.stat().st_size
        except FileNotFoundError:
            return 0

    def _truncate_metrics_to(self, size: int) -> None:
        have = self._metrics_size()
        if have < size:
            raise InputDataError(
                f"`{self.metrics_path}` must hold at least the {size} bytes logged before "
                f"{self.checkpoint_path.name} was saved; got {have} (it was cut or replaced): "
                "delete the run folder and run it again"
            )
        if have > size:
            with _os_errors(self.metrics_path, "truncate"):
                os.truncate(self.metrics_path, size)

    def _truncate_metrics_by_iteration(self, iteration: int) -> None:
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
        """Append one metrics record (flushed at once; records after the checkpoint are dropped
        on resume)."""
        with _os_errors(self.metrics_path, "append to"):
            with open(self.metrics_path, "a") as handle:
                handle.write(json.dumps(record, sort_keys=True) + "\n")
                handle.flush()

    def save_checkpoint(self, state: dict[str, Any]) -> None:
        if self._config_hash is None:
            self._config_hash = config_hash(self.read_config())
        stored = {"format": CHECKPOINT_FORMAT, "config_hash": self._config_hash,
                  "metrics_bytes": self._metrics_size(), "state": state}
        buffer = io.BytesIO()
        torch.save(stored, buffer)
        atomic_write_bytes(self.checkpoint_path, buffer.getvalue())

    def _read_checkpoint(self) -> dict[str, Any] | None:
        if not self.checkpoint_path.exists():
            return None
        try:
            with _os_errors(self.checkpoint_path, "read"):
                stored = torch.load(self.checkpoint_path, weights_only=False)
        except (RuntimeError, EOFError, pickle.UnpicklingError, ValueError) as exc:
            detail = (str(exc).strip().splitlines() or ["no detail"])[0].split(". ")[0]
            raise InputDataError(
                f"`{self.checkpoint_path}` must be a readable checkpoint; it is damaged "
                f"({type(exc).__name__}: {detail}): delete it to restart the run from the "
                "beginning"
            ) from exc
        if not isinstance(stored, dict):
            raise InputDataError(
                f"`{self.checkpoint_path}` must hold a checkpoint dict; got "
                f"{type(stored).__name__}"
            )
        return stored

    def load_checkpoint(self) -> dict[str, Any] | None:
        """The state passed to the last `save_checkpoint`, or None."""
        stored = self._read_checkpoint()
        if stored is not None and stored.get("format") == CHECKPOINT_FORMAT:
            return stored["state"]
        return stored

    def finish(self, result: dict[str, Any]) -> None:
        """Write the result (marking the run finished) and give up the lock."""
        atomic_write_json(self.result_path, result)
        self.close()

    # ---------------------------------------------------------------- reading
    def read_config(self) -> dict[str, Any]:
        return read_json(self.config_path)

    def read_result(self) -> dict[str, Any]:
        return read_json(self.result_path)

    def read_metrics(self) -> list[dict[str, Any]]:
        if not self.metrics_path.exists():
            return []
        records = []
        with _os_errors(self.metrics_path, "read"):
            lines = self.metrics_path.read_text().splitlines()
        for line in lines:
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                continue
        return records


def finished_runs(root: str | os.PathLike[str]) -> list[Path]:
    """Run directories below `root` that hold a result (sorted)."""
    return sorted(p.parent for p in Path(root).rglob("result.json"))


def unfinished_runs(root: str | os.PathLike[str]) -> list[Path]:
    """Run directories below `root` that were started but have no result yet (sorted)."""
    return sorted(p.parent for p in Path(root).rglob("config.json")
                  if not (p.parent / "result.json").exists())


def _read_files(run: Path, names: tuple[str, ...]) -> dict[str, bytes]:
    with _os_errors(run, "read"):
        return {name: (run / name).read_bytes() for name in names if (run / name).exists()}


# what a finished run's report needs; result.json last, so an export cut off midway leaves a run
# that reads as unfinished rather than one with a result and no metrics
_RESULT_FILES = ("config.json", "metrics.jsonl", "result.json")


def _result_files(*runs: Path) -> tuple[str, ...]:
    """`_RESULT_FILES` plus the results an extension kept (`result.<budget>.json`, in budget
    order) found in any of `runs`, result.json still last."""
    earlier: set[str] = set()
    for run in runs:
        earlier.update(p.name for p in run.glob("result.*.json")
                       if p.name.split(".")[1].isdigit())
    ordered = sorted(earlier, key=lambda n: int(n.split(".")[1]))
    return (*_RESULT_FILES[:-1], *ordered, _RESULT_FILES[-1])


@dataclass(frozen=True)
class Export:
    """What `export_runs` did: run folders (relative to the source) copied, already there with the
    same files, and left out because they have no result yet."""

    copied: list[Path]
    unchanged: list[Path]
    unfinished: list[Path]


def export_runs(src: str | os.PathLike[str], dest: str | os.PathLike[str], *,
                overwrite: bool = False) -> Export:
    """Copy the result files of every finished run below `src` to the same place below `dest`
    (`config.json`, `metrics.jsonl`, `result.json`, and the `result.<budget>.json` an extension
    kept).

    Checkpoints and locks stay behind: the copy is what `pdts report` and the analysis scripts
    read, small enough to commit or to ship off a machine that may be reclaimed, and a run store
    again (the source runs are skipped as finished). Files are written atomically. A run already
    in `dest` with other contents is refused unless `overwrite`, so an export never replaces a
    result without a word.
    """
    src, dest = Path(src), Path(dest)
    if not src.is_dir():
        raise InputDataError(f"`src` must be an existing directory of runs; got {src}")
    if dest.resolve() == src.resolve() or src.resolve() in dest.resolve().parents:
        raise InputDataError(f"`dest` must lie outside `src`; got {dest} inside {src}")
    copied, unchanged = [], []
    unfinished = [run.relative_to(src) for run in unfinished_runs(src)]
    for run in finished_runs(src):
        rel = run.relative_to(src)
        target = dest / rel
        names = _result_files(run, target)
        files = _read_files(run, names)
        if _read_files(target, names) == files:
            unchanged.append(rel)
            continue
        if (target / "result.json").exists() and not overwrite:
            raise InputDataError(
                f"`dest` already holds a different result for {rel} ({target}): pass "
                "overwrite=True (`--overwrite`) to replace it, or export elsewhere")
        if (target / "result.json").exists():  # first, so a cut-off overwrite reads unfinished
            with _os_errors(target / "result.json", "remove"):
                (target / "result.json").unlink()
        for name in names:
            if name in files:
                atomic_write_bytes(target / name, files[name])
            elif (target / name).exists():
                with _os_errors(target / name, "remove"):
                    (target / name).unlink()
        copied.append(rel)
    return Export(copied, unchanged, unfinished)


__all__ = ["FILE_MODE", "UNSET", "Export", "RunDir", "RunLockedError", "RunStoreError",
           "atomic_write_bytes", "atomic_write_json", "config_diff", "config_hash",
           "describe_diff", "export_runs", "finished_runs", "read_json", "unfinished_runs"]
