"""Short, seeded runs whose numbers must not change when code is refactored or defaults move.

Run it on two checkouts and compare the fingerprints:

    python benchmarks/equivalence.py --out /tmp/eq-new > new.json
    python benchmarks/equivalence.py --out /tmp/eq-old --pdts "python -m pdts" > old.json
    python benchmarks/equivalence.py --compare old.json new.json

Cases are named by the preset they ran under in the old checkout; `--preset-map
default=paper-methods` runs them under a renamed preset in the new one.

Each case is a `pdts run` through the CLI (the most stable interface); its fingerprint is every
numeric field of every evaluation record in `metrics.jsonl` plus the final per-task values, with
timing fields left out. Cases cover the sinusoid and LunarLander DR benchmarks under both presets.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
from pathlib import Path

SINUSOID = ["iterations=300", "eval_every=100", "log_every=50"]
LUNAR = ["total_steps=3000", "eval_every_steps=1500", "validation_tasks=4", "eval_episodes=1",
         "log_every_steps=1000", "ood_eval=false"]

CASES = [
    ("sinusoid", method, preset, SINUSOID)
    for preset in ("default", "paper")
    for method in ("erm", "drm", "gdrm", "mpts", "pdts", "mpts+p", "mpts+d")
] + [
    ("lunarlander", method, preset, LUNAR)
    for preset in ("default", "paper")
    for method in ("erm", "drm", "mpts", "pdts")
]

TIMING_WORDS = ("time", "_s", "_ms", "per_s", "wall", "fps", "speed")


def _numbers(record: dict) -> dict:
    keep = {}
    for key, value in sorted(record.items()):
        if any(word in key for word in TIMING_WORDS) and key != "iteration":
            continue
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            keep[key] = value
    return keep


def fingerprint(run_dir: Path) -> dict:
    records = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()
               if line.strip()]
    evals = [_numbers(r) for r in records if r.get("kind") == "eval"]
    result = json.loads((run_dir / "result.json").read_text())
    per_task = None
    for key in ("final_test_per_task", "final_per_task", "test_per_task"):
        if key in result:
            per_task = result[key]
            break
    if per_task is None and isinstance(result.get("final"), dict):
        per_task = result["final"].get("per_task")
    return {"evals": evals, "per_task": per_task}


def run_all(out: Path, pdts: str, only: str | None, preset_map: dict[str, str]) -> dict:
    prints = {}
    for bench, method, preset, sets in CASES:
        name = f"{bench}/{preset}/{method}"
        if only and only not in name:
            continue
        run_dir = out / bench / preset / method.replace("+", "_")
        cmd = shlex.split(pdts) + ["run", bench, "--method", method, "--seed", "3",
                                   "--preset", preset_map.get(preset, preset), "--run-dir", str(run_dir), "--quiet"]
        for item in sets:
            cmd += ["--set", item]
        if not (run_dir / "result.json").exists():
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        prints[name] = fingerprint(run_dir)
        print(f"done {name}", file=sys.stderr)
    return prints


def compare(old_path: str, new_path: str) -> int:
    old, new = json.loads(Path(old_path).read_text()), json.loads(Path(new_path).read_text())
    bad = 0
    for name in sorted(set(old) | set(new)):
        same = old.get(name) == new.get(name)
        bad += not same
        print(f"{'identical' if same else 'DIFFERENT'}  {name}")
    print(f"{len(set(old) | set(new)) - bad} identical, {bad} different")
    return 1 if bad else 0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("runs/equivalence"))
    parser.add_argument("--pdts", default="pdts", help="command that runs the pdts CLI")
    parser.add_argument("--only", help="run only cases whose name contains this")
    parser.add_argument("--compare", nargs=2, metavar=("OLD", "NEW"))
    parser.add_argument("--preset-map", nargs="*", default=[], metavar="OLD=NEW",
                        help="run case preset OLD under the preset now called NEW "
                             "(e.g. default=paper-methods after the defaults changed)")
    args = parser.parse_args()
    if args.compare:
        sys.exit(compare(*args.compare))
    preset_map = dict(item.split("=", 1) for item in args.preset_map)
    print(json.dumps(run_all(args.out, args.pdts, args.only, preset_map), indent=1,
                     sort_keys=True))


if __name__ == "__main__":
    main()
