"""What a benchmark is, and how configurations are resolved and overridden.

A benchmark is a named, versioned experiment (`sinusoid-v0`, `lunarlander-dr-v0`, ...) that
runs one (method, seed) into a `RunDir`. Everything it needs is in one flat JSON config built
from a preset, so a run directory alone says how to reproduce it.
"""

from __future__ import annotations

import copy
import json
from abc import ABC, abstractmethod
from typing import Any, Callable

from pdts.errors import InputDataError, UnknownNameError
from pdts.runs import RunDir
from pdts.samplers import available_samplers, sampler_settings

Progress = Callable[[int, int], None]  # (iterations done, iterations in total)


class Benchmark(ABC):
    """A named experiment. Subclasses define presets and `run`."""

    name: str
    presets: tuple[str, ...] = ("default", "paper")

    @abstractmethod
    def default_config(self, method: str, preset: str) -> dict[str, Any]:
        """The full config of `method` under `preset`; must hold a `sampler` dict."""

    @abstractmethod
    def run(self, config: dict[str, Any], run_dir: RunDir, *, resume: bool = False,
            progress: Progress | None = None) -> dict[str, Any]:
        """Run to completion (continuing from a checkpoint if `resume`); returns the result."""

    def resolve(self, method: str, seed: int, *, preset: str = "default",
                overrides: dict[str, Any] | None = None) -> dict[str, Any]:
        """Preset + overrides -> the config stored with the run.

        An override key is a top-level config key, a dotted path (`risk_learner.lr`), or a
        setting of the method's sampler (`gamma`), in that order of precedence.
        """
        if method not in available_samplers():
            raise UnknownNameError(
                f"`method` must be one of {available_samplers()}; got {method!r}"
            )
        if preset not in self.presets:
            raise InputDataError(f"`preset` must be one of {list(self.presets)}; got {preset!r}")
        config = copy.deepcopy(self.default_config(method, preset))
        config.update(benchmark=self.name, method=method, seed=int(seed), preset=preset)
        sampler_keys = sampler_settings(method)
        for key, value in (overrides or {}).items():
            if key in ("benchmark", "method", "seed", "preset"):
                raise InputDataError(f"`{key}` is set by its own argument, not by an override")
            path = key.split(".")
            if len(path) == 1 and path[0] not in config and path[0] in sampler_keys:
                path = ["sampler", path[0]]  # shortcut: `--set gamma=2`
            target = config
            for part in path[:-1]:
                if not isinstance(target.get(part), dict):
                    raise UnknownNameError(f"override `{key}`: `{part}` is not a config section")
                target = target[part]
            known = sampler_keys if path[:-1] == ["sampler"] else target
            if path[-1] not in known or isinstance(target.get(path[-1]), dict):
                raise UnknownNameError(
                    f"override `{key}` must name a config key or a {method!r} setting among "
                    f"{sorted(set(config) | set(sampler_keys))}; got unknown {key!r}"
                )
            target[path[-1]] = value
        return json.loads(json.dumps(config))  # plain JSON types only, as stored


def parse_value(text: str) -> Any:
    """`--set` values: JSON when it parses (numbers, bools, lists, null), else the raw string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text
