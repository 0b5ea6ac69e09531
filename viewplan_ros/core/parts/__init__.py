"""Procedural mechanical parts: the second object family, beside the starter motors.

Six kinds a remanufacturer sees on returns: bent-sheet brackets (gussets, slots, holes),
pump / gear housings (chambers, port bosses, bolt holes, mounting ears), flanges (hub,
raised face, hole circle), spur gears (involute teeth, bore, keyway, hub, web), stepped
shafts (keyway, chamfers, relief grooves) and cast covers (ribs, rim lugs, boss). Each kind
has its own table of named parameters with limits and its own named relations, checked on
every draw; returns come as damage variants (broken corners, teeth, ears and lugs, missing
bosses, ribs and gussets, chips, wear, torn holes, gouges, a bent upright).

Built like ``motors``, by subject: ``parameters`` (limits, layouts, raw draws),
``relations`` (fixed relations, checking, rejection sampling), ``variants`` (damage, the
per-seed spec), ``geometry`` (manifold CSG, damage sites) and ``files`` (seeded parts and
part sets on disk).
"""
from __future__ import annotations

from .files import generate_part, part_seed, write_part_set
from .geometry import BUILDERS, build_part_mesh, build_part_solid, damage_sites
from .parameters import (
    KINDS, PARAMETERS, SIZE_LIMITS, ParameterSpec, draw_parameters, part_extents,
)
from .relations import RELATIONS, check_parameters, sample_parameters
from .variants import (
    DAMAGES, Damage, DamageSpec, PartSpec, PartVariant, check_variant, sample_part_spec,
    sample_variant,
)

__all__ = [
    "BUILDERS", "DAMAGES", "KINDS", "PARAMETERS", "RELATIONS", "SIZE_LIMITS", "Damage",
    "DamageSpec", "ParameterSpec", "PartSpec", "PartVariant", "build_part_mesh",
    "build_part_solid", "check_parameters", "check_variant", "damage_sites", "draw_parameters",
    "generate_part", "part_extents", "part_seed", "sample_parameters", "sample_part_spec",
    "sample_variant", "write_part_set",
]
