"""View-gain policy ``nbv`` (PC-NBV, adapted): a point-cloud network scores every candidate.

The network takes the V2 state and predicts, for each of the coverage task's 512 candidate
slots (``CandidateSpec``: 128 Fibonacci directions x 4 range fractions, the radius adapted to
the object's extent in that direction), the gain of that view relative to the best one; the
policy takes the best slot it has not proposed yet in this inspection (ties: lowest index).

Mesh-free at plan time: a slot's pose comes from the state alone (the state's points stand
in for the mesh vertices in ``CandidateSpec.views``), and so does everything the network
sees. How the gain is predicted, and why:

- A slot's gain is the number of unseen points it sees. With the true seen masks of the 512
  state points (from the cache), greedy over the slots needs 3.83 views on the validation
  objects, the cache oracle 3.81: everything lost is lost in *which state points a slot
  sees*. Greedy on a geometric estimate of that (hidden point removal on the state cloud,
  weighted by incidence) needs 4.1-4.3; a network over global features that predicts the
  512 gains directly did no better than that estimate, from a few thousand states.
- So the network predicts visibility per (slot, state point) pair from local geometry that
  generalises across objects: in the frustum and range or not, hidden point removal
  (Katz et al. 2007) at two exponents, a surfel z-buffer of the state cloud and the point's
  depth behind it, incidence on the point's PCA normal, where in the range and the image it
  lies, and how many slots see it at all (cavities). That is a small MLP over every pair,
  supervised densely by the cache's seen masks (262,144 labels per state subset, whatever
  is seen). Gains = visibility x unseen, summed per slot.
- A per-slot head on top (the state's PointNet/PCN feature from ``build_encoder`` plus the
  unseen summary, the slot's direction and fraction) corrects the relative gains; its last
  layer starts at zero. The gain loss (MSE on relative gains + listwise KL) trains both.

RoI task: a slot's gain is the visibility model's expected unseen RoI points (the head
learnt on coverage states and is left out), and the best slot's view is then refined on an
aimed grid around it by the same model (``NBVPolicy.refine``; chosen on validation objects:
one RoI at the paper's size, validation motors 1.60 -> 1.55 views, parts 90 % -> 100 %).

Labels come from each training object's visibility cache, on the states the learner itself
visits: DAgger rounds roll out a mixture of oracle and network (the oracle acts with
probability beta, which decays), label every visited state with ``cache.gains`` (relative
to the best), aggregate and retrain. Rollouts run on the cache bits alone (a view taken =
its cached seen mask), so a state costs milliseconds instead of scans; the learner's slot is
the cache's candidate of the same direction and fraction (radius from the mesh instead of
the state: a few mm apart).
"""
from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
import yaml
from scipy.spatial import ConvexHull, QhullError, cKDTree
from torch import nn
from tqdm import tqdm

from ..core.coverage import CoverageConfig, seen_mask
from ..core.encodings import NOT_REQUIRED, UNSEEN, exact_count_indices, state_indices
from ..core.inspection import COVERAGE_MAX_RADIUS, INITIAL_VIEW
from ..core.policies import PlanningRequest, Policy
from ..core.poses import (
    CameraPose, aimed_views_around, angles_from_direction, fibonacci_sphere, five_parameter_pose,
    outside_cones, pose_to_five_parameters, spherical_pose,
)
from ..core.sensor import SensorModel
from ..core.values import (
    LAYER_WIDTHS, MESH_FILES, PERCENT, Flag, ListOf, Number, Whole, checked, value_problems,
)
from ..core.visibility import CandidateSpec, VisibilityCache, build_cache
from .encoders import build_encoder, count_parameters, shared_mlp
from .extractors import summarise_unseen
from .policy_io import CHECKPOINT_DIR, CheckpointError

if TYPE_CHECKING:  # annotations only: trimesh comes with the cell that gives a fixture
    import trimesh

DEFAULT_NBV_CHECKPOINT = CHECKPOINT_DIR / "nbv_coverage" / "policy.pt"
#: The network the RoI task is served with unless told otherwise: the one without the surface
#: input, which kept a higher success on the validation RoIs (README: Surface input).
DEFAULT_NBV_ROI_CHECKPOINT = CHECKPOINT_DIR / "nbv_roi" / "policy.pt"

#: Per (slot, state point) inputs of the visibility MLP, in this order (uint8 / 255).
PAIR_FEATURES = ("hpr_low", "hpr_high", "zbuffer_front", "zbuffer_depth", "incidence",
                 "range_position", "image_edge", "openness")
#: The optional last input (``geometry.surface_feature``): visible on the surface that ball
#: pivoting reconstructs from the whole V2 state (``surface_visibility``), 0 or 1.
SURFACE_FEATURE = "surface"

#: Every key an nbv config may hold, per section (None: a plain top-level value).
NBV_SCHEMA: dict[str, frozenset[str] | None] = {
    "seed": None, "torch_threads": None, "state_points": None, "meshes": None,
    "candidates": frozenset({"directions", "range_fractions"}),
    "motors": frozenset({"set_seed", "train", "val", "test"}),
    "parts": frozenset({"set_seed", "train", "val", "test"}),
    "augment": frozenset({"max_tilt_deg", "scale_range", "resting_poses", "copies"}),
    "labels": frozenset({"sensor_scale", "gt_points", "cache_dir", "target_coverage",
                         "max_views"}),
    "geometry": frozenset({"gammas", "zbuffer_width", "surfel_radius", "depth_tolerance",
                           "occluder_points", "surface_gate", "surface_feature",
                           "evidence_deg", "serve_points"}),
    "net": frozenset({"encoder", "sizes", "head", "visibility", "residual", "xyz_scale"}),
    "dagger": frozenset({"rounds", "beta", "episodes_per_object", "subsets", "val_subsets",
                         "random_action"}),
    "train": frozenset({"epochs", "subsets_per_batch", "states_per_subset", "learning_rate",
                        "weight_decay", "visibility_weight", "mse_weight", "listwise_weight",
                        "temperature"}),
}
DEFAULTS: dict = {
    "seed": 0, "torch_threads": 2, "state_points": 512, "meshes": [],
    "candidates": {"directions": 128, "range_fractions": [0.1, 0.35, 0.6, 0.85]},
    "labels": {"sensor_scale": 1.0, "gt_points": 8192, "cache_dir": "", "target_coverage": 90.0,
               "max_views": 10},
    "geometry": {"gammas": [1.5, 3.0], "zbuffer_width": 128, "surfel_radius": 0.7,
                 "depth_tolerance": 1.5, "occluder_points": 0, "surface_gate": False,
                 "surface_feature": False, "evidence_deg": 0.0, "serve_points": 0},
    "net": {"encoder": "pointnet", "sizes": "cpu", "head": [64, 32], "visibility": [32, 16],
            "residual": True, "xyz_scale": 10.0},
    "dagger": {"rounds": 4, "beta": [1.0, 0.5, 0.25, 0.0], "episodes_per_object": 4,
               "subsets": 2, "val_subsets": 3, "random_action": 0.1},
    "train": {"epochs": 8, "subsets_per_batch": 4, "states_per_subset": 8,
              "learning_rate": 1e-3, "weight_decay": 1e-4, "visibility_weight": 1.0,
              "mse_weight": 1.0, "listwise_weight": 1.0, "temperature": 0.1},
}
#: What a run writes into its folder: what ``overwrite`` removes and what makes a fresh run
#: refuse the folder. The label caches (content-hashed, in the cache folder) are kept.
NBV_RUN_OUTPUTS = ("config.yaml", "policy.pt", "policy.yaml", "training.json",
                   "validation.csv", "dagger")


# ---------------------------------------------------------------- geometry from the state


def coverage_candidates(max_radius: float = COVERAGE_MAX_RADIUS) -> CandidateSpec:
    """The coverage task's candidate layout: the network's output slots."""
    return CandidateSpec.for_task("coverage", max_radius)


def slot_views(state_xyz: np.ndarray, sensor: SensorModel, spec: CandidateSpec) -> np.ndarray:
    """(N, 5) view parameters of every slot for *this* object, from the state alone: the
    state's points (object-centred) stand in for the mesh vertices, so the planner needs
    no mesh. Same layout (direction, fraction order) as every object's cache."""
    return spec.views(np.asarray(state_xyz, dtype=np.float64), sensor)


def hidden_point_removal(points: np.ndarray, camera: np.ndarray, gamma: float) -> np.ndarray:
    """Bool mask of ``points`` visible from ``camera`` by Katz et al.'s operator: spherical
    flip about the camera (radius 10^gamma x the farthest point), convex hull with the
    camera; hull vertices are visible. Works on sparse clouds without normals or a mesh."""
    points = np.asarray(points, dtype=np.float64)
    if len(points) < 4:
        return np.ones(len(points), dtype=bool)
    rel = points - camera
    norm = np.maximum(np.linalg.norm(rel, axis=1), 1e-12)
    radius = float(norm.max()) * 10.0 ** gamma
    flipped = rel * (1.0 + 2.0 * (radius - norm) / norm)[:, None]
    try:
        hull = ConvexHull(np.vstack([flipped, np.zeros((1, 3))]))
    except (QhullError, ValueError):  # degenerate (e.g. collinear) input: occlusion unknown
        return np.ones(len(points), dtype=bool)
    visible = np.zeros(len(points), dtype=bool)
    vertices = hull.vertices
    visible[vertices[vertices < len(points)]] = True
    return visible


def in_view(xyz: np.ndarray, pose: CameraPose, sensor: SensorModel
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Points ``xyz`` in the camera frame of ``pose``, which lie in its frustum (lateral),
    which also in the sensor's working range, and their distances from the camera."""
    cam = (np.asarray(xyz, dtype=np.float64) - pose.position) @ pose.rotation
    z = cam[:, 2]
    tan_x = math.tan(math.radians(sensor.fov_x_deg) / 2.0)
    tan_y = math.tan(math.radians(sensor.fov_y_deg) / 2.0)
    lateral = (z > 1e-9) & (np.abs(cam[:, 0]) <= tan_x * z) & (np.abs(cam[:, 1]) <= tan_y * z)
    dist = np.linalg.norm(cam, axis=1)
    return cam, lateral, lateral & (dist >= sensor.near) & (dist <= sensor.far), dist


def estimated_visible(xyz: np.ndarray, pose: CameraPose, sensor: SensorModel,
                      gamma: float = 2.0) -> np.ndarray:
    """Bool mask of the cloud's points that ``pose`` should see, from the cloud alone: in
    the frustum and range, and not hidden by the cloud's other points in the frustum
    (hidden point removal at ``gamma``)."""
    xyz = np.asarray(xyz, dtype=np.float64)
    _, lateral, ok, _ = in_view(xyz, pose, sensor)
    visible = np.zeros(len(xyz), dtype=bool)
    if ok.any():
        inside = np.flatnonzero(lateral)
        visible[inside] = hidden_point_removal(xyz[inside], pose.position, gamma)
    return visible & ok


def state_normals(state_xyz: np.ndarray, neighbours: int = 12) -> tuple[np.ndarray, float]:
    """(m, 3) unit normals (sign unknown) of the state cloud, the smallest principal axis of
    each point's ``neighbours`` nearest points, and the mean distance to the 4 nearest (the
    surfel radius unit of the z-buffer)."""
    xyz = np.asarray(state_xyz, dtype=np.float64)
    k = min(neighbours, len(xyz))
    if k < 5:
        return np.tile([0.0, 0.0, 1.0], (len(xyz), 1)), 1e-3
    dist, near = cKDTree(xyz).query(xyz, k)
    local = xyz[near] - xyz[near].mean(axis=1, keepdims=True)
    _, vectors = np.linalg.eigh(np.einsum("mki,mkj->mij", local, local))
    return vectors[:, :, 0], max(float(np.mean(dist[:, 1:5])), 1e-6)


def surface_visibility(dense: np.ndarray, xyz: np.ndarray, positions: np.ndarray,
                       in_range: np.ndarray, radii: tuple[float, ...] = (1.5, 2.5, 4.0),
                       tolerance: float = 0.75) -> np.ndarray:
    """(N, m) bool: which points ``xyz`` each camera at ``positions`` (N, 3) sees, only pairs
    ``in_range``, on a surface reconstructed from the cloud ``dense`` (ball pivoting at
    ``radii`` mean neighbour distances, open3d; ray cast to each point, visible where nothing
    is hit more than ``tolerance`` neighbour distances before it). Triangles close the gaps
    between sparse points through which a z-buffer of discs sees into bores."""
    visible = np.zeros(in_range.shape, dtype=bool)
    surface = _state_surface(np.asarray(dense, np.float64), tuple(radii))
    if surface is None:  # no surface: nothing known to occlude
        visible[in_range] = True
        return visible
    scene, spacing = surface
    cam, point = np.nonzero(in_range)
    hit, dist = _cast(scene, positions[cam], xyz[point])
    visible[cam, point] = hit >= dist - tolerance * spacing
    return visible


def _cast(scene: Any, origins: np.ndarray, targets: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """(distance to the first hit in the open3d ``scene``, distance to the target) of each
    ray from ``origins`` towards ``targets`` (k, 3): the one ray cast both gates use."""
    import open3d as o3d

    rays = targets - origins
    dist = np.linalg.norm(rays, axis=1)
    rays = np.column_stack([origins, rays / np.maximum(dist, 1e-12)[:, None]])
    hit = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
    return hit, dist


#: A cell fixture hit less than this far [m] before a state point does not hide it: the
#: point may lie on the plate's top face.
FIXTURE_TOLERANCE = 1e-3


def fixture_visibility(fixture: trimesh.Trimesh, xyz: np.ndarray, positions: np.ndarray,
                       in_range: np.ndarray, tolerance: float = FIXTURE_TOLERANCE
                       ) -> np.ndarray:
    """(N, m) bool: the pairs ``in_range`` whose segment from the camera at ``positions``
    (N, 3) to the point ``xyz`` no triangle of ``fixture`` crosses (a robot cell's fixed
    bodies, a trimesh in the same frame; ray cast, open3d). The state's points know nothing
    of the turntable under them: a view from below its plate sees the plate."""
    import open3d as o3d

    visible = np.zeros(in_range.shape, dtype=bool)
    cam, point = np.nonzero(in_range)
    if not len(cam):
        return visible
    vertices = np.asarray(fixture.vertices, dtype=np.float32)
    faces = np.asarray(fixture.faces, dtype=np.uint32)
    key = vertices.tobytes() + faces.tobytes()
    if key not in _FIXTURE_MEMO:  # an inspection casts against the same body again
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(vertices), o3d.core.Tensor(faces))
        _FIXTURE_MEMO.clear()
        _FIXTURE_MEMO[key] = scene
    hit, dist = _cast(_FIXTURE_MEMO[key], positions[cam], xyz[point])
    visible[cam, point] = hit >= dist - tolerance
    return visible


_FIXTURE_MEMO: dict[bytes, Any] = {}  # the last fixture's ray casting scene (one entry)


_SURFACE_MEMO: dict[bytes, tuple | None] = {}  # the last cloud's surface (one entry)


def _state_surface(dense: np.ndarray, radii: tuple[float, ...]) -> tuple | None:
    """(ray casting scene, mean neighbour distance) of the ball-pivoting surface of ``dense``,
    or None where none fits (fewer than 16 points; flat or collinear: qhull fails). The last
    cloud's is kept: an inspection casts against the same state again (RoI refinement, about
    1 s a reconstruction)."""
    import open3d as o3d

    key = dense.tobytes() + repr(radii).encode()
    if key in _SURFACE_MEMO:
        return _SURFACE_MEMO[key]
    surface = None
    if len(dense) >= 16:  # fewer: too few points for normals or a surface
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(dense))
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(12))
        spacing = float(np.mean(pcd.compute_nearest_neighbor_distance()))
        try:  # orienting the normals triangulates (qhull): a flat or collinear cloud fails
            pcd.orient_normals_consistent_tangent_plane(12)
            mesh = o3d.geometry.TriangleMesh.create_from_point_cloud_ball_pivoting(
                pcd, o3d.utility.DoubleVector([r * spacing for r in radii]))
        except RuntimeError:
            mesh = o3d.geometry.TriangleMesh()
        if len(mesh.triangles) and spacing > 0.0:
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
            surface = (scene, spacing)
    _SURFACE_MEMO.clear()
    _SURFACE_MEMO[key] = surface
    return surface


def _zbuffer(cam: np.ndarray, candidates: np.ndarray, width: int, height: int, fx: float,
             fy: float, radius: float) -> np.ndarray:
    """Depth per pixel of the state points ``candidates`` splatted as discs of ``radius``
    (camera frame, inf where nothing): nearer discs win."""
    rmax = 8
    z = cam[candidates, 2]
    u = fx * cam[candidates, 0] / z + width / 2.0
    v = fy * cam[candidates, 1] / z + height / 2.0
    order = np.argsort(-z)  # far first: nearer discs overwrite them
    z, u, v = z[order], u[order], v[order]
    rpx = np.clip(radius * fx / z, 0.5, rmax)
    grid = np.arange(-math.ceil(rpx.max()), math.ceil(rpx.max()) + 1)
    du, dv = (a.ravel() for a in np.meshgrid(grid, grid))
    pu = np.floor(u).astype(np.int64)[:, None] + du[None]
    pv = np.floor(v).astype(np.int64)[:, None] + dv[None]
    keep = ((np.hypot(du, dv)[None] <= rpx[:, None]) & (pu >= 0) & (pu < width) & (pv >= 0)
            & (pv < height))
    buffer = np.full(width * height, np.inf)
    buffer[(pv * width + pu)[keep]] = np.broadcast_to(z[:, None], keep.shape)[keep]
    return buffer


@dataclass
class SlotGeometry:
    """What the network sees of every slot of one state's points (computed once per
    inspection: the state points stay the same): the slots' views, which points lie in each
    view's frustum and working range, and the PAIR_FEATURES of every such pair (uint8)."""

    views: np.ndarray       # (N, 5)
    in_range: np.ndarray    # (N, m) bool
    features: np.ndarray    # (N, m, F) uint8, value x 255
    openness: np.ndarray | None = None  # (m,) share of the views that see each point
    normals: np.ndarray | None = None  # (m, 3) the points' estimated normals (sign unknown)
    directions: np.ndarray | None = None  # (N, 3) unit directions of the views' positions

    @classmethod
    def of_state(cls, state_xyz: np.ndarray, sensor: SensorModel, spec: CandidateSpec,
                 gammas: tuple[float, float] = (1.5, 3.0), zbuffer_width: int = 128,
                 surfel_radius: float = 0.7, depth_tolerance: float = 1.5,
                 occluders: np.ndarray | None = None, surface: np.ndarray | None = None
                 ) -> "SlotGeometry":
        """The geometry of ``state_xyz`` (object-centred) seen from every slot (~2 s for 512
        slots x 512 points). ``surfel_radius`` and ``depth_tolerance`` are in units of the
        state's mean neighbour distance; ``occluders``: the points the z-buffer is splatted
        from (None: the state's own); ``surface``: see ``of_poses``."""
        xyz = np.asarray(state_xyz, dtype=np.float64)
        views = slot_views(xyz, sensor, spec)
        poses = [five_parameter_pose(*(float(v) for v in params)) for params in views]
        return cls.of_poses(xyz, poses, sensor, views, gammas, zbuffer_width, surfel_radius,
                            depth_tolerance, occluders=occluders, surface=surface)

    @classmethod
    def of_poses(cls, state_xyz: np.ndarray, poses: list[CameraPose], sensor: SensorModel,
                 views: np.ndarray | None = None, gammas: tuple[float, float] = (1.5, 3.0),
                 zbuffer_width: int = 128, surfel_radius: float = 0.7,
                 depth_tolerance: float = 1.5, openness: np.ndarray | None = None,
                 occluders: np.ndarray | None = None, surface: np.ndarray | None = None
                 ) -> "SlotGeometry":
        """The same for any camera poses (object frame); ``views`` their 5 parameters (from
        the poses when None). ``openness`` (m,): the slots' share of views that see each
        point; None: from these poses, which is right only when they are the slots.
        ``occluders`` (k, 3): a denser cloud of the same surface (the whole V2 state of which
        ``state_xyz`` is a subsample) to splat the z-buffer from, discs of the same size:
        sparse discs leave gaps through which side views see into bores. ``surface`` (k, 3):
        the cloud a surface is reconstructed from for the SURFACE_FEATURE input, appended
        after PAIR_FEATURES (None: no such input)."""
        xyz = np.asarray(state_xyz, dtype=np.float64)
        dense = None if occluders is None else np.vstack([xyz, np.asarray(occluders, float)])
        if views is None:
            views = np.array([pose_to_five_parameters(p) for p in poses]).reshape(-1, 5)
        normals, spacing = state_normals(xyz)
        tan_x = math.tan(math.radians(sensor.fov_x_deg) / 2.0)
        tan_y = math.tan(math.radians(sensor.fov_y_deg) / 2.0)
        width = int(zbuffer_width)
        height = max(1, int(round(width * sensor.height / sensor.width)))
        fx, fy = (width / 2.0) / tan_x, (height / 2.0) / tan_y
        n, m = len(poses), len(xyz)
        in_range = np.zeros((n, m), dtype=bool)
        feats = np.zeros((n, m, len(PAIR_FEATURES) + (surface is not None)), dtype=np.float32)
        for j, pose in enumerate(poses):
            cam, lateral, ok, dist = in_view(xyz, pose, sensor)
            z = cam[:, 2]
            in_range[j] = ok
            if not ok.any():
                continue
            inside = np.flatnonzero(lateral)
            for g, gamma in enumerate(gammas[:2]):
                feats[j, inside, g] = hidden_point_removal(xyz[inside], pose.position, gamma)
            if dense is None:
                buffer = _zbuffer(cam, inside, width, height, fx, fy, surfel_radius * spacing)
            else:
                dcam, dlateral, _, _ = in_view(dense, pose, sensor)
                buffer = _zbuffer(dcam, np.flatnonzero(dlateral), width, height, fx, fy,
                                  surfel_radius * spacing)
            pu = np.clip(np.floor(fx * cam[ok, 0] / z[ok] + width / 2.0), 0, width - 1)
            pv = np.clip(np.floor(fy * cam[ok, 1] / z[ok] + height / 2.0), 0, height - 1)
            behind = (z[ok] - buffer[(pv * width + pu).astype(np.int64)]) / spacing
            feats[j, ok, 2] = behind <= depth_tolerance
            feats[j, ok, 3] = np.clip(behind, 0.0, 4.0) / 4.0
            rays = (xyz[ok] - pose.position) / dist[ok, None]
            feats[j, ok, 4] = np.abs(np.sum(rays * normals[ok], axis=1))
            feats[j, ok, 5] = (dist[ok] - sensor.near) / (sensor.far - sensor.near)
            feats[j, ok, 6] = np.maximum(np.abs(cam[ok, 0]) / (tan_x * z[ok]),
                                         np.abs(cam[ok, 1]) / (tan_y * z[ok]))
        if openness is None:
            openness = np.mean(feats[:, :, 0] * in_range, axis=0)
        feats[:, :, 7] = np.asarray(openness, dtype=np.float32)[None, :]
        positions = np.array([p.position for p in poses], dtype=np.float64).reshape(-1, 3)
        if surface is not None:
            feats[:, :, len(PAIR_FEATURES)] = surface_visibility(
                np.asarray(surface, dtype=np.float64), xyz, positions, in_range)
        feats *= in_range[:, :, None]
        return cls(views, in_range,
                   np.round(255.0 * np.clip(feats, 0.0, 1.0)).astype(np.uint8),
                   np.asarray(openness, dtype=np.float32), normals,
                   positions / np.linalg.norm(positions, axis=1, keepdims=True))

    def tensors(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(features (N, m, F) float32 in [0, 1], in_range (N, m) bool) for the network."""
        return (torch.from_numpy(self.features).float() / 255.0,
                torch.from_numpy(self.in_range))

    def estimate(self) -> np.ndarray:
        """(N, m) the geometric estimate without learning: hidden point removal (low gamma)
        x sqrt(incidence), the ablation the network is compared with."""
        f = self.features.astype(np.float32) / 255.0
        return f[:, :, 0] * np.sqrt(f[:, :, 4])


def gain_targets(cache: VisibilityCache, seen: np.ndarray) -> np.ndarray:
    """The label of a state: every candidate's gain on the still unseen ground truth
    (``cache.gains``), divided by the best gain (all zeros when nothing is left to gain).
    Relative to the best, so late states with small gains weigh as much as early ones."""
    gains = cache.gains(~np.asarray(seen, dtype=bool)).astype(np.float64)
    best = float(gains.max()) if len(gains) else 0.0
    return (gains / best if best > 0 else np.zeros_like(gains)).astype(np.float32)


# ---------------------------------------------------------------- the network


def slot_static_features(spec: CandidateSpec) -> np.ndarray:
    """(N, 3 + fractions) per slot: its direction and a one-hot of its range fraction (aims
    repeat the same rows)."""
    fractions = len(spec.range_fractions)
    rows = []
    for direction in fibonacci_sphere(spec.directions):
        for f in range(fractions):
            for _ in spec.aims:
                rows.append([*direction, *np.eye(fractions)[f]])
    return np.array(rows, dtype=np.float32)


class GainNet(nn.Module):
    """Visibility of every (slot, state point) pair, then relative gains per slot.

    ``visibility(features, in_range)`` -> (.., N, m) probabilities (0 outside the frustum
    and range); ``forward(state, visibility)`` -> (B, N) relative gains: the expected unseen
    points per slot over the best slot's, plus the per-slot head's correction (encoder
    feature of the scaled state + unseen summary, slot direction and fraction, the slot's
    expected gains); that head's last layer starts at zero.
    """

    def __init__(self, slot_static: np.ndarray, encoder: str = "pointnet",
                 sizes: str | dict = "cpu", head: tuple[int, ...] = (64, 32),
                 visibility: tuple[int, ...] = (32, 16), residual: bool = True,
                 xyz_scale: float = 10.0, pair_features: int = len(PAIR_FEATURES)) -> None:
        super().__init__()
        scale = torch.ones(4)
        scale[:3] = xyz_scale
        self.register_buffer("scale", scale, persistent=False)
        self.register_buffer("slot_static", torch.as_tensor(slot_static, dtype=torch.float32),
                             persistent=False)
        self.pair_mlp = shared_mlp([int(pair_features), *visibility, 1], last_activation=False)
        self.residual = bool(residual)
        if self.residual:
            self.encoder = build_encoder(encoder, 4, sizes)
            width = 2 + self.slot_static.shape[1] + self.encoder.out_features + 10
            self.head = shared_mlp([width, *head, 1], last_activation=False)
            nn.init.zeros_(self.head[-1].weight)
            nn.init.zeros_(self.head[-1].bias)

    def visibility_logits(self, features: torch.Tensor, in_range: torch.Tensor) -> torch.Tensor:
        """Logits of the pairs in range (a flat vector, in ``in_range``'s order)."""
        return self.pair_mlp(features[in_range]).squeeze(-1)

    def visibility(self, features: torch.Tensor, in_range: torch.Tensor) -> torch.Tensor:
        prob = torch.zeros(in_range.shape, dtype=features.dtype)
        prob[in_range] = torch.sigmoid(self.visibility_logits(features, in_range))
        return prob

    def expected(self, state: torch.Tensor, visibility: torch.Tensor) -> torch.Tensor:
        """(B, N) expected unseen points per slot (d = -1): the visibility model alone."""
        unseen = (state[..., 3] < -0.5).to(visibility.dtype)                     # (B, m)
        return torch.matmul(visibility, unseen[:, :, None]).squeeze(-1)

    def forward(self, state: torch.Tensor, visibility: torch.Tensor) -> torch.Tensor:
        unseen = (state[..., 3] < -0.5).to(visibility.dtype)                     # (B, m)
        gains = self.expected(state, visibility)                                # (B, N)
        relative = gains / gains.amax(dim=-1, keepdim=True).clamp(min=1e-6)
        if not self.residual:
            return relative
        x = state * self.scale
        glob = torch.cat([self.encoder(x), summarise_unseen(x)], dim=1)
        b, n = relative.shape
        per_unseen = gains / unseen.sum(1, keepdim=True).clamp(min=1.0)
        z = torch.cat([relative[..., None], per_unseen[..., None],
                       self.slot_static.expand(b, n, -1), glob[:, None, :].expand(b, n, -1)],
                      dim=-1)
        return relative + self.head(z).squeeze(-1)


def gain_loss(pred: torch.Tensor, target: torch.Tensor, mse_weight: float,
              listwise_weight: float, temperature: float) -> torch.Tensor:
    """MSE on the relative gains plus a listwise term, KL(softmax(target / T) ||
    softmax(pred / T)): the second cares only about which slots are best, which is all the
    argmax uses. Both are 0 for a perfect prediction."""
    loss = mse_weight * ((pred - target) ** 2).mean()
    if listwise_weight:
        soft = torch.log_softmax(target / temperature, dim=-1)
        kl = (soft.exp() * (soft - torch.log_softmax(pred / temperature, dim=-1))).sum(-1)
        loss = loss + listwise_weight * kl.mean()
    return loss


def candidate_spec(meta: dict) -> CandidateSpec:
    """The candidate layout (the output slots) a ``policy.yaml`` describes."""
    cand = meta["candidates"]
    return CandidateSpec(int(cand["directions"]), tuple(float(f) for f in cand["range_fractions"]),
                         float(cand.get("offset_deg", 0.0)), float(cand["max_radius"]))


def build_net(meta: dict) -> GainNet:
    """The network a ``policy.yaml`` describes (its ``net`` and ``candidates`` sections)."""
    net = meta["net"]
    return GainNet(slot_static_features(candidate_spec(meta)), net["encoder"],
                   net.get("sizes", "cpu"), tuple(net["head"]), tuple(net["visibility"]),
                   bool(net["residual"]), float(net.get("xyz_scale", 10.0)),
                   len(PAIR_FEATURES) + surface_feature(meta["geometry"]))


def geometry_options(meta: dict) -> dict:
    """SlotGeometry.of_state's keyword arguments from a ``geometry`` section."""
    geo = meta["geometry"]
    return {"gammas": tuple(float(g) for g in geo["gammas"]),
            "zbuffer_width": int(geo["zbuffer_width"]),
            "surfel_radius": float(geo["surfel_radius"]),
            "depth_tolerance": float(geo["depth_tolerance"])}


def whole_state(state: np.ndarray, points: int) -> np.ndarray:
    """(k, 3) the xyz of a request's whole state, at most ``points`` of them (a fixed draw):
    the denser cloud the occluders and the surface gate come from."""
    if len(state) > points:
        state = state[state_indices(len(state), points, np.random.default_rng(1))]
    return np.asarray(state[:, :3], dtype=np.float64)


def whole_state_options(meta: dict) -> tuple[int, bool]:
    """What a ``policy.yaml``'s geometry takes from the request's whole state:
    (``occluder_points``, how many state points the z-buffer is splatted from, 0: the
    network's own; ``surface_gate``, the serving choice of NBVPolicy.surface). Networks
    described before either option have neither."""
    geo = meta["geometry"]
    return checked(geo, "occluder_points", Whole(0), 0, "geometry."), surface_gate(geo)


def surface_feature(geometry: dict) -> bool:
    """Whether a ``geometry`` section's network takes the SURFACE_FEATURE input: a config's
    ``surface_feature`` (a boolean), or a ``policy.yaml``'s ``pair_features`` (PAIR_FEATURES,
    with or without SURFACE_FEATURE last; older networks name none: without)."""
    if "pair_features" in geometry:
        names = tuple(geometry["pair_features"] or ())
        if names not in (PAIR_FEATURES, PAIR_FEATURES + (SURFACE_FEATURE,)):
            raise ValueError(f"geometry.pair_features must be {list(PAIR_FEATURES)}, with or "
                             f"without {SURFACE_FEATURE!r} last; got {list(names)}")
        return names[-1] == SURFACE_FEATURE
    return checked(geometry, "surface_feature", Flag(), False, "geometry.")


def surface_gate(geometry: dict) -> bool:
    """A ``geometry`` section's ``surface_gate`` (default off), which must be a boolean:
    the text "false" would read as on. Checked in configs and in ``policy.yaml`` alike."""
    return checked(geometry, "surface_gate", Flag(), False, "geometry.")


def evidence_deg(geometry: dict) -> float:
    """A ``geometry`` section's ``evidence_deg`` (NBVPolicy.with_evidence's kernel width in
    degrees; 0, the default: off), a number in [0, 180]."""
    return float(checked(geometry, "evidence_deg", Number(0.0, 180.0), 0.0, "geometry.",
                         " degrees (0: off)"))


def serve_points(geometry: dict) -> int:
    """A ``geometry`` section's ``serve_points``: how many of a request's state points the
    network is served on, at most (a serving choice; 0, the default: the ``state_points``
    it was trained on, the state resampled to that many), a whole number >= 0."""
    return checked(geometry, "serve_points", Whole(0), 0, "geometry.",
                   " (0: the trained state_points)")


def load_nbv(path: str | Path) -> tuple[GainNet, dict]:
    """(network in eval mode, its description) from ``policy.pt`` + ``policy.yaml``;
    weights-only. A missing, corrupt or mismatched file is a CheckpointError (the planner
    reports it) rather than a KeyError or a torch traceback."""
    file = Path(path)
    if file.is_dir():
        file = file / "policy.pt"
    meta_file = file.with_suffix(".yaml")
    if not file.is_file() or not meta_file.is_file():
        raise CheckpointError(f"nbv checkpoint not found: {file} (+ {meta_file.name})")
    try:
        meta = yaml.safe_load(meta_file.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"nbv checkpoint description {meta_file} is unreadable: "
                              f"{str(exc).splitlines()[0]}") from None
    if not isinstance(meta, dict) or meta.get("kind") != "nbv":
        raise CheckpointError(f"{meta_file} does not describe an nbv network (kind: nbv)")
    try:
        net = build_net(meta)
        geometry_options(meta)
        whole_state_options(meta)
        evidence_deg(meta["geometry"])
        serve_points(meta["geometry"])
    except (TypeError, ValueError, KeyError) as exc:
        raise CheckpointError(f"nbv checkpoint description {meta_file} does not describe a "
                              f"network: {exc!r}") from exc
    try:
        net.load_state_dict(torch.load(file, map_location="cpu", weights_only=True))
    except Exception as exc:  # noqa: BLE001 - any unreadable weights are the same error
        raise CheckpointError(f"nbv checkpoint {file} is corrupt or does not match "
                              f"{meta_file.name}: {str(exc).splitlines()[0]}") from exc
    net.eval()
    return net, meta


# ---------------------------------------------------------------- the policy


def _view_positions(views: np.ndarray) -> np.ndarray:
    """(N, 3) camera positions of 5-parameter views (object frame)."""
    return np.array([five_parameter_pose(*(float(v) for v in view)).position
                     for view in views]).reshape(-1, 3)


def choose_slot(scores: np.ndarray, tried: set[int]) -> int:
    """The best slot not proposed yet in this inspection (a repeated view gains nothing);
    the first of equal scores, i.e. the lowest index."""
    scores = np.array(scores, dtype=np.float64)
    if tried and len(tried) < len(scores):
        scores[list(tried)] = -np.inf
    return int(np.argmax(scores))


#: RoI task: φ / θ offsets [deg] and radius scales of the aimed views tried around the best
#: slot (``NBVPolicy.refine``).
ROI_REFINE_OFFSETS_DEG = (-20.0, -10.0, 0.0, 10.0, 20.0)
ROI_REFINE_RADIUS_SCALES = (0.85, 1.0, 1.15)
#: Coverage stall rule (``NBVPolicy.cavity``): a view that gained less than this share of
#: the unseen state points the model expected of it is a stall.
STALL_SHARE = 0.25
#: After a stall the next slot lies within this angle [deg] of the unseen points' cavity
#: axis (either way) and this far [deg] from every slot taken.
CAVITY_CONE_DEG = 25.0
CAVITY_NEW_DIRECTION_DEG = 10.0
#: The axis counts only where the unseen points' normals are this anisotropic (least /
#: middle eigenvalue of their scatter), and only from this many unseen points.
CAVITY_ANISOTROPY = 0.6
CAVITY_MIN_POINTS = 8
#: Where the unseen points single out no axis, a stall bans every slot within this angle
#: [deg] of the stalled view's direction for the rest of the inspection (about 2.5 slot
#: spacings: on a validation part 30 degrees left the next views beside the stalled one,
#: where the model erred alike).
STALL_CONE_DEG = 45.0
#: Coverage task, ``surface`` on: the most state points the surface is reconstructed from.
SURFACE_POINTS = 2048


def cavity_axis(normals: np.ndarray) -> np.ndarray | None:
    """The direction the normals of a cavity's walls are perpendicular to (a bore's axis:
    the least eigenvector of their scatter), or None where the normals do not single one
    out. Walls seen from nowhere yet are seen along that axis."""
    n = np.asarray(normals, dtype=np.float64)
    if len(n) < CAVITY_MIN_POINTS:
        return None
    values, vectors = np.linalg.eigh(n.T @ n / len(n))
    if values[0] > CAVITY_ANISOTROPY * values[1]:
        return None
    return vectors[:, 0]


def cavity_slots(directions: np.ndarray, axis: np.ndarray, taken: np.ndarray) -> np.ndarray:
    """Indices of the slots (unit ``directions``, (N, 3)) within CAVITY_CONE_DEG of
    ``axis`` either way and at least CAVITY_NEW_DIRECTION_DEG from every ``taken`` one."""
    along = np.abs(directions @ axis) >= math.cos(math.radians(CAVITY_CONE_DEG))
    new = outside_cones(directions, taken, math.cos(math.radians(CAVITY_NEW_DIRECTION_DEG)))
    return np.flatnonzero(along & new)


class NBVPolicy(Policy):
    """Scores every candidate slot with the gain network and takes the best new one.

    RoI task, ``refine`` on: the best slot's view, and views on a grid around it aimed at
    the unseen RoI points' centroid, are scored by the same visibility model (expected
    unseen RoI points); the best is taken. A RoI is small against the slots' spacing
    (128 directions, about 18 degrees apart) and the slots look at the object's centre.

    Coverage task, ``surface`` on (policy.yaml ``geometry.surface_gate``; on as shipped):
    the predicted visibility is multiplied by ``surface_visibility`` on a surface
    reconstructed from the whole V2 state the request brings (up to SURFACE_POINTS), so a
    point behind that surface counts for no slot (README: Surface gate). A network trained
    with that surface's visibility as an input (policy.yaml ``pair_features`` ending in
    SURFACE_FEATURE; the shipped coverage one) is given it from the same cloud, both tasks.

    Both tasks, ``evidence`` (policy.yaml ``geometry.evidence_deg``; 35 as shipped for
    coverage, 60 for RoIs, 0: off): from the first view taken on, the visibility is
    discounted on the slots (and on an RoI's refined views) near each view taken by what
    that view failed to see (``with_evidence``; README: Evidence of the views taken).

    Both tasks, ``serve_points`` (policy.yaml ``geometry.serve_points``; 2,048 as shipped
    for RoIs, 0 for coverage: the trained 512): the network is served on up to that many of
    the request's distinct state points (RoI points first) instead of a resample to the
    number it was trained on (README: The network on the whole state, RoIs).

    Coverage task, ``cavity`` on: a view that gained less than STALL_SHARE of the unseen
    points the model expected of it is a stall (the model takes the walls of a bore for
    visible from the side; seen: a test part stuck at 79 %, each later view gaining nothing).
    From then on each slot is the best-scored one along the unseen points' cavity axis
    (``cavity_axis``, ``cavity_slots``), where there is one: back on the model's choice the
    next view stalled again. Where there is none, the best-scored slot farther than
    STALL_CONE_DEG from every stalled view (seen: a validation part whose model took six
    views from one side, each gaining nothing).
    """

    name = "nbv"

    def __init__(self, checkpoint: str | Path = DEFAULT_NBV_CHECKPOINT,
                 refine: bool = True, cavity: bool = True, surface: bool | None = None,
                 evidence: float | None = None) -> None:
        self.refine, self.cavity = bool(refine), bool(cavity)
        self.net, self.meta = load_nbv(checkpoint)
        # a serving choice too: None takes policy.yaml's geometry.evidence_deg (0: off)
        self.evidence_deg = (evidence_deg(self.meta["geometry"]) if evidence is None
                             else evidence_deg({"evidence_deg": evidence}))
        # this inspection's camera positions (object frame): direction, predicted visibility
        self._seen_from: dict[bytes, tuple[np.ndarray, torch.Tensor]] = {}
        self.occluder_points, gate = whole_state_options(self.meta)
        # a serving choice, not a trained one: None takes policy.yaml's geometry.surface_gate
        self.surface = gate if surface is None else bool(surface)
        # a trained input (both tasks): the network was fed SURFACE_FEATURE
        self.surface_feature = surface_feature(self.meta["geometry"])
        self.spec = candidate_spec(self.meta)
        self.points = int(self.meta.get("state_points", 512))  # as trained
        # a serving choice (policy.yaml geometry.serve_points): at most this many of the
        # request's points instead (0: the trained number)
        self.serve_points = serve_points(self.meta["geometry"])
        self.options = geometry_options(self.meta)
        self._tried: set[int] = set()
        self._geometry: tuple[bytes, SlotGeometry, torch.Tensor] | None = None
        # the last slot's expected gain, the unseen points and the views taken then, the slot
        self._expected: tuple[float, int, int, int] | None = None
        self.stalled: list[int] = []  # this inspection's slots whose views stalled
        self.candidates = None  # a robot cell's FeasibleCandidates (restrict)
        # (that cell, its fixed bodies in the object frame)
        self._fixture: tuple[Any, trimesh.Trimesh] | None = None

    @property
    def stalls(self) -> int:
        """Stalls met in this inspection (the trigger of the rules after one)."""
        return len(self.stalled)

    def restrict(self, candidates) -> bool:
        """Under a robot cell: take the best-scored slot the cell reaches (checked in score
        order, a few IK calls per plan) instead of having the best one moved afterwards."""
        self.candidates = candidates
        return True

    def reset(self) -> None:
        self._tried = set()
        self._geometry = None
        self._expected = None
        self.stalled = []
        self._seen_from = {}

    def geometry(self, xyz: np.ndarray, sensor: SensorModel, max_radius: float,
                 occluders: np.ndarray | None = None, surface: np.ndarray | None = None,
                 gate: bool = True, fixture: trimesh.Trimesh | None = None
                 ) -> tuple[SlotGeometry, torch.Tensor]:
        """Slot geometry and predicted visibility of a state's points: both depend on the
        points only, which stay the same through an inspection, so they are computed once
        per inspection (about 2 s); every later plan is one small forward pass. ``surface``
        (a cloud): the SURFACE_FEATURE's, where the network takes it, and with ``gate`` the
        visibility is multiplied by ``surface_visibility`` on it; ``fixture``: see
        ``visibility``."""
        key = xyz.tobytes() + repr((sensor, max_radius, gate)).encode()
        body = None if fixture is None else np.asarray(fixture.vertices, dtype=np.float64)
        for extra in (occluders, surface, body):
            key += b"|" + (b"" if extra is None else extra.tobytes())
        if self._geometry is None or self._geometry[0] != key:
            self._seen_from = {}  # other points: another object, its views are not these
            spec = CandidateSpec(self.spec.directions, self.spec.range_fractions,
                                 self.spec.offset_deg, max_radius)
            geometry = SlotGeometry.of_state(
                xyz, sensor, spec, occluders=occluders,
                surface=surface if self.surface_feature else None, **self.options)
            self._geometry = (key, geometry,
                              self.visibility(geometry, xyz, surface, gate, fixture))
        return self._geometry[1], self._geometry[2]

    def visibility(self, geometry: SlotGeometry, xyz: np.ndarray,
                   surface: np.ndarray | None = None, gate: bool = False,
                   fixture: trimesh.Trimesh | None = None) -> torch.Tensor:
        """The network's visibility of ``geometry``'s (view, point) pairs; with ``gate`` and
        a ``surface`` cloud, times ``surface_visibility`` on it (a network that takes the
        SURFACE_FEATURE already holds that ray casting: it is reused); with a ``fixture`` (a
        robot cell's fixed bodies, ``NBVPolicy.fixture``), zero where they hide the point."""
        with torch.no_grad():
            visibility = self.net.visibility(*geometry.tensors())
        positions = None
        if gate and surface is not None:
            if self.surface_feature:
                on_surface = geometry.features[:, :, len(PAIR_FEATURES)] > 0
            else:
                positions = _view_positions(geometry.views)
                on_surface = surface_visibility(surface, xyz, positions, geometry.in_range)
            visibility = visibility * torch.from_numpy(on_surface).to(visibility.dtype)
        if fixture is not None:
            positions = _view_positions(geometry.views) if positions is None else positions
            clear = fixture_visibility(fixture, xyz, positions, geometry.in_range)
            visibility = visibility * torch.from_numpy(clear).to(visibility.dtype)
        return visibility

    def fixture(self, centre: np.ndarray) -> trimesh.Trimesh | None:
        """The fixed bodies of the robot cell this policy is restricted to (``restrict``:
        ``Cell.occluders``, the turntable), as a trimesh in the frame of the state points
        (object frame less ``centre``); None in free space. The cell's own model, never the
        object's shape."""
        cell = getattr(self.candidates, "cell", None)
        if cell is None:
            return None
        if self._fixture is None or self._fixture[0] is not cell:
            self._fixture = (cell, cell.occluders())
        body = self._fixture[1].copy()
        body.apply_translation(-np.asarray(centre, dtype=np.float64))
        return body

    def plan(self, request: PlanningRequest) -> list[CameraPose]:
        state = np.asarray(request.state, dtype=np.float64)
        if state.ndim != 2 or state.shape[1] < 4 or len(state) == 0:
            raise ValueError("nbv policy needs the V2 state (x, y, z, d); got V1 or none")
        required = state[:, 3] != NOT_REQUIRED  # all in coverage; the RoIs' points in RoI
        # RoI task: points outside the RoIs are in the state with d = 0. The per-slot head
        # learnt its correction on coverage states (every point required) and misleads there
        # (3.35 against 3.15 views at n = 3, paper size), so RoI gains are the visibility
        # model's expected unseen RoI points alone. Decided on the whole state: a subsample
        # of RoI points only is still a RoI state.
        roi_state = not bool(required.all())
        centre = np.asarray(request.centre, dtype=np.float64)
        full = state  # the request's whole state, before the network's subsample
        occluders = (whole_state(full, self.occluder_points) - centre if self.occluder_points
                     else None)
        points = self.points
        if self.serve_points:  # the request's distinct points (a state with more rows than
            # its ground truth repeats some: no more to see), at most serve_points of them
            _, first = np.unique(state[:, :3], axis=0, return_index=True)
            if len(first) < len(state):
                state = state[np.sort(first)]
                required = state[:, 3] != NOT_REQUIRED
            points = min(len(state), self.serve_points)
        if len(state) != points:  # RoI points kept first
            state = state[state_indices(len(state), points, np.random.default_rng(0),
                                        priority=required)]
        xyz = state[:, :3] - centre
        max_radius = min(self.spec.max_radius, float(request.box.high[2]))
        gate = self.surface and not roi_state
        surface = (whole_state(full, SURFACE_POINTS) - centre if gate or self.surface_feature
                   else None)
        fixture = self.fixture(centre)  # under a cell: its turntable hides what it covers
        geometry, visibility = self.geometry(xyz, request.sensor, max_radius, occluders,
                                             surface, gate, fixture)
        # the views taken so far (none before an RoI inspection's first: no fixed view)
        evidence = (self.evidence_deg > 0.0 and request.start_position is not None
                    and request.views_taken > 0)
        if evidence:
            visibility = self.with_evidence(visibility, geometry, xyz, request.sensor,
                                            request.start_position - centre, occluders,
                                            surface, gate, fixture)
        with torch.no_grad():
            tensor = torch.tensor(np.column_stack([xyz, state[:, 3]]), dtype=torch.float32)[None]
            scores = (self.net.expected(tensor, visibility[None]) if roi_state
                      else self.net(tensor, visibility[None]))[0]
        scores = scores.numpy()
        unseen = state[:, 3] == UNSEEN
        base = scores
        if not roi_state and self.cavity:
            scores = self.after_stall(scores, unseen, geometry, request.views_taken)
        while len(self._tried) < len(scores):
            best = choose_slot(scores, self._tried)
            if scores[best] == -np.inf:  # the cavity's slots are spent (a cell refused them)
                scores, best = base, choose_slot(base, self._tried)
            self._tried.add(best)
            self._expected = (float(visibility[best].numpy()[unseen].sum()),
                              int(unseen.sum()), int(request.views_taken), best)
            view = [float(v) for v in geometry.views[best]]
            slot = five_parameter_pose(*view)
            options = [slot]
            if roi_state and self.refine:  # the refined view, else the slot as it is
                options.insert(0, self.refined(slot, view[:3], xyz, state[:, 3], request,
                                               geometry, occluders, surface, fixture,
                                               evidence))
            for local in options:
                pose = CameraPose(local.position + centre, local.rotation)
                if self.candidates is None or self.candidates.allows(pose):
                    return [pose]
        raise ValueError("nbv policy: every candidate slot has been taken or is out of the "
                         "cell's reach")

    def with_evidence(self, visibility: torch.Tensor, geometry: SlotGeometry, xyz: np.ndarray,
                      sensor: SensorModel, position: np.ndarray,
                      occluders: np.ndarray | None = None, surface: np.ndarray | None = None,
                      gate: bool = False, fixture: trimesh.Trimesh | None = None) -> torch.Tensor:
        """``visibility`` discounted by what the views taken showed. The network sees where
        the points are, not which were missed: a point still unseen after a view from which
        the model gave it p is hidden with probability p from that view, and so, by a kernel
        exp(-(angle / evidence_deg)^2) between view directions, from slots near it (factor
        1 - kernel x p per view taken, on every slot). The views taken are the camera
        positions the requests bring (``start_position``: where the camera is, the first
        view's included), taken as looking at the centre; only unseen points count in any
        gain, so the seen ones' factors do not matter."""
        key = np.round(position, 6).tobytes()
        r = float(np.linalg.norm(position))
        if key not in self._seen_from and r > 1e-9:  # a plan asked again: the same view
            phi, theta = angles_from_direction(position)
            pose = spherical_pose(phi, theta, r)
            seen = SlotGeometry.of_poses(xyz, [pose], sensor,
                                         openness=geometry.openness, occluders=occluders,
                                         surface=surface if self.surface_feature else None,
                                         **self.options)
            self._seen_from[key] = (position / r,
                                    self.visibility(seen, xyz, surface, gate, fixture)[0])
        return self.discounted(visibility, geometry.directions)

    def discounted(self, visibility: torch.Tensor, directions: np.ndarray) -> torch.Tensor:
        """``visibility`` of views in ``directions`` (N, 3) times the evidence factor of the
        views registered by ``with_evidence`` in this inspection (unchanged where none)."""
        if not self._seen_from:
            return visibility
        taken = np.array([d for d, _ in self._seen_from.values()])
        missed = torch.stack([p for _, p in self._seen_from.values()])         # (T, m)
        cos = np.clip(directions @ taken.T, -1.0, 1.0)
        kernel = torch.from_numpy(np.exp(-(np.degrees(np.arccos(cos)) / self.evidence_deg) ** 2)
                                  ).to(visibility.dtype)                       # (N, T)
        factor = torch.prod(1.0 - kernel[:, :, None] * missed[None], dim=1)    # (N, m)
        return visibility * factor

    def after_stall(self, scores: np.ndarray, unseen: np.ndarray, geometry: SlotGeometry,
                    views_taken: int) -> np.ndarray:
        """``scores`` as they are, or, from the first stall of the inspection on, with every
        slot off the cavity axis (or too near a slot taken) set to -inf, or where the unseen
        points single out no axis every slot within STALL_CONE_DEG of a stalled view, where
        any slot is left. Only a plan one view after the last is judged: a plan asked again
        without a view taken (a view the robot refused) is no stall."""
        if self._expected is None:
            return scores
        expected, unseen_before, views_before, slot = self._expected
        if (views_taken == views_before + 1
                and unseen_before - int(unseen.sum()) < STALL_SHARE * expected):
            self.stalled.append(slot)
        if not self.stalled:  # after one, the model's view of the walls is not to be trusted
            return scores
        directions = geometry.directions
        axis = cavity_axis(geometry.normals[unseen])
        if axis is None:  # no bore: away from where the model was wrong
            allowed = np.flatnonzero(outside_cones(directions, directions[self.stalled],
                                                   math.cos(math.radians(STALL_CONE_DEG))))
        else:
            allowed = cavity_slots(directions, axis, directions[sorted(self._tried)])  # untried
        if not len(allowed):
            return scores
        out = np.full_like(scores, -np.inf)
        out[allowed] = scores[allowed]
        return out

    def refined(self, slot: CameraPose, around: list[float], xyz: np.ndarray, d: np.ndarray,
                request: PlanningRequest, geometry: SlotGeometry,
                occluders: np.ndarray | None = None, surface: np.ndarray | None = None,
                fixture: trimesh.Trimesh | None = None, evidence: bool = False
                ) -> CameraPose:
        """The best of ``slot`` and the aimed views around its (φ, θ, r) ``around`` by
        expected unseen RoI points (object frame), with ``evidence`` discounted by the views
        taken as the slots are; ``slot`` itself where none is expected to see more."""
        unseen = d < -0.5
        if not unseen.any():
            return slot
        low, high = float(request.box.low[2]), float(request.box.high[2])
        poses = [slot] + aimed_views_around(*around, xyz[unseen].mean(axis=0),
                                            ROI_REFINE_OFFSETS_DEG, ROI_REFINE_RADIUS_SCALES,
                                            (low, high))
        around = SlotGeometry.of_poses(
            xyz, poses, request.sensor, openness=geometry.openness, occluders=occluders,
            surface=surface if self.surface_feature else None, **self.options)
        visibility = self.visibility(around, xyz, fixture=fixture)  # RoIs: never gated
        if evidence:
            visibility = self.discounted(visibility, around.directions)
        with torch.no_grad():
            gains = self.net.expected(torch.tensor(np.column_stack([xyz, d]),
                                                   dtype=torch.float32)[None],
                                      visibility[None])[0].numpy()
        return poses[int(np.argmax(gains))]  # ties: the slot (first)


# ---------------------------------------------------------------- labels (training)


@dataclass
class LabelObject:
    """One training or validation object as the labels see it: its cache and what the
    fixed first view sees of the cache's ground truth."""

    name: str
    cache: VisibilityCache
    initial: np.ndarray


@dataclass
class StateSubset:
    """A fixed V2 point subset of one object (an episode's state points), its slot geometry
    and the true visibility of its points from the cache's candidates (the visibility
    labels): all fixed through an episode, so computed once and shared by its episodes."""

    obj: int
    index: np.ndarray         # (m,) into the cache's ground truth
    geometry: SlotGeometry    # of the state-derived slots
    visible: np.ndarray       # (N, m) bool: candidate j sees state point i (cache)


def label_object(spec, sensor: SensorModel, coverage: CoverageConfig, candidates: CandidateSpec,
                 cache_dir: str | Path | None) -> LabelObject:
    """The object's cache (built once, content-hashed) and the fixed first view's seen mask
    on its ground truth (scanned with the same sensor)."""
    from ..core.scanner import Scanner

    mesh = spec.load()
    cache = build_cache(mesh, sensor, coverage, candidates, gt_seed=0, cache_dir=cache_dir,
                        workers=1)
    scan = Scanner(mesh, sensor).scan(spherical_pose(*INITIAL_VIEW), images=False).points
    return LabelObject(spec.name, cache, seen_mask(scan, cache.gt_points, cache.seen_threshold))


def make_subset(obj_id: int, obj: LabelObject, points: int, rng: np.random.Generator,
                sensor: SensorModel, candidates: CandidateSpec, options: dict,
                occluders: int = 0, surface: int = 0) -> StateSubset:
    """A random state subset of ``points`` ground-truth points of ``obj``, with geometry;
    with ``occluders`` > ``points``, the z-buffer is splatted from that many (the subset and
    more random ones), as the policy does from a larger V2 state; with ``surface`` > 0, the
    SURFACE_FEATURE comes from a surface of that many (the subset and more random ones)."""
    gt = obj.cache.gt_points
    index = exact_count_indices(obj.cache.num_points, points, rng)
    rest = np.setdiff1d(np.arange(len(gt)), index)
    dense = cloud = None
    if occluders > points:
        dense = gt[rest[exact_count_indices(len(rest), occluders - points, rng)]]
    if surface:
        more = min(surface, len(gt)) - points  # the whole ground truth at most
        extra = rest[exact_count_indices(len(rest), more, rng)] if more > 0 else index[:0]
        cloud = gt[np.concatenate([index, extra])]
    geometry = SlotGeometry.of_state(gt[index], sensor, candidates, occluders=dense,
                                     surface=cloud, **options)
    return StateSubset(obj_id, index, geometry, obj.cache.masks()[:, index])


def subset_state(obj: LabelObject, subset: StateSubset, seen: np.ndarray | None,
                 state_seen: np.ndarray | None = None) -> np.ndarray:
    """The V2 state (m x 4; coverage task: every point required) of a seen mask over the
    ground truth (or ``state_seen``, over the subset's points)."""
    d = np.where(seen[subset.index] if state_seen is None else state_seen, 1.0, -1.0)
    return np.column_stack([obj.cache.gt_points[subset.index], d]).astype(np.float32)


def simulate_episode(obj: LabelObject, subset: StateSubset, choose, target: float,
                     max_views: int, rng: np.random.Generator, beta: float = 0.0,
                     random_action: float = 0.0, record: list | None = None) -> dict:
    """One coverage episode on the cache bits: the fixed first view, then per view the
    oracle (cache argmax, with probability ``beta``), a random slot (``random_action``) or
    ``choose(subset, state, tried)``. With ``record``, every visited state is appended as
    (subset, seen state bits, label). Returns views, success and the coverage per view."""
    cache = obj.cache
    seen = obj.initial.copy()
    coverages = [100.0 * float(seen.mean())]
    tried: set[int] = set()
    while coverages[-1] < target and len(coverages) < max_views:
        labels = gain_targets(cache, seen)
        if not labels.any():
            break  # nothing any candidate could add: the target is out of reach
        if record is not None:
            record.append((subset, seen[subset.index].copy(), labels.astype(np.float16)))
        u = rng.random()
        if u < beta:
            j = int(np.argmax(labels))
        elif u < beta + (1.0 - beta) * random_action:
            j = int(rng.integers(len(cache)))
        else:
            j = int(choose(subset, subset_state(obj, subset, seen), tried))
        tried.add(j)
        seen |= cache.seen(j)
        coverages.append(100.0 * float(seen.mean()))
    return {"views": len(coverages), "success": coverages[-1] >= target,
            "coverage_per_view": coverages}


def net_chooser(net: GainNet):
    """``choose(subset, state, tried)`` of the network, as NBVPolicy decides (visibility
    predicted once per subset, as once per inspection there)."""
    memo: dict[int, torch.Tensor] = {}

    def choose(subset: StateSubset, state: np.ndarray, tried: set[int]) -> int:
        with torch.no_grad():
            if id(subset) not in memo:
                memo.clear()
                memo[id(subset)] = net.visibility(*subset.geometry.tensors())
            scores = net(torch.from_numpy(state)[None], memo[id(subset)][None])[0]
        return choose_slot(scores.numpy(), tried)
    return choose


def estimate_chooser():
    """Greedy on the geometric estimate alone (SlotGeometry.estimate; no learning)."""
    def choose(subset: StateSubset, state: np.ndarray, tried: set[int]) -> int:
        return choose_slot(subset.geometry.estimate() @ (state[:, 3] < -0.5).astype(
            np.float32), tried)
    return choose


def exact_chooser():
    """Greedy on the true visibility of the state points (the cache's masks): the bound
    of any visibility model over these points."""
    def choose(subset: StateSubset, state: np.ndarray, tried: set[int]) -> int:
        return choose_slot(subset.visible.astype(np.float32) @ (state[:, 3] < -0.5).astype(
            np.float32), tried)
    return choose


# ---------------------------------------------------------------- config and run folder


def _nbv_values() -> dict[str, dict]:
    """The kinds of an nbv config's values, per section ('' for the top level); geometry's
    serving choices and dagger have their own checks. A ``candidates.directions: many``
    ended in int()'s message, naming neither the key nor the file."""
    from .training import SECTION_VALUES

    widths, weight = LAYER_WIDTHS, Number(0.0)
    positive = Number(0.0, above=True)
    return {
        "": {"seed": Whole(0), "torch_threads": Whole(1), "state_points": Whole(1),
             "meshes": MESH_FILES},
        "candidates": {"directions": Whole(1),
                       "range_fractions": ListOf(Number(0.0, 1.0), "fractions in [0, 1]")},
        "labels": {"sensor_scale": positive, "gt_points": Whole(1), "max_views": Whole(1),
                   "target_coverage": PERCENT},
        "geometry": {"gammas": ListOf(positive, "numbers > 0"), "zbuffer_width": Whole(1),
                     "surfel_radius": positive, "depth_tolerance": weight,
                     "occluder_points": Whole(0)},
        "net": {"head": widths, "visibility": widths, "residual": Flag(), "xyz_scale": positive},
        "train": {"epochs": Whole(1), "subsets_per_batch": Whole(1),
                  "states_per_subset": Whole(1), "learning_rate": positive,
                  "weight_decay": weight, "visibility_weight": weight, "mse_weight": weight,
                  "listwise_weight": weight, "temperature": positive},
        "motors": SECTION_VALUES["motors"], "parts": SECTION_VALUES["parts"],
    }


def check_nbv_config(cfg: dict, source: str | Path = "(as given to train_nbv)") -> None:
    """Refuse keys train_nbv does not read (a typo would silently train with the default)
    and values of the wrong kind, naming them."""
    from .training import ConfigError, unknown_key_problems

    kinds = _nbv_values()
    problems = unknown_key_problems(cfg, set(NBV_SCHEMA)) + value_problems(cfg, kinds[""])
    for section, known in NBV_SCHEMA.items():
        if known is None or section not in cfg:
            continue
        if not isinstance(cfg[section], dict):
            problems.append(f"{section!r} must be a mapping, got {type(cfg[section]).__name__}")
            continue
        problems += unknown_key_problems(cfg[section], known, f"{section}.")
        problems += value_problems(cfg[section], kinds.get(section, {}), f"{section}.")
    if isinstance(cfg.get("dagger"), dict):  # read only after the label caches are built
        problems += _dagger_problems(cfg["dagger"])
    if isinstance(cfg.get("geometry"), dict):  # written to policy.yaml as given
        for check in (surface_gate, surface_feature, evidence_deg, serve_points):
            try:
                check(cfg["geometry"])
            except ValueError as exc:
                problems.append(str(exc))
    if problems:
        raise ConfigError(f"nbv config {source}: " + "; ".join(problems))


def _dagger_problems(dagger: dict) -> list[str]:
    """What is wrong with the values of a config's ``dagger`` section (unknown keys aside)."""
    share = Number(0.0, 1.0)
    problems = value_problems(dagger, {
        "rounds": Whole(1), "episodes_per_object": Whole(1), "subsets": Whole(1),
        "val_subsets": Whole(1), "random_action": share}, "dagger.")
    beta = dagger.get("beta", [1.0])
    if not (ListOf(share, "").ok(beta) and beta):
        problems.append(f"dagger.beta must be a non-empty list of oracle shares in [0, 1] "
                        f"(one per round), got {beta!r}")
    return problems


def load_nbv_config(path: str | Path) -> dict:
    """An nbv config (a file, or a name in the shipped config folder), checked: broken YAML
    and unknown keys are errors naming the file."""
    from .training import load_checked_config

    return load_checked_config(path, "nbv config", check_nbv_config)


def full_config(cfg: dict) -> dict:
    """``cfg`` over DEFAULTS (sections merged key by key)."""
    out = json.loads(json.dumps(DEFAULTS))
    for key, value in cfg.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key].update(value)
        else:
            out[key] = value
    return out


def label_setup(cfg: dict) -> tuple[SensorModel, CoverageConfig, CandidateSpec]:
    """Sensor, ground truth and candidate layout of a config's label caches."""
    full = full_config(cfg)
    labels, cand = full["labels"], full["candidates"]
    return (SensorModel().scaled(float(labels["sensor_scale"])),
            CoverageConfig(gt_points=int(labels["gt_points"])),
            CandidateSpec(int(cand["directions"]),
                          tuple(float(f) for f in cand["range_fractions"]), 0.0,
                          COVERAGE_MAX_RADIUS))


def prepare_nbv_folder(run: Path, resume: bool, overwrite: bool) -> list[Path] | None:
    """None to resume the DAgger run in ``run``; for a fresh run the earlier run's outputs to
    remove once everything else is checked (the run-folder rules of ``training.train``: a
    fresh run refuses a folder with results unless ``overwrite``, which removes those
    outputs, nothing else)."""
    from .training import RunFolderError, check_run_flags, refuse_run_outputs, run_outputs

    check_run_flags(run, resume, overwrite)
    if resume:
        if not (run / "dagger" / "state.json").is_file():
            raise RunFolderError(f"no finished DAgger round to resume from in {run / 'dagger'}; "
                                 "drop --resume to start a new run")
        return None
    earlier = run_outputs(run, NBV_RUN_OUTPUTS)
    if not overwrite:
        refuse_run_outputs(run, earlier)
    return earlier


#: What a resumed DAgger run may change: the number of rounds, beta and the optimiser;
#: everything the aggregate and the network depend on stays.
NBV_RESUME_MAY_CHANGE = ("dagger.rounds", "dagger.beta", "train", "torch_threads")


# ---------------------------------------------------------------- DAgger training


class Aggregate:
    """The aggregated DAgger data: state subsets (geometry, visibility labels) and the
    labelled states visited on them; saved after every round (``dagger/dataset.npz``)."""

    def __init__(self) -> None:
        self.subsets: list[StateSubset] = []
        self.samples: list[tuple[int, np.ndarray, np.ndarray]] = []  # subset id, seen, label

    def add(self, records: list) -> None:
        ids = {id(s): i for i, s in enumerate(self.subsets)}
        for subset, seen, label in records:
            self.samples.append((ids[id(subset)], seen, label))

    def save(self, path: Path) -> None:
        tmp = path.with_name(path.name + ".tmp.npz")
        subsets = self.subsets
        np.savez_compressed(
            tmp, subset_obj=np.array([s.obj for s in subsets]),
            subset_index=np.array([s.index for s in subsets]),
            subset_views=np.array([s.geometry.views for s in subsets]),
            subset_in_range=np.packbits(np.array([s.geometry.in_range for s in subsets]), -1),
            subset_features=np.array([s.geometry.features for s in subsets]),
            subset_visible=np.packbits(np.array([s.visible for s in subsets]), axis=-1),
            sample_subset=np.array([s for s, _, _ in self.samples], dtype=np.int64),
            sample_seen=np.packbits(np.array([v for _, v, _ in self.samples]), axis=-1),
            sample_label=np.array([y for _, _, y in self.samples]))
        tmp.replace(path)

    @classmethod
    def load(cls, path: Path, points: int) -> "Aggregate":
        agg = cls()
        with np.load(path) as data:
            unpack = lambda key: np.unpackbits(  # noqa: E731
                data[key], axis=-1, count=points).astype(bool)
            agg.subsets = [StateSubset(int(o), i, SlotGeometry(w, r, f), v)
                           for o, i, w, r, f, v in zip(
                               data["subset_obj"], data["subset_index"], data["subset_views"],
                               unpack("subset_in_range"), data["subset_features"],
                               unpack("subset_visible"))]
            agg.samples = [(int(s), v, y) for s, v, y in zip(
                data["sample_subset"], unpack("sample_seen"), data["sample_label"])]
        return agg


def fit(net: GainNet, agg: Aggregate, objects: list[LabelObject], train_ids: list[int],
        train: dict, rng: np.random.Generator, bar: tqdm | None = None) -> list[float]:
    """Train ``net`` for ``train['epochs']`` epochs over the training subsets, a few per
    step: the visibility BCE of all their in-range pairs (labels: the cache's seen masks)
    plus the gain loss of up to ``states_per_subset`` of their labelled states. Adam, the
    learning rate decaying linearly to a tenth; returns the mean loss of every epoch."""
    by_subset: dict[int, list[int]] = {}
    for k, (s, _, _) in enumerate(agg.samples):
        by_subset.setdefault(s, []).append(k)
    group, per = int(train["subsets_per_batch"]), int(train["states_per_subset"])
    steps = max(1, math.ceil(len(train_ids) / group))
    total = int(train["epochs"]) * steps
    optimiser = torch.optim.Adam(net.parameters(), lr=float(train["learning_rate"]),
                                 weight_decay=float(train["weight_decay"]))
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimiser, lambda s: 1.0 - 0.9 * s / total)
    bce = nn.BCEWithLogitsLoss()
    losses = []
    net.train()
    for _ in range(int(train["epochs"])):
        order = rng.permutation(train_ids)
        epoch = []
        for b in range(steps):
            ids = order[b * group:(b + 1) * group]
            subsets = [agg.subsets[int(i)] for i in ids]
            tensors = [s.geometry.tensors() for s in subsets]
            features = torch.stack([f for f, _ in tensors])
            in_range = torch.stack([r for _, r in tensors])
            visible = torch.from_numpy(np.array([s.visible for s in subsets]))
            logits = net.visibility_logits(features, in_range)
            loss = float(train["visibility_weight"]) * bce(logits, visible[in_range].float())
            prob = torch.zeros(in_range.shape)
            prob[in_range] = torch.sigmoid(logits)
            states, probs, labels = [], [], []
            for k, i in enumerate(ids):
                picked = by_subset.get(int(i), [])
                if len(picked) > per:
                    picked = list(rng.choice(picked, per, replace=False))
                for sample in picked:
                    _, seen, label = agg.samples[sample]
                    subset = agg.subsets[int(i)]
                    states.append(subset_state(objects[subset.obj], subset, None, seen))
                    probs.append(k)
                    labels.append(label)
            if states:
                pred = net(torch.from_numpy(np.array(states)), prob[probs])
                loss = loss + gain_loss(pred, torch.from_numpy(np.array(labels, np.float32)),
                                        float(train["mse_weight"]),
                                        float(train["listwise_weight"]),
                                        float(train["temperature"]))
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            scheduler.step()
            epoch.append(loss.item())
            if bar is not None:
                bar.update(1)
                bar.set_postfix(loss=f"{np.mean(epoch):.4f}")
        losses.append(float(np.mean(epoch)))
    net.eval()
    return losses


def validate(choose, objects: list[LabelObject], subsets: list[StateSubset], target: float,
             max_views: int) -> dict:
    """Cache-simulated episodes, one per validation subset, of ``choose`` and of the oracle:
    success, mean views and the oracle's (greedy on the same cache)."""
    rows = []
    for subset in subsets:
        obj = objects[subset.obj]
        rng = np.random.default_rng(0)
        mine = simulate_episode(obj, subset, choose, target, max_views, rng)
        oracle = simulate_episode(obj, subset, choose, target, max_views, rng, beta=1.0)
        rows.append((mine["success"], mine["views"], oracle["views"], oracle["success"]))
    rows = np.array(rows, dtype=np.float64)
    return {"success_rate": round(float(rows[:, 0].mean()), 4),
            "mean_views": round(float(rows[:, 1].mean()), 3),
            "oracle_views": round(float(rows[:, 2].mean()), 3),
            "oracle_success_rate": round(float(rows[:, 3].mean()), 4)}


def _net_meta(cfg: dict, candidates: CandidateSpec) -> dict:
    net, geo = cfg["net"], cfg["geometry"]
    return {"kind": "nbv", "task": "coverage", "state_points": int(cfg["state_points"]),
            "net": {"encoder": net["encoder"], "sizes": net["sizes"],
                    "head": [int(h) for h in net["head"]],
                    "visibility": [int(h) for h in net["visibility"]],
                    "residual": bool(net["residual"]), "xyz_scale": float(net["xyz_scale"])},
            "geometry": {"gammas": [float(g) for g in geo["gammas"]],
                         "zbuffer_width": int(geo["zbuffer_width"]),
                         "surfel_radius": float(geo["surfel_radius"]),
                         "depth_tolerance": float(geo["depth_tolerance"]),
                         "occluder_points": int(geo["occluder_points"]),
                         # serving only: training and its validation never gate
                         "surface_gate": geo["surface_gate"],
                         "evidence_deg": evidence_deg(geo),
                         "serve_points": serve_points(geo),
                         "pair_features": list(PAIR_FEATURES) + (
                             [SURFACE_FEATURE] if surface_feature(geo) else [])},
            "candidates": {"directions": candidates.directions,
                           "range_fractions": list(candidates.range_fractions),
                           "offset_deg": candidates.offset_deg,
                           "max_radius": candidates.max_radius}}


VALIDATION_COLUMNS = ("round", "beta", "samples", "loss", "success_rate", "mean_views",
                      "oracle_views", "oracle_success_rate", "seconds")


def _write_validation(run: Path, row: dict, new: bool = False) -> None:
    with (run / "validation.csv").open("w" if new else "a", newline="") as f:
        writer = csv.writer(f)
        if new:
            writer.writerow(VALIDATION_COLUMNS)
        writer.writerow([row.get(k, "") for k in VALIDATION_COLUMNS])


def train_nbv(cfg: dict, run_dir: str | Path, resume: bool = False, overwrite: bool = False,
              progress: bool = True) -> dict:
    """DAgger for the gain network per ``cfg`` into ``run_dir``; returns training.json.

    Round 0 rolls out the cache oracle on the training objects; every later round rolls out
    the network (the oracle with probability beta of that round), labels every state
    visited, aggregates and retrains (warm start). After each round the network plays the
    validation objects on their caches; the best round (success, then fewer views) is
    exported as ``policy.pt`` + ``policy.yaml``. ``validation.csv`` starts with two
    reference rows on the same episodes: round -2, greedy on the true visibility of the
    state points (the bound of any visibility model), and round -1, greedy on the geometric
    estimate without learning. ``--resume`` continues after the last finished round."""
    from .training import check_resumed_config, clear_run_outputs, object_list

    check_nbv_config(cfg)
    run = Path(run_dir)
    earlier = prepare_nbv_folder(run, resume, overwrite)
    resuming = earlier is None
    if resuming:
        check_resumed_config(run, cfg, NBV_RESUME_MAY_CHANGE, full_config)
    full = full_config(cfg)
    labels_cfg, dagger, train = full["labels"], full["dagger"], full["train"]
    seed, points = int(full["seed"]), int(full["state_points"])
    torch.manual_seed(seed)
    torch.set_num_threads(int(full["torch_threads"]))
    sensor, coverage, candidates = label_setup(full)
    meta = _net_meta(full, candidates)
    options = geometry_options(meta)
    target, max_views = float(labels_cfg["target_coverage"]), int(labels_cfg["max_views"])
    cache_dir = labels_cfg["cache_dir"] or None  # None: the default cache folder
    train_specs, val_specs = object_list(full, "train"), object_list(full, "val")
    if not train_specs:
        raise ValueError("the config names no training objects (motors.train, parts.train)")
    # only now, with the config checked through, is the folder touched: a run that does
    # not start leaves an earlier one (even one --overwrite would replace) as it was
    clear_run_outputs(run, earlier or [], overwrite=True)
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    start = time.perf_counter()

    bar = tqdm(total=len(train_specs) + len(val_specs), desc="label caches", unit="object",
               disable=not progress)
    objects = []
    for spec in train_specs + val_specs:
        objects.append(label_object(spec, sensor, coverage, candidates, cache_dir))
        bar.update(1)
    bar.close()
    n_train = len(train_specs)
    cache_seconds = time.perf_counter() - start

    net = build_net(meta)
    dagger_dir = run / "dagger"
    dagger_dir.mkdir(exist_ok=True)
    rng = np.random.default_rng(seed)
    if resuming:
        state = json.loads((dagger_dir / "state.json").read_text())
        agg = Aggregate.load(dagger_dir / "dataset.npz", points)
        net.load_state_dict(torch.load(dagger_dir / "net.pt", weights_only=True))
        rng = np.random.default_rng([seed, int(state["rounds_done"])])
        print(f"resuming after DAgger round {state['rounds_done'] - 1}", flush=True)
    else:
        state = {"rounds_done": 0, "best": None, "history": []}
        agg = Aggregate()
        sub_rng = np.random.default_rng([seed, 1])
        per_object = [int(dagger["subsets"])] * n_train + [int(dagger["val_subsets"])] * len(
            val_specs)
        bar = tqdm(total=sum(per_object), desc="state geometry", unit="subset",
                   disable=not progress)
        occluders = whole_state_options(meta)[0]
        surface = SURFACE_POINTS if surface_feature(meta["geometry"]) else 0
        for k, count in enumerate(per_object):
            for _ in range(count):
                agg.subsets.append(make_subset(k, objects[k], points, sub_rng, sensor,
                                               candidates, options, occluders, surface))
                bar.update(1)
        bar.close()
    train_ids = [i for i, s in enumerate(agg.subsets) if s.obj < n_train]
    val_subsets = [s for s in agg.subsets if s.obj >= n_train]
    if not resuming:
        state["references"] = {}
        for r, name, chooser in ((-2, "exact_visibility", exact_chooser()),
                                 (-1, "geometric_estimate", estimate_chooser())):
            val = validate(chooser, objects, val_subsets, target, max_views) if val_subsets \
                else {}
            state["references"][name] = val
            _write_validation(run, {"round": r, "samples": 0, **val,
                                    "seconds": round(time.perf_counter() - start, 1)},
                              new=r == -2)
    betas = [float(b) for b in dagger["beta"]]
    rounds = int(dagger["rounds"])
    choose = net_chooser(net)
    episodes = int(dagger["episodes_per_object"])
    by_object: dict[int, list[StateSubset]] = {}
    for i in train_ids:
        by_object.setdefault(agg.subsets[i].obj, []).append(agg.subsets[i])
    for r in range(int(state["rounds_done"]), rounds):
        beta = betas[min(r, len(betas) - 1)] if r else 1.0
        bar = tqdm(total=n_train * episodes, desc=f"round {r} rollouts (beta {beta:.2f})",
                   unit="episode", disable=not progress)
        records: list = []
        for k, subs in by_object.items():
            for e in range(episodes):
                simulate_episode(objects[k], subs[e % len(subs)], choose, target, max_views, rng,
                                 beta=beta, random_action=float(dagger["random_action"]),
                                 record=records)
                bar.update(1)
        bar.close()
        agg.add(records)
        steps = max(1, math.ceil(len(train_ids) / int(train["subsets_per_batch"])))
        bar = tqdm(total=int(train["epochs"]) * steps,
                   desc=f"round {r} training ({len(agg.samples)} states)", unit="step",
                   disable=not progress)
        losses = fit(net, agg, objects, train_ids, train, rng, bar)
        bar.close()
        choose = net_chooser(net)  # fresh visibility memo for the new weights
        val = validate(choose, objects, val_subsets, target, max_views) if val_subsets else {}
        row = {"round": r, "beta": beta, "samples": len(agg.samples),
               "loss": round(losses[-1], 5), "epoch_losses": [round(v, 5) for v in losses],
               **val, "seconds": round(time.perf_counter() - start, 1)}
        _write_validation(run, row)
        if progress:
            print(f"round {r}: {json.dumps(row)}", flush=True)
        score = (val.get("success_rate", 0.0), -val.get("mean_views", 0.0), r)
        if state["best"] is None or score > tuple(state["best"]["score"]):
            state["best"] = {"round": r, "score": list(score), **val}
            torch.save(net.state_dict(), run / "policy.pt")
        state["rounds_done"] = r + 1
        state["history"].append(row)
        torch.save(net.state_dict(), dagger_dir / "net.pt")
        agg.save(dagger_dir / "dataset.npz")
        (dagger_dir / "state.json").write_text(json.dumps(state, indent=1) + "\n")

    seconds = round(time.perf_counter() - start, 1)
    facts = {"rounds": rounds, "best_round": state["best"]["round"] if state["best"] else None,
             "states": len(agg.samples), "train_objects": n_train,
             "val_objects": len(val_specs), "subsets": len(agg.subsets),
             "label_sensor": {"width": sensor.width, "height": sensor.height,
                              "scale": float(labels_cfg["sensor_scale"])},
             "label_gt_points": int(labels_cfg["gt_points"]),
             "parameters": count_parameters(net), "seconds": seconds,
             "cache_seconds": round(cache_seconds, 1), "validation": state["best"],
             "references": state.get("references"), "history": state["history"]}
    meta["training"] = {k: facts[k] for k in (
        "rounds", "best_round", "states", "train_objects", "label_sensor", "label_gt_points",
        "parameters", "seconds")}
    (run / "policy.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    (run / "training.json").write_text(json.dumps(facts, indent=1) + "\n")
    return facts
