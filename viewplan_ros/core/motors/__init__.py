"""Procedural automotive starter motors: the inspection objects of the data set (SPEC §8).

A motor is 9 components driven by 28 parameters. Limits and fixed relations between the
parameters keep every sample a plausible starter motor; returned (used) motors come as
variants with missing parts, broken flange ears or dented field housings.

The modules follow that order, each building on the ones before it: ``parameters`` (limits,
shape ratios, axial layout, raw draws), ``relations`` (fixed relations, checking, rejection
sampling), ``variants`` (components, damage, the per-seed spec), ``geometry`` (component
meshes, frames, probe points) and ``files`` (seeded motors and motor sets on disk).
"""
from __future__ import annotations

from .files import generate_motor, motor_seed, write_motor_set
from .geometry import (
    build_component_meshes, build_motor_mesh, flange_ear_angles, probe_points, through_bolt_angles,
)
from .parameters import (
    OVERALL_LENGTH_LIMITS, PARAMETERS, PINION_MODULE_LIMITS, ParameterSpec, layout, overall_length,
)
from .relations import RELATIONS, check_parameters, sample_parameters
from .variants import (
    COMPONENTS, DENT_LIMITS, MISSABLE_COMPONENTS, MotorSpec, MotorVariant, check_variant,
    sample_motor_spec, sample_variant,
)

__all__ = [
    "COMPONENTS", "DENT_LIMITS", "MISSABLE_COMPONENTS", "OVERALL_LENGTH_LIMITS", "PARAMETERS",
    "PINION_MODULE_LIMITS", "RELATIONS", "MotorSpec", "MotorVariant", "ParameterSpec",
    "build_component_meshes", "build_motor_mesh", "check_parameters", "check_variant",
    "flange_ear_angles", "generate_motor", "layout", "motor_seed", "overall_length", "probe_points",
    "sample_motor_spec", "sample_parameters", "sample_variant", "through_bolt_angles",
    "write_motor_set",
]
