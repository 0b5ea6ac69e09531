"""Ground truth and coverage bookkeeping (SPEC §3).

A ground-truth point counts as *seen* when an acquired point lies within
``seen_threshold = seen_factor * spacing`` of it, where ``spacing = sqrt(area / N)`` is the
mean spacing of the evenly sampled ground truth. Tying the threshold to the ground-truth
spacing (not to each scan's density, as the public code does) makes Ψ a property of the
surface patch each ground-truth point stands for, independent of how a scan was taken.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

from .poses import fibonacci_sphere

if TYPE_CHECKING:  # heavy imports stay out of processes that only need the light parts
    import trimesh


@dataclass(frozen=True)
class CoverageConfig:
    """How ground truth is sampled and when a point counts as seen."""

    gt_points: int = 8192
    seen_factor: float = 0.5
    voxel_size: float = 0.002
    visible_only: bool = True
    visibility_rays: int = 64

    def __post_init__(self) -> None:
        if self.gt_points < 16:
            raise ValueError(f"gt_points must be >= 16, got {self.gt_points}")
        if not self.seen_factor > 0:
            raise ValueError(f"seen_factor must be > 0, got {self.seen_factor}")
        if not self.voxel_size > 0:
            raise ValueError(f"voxel_size must be > 0 m, got {self.voxel_size}")


@dataclass
class GroundTruth:
    """P_GT: evenly spaced surface points with normals and the seen threshold."""

    points: np.ndarray
    normals: np.ndarray
    spacing: float
    seen_threshold: float

    def __len__(self) -> int:
        return len(self.points)

    @property
    def centre(self) -> np.ndarray:
        return 0.5 * (self.points.min(axis=0) + self.points.max(axis=0))

    @classmethod
    def from_points(
        cls, points: np.ndarray, spacing: float, seen_factor: float = 0.5
    ) -> "GroundTruth":
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return cls(pts, np.zeros_like(pts), spacing, seen_factor * spacing)

    @classmethod
    def from_mesh(
        cls, mesh: trimesh.Trimesh, config: CoverageConfig | None = None, seed: int = 0
    ) -> "GroundTruth":
        """Sample evenly on the surface; optionally keep only points visible from outside.

        Points that no camera outside the object could see (inside narrow gaps, enclosed
        cavities) would cap Ψ below any target, so ``visible_only`` drops every sample from
        which no probe ray in its normal's hemisphere escapes the mesh.
        """
        import trimesh

        config = config or CoverageConfig()
        points, faces = trimesh.sample.sample_surface_even(mesh, config.gt_points, seed=seed)
        normals = mesh.face_normals[faces]
        if config.visible_only:
            keep = _visible_from_outside(mesh, points, normals, config.visibility_rays)
            if keep.sum() >= 0.5 * len(points):  # open or odd meshes: never drop most
                points, normals = points[keep], normals[keep]
        spacing = math.sqrt(float(mesh.area) / max(len(points), 1))
        return cls(points, normals, spacing, config.seen_factor * spacing)


def _visible_from_outside(
    mesh: trimesh.Trimesh, points: np.ndarray, normals: np.ndarray, num_rays: int
) -> np.ndarray:
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(mesh.vertices.astype(np.float32)),
        o3d.core.Tensor(mesh.faces.astype(np.uint32)),
    )
    dirs = fibonacci_sphere(num_rays)
    visible = np.zeros(len(points), dtype=bool)
    offset = 1e-5 * float(mesh.extents.max())
    for start in range(0, len(points), 4096):
        p = points[start:start + 4096]
        n = normals[start:start + 4096]
        facing = (n @ dirs.T) > 0.05  # (P, R): rays in the outer hemisphere
        origins = np.repeat(p, len(dirs), axis=0) + np.repeat(n, len(dirs), axis=0) * offset
        rays = np.concatenate([origins, np.tile(dirs, (len(p), 1))], axis=1).astype(np.float32)
        t_hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().reshape(len(p), -1)
        visible[start:start + len(p)] = np.any(np.isinf(t_hit) & facing, axis=1)
    return visible


@dataclass(frozen=True)
class CoverageUpdate:
    """Result of one acquisition: Ψ and ΔΨ in percent of the required points."""

    coverage: float
    gain: float
    newly_seen: int
    scan_points: int


class CoverageTracker:
    """Incremental, exact coverage: only still-unseen points are queried against each scan.

    ``required`` marks the points that must be inspected (all for the overall inspection,
    the RoI points for the individual one); Ψ is the seen fraction of those.
    """

    def __init__(
        self,
        ground_truth: GroundTruth,
        required: np.ndarray | None = None,
        voxel_size: float = 0.002,
    ) -> None:
        self.ground_truth = ground_truth
        self.voxel_size = voxel_size
        self.set_required(required)
        self.reset()

    def set_required(self, required: np.ndarray | None) -> None:
        n = len(self.ground_truth)
        mask = np.ones(n, dtype=bool) if required is None else np.asarray(required, dtype=bool)
        if mask.shape != (n,):
            raise ValueError(f"required mask has shape {mask.shape}, expected ({n},)")
        if not mask.any():
            raise ValueError("required mask selects no ground-truth point")
        self.required = mask

    def reset(self) -> None:
        self.seen = np.zeros(len(self.ground_truth), dtype=bool)
        self._covered = np.zeros((0, 3))
        self.num_views = 0

    @property
    def coverage(self) -> float:
        """Ψ in percent of the required points."""
        return 100.0 * float(np.count_nonzero(self.seen & self.required)) / float(
            np.count_nonzero(self.required)
        )

    @property
    def overall_coverage(self) -> float:
        """Seen percentage of all ground-truth points, whatever is required."""
        return 100.0 * float(np.mean(self.seen))

    def seen_by(self, points: np.ndarray, candidates: np.ndarray | None = None) -> np.ndarray:
        """Indices (of ``candidates``, default all) of ground-truth points the cloud sees."""
        idx = np.arange(len(self.ground_truth)) if candidates is None else candidates
        targets = self.ground_truth.points[idx]
        return idx[seen_mask(points, targets, self.ground_truth.seen_threshold)]

    def update(self, points: np.ndarray) -> CoverageUpdate:
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(points) and not np.all(np.isfinite(points)):
            points = points[np.all(np.isfinite(points), axis=1)]
        before = self.coverage
        newly = self.seen_by(points, np.flatnonzero(~self.seen))
        # all that can fail first: a scan refused half-way must leave nothing booked
        covered = (voxel_downsample(np.concatenate([self._covered, points]), self.voxel_size)
                   if len(points) else self._covered)
        self.seen[newly] = True
        self.num_views += 1
        self._covered = covered
        after = self.coverage
        return CoverageUpdate(after, after - before, int(len(newly)), int(len(points)))

    @property
    def covered_cloud(self) -> np.ndarray:
        """P_cov: voxel-downsampled union of all scans so far."""
        return self._covered

    @property
    def uncovered_cloud(self) -> np.ndarray:
        """P_inv: ground-truth points not yet seen."""
        return self.ground_truth.points[~self.seen]


def seen_mask(cloud: np.ndarray, targets: np.ndarray, threshold: float) -> np.ndarray:
    """Which targets have a cloud point within ``threshold`` (KD-tree on the cloud)."""
    if len(cloud) == 0 or len(targets) == 0:
        return np.zeros(len(targets), dtype=bool)
    tree = cKDTree(cloud, balanced_tree=False, compact_nodes=False)  # builds 2x faster
    dist, _ = tree.query(targets, k=1, distance_upper_bound=threshold)
    return np.isfinite(dist)


def voxel_downsample(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """Centroid per occupied voxel (Open3D: a few ms for 10^5 points)."""
    import open3d as o3d

    if len(points) == 0:
        return np.zeros((0, 3))
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    try:
        return np.asarray(cloud.voxel_down_sample(voxel_size).points)
    except RuntimeError as exc:  # "voxel_size is too small": the voxel index is a C int
        span = float(np.ptp(points, axis=0).max())
        raise ValueError(f"the cloud spans {span:.3g} m, too wide for {voxel_size:g} m voxels "
                         f"(points far from the object: a driver's no-return values?)"
                         ) from exc


def chamfer(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric mean nearest-neighbour distance [m] between two clouds; inf when either is
    empty (the SL metric between a target cloud and the cloud acquired from a pose)."""
    if len(a) == 0 or len(b) == 0:
        return float("inf")
    return float(cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean())
