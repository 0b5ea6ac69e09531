"""Fixed relations between the parameters, their check and rejection sampling on them."""
from __future__ import annotations

import numpy as np

from ..families import Relation, check_values
from .parameters import (
    OVERALL_LENGTH_LIMITS, PARAMETERS, PINION_MODULE_LIMITS, _CAP_RATIO, _INTEGER_PARAMETERS,
    _Infeasible, _MM, _NUT_THICK, _draw_parameters, _nut_radius, overall_length,
)


_Relation = Relation  # the families' shared type (core.families.Relation)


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
    check_values(PARAMETERS, params, RELATIONS, lambda spec: spec.name in _INTEGER_PARAMETERS)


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
