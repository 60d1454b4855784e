"""Typed configs: every value is checked against its field's type and range."""

from __future__ import annotations

import dataclasses

import pytest

from pdts.errors import InputDataError, UnknownNameError
from pdts.experiments import RunConfig, Section, setting


@dataclasses.dataclass(frozen=True)
class Inner(Section):
    rate: float = setting(0.5, "a rate", above=0, maximum=1)


@dataclasses.dataclass(frozen=True)
class Toy(RunConfig):
    steps: int = setting(3, "a count", minimum=1)
    lr: float = setting(0.1, "a step size", above=0)
    widths: list[int] = setting([4, 4], "widths", minimum=1)
    limit: int | None = setting(None, "optional count", minimum=1)
    flag: bool = setting(False, "a switch")
    mode: str = setting("a", "a choice", choices=("a", "b"))
    inner: Inner = setting(Inner(), "a section")


@dataclasses.dataclass(frozen=True)
class Later(Section):
    rate: float = setting(0.5, "a rate", above=0)
    extra: int = setting(7, "added after runs were stored", minimum=0, added="2026-12-17")


@dataclasses.dataclass(frozen=True)
class Grown(RunConfig):
    steps: int = setting(3, "a count", minimum=1)
    fresh: bool = setting(False, "added later", added="2026-12-17")
    later: Later = setting(Later(), "a section that gained a setting")


def test_upgrade_fills_only_settings_marked_added_sections_included():
    current = Grown.from_dict({}).to_dict()
    stored = {k: v for k, v in current.items() if k != "fresh"}
    stored["later"] = {"rate": 0.25}  # a stored value stays, the added one is filled in
    assert Grown.upgrade(stored) == {**current, "later": {"rate": 0.25, "extra": 7}}
    assert "fresh" not in stored and stored["later"] == {"rate": 0.25}  # input untouched
    unmarked = {k: v for k, v in current.items() if k != "steps"}
    assert "steps" not in Grown.upgrade(unmarked)  # only `added` settings have a known past
    assert Grown.upgrade(current) == current


def test_defaults_round_trip():
    config = Toy.from_dict({})
    assert Toy.from_dict(config.to_dict()) == config
    assert config.to_dict()["inner"] == {"rate": 0.5}


@pytest.mark.parametrize("key, value, expect", [
    ("steps", "abc", "integer >= 1"), ("steps", 0, "integer >= 1"), ("steps", -5, ">= 1"),
    ("steps", 1.5, "integer"), ("steps", True, "integer"), ("lr", -1, "> 0"),
    ("lr", 0, "> 0"), ("lr", "x", "number"), ("lr", float("nan"), "finite"),
    ("widths", 5, "list"), ("limit", 0, ">= 1"),
    ("flag", 1, "true or false"), ("mode", "c", "one of"), ("seed", -1, ">= 0"),
])
def test_bad_values_name_the_key_and_the_value(key, value, expect):
    with pytest.raises(InputDataError, match=expect) as info:
        Toy.from_dict({key: value})
    assert f"`{key}" in str(info.value) and repr(value) in str(info.value)


def test_list_items_are_checked_one_by_one():
    with pytest.raises(InputDataError, match=r"`widths\[1\]` must be an integer >= 1; got 0"):
        Toy.from_dict({"widths": [4, 0]})


def test_sections_are_checked_with_their_dotted_names():
    with pytest.raises(InputDataError, match=r"`inner\.rate`.*got 2"):
        Toy.from_dict({"inner": {"rate": 2}})
    with pytest.raises(UnknownNameError, match="inner.rat"):
        Toy.from_dict({"inner": {"rat": 0.5}})
    with pytest.raises(UnknownNameError, match="stepz"):
        Toy.from_dict({"stepz": 1})


def test_valid_values_are_normalised():
    config = Toy.from_dict({"lr": 1, "limit": 2, "widths": [8]})
    assert config.lr == 1.0 and isinstance(config.lr, float)
    assert config.limit == 2 and config.widths == [8]


def test_describe_lists_every_setting_with_help():
    rows = {r["name"]: r for r in Toy.describe(Toy.from_dict({}).to_dict())}
    assert rows["inner.rate"]["default"] == 0.5 and rows["inner.rate"]["help"] == "a rate"
    assert rows["steps"]["type"] == "int" and rows["widths"]["type"] == "list[int]"
    assert all(r["help"] for r in rows.values())
