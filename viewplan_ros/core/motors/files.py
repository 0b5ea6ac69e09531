"""Seeded motors as meshes, and motor sets written to disk with a manifest."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import trimesh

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
