"""SL dataset: random pose -> scan -> m x 4 cloud with binary d, label = the pose (SPEC §6).

Each sample is the object's ground truth subsampled to m points with d = 1 where the scan
from the pose sees the point, and the 5-parameter pose (φ, θ, r, α, β) mapped to [-1, 1].
Shards are plain ``.npz`` files (numpy alone opens them) written atomically, so an
interrupted run resumes by skipping finished shards; Ctrl-C is handled by the parent alone
(the pool workers ignore SIGINT), which stops the workers, removes their unfinished
temporary files and lets KeyboardInterrupt through. ``manifest.json`` records seeds,
sensor, workspace and the skip rule.

Skip rule: a pose whose scan sees fewer than ``min_seen`` ground-truth points (default 10,
about 1 % of the 1024) carries no target and is redrawn (up to 50 draws per sample).
"""
from __future__ import annotations

import json
import math
import os
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..core.coverage import CoverageConfig, seen_mask
from ..core.distributed import pool_map, ray_map
from ..core.encodings import exact_count_indices
from ..core.inspection import ROI_GT_POINTS, ROI_MAX_RADIUS
from ..core.poses import five_parameter_box, five_parameter_pose
from ..core.sensor import ROI_RANGE, SensorModel
from .objects import motor_split, object_assets, object_split


@dataclass(frozen=True)
class DatasetConfig:
    """What a dataset holds and how its poses are drawn (recorded in the manifest)."""

    motors: int = 20
    parts: int = 0  # generated parts of the same split after the motors (the wider set)
    seed: int = 0
    samples: int = 4000
    state_points: int = 512
    gt_points: int = ROI_GT_POINTS
    shard_size: int = 250
    split: str = "train"
    motor_set: int = 0
    radius_range: tuple[float, float] = (0.2, 0.42)
    offset_range: float = math.pi / 8
    min_seen: int = 10
    near: float = ROI_RANGE[0]
    far: float = ROI_RANGE[1]

    @property
    def sensor(self) -> SensorModel:
        return SensorModel(near=self.near, far=self.far)

    @property
    def num_shards(self) -> int:
        return math.ceil(self.samples / self.shard_size)

    def objects(self) -> list:
        """The dataset's objects: ``motors`` motors, then ``parts`` parts, of ``split``
        (sample i is of object i mod their number)."""
        objects = motor_split(self.split, self.motors, self.motor_set)
        if self.parts:
            objects += object_split("part", self.split, self.parts, self.motor_set)
        return objects


#: Labels map onto this box: φ [0, 2π], θ [0, π], r [0, 0.5] m, α and β [-π/4, π/4].
LABEL_BOX = five_parameter_box(max_radius=ROI_MAX_RADIUS)


def draw_pose(rng: np.random.Generator, cfg: DatasetConfig) -> np.ndarray:
    """Uniform direction, radius in ``radius_range``, small off-centre tilt and pan."""
    phi = rng.uniform(0, 2 * math.pi)
    theta = math.acos(rng.uniform(-1, 1))
    r = rng.uniform(*cfg.radius_range)
    alpha, beta = rng.uniform(-cfg.offset_range, cfg.offset_range, 2)
    return np.array([phi, theta, r, alpha, beta])


def make_sample(objects, index: int, cfg: DatasetConfig) -> dict:
    """Sample ``index``: deterministic in (seed, index), whatever the worker or shard."""
    rng = np.random.default_rng([cfg.seed, index])
    motor = index % len(objects)
    scanner, truth = object_assets(objects[motor], cfg.sensor, CoverageConfig(cfg.gt_points))
    for _ in range(50):
        params = draw_pose(rng, cfg)
        points = scanner.scan(five_parameter_pose(*params), images=False).points
        seen = seen_mask(points, truth.points, truth.seen_threshold)
        if seen.sum() >= cfg.min_seen:
            break
    idx = exact_count_indices(len(truth.points), cfg.state_points, rng)
    cloud = np.concatenate([truth.points[idx], seen[idx, None]], axis=1).astype(np.float32)
    return {"cloud": cloud, "label": LABEL_BOX.to_unit(params).astype(np.float32),
            "pose": params.astype(np.float32), "motor": motor,
            "seen_threshold": truth.seen_threshold, "seen_points": int(seen.sum())}


def _write_shard(args: tuple) -> str:
    out, shard, cfg_dict = args
    cfg = DatasetConfig(**cfg_dict)
    path = Path(out) / f"shard_{shard:05d}.npz"
    if path.exists():
        problem = _shard_problem(path)
        if problem is None:
            return path.name
        print(f"{path}: {problem}; made again", flush=True)  # from the seed: the same shard
    objects = cfg.objects()
    first = shard * cfg.shard_size
    rows = [make_sample(objects, i, cfg)
            for i in range(first, min(first + cfg.shard_size, cfg.samples))]
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(
        tmp, clouds=np.stack([r["cloud"] for r in rows]),
        labels=np.stack([r["label"] for r in rows]), poses=np.stack([r["pose"] for r in rows]),
        motors=np.array([r["motor"] for r in rows]),
        seen_thresholds=np.array([r["seen_threshold"] for r in rows]),
        sample_ids=np.arange(first, first + len(rows)))
    os.replace(tmp, path)  # atomic: a shard is either complete or absent
    return path.name


def generate_dataset(out_dir: str | Path, cfg: DatasetConfig, workers: int = 2,
                     progress: bool = True, ray_address: str | None = None) -> Path:
    """Write (or complete) the dataset in ``out_dir``; returns the manifest path. Shards
    are built by ``workers`` local processes, or on Ray at ``ray_address`` ('auto' or
    host:port); each shard is a pure function of its index, so the result is the same."""
    if cfg.samples < 1 or cfg.motors < 1 or cfg.parts < 0:
        raise ValueError("a dataset needs at least one motor and one sample (and parts >= 0)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    manifest = out / "manifest.json"
    record = {**asdict(cfg), "label_box": {"low": LABEL_BOX.low, "high": LABEL_BOX.high},
              "label_order": ["phi", "theta", "r", "alpha", "beta"],
              "skip_rule": f"redraw poses whose scan sees < {cfg.min_seen} ground-truth points",
              "sensor": cfg.sensor.to_dict(),
              "objects_used": [o.name for o in cfg.objects()]}
    if manifest.exists():
        try:
            old = json.loads(manifest.read_text())
        except (ValueError, OSError) as exc:
            raise ValueError(f"{manifest} is not a dataset manifest ({exc}); use another "
                             "folder") from exc
        if not isinstance(old, dict) or "samples" not in old:  # e.g. generate-motors'
            raise ValueError(f"{manifest} is not a dataset manifest; use another folder")
        defaults = json.loads(json.dumps(asdict(DatasetConfig())))  # keys added since
        if {k: old.get(k, defaults[k]) for k in defaults} != json.loads(json.dumps(asdict(cfg))):
            raise ValueError(f"{out} holds a dataset with other settings; use another folder")
    manifest.write_text(json.dumps(record, indent=1) + "\n")
    jobs = [(str(out), s, asdict(cfg)) for s in range(cfg.num_shards)]
    _remove_partial_shards(out)  # left by a run killed harder than Ctrl-C
    bar = tqdm(total=len(jobs), desc="dataset shards", unit="shard", disable=not progress)
    try:
        if ray_address:
            for _ in ray_map(_no_setup, _write_shard, (), enumerate(jobs), ray_address):
                bar.update(1)
        elif workers > 1:
            # leaving the pool terminates the workers and waits for them, so no worker is
            # still writing when the partial files are removed below
            for _ in pool_map(_no_setup, _write_shard, (), enumerate(jobs), workers):
                bar.update(1)
        else:
            for job in jobs:
                _write_shard(job)
                bar.update(1)
    except BaseException:
        _remove_partial_shards(out)
        raise
    finally:
        bar.close()
    return manifest


def _no_setup() -> None:
    """Shard workers need no per-process state (objects are cached on first use)."""


def _remove_partial_shards(out: Path) -> None:
    """Temporary files of shards whose writing was cut short (never read as shards)."""
    for tmp in out.glob("shard_*.tmp.npz"):
        tmp.unlink(missing_ok=True)


def dataset_shards(folder: str | Path) -> list[Path]:
    """The shard files of a dataset folder; FileNotFoundError naming it when there are none."""
    shards = sorted(Path(folder).glob("shard_*[0-9].npz"))
    if not shards:
        raise FileNotFoundError(f"no dataset shards in {folder}")
    return shards


#: What every shard holds.
SHARD_KEYS = ("clouds", "labels", "poses", "motors", "seen_thresholds", "sample_ids")


class ShardError(ValueError):
    """A dataset shard that does not read; ``reason`` says why."""

    def __init__(self, path: Path, reason: str) -> None:
        super().__init__(f"dataset shard {path} is unreadable ({reason}); 'viewplan dataset' "
                         f"with the same arguments makes it again")
        self.reason = reason


def _read_shard(path: Path) -> dict[str, np.ndarray]:
    """One shard's arrays; ShardError naming the shard and the fix when it does not read
    (shards are written atomically, so this is damage from outside: a copy cut short)."""
    try:
        with np.load(path) as data:
            return {key: data[key] for key in SHARD_KEYS}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise ShardError(path, f"{type(exc).__name__}: {exc}") from None


def _shard_problem(path: Path) -> str | None:
    """Why a shard on disk does not read, or None."""
    try:
        _read_shard(path)
    except ShardError as exc:
        return f"unreadable ({exc.reason})"
    return None


def load_dataset(folder: str | Path) -> dict[str, np.ndarray]:
    """All shards concatenated (clouds, labels, poses, motors, seen_thresholds, sample_ids)."""
    parts = [_read_shard(s) for s in dataset_shards(folder)]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
