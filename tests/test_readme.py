"""The README's "use it in your own loop" example runs as written."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def _example() -> str:
    text = README.read_text()
    block = re.search(r"<!-- readme-example -->\s*```python\n(.*?)```", text, re.S)
    assert block, "README lost its example block"
    return block.group(1)


def test_readme_example_runs(capsys):
    namespace: dict = {}
    exec(compile(_example(), "README.md", "exec"), namespace)
    assert namespace["sampler"].num_updates == 100
    assert namespace["sampler"].num_evaluations == 1600
    assert "CVaR_0.9 of the held-out risk:" in capsys.readouterr().out


def test_readme_test_command_is_what_ci_runs():
    ci = (README.parent / ".ci" / "run").read_text()
    assert "python -m pytest -q" in README.read_text() and "python -m pytest -q" in ci
