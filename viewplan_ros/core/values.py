"""Checks of config values, shared by the training, nbv and SL configs: a value of the wrong
kind is refused naming its key before any work, instead of a traceback (or an untrained
policy, or a log of NaN) deep in the run. YAML's ``true`` is no number here. A value of the
right kind is taken as that kind (``take``): ``total_timesteps: 1.0e6`` as the int 1000000,
as rl-baselines3-zoo's configs write their step counts."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol


class Kind(Protocol):
    def ok(self, value: Any) -> bool: ...

    def take(self, value: Any) -> Any: ...


def _number(value: Any) -> Any:
    """YAML 1.1 reads 1e-3 and 1e6 (no dot) as text; float() reads them."""
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


@dataclass(frozen=True)
class Whole:
    """A whole number >= ``minimum``."""

    minimum: int = 0

    def ok(self, value: Any) -> bool:
        value = self.take(value)
        return isinstance(value, int) and not isinstance(value, bool) and value >= self.minimum

    def take(self, value: Any) -> Any:
        """A whole float (1.0e6, or YAML's text 1e6) as its int; anything else as it is."""
        number = _number(value)
        if isinstance(number, float) and math.isfinite(number) and number.is_integer():
            return int(number)
        return value

    def __str__(self) -> str:
        return f"a whole number >= {self.minimum}"


@dataclass(frozen=True)
class Number:
    """A finite number in [low, high] (above ``low`` if ``above``, below ``high`` if
    ``below``)."""

    low: float = -math.inf
    high: float = math.inf
    above: bool = False
    below: bool = False

    def ok(self, value: Any) -> bool:
        value = _number(value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        try:
            value = float(value)
        except OverflowError:  # an int beyond any float
            return False
        low_ok = value > self.low if self.above else value >= self.low
        high_ok = value < self.high if self.below else value <= self.high
        return math.isfinite(value) and low_ok and high_ok

    def take(self, value: Any) -> Any:
        return _number(value)

    def __str__(self) -> str:
        if self.high == math.inf:
            return f"a number {'>' if self.above else '>='} {self.low:g}"
        return (f"a number in {'(' if self.above else '['}{self.low:g}, {self.high:g}"
                f"{')' if self.below else ']'}")


@dataclass(frozen=True)
class Flag:
    """true or false."""

    def ok(self, value: Any) -> bool:
        return isinstance(value, bool)

    def take(self, value: Any) -> Any:
        return value

    def __str__(self) -> str:
        return "true or false"


@dataclass(frozen=True)
class ListOf:
    """A list whose items are all of ``item`` (a kind, or a Python type), said as ``what``."""

    item: Any
    what: str

    def ok(self, value: Any) -> bool:
        def item_ok(v: Any) -> bool:
            return self.item.ok(v) if hasattr(self.item, "ok") else isinstance(v, self.item)
        return isinstance(value, list) and all(item_ok(v) for v in value)

    def take(self, value: Any) -> Any:
        if not hasattr(self.item, "take") or not isinstance(value, list):
            return value
        return [self.item.take(v) for v in value]

    def __str__(self) -> str:
        return f"a list of {self.what}"


def checked(mapping: dict, key: str, kind: Kind, default: Any, prefix: str = "",
            note: str = "") -> Any:
    """``mapping[key]`` (``default`` when absent) if it is of ``kind``; else a ValueError
    naming ``prefix + key``, what it must be (and ``note``) and what it is."""
    value = mapping.get(key, default)
    if not kind.ok(value):
        raise ValueError(f"{prefix}{key} must be {kind}{note}, got {value!r}")
    return kind.take(value)


def value_problems(mapping: dict, spec: dict[str, Kind], prefix: str = "") -> list[str]:
    """One line per key of ``spec`` present in ``mapping`` with a value not of its kind;
    the values that are of it are taken as it in ``mapping`` (``Kind.take``)."""
    problems = []
    for key, kind in spec.items():
        if key not in mapping:
            continue
        if kind.ok(mapping[key]):
            mapping[key] = kind.take(mapping[key])
        else:
            problems.append(f"{prefix}{key} must be {kind}, got {mapping[key]!r}")
    return problems


#: Kinds several configs share.
LAYER_WIDTHS = ListOf(Whole(1), "layer widths >= 1")
PERCENT = Number(0.0, 100.0, above=True)
MESH_FILES = ListOf(str, "mesh files")
