"""Seeded parts as meshes, and part sets written to disk with a manifest."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from ..families import write_object_set
from .geometry import build_part_mesh
from .variants import PartSpec, sample_part_spec

# Spawn-key tag that keeps part seeds apart from motor seeds of the same set seed and index.
_PART_STREAM = 0x70617274  # "part"


def generate_part(seed: int, variant_probability: float = 0.3, kind: str | None = None
                  ) -> tuple[trimesh.Trimesh, PartSpec]:
    """Sample a part for a seed (its kind drawn from the seed unless forced) and build it."""
    spec = sample_part_spec(seed, variant_probability, kind)
    return build_part_mesh(spec), spec


def part_seed(seed: int, index: int) -> int:
    """Per-part seed of a set: independent of the set size, so sets extend stably, and of
    the motor seeds (``motors.motor_seed``) of the same set seed and index."""
    child = np.random.SeedSequence(int(seed), spawn_key=(_PART_STREAM, int(index)))
    return int(child.generate_state(1, dtype=np.uint32)[0])


def write_part_set(out_dir: str | Path, count: int, seed: int, kind: str | None = None,
                   variant_probability: float = 0.3, progress: bool = True,
                   overwrite: bool = False) -> Path:
    """Write ``part_XXXX.stl`` (binary) and ``manifest.json``; return the manifest path.

    The manifest is a JSON list of records (file, seed, kind, parameters, variant,
    triangle_count, extents, watertight); PartSpec.from_dict accepts a record.
    """
    def build(index: int):
        mesh, spec = generate_part(part_seed(seed, index), variant_probability, kind)
        return mesh, spec.to_dict()

    return write_object_set(out_dir, count, "part", build, progress, overwrite)
