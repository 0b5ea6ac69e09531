"""Seeded motors as meshes, and motor sets written to disk with a manifest."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from ..families import write_object_set
from .geometry import build_motor_mesh
from .variants import COMPONENTS, MotorSpec, sample_motor_spec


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
                    variant_probability: float = 0.3, progress: bool = True,
                    overwrite: bool = False) -> Path:
    """Write ``motor_XXXX.stl`` (binary) and ``manifest.json``; return the manifest path.

    The manifest is a JSON list of records (file, seed, parameters, variant, components,
    triangle_count, extents, watertight); MotorSpec.from_dict accepts a record.
    """
    def build(index: int):
        mesh, spec = generate_motor(motor_seed(seed, index), variant_probability)
        components = [c for c in COMPONENTS if c not in spec.variant.missing]
        return mesh, {**spec.to_dict(), "components": components}

    return write_object_set(out_dir, count, "motor", build, progress, overwrite)
