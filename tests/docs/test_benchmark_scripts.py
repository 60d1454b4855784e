"""The benchmark scripts are where the results pages' commands live: each must parse, and every
step it runs must be named in its usage header (so a reader of the header finds them all)."""

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2] / "benchmarks"
SCRIPTS = sorted(ROOT.glob("*.sh"))
STEP = re.compile(r"^    ([a-z0-9][a-z0-9|+-]*)\)", re.M)


@pytest.mark.parametrize("script", SCRIPTS, ids=[s.name for s in SCRIPTS])
def test_script_parses_and_its_header_names_every_step(script):
    subprocess.run(["bash", "-n", str(script)], check=True)
    text = script.read_text()
    header = text.split("set -euo pipefail", 1)[0]
    named = set(re.findall(r"[a-z0-9][a-z0-9+-]*", header))
    steps = {name for group in STEP.findall(text) for name in group.split("|")}
    assert steps, f"{script.name}: no steps found"
    assert not steps - named, f"{script.name}: steps missing from the usage header"


def test_steps_are_found_in_a_known_script():
    steps = {n for g in STEP.findall((ROOT / "dr.sh").read_text()) for n in g.split("|")}
    assert {"lunar", "pusher-erm", "ergo-erm", "ergo-learn", "ergo-learn-defaults",
            "pusher-erm-long", "report", "export"} <= steps
