"""Motor parameters: their limits, the fixed shape ratios and the axial layout they imply.

Also the raw parameter draw, which already honours most relations by narrowing each limit;
rejection on the remaining relations lives in ``relations`` (which needs this module).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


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
