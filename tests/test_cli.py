"""The command line: bad input gives one clear line and exit code 2, never a traceback."""

import pytest

from pdts.cli import main


@pytest.mark.parametrize("argv, message", [
    (["run", "sinusoid", "--method", "pdts", "--set", "gama=1"], "got unknown 'gama'"),
    (["run", "sinusoid", "--method", "pdtz"], "`method` must be one of"),
    (["run", "sinusoidd", "--method", "pdts"], "`benchmark` must be one of"),
    (["run", "sinusoid", "--method", "pdts", "--set", "gamma"], "`--set` must look like"),
    (["grid", "sinusoid", "--methods", "pdts", "--sweep", "gamma"], "`--sweep` must look like"),
    (["run", "sinusoid", "--method", "pdts", "--preset", "papr"], "`preset` must be one of"),
    (["run", "sinusoid", "--method", "pdts", "--config", "missing.json"], "`--config` must be"),
    (["report", "nowhere"], "`dir` must be an existing directory"),
])
def test_bad_input_is_one_clear_error(argv, message, tmp_path, capsys):
    argv = [a.replace("missing.json", str(tmp_path / "missing.json")) for a in argv]
    if argv[0] in ("run", "grid"):
        argv += ["--out", str(tmp_path), "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("pdts: error:") and message in err and "Traceback" not in err
    assert not any(tmp_path.rglob("config.json"))  # nothing was started


def test_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "sinusoid-v0" in out and "lunarlander-dr-v0" in out and "pdts" in out


def test_config_file_overrides(tmp_path):
    cfg = tmp_path / "c.json"
    cfg.write_text('{"iterations": 4, "eval_every": 2, "test_tasks": 10, '
                   '"validation_tasks": 5, "eval_points": 10, "log_every": 2}')
    assert main(["run", "sinusoid", "--method", "erm", "--config", str(cfg), "--out",
                 str(tmp_path / "o"), "--quiet"]) == 0
    import json

    stored = json.loads((tmp_path / "o" / "erm" / "seed0" / "config.json").read_text())
    assert stored["iterations"] == 4 and stored["test_tasks"] == 10
