"""Visibility cache: for one object, which ground-truth points every candidate view sees.

A candidate set is dense over the task's view box: every direction of a Fibonacci sphere, at
several radii that put the object's surface in that direction inside the working range
(coverage task), and for the RoI task also aimed off-centre as the SL poses are (tilt α,
pan β). For each candidate the cache holds the ground-truth points it sees under exactly the
tracker's seen rule (``coverage.seen_mask`` of a full-resolution scan), as packed bits.

Built once per object and reused: the file name and its contents carry a content hash of
mesh, sensor, coverage settings, ground-truth seed and candidate set, so a cache of another
object or sensor is never read; a truncated or corrupt file is rebuilt with a warning; a
build that was interrupted resumes from its finished chunks. Greedy planning, the set-cover
optimum and the reachable coverage of an object all read the same cache.

Under a robot cell the object is scanned with the cell's occluders in the scene (its
turntable, ``Cell.occluders``), which hide parts of it from some views: such a cache's
object key (the first part of its file name) and key also hash the occluder mesh, so cell
and free-space caches never mix, and without occluders every key is what it always was.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import uuid
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterable

import numpy as np

from .coverage import CoverageConfig, GroundTruth, seen_mask
from .poses import CameraPose, angles_from_direction, fibonacci_sphere, five_parameter_pose
from .sensor import SensorModel

if TYPE_CHECKING:
    import trimesh

#: Bumped when the file layout or the seen rule changes: old files are then rebuilt.
FORMAT_VERSION = 1
#: Candidates scanned per chunk: the unit of parallel work and of resuming.
CHUNK = 32


def default_cache_dir() -> Path:
    """``$VIEWPLAN_CACHE`` or ``~/.cache/viewplan/visibility``."""
    env = os.environ.get("VIEWPLAN_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "viewplan" / "visibility"


@dataclass(frozen=True)
class CandidateSpec:
    """How an object's candidate views are laid out.

    :param directions: Fibonacci-sphere directions around the object centre.
    :param range_fractions: where the surface nearest the camera in that direction sits in
        the working range (0: at ``near``, 1: at ``far``); one radius per fraction.
    :param offset_deg: off-centre aim (RoI task): besides the look-at view, tilt α and pan β
        of ± this angle (0: look-at views only).
    :param max_radius: the task's largest view radius R; farther radii are clipped to it.
    """

    directions: int = 128
    range_fractions: tuple[float, ...] = (0.1, 0.35, 0.6, 0.85)
    offset_deg: float = 0.0
    max_radius: float = 1.0

    def __post_init__(self) -> None:
        if self.directions < 1 or not self.range_fractions:
            raise ValueError("a candidate set needs at least one direction and one radius")
        if not all(0.0 <= f <= 1.0 for f in self.range_fractions):
            raise ValueError(f"range fractions must lie in [0, 1], got {self.range_fractions}")
        if not 0.0 <= self.offset_deg < 45.0:
            raise ValueError(f"offset_deg must lie in [0, 45), got {self.offset_deg}")

    @classmethod
    def for_task(cls, task: str, max_radius: float) -> "CandidateSpec":
        """Coverage: 128 directions x 4 radii = 512 look-at views. RoI: 96 directions x 3
        radii x 5 aims (look-at, α ±22.5°, β ±22.5°) = 1440 views, as SL poses aim."""
        if task == "roi":
            return cls(96, (0.15, 0.45, 0.75), 22.5, max_radius)
        return cls(128, (0.1, 0.35, 0.6, 0.85), 0.0, max_radius)

    @property
    def aims(self) -> list[tuple[float, float]]:
        if self.offset_deg == 0.0:
            return [(0.0, 0.0)]
        a = math.radians(self.offset_deg)
        return [(0.0, 0.0), (a, 0.0), (-a, 0.0), (0.0, a), (0.0, -a)]

    def views(self, mesh_vertices: np.ndarray, sensor: SensorModel) -> np.ndarray:
        """(N, 5) view parameters (φ, θ, r, α, β) around the origin for an object whose
        vertices are given (centred): the radius follows the object's extent per direction."""
        verts = np.asarray(mesh_vertices, dtype=np.float64)
        rows = []
        for direction in fibonacci_sphere(self.directions):
            phi, theta = angles_from_direction(direction)
            height = max(float(np.max(verts @ direction)), 0.0)
            for fraction in self.range_fractions:
                r = height + sensor.near + fraction * (sensor.far - sensor.near)
                r = min(r, self.max_radius)
                for alpha, beta in self.aims:
                    rows.append((phi, theta, r, alpha, beta))
        return np.array(rows, dtype=np.float64)


def view_pose(params: np.ndarray) -> CameraPose:
    """The camera pose of one candidate's (φ, θ, r, α, β)."""
    return five_parameter_pose(*(float(v) for v in params))


def occluder_key(occluders: trimesh.Trimesh) -> str:
    """Hash of an occluder mesh, its vertices rounded to 1 nm: the same cell gives the same
    key on every machine (its transforms may differ in the last bit)."""
    digest = hashlib.sha256(b"occluders")
    digest.update(np.round(np.asarray(occluders.vertices, dtype=np.float64), 9).tobytes())
    digest.update(np.ascontiguousarray(occluders.faces, dtype=np.int64).tobytes())
    return digest.hexdigest()


def object_key(mesh: trimesh.Trimesh, sensor: SensorModel,
               occluders: trimesh.Trimesh | None = None) -> str:
    """Hash of the mesh and the sensor (and the occluders the object is scanned among,
    if any): the first part of every cache file name, so the caches of one object as one
    camera sees it can be found without knowing the rest."""
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    digest.update(json.dumps(sensor.to_dict(), sort_keys=True).encode())
    if occluders is not None:
        digest.update(occluder_key(occluders).encode())
    return digest.hexdigest()


def cache_key(mesh: trimesh.Trimesh, sensor: SensorModel, coverage: CoverageConfig,
              gt_seed: int, spec: CandidateSpec,
              occluders: trimesh.Trimesh | None = None) -> str:
    """Content hash of everything a cache's bits depend on."""
    settings = {"format": FORMAT_VERSION, "coverage": asdict(coverage), "gt_seed": int(gt_seed),
                "spec": asdict(spec)}
    digest = hashlib.sha256(object_key(mesh, sensor, occluders).encode())
    digest.update(json.dumps(settings, sort_keys=True).encode())
    return digest.hexdigest()


def cache_path(folder: Path, mesh: trimesh.Trimesh, sensor: SensorModel, key: str,
               occluders: trimesh.Trimesh | None = None) -> Path:
    return folder / f"{object_key(mesh, sensor, occluders)[:16]}_{key[:16]}.npz"


def find_caches(mesh: trimesh.Trimesh, sensor: SensorModel,
                cache_dir: str | Path | None = None,
                occluders: trimesh.Trimesh | None = None) -> list[VisibilityCache]:
    """Every valid cache built for this mesh and sensor (any ground truth or candidate set)
    among these occluders (None: free space only); damaged files are skipped with a
    warning."""
    folder = Path(cache_dir) if cache_dir else default_cache_dir()
    found = []
    for path in sorted(folder.glob(f"{object_key(mesh, sensor, occluders)[:16]}_*.npz")):
        if path.name.endswith(".tmp.npz"):
            continue
        try:
            found.append(VisibilityCache.load(path, None))
        except ValueError as exc:
            warnings.warn(f"{exc}; skipped", stacklevel=2)
    return found


@dataclass
class VisibilityCache:
    """Candidate views of one object and the ground-truth points each one sees."""

    key: str
    views: np.ndarray          # (N, 5) φ, θ, r, α, β
    bits: np.ndarray           # (N, ceil(M / 8)) uint8, packed seen masks
    gt_points: np.ndarray      # (M, 3) the ground truth the bits index
    seen_threshold: float
    build_seconds: float = 0.0

    def __len__(self) -> int:
        return len(self.views)

    @property
    def num_points(self) -> int:
        return len(self.gt_points)

    def pose(self, index: int) -> CameraPose:
        return view_pose(self.views[index])

    def seen(self, index: int) -> np.ndarray:
        """Bool mask over the ground truth: what candidate ``index`` sees."""
        return np.unpackbits(self.bits[index], count=self.num_points).astype(bool)

    def masks(self) -> np.ndarray:
        """(N, M) bool: every candidate's seen mask."""
        return np.unpackbits(self.bits, axis=1, count=self.num_points).astype(bool)

    def pack(self, mask: np.ndarray) -> np.ndarray:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (self.num_points,):
            raise ValueError(f"mask of shape {mask.shape} for {self.num_points} points")
        return np.packbits(mask)

    def gains(self, wanted: np.ndarray) -> np.ndarray:
        """How many of the ``wanted`` points (bool mask) each candidate would see."""
        return np.bitwise_count(self.bits & self.pack(wanted)).sum(axis=1, dtype=np.int64)

    def union(self, candidates: np.ndarray | None = None) -> np.ndarray:
        """Points that some candidate (of the bool mask ``candidates``, default all) sees:
        nothing else is reachable from this set."""
        bits = self.bits if candidates is None else self.bits[self._check_mask(candidates)]
        return np.unpackbits(np.bitwise_or.reduce(bits, axis=0),
                             count=self.num_points).astype(bool)

    def reachable_coverage(self, required: np.ndarray | None = None,
                           candidates: np.ndarray | None = None) -> float:
        """Best coverage [%] of the required points (default all) any candidates (of the
        mask ``candidates``, e.g. a robot cell's feasible ones; default all) reach."""
        required = np.ones(self.num_points, bool) if required is None else required
        return 100.0 * float(np.count_nonzero(self.union(candidates) & required)) / max(
            1, int(np.count_nonzero(required)))

    def subset(self, candidates: np.ndarray) -> "VisibilityCache":
        """The cache of the candidates in the bool mask only (same ground truth); its key
        names the subset, so results memoised by key never mix it up with the whole set."""
        mask = self._check_mask(candidates)
        digest = hashlib.sha256(np.packbits(mask).tobytes()).hexdigest()[:16]
        return VisibilityCache(f"{self.key}:{digest}", self.views[mask], self.bits[mask],
                               self.gt_points, self.seen_threshold, self.build_seconds)

    def _check_mask(self, candidates: np.ndarray) -> np.ndarray:
        mask = np.asarray(candidates, dtype=bool)
        if mask.shape != (len(self),):
            raise ValueError(f"candidate mask of shape {mask.shape} for {len(self)} candidates")
        return mask

    def indices_of(self, points: np.ndarray, tolerance: float = 1e-6) -> np.ndarray | None:
        """Ground-truth indices of ``points`` (e.g. the tracker's uncovered cloud), or None
        when some point is not one of this cache's ground truth (another sampling)."""
        from scipy.spatial import cKDTree

        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(points) == 0:
            return np.zeros(0, dtype=np.int64)
        dist, index = cKDTree(self.gt_points).query(points, k=1)
        if np.any(dist > tolerance):
            return None
        return index

    # -- files ------------------------------------------------------------------------------
    def save(self, path: Path) -> None:
        """Atomically (a reader never sees half a file)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp.npz")
        meta = {"key": self.key, "format": FORMAT_VERSION, "seen_threshold": self.seen_threshold,
                "build_seconds": self.build_seconds,
                "bits_sha256": hashlib.sha256(self.bits.tobytes()).hexdigest()}
        np.savez(tmp, views=self.views, bits=self.bits, gt_points=self.gt_points,
                 meta=np.array(json.dumps(meta)))
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: Path, key: str | None) -> "VisibilityCache":
        """Read a cache file; raises ValueError when it is not the cache of ``key`` (None:
        any) or is damaged (the caller rebuilds)."""
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                views, bits, gt = data["views"], data["bits"], data["gt_points"]
            threshold = float(meta["seen_threshold"])
            stored_key = str(meta["key"])
        except Exception as exc:  # noqa: BLE001 - any unreadable file is rebuilt
            raise ValueError(f"visibility cache {path} is unreadable: {exc}") from exc
        if not (bits.dtype == np.uint8 and views.ndim == 2 and views.shape[1] == 5
                and gt.ndim == 2 and gt.shape[1] == 3 and np.isfinite(threshold)):
            raise ValueError(f"visibility cache {path} has a wrong layout")
        if (key is not None and stored_key != key) or meta.get("format") != FORMAT_VERSION:
            raise ValueError(f"visibility cache {path} is of another object, sensor or "
                             f"candidate set")
        if hashlib.sha256(bits.tobytes()).hexdigest() != meta.get("bits_sha256"):
            raise ValueError(f"visibility cache {path} is corrupt (checksum)")
        if bits.shape != (len(views), math.ceil(len(gt) / 8)):
            raise ValueError(f"visibility cache {path} has inconsistent shapes")
        return cls(stored_key, views, bits, gt, threshold,
                   float(meta.get("build_seconds", 0.0)))


# -- building ---------------------------------------------------------------------------------
_WORKER: dict = {}


def _init_worker(vertices, faces, sensor, points, threshold, occluders=None) -> None:
    import trimesh

    from .scanner import Scanner

    if occluders is not None:
        occluders = trimesh.Trimesh(*occluders, process=False)
    _WORKER["scanner"] = Scanner(trimesh.Trimesh(vertices, faces, process=False), sensor,
                                 occluders=occluders)
    _WORKER["truth"] = (points, threshold)


def _chunk_worker(views: np.ndarray) -> np.ndarray:
    scanner = _WORKER["scanner"]
    points, threshold = _WORKER["truth"]
    rows = [np.packbits(seen_mask(scanner.scan(view_pose(p), images=False).points, points,
                                  threshold)) for p in views]
    return np.array(rows, dtype=np.uint8).reshape(len(views), -1)


def build_cache(mesh: trimesh.Trimesh, sensor: SensorModel | None = None,
                coverage: CoverageConfig | None = None, spec: CandidateSpec | None = None,
                gt_seed: int = 0, cache_dir: str | Path | None = None, workers: int = 1,
                progress: Callable[[int, int], None] | None = None,
                ray_address: str | None = None,
                occluders: trimesh.Trimesh | None = None) -> VisibilityCache:
    """The visibility cache of ``mesh`` (centred, metres): read if a valid one exists,
    else built (resuming finished chunks) and written. ``progress(done, total)`` reports
    candidates done; ``workers`` local processes, or Ray at ``ray_address`` when given.
    ``occluders``: scan among these bodies (a robot cell's, ``Cell.occluders``); the
    ground truth stays the whole object's surface, so what they hide is unreachable."""
    import time

    sensor = sensor or SensorModel()
    if sensor.depth_noise_std > 0:
        raise ValueError("a visibility cache is of the noise-free sensor: build it with "
                         "depth_noise_std 0 (noisy scans would make the bits depend on the "
                         "order chunks are scanned in)")
    coverage = coverage or CoverageConfig()
    spec = spec or CandidateSpec()
    key = cache_key(mesh, sensor, coverage, gt_seed, spec, occluders)
    folder = Path(cache_dir) if cache_dir else default_cache_dir()
    path = cache_path(folder, mesh, sensor, key, occluders)
    if path.exists():
        try:
            return VisibilityCache.load(path, key)
        except ValueError as exc:
            warnings.warn(f"{exc}; rebuilding it", stacklevel=2)
            path.unlink(missing_ok=True)
    start = time.perf_counter()
    truth = GroundTruth.from_mesh(mesh, coverage, seed=gt_seed)
    views = spec.views(mesh.vertices, sensor)
    partial = path.with_suffix(".partial")
    partial.mkdir(parents=True, exist_ok=True)
    chunks = [(k, views[k:k + CHUNK]) for k in range(0, len(views), CHUNK)]
    width = math.ceil(len(truth.points) / 8)
    todo = [(k, v) for k, v in chunks if not _chunk_ok(partial, k, len(v), width)]
    done = len(views) - sum(len(v) for _, v in todo)
    if progress:
        progress(done, len(views))
    for k, rows in _run_chunks(mesh, sensor, truth, todo, workers, ray_address, occluders):
        _save_chunk(partial, k, rows)
        done += len(rows)
        if progress:
            progress(done, len(views))
    try:
        bits = np.concatenate([np.load(_chunk_file(partial, k)) for k, _ in chunks])
    except FileNotFoundError:  # another builder of the same cache finished and tidied up
        shutil.rmtree(partial, ignore_errors=True)
        return VisibilityCache.load(path, key)
    cache = VisibilityCache(key, views, bits, truth.points, truth.seen_threshold,
                            round(time.perf_counter() - start, 2))
    cache.save(path)
    for k, _ in chunks:
        _chunk_file(partial, k).unlink(missing_ok=True)
    shutil.rmtree(partial, ignore_errors=True)  # another builder of the same cache may race
    return cache


def _chunk_ok(folder: Path, start: int, rows: int, width: int) -> bool:
    """A finished chunk of the expected shape (anything else is scanned again)."""
    try:
        data = np.load(_chunk_file(folder, start), allow_pickle=False)
    except (OSError, ValueError):
        return False
    return data.dtype == np.uint8 and data.shape == (rows, width)


def _chunk_file(folder: Path, start: int) -> Path:
    return folder / f"chunk_{start:06d}.npy"


def _save_chunk(folder: Path, start: int, rows: np.ndarray) -> None:
    folder.mkdir(parents=True, exist_ok=True)  # gone if another builder finished meanwhile
    tmp = folder / f"chunk_{start:06d}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp.npy"
    np.save(tmp, rows)
    os.replace(tmp, _chunk_file(folder, start))


def _run_chunks(mesh, sensor, truth, todo, workers: int, ray_address: str | None,
                occluders=None) -> Iterable[tuple[int, np.ndarray]]:
    """(start, packed rows) per chunk, in any order: Ray, a process pool, or this process."""
    if not todo:
        return
    args = (np.asarray(mesh.vertices), np.asarray(mesh.faces), sensor, truth.points,
            truth.seen_threshold,
            None if occluders is None else (np.asarray(occluders.vertices),
                                            np.asarray(occluders.faces)))
    if ray_address:
        from .distributed import ray_map

        yield from ray_map(_init_worker, _chunk_worker, args, todo, ray_address)
        return
    if workers <= 1 or len(todo) == 1:
        _init_worker(*args)
        for k, views in todo:
            yield k, _chunk_worker(views)
        return
    from .distributed import pool_map

    yield from pool_map(_init_worker, _chunk_worker, args, todo, workers)
