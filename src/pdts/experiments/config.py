"""Typed experiment configs: frozen dataclasses whose fields carry help text and ranges.

A benchmark's config is a `RunConfig` subclass. `from_dict` checks every value against its
field's type and range and raises `InputDataError` naming the key and the value, so a bad
`--set` fails before anything is written. Sections (e.g. TD3's settings) are nested dataclasses;
`sampler` stays a plain dict because its keys depend on the method (the sampler checks them).

A setting added after runs were stored says so (`setting(..., added="2026-12-17")`), and its
default must reproduce what those runs did: `upgrade` then reads a stored config that lacks it as
having the default, so the run store and the grid still recognise, skip and resume those runs.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import types
import typing
from typing import Any, TypeVar, Union

from pdts.errors import InputDataError, UnknownNameError

C = TypeVar("C", bound="Section")


def setting(default: Any, help: str, *, minimum: float | None = None,
            maximum: float | None = None, above: float | None = None,
            below: float | None = None, choices: tuple[Any, ...] | None = None,
            added: str | None = None) -> Any:
    """A config field: its default, one line of help, and its allowed range.

    `minimum`/`maximum` are inclusive bounds, `above`/`below` exclusive ones; for lists they
    bound every element. `choices` lists the allowed values. `added` (when, e.g. a date) marks
    a setting introduced after runs were stored without it; its default must behave as those
    runs did, because `Section.upgrade` fills it in for them.
    """
    meta = {"help": help, "minimum": minimum, "maximum": maximum, "above": above,
            "below": below, "choices": choices, "added": added}
    if isinstance(default, (list, dict, Section)):
        return dataclasses.field(default_factory=lambda: copy.deepcopy(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


@dataclasses.dataclass(frozen=True)
class Section:
    """A group of settings; `from_dict` builds one from plain JSON values, checking each."""

    @classmethod
    def from_dict(cls: type[C], values: dict[str, Any], prefix: str = "") -> C:
        if not isinstance(values, dict):
            raise InputDataError(f"`{prefix.rstrip('.') or 'config'}` must be a mapping of "
                                 f"settings; got {values!r}")
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - set(fields))
        if unknown:
            raise UnknownNameError(
                f"`{prefix}{unknown[0]}` must be one of the settings "
                f"{sorted(prefix + name for name in fields)}; got unknown {unknown[0]!r}"
            )
        hints = typing.get_type_hints(cls)
        checked = {name: _check(prefix + name, values[name], hints[name], fields[name].metadata)
                   for name in fields if name in values}
        section = cls(**checked)
        section.check()
        return section

    def check(self) -> None:
        """Checks across fields (override); single fields are checked by their type and range."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def upgrade(cls, stored: Any) -> Any:
        """`stored` (a config as an older pdts wrote it) with each setting marked `added` that it
        lacks filled in with its default, sections included; nothing else changes."""
        if not isinstance(stored, dict):
            return stored
        out = dict(stored)
        hints = typing.get_type_hints(cls)
        defaults: dict[str, Any] | None = None
        for f in dataclasses.fields(cls):
            section = _section_type(hints[f.name])
            if f.name in out:
                if section is not None:
                    out[f.name] = section.upgrade(out[f.name])
            elif f.metadata.get("added") is not None:
                if defaults is None:
                    defaults = cls().to_dict()
                out[f.name] = copy.deepcopy(defaults[f.name])
        return out

    @classmethod
    def describe(cls, defaults: dict[str, Any], prefix: str = "") -> list[dict[str, Any]]:
        """One `dict(name=, type=, default=, help=)` per setting, sections flattened."""
        hints = typing.get_type_hints(cls)
        rows: list[dict[str, Any]] = []
        for f in dataclasses.fields(cls):
            hint = hints[f.name]
            if isinstance(hint, type) and issubclass(hint, Section):
                rows += hint.describe(defaults.get(f.name, {}), prefix + f.name + ".")
                continue
            rows.append({"name": prefix + f.name, "type": _type_name(hint),
                         "default": defaults.get(f.name), "help": f.metadata.get("help", "")})
        return rows


@dataclasses.dataclass(frozen=True)
class RunConfig(Section):
    """The fields every benchmark config has: what is run, under which preset, and its sampler."""

    benchmark: str = setting("", "benchmark name (set by `resolve`)")
    method: str = setting("erm", "sampler name (set by `resolve`)")
    seed: int = setting(0, "run seed; every random stream of the run derives from it", minimum=0)
    preset: str = setting("default", "preset the config was built from (set by `resolve`)")
    label: str = setting("", "name of the run in reports (default: the method)")
    sampler: dict[str, Any] = setting({}, "settings passed to the method's sampler")


def _section_type(hint: Any) -> type[Section] | None:
    """The `Section` class a field holds (optional or not), else None."""
    if typing.get_origin(hint) in (Union, types.UnionType):
        hint = next((a for a in typing.get_args(hint) if a is not type(None)), None)
    return hint if isinstance(hint, type) and issubclass(hint, Section) else None


def _type_name(hint: Any) -> str:
    if isinstance(hint, type):
        return hint.__name__
    return str(hint).replace("typing.", "")


def _range_text(meta: typing.Mapping[str, Any]) -> str:
    parts = []
    for key, sign in (("minimum", ">="), ("above", ">"), ("maximum", "<="), ("below", "<")):
        if meta.get(key) is not None:
            parts.append(f"{sign} {meta[key]:g}")
    return " " + " and ".join(parts) if parts else ""


def _in_range(value: float, meta: typing.Mapping[str, Any]) -> bool:
    lo, hi = meta.get("minimum"), meta.get("maximum")
    above, below = meta.get("above"), meta.get("below")
    return ((lo is None or value >= lo) and (hi is None or value <= hi)
            and (above is None or value > above) and (below is None or value < below))


def _check(name: str, value: Any, hint: Any, meta: typing.Mapping[str, Any]) -> Any:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (Union, types.UnionType) and type(None) in args:
        if value is None:
            return None
        (hint,) = [a for a in args if a is not type(None)]
        origin, args = typing.get_origin(hint), typing.get_args(hint)
    if isinstance(hint, type) and issubclass(hint, Section):
        return hint.from_dict(value, prefix=name + ".")
    choices = meta.get("choices")
    if choices is not None and value not in choices:
        raise InputDataError(f"`{name}` must be one of {list(choices)}; got {value!r}")
    if hint is bool:
        if not isinstance(value, bool):
            raise InputDataError(f"`{name}` must be true or false; got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int) or not _in_range(value, meta):
            raise InputDataError(f"`{name}` must be an integer{_range_text(meta)}; got {value!r}")
        return value
    if hint is float:
        if (isinstance(value, bool) or not isinstance(value, (int, float))
                or not math.isfinite(value) or not _in_range(value, meta)):
            raise InputDataError(
                f"`{name}` must be a finite number{_range_text(meta)}; got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise InputDataError(f"`{name}` must be a string; got {value!r}")
        return value
    if origin is list:
        if not isinstance(value, list):
            raise InputDataError(f"`{name}` must be a list of {_type_name(args[0])}; "
                                 f"got {value!r}")
        return [_check(f"{name}[{i}]", item, args[0], {**meta, "choices": None})
                for i, item in enumerate(value)]
    if origin is dict or hint is dict:
        if not isinstance(value, dict):
            raise InputDataError(f"`{name}` must be a mapping; got {value!r}")
        return copy.deepcopy(value)
    raise TypeError(f"config field `{name}` has an unsupported type {hint!r}")  # programming error


__all__ = ["RunConfig", "Section", "setting"]
