"""Benchmarks by name. Modules are imported on first use, so `pdts list` stays light."""

from __future__ import annotations

import importlib

from pdts.benchmarks.base import Benchmark
from pdts.errors import UnknownNameError

_BENCHMARKS: dict[str, str | type[Benchmark]] = {
    "sinusoid-v0": "pdts.benchmarks.sinusoid:SinusoidBenchmark",
    "lunarlander-dr-v0": "pdts.benchmarks.dr:LunarLanderDRBenchmark",
    "lunarlander-landable-v0": "pdts.benchmarks.dr:LunarLanderLandableBenchmark",
    "pusher-dr-v0": "pdts.benchmarks.dr:PusherDRBenchmark",
    "ergoreacher-dr-v0": "pdts.benchmarks.dr:ErgoReacherDRBenchmark",
    "landscapes-v0": "pdts.landscapes.benchmark:LandscapesBenchmark",
    "reacherpos-v0": "pdts.benchmarks.metarl:ReacherPosBenchmark",
    "walker2dvel-v0": "pdts.benchmarks.metarl:Walker2dVelBenchmark",
    "walker2dmassvel-v0": "pdts.benchmarks.metarl:Walker2dMassVelBenchmark",
    "halfcheetahvel-v0": "pdts.benchmarks.metarl:HalfCheetahVelBenchmark",
    "halfcheetahmassvel-v0": "pdts.benchmarks.metarl:HalfCheetahMassVelBenchmark",
    "prompts-v0": "pdts.benchmarks.prompts:PromptsBenchmark",
}
_ALIASES = {
    "sinusoid": "sinusoid-v0",
    "lunarlander": "lunarlander-dr-v0",
    "lunarlander-landable": "lunarlander-landable-v0",
    "pusher": "pusher-dr-v0",
    "ergoreacher": "ergoreacher-dr-v0",
    "landscapes": "landscapes-v0",
    "reacherpos": "reacherpos-v0",
    "walker2dvel": "walker2dvel-v0",
    "walker2dmassvel": "walker2dmassvel-v0",
    "halfcheetahvel": "halfcheetahvel-v0",
    "halfcheetahmassvel": "halfcheetahmassvel-v0",
    "prompts": "prompts-v0",
}


def available_benchmarks() -> list[str]:
    return list(_BENCHMARKS)


def register_benchmark(name: str, target: str | type[Benchmark], alias: str | None = None
                       ) -> None:
    """Add a benchmark, given as "module:Class" (imported on first use) or as the class."""
    _BENCHMARKS[name] = target
    if alias:
        _ALIASES[alias] = name


def get_benchmark(name: str) -> Benchmark:
    key = _ALIASES.get(name, name)
    if key not in _BENCHMARKS:
        raise UnknownNameError(
            f"`benchmark` must be one of {available_benchmarks()} (or an alias in "
            f"{sorted(_ALIASES)}); got {name!r}"
        )
    target = _BENCHMARKS[key]
    if not isinstance(target, str):
        return target()
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)()
