"""The run store: atomic files, one writer per folder, checkpoints tied to their config."""

import json
import os
import signal
import socket
import stat
import subprocess
import sys

from pathlib import Path

import pytest
import torch

import pdts
from pdts.runs import (
    FILE_MODE, UNSET, RunDir, RunLockedError, RunStoreError, atomic_write_json, config_diff,
    config_hash, describe_diff, export_runs,
)


def test_atomic_write_replaces_whole_file_and_is_readable(tmp_path):
    path = tmp_path / "a" / "x.json"
    atomic_write_json(path, {"v": 1})
    atomic_write_json(path, {"v": 2})
    assert json.loads(path.read_text()) == {"v": 2}
    assert [p.name for p in path.parent.iterdir()] == ["x.json"]  # no temp files left
    assert stat.S_IMODE(path.stat().st_mode) == FILE_MODE  # not mkstemp's owner-only 0600


def test_start_refuses_silent_overwrite_and_names_the_nested_key_that_differs(tmp_path):
    run = RunDir(tmp_path / "r")
    config = {"a": 1, "sampler": {"gamma": 1.0, "pool_size": 512}}
    assert run.start(config, resume=False) is None
    run.close()
    with pytest.raises(pdts.InputDataError, match="already holds a run"):
        RunDir(run.path).start(config, resume=False)
    changed = {"a": 1, "sampler": {"gamma": 2.0, "pool_size": 512}}
    with pytest.raises(pdts.InputDataError,
                       match=r"differs in sampler\.gamma \(stored 1\.0, given 2\.0\)"):
        RunDir(run.path).start(changed, resume=True)
    assert config_diff(config, {"a": 1, "sampler": {"gamma": 1.0}}) == [
        ("sampler.pool_size", 512, UNSET)]
    assert describe_diff(config_diff({"a": 1}, {})) == "a (stored 1, given not set)"


def test_resume_keeps_exactly_what_was_logged_before_the_checkpoint(tmp_path):
    run = RunDir(tmp_path / "r")
    run.start({"a": 1}, resume=False)
    for it in (0, 1, 2):
        run.log({"iteration": it})
    run.save_checkpoint({"iteration": 2, "x": [1, 2]})
    before = run.metrics_path.read_bytes()
    run.log({"iteration": 3})
    with open(run.metrics_path, "a") as handle:
        handle.write('{"iteration": 4, "trunc')  # a crash mid-write
    run.close()
    resumed = RunDir(run.path)
    assert resumed.start({"a": 1}, resume=True) == {"iteration": 2, "x": [1, 2]}
    assert resumed.metrics_path.read_bytes() == before
    assert not resumed.finished
    resumed.finish({"done": True})
    assert resumed.finished and resumed.read_result() == {"done": True}


def test_upgrade_lets_a_run_stored_without_a_new_setting_resume_and_keep_its_tie(tmp_path):
    old = {"a": 1}
    run = RunDir(tmp_path / "r")
    run.start(old, resume=False)
    run.log({"iteration": 0})
    run.save_checkpoint({"iteration": 0})
    run.close()
    now = {"a": 1, "new": False}  # a setting added since, at the default the run ran with
    with pytest.raises(pdts.InputDataError, match=r"new \(stored not set, given False\)"):
        RunDir(run.path).start(now, resume=True)

    def upgrade(stored):
        return {"new": False, **stored}

    resumed = RunDir(run.path)
    assert resumed.start(now, resume=True, upgrade=upgrade) == {"iteration": 0}
    resumed.save_checkpoint({"iteration": 1})
    resumed.close()
    assert json.loads(run.config_path.read_text()) == old  # the stored config is kept
    again = RunDir(run.path)  # and the new checkpoint is tied to it, as before
    assert again.start(old, resume=True) == {"iteration": 1}
    again.close()
    with pytest.raises(pdts.InputDataError,
                       match=r"new \(stored not set, so its default False, given True\)"):
        RunDir(run.path).start({"a": 1, "new": True}, resume=True, upgrade=upgrade)


def test_resume_without_a_checkpoint_starts_the_metrics_over(tmp_path):
    # killed after the iteration-0 evaluation was logged but before the first checkpoint: the
    # resumed run evaluates iteration 0 again, so the old record must go
    run = RunDir(tmp_path / "r")
    run.start({"a": 1}, resume=False)
    run.log({"iteration": 0, "kind": "eval"})
    run.close()
    resumed = RunDir(run.path)
    assert resumed.start({"a": 1}, resume=True) is None
    assert resumed.read_metrics() == []


def test_a_second_writer_is_refused_with_the_holders_pid(tmp_path):
    first = RunDir(tmp_path / "r")
    first.start({"a": 1}, resume=False)
    with pytest.raises(RunLockedError, match=rf"`{tmp_path / 'r'}` is being written by another "
                                             rf"writer \(pid {os.getpid()} on "
                                             rf"{socket.gethostname()}\)"):
        RunDir(first.path).start({"a": 1}, resume=True)
    first.close()
    with RunDir(first.path) as second:
        assert second.start({"a": 1}, resume=True) is None


def test_the_lock_dies_with_a_killed_writer(tmp_path):
    code = ("import sys, time; from pdts.runs import RunDir; "
            "run = RunDir(sys.argv[1]); run.start({'a': 1}, resume=False); print('locked', flush=True); "
            "time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "r")],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "locked"
        with pytest.raises(RunLockedError, match=rf"pid {proc.pid} on {socket.gethostname()}\)"):
            RunDir(tmp_path / "r").start({"a": 1}, resume=True)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    with RunDir(tmp_path / "r") as run:
        assert run.start({"a": 1}, resume=True) is None


def _hide_the_kernels_lock_table(monkeypatch):
    """As on a system without `/proc/locks`: `writer_pid` falls back to the lock file."""
    real = Path.read_text

    def no_proc_locks(path, *args, **kwargs):
        if str(path) == "/proc/locks":
            raise FileNotFoundError(path)
        return real(path, *args, **kwargs)

    monkeypatch.setattr(Path, "read_text", no_proc_locks)


def test_writer_pid_names_the_live_writer_and_no_one_else(tmp_path, monkeypatch):
    run = RunDir(tmp_path / "r")
    assert run.writer_pid() is None  # no folder yet
    code = ("import sys, time; from pdts.runs import RunDir; "
            "run = RunDir(sys.argv[1]); run.start({'a': 1}, resume=False); print('locked', flush=True); "
            "time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(run.path)],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "locked"
        assert run.writer_pid() == proc.pid
        # the probe takes no lock: a writer can still be refused only by the real one
        with pytest.raises(RunLockedError, match=rf"pid {proc.pid} on {socket.gethostname()}\)"):
            RunDir(run.path).start({"a": 1}, resume=True)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert run.writer_pid() is None  # the lock file and its pid stay; the lock died
    with RunDir(run.path) as mine:
        mine.start({"a": 1}, resume=True)
        assert RunDir(run.path).writer_pid() == os.getpid()
        # without the kernel's lock table, the lock file's pid if that process lives
        _hide_the_kernels_lock_table(monkeypatch)
        assert RunDir(run.path).writer_pid() == os.getpid()
    (run.path / ".lock").write_text(f"{proc.pid}\n")  # a dead writer's pid
    assert run.writer_pid() is None
    assert run.lock_owner() == (proc.pid, None)  # a lock file from before machines were named


def test_the_lock_file_names_the_writers_machine_and_a_remote_pid_is_never_taken_as_local(
        tmp_path, monkeypatch):
    run = RunDir(tmp_path / "r")
    assert run.lock_owner() is None
    with RunDir(run.path) as mine:
        mine.start({"a": 1}, resume=False)
        assert run.lock_owner() == (os.getpid(), socket.gethostname())
    # a writer on another machine whose pid happens to be alive here (ours)
    (run.path / ".lock").write_text(f"{os.getpid()} some-other-host\n")
    _hide_the_kernels_lock_table(monkeypatch)
    assert run.writer_pid() is None
    (run.path / ".lock").write_text(f"{os.getpid()} {socket.gethostname()}\n")
    assert run.writer_pid() == os.getpid()


def test_checkpoint_is_refused_for_another_config_even_without_config_json(tmp_path):
    run = RunDir(tmp_path / "r")
    run.start({"gamma": 1.0}, resume=False)
    run.log({"iteration": 0})
    run.save_checkpoint({"iteration": 0})
    run.close()
    stored = torch.load(run.checkpoint_path, weights_only=False)
    assert stored["config_hash"] == config_hash({"gamma": 1.0})
    run.config_path.unlink()
    with pytest.raises(pdts.InputDataError,
                       match=rf"`{run.checkpoint_path}` must belong to the configuration"):
        RunDir(run.path).start({"gamma": 2.0}, resume=True)
    assert not run.started  # nothing was written for the refused config
    with RunDir(run.path) as again:  # the matching config continues and config.json comes back
        assert again.start({"gamma": 1.0}, resume=True) == {"iteration": 0}
        assert again.read_config() == {"gamma": 1.0}


def test_an_older_checkpoint_without_hash_resumes_only_with_its_config(tmp_path):
    run = RunDir(tmp_path / "r")
    run.start({"a": 1}, resume=False)
    for it in (1, 2, 3):
        run.log({"iteration": it})
    run.close()
    torch.save({"iteration": 2}, run.checkpoint_path)  # the format before config hashes
    with RunDir(run.path) as again:
        assert again.start({"a": 1}, resume=True) == {"iteration": 2}
        assert [r["iteration"] for r in again.read_metrics()] == [1, 2]
    run.config_path.unlink()
    with pytest.raises(pdts.InputDataError, match="has no config hash"):
        RunDir(run.path).start({"a": 1}, resume=True)


@pytest.mark.parametrize("name", ["result.json", "config.json", "checkpoint.pt"])
def test_a_damaged_file_is_named(tmp_path, name):
    run = RunDir(tmp_path / "r")
    run.start({"a": 1}, resume=False)
    run.save_checkpoint({"iteration": 0})
    run.finish({"done": True})
    path = run.path / name
    path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    read = {"result.json": run.read_result, "config.json": run.read_config,
            "checkpoint.pt": run.load_checkpoint}[name]
    with pytest.raises(pdts.InputDataError, match=rf"`{path}` must be"):
        read()


def test_fresh_start_refuses_leftovers_and_resume_removes_torn_temp_files(tmp_path):
    run = RunDir(tmp_path / "r")
    run.path.mkdir()
    (run.path / "metrics.jsonl").write_text('{"iteration": 0}\n')
    with pytest.raises(pdts.InputDataError, match=r"files of a run \(metrics\.jsonl\)"):
        run.start({"a": 1}, resume=False)
    torn = run.path / ".checkpoint.pt.abc123.tmp"  # a kill -9 in the middle of an atomic write
    torn.write_bytes(b"half")
    with RunDir(run.path) as again:
        assert again.start({"a": 1}, resume=True) is None
    assert not torn.exists() and not (run.path / "metrics.jsonl").exists()


def test_os_errors_become_one_line_naming_the_path(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(RunStoreError, match=rf"cannot create the run folder `{blocker}/r`"):
        RunDir(blocker / "r").start({"a": 1}, resume=False)
    run = RunDir(tmp_path / "r")
    run.start({"a": 1}, resume=False)
    run.metrics_path.mkdir()  # appending to it fails like a vanished disk would
    with pytest.raises(RunStoreError, match=rf"cannot append to `{run.metrics_path}`: "):
        run.log({"iteration": 1})


def test_metrics_shorter_than_the_checkpoint_says_are_reported(tmp_path):
    run = RunDir(tmp_path / "r")
    run.start({"a": 1}, resume=False)
    run.log({"iteration": 1})
    run.save_checkpoint({"iteration": 1})
    run.close()
    size = run.metrics_path.stat().st_size
    run.metrics_path.write_text("")
    with pytest.raises(pdts.InputDataError, match=rf"must hold at least the {size} bytes"):
        RunDir(run.path).start({"a": 1}, resume=True)


def _finished_run(path, value=1.0):
    run = RunDir(path)
    run.start({"a": 1}, resume=False)
    run.log({"iteration": 1, "v": value})
    run.save_checkpoint({"iteration": 1})
    run.finish({"final": value})
    return run


def test_export_copies_result_files_only_and_is_a_run_store_again(tmp_path):
    _finished_run(tmp_path / "src" / "erm" / "seed0")
    _finished_run(tmp_path / "src" / "pdts" / "seed0", 2.0)
    unfinished = RunDir(tmp_path / "src" / "pdts" / "seed1")
    unfinished.start({"a": 1}, resume=False)
    unfinished.close()
    done = export_runs(tmp_path / "src", tmp_path / "dest")
    assert [str(p) for p in done.copied] == ["erm/seed0", "pdts/seed0"]
    assert [str(p) for p in done.unfinished] == ["pdts/seed1"] and not done.unchanged
    copy = tmp_path / "dest" / "pdts" / "seed0"
    assert sorted(p.name for p in copy.iterdir()) == ["config.json", "metrics.jsonl", "result.json"]
    assert RunDir(copy).finished and RunDir(copy).read_result() == {"final": 2.0}
    assert not (tmp_path / "dest" / "pdts" / "seed1").exists()
    again = export_runs(tmp_path / "src", tmp_path / "dest")  # idempotent
    assert not again.copied and len(again.unchanged) == 2


def test_export_never_replaces_a_different_result_silently(tmp_path):
    _finished_run(tmp_path / "src" / "erm" / "seed0")
    _finished_run(tmp_path / "other" / "erm" / "seed0", 5.0)
    export_runs(tmp_path / "other", tmp_path / "dest")
    with pytest.raises(pdts.InputDataError,
                       match=r"already holds a different result for erm/seed0"):
        export_runs(tmp_path / "src", tmp_path / "dest")
    assert RunDir(tmp_path / "dest" / "erm" / "seed0").read_result() == {"final": 5.0}
    assert export_runs(tmp_path / "src", tmp_path / "dest", overwrite=True).copied
    assert RunDir(tmp_path / "dest" / "erm" / "seed0").read_result() == {"final": 1.0}


def test_export_names_bad_directories(tmp_path):
    with pytest.raises(pdts.InputDataError, match=r"`src` must be an existing directory"):
        export_runs(tmp_path / "missing", tmp_path / "dest")
    (tmp_path / "src").mkdir()
    with pytest.raises(pdts.InputDataError, match=r"`dest` must lie outside `src`"):
        export_runs(tmp_path / "src", tmp_path / "src" / "copy")


def _checkpointed_finished_run(path, config):
    run = RunDir(path)
    run.start(config, resume=False)
    run.log({"iteration": 10, "kind": "eval"})
    run.save_checkpoint({"iteration": 10, "runner": {"next_eval": 11}})
    run.finish({"budget": config["budget"]})
    return run


def test_extend_reties_the_checkpoint_keeps_the_old_result_and_survives_a_crash(
        tmp_path, monkeypatch):
    old, new = {"budget": 10, "x": 1}, {"budget": 20, "x": 1}
    run = _checkpointed_finished_run(tmp_path / "r", old)
    real_replace = os.replace

    def crash_on_result(src, dst):  # the checkpoint is re-tied, the result not yet moved
        if str(src).endswith("result.json"):
            raise KeyboardInterrupt("simulated crash")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", crash_on_result)
    with pytest.raises(KeyboardInterrupt):
        RunDir(run.path).extend(new, budget_key="budget")
    monkeypatch.setattr(os, "replace", real_replace)
    assert run.finished and run.read_config() == old  # as it was, but for the checkpoint's tie

    retry = RunDir(run.path)
    assert retry.extend(new, budget_key="budget") == 10
    assert retry.extend(new, budget_key="budget") is None  # done: nothing left to do
    retry.close()
    assert run.read_config() == new and not run.finished
    assert json.loads((run.path / "result.10.json").read_text()) == {"budget": 10}
    state = RunDir(run.path).start(new, resume=True)  # resumes under the new config
    assert state["runner"]["extensions"] == [{"from": 10, "to": 20}]  # appended once
    assert RunDir(run.path).read_metrics() == [{"iteration": 10, "kind": "eval"}]


def test_extend_refuses_other_changes_a_shrinking_budget_and_a_run_without_checkpoint(tmp_path):
    run = _checkpointed_finished_run(tmp_path / "r", {"budget": 10, "x": 1})
    with pytest.raises(pdts.InputDataError, match=r"only in `budget`; it also differs in x "
                                                  r"\(stored 1, given 2\)"):
        RunDir(run.path).extend({"budget": 20, "x": 2}, budget_key="budget")
    assert RunDir(run.path).extend({"budget": 20, "x": 2}, budget_key="budget",
                                   may_differ=("x",)) == 10
    with pytest.raises(pdts.InputDataError, match=r"`budget` must grow to extend the run in .*; got 20 -> 5"):
        RunDir(run.path).extend({"budget": 5, "x": 2}, budget_key="budget")
    with pytest.raises(pdts.InputDataError, match="must hold a run to extend"):
        RunDir(tmp_path / "none").extend({"budget": 5}, budget_key="budget")
    bare = RunDir(tmp_path / "bare")
    bare.start({"budget": 10}, resume=False)
    bare.close()
    with pytest.raises(pdts.InputDataError, match="must hold a checkpoint to extend"):
        RunDir(bare.path).extend({"budget": 20}, budget_key="budget")


def test_export_takes_the_results_an_extension_kept(tmp_path):
    run = _checkpointed_finished_run(tmp_path / "src" / "erm" / "seed0", {"budget": 10})
    RunDir(run.path).extend({"budget": 20}, budget_key="budget")
    RunDir(run.path).finish({"budget": 20})
    done = export_runs(tmp_path / "src", tmp_path / "dest")
    copy = tmp_path / "dest" / "erm" / "seed0"
    assert [str(p) for p in done.copied] == ["erm/seed0"]
    assert sorted(p.name for p in copy.iterdir()) == [
        "config.json", "metrics.jsonl", "result.10.json", "result.json"]
    assert json.loads((copy / "result.10.json").read_text()) == {"budget": 10}
    assert not export_runs(tmp_path / "src", tmp_path / "dest").copied  # idempotent


def test_budget_change_separates_the_budget_from_every_other_difference():
    from pdts.runs import budget_change

    stored = {"total_steps": 100, "seed": 0, "td3": {"buffer_size": 10, "gamma": 0.99}}
    longer = {**stored, "total_steps": 200}
    assert budget_change(stored, longer, "total_steps") == ([], True)
    assert budget_change(longer, stored, "total_steps") == ([], False)  # shrinking
    assert budget_change(stored, stored, "total_steps") == ([], False)  # not growing
    assert budget_change({**stored, "total_steps": True}, longer, "total_steps")[1] is False
    moved = {**longer, "td3": {"buffer_size": 20, "gamma": 0.9}}
    others, grows = budget_change(stored, moved, "total_steps", ("td3.buffer_size",))
    assert grows and others == [("td3.gamma", 0.99, 0.9)]
