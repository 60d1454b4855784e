"""Build samplers by name: `make_sampler("pdts", space, batch_size=16, seed=0, gamma=2.0)`."""

from __future__ import annotations

import inspect
import json
from dataclasses import dataclass
from typing import Any

from pdts.errors import InputDataError, UnknownNameError
from pdts.risk_models import RiskLearnerConfig
from pdts.samplers.base import TaskSampler
from pdts.samplers.baselines import DRM, ERM, GDRM, StratifiedERM
from pdts.samplers.model_based import MPTS, PDTS, ModelBasedSampler, MPTSPlusD, MPTSPlusP
from pdts.samplers.success import DynamicSampling, MoPPS, PDTSPrompts
from pdts.seeding import SeedLike
from pdts.spaces import TaskSpace

SAMPLERS: dict[str, type[TaskSampler]] = {
    cls.name: cls for cls in (ERM, StratifiedERM, DRM, GDRM, MPTS, PDTS, MPTSPlusP,
                             MPTSPlusD)
}
#: samplers whose risks are failure rates in [0, 1] (success-rate rewards, e.g. prompt pools for
#: GRPO); kept apart from SAMPLERS, whose contract is any finite risk, so benchmarks with
#: unbounded risks never offer them
SUCCESS_SAMPLERS: dict[str, type[TaskSampler]] = {
    cls.name: cls for cls in (MoPPS, PDTSPrompts, DynamicSampling)
}


@dataclass(frozen=True)
class MethodInfo:
    """What a registered method is, declared once by its class."""

    name: str
    cls: type[TaskSampler]
    returns_weights: bool
    trains_risk_model: bool
    #: the interval risks must lie in (failure rates: (0, 1)), or None for any finite risk
    risk_bounds: tuple[float, float] | None = None


def method_info(name: str) -> MethodInfo:
    """The declaration of the sampler registered as `name`."""
    cls = _lookup(name)
    return MethodInfo(name, cls, cls.returns_weights, cls.trains_risk_model,
                      getattr(cls, "risk_bounds", None))


def available_samplers() -> list[str]:
    """Names accepted by `make_sampler` for any finite risk."""
    return list(SAMPLERS)


def available_success_samplers() -> list[str]:
    """Names accepted by `make_sampler` whose risks are failure rates in [0, 1]."""
    return list(SUCCESS_SAMPLERS)


def _setting_params(name: str) -> dict[str, inspect.Parameter]:
    cls = _lookup(name)
    params: dict[str, inspect.Parameter] = {}
    for klass in cls.__mro__:
        if klass is object or not issubclass(klass, TaskSampler):
            continue
        for param in inspect.signature(klass.__init__).parameters.values():
            if param.kind is param.KEYWORD_ONLY and param.name not in ("seed",):
                params.setdefault(param.name, param)
        if "options" not in inspect.signature(klass.__init__).parameters:
            break
    for fixed in ("acquisition", "selector"):
        params.pop(fixed, None)
    return params


def sampler_settings(name: str) -> dict[str, Any]:
    """The settings `name` accepts, with their defaults."""
    return {key: param.default for key, param in _setting_params(name).items()}


def sampler_setting_types(name: str) -> dict[str, str]:
    """The declared type of each setting of `name`, as written in its signature
    (e.g. "float | None" for a setting whose default None means "chosen for the space")."""
    return {key: param.annotation if isinstance(param.annotation, str) else getattr(
        param.annotation, "__name__", str(param.annotation))
        for key, param in _setting_params(name).items()}


def make_sampler(
    name: str, space: TaskSpace, *, batch_size: int, seed: SeedLike = None, **settings: Any
) -> TaskSampler:
    """Build the sampler registered as `name`; `settings` override its defaults.

    Raises:
        UnknownNameError: for an unknown sampler name or setting (the message lists valid ones).
    """
    cls = _lookup(name)
    known = sampler_settings(name)
    unknown = sorted(set(settings) - set(known))
    if unknown:
        raise UnknownNameError(
            f"settings for sampler {name!r} must be among {sorted(known)}; got unknown {unknown}"
        )
    return cls(space, batch_size, seed=seed, **settings)


def parse_variant(text: str) -> tuple[str, str, dict[str, Any]]:
    """`"LABEL=METHOD[:JSON]"` (a named sampler configuration, as benchmark scripts take it on
    the command line) -> `(label, method, settings)`; the settings are not checked here.

    Raises:
        InputDataError: when the text is not of that form or the settings are not a JSON object.
    """
    label, sep, rest = text.partition("=")
    method, _, raw = rest.partition(":")
    if not sep or not label or not method:
        raise InputDataError(f"a variant must be LABEL=METHOD[:JSON]; got {text!r}")
    try:
        settings = json.loads(raw) if raw else {}
    except json.JSONDecodeError as exc:
        raise InputDataError(f"variant {label!r}'s settings must be a JSON object; got {raw!r} "
                             f"({exc.msg})") from exc
    if not isinstance(settings, dict):
        raise InputDataError(f"variant {label!r}'s settings must be a JSON object; got {raw!r}")
    return label, method, settings


def _lookup(name: str) -> type[TaskSampler]:
    if name in SUCCESS_SAMPLERS:
        return SUCCESS_SAMPLERS[name]
    if name not in SAMPLERS:
        raise UnknownNameError(
            f"`name` must be one of {available_samplers() + available_success_samplers()}; got "
            f"{name!r}"
        )
    return SAMPLERS[name]


__all__ = ["SAMPLERS", "SUCCESS_SAMPLERS", "MethodInfo", "available_samplers",
           "available_success_samplers", "method_info", "make_sampler", "sampler_settings",
           "ModelBasedSampler", "RiskLearnerConfig"]
