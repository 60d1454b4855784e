"""The command line: bad input gives one clear line and exit code 2, never a traceback."""

import json
import re

import pytest

from pdts.cli import main
from pdts.runs import RunDir

TINY = ["--set", "iterations=4", "eval_every=2", "test_tasks=10", "validation_tasks=5",
        "eval_points=10", "log_every=2"]


@pytest.mark.parametrize("argv, message", [
    (["run", "sinusoid", "--method", "pdts", "--set", "gama=1"], "got unknown 'gama'"),
    (["run", "sinusoid", "--method", "pdtz"], "`method` must be one of"),
    (["run", "sinusoidd", "--method", "pdts"], "`benchmark` must be one of"),
    (["run", "sinusoid", "--method", "pdts", "--set", "gamma"], "`--set` must look like"),
    (["grid", "sinusoid", "--methods", "pdts", "--sweep", "gamma"], "`--sweep` must look like"),
    (["run", "sinusoid", "--method", "pdts", "--preset", "papr"], "`preset` must be one of"),
    (["run", "sinusoid", "--method", "pdts", "--config", "missing.json"], "`--config` must be"),
    (["run", "sinusoid", "--method", "pdts", "--config", "bad.json"], "must be valid JSON"),
    (["run", "sinusoid", "--method", "erm", "--set", "iterations=abc"], "`iterations` must be"),
    (["run", "sinusoid", "--method", "erm", "--set", "batch_size=0"], "`batch_size` must be"),
    (["run", "sinusoid", "--method", "erm", "--set", "eval_every=0"], "`eval_every` must be"),
    (["grid", "sinusoid", "--methods", "erm", "erm", "--seeds", "0"],
     "`methods` must not repeat a value; got ['erm', 'erm']"),
    (["grid", "sinusoid", "--methods", "erm", "--seeds", "0", "0"],
     "`seeds` must not repeat a value; got [0, 0]"),
    (["grid", "sinusoid", "--methods", "pdts", "--seeds", "0", "--sweep", "gamma=1,1"],
     "`sweep gamma` must not repeat a value"),
    (["grid", "sinusoid", "--methods", "erm", "--workers", "0"],
     "argument --workers: must be an integer >= 1; got '0'"),
    (["grid", "sinusoid", "--methods", "erm", "--seeds", "x"], "argument --seeds: invalid int"),
    (["list", "sinusoidd"], "`benchmark` must be one of"),
    (["report", "nowhere"], "`dir` must be an existing directory"),
    (["export", "nowhere", "dest"], "`src` must be an existing directory"),
])
def test_bad_input_is_one_clear_line(argv, message, tmp_path, capsys):
    (tmp_path / "bad.json").write_text('{"iterations": 4,')
    argv = [a.replace("missing.json", str(tmp_path / "missing.json"))
             .replace("bad.json", str(tmp_path / "bad.json")) for a in argv]
    if argv[0] in ("run", "grid"):
        argv += ["--out", str(tmp_path / "out"), "--quiet"]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own checks exit
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("pdts: error:") and message in err and err.count("\n") == 1, err
    assert not (tmp_path / "out").exists()  # nothing was written


def test_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "sinusoid-v0" in out and "lunarlander-dr-v0" in out and "pdts" in out


def test_list_benchmark_shows_its_settings(capsys):
    assert main(["list", "sinusoid", "--method", "pdts"]) == 0
    rows = {line.split()[0]: line.split() for line in capsys.readouterr().out.splitlines()[2:]}
    assert rows["iterations"][1:3] == ["int", "20000"]
    assert rows["gamma"][1].startswith("float")  # a sampler setting, settable as --set gamma=...


def test_help_explains_method_seeds_and_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["grid", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--methods METHOD [METHOD ...] task samplers to compare" in text
    assert "run seeds; each method runs once per seed (default: [0, 1, 2, 3, 4])" in text
    assert "(default: one per core)" in text


def test_config_file_overrides(tmp_path):
    cfg = tmp_path / "c.json"
    cfg.write_text('{"iterations": 4, "eval_every": 2, "test_tasks": 10, '
                   '"validation_tasks": 5, "eval_points": 10, "log_every": 2}')
    assert main(["run", "sinusoid", "--method", "erm", "--config", str(cfg), "--out",
                 str(tmp_path / "o"), "--quiet"]) == 0
    stored = json.loads((tmp_path / "o" / "erm" / "seed0" / "config.json").read_text())
    assert stored["iterations"] == 4 and stored["test_tasks"] == 10


def test_rerunning_a_finished_command_skips_it_and_a_changed_one_names_the_key(tmp_path, capsys):
    argv = ["run", "sinusoid", "--method", "erm", "--out", str(tmp_path), *TINY]
    assert main(argv + ["--quiet"]) == 0
    result = (tmp_path / "erm" / "seed0" / "result.json").read_bytes()
    capsys.readouterr()
    assert main(argv + ["--quiet"]) == 0
    assert capsys.readouterr().out.strip() == f"skipped (finished): {tmp_path}/erm/seed0"
    assert (tmp_path / "erm" / "seed0" / "result.json").read_bytes() == result
    assert main(argv + ["--quiet", "--set", "iterations=6"]) == 2
    err = capsys.readouterr().err
    assert "differs in iterations (stored 4, given 6)" in err and err.count("\n") == 1


def test_a_folder_with_a_live_writer_is_refused_before_anything_starts(tmp_path, capsys):
    argv = ["grid", "sinusoid", "--methods", "erm", "--seeds", "0", "1", "--out", str(tmp_path),
            "--quiet", *TINY]
    with RunDir(tmp_path / "erm" / "seed1") as held:
        held.acquire()
        assert main(argv) == 2
    err = capsys.readouterr().err
    assert "is being written by another writer (pid" in err and err.count("\n") == 1
    assert not (tmp_path / "erm" / "seed0" / "config.json").exists()


def test_progress_bar_counts_whole_iterations(tmp_path, capsys):
    pytest.importorskip("tqdm")
    assert main(["run", "sinusoid", "--method", "erm", "--out", str(tmp_path), *TINY]) == 0
    err = capsys.readouterr().err
    assert "4/4" in err and not re.search(r"\d\.\d+/", err), err


def test_report_uses_the_reporting_package(tmp_path, monkeypatch, capsys):
    import pdts.reporting

    calls = []

    def fake(directory, *, out=None, plots=True, rename=None, at=None, span_from=None,
             reference="erm"):
        calls.append((directory, out, plots, rename, at, span_from, reference))
        (tmp_path / "report.md").write_text("| table |\n")
        return {"markdown": str(tmp_path / "report.md")}

    monkeypatch.setattr(pdts.reporting, "write_report", fake)
    assert main(["report", str(tmp_path), "--no-plots"]) == 0
    assert calls == [(str(tmp_path), None, False, None, None, None, "erm")]
    assert "| table |" in capsys.readouterr().out
    assert main(["report", str(tmp_path), "--rename", "a__x=1", "a", "--rename", "b", "a"]) == 0
    assert calls[-1][3] == {"a__x=1": "a", "b": "a"}
    assert main(["report", str(tmp_path), "--at", "200000", "--span-from", "100000",
                 "--reference", "drm"]) == 0
    assert calls[-1][4:] == (200000, 100000, "drm")


def test_export_copies_finished_runs_and_names_the_unfinished(tmp_path, capsys):
    assert main(["run", "sinusoid", "--method", "erm", "--quiet", "--out", str(tmp_path / "runs"),
                 *TINY]) == 0
    capsys.readouterr()
    assert main(["export", str(tmp_path / "runs"), str(tmp_path / "copy")]) == 0
    assert "exported 1 run(s)" in capsys.readouterr().out
    assert RunDir(tmp_path / "copy" / "erm" / "seed0").finished
    assert not (tmp_path / "copy" / "erm" / "seed0" / "checkpoint.pt").exists()


def test_a_reader_that_leaves_early_is_no_traceback():
    # `pdts list | head -1`: the read end is closed before pdts writes, so its print fails with
    # EPIPE; that is the reader's choice, not an error worth a traceback
    import os
    import subprocess
    import sys

    read, write = os.pipe()
    os.close(read)
    proc = subprocess.run([sys.executable, "-m", "pdts", "list"], stdout=write,
                          stderr=subprocess.PIPE, text=True, timeout=120)
    os.close(write)
    assert proc.returncode == 141 and "Traceback" not in proc.stderr
