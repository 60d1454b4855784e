import json
import stat

import pytest

import pdts
from pdts.runs import FILE_MODE, RunDir, atomic_write_json


def test_atomic_write_replaces_whole_file_and_is_readable(tmp_path):
    path = tmp_path / "a" / "x.json"
    atomic_write_json(path, {"v": 1})
    atomic_write_json(path, {"v": 2})
    assert json.loads(path.read_text()) == {"v": 2}
    assert [p.name for p in path.parent.iterdir()] == ["x.json"]  # no temp files left
    assert stat.S_IMODE(path.stat().st_mode) == FILE_MODE  # not mkstemp's owner-only 0600


def test_start_refuses_silent_overwrite_and_mismatched_resume(tmp_path):
    run = RunDir(tmp_path / "r")
    assert run.start({"a": 1}, resume=False) is None
    with pytest.raises(pdts.InputDataError, match="already holds a run"):
        run.start({"a": 1}, resume=False)
    with pytest.raises(pdts.InputDataError, match=r"differs in \['a'\]"):
        run.start({"a": 2}, resume=True)


def test_resume_drops_metrics_newer_than_the_checkpoint_and_torn_lines(tmp_path):
    run = RunDir(tmp_path / "r")
    run.start({"a": 1}, resume=False)
    for it in (1, 2, 3):
        run.log({"iteration": it})
    run.save_checkpoint({"iteration": 2, "x": [1, 2]})
    with open(run.metrics_path, "a") as handle:
        handle.write('{"iteration": 4, "trunc')  # a crash mid-write
    checkpoint = run.start({"a": 1}, resume=True)
    assert checkpoint == {"iteration": 2, "x": [1, 2]}
    assert [r["iteration"] for r in run.read_metrics()] == [1, 2]
    assert not run.finished
    run.finish({"done": True})
    assert run.finished and run.read_result() == {"done": True}
