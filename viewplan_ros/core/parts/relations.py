"""Fixed relations between each kind's parameters, their check and rejection sampling.

The relation type and the check are the families' shared ones (core.families), so both
families read alike and print alike.
"""
from __future__ import annotations

import math

import numpy as np

from ..families import Relation, check_values
from .parameters import (
    KINDS, PARAMETERS, SIZE_LIMITS, _COVER_CHAMFER, _LUG_OFFSET, _MARGIN, _MM, _Infeasible,
    bracket_layout, cover_layout, draw_parameters, gear_radii, housing_layout,
    lightening_hole_centres, part_extents, shaft_keyway, shaft_sections, is_integer,
)


def _min_spacing(points: np.ndarray) -> float:
    """Smallest distance between any two of a few points (bolt rings, lugs)."""
    if len(points) < 2:
        return math.inf
    d = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
    return float(d[np.triu_indices(len(points), 1)].min())


def _size(kind: str) -> Relation:
    return Relation("overall_size",
                    "60 mm <= largest extent of the pristine part <= 250 mm",
                    lambda p: SIZE_LIMITS[0] <= max(part_extents(kind, p)) <= SIZE_LIMITS[1])


def _bl(key: str):
    """A bracket layout value as a function of the parameters."""
    return lambda p: bracket_layout(p)[key]


def _diameters(p: dict[str, float]) -> list[float]:
    """Shaft section diameters from -x to +x (the last is the keyed drive end)."""
    return [2 * r for _, _, r in shaft_sections(p)]


RELATIONS: dict[str, tuple[Relation, ...]] = {
    "bracket": (
        Relation("bend_radius_to_thickness", "0.5 * thickness <= bend_radius <= 2.5 * thickness",
                 lambda p: 0.5 * p["thickness"] <= p["bend_radius"] <= 2.5 * p["thickness"]),
        Relation("gusset_like_sheet",
                 "0.5 * thickness <= gusset_thickness <= 1.5 * thickness",
                 lambda p: 0.5 * p["thickness"] <= p["gusset_thickness"]
                 <= 1.5 * p["thickness"]),
        Relation("gussets_leave_room",
                 "gusset_leg <= 0.6 * the shorter straight leg (base or upright)",
                 lambda p: p["gusset_leg"]
                 <= 0.6 * min(_bl("base_flat")(p), _bl("upright_flat")(p))),
        Relation("gussets_apart", "gusset_count * 3 * gusset_thickness <= width",
                 lambda p: p["gusset_count"] * 3 * p["gusset_thickness"] <= p["width"]),
        Relation("slots_across_width", "width / slot_count >= 2.5 * slot_width",
                 lambda p: p["width"] / p["slot_count"] >= 2.5 * p["slot_width"]),
        Relation("slot_longer_than_wide", "slot_length >= 1.2 * slot_width",
                 lambda p: p["slot_length"] >= 1.2 * p["slot_width"]),
        Relation("slots_on_base",
                 "the base beyond the bend and gussets (+ 2 mm) >= slot_length + 2 * slot_width",
                 lambda p: _bl("slot_room")(p) >= p["slot_length"] + 2 * p["slot_width"]),
        Relation("holes_across_width", "width / hole_count >= 2 * hole_diameter",
                 lambda p: p["width"] / p["hole_count"] >= 2 * p["hole_diameter"]),
        Relation("holes_on_upright",
                 "the upright beyond the bend and gussets (+ 2 mm) >= 2 * hole_diameter",
                 lambda p: _bl("hole_room")(p) >= 2 * p["hole_diameter"]),
        _size("bracket"),
    ),
    "housing": (
        Relation("obround_longer_than_wide", "an obround body (shape 1) is longer than wide",
                 lambda p: int(p["body_shape"]) == 0 or p["body_length"] >= p["body_width"]),
        Relation("chambers_in_body",
                 "0.4 * body_height <= pocket_depth <= body_height - 6 mm",
                 lambda p: 0.4 * p["body_height"] <= p["pocket_depth"]
                 <= p["body_height"] - 6 * _MM),
        Relation("body_holds_bolt_ring",
                 "the bolt ring around the chambers, plus a hole radius and outer_wall, lies "
                 "inside the body",
                 lambda p: 0.5 * p["body_width"] >= housing_layout(p)["ring_reach"]
                 and 0.5 * p["body_length"] >= housing_layout(p)["pocket_half_spacing"]
                 + housing_layout(p)["ring_reach"]),
        Relation("corners_clear_bolt_ring",
                 "corner_radius <= the bolt ring's reach (box)",
                 lambda p: int(p["body_shape"]) == 1
                 or p["corner_radius"] <= housing_layout(p)["ring_reach"]),
        Relation("bolt_holes_apart", "adjacent bolt holes >= 2.5 bolt_hole_diameter apart",
                 lambda p: _min_spacing(housing_layout(p)["bolts"])
                 >= 2.5 * p["bolt_hole_diameter"]),
        Relation("bosses_on_flat_sides",
                 "every boss lies on the straight part of its side, 1 mm from the rounding",
                 lambda p: all(abs(x) + 0.5 * p["boss_diameter"]
                               <= housing_layout(p)["flat"] - 1 * _MM
                               for x, _ in housing_layout(p)["bosses"])),
        Relation("bosses_within_height",
                 "bosses at mid-depth of the chambers stay 2 mm inside top and bottom",
                 lambda p: housing_layout(p)["boss_z"] + 0.5 * p["boss_diameter"]
                 <= p["body_height"] - _MARGIN
                 and housing_layout(p)["boss_z"] - 0.5 * p["boss_diameter"] >= _MARGIN),
        Relation("port_in_boss", "port_diameter <= boss_diameter - 6 mm",
                 lambda p: p["port_diameter"] <= p["boss_diameter"] - 6 * _MM),
        Relation("ear_hole_in_ear", "ear_hole_diameter <= ear_width - 6 mm",
                 lambda p: p["ear_hole_diameter"] <= p["ear_width"] - 6 * _MM),
        Relation("ear_hole_clear_of_body",
                 "ear_length >= (ear_width + ear_hole_diameter) / 2 + 2 mm",
                 lambda p: p["ear_length"]
                 >= 0.5 * (p["ear_width"] + p["ear_hole_diameter"]) + _MARGIN),
        Relation("ear_narrower_than_body", "ear_width <= 0.8 * body_width",
                 lambda p: p["ear_width"] <= 0.8 * p["body_width"]),
        Relation("ear_thinner_than_body", "ear_thickness <= 0.5 * body_height",
                 lambda p: p["ear_thickness"] <= 0.5 * p["body_height"]),
        _size("housing"),
    ),
    "flange": (
        Relation("hub_wall",
                 "(hub_diameter - bore_diameter) / 2 >= max(3 mm, 0.15 * bore_diameter)",
                 lambda p: 0.5 * (p["hub_diameter"] - p["bore_diameter"])
                 >= max(3 * _MM, 0.15 * p["bore_diameter"])),
        Relation("raised_face_around_bore", "raised_face_diameter >= bore_diameter + 10 mm",
                 lambda p: p["raised_face_diameter"] >= p["bore_diameter"] + 10 * _MM),
        Relation("raised_face_inside_holes",
                 "raised_face_diameter <= hole_circle_diameter - hole_diameter - 2 mm",
                 lambda p: p["raised_face_diameter"]
                 <= p["hole_circle_diameter"] - p["hole_diameter"] - _MARGIN),
        Relation("holes_clear_hub",
                 "(hole_circle_diameter - hub_diameter) / 2 >= 0.9 * hole_diameter (nut room)",
                 lambda p: 0.5 * (p["hole_circle_diameter"] - p["hub_diameter"])
                 >= 0.9 * p["hole_diameter"]),
        Relation("holes_clear_rim",
                 "(outer_diameter - hole_circle_diameter) / 2 >= 0.9 * hole_diameter",
                 lambda p: 0.5 * (p["outer_diameter"] - p["hole_circle_diameter"])
                 >= 0.9 * p["hole_diameter"]),
        Relation("hole_ligament",
                 "ligament between adjacent holes "
                 "(hole_circle_diameter * sin(pi / hole_count) - hole_diameter) "
                 ">= 1.5 * hole_diameter",
                 lambda p: p["hole_circle_diameter"] * math.sin(math.pi / p["hole_count"])
                 - p["hole_diameter"] >= 1.5 * p["hole_diameter"]),
        Relation("plate_carries_bolts", "thickness >= 0.6 * hole_diameter",
                 lambda p: p["thickness"] >= 0.6 * p["hole_diameter"]),
        Relation("hub_to_plate", "hub_height <= 2.5 * thickness",
                 lambda p: p["hub_height"] <= 2.5 * p["thickness"]),
        Relation("raised_face_low", "raised_face_height <= 0.25 * thickness",
                 lambda p: p["raised_face_height"] <= 0.25 * p["thickness"]),
        Relation("chamfer_fits", "chamfer <= 0.2 * thickness",
                 lambda p: p["chamfer"] <= 0.2 * p["thickness"]),
        _size("flange"),
    ),
    "gear": (
        Relation("face_width_to_module", "5 * module <= face_width <= 15 * module",
                 lambda p: 5 * p["module"] <= p["face_width"] <= 15 * p["module"]),
        Relation("teeth_clear_bore",
                 "root radius - 2 modules >= bore_diameter / 2 + keyway_depth "
                 "(tip radius > bore + keyway + 4.25 modules)",
                 lambda p: gear_radii(p)["rim_inner"]
                 >= 0.5 * p["bore_diameter"] + p["keyway_depth"]),
        Relation("keyway_width_to_bore", "0.2 * bore <= keyway_width <= 0.32 * bore",
                 lambda p: 0.2 * p["bore_diameter"] <= p["keyway_width"]
                 <= 0.32 * p["bore_diameter"]),
        Relation("keyway_depth_to_width", "0.3 * keyway_width <= keyway_depth <= 0.6 * width",
                 lambda p: 0.3 * p["keyway_width"] <= p["keyway_depth"]
                 <= 0.6 * p["keyway_width"]),
        Relation("hub_wall",
                 "(hub_diameter - bore_diameter) / 2 >= keyway_depth + max(3 mm, 0.2 * bore)",
                 lambda p: 0.5 * (p["hub_diameter"] - p["bore_diameter"])
                 >= p["keyway_depth"] + max(3 * _MM, 0.2 * p["bore_diameter"])),
        Relation("hub_inside_rim", "hub_diameter / 2 <= root radius - 2 modules",
                 lambda p: 0.5 * p["hub_diameter"] <= gear_radii(p)["rim_inner"]),
        Relation("hub_length_to_face", "hub_length <= face_width",
                 lambda p: p["hub_length"] <= p["face_width"]),
        Relation("recess_needs_web",
                 "web_recess = 0 or (root radius - 2 modules - hub radius) >= 5 mm",
                 lambda p: p["web_recess"] == 0.0 or gear_radii(p)["rim_inner"]
                 - 0.5 * p["hub_diameter"] >= 5 * _MM),
        Relation("lightening_count", "lightening_hole_count = 0 or >= 3",
                 lambda p: p["lightening_hole_count"] == 0 or p["lightening_hole_count"] >= 3),
        Relation("lightening_holes_in_web",
                 "no holes or lightening_hole_diameter <= web (rim - hub) - 4 mm",
                 lambda p: p["lightening_hole_count"] == 0 or p["lightening_hole_diameter"]
                 <= gear_radii(p)["rim_inner"] - 0.5 * p["hub_diameter"] - 2 * _MARGIN),
        Relation("lightening_holes_apart",
                 "no holes or their pitch on the hole circle >= 1.5 * diameter",
                 lambda p: p["lightening_hole_count"] == 0
                 or 2 * lightening_hole_centres(p)[0]
                 * math.sin(math.pi / p["lightening_hole_count"])
                 >= 1.5 * p["lightening_hole_diameter"]),
        _size("gear"),
    ),
    "shaft": (
        Relation("shaft_slender", "length >= 2.5 * diameter",
                 lambda p: p["length"] >= 2.5 * p["diameter"]),
        Relation("collar_short", "collar_length <= 0.25 * length",
                 lambda p: p["collar_length"] <= 0.25 * p["length"]),
        Relation("steps_long_enough",
                 "every section >= groove_width + 2 * chamfer + 3 mm long",
                 lambda p: min(x1 - x0 for x0, x1, _ in shaft_sections(p))
                 >= p["groove_width"] + 2 * p["chamfer"] + 3 * _MM),
        Relation("keyway_width_to_diameter",
                 "0.2 * drive-end diameter <= keyway_width <= 0.32 * drive-end diameter",
                 lambda p: 0.2 * _diameters(p)[-1] <= p["keyway_width"]
                 <= 0.32 * _diameters(p)[-1]),
        Relation("keyway_depth_to_diameter", "keyway_depth < 0.3 * drive-end diameter",
                 lambda p: p["keyway_depth"] < 0.3 * _diameters(p)[-1]),
        Relation("keyway_depth_to_width", "0.5 * keyway_width <= keyway_depth <= 0.7 * width",
                 lambda p: 0.5 * p["keyway_width"] <= p["keyway_depth"]
                 <= 0.7 * p["keyway_width"]),
        Relation("keyway_longer_than_wide", "keyway_length >= 1.5 * keyway_width",
                 lambda p: p["keyway_length"] >= 1.5 * p["keyway_width"]),
        Relation("keyway_on_drive_end",
                 "the keyway lies on the drive-end section, 2 mm clear of its relief groove",
                 lambda p: shaft_keyway(p)[0]
                 >= shaft_sections(p)[-1][0] + p["groove_width"] + _MARGIN),
        Relation("chamfer_to_ends", "chamfer <= 0.1 * the smaller end diameter",
                 lambda p: p["chamfer"] <= 0.1 * min(_diameters(p)[0], _diameters(p)[-1])),
        Relation("grooves_shallow", "groove_depth <= 0.06 * the smallest diameter",
                 lambda p: p["groove_depth"] <= 0.06 * min(_diameters(p))),
        _size("shaft"),
    ),
    "cover": (
        Relation("width_not_over_length", "width <= length",
                 lambda p: p["width"] <= p["length"]),
        Relation("wall_to_height", "wall <= 0.3 * height",
                 lambda p: p["wall"] <= 0.3 * p["height"]),
        Relation("corner_radius_fits", "wall + 1 mm <= corner_radius <= 0.4 * width",
                 lambda p: p["wall"] + 1 * _MM <= p["corner_radius"] <= 0.4 * p["width"]),
        Relation("rim_to_height", "rim_thickness <= 0.5 * height",
                 lambda p: p["rim_thickness"] <= 0.5 * p["height"]),
        Relation("lug_holes_clear_wall",
                 "lug holes stay 1.5 mm clear of the shell wall "
                 "(rim_width - 0.1 * lug_hole_diameter >= 1.5 mm)",
                 lambda p: p["rim_width"] - (0.5 - _LUG_OFFSET) * p["lug_hole_diameter"]
                 >= 1.5 * _MM),
        Relation("lugs_apart", "adjacent lugs >= 3 lug_hole_diameter apart",
                 lambda p: _min_spacing(cover_layout(p)["lugs"]) >= 3 * p["lug_hole_diameter"]),
        Relation("ribs_like_wall", "0.5 * wall <= rib_thickness <= 1.2 * wall",
                 lambda p: 0.5 * p["wall"] <= p["rib_thickness"] <= 1.2 * p["wall"]),
        Relation("ribs_apart", "rib pitch >= max(3 * rib_thickness, 8 mm)",
                 lambda p: cover_layout(p)["rib_pitch"]
                 >= max(3 * p["rib_thickness"], 8 * _MM) - 1e-12),
        Relation("rib_height_to_height", "rib_height <= height",
                 lambda p: p["rib_height"] <= p["height"]),
        Relation("boss_on_top",
                 "boss_diameter <= 0.7 * min(width / 2 - top chamfer, length / 2 - corner_radius)",
                 lambda p: p["boss_diameter"] <= 0.7 * min(
                     0.5 * p["width"] - _COVER_CHAMFER * p["wall"],
                     0.5 * p["length"] - p["corner_radius"])),
        _size("cover"),
    ),
}
"""Fixed relations per kind (checked by check_parameters, kept by sampling)."""


def check_parameters(kind: str, params: dict[str, float]) -> None:
    """Raise ValueError naming the unknown kind, first missing parameter, violated limit or
    relation."""
    if kind not in PARAMETERS:
        raise ValueError(f"unknown part kind {kind!r}; choose one of {KINDS}")
    check_values(PARAMETERS[kind], params, RELATIONS[kind], is_integer, label=kind)


def sample_parameters(kind: str, rng: np.random.Generator, max_tries: int = 1000
                      ) -> dict[str, float]:
    """Draw a kind's parameters that satisfy every limit and relation (rejection on the rest)."""
    if kind not in PARAMETERS:
        raise ValueError(f"unknown part kind {kind!r}; choose one of {KINDS}")
    for _ in range(max_tries):
        try:
            params = draw_parameters(kind, rng)
            check_parameters(kind, params)
        except (_Infeasible, ValueError):
            continue
        return params
    raise RuntimeError(f"no valid {kind} parameters in {max_tries} draws")
