"""Procedural automotive starter motors: the inspection objects of the data set (SPEC §8).

A motor is 9 components driven by 28 parameters. Limits and fixed relations between the
parameters keep every sample a plausible starter motor; returned (used) motors come as
variants with missing parts, broken flange ears or dented field housings.

Geometry is built in metres. The motor axis is +x: the commutator end (brush holder cover)
points to -x, the drive end (pinion) to +x, the solenoid sits on top (+z). Component meshes
are given in the *assembly frame* (x = 0 at the joint of yoke and drive-end housing); the
merged motor mesh is moved so that its bounding-box centre is the origin.
"""
from __future__ import annotations

import json
import math
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import trimesh
from manifold3d import CrossSection, Manifold, OpType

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


@dataclass(frozen=True)
class ParameterSpec:
    """One shape parameter with its sampling limits (metres, radians or a count)."""

    name: str
    low: float
    high: float
    unit: str
    description: str


_MM = 1e-3

PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("yoke_diameter", 0.070, 0.100, "m", "outer diameter of the field housing"),
    ParameterSpec("yoke_length", 0.070, 0.130, "m", "axial length of the field housing"),
    ParameterSpec("drive_housing_diameter", 0.074, 0.114, "m",
                  "outer diameter of the drive-end housing body"),
    ParameterSpec("drive_housing_length", 0.025, 0.050, "m",
                  "axial length of the drive-end housing body (to the flange front)"),
    ParameterSpec("nose_diameter", 0.040, 0.070, "m",
                  "outer diameter of the housing nose that carries the pinion"),
    ParameterSpec("nose_length", 0.010, 0.040, "m", "axial length of the nose"),
    ParameterSpec("pinion_tip_diameter", 0.022, 0.050, "m", "tip diameter of the pinion gear"),
    ParameterSpec("pinion_length", 0.012, 0.025, "m", "face width of the pinion"),
    ParameterSpec("pinion_teeth", 9, 13, "count", "number of pinion teeth"),
    ParameterSpec("solenoid_diameter", 0.030, 0.055, "m", "outer diameter of the solenoid"),
    ParameterSpec("solenoid_length", 0.060, 0.110, "m",
                  "axial length of the solenoid including its end cap"),
    ParameterSpec("solenoid_gap", 0.002, 0.015, "m",
                  "axial gap between the solenoid front and the flange"),
    ParameterSpec("solenoid_cap_length", 0.008, 0.020, "m",
                  "length of the insulating end cap that carries the terminal studs"),
    ParameterSpec("terminal_stud_diameter", 0.005, 0.010, "m", "thread diameter of the studs"),
    ParameterSpec("terminal_stud_length", 0.010, 0.025, "m",
                  "length the studs stand off the solenoid cap"),
    ParameterSpec("terminal_stud_spacing", 0.010, 0.035, "m", "centre distance of the 2 studs"),
    ParameterSpec("end_cap_diameter", 0.058, 0.096, "m",
                  "outer diameter of the commutator end cap"),
    ParameterSpec("end_cap_length", 0.012, 0.030, "m", "axial length of the commutator end cap"),
    ParameterSpec("brush_cover_diameter", 0.025, 0.060, "m",
                  "diameter of the brush holder cover on the end cap"),
    ParameterSpec("brush_cover_length", 0.005, 0.020, "m",
                  "axial length of the brush holder cover"),
    ParameterSpec("flange_thickness", 0.006, 0.014, "m", "thickness of the mounting flange"),
    ParameterSpec("flange_hub_diameter", 0.078, 0.145, "m",
                  "diameter of the round flange plate around the housing"),
    ParameterSpec("flange_bolt_circle_diameter", 0.085, 0.190, "m",
                  "diameter of the circle through the bolt-hole centres"),
    ParameterSpec("flange_ear_width", 0.014, 0.030, "m", "width of one flange ear"),
    ParameterSpec("flange_bolt_hole_diameter", 0.008, 0.014, "m", "diameter of the bolt holes"),
    ParameterSpec("flange_ear_count", 2, 3, "count", "number of flange ears (bolt holes)"),
    ParameterSpec("through_bolt_diameter", 0.005, 0.008, "m", "diameter of the 2 through bolts"),
    ParameterSpec("through_bolt_spread", 1.75, 2.80, "rad",
                  "angle between the 2 through bolts (centred on the underside)"),
)
"""The 28 parameters and their limits."""

_SPECS: dict[str, ParameterSpec] = {p.name: p for p in PARAMETERS}
_INTEGER_PARAMETERS = ("pinion_teeth", "flange_ear_count")

OVERALL_LENGTH_LIMITS: tuple[float, float] = (0.150, 0.250)
PINION_MODULE_LIMITS: tuple[float, float] = (1.75 * _MM, 3.25 * _MM)

# Fixed shape ratios (not parameters): nut across flats / stud diameter, bolt head etc.
_NUT_FLATS = 1.7
_NUT_THICK = 0.8
_HEAD_FLATS = 1.6
_HEAD_THICK = 0.7
_CAP_RATIO = 0.85           # solenoid end-cap diameter / solenoid diameter
_SOLENOID_SINK = 0.1        # fraction of the solenoid radius sunk into the drive housing
_BOLT_OUT = 0.3             # through-bolt axis sits this many bolt diameters outside the yoke
_OVERLAP = 1 * _MM          # overlap of mating parts so the union never meets coplanar faces
_YOKE_SECTIONS = 128
_YOKE_RING_STEP = 2.5 * _MM
_ROUND_SEGMENTS = 96


def _nut_radius(stud_diameter: float) -> float:
    """Circumradius of a terminal nut: the corners set how close studs may sit."""
    return 0.5 * _NUT_FLATS * stud_diameter / math.cos(math.pi / 6)


def overall_length(params: dict[str, float]) -> float:
    """Axial length of the motor from the rearmost point to the pinion tip (m)."""
    lay = layout(params)
    return lay["pinion_front"] - lay["rear"]


def layout(params: dict[str, float]) -> dict[str, float]:
    """Axial stations (x, assembly frame) and radii that every component builder shares."""
    p = params
    r_y = p["yoke_diameter"] / 2
    r_dh = p["drive_housing_diameter"] / 2
    r_s = p["solenoid_diameter"] / 2
    d_b = p["through_bolt_diameter"]
    ec_rear = -p["yoke_length"] - p["end_cap_length"]
    cover_rear = ec_rear - p["brush_cover_length"]
    flange_rear = p["drive_housing_length"] - p["flange_thickness"]
    nose_front = p["drive_housing_length"] + p["nose_length"]
    sol_front = flange_rear - p["solenoid_gap"]
    sol_rear = sol_front - p["solenoid_length"]
    stud_tip = sol_rear - p["terminal_stud_length"]
    lug_rear = ec_rear + 1.5 * _MM
    head_rear = lug_rear - _HEAD_THICK * d_b
    return {
        "yoke_rear": -p["yoke_length"],
        "end_cap_rear": ec_rear,
        "cover_rear": cover_rear,
        "flange_rear": flange_rear,
        "housing_front": p["drive_housing_length"],
        "nose_front": nose_front,
        "pinion_front": nose_front + p["pinion_length"],
        "solenoid_front": sol_front,
        "solenoid_rear": sol_rear,
        "solenoid_height": r_dh + (1 - _SOLENOID_SINK) * r_s,
        "stud_tip": stud_tip,
        "lug_rear": lug_rear,
        "bolt_head_rear": head_rear,
        "bolt_front": flange_rear - 3 * _MM,
        "bolt_radius": r_y + _BOLT_OUT * d_b,
        "rear": min(cover_rear, stud_tip, head_rear),
    }


@dataclass(frozen=True)
class _Relation:
    name: str
    text: str
    holds: Callable[[dict[str, float]], bool]


def _module(p: dict[str, float]) -> float:
    return p["pinion_tip_diameter"] / (p["pinion_teeth"] + 2)


RELATIONS: tuple[_Relation, ...] = (
    _Relation("housing_over_yoke",
              "yoke_diameter + 4 mm <= drive_housing_diameter <= yoke_diameter + 14 mm",
              lambda p: p["yoke_diameter"] + 4 * _MM <= p["drive_housing_diameter"]
              <= p["yoke_diameter"] + 14 * _MM),
    _Relation("flange_fits_housing",
              "flange_thickness <= drive_housing_length - 11 mm",
              lambda p: p["flange_thickness"] <= p["drive_housing_length"] - 11 * _MM),
    _Relation("nose_inside_housing",
              "nose_diameter <= 0.8 * drive_housing_diameter",
              lambda p: p["nose_diameter"] <= 0.8 * p["drive_housing_diameter"]),
    _Relation("pinion_inside_nose",
              "pinion_tip_diameter <= nose_diameter - 6 mm",
              lambda p: p["pinion_tip_diameter"] <= p["nose_diameter"] - 6 * _MM),
    _Relation("pinion_module",
              "1.75 mm <= pinion_tip_diameter / (pinion_teeth + 2) <= 3.25 mm",
              lambda p: PINION_MODULE_LIMITS[0] <= _module(p) <= PINION_MODULE_LIMITS[1]),
    _Relation("solenoid_narrower_than_yoke",
              "solenoid_diameter <= 0.65 * yoke_diameter",
              lambda p: p["solenoid_diameter"] <= 0.65 * p["yoke_diameter"]),
    _Relation("solenoid_within_motor",
              "solenoid_length <= yoke_length + drive_housing_length - flange_thickness"
              " - solenoid_gap (no overhang past the yoke's rear)",
              lambda p: p["solenoid_length"] <= p["yoke_length"] + p["drive_housing_length"]
              - p["flange_thickness"] - p["solenoid_gap"]),
    _Relation("solenoid_not_stubby",
              "solenoid_length >= 0.45 * (yoke_length + drive_housing_length)",
              lambda p: p["solenoid_length"]
              >= 0.45 * (p["yoke_length"] + p["drive_housing_length"])),
    _Relation("solenoid_cap_short",
              "solenoid_cap_length <= 0.25 * solenoid_length",
              lambda p: p["solenoid_cap_length"] <= 0.25 * p["solenoid_length"]),
    _Relation("studs_on_cap",
              "terminal_stud_spacing / 2 + nut radius (0.98 * terminal_stud_diameter)"
              " <= 0.85 * solenoid_diameter / 2 - 1 mm",
              lambda p: p["terminal_stud_spacing"] / 2 + _nut_radius(p["terminal_stud_diameter"])
              <= _CAP_RATIO * p["solenoid_diameter"] / 2 - 1 * _MM),
    _Relation("stud_nuts_apart",
              "terminal_stud_spacing >= 2 * nut radius + 1 mm",
              lambda p: p["terminal_stud_spacing"]
              >= 2 * _nut_radius(p["terminal_stud_diameter"]) + 1 * _MM),
    _Relation("studs_longer_than_nuts",
              "terminal_stud_length >= 0.8 * terminal_stud_diameter + 2 mm",
              lambda p: p["terminal_stud_length"]
              >= _NUT_THICK * p["terminal_stud_diameter"] + 2 * _MM),
    _Relation("end_cap_under_yoke",
              "0.85 * yoke_diameter <= end_cap_diameter <= yoke_diameter - 4 mm",
              lambda p: 0.85 * p["yoke_diameter"] <= p["end_cap_diameter"]
              <= p["yoke_diameter"] - 4 * _MM),
    _Relation("brush_cover_on_end_cap",
              "brush_cover_diameter <= end_cap_diameter - 16 mm",
              lambda p: p["brush_cover_diameter"] <= p["end_cap_diameter"] - 16 * _MM),
    _Relation("flange_hub_around_housing",
              "drive_housing_diameter + 4 mm <= flange_hub_diameter"
              " <= drive_housing_diameter + 30 mm",
              lambda p: p["drive_housing_diameter"] + 4 * _MM <= p["flange_hub_diameter"]
              <= p["drive_housing_diameter"] + 30 * _MM),
    _Relation("bolt_circle_on_ears",
              "flange_hub_diameter + 4 mm <= flange_bolt_circle_diameter"
              " <= flange_hub_diameter + 50 mm (bolt circle lies on the ears, inside the flange)",
              lambda p: p["flange_hub_diameter"] + 4 * _MM <= p["flange_bolt_circle_diameter"]
              <= p["flange_hub_diameter"] + 50 * _MM),
    _Relation("bolt_holes_clear_housing",
              "flange_bolt_circle_diameter - flange_bolt_hole_diameter"
              " >= drive_housing_diameter + 4 mm",
              lambda p: p["flange_bolt_circle_diameter"] - p["flange_bolt_hole_diameter"]
              >= p["drive_housing_diameter"] + 4 * _MM),
    _Relation("bolt_hole_in_ear",
              "flange_bolt_hole_diameter <= flange_ear_width - 6 mm",
              lambda p: p["flange_bolt_hole_diameter"] <= p["flange_ear_width"] - 6 * _MM),
    _Relation("overall_length",
              "150 mm <= overall length (rearmost point to pinion tip) <= 250 mm",
              lambda p: OVERALL_LENGTH_LIMITS[0] <= overall_length(p)
              <= OVERALL_LENGTH_LIMITS[1]),
)
"""Fixed relations every motor satisfies (checked by check_parameters, kept by sampling)."""


def check_parameters(params: dict[str, float]) -> None:
    """Raise ValueError naming the first missing parameter, violated limit or relation."""
    names = set(_SPECS)
    missing = sorted(names - set(params))
    if missing:
        raise ValueError(f"missing parameters: {', '.join(missing)}")
    unknown = sorted(set(params) - names)
    if unknown:
        raise ValueError(f"unknown parameters: {', '.join(unknown)}")
    for spec in PARAMETERS:
        value = float(params[spec.name])
        if not math.isfinite(value) or not spec.low <= value <= spec.high:
            raise ValueError(
                f"parameter {spec.name}={value!r} outside its limits "
                f"[{spec.low}, {spec.high}] {spec.unit}")
        if spec.name in _INTEGER_PARAMETERS and value != round(value):
            raise ValueError(f"parameter {spec.name}={value!r} must be a whole number")
    for relation in RELATIONS:
        if not relation.holds(params):
            raise ValueError(f"relation {relation.name} violated: {relation.text}")


# ---------------------------------------------------------------- variants and specs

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


# ---------------------------------------------------------------- sampling


class _Infeasible(Exception):
    """Earlier draws left no room for a parameter; the sample is redrawn."""


def _uniform(rng: np.random.Generator, name: str, low: float = -math.inf,
             high: float = math.inf) -> float:
    """Uniform draw inside the parameter limits narrowed by relation bounds."""
    spec = _SPECS[name]
    lo, hi = max(spec.low, low), min(spec.high, high)
    if lo > hi:
        raise _Infeasible(name)
    return float(rng.uniform(lo, hi))


def _draw_parameters(rng: np.random.Generator) -> dict[str, float]:
    """One draw in dependency order so most relations hold by construction."""
    p: dict[str, float] = {}
    p["yoke_diameter"] = _uniform(rng, "yoke_diameter")
    p["yoke_length"] = _uniform(rng, "yoke_length")
    d_y = p["yoke_diameter"]
    p["drive_housing_diameter"] = _uniform(rng, "drive_housing_diameter",
                                           d_y + 4 * _MM, d_y + 14 * _MM)
    p["drive_housing_length"] = _uniform(rng, "drive_housing_length")
    p["flange_thickness"] = _uniform(rng, "flange_thickness",
                                     high=p["drive_housing_length"] - 11 * _MM)
    p["nose_diameter"] = _uniform(rng, "nose_diameter", high=0.8 * p["drive_housing_diameter"])
    p["nose_length"] = _uniform(rng, "nose_length")
    teeth = int(rng.integers(9, 14))
    p["pinion_teeth"] = float(teeth)
    p["pinion_tip_diameter"] = _uniform(
        rng, "pinion_tip_diameter", PINION_MODULE_LIMITS[0] * (teeth + 2),
        min(p["nose_diameter"] - 6 * _MM, PINION_MODULE_LIMITS[1] * (teeth + 2)))
    p["pinion_length"] = _uniform(rng, "pinion_length")
    p["solenoid_diameter"] = _uniform(rng, "solenoid_diameter", high=0.65 * d_y)
    p["solenoid_gap"] = _uniform(rng, "solenoid_gap")
    span = p["yoke_length"] + p["drive_housing_length"]
    p["solenoid_length"] = _uniform(
        rng, "solenoid_length", 0.45 * span,
        span - p["flange_thickness"] - p["solenoid_gap"])
    p["solenoid_cap_length"] = _uniform(rng, "solenoid_cap_length",
                                        high=0.25 * p["solenoid_length"])
    cap_r = _CAP_RATIO * p["solenoid_diameter"] / 2
    # studs fit iff 4 * nut radius + 3 mm <= 2 * cap radius
    nut_per_d = _nut_radius(1.0)
    p["terminal_stud_diameter"] = _uniform(rng, "terminal_stud_diameter",
                                           high=(2 * cap_r - 3 * _MM) / (4 * nut_per_d))
    r_n = _nut_radius(p["terminal_stud_diameter"])
    p["terminal_stud_length"] = _uniform(
        rng, "terminal_stud_length", _NUT_THICK * p["terminal_stud_diameter"] + 2 * _MM)
    p["terminal_stud_spacing"] = _uniform(rng, "terminal_stud_spacing", 2 * r_n + 1 * _MM,
                                          2 * (cap_r - 1 * _MM - r_n))
    p["end_cap_diameter"] = _uniform(rng, "end_cap_diameter", 0.85 * d_y, d_y - 4 * _MM)
    p["end_cap_length"] = _uniform(rng, "end_cap_length")
    p["brush_cover_diameter"] = _uniform(rng, "brush_cover_diameter",
                                         high=p["end_cap_diameter"] - 16 * _MM)
    p["brush_cover_length"] = _uniform(rng, "brush_cover_length")
    d_dh = p["drive_housing_diameter"]
    p["flange_hub_diameter"] = _uniform(rng, "flange_hub_diameter", d_dh + 4 * _MM,
                                        d_dh + 30 * _MM)
    p["flange_ear_count"] = float(rng.integers(2, 4))
    p["flange_ear_width"] = _uniform(rng, "flange_ear_width")
    p["flange_bolt_hole_diameter"] = _uniform(rng, "flange_bolt_hole_diameter",
                                              high=p["flange_ear_width"] - 6 * _MM)
    p["flange_bolt_circle_diameter"] = _uniform(
        rng, "flange_bolt_circle_diameter",
        max(p["flange_hub_diameter"] + 4 * _MM,
            d_dh + 4 * _MM + p["flange_bolt_hole_diameter"]),
        p["flange_hub_diameter"] + 50 * _MM)
    p["through_bolt_diameter"] = _uniform(rng, "through_bolt_diameter")
    p["through_bolt_spread"] = _uniform(rng, "through_bolt_spread")
    return {spec.name: p[spec.name] for spec in PARAMETERS}


def sample_parameters(rng: np.random.Generator, max_tries: int = 1000) -> dict[str, float]:
    """Draw parameters that satisfy every limit and relation (rejection on the rest)."""
    for _ in range(max_tries):
        try:
            params = _draw_parameters(rng)
            check_parameters(params)
        except (_Infeasible, ValueError):
            continue
        return params
    raise RuntimeError(f"no valid motor parameters in {max_tries} draws")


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


# ---------------------------------------------------------------- geometry helpers

# Builders work in a frame with the motor axis along z and the solenoid towards +y (manifold's
# extrude/revolve axis); _TO_MOTOR maps it to the output frame (axis +x, solenoid +z). It is a
# cyclic permutation, so it keeps triangle orientation.
_TO_MOTOR = np.array([[0.0, 0.0, 1.0, 0.0],
                      [1.0, 0.0, 0.0, 0.0],
                      [0.0, 1.0, 0.0, 0.0],
                      [0.0, 0.0, 0.0, 1.0]])


def _to_trimesh(solid: Manifold) -> trimesh.Trimesh:
    """Manifold in the build frame -> trimesh in the motor frame."""
    mesh = solid.to_mesh64()
    verts = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    faces = np.asarray(mesh.tri_verts, dtype=np.int64)
    out = trimesh.Trimesh(vertices=verts, faces=faces, process=False)
    out.apply_transform(_TO_MOTOR)
    return out


def _revolve(profile: list[tuple[float, float]], segments: int = _ROUND_SEGMENTS) -> Manifold:
    """Solid of revolution of a (radius, axial) profile about the build z axis."""
    return CrossSection([profile]).revolve(segments)


def _prism(section: CrossSection, a0: float, a1: float) -> Manifold:
    """Extrude a cross-section between two axial stations."""
    return section.extrude(a1 - a0).translate((0.0, 0.0, a0))


def _polar(radius: float, angle: float) -> tuple[float, float]:
    return radius * math.cos(angle), radius * math.sin(angle)


def _rod(radius: float, at: tuple[float, float], a0: float, a1: float,
         segments: int = 24) -> Manifold:
    """Cylinder parallel to the motor axis."""
    return _prism(CrossSection.circle(radius, segments).translate(at), a0, a1)


def flange_ear_angles(ear_count: int) -> tuple[float, ...]:
    """Ear directions around +x from +y towards +z (rad), kept away from the solenoid."""
    if ear_count == 2:
        return (0.0, math.pi)
    if ear_count == 3:
        return (-math.pi / 2, math.pi / 6, 5 * math.pi / 6)
    raise ValueError(f"flange_ear_count must be 2 or 3, got {ear_count}")


def through_bolt_angles(spread: float) -> tuple[float, float]:
    """Through-bolt directions: symmetric about the underside (-z)."""
    return (-math.pi / 2 - spread / 2, -math.pi / 2 + spread / 2)


# ---------------------------------------------------------------- component builders


def _yoke(p: dict[str, float], dents: tuple[tuple[float, float, float, float], ...]
          ) -> trimesh.Trimesh:
    """Field housing: a finely ringed cylinder so dents can move its vertices."""
    r_y = p["yoke_diameter"] / 2
    a0, a1 = -p["yoke_length"], _OVERLAP
    rings = max(8, int(math.ceil((a1 - a0) / _YOKE_RING_STEP)))
    side = [(r_y, float(a)) for a in np.linspace(a0, a1, rings + 1)]
    mesh = trimesh.creation.revolve([(0.0, a0)] + side + [(0.0, a1)], sections=_YOKE_SECTIONS)
    verts = np.array(mesh.vertices)
    radius = np.hypot(verts[:, 0], verts[:, 1])
    on_side = radius > 0.5 * r_y
    theta = np.arctan2(verts[:, 1], verts[:, 0])
    for x_frac, angle, depth, dent_r in dents:
        centre = a0 + x_frac * p["yoke_length"]
        d_theta = np.angle(np.exp(1j * (theta - angle)))
        dist = np.hypot(verts[:, 2] - centre, r_y * d_theta)
        weight = np.clip(1.0 - (dist / dent_r) ** 2, 0.0, None) ** 2
        shrink = np.where(on_side, depth * weight, 0.0)
        scale = (radius - shrink) / np.where(radius > 0, radius, 1.0)
        verts[:, 0] *= scale
        verts[:, 1] *= scale
        radius = radius - shrink
    mesh = trimesh.Trimesh(vertices=verts, faces=mesh.faces, process=False)
    mesh.apply_transform(_TO_MOTOR)
    return mesh


def _drive_end_housing(p: dict[str, float]) -> trimesh.Trimesh:
    """Drive-end housing body with the nose that carries the pinion."""
    r_dh, r_n = p["drive_housing_diameter"] / 2, p["nose_diameter"] / 2
    l_dh, front = p["drive_housing_length"], p["drive_housing_length"] + p["nose_length"]
    c1, c2 = 1.5 * _MM, 1.0 * _MM
    profile = [(0.0, 0.0), (r_dh - c1, 0.0), (r_dh, c1), (r_dh, l_dh), (r_n, l_dh),
               (r_n, front - c2), (r_n - c2, front), (0.0, front)]
    return _to_trimesh(_revolve(profile, 128))


def _gear_section(tip_r: float, teeth: int) -> CrossSection:
    """Trapezoidal-tooth spur gear outline (module = tip diameter / (teeth + 2))."""
    module = 2 * tip_r / (teeth + 2)
    root_r = tip_r - 2.25 * module
    pitch = 2 * math.pi / teeth
    pts: list[tuple[float, float]] = []
    for k in range(teeth):
        c = k * pitch
        for r, off in ((root_r, -0.5), (root_r, -0.28), (tip_r, -0.13), (tip_r, 0.0),
                       (tip_r, 0.13), (root_r, 0.28)):
            pts.append(_polar(r, c + off * pitch))
    return CrossSection([pts])


def _pinion(p: dict[str, float], lay: dict[str, float]) -> trimesh.Trimesh:
    """Toothed pinion, sunk 2 mm into the nose it rides on."""
    section = _gear_section(p["pinion_tip_diameter"] / 2, int(p["pinion_teeth"]))
    return _to_trimesh(_prism(section, lay["nose_front"] - 2 * _MM, lay["pinion_front"]))


def _solenoid(p: dict[str, float], lay: dict[str, float]) -> trimesh.Trimesh:
    """Solenoid can with insulating end cap, on a saddle that joins it to the motor."""
    r_s, h = p["solenoid_diameter"] / 2, lay["solenoid_height"]
    rear, front = lay["solenoid_rear"], lay["solenoid_front"]
    body_rear = rear + p["solenoid_cap_length"]
    c = 1.0 * _MM
    can = _revolve([(0.0, body_rear), (r_s - c, body_rear), (r_s, body_rear + c),
                    (r_s, front - c), (r_s - c, front), (0.0, front)], 64)
    cap = _revolve([(0.0, rear), (_CAP_RATIO * r_s - c, rear), (_CAP_RATIO * r_s, rear + c),
                    (_CAP_RATIO * r_s, body_rear + _OVERLAP), (0.0, body_rear + _OVERLAP)],
                   64)
    solid = (can + cap).translate((0.0, h, 0.0))
    r_y = p["yoke_diameter"] / 2
    body = front - body_rear
    saddle = CrossSection.square((1.2 * r_s, h - 0.5 * r_y)).translate((-0.6 * r_s, 0.5 * r_y))
    solid = solid + _prism(saddle, body_rear + 0.1 * body, front - 0.1 * body)
    return _to_trimesh(solid)


def _terminal_studs(p: dict[str, float], lay: dict[str, float]) -> trimesh.Trimesh:
    """Two threaded studs with hex nuts standing off the solenoid end cap towards -x."""
    d = p["terminal_stud_diameter"]
    rear, h = lay["solenoid_rear"], lay["solenoid_height"]
    parts = []
    for side in (-1.0, 1.0):
        at = (side * p["terminal_stud_spacing"] / 2, h)
        parts.append(_rod(d / 2, at, lay["stud_tip"], rear + 2 * _MM, 20))
        nut = CrossSection.circle(_nut_radius(d), 6).rotate(30.0).translate(at)
        parts.append(_prism(nut, rear - _NUT_THICK * d, rear + _OVERLAP))
    return _to_trimesh(Manifold.batch_boolean(parts, OpType.Add))


def _commutator_end_cap(p: dict[str, float], lay: dict[str, float]) -> trimesh.Trimesh:
    """Rear bearing cap with lugs that take the through-bolt heads."""
    r_ec, rear = p["end_cap_diameter"] / 2, lay["end_cap_rear"]
    c = min(0.3 * p["end_cap_length"], 4 * _MM)
    front = lay["yoke_rear"] + _OVERLAP
    solid = _revolve([(0.0, rear), (r_ec - c, rear), (r_ec, rear + c), (r_ec, front),
                      (0.0, front)], 128)
    d_b = p["through_bolt_diameter"]
    for angle in through_bolt_angles(p["through_bolt_spread"]):
        solid = solid + _rod(d_b, _polar(lay["bolt_radius"], angle), lay["lug_rear"], front, 32)
    return _to_trimesh(solid)


def _mounting_flange(p: dict[str, float], lay: dict[str, float],
                     broken: tuple[int, ...]) -> trimesh.Trimesh:
    """Flange plate with bolt ears; a broken ear keeps only a stub with a jagged edge."""
    r_bc = p["flange_bolt_circle_diameter"] / 2
    width, hole_r = p["flange_ear_width"], p["flange_bolt_hole_diameter"] / 2
    section = CrossSection.circle(p["flange_hub_diameter"] / 2, 128)
    holes = []
    for index, angle in enumerate(flange_ear_angles(int(p["flange_ear_count"]))):
        ear = (CrossSection.square((r_bc, width)).translate((0.0, -width / 2))
               + CrossSection.circle(width / 2, 48).translate((r_bc, 0.0)))
        if index in broken:
            # fracture through the bolt hole (the weakest section), zig-zag across the ear
            ts = np.linspace(-width / 2 - _MM, width / 2 + _MM, 7)
            zig = [(r_bc + (0.8 * _MM if i % 2 else -0.8 * _MM), float(t))
                   for i, t in enumerate(ts)]
            keep = CrossSection([[(0.0, ts[0])] + zig + [(0.0, ts[-1])]])
            ear = ear ^ keep
        section = section + ear.rotate(math.degrees(angle))
        holes.append(CrossSection.circle(hole_r, 32).translate(_polar(r_bc, angle)))
    for hole in holes:
        section = section - hole
    return _to_trimesh(_prism(section, lay["flange_rear"], lay["housing_front"] + _OVERLAP))


def _through_bolts(p: dict[str, float], lay: dict[str, float]) -> trimesh.Trimesh:
    """Two long bolts along the yoke, half sunk in its grooves, hex heads at the rear."""
    d_b = p["through_bolt_diameter"]
    parts = []
    for angle in through_bolt_angles(p["through_bolt_spread"]):
        at = _polar(lay["bolt_radius"], angle)
        parts.append(_rod(d_b / 2, at, lay["lug_rear"] - 0.5 * _HEAD_THICK * d_b,
                          lay["bolt_front"], 24))
        head = CrossSection.circle(0.5 * _HEAD_FLATS * d_b / math.cos(math.pi / 6), 6)
        parts.append(_prism(head.translate(at), lay["bolt_head_rear"], lay["lug_rear"] + 0.5 * _MM))
    return _to_trimesh(Manifold.batch_boolean(parts, OpType.Add))


def _brush_holder_cover(p: dict[str, float], lay: dict[str, float]) -> trimesh.Trimesh:
    """Round cover over the brush holder / rear bearing on the end cap."""
    r, rear = p["brush_cover_diameter"] / 2, lay["cover_rear"]
    c = 1.5 * _MM
    front = lay["end_cap_rear"] + _OVERLAP
    return _to_trimesh(_revolve([(0.0, rear), (r - c, rear), (r, rear + c), (r, front),
                                 (0.0, front)], 96))


# ---------------------------------------------------------------- public builders


def build_component_meshes(spec: MotorSpec) -> dict[str, trimesh.Trimesh]:
    """Watertight mesh per present component, in the assembly frame (see module doc)."""
    p = spec.parameters
    check_parameters(p)
    check_variant(spec.variant, p)
    lay = layout(p)
    builders: dict[str, Callable[[], trimesh.Trimesh]] = {
        "yoke": lambda: _yoke(p, spec.variant.dents),
        "drive_end_housing": lambda: _drive_end_housing(p),
        "pinion": lambda: _pinion(p, lay),
        "solenoid": lambda: _solenoid(p, lay),
        "terminal_studs": lambda: _terminal_studs(p, lay),
        "commutator_end_cap": lambda: _commutator_end_cap(p, lay),
        "mounting_flange": lambda: _mounting_flange(p, lay, spec.variant.broken_flange_ears),
        "through_bolts": lambda: _through_bolts(p, lay),
        "brush_holder_cover": lambda: _brush_holder_cover(p, lay),
    }
    return {name: builders[name]() for name in COMPONENTS if name not in spec.variant.missing}


def probe_points(params: dict[str, float]) -> dict[str, np.ndarray]:
    """One point inside each pristine component and away from all others (assembly frame).

    Keys are the component names plus ``mounting_flange_ear_<i>`` for each ear (a point in
    the ear beyond its bolt hole). Useful to check that a part is present in a mesh.
    """
    lay = layout(params)
    r_y = params["yoke_diameter"] / 2
    h = lay["solenoid_height"]

    def pt(x: float, y: float, z: float) -> np.ndarray:
        return np.array([x, y, z], dtype=np.float64)

    bolt_angle = through_bolt_angles(params["through_bolt_spread"])[0]
    bolt_r = r_y + 0.5 * params["through_bolt_diameter"]
    sol_mid = 0.5 * (lay["solenoid_front"] + lay["solenoid_rear"] + params["solenoid_cap_length"])
    ec_r = 0.5 * (params["end_cap_diameter"] + params["brush_cover_diameter"]) / 2
    flange_x = 0.5 * (lay["flange_rear"] + lay["housing_front"])
    hub_r = params["flange_hub_diameter"] / 2
    points = {
        "yoke": pt(-0.5 * params["yoke_length"], 0.0, 0.0),
        "drive_end_housing": pt(0.5 * lay["flange_rear"], 0.0, 0.0),
        "pinion": pt(lay["pinion_front"] - 0.5 * params["pinion_length"], 0.0, 0.0),
        "solenoid": pt(sol_mid, 0.0, h),
        "terminal_studs": pt(lay["stud_tip"] + 0.5 * _MM, params["terminal_stud_spacing"] / 2,
                             h),
        "commutator_end_cap": pt(lay["end_cap_rear"] + 0.5 * params["end_cap_length"],
                                 *_polar(ec_r, math.pi / 2)),
        "mounting_flange": pt(flange_x, *_polar(0.5 * (hub_r + params["drive_housing_diameter"]
                                                       / 2), -math.pi / 2 + 0.3)),
        "through_bolts": pt(-0.5 * params["yoke_length"], *_polar(bolt_r, bolt_angle)),
        "brush_holder_cover": pt(lay["cover_rear"] + 0.5 * params["brush_cover_length"], 0.0,
                                 0.0),
    }
    r_bc = params["flange_bolt_circle_diameter"] / 2
    ear_r = r_bc + 0.5 * (params["flange_bolt_hole_diameter"] / 2
                          + params["flange_ear_width"] / 2)
    for i, angle in enumerate(flange_ear_angles(int(params["flange_ear_count"]))):
        points[f"mounting_flange_ear_{i}"] = pt(flange_x, *_polar(ear_r, angle))
    return points


def build_motor_mesh(spec: MotorSpec) -> trimesh.Trimesh:
    """All components merged into one watertight mesh, bounding-box centre at the origin.

    ``metadata["assembly_translation"]`` holds the shift applied to the assembly frame.
    """
    parts = list(build_component_meshes(spec).values())
    try:
        mesh = trimesh.boolean.union(parts, engine="manifold")
    except Exception as exc:  # manifold raises its own types; keep a usable mesh
        warnings.warn(f"motor {spec.seed}: union failed ({exc}); concatenating components",
                      RuntimeWarning, stacklevel=2)
        mesh = trimesh.util.concatenate(parts)
    shift = -mesh.bounds.mean(axis=0)
    mesh.apply_translation(shift)
    mesh.metadata["assembly_translation"] = shift.tolist()
    mesh.metadata["seed"] = int(spec.seed)
    return mesh


def generate_motor(seed: int, variant_probability: float = 0.3
                   ) -> tuple[trimesh.Trimesh, MotorSpec]:
    """Sample a motor for a seed and build its merged mesh."""
    spec = sample_motor_spec(seed, variant_probability)
    return build_motor_mesh(spec), spec


def motor_seed(seed: int, index: int) -> int:
    """Per-motor seed of a set: independent of the set size, so sets extend stably."""
    child = np.random.SeedSequence(int(seed), spawn_key=(int(index),))
    return int(child.generate_state(1, dtype=np.uint32)[0])


def write_motor_set(out_dir: str | Path, count: int, seed: int,
                    variant_probability: float = 0.3, progress: bool = True) -> Path:
    """Write ``motor_XXXX.stl`` (binary) and ``manifest.json``; return the manifest path.

    The manifest is a JSON list of records (file, seed, parameters, variant, components,
    triangle_count, extents, watertight); MotorSpec.from_dict accepts a record.
    """
    if int(count) != count or count < 1:
        raise ValueError(f"count must be a whole number >= 1, got {count!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    records = []
    for index in tqdm(range(int(count)), desc="motors", unit="motor", file=sys.stderr,
                      disable=not (progress and count > 1)):
        mesh, spec = generate_motor(motor_seed(seed, index), variant_probability)
        name = f"motor_{index:04d}.stl"
        mesh.export(out / name, file_type="stl")
        record = {"file": name, **spec.to_dict()}
        record["components"] = [c for c in COMPONENTS if c not in spec.variant.missing]
        record["triangle_count"] = int(len(mesh.faces))
        record["extents"] = [float(v) for v in mesh.extents]
        record["watertight"] = bool(mesh.is_watertight)
        records.append(record)
    manifest = out / "manifest.json"
    manifest.write_text(json.dumps(records, indent=2) + "\n", encoding="utf-8")
    return manifest
