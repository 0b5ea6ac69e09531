"""Checks of config values, shared by the training, nbv and SL configs: a value of the wrong
kind is refused naming its key before any work, instead of a traceback (or an untrained
policy, or a log of NaN) deep in the run. YAML's ``true`` is no number here."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol


class Kind(Protocol):
    def ok(self, value: Any) -> bool: ...


@dataclass(frozen=True)
class Whole:
    """A whole number >= ``minimum``."""

    minimum: int = 0

    def ok(self, value: Any) -> bool:
        return isinstance(value, int) and not isinstance(value, bool) and value >= self.minimum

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
        if isinstance(value, str):  # YAML 1.1 reads 1e-3 (no dot) as text; float() reads it
            try:
                value = float(value)
            except ValueError:
                return False
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        try:
            value = float(value)
        except OverflowError:  # an int beyond any float
            return False
        low_ok = value > self.low if self.above else value >= self.low
        high_ok = value < self.high if self.below else value <= self.high
        return math.isfinite(value) and low_ok and high_ok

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

    def __str__(self) -> str:
        return f"a list of {self.what}"


def checked(mapping: dict, key: str, kind: Kind, default: Any, prefix: str = "",
            note: str = "") -> Any:
    """``mapping[key]`` (``default`` when absent) if it is of ``kind``; else a ValueError
    naming ``prefix + key``, what it must be (and ``note``) and what it is."""
    value = mapping.get(key, default)
    if not kind.ok(value):
        raise ValueError(f"{prefix}{key} must be {kind}{note}, got {value!r}")
    return value


def value_problems(mapping: dict, spec: dict[str, Kind], prefix: str = "") -> list[str]:
    """One line per key of ``spec`` present in ``mapping`` with a value not of its kind."""
    return [f"{prefix}{key} must be {kind}, got {mapping[key]!r}"
            for key, kind in spec.items() if key in mapping and not kind.ok(mapping[key])]


#: Kinds several configs share.
LAYER_WIDTHS = ListOf(Whole(1), "layer widths >= 1")
PERCENT = Number(0.0, 100.0, above=True)
MESH_FILES = ListOf(str, "mesh files")
