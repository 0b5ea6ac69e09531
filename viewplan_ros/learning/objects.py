"""Object sets for learning: generated objects of each family (starter motors, mechanical
parts) split by index into train / val / test, plus mesh files, with optional augmentation.
Each object's scanner and ground truth are built once per process and cached.

The real meshes in ``../shared/meshes`` are for validation only: ``mesh_objects(...,
split="train")`` refuses them, so no training set can contain one.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Callable, Iterable

import numpy as np
import trimesh

from ..core.coverage import CoverageConfig, GroundTruth
from ..core.mesh_io import check_mesh_file, load_mesh
from ..core.motors import generate_motor, motor_seed
from ..core.parts import generate_part, part_seed
from ..core.scanner import Scanner
from ..core.sensor import SensorModel

SPLITS = ("train", "val", "test")

#: The real meshes kept out of training (validation only), beside the repository.
SHARED_MESHES = Path(__file__).resolve().parents[2].parent / "shared" / "meshes"

# Spawn-key tag of augmentation seeds (apart from every family's object seeds).
_AUGMENT_STREAM = 0x61756720  # "aug "


def split_of(index: int) -> str:
    """70 / 15 / 15 split by object index, fixed for all time: no test object is trained on."""
    bucket = index % 20
    return "train" if bucket < 14 else ("val" if bucket < 17 else "test")


# ---------------------------------------------------------------- families


def _motor_mesh(seed: int) -> trimesh.Trimesh:
    return generate_motor(seed)[0]


def _part_mesh(seed: int) -> trimesh.Trimesh:
    return generate_part(seed)[0]


@dataclass(frozen=True)
class Family:
    """A procedural object family: how a set's index becomes a seed, and a seed a mesh."""

    prefix: str
    seed: Callable[[int, int], int]
    generate: Callable[[int], trimesh.Trimesh]

    def name(self, set_seed: int, index: int) -> str:
        """Object name in reports: ``<prefix>_<set_seed>_<index:04d>``."""
        return f"{self.prefix}_{set_seed}_{index:04d}"


FAMILIES: dict[str, Family] = {
    "motor": Family("motor", motor_seed, _motor_mesh),
    "part": Family("part", part_seed, _part_mesh),
}
"""The object families; every caller goes through this table."""


def family(name: str) -> Family:
    """The registered family ``name``, or a ValueError listing the known ones."""
    try:
        return FAMILIES[name]
    except KeyError:
        raise ValueError(f"unknown object family {name!r}; choose one of "
                         f"{tuple(FAMILIES)}") from None


# ---------------------------------------------------------------- augmentation


@dataclass(frozen=True)
class AugmentDraw:
    """The random choices of one augmentation (what ``Augmentation.apply`` does): scale per
    object axis, the quantile that picks a resting pose by its probability (-1: no resting
    pose), the tilt's horizontal axis and angle, and the yaw (rad)."""

    scale: tuple[float, float, float]
    pose_quantile: float
    tilt_axis: float
    tilt: float
    yaw: float


@dataclass(frozen=True)
class Augmentation:
    """Limits of the random scale and pose of an object on its fixture (for training).

    ``apply`` scales the object along its own axes (each by a factor in ``scale_range``:
    another size variant of the same design, never a shear of its features), puts it on one
    of its stable resting poses (``resting_poses``: the faces a part can lie on, found on its
    convex hull and drawn by how likely it comes to rest on each, as
    ``trimesh.poses.compute_stable_poses`` gives), tilts it by at most ``max_tilt_deg`` about
    a random horizontal axis (a part not seated square on its fixture), turns it about the
    vertical at random (how it was put down), and centres it at the origin again.

    Uniform rotations would put a part in poses it never rests in (on an edge, a gear on its
    teeth) and scanning geometry the cell never sees; resting poses plus a small tilt keep
    every augmented object one a fixture could hold.
    """

    max_tilt_deg: float = 5.0
    scale_range: tuple[float, float] = (0.85, 1.15)
    resting_poses: bool = True

    def __post_init__(self) -> None:
        low, high = (float(v) for v in self.scale_range)
        object.__setattr__(self, "scale_range", (low, high))
        if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low <= high):
            raise ValueError(f"scale_range must be 0 < low <= high, got {self.scale_range}")
        if not 0.0 <= self.max_tilt_deg <= 90.0:
            raise ValueError(f"max_tilt_deg must lie in [0, 90], got {self.max_tilt_deg}")

    def draw(self, seed: int) -> AugmentDraw:
        """The choices for a seed; the same number of draws whatever the options."""
        rng = np.random.default_rng(int(seed))
        low, high = self.scale_range
        scale = tuple(float(v) for v in rng.uniform(low, high, size=3))
        pose_u = float(rng.random())
        tilt_axis = float(rng.uniform(0.0, 2 * math.pi))
        tilt = math.radians(self.max_tilt_deg) * float(rng.random())
        yaw = float(rng.uniform(0.0, 2 * math.pi))
        return AugmentDraw(scale, pose_u if self.resting_poses else -1.0, tilt_axis, tilt, yaw)

    def apply(self, mesh: trimesh.Trimesh, seed: int) -> trimesh.Trimesh:
        """An augmented copy of ``mesh`` (centred at the origin); ``mesh`` is left as it is."""
        draw = self.draw(seed)
        out = mesh.copy()
        out.apply_transform(np.diag([*draw.scale, 1.0]))
        if draw.pose_quantile >= 0:
            transforms, probs = trimesh.poses.compute_stable_poses(out)
            if len(probs):
                cdf = np.cumsum(probs) / np.sum(probs)
                pick = int(np.searchsorted(cdf, draw.pose_quantile, side="right"))
                out.apply_transform(transforms[min(pick, len(probs) - 1)])
        axis = np.array([math.cos(draw.tilt_axis), math.sin(draw.tilt_axis), 0.0])
        turn = trimesh.transformations.rotation_matrix(draw.yaw, [0.0, 0.0, 1.0])
        tilt = trimesh.transformations.rotation_matrix(draw.tilt, axis)
        out.apply_transform(turn @ tilt)
        out.apply_translation(-out.bounds.mean(axis=0))
        return out


def augment_seed(family_name: str, set_seed: int, index: int, copy: int = 0) -> int:
    """Augmentation seed of one copy of one object: tied to the object's own seed, so a set's
    augmented objects are fixed for all time, like the objects themselves."""
    child = np.random.SeedSequence(family(family_name).seed(set_seed, index),
                                   spawn_key=(_AUGMENT_STREAM, int(copy)))
    return int(child.generate_state(1, dtype=np.uint32)[0])


# ---------------------------------------------------------------- object specs


@dataclass(frozen=True)
class ObjectSpec:
    """A generated object (``family``, ``set_seed``, ``index``) or a mesh file (``path``).

    ``augment_seed >= 0`` augments the object with ``augmentation`` (see Augmentation);
    -1 leaves it as generated or loaded. Frozen and hashable: it keys the asset cache.
    """

    name: str
    set_seed: int = 0
    index: int = -1
    path: str = ""
    target_size: float = 0.0
    family: str = "motor"
    augment_seed: int = -1
    augmentation: Augmentation = field(default_factory=Augmentation)

    def load(self) -> trimesh.Trimesh:
        """The object's mesh in metres, centred at the origin (augmented if asked)."""
        if self.path:
            mesh = load_mesh(self.path, target_size=self.target_size or None)
        else:
            fam = family(self.family)
            mesh = fam.generate(fam.seed(self.set_seed, self.index))
        if self.augment_seed >= 0:
            mesh = self.augmentation.apply(mesh, self.augment_seed)
        return mesh


def object_split(family_name: str, split: str, count: int, set_seed: int = 0,
                 augment: Augmentation | None = None, copies: int = 1) -> list[ObjectSpec]:
    """The first ``count`` objects of ``split`` in the ``family_name`` set of ``set_seed``.

    With ``augment``, each object comes as ``copies`` augmented copies (names end in
    ``_aug<k>``), ``count * copies`` specs in all; without, the objects as generated.
    """
    fam = family(family_name)
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose one of {SPLITS}")
    if count < 1:
        raise ValueError(f"need at least one {family_name}, got {count}")
    if copies < 1:
        raise ValueError(f"need at least one copy per object, got {copies}")
    out, index, found = [], 0, 0
    while found < count:
        if split_of(index) == split:
            found += 1
            name = fam.name(set_seed, index)
            if augment is None:
                out.append(ObjectSpec(name, set_seed, index, family=family_name))
            else:
                out += [ObjectSpec(f"{name}_aug{k}", set_seed, index, family=family_name,
                                   augment_seed=augment_seed(family_name, set_seed, index, k),
                                   augmentation=augment) for k in range(copies)]
        index += 1
    return out


def motor_split(split: str, count: int, set_seed: int = 0) -> list[ObjectSpec]:
    """The first ``count`` motors of ``split`` in the motor set of ``set_seed``."""
    return object_split("motor", split, count, set_seed)


# ---------------------------------------------------------------- mesh files


@lru_cache(maxsize=1)
def _shared_digests() -> frozenset[str]:
    """SHA-256 of every file in SHARED_MESHES: a copy elsewhere is still a shared mesh."""
    if not SHARED_MESHES.is_dir():
        return frozenset()
    return frozenset(hashlib.sha256(f.read_bytes()).hexdigest()
                     for f in SHARED_MESHES.iterdir() if f.is_file())


def is_shared_mesh(path: str | Path) -> bool:
    """True for a file under ``../shared/meshes`` (links resolved; also any path through a
    ``shared/meshes`` folder, as in another checkout) or a byte-identical copy of one."""
    file = Path(path).resolve()
    if file.is_relative_to(SHARED_MESHES) or "/shared/meshes/" in file.as_posix():
        return True
    return file.is_file() and hashlib.sha256(file.read_bytes()).hexdigest() in _shared_digests()


def assert_not_shared(paths: Iterable[str | Path]) -> None:
    """Raise ValueError naming every shared (validation-only) mesh among ``paths``."""
    shared = [str(p) for p in paths if is_shared_mesh(p)]
    if shared:
        raise ValueError(f"meshes from {SHARED_MESHES} are for validation only and never train "
                         f"a policy: {', '.join(shared)}")


def mesh_objects(paths: list[str], target_size: float = 0.2, split: str | None = None
                 ) -> list[ObjectSpec]:
    """Mesh files as objects, scaled to ``target_size`` m; ``split="train"`` refuses the
    shared validation meshes (see assert_not_shared). A file that is missing or empty is
    refused here, before any work reaches it."""
    if split is not None and split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose one of {SPLITS}")
    if split == "train":
        assert_not_shared(paths)
    return [ObjectSpec(Path(p).stem, path=str(check_mesh_file(p).resolve()),
                       target_size=target_size) for p in paths]


@lru_cache(maxsize=256)
def object_assets(spec: ObjectSpec, sensor: SensorModel, coverage: CoverageConfig
                  ) -> tuple[Scanner, GroundTruth]:
    """Scanner and ground truth of one object (cached: built once per process)."""
    mesh = spec.load()
    return Scanner(mesh, sensor), GroundTruth.from_mesh(mesh, coverage, seed=0)
