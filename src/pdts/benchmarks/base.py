"""What a benchmark is: a typed config with presets, and an Experiment for the shared runner.

A benchmark is a named, versioned experiment (`sinusoid-v0`, `lunarlander-dr-v0`, ...) that
runs one (method, seed) into a `RunDir`. Everything it needs is in one JSON config, resolved
and fully checked before anything is written, so a run directory alone says how to reproduce
it. Every benchmark has three presets (see `docs/architecture.md`):

- ``default``: our corrected protocol; every sampler built with the library's own defaults plus
  only what the protocol fixes (batch size, warm-up, DRM's alpha).
- ``paper-methods``: our corrected protocol with the authors' per-benchmark sampler settings.
- ``paper``: the authors' protocol and settings, as their code runs them.
"""

from __future__ import annotations

import copy
import json
from abc import ABC, abstractmethod
from typing import Any

from pdts.errors import InputDataError, UnknownNameError
from pdts.experiments import Experiment, Progress, RunConfig, run
from pdts.runs import RunDir, budget_change
from pdts.samplers import available_samplers, make_sampler, sampler_settings
from pdts.samplers.registry import sampler_setting_types
from pdts.spaces import TaskSpace

PRESETS = ("default", "paper-methods", "paper")
_IDENTITY = ("benchmark", "method", "seed", "preset")


class Benchmark(ABC):
    """A named experiment: subclasses give the config class, presets, task space, experiment."""

    name: str
    presets: tuple[str, ...] = PRESETS
    config_class: type[RunConfig] = RunConfig

    @abstractmethod
    def preset_values(self, method: str, preset: str) -> dict[str, Any]:
        """Config values of `method` under `preset` that differ from the config class defaults
        (the `sampler` dict included)."""

    @abstractmethod
    def task_space(self, config: RunConfig) -> TaskSpace:
        """The space the sampler draws from (used to check sampler settings in `resolve`)."""

    @abstractmethod
    def experiment(self, config: RunConfig) -> Experiment:
        """A fresh experiment for `config` (the runner restores its state when resuming)."""

    def methods(self) -> list[str]:
        """The sampler names `--method` accepts (any finite-risk sampler by default; a
        benchmark whose risks are failure rates also offers the success-rate samplers)."""
        return available_samplers()

    def resolve(self, method: str, seed: int, *, preset: str = "default",
                overrides: dict[str, Any] | None = None) -> dict[str, Any]:
        """Preset + overrides -> the checked config stored with the run.

        An override key is a top-level config key, a dotted path (`td3.gamma`), or a setting of
        the method's sampler (`gamma`), in that order of precedence.

        Raises:
            UnknownNameError: unknown method, preset key or setting.
            InputDataError: a value of the wrong type or out of range (naming key and value).
        """
        if method not in self.methods():
            raise UnknownNameError(
                f"`method` must be one of {self.methods()}; got {method!r}"
            )
        if preset not in self.presets:
            raise UnknownNameError(
                f"`preset` must be one of {list(self.presets)}; got {preset!r}")
        config = self.config_class().to_dict()
        config.update(copy.deepcopy(self.preset_values(method, preset)))
        config.update(benchmark=self.name, method=method, seed=seed, preset=preset)
        _apply_overrides(config, overrides or {}, method)
        typed = self.config_class.from_dict(config)
        self._check_sampler(typed)
        return json.loads(json.dumps(typed.to_dict()))  # plain JSON types only, as stored

    def settings(self, method: str = "pdts", preset: str = "default") -> list[dict[str, Any]]:
        """The settings `--set` accepts for `method` under `preset`: name, type, default, help."""
        config = self.resolve(method, 0, preset=preset)
        rows = [row for row in self.config_class.describe(config)
                if row["name"] not in (*_IDENTITY, "label", "sampler")]
        types = sampler_setting_types(method)
        for key, default in sampler_settings(method).items():
            value = config["sampler"].get(key, default)
            kind = type(value).__name__ if value is not None else types.get(key, "any")
            rows.append({"name": key, "type": kind.replace(" ", ""), "default": value,
                         "help": f"setting of the {method!r} sampler"})
        return rows

    # The config key of a run's budget, the length of its schedule (`pdts status` reads it off a
    # stored config to say how far an unfinished run has got; `pdts grid --extend` grows it)
    budget_field: str = "iterations"
    # Whether stored runs can be lengthened (`pdts grid --extend`). A benchmark sets it only
    # once `budget_derived` names everything it resolves from the budget.
    extendable: bool = False
    # dotted keys of settings that only feed `budget_derived` values: an extension may change
    # them as long as those values stay (e.g. halve a warm-up fraction as the budget doubles)
    budget_relative: tuple[str, ...] = ()

    def budget_derived(self, config: RunConfig) -> dict[str, Any]:
        """What a run of `config` resolves from its budget besides the budget itself (e.g. a
        warm-up given as a fraction of it): extending a run must leave each value as it is."""
        return {}

    def extension_problems(self, stored: dict[str, Any], config: dict[str, Any]) -> list[str]:
        """Why the run stored as `stored` cannot be lengthened into a run of `config` ([] when
        it can). Extending is as good as resuming (a resumed run's episodes restart on fresh
        envs, see the experiment's `load_state_dict`) only when the run so far is what the
        longer run would have done: the configs may differ only in `budget_field` and
        `budget_relative` settings, the budget must grow, and every `budget_derived` value
        must stay."""
        if not self.extendable:
            return [f"{self.name} runs cannot be extended (its budget decides more than when "
                    "to stop, and it does not say what)"]
        key = self.budget_field
        upgraded = self.config_class.upgrade(stored)
        others, grows = budget_change(upgraded, config, key, tuple(self.budget_relative))
        if others:
            allowed = ", ".join(f"`{k}`" for k in (key, *self.budget_relative))
            return [f"the configs differ in {', '.join(k for k, _, _ in others)}; an extension "
                    f"may change only {allowed}"]
        if not grows:
            return [f"`{key}` must grow; got {upgraded.get(key)!r} -> {config.get(key)!r}"]
        before = self.budget_derived(self.config_class.from_dict(upgraded))
        after = self.budget_derived(self.config_class.from_dict(config))
        fix = (f" (keep it with --set {' / '.join(self.budget_relative)}, or start a new run)"
               if self.budget_relative else "")
        return [f"{name} would change from {before[name]!r} to {after[name]!r}{fix}"
                for name in before if before[name] != after[name]]

    def run(self, config: dict[str, Any], run_dir: RunDir, *, resume: bool = False,
            progress: Progress | None = None) -> dict[str, Any]:
        """Run to completion (continuing from a checkpoint if `resume`); returns the result."""
        typed = self.config_class.from_dict(config)
        return run(lambda: self.experiment(typed), typed.to_dict(), run_dir, resume=resume,
                   progress=progress, upgrade=self.config_class.upgrade)

    def _check_sampler(self, config: RunConfig) -> None:
        try:
            make_sampler(config.method, self.task_space(config),
                         batch_size=getattr(config, "batch_size", 1), seed=0, **config.sampler)
        except InputDataError as exc:
            raise InputDataError(f"{exc} (a setting of the {config.method!r} sampler)") from exc


def _apply_overrides(config: dict[str, Any], overrides: dict[str, Any], method: str) -> None:
    sampler_keys = sampler_settings(method)
    for key, value in overrides.items():
        if key in _IDENTITY:
            raise InputDataError(f"`{key}` is set by its own argument, not by an override")
        path = key.split(".")
        if path[0] not in config and path[0] in sampler_keys:
            path = ["sampler", *path]  # shortcut: `--set gamma=2`, `risk_model_settings.x=1`
        target = config
        for depth, part in enumerate(path[:-1]):
            if (depth == 1 and path[0] == "sampler" and part in sampler_keys
                    and target.get(part) is None):
                target[part] = {}  # e.g. `sampler.risk_learner.lr` on the sampler's defaults
            if not isinstance(target.get(part), dict):
                raise UnknownNameError(f"override `{key}`: `{part}` is not a config section")
            target = target[part]
        # a sampler setting's own sub-settings (`sampler.risk_model_settings.fit_steps`) are
        # the sampler's to check: building it in `resolve` names the bad key
        known = (sampler_keys if path[:-1] == ["sampler"] else
                 None if path[0] == "sampler" and len(path) > 2 else target)
        if isinstance(target.get(path[-1]), dict):
            raise InputDataError(
                f"override `{key}` names a config section, which is set key by key: "
                f"`--set {key}.KEY=VALUE` (keys: {sorted(target[path[-1]]) or 'none yet'})"
                + ("; a sampler setting also takes the shortcut `--set KEY=VALUE`"
                   if path == ["sampler"] else ""))
        if known is not None and path[-1] not in known:
            raise UnknownNameError(
                f"override `{key}` must name a config key or a {method!r} setting among "
                f"{sorted(set(config) | set(sampler_keys))}; got unknown {key!r}"
            )
        target[path[-1]] = value


def parse_value(text: str) -> Any:
    """`--set` values: JSON when it parses (numbers, bools, lists, null), else the raw string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text
