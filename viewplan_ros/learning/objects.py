"""Object sets for learning: generated motors split by seed into train / val / test, plus
mesh files. Each object's scanner and ground truth are built once per process and cached."""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import trimesh

from ..core.coverage import CoverageConfig, GroundTruth
from ..core.mesh_io import load_mesh
from ..core.motors import generate_motor, motor_seed
from ..core.scanner import Scanner
from ..core.sensor import SensorModel

SPLITS = ("train", "val", "test")


def split_of(index: int) -> str:
    """70 / 15 / 15 split by motor index, fixed for all time: no test motor is trained on."""
    bucket = index % 20
    return "train" if bucket < 14 else ("val" if bucket < 17 else "test")


@dataclass(frozen=True)
class ObjectSpec:
    """A generated motor (``set_seed``, ``index``) or a mesh file (``path``)."""

    name: str
    set_seed: int = 0
    index: int = -1
    path: str = ""
    target_size: float = 0.0

    def load(self) -> trimesh.Trimesh:
        if self.path:
            return load_mesh(self.path, target_size=self.target_size or None)
        mesh, _ = generate_motor(motor_seed(self.set_seed, self.index))
        return mesh


def motor_split(split: str, count: int, set_seed: int = 0) -> list[ObjectSpec]:
    """The first ``count`` motors of ``split`` in the motor set of ``set_seed``."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose one of {SPLITS}")
    if count < 1:
        raise ValueError(f"need at least one motor, got {count}")
    out, index = [], 0
    while len(out) < count:
        if split_of(index) == split:
            out.append(ObjectSpec(f"motor_{set_seed}_{index:04d}", set_seed, index))
        index += 1
    return out


def mesh_objects(paths: list[str], target_size: float = 0.2) -> list[ObjectSpec]:
    return [ObjectSpec(Path(p).stem, path=str(Path(p).resolve()), target_size=target_size)
            for p in paths]


@lru_cache(maxsize=256)
def object_assets(spec: ObjectSpec, sensor: SensorModel, coverage: CoverageConfig
                  ) -> tuple[Scanner, GroundTruth]:
    """Scanner and ground truth of one object (cached: built once per process)."""
    mesh = spec.load()
    return Scanner(mesh, sensor), GroundTruth.from_mesh(mesh, coverage, seed=0)
