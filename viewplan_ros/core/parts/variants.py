"""Damage of returned parts, by kind, and the spec that fixes one part per seed.

Each kind has a table of damage types a remanufacturer sees on returns of that kind and that
CSG can make: a chunk broken off (corner, rim, edge), a feature broken away (tooth, ear, lug,
boss, rib, gusset), wear (tooth tips, a journal), a torn bolt hole, a gouge across a sealing
face, a bent upright. A damage names its type, the feature it hits (``index``) and its size.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from .parameters import KINDS, _MM, bracket_layout, shaft_sections
from .relations import sample_parameters


@dataclass(frozen=True)
class DamageSpec:
    """One damage type of a kind: what it does, its size limits and which features it hits.

    ``count(params)`` is the number of features it can hit (indices ``0 .. count - 1``);
    ``size_max(params)`` tightens the upper size limit for small parts; a type whose size
    range is empty on a part does not apply to it. ``repeatable``: several of this type may
    hit one part (on different features).
    """

    name: str
    description: str
    size_limits: tuple[float, float]
    unit: str
    count: Callable[[dict[str, float]], int]
    size_max: Callable[[dict[str, float]], float] | None = None
    applies: Callable[[dict[str, float]], bool] | None = None
    repeatable: bool = True

    def size_range(self, params: dict[str, float]) -> tuple[float, float]:
        """Size limits for this part (the upper one tightened by ``size_max``)."""
        low, high = self.size_limits
        if self.size_max is not None:
            high = min(high, self.size_max(params))
        return low, high

    def possible(self, params: dict[str, float]) -> bool:
        """Whether this damage can hit a part with these parameters at all."""
        low, high = self.size_range(params)
        return (self.count(params) > 0 and low <= high
                and (self.applies is None or self.applies(params)))


def _const(n: int) -> Callable[[dict[str, float]], int]:
    return lambda p: n


def _of(name: str) -> Callable[[dict[str, float]], int]:
    return lambda p: int(p[name])


_NO_SIZE = (0.0, 0.0)

DAMAGES: dict[str, tuple[DamageSpec, ...]] = {
    "bracket": (
        DamageSpec("broken_corner", "a chunk broken off a free corner (0-1: base end at -y, +y;"
                   " 2-3: upright top at -y, +y)", (5 * _MM, 25 * _MM), "m", _const(4),
                   size_max=lambda p: 0.3 * min(p["width"], bracket_layout(p)["base_flat"],
                                                bracket_layout(p)["upright_flat"])),
        DamageSpec("missing_gusset", "a gusset broken off its welds", _NO_SIZE, "-",
                   _of("gusset_count")),
        DamageSpec("bent_upright", "the upright bent about the bend line (index 0: opened, 1: "
                   "closed; size: extra angle); only without gussets, which would crack instead",
                   (0.07, 0.20), "rad", _const(2),
                   applies=lambda p: int(p["gusset_count"]) == 0, repeatable=False),
    ),
    "housing": (
        DamageSpec("missing_boss", "a port boss sheared off flush (its port stays in the wall)",
                   _NO_SIZE, "-", _of("boss_count")),
        DamageSpec("broken_ear", "a mounting ear broken through its bolt hole (0: -x, 1: +x)",
                   _NO_SIZE, "-", _const(2)),
        DamageSpec("chipped_edge", "a chunk chipped off a top corner of the body",
                   (4 * _MM, 16 * _MM), "m", _const(4),
                   size_max=lambda p: 0.5 * p["body_height"]),
    ),
    "flange": (
        DamageSpec("chipped_rim", "a chunk off the outer top edge, between hole index and the "
                   "next", (4 * _MM, 16 * _MM), "m", _of("hole_count"),
                   size_max=lambda p: 0.5 * (p["outer_diameter"] - p["hole_circle_diameter"])),
        DamageSpec("torn_hole", "the ligament from a bolt hole to the rim torn out", _NO_SIZE,
                   "-", _of("hole_count")),
        DamageSpec("gouged_face", "a radial gouge across the raised sealing face at a hole's "
                   "angle (size: depth)", (0.4 * _MM, 2.0 * _MM), "m", _of("hole_count")),
    ),
    "gear": (
        DamageSpec("broken_tooth", "a tooth broken off (size: share of the tooth depth lost)",
                   (0.4, 0.95), "1", _of("teeth")),
        DamageSpec("worn_tips", "tips of 5 teeth centred on index worn down (size: modules)",
                   (0.15, 0.6), "1", _of("teeth"), repeatable=False),
    ),
    "shaft": (
        DamageSpec("worn_journal", "a band worn into a section (index from -x; size: depth)",
                   (0.2 * _MM, 1.5 * _MM), "m",
                   lambda p: int(p["left_steps"]) + int(p["right_steps"]) + 1,
                   size_max=lambda p: 0.1 * min(r for _, _, r in shaft_sections(p))),
        DamageSpec("chipped_end", "a chunk off the edge of an end (0: -x, 1: +x)",
                   (3 * _MM, 12 * _MM), "m", _const(2),
                   size_max=lambda p: 0.8 * min(shaft_sections(p)[0][2],
                                                shaft_sections(p)[-1][2])),
        DamageSpec("wallowed_keyway", "a keyway side worn wider by a loose key (0: -y, 1: +y; "
                   "size: widening)", (0.3 * _MM, 1.5 * _MM), "m", _const(2),
                   size_max=lambda p: 0.15 * p["keyway_width"], repeatable=False),
    ),
    "cover": (
        DamageSpec("broken_lug", "a bolt lug broken through its hole", _NO_SIZE, "-",
                   _of("lug_count")),
        DamageSpec("missing_rib", "a rib broken off the top (the last index: the longitudinal "
                   "rib of pattern 1)", _NO_SIZE, "-",
                   lambda p: int(p["rib_count"]) + int(p["rib_pattern"])),
        DamageSpec("chipped_edge", "a chunk chipped off a top corner", (4 * _MM, 14 * _MM), "m",
                   _const(4), size_max=lambda p: 0.5 * p["height"]),
    ),
}
"""Damage types per kind."""

_DAMAGE_SPECS: dict[str, dict[str, DamageSpec]] = {
    kind: {d.name: d for d in table} for kind, table in DAMAGES.items()}


@dataclass(frozen=True)
class Damage:
    """One damage: its type (a DAMAGES name of the part's kind), feature index and size."""

    name: str
    index: int = 0
    size: float = 0.0


@dataclass
class PartVariant:
    """Damage of a returned part; the default is a pristine part."""

    damages: tuple[Damage, ...] = ()

    @property
    def is_pristine(self) -> bool:
        """True when nothing is broken, missing, worn or bent."""
        return not self.damages

    def of(self, name: str) -> tuple[Damage, ...]:
        """The damages of one type, for the builder that applies them."""
        return tuple(d for d in self.damages if d.name == name)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form."""
        return {"damages": [{"name": d.name, "index": int(d.index), "size": float(d.size)}
                            for d in self.damages]}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PartVariant:
        """Inverse of to_dict."""
        return cls(tuple(Damage(str(d["name"]), int(d.get("index", 0)), float(d.get("size", 0)))
                         for d in data.get("damages", ())))


def check_variant(kind: str, variant: PartVariant, params: dict[str, float]) -> None:
    """Raise ValueError when a variant cannot apply to a part of this kind and parameters."""
    if kind not in DAMAGES:
        raise ValueError(f"unknown part kind {kind!r}; choose one of {KINDS}")
    seen: set[tuple[str, int]] = set()
    for damage in variant.damages:
        spec = _DAMAGE_SPECS[kind].get(damage.name)
        if spec is None:
            raise ValueError(f"{kind}: unknown damage {damage.name!r}; "
                             f"choose from {tuple(_DAMAGE_SPECS[kind])}")
        if spec.applies is not None and not spec.applies(params):
            raise ValueError(f"{kind}: damage {damage.name} does not apply: {spec.description}")
        count = spec.count(params)
        if not 0 <= damage.index < count:
            raise ValueError(f"{kind}: {damage.name} index {damage.index} out of range for "
                             f"{count} features")
        low, high = spec.size_range(params)
        if not (math.isfinite(damage.size) and low <= damage.size <= high):
            raise ValueError(f"{kind}: {damage.name} size {damage.size!r} outside [{low}, {high}]"
                             f" {spec.unit}")
        key = (damage.name, damage.index if spec.repeatable else 0)
        if key in seen:
            raise ValueError(f"{kind}: {damage.name} listed twice"
                             + (f" for index {damage.index}" if spec.repeatable else ""))
        seen.add(key)


@dataclass
class PartSpec:
    """Everything that determines one part: its seed, kind, parameters and damage."""

    seed: int
    kind: str
    parameters: dict[str, float]
    variant: PartVariant = field(default_factory=PartVariant)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form."""
        return {
            "seed": int(self.seed),
            "kind": self.kind,
            "parameters": {k: float(v) for k, v in self.parameters.items()},
            "variant": self.variant.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PartSpec:
        """Inverse of to_dict; extra keys (e.g. of a manifest record) are ignored."""
        return cls(
            seed=int(data["seed"]),
            kind=str(data["kind"]),
            parameters={k: float(v) for k, v in data["parameters"].items()},
            variant=PartVariant.from_dict(data.get("variant", {})),
        )


def sample_variant(kind: str, rng: np.random.Generator, params: dict[str, float]
                   ) -> PartVariant:
    """Draw 1-3 damages of the types that can hit this part (distinct features); pristine
    if none can."""
    possible = [d for d in DAMAGES[kind] if d.possible(params)]
    if not possible:
        return PartVariant()
    damages: list[Damage] = []
    taken: set[tuple[str, int]] = set()
    for _ in range(int(rng.integers(1, 4))):
        spec = possible[int(rng.integers(len(possible)))]
        index = int(rng.integers(spec.count(params)))
        key = (spec.name, index if spec.repeatable else 0)
        low, high = spec.size_range(params)
        size = float(rng.uniform(low, high)) if high > low else low
        if key in taken:
            continue
        taken.add(key)
        damages.append(Damage(spec.name, index, size))
    return PartVariant(tuple(damages))


def sample_part_spec(seed: int, variant_probability: float = 0.3, kind: str | None = None
                     ) -> PartSpec:
    """Deterministic part for a seed; damaged with probability ``variant_probability``.

    The kind is drawn from the seed (uniform over KINDS) unless ``kind`` forces one; the draw
    is made either way, so forcing a kind leaves the rest of the stream as it was. Parameters
    are drawn before the damage, so a seed gives the same pristine shape whatever the
    probability.
    """
    if not 0.0 <= variant_probability <= 1.0:
        raise ValueError(f"variant_probability must lie in [0, 1], got {variant_probability}")
    if kind is not None and kind not in KINDS:
        raise ValueError(f"unknown part kind {kind!r}; choose one of {KINDS}")
    rng = np.random.default_rng(int(seed))
    drawn = KINDS[int(rng.integers(len(KINDS)))]
    kind = kind or drawn
    params = sample_parameters(kind, rng)
    damaged = rng.random() < variant_probability
    variant = sample_variant(kind, rng, params) if damaged else PartVariant()
    return PartSpec(seed=int(seed), kind=kind, parameters=params, variant=variant)
