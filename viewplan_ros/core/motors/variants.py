"""Components and the damage of returned motors; the spec that fixes one motor per seed."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .parameters import _MM
from .relations import sample_parameters

COMPONENTS: tuple[str, ...] = (
    "yoke",
    "drive_end_housing",
    "pinion",
    "solenoid",
    "terminal_studs",
    "commutator_end_cap",
    "mounting_flange",
    "through_bolts",
    "brush_holder_cover",
)
"""The 9 components, in build order."""

MISSABLE_COMPONENTS: tuple[str, ...] = (
    "solenoid",
    "terminal_studs",
    "pinion",
    "through_bolts",
    "brush_holder_cover",
)
"""Parts a returned motor can plausibly lack; housings, yoke and flange are always there."""


DENT_LIMITS: dict[str, tuple[float, float]] = {
    "x": (0.0, 1.0),
    "angle": (-math.pi, math.pi),
    "depth": (0.3 * _MM, 5.0 * _MM),
    "radius": (3.0 * _MM, 30.0 * _MM),
}
"""Limits of dent fields; additionally depth <= radius / 2."""


@dataclass
class MotorVariant:
    """Damage of a returned motor; the default is a pristine motor.

    ``missing``: names from MISSABLE_COMPONENTS (a missing solenoid takes its terminal
    studs with it, so ``terminal_studs`` must then be listed too).
    ``broken_flange_ears``: ear indices (see flange_ear_angles) whose outer part, from the
    bolt-hole centre outwards, has broken off.
    ``dents``: ``(x, angle, depth, radius)`` per dent in the yoke: ``x`` is the fraction of
    the yoke length from its commutator end (0) to its drive end (1), ``angle`` the
    direction around the +x axis from +y towards +z (rad; the solenoid is at +pi/2),
    ``depth`` the inward displacement at the dent centre (m) and ``radius`` its extent over
    the surface (m), with a smooth fall-off to zero.
    """

    missing: tuple[str, ...] = ()
    broken_flange_ears: tuple[int, ...] = ()
    dents: tuple[tuple[float, float, float, float], ...] = ()

    @property
    def is_pristine(self) -> bool:
        """True when nothing is missing, broken or dented."""
        return not (self.missing or self.broken_flange_ears or self.dents)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form."""
        return {
            "missing": list(self.missing),
            "broken_flange_ears": [int(i) for i in self.broken_flange_ears],
            "dents": [[float(v) for v in dent] for dent in self.dents],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MotorVariant:
        """Inverse of to_dict."""
        return cls(
            missing=tuple(str(m) for m in data.get("missing", ())),
            broken_flange_ears=tuple(int(i) for i in data.get("broken_flange_ears", ())),
            dents=tuple(tuple(float(v) for v in d) for d in data.get("dents", ())),
        )


def check_variant(variant: MotorVariant, params: dict[str, float]) -> None:
    """Raise ValueError when a variant cannot apply to a motor with these parameters."""
    for name in variant.missing:
        if name not in MISSABLE_COMPONENTS:
            raise ValueError(
                f"component {name!r} cannot be missing; missable: {MISSABLE_COMPONENTS}")
    if "solenoid" in variant.missing and "terminal_studs" not in variant.missing:
        raise ValueError("a missing solenoid implies missing terminal_studs")
    ears = int(params["flange_ear_count"])
    for index in variant.broken_flange_ears:
        if not 0 <= index < ears:
            raise ValueError(f"broken flange ear {index} out of range for {ears} ears")
    for dent in variant.dents:
        if len(dent) != 4:
            raise ValueError(f"dent {dent!r} must be (x, angle, depth, radius)")
        for key, value in zip(("x", "angle", "depth", "radius"), dent):
            low, high = DENT_LIMITS[key]
            if not low <= value <= high:
                raise ValueError(f"dent {key}={value!r} outside [{low}, {high}]")
        if dent[2] > dent[3] / 2:
            raise ValueError(f"dent depth {dent[2]!r} exceeds radius / 2")


@dataclass
class MotorSpec:
    """Everything that determines one motor: its seed, parameters and damage."""

    seed: int
    parameters: dict[str, float]
    variant: MotorVariant = field(default_factory=MotorVariant)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form."""
        return {
            "seed": int(self.seed),
            "parameters": {k: float(v) for k, v in self.parameters.items()},
            "variant": self.variant.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MotorSpec:
        """Inverse of to_dict; extra keys (e.g. of a manifest record) are ignored."""
        return cls(
            seed=int(data["seed"]),
            parameters={k: float(v) for k, v in data["parameters"].items()},
            variant=MotorVariant.from_dict(data.get("variant", {})),
        )


def sample_variant(rng: np.random.Generator, params: dict[str, float]) -> MotorVariant:
    """Draw at least one kind of damage: missing parts, broken ears and/or dents."""
    kinds = np.zeros(3, dtype=bool)
    while not kinds.any():
        kinds = rng.random(3) < 0.5
    missing: tuple[str, ...] = ()
    broken: tuple[int, ...] = ()
    dents: tuple[tuple[float, float, float, float], ...] = ()
    if kinds[0]:
        count = int(rng.integers(1, 3))
        picks = set(rng.choice(len(MISSABLE_COMPONENTS), size=count, replace=False).tolist())
        names = {MISSABLE_COMPONENTS[i] for i in picks}
        if "solenoid" in names:
            names.add("terminal_studs")
        missing = tuple(n for n in COMPONENTS if n in names)
    if kinds[1]:
        ears = int(params["flange_ear_count"])
        count = int(rng.integers(1, ears))
        broken = tuple(sorted(int(i) for i in rng.choice(ears, size=count, replace=False)))
    if kinds[2]:
        dent_list = []
        for _ in range(int(rng.integers(1, 4))):
            radius = float(rng.uniform(6 * _MM, 18 * _MM))
            depth = float(rng.uniform(0.8 * _MM, min(4 * _MM, 0.4 * radius)))
            dent_list.append((float(rng.uniform(0.15, 0.85)),
                              float(rng.uniform(-math.pi, math.pi)), depth, radius))
        dents = tuple(dent_list)
    return MotorVariant(missing=missing, broken_flange_ears=broken, dents=dents)


def sample_motor_spec(seed: int, variant_probability: float = 0.3) -> MotorSpec:
    """Deterministic motor for a seed; damaged with probability ``variant_probability``.

    Parameters are drawn first, so a seed gives the same pristine shape whatever the
    probability.
    """
    if not 0.0 <= variant_probability <= 1.0:
        raise ValueError(f"variant_probability must lie in [0, 1], got {variant_probability}")
    rng = np.random.default_rng(int(seed))
    params = sample_parameters(rng)
    damaged = rng.random() < variant_probability
    variant = sample_variant(rng, params) if damaged else MotorVariant()
    return MotorSpec(seed=int(seed), parameters=params, variant=variant)
